//! The 34-byte configuration block of 77h / F4h / F7h (`lms200-protocol.md` §6.4, [TL] Table 7-122),
//! the measuring modes (block D, §7.3) and the units (block E).

/// Size of the configuration block, bytes.
pub const CONFIG_LEN: usize = 34;

/// Distance units (77h block E; repeated in the B0h INFO word bits 14-15).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Units {
    /// Centimetres (ranges up to 80 m).
    Centimetres,
    /// Millimetres (8, 16 or 32 m ranges).
    Millimetres,
}

impl Units {
    /// Metres per raw unit: 0.01 (cm) or 0.001 (mm).
    pub const fn metres_per_unit(self) -> f64 {
        match self {
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
        }
    }

    /// The block E code: 00 cm, 01 mm.
    pub const fn code(self) -> u8 {
        match self {
            Units::Centimetres => 0,
            Units::Millimetres => 1,
        }
    }

    /// From the block E code (`02h` and above are reserved: `None`).
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Units::Centimetres),
            1 => Some(Units::Millimetres),
            _ => None,
        }
    }
}

/// Meaning of the bits of a value word (77h block D, §7.3 table). The default is 00h, the
/// LMS factory default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum MeasuringMode {
    /// 00h: 13 distance bits; bit 13 field A, 14 field B, 15 dazzle (8 m / 80 m). Default.
    #[default]
    Bits13FieldsAbDazzle,
    /// 01h: 13 distance bits; bits 13-15 reflector level (8 levels).
    Bits13Reflector8,
    /// 02h: 13 distance bits; bits 13, 14, 15 = fields A, B, C.
    Bits13FieldsAbc,
    /// 03h: 14 distance bits (16 m); bits 14-15 reflector level (4 levels).
    Bits14Reflector4,
    /// 04h: 14 distance bits (16 m); bit 14 field A, 15 field B. The real capture's mode.
    Bits14FieldsAb,
    /// 05h: 15 distance bits (32 m); bit 15 reflector (2 levels). ([TL] prints "bits 0-13": typo.)
    Bits15Reflector2,
    /// 06h: 15 distance bits (32 m); bit 15 field A.
    Bits15FieldA,
    /// 0Fh: 16 distance bits, no flags ("immediate data transmission").
    Bits16,
    /// 3Fh: the word is an energy (reflectivity) value, not a distance.
    Energy,
}

impl MeasuringMode {
    /// The block D code.
    pub const fn code(self) -> u8 {
        match self {
            MeasuringMode::Bits13FieldsAbDazzle => 0x00,
            MeasuringMode::Bits13Reflector8 => 0x01,
            MeasuringMode::Bits13FieldsAbc => 0x02,
            MeasuringMode::Bits14Reflector4 => 0x03,
            MeasuringMode::Bits14FieldsAb => 0x04,
            MeasuringMode::Bits15Reflector2 => 0x05,
            MeasuringMode::Bits15FieldA => 0x06,
            MeasuringMode::Bits16 => 0x0F,
            MeasuringMode::Energy => 0x3F,
        }
    }

    /// From a block D code; `None` for codes the listing does not define.
    pub const fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0x00 => MeasuringMode::Bits13FieldsAbDazzle,
            0x01 => MeasuringMode::Bits13Reflector8,
            0x02 => MeasuringMode::Bits13FieldsAbc,
            0x03 => MeasuringMode::Bits14Reflector4,
            0x04 => MeasuringMode::Bits14FieldsAb,
            0x05 => MeasuringMode::Bits15Reflector2,
            0x06 => MeasuringMode::Bits15FieldA,
            0x0F => MeasuringMode::Bits16,
            0x3F => MeasuringMode::Energy,
            _ => return None,
        })
    }

    /// Number of distance bits (13, 14, 15 or 16).
    pub const fn distance_bits(self) -> u32 {
        match self {
            MeasuringMode::Bits13FieldsAbDazzle
            | MeasuringMode::Bits13Reflector8
            | MeasuringMode::Bits13FieldsAbc => 13,
            MeasuringMode::Bits14Reflector4 | MeasuringMode::Bits14FieldsAb => 14,
            MeasuringMode::Bits15Reflector2 | MeasuringMode::Bits15FieldA => 15,
            MeasuringMode::Bits16 | MeasuringMode::Energy => 16,
        }
    }

    /// Mask of the distance bits.
    pub const fn distance_mask(self) -> u16 {
        match self.distance_bits() {
            16 => 0xFFFF,
            n => (1u16 << n) - 1,
        }
    }
}

/// Why 34 bytes are not a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// The block is not 34 bytes long (older firmware returns shorter records, §6.4).
    #[error(
        "configuration block of {0} bytes, expected 34 (older firmware returns shorter records)"
    )]
    Length(usize),
}

/// One contour-evaluation block (L-P, Q-U, V-Z): 5 bytes as stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Contour {
    /// Reference contour (raw byte).
    pub reference: u8,
    /// Positive tolerance (raw byte).
    pub plus_tolerance: u8,
    /// Negative tolerance (raw byte).
    pub minus_tolerance: u8,
    /// Start angle, degrees.
    pub start_deg: u8,
    /// Stop angle, degrees.
    pub stop_deg: u8,
}

/// The 34-byte configuration (part 1) as stored in the LMS EEPROM. Every field keeps its raw
/// byte so that a read-modify-write round-trips exactly; typed views are methods.
///
/// `Default` is the [TL] Table 6-8 example, which is also what the real captured device holds
/// apart from the measuring mode: stop threshold 70h, mode 00h, mm, multiple evaluation 2,
/// restart mode 2, dazzle evaluation 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Config {
    /// Block A: blanking distance, cm.
    pub blanking_cm: u16,
    /// Block B low byte: stop threshold (LMS200/220), mV; unused on LMS2x1/291.
    pub stop_threshold: u8,
    /// Block B high byte: peak threshold / black extension (LMS200) or sensitivity (LMS2x1), code 0…3.
    pub peak_threshold: u8,
    /// Block C: availability flags (bit 0 level 3, bit 1 real-time indices, bit 2 level 2).
    pub availability: u8,
    /// Block D: measuring mode code (see [`MeasuringMode`]).
    pub measuring_mode: u8,
    /// Block E: units code (00 cm, 01 mm).
    pub units: u8,
    /// Block F: temporary field (00/01/02).
    pub temporary_field: u8,
    /// Block G: subtractive fields (00/01).
    pub subtractive_fields: u8,
    /// Block H: multiple evaluation, number of scans (1…125).
    pub multiple_evaluation: u8,
    /// Block I: restart mode (00…06, flags in bits 5-7).
    pub restart_mode: u8,
    /// Block J: restart time (raw).
    pub restart_time: u8,
    /// Block K: multiple evaluation for suppressed objects, scans.
    pub multiple_evaluation_suppressed: u8,
    /// Blocks L-P, Q-U, V-Z: contours A, B and C.
    pub contours: [Contour; 3],
    /// Block A1: pixel-oriented evaluation (00/01).
    pub pixel_oriented: u8,
    /// Block A2: single-measured-value evaluation mode (00/01).
    pub single_value_evaluation: u8,
    /// Block A3: restart times of fields B and C (low, high byte as stored).
    pub restart_times_bc: [u8; 2],
    /// Block A4: multiple evaluation of dazzling, scans.
    pub dazzle_evaluation: u16,
}

/// Availability flag: send real-time indices (77h block C bit 1).
pub const AVAILABILITY_REALTIME_INDICES: u8 = 0x02;

impl Default for Config {
    fn default() -> Self {
        Config {
            blanking_cm: 0,
            stop_threshold: 0x70,
            peak_threshold: 0,
            availability: 0,
            measuring_mode: 0,
            units: 1,
            temporary_field: 0,
            subtractive_fields: 0,
            multiple_evaluation: 2,
            restart_mode: 2,
            restart_time: 0,
            multiple_evaluation_suppressed: 0,
            contours: [Contour::default(); 3],
            pixel_oriented: 0,
            single_value_evaluation: 0,
            restart_times_bc: [0, 0],
            dazzle_evaluation: 2,
        }
    }
}

impl Config {
    /// Parses the 34-byte block.
    pub fn from_bytes(b: &[u8]) -> Result<Self, ConfigError> {
        if b.len() != CONFIG_LEN {
            return Err(ConfigError::Length(b.len()));
        }
        let contour = |o: usize| Contour {
            reference: b[o],
            plus_tolerance: b[o + 1],
            minus_tolerance: b[o + 2],
            start_deg: b[o + 3],
            stop_deg: b[o + 4],
        };
        Ok(Config {
            blanking_cm: u16::from_le_bytes([b[0], b[1]]),
            stop_threshold: b[2],
            peak_threshold: b[3],
            availability: b[4],
            measuring_mode: b[5],
            units: b[6],
            temporary_field: b[7],
            subtractive_fields: b[8],
            multiple_evaluation: b[9],
            restart_mode: b[10],
            restart_time: b[11],
            multiple_evaluation_suppressed: b[12],
            contours: [contour(13), contour(18), contour(23)],
            pixel_oriented: b[28],
            single_value_evaluation: b[29],
            restart_times_bc: [b[30], b[31]],
            dazzle_evaluation: u16::from_le_bytes([b[32], b[33]]),
        })
    }

    /// The 34-byte block as sent in 77h.
    pub fn to_bytes(&self) -> [u8; CONFIG_LEN] {
        let mut b = [0u8; CONFIG_LEN];
        b[0..2].copy_from_slice(&self.blanking_cm.to_le_bytes());
        b[2] = self.stop_threshold;
        b[3] = self.peak_threshold;
        b[4] = self.availability;
        b[5] = self.measuring_mode;
        b[6] = self.units;
        b[7] = self.temporary_field;
        b[8] = self.subtractive_fields;
        b[9] = self.multiple_evaluation;
        b[10] = self.restart_mode;
        b[11] = self.restart_time;
        b[12] = self.multiple_evaluation_suppressed;
        for (i, c) in self.contours.iter().enumerate() {
            let o = 13 + 5 * i;
            b[o..o + 5].copy_from_slice(&[
                c.reference,
                c.plus_tolerance,
                c.minus_tolerance,
                c.start_deg,
                c.stop_deg,
            ]);
        }
        b[28] = self.pixel_oriented;
        b[29] = self.single_value_evaluation;
        b[30..32].copy_from_slice(&self.restart_times_bc);
        b[32..34].copy_from_slice(&self.dazzle_evaluation.to_le_bytes());
        b
    }

    /// The typed measuring mode, `None` for an undefined block D code.
    pub fn mode(&self) -> Option<MeasuringMode> {
        MeasuringMode::from_code(self.measuring_mode)
    }

    /// The typed units, `None` for a reserved block E code.
    pub fn unit(&self) -> Option<Units> {
        Units::from_code(self.units)
    }

    /// Whether measurement telegrams carry real-time indices (block C bit 1).
    pub fn realtime_indices(&self) -> bool {
        self.availability & AVAILABILITY_REALTIME_INDICES != 0
    }
}
