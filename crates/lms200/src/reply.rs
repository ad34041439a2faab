//! Replies of the LMS (`lms200-protocol.md` §5-§7) decoded into typed values.

use crate::command::{Baud, Variant};
use crate::config::{Config, ConfigError, MeasuringMode, Units, CONFIG_LEN};
use crate::frame::{Direction, Telegram};

/// The status byte that ends every reply (§5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StatusByte(pub u8);

/// Severity in status bits 0-2 (§5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Severity {
    /// 0: no error.
    Ok,
    /// 1: information.
    Info,
    /// 2: warning.
    Warning,
    /// 3: error.
    Error,
    /// 4: fatal error.
    Fatal,
    /// 5-7: undefined codes.
    Undefined(u8),
}

impl StatusByte {
    /// Bits 0-2 as a severity.
    pub fn severity(self) -> Severity {
        match self.0 & 0x07 {
            0 => Severity::Ok,
            1 => Severity::Info,
            2 => Severity::Warning,
            3 => Severity::Error,
            4 => Severity::Fatal,
            n => Severity::Undefined(n),
        }
    }
    /// Bits 3-4: data source (`2` = LMS type 6, `3` = special device).
    pub fn data_source(self) -> u8 {
        (self.0 >> 3) & 0x03
    }
    /// Bit 5: level of the RESTART input.
    pub fn restart_input_high(self) -> bool {
        self.0 & 0x20 != 0
    }
    /// Bit 6: implausible measured values.
    pub fn implausible(self) -> bool {
        self.0 & 0x40 != 0
    }
    /// Bit 7: front-window pollution.
    pub fn pollution(self) -> bool {
        self.0 & 0x80 != 0
    }
    /// Severity error or fatal: the device should be reported faulty (§9.5).
    pub fn is_faulty(self) -> bool {
        matches!(self.severity(), Severity::Error | Severity::Fatal)
    }
}

/// Why a CRC-valid telegram is not a well-formed reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ReplyError {
    /// The telegram was parsed as a request.
    #[error("not a reply telegram")]
    NotAReply,
    /// The data length is wrong for the reply code.
    #[error("reply {code:02X}h with {len} data bytes")]
    Length {
        /// Reply code.
        code: u8,
        /// Data bytes (without code and status).
        len: usize,
    },
    /// B0h-style INFO word disagrees with the data length.
    #[error("measured values: INFO announces {announced} values, {len} data bytes present")]
    ValueCount {
        /// Values announced by the INFO word.
        announced: usize,
        /// Data bytes present.
        len: usize,
    },
    /// Reserved units code in an INFO word (bits 14-15 = `1x`).
    #[error("reserved units in INFO word {0:04X}h")]
    ReservedUnits(u16),
    /// The configuration block is malformed.
    #[error("malformed configuration reply")]
    Config(#[source] ConfigError),
}

/// The interlaced partial-scan index (INFO bits 11-12, when bit 13 is set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PartialScan {
    /// x.00° raster.
    Deg00,
    /// x.25° raster.
    Deg25,
    /// x.50° raster.
    Deg50,
    /// x.75° raster.
    Deg75,
}

impl PartialScan {
    /// Angular offset of the raster, degrees.
    pub fn offset_deg(self) -> f64 {
        match self {
            PartialScan::Deg00 => 0.0,
            PartialScan::Deg25 => 0.25,
            PartialScan::Deg50 => 0.5,
            PartialScan::Deg75 => 0.75,
        }
    }
}

/// The INFO word of measured-value telegrams (§7.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Info(pub u16);

impl Info {
    /// Number of values, bits 0-9.
    pub fn count(self) -> usize {
        (self.0 & 0x03FF) as usize
    }
    /// Units from bits 14-15 (`1x` reserved → error).
    pub fn units(self) -> Result<Units, ReplyError> {
        match self.0 >> 14 {
            0 => Ok(Units::Centimetres),
            1 => Ok(Units::Millimetres),
            _ => Err(ReplyError::ReservedUnits(self.0)),
        }
    }
    /// Partial scan (bit 13) and its raster (bits 11-12); `None` for a complete scan.
    pub fn partial(self) -> Option<PartialScan> {
        if self.0 & 0x2000 == 0 {
            return None;
        }
        Some(match (self.0 >> 11) & 0x03 {
            0 => PartialScan::Deg00,
            1 => PartialScan::Deg25,
            2 => PartialScan::Deg50,
            _ => PartialScan::Deg75,
        })
    }
}

/// An invalid reading: the masked value is an error code (§7.4; any value ≥ `…F7h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorCode {
    /// `…FFFh`: no echo (nothing in range).
    NoEcho,
    /// `…FFEh`: dazzling.
    Dazzling,
    /// `…FFDh`: operation overflow.
    OperationOverflow,
    /// `…FFBh`: signal-to-noise ratio too small.
    LowSignalToNoise,
    /// `…FFAh`: error reading channel 1.
    ChannelError,
    /// `…FF7h`: measured value above the maximum.
    OutOfRange,
    /// `…FF8h`, `…FF9h`, `…FFCh`: codes the listing does not name (offset below the mask).
    Unnamed(u16),
}

/// Flag bits above the distance bits, interpreted per measuring mode (§7.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ValueFlags {
    /// Object in field A.
    pub field_a: bool,
    /// Object in field B.
    pub field_b: bool,
    /// Object in field C (mode 02h).
    pub field_c: bool,
    /// Dazzle bit (mode 00h).
    pub dazzle: bool,
    /// Reflector level (modes 01h: 0-7, 03h: 0-3, 05h: 0-1); `None` in other modes.
    pub reflector: Option<u8>,
}

/// One decoded value word.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Value {
    /// The word as received.
    pub raw: u16,
    /// The masked distance, in raw units (cm or mm), or the error code.
    pub distance: Result<u16, ErrorCode>,
    /// The flag bits.
    pub flags: ValueFlags,
}

impl Value {
    /// Decodes a word for a measuring mode.
    pub fn decode(raw: u16, mode: MeasuringMode) -> Value {
        let mask = mode.distance_mask();
        let d = raw & mask;
        let hi = (raw as u32) >> mode.distance_bits();
        let distance = if mode == MeasuringMode::Energy || d < mask - 8 {
            Ok(d)
        } else {
            Err(match mask - d {
                0 => ErrorCode::NoEcho,
                1 => ErrorCode::Dazzling,
                2 => ErrorCode::OperationOverflow,
                4 => ErrorCode::LowSignalToNoise,
                5 => ErrorCode::ChannelError,
                8 => ErrorCode::OutOfRange,
                k => ErrorCode::Unnamed(k),
            })
        };
        let bit = |i: u32| hi & (1 << i) != 0;
        let flags = match mode {
            MeasuringMode::Bits13FieldsAbDazzle => ValueFlags {
                field_a: bit(0),
                field_b: bit(1),
                dazzle: bit(2),
                ..ValueFlags::default()
            },
            MeasuringMode::Bits13FieldsAbc => ValueFlags {
                field_a: bit(0),
                field_b: bit(1),
                field_c: bit(2),
                ..ValueFlags::default()
            },
            MeasuringMode::Bits14FieldsAb => ValueFlags {
                field_a: bit(0),
                field_b: bit(1),
                ..ValueFlags::default()
            },
            MeasuringMode::Bits15FieldA => ValueFlags {
                field_a: bit(0),
                ..ValueFlags::default()
            },
            MeasuringMode::Bits13Reflector8
            | MeasuringMode::Bits14Reflector4
            | MeasuringMode::Bits15Reflector2 => ValueFlags {
                reflector: Some(hi as u8),
                ..ValueFlags::default()
            },
            MeasuringMode::Bits16 | MeasuringMode::Energy => ValueFlags::default(),
        };
        Value {
            raw,
            distance,
            flags,
        }
    }

    /// The distance in metres for `units`, or the error code.
    pub fn metres(&self, units: Units) -> Result<f64, ErrorCode> {
        self.distance.map(|d| d as f64 * units.metres_per_unit())
    }
}

/// A B0h measured-values telegram (§7.1), borrowing the value bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeasuredValues<'a> {
    /// The INFO word.
    pub info: Info,
    /// Units of the values.
    pub units: Units,
    /// `Some` for an interlaced partial scan.
    pub partial: Option<PartialScan>,
    /// Real-time indices (scan index, telegram index; each mod 256) when 77h block C bit 1 is on.
    pub realtime: Option<(u8, u8)>,
    words: &'a [u8],
}

impl<'a> MeasuredValues<'a> {
    /// Parses the data of a B0h (after the code, without status). The presence of real-time
    /// indices is inferred from the length: LEN = 4 + 2N, or 6 + 2N with indices.
    pub fn parse(d: &'a [u8]) -> Result<Self, ReplyError> {
        if d.len() < 2 {
            return Err(ReplyError::Length {
                code: 0xB0,
                len: d.len(),
            });
        }
        let info = Info(u16::from_le_bytes([d[0], d[1]]));
        let n = info.count();
        let realtime = if d.len() == 2 + 2 * n {
            None
        } else if d.len() == 4 + 2 * n {
            Some((d[2 + 2 * n], d[3 + 2 * n]))
        } else {
            return Err(ReplyError::ValueCount {
                announced: n,
                len: d.len(),
            });
        };
        Ok(MeasuredValues {
            info,
            units: info.units()?,
            partial: info.partial(),
            realtime,
            words: &d[2..2 + 2 * n],
        })
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        self.words.len() / 2
    }

    /// Whether there are no values.
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// The raw value words, in ascending angle order.
    pub fn raw(&self) -> impl ExactSizeIterator<Item = u16> + 'a {
        self.words
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
    }

    /// Writes the raw words into `out` (up to its length); returns the count written.
    pub fn copy_raw(&self, out: &mut [u16]) -> usize {
        let mut k = 0;
        for (o, w) in out.iter_mut().zip(self.raw()) {
            *o = w;
            k += 1;
        }
        k
    }

    /// The values decoded for a measuring mode (read it with 74h: the INFO word does not carry it).
    pub fn values(&self, mode: MeasuringMode) -> impl ExactSizeIterator<Item = Value> + 'a {
        self.raw().map(move |w| Value::decode(w, mode))
    }
}

/// The B1h status (§6.5). Offsets are payload offsets with B1h at 0, as in the spec table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LmsStatus<'a> {
    raw: &'a [u8],
}

/// B1h data bytes (without code and status).
pub const STATUS_DATA_LEN: usize = 152;

impl<'a> LmsStatus<'a> {
    fn byte(&self, idx: usize) -> u8 {
        self.raw[idx - 1]
    }
    fn word(&self, idx: usize) -> u16 {
        u16::from_le_bytes([self.raw[idx - 1], self.raw[idx]])
    }
    /// idx 1-7: software version, ASCII (e.g. `V02.19 `).
    pub fn software_version(&self) -> &'a [u8] {
        &self.raw[0..7]
    }
    /// idx 8: operating mode (00 installation, 25h on request, 24h streaming…).
    pub fn operating_mode(&self) -> u8 {
        self.byte(8)
    }
    /// idx 9: status (non-zero = defective).
    pub fn device_status(&self) -> u8 {
        self.byte(9)
    }
    /// idx 10-17: 8 ASCII bytes, probably the serial number (❓ §6.5, erratum 10).
    pub fn serial(&self) -> &'a [u8] {
        &self.raw[9..17]
    }
    /// idx 18: variant type (00 standard type 6, 01 special).
    pub fn variant_type(&self) -> u8 {
        self.byte(18)
    }
    /// idx 19-34: 8 pollution values (raw words).
    pub fn pollution(&self) -> [u16; 8] {
        core::array::from_fn(|i| self.word(19 + 2 * i))
    }
    /// idx 67-68: µs per 1/90 mirror revolution (148 → 13.32 ms per revolution).
    pub fn motor_us_per_90th(&self) -> u16 {
        self.word(67)
    }
    /// idx 102: measuring mode code.
    pub fn measuring_mode(&self) -> u8 {
        self.byte(102)
    }
    /// idx 107-108: scan angle, degrees.
    pub fn angle_deg(&self) -> u16 {
        self.word(107)
    }
    /// idx 109-110: angular resolution, 1/100 degree.
    pub fn resolution_cdeg(&self) -> u16 {
        self.word(109)
    }
    /// The variant from idx 107-110, if it is one of the documented ones.
    pub fn variant(&self) -> Option<Variant> {
        Variant::from_words(self.angle_deg(), self.resolution_cdeg())
    }
    /// idx 111: restart mode.
    pub fn restart_mode(&self) -> u8 {
        self.byte(111)
    }
    /// idx 116-117: baud code (8001h 500k, 8019h 38400, 8033h 19200, 8067h 9600).
    pub fn baud_code(&self) -> u16 {
        self.word(116)
    }
    /// The current baud from idx 116-117.
    pub fn baud(&self) -> Option<Baud> {
        Baud::from_status_code(self.baud_code())
    }
    /// idx 118: evaluation number.
    pub fn evaluation_number(&self) -> u8 {
        self.byte(118)
    }
    /// idx 119: permanent baud (00 = 9600 at power-on, 01 = keep).
    pub fn permanent_baud(&self) -> u8 {
        self.byte(119)
    }
    /// idx 120: LMS address (0…127).
    pub fn address(&self) -> u8 {
        self.byte(120)
    }
    /// idx 121: active field set.
    pub fn field_set(&self) -> u8 {
        self.byte(121)
    }
    /// idx 122: units code (0 cm, 1 mm).
    pub fn units(&self) -> Option<Units> {
        Units::from_code(self.byte(122))
    }
    /// idx 123: laser on (1) or off (0).
    pub fn laser_on(&self) -> bool {
        self.byte(123) != 0
    }
    /// idx 124-130: boot PROM version, ASCII.
    pub fn boot_version(&self) -> &'a [u8] {
        &self.raw[123..130]
    }
    /// All 152 data bytes (idx 1-152).
    pub fn as_bytes(&self) -> &'a [u8] {
        self.raw
    }
}

/// One B2h entry (§6.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ErrorEntry {
    /// Type 0 ok … 4 fatal (bit 7 cleared).
    pub kind: u8,
    /// Bit 7 of the type: the error is no longer relevant (historic).
    pub historic: bool,
    /// Error number ([TL] Table 10-18).
    pub number: u8,
}

/// A decoded reply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reply<'a> {
    /// 90h: power-on string (ASCII), sent unsolicited after power-on or reset.
    PowerOn(&'a [u8]),
    /// 91h: reset acknowledged.
    ResetAck,
    /// 92h: incorrect command (not acceptable in the current state).
    IncorrectCommand,
    /// A0h: mode change result (00 ok, 01 refused: wrong password or fault, 02 fault per [GBX]).
    ModeChange {
        /// The result byte.
        result: u8,
    },
    /// B0h: measured values.
    Values(MeasuredValues<'a>),
    /// B1h: status.
    Status(LmsStatus<'a>),
    /// B2h: list of (type, number) pairs, borrowed; see [`Reply::error_entries`].
    Errors(&'a [u8]),
    /// B5h: operating hours (2 h steps) and switch-on count.
    OperatingCounters {
        /// Operating hours counter (raw, in 2 h steps).
        hours_2h: u16,
        /// Number of switch-ons.
        switch_ons: u16,
    },
    /// BAh: type string, ASCII (e.g. `LMS200;S18063;V02.19 `).
    Type(&'a [u8]),
    /// BBh: variant switch result.
    Variant {
        /// 01 accepted, 00 refused.
        accepted: bool,
        /// Echoed field of view, degrees.
        angle_deg: u16,
        /// Echoed resolution, 1/100 degree.
        resolution_cdeg: u16,
    },
    /// F4h: the configuration in force.
    Config(Config),
    /// F7h: configuration write result and the configuration in force.
    ConfigWritten {
        /// 01 accepted (activated), 00 rejected.
        accepted: bool,
        /// The configuration now in force.
        config: Config,
    },
    /// Any other reply code, undecoded data (B6h, B7h, BEh, E6h, F5h, F6h, FBh, FCh…).
    Other {
        /// Reply code.
        code: u8,
        /// Data bytes.
        data: &'a [u8],
    },
}

/// A reply telegram: the decoded reply plus its address and status byte.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplyTelegram<'a> {
    /// LMS address (0…127).
    pub lms_address: u8,
    /// The status byte.
    pub status: StatusByte,
    /// The reply.
    pub reply: Reply<'a>,
}

impl<'a> Reply<'a> {
    /// Decodes a CRC-checked reply telegram.
    pub fn parse(t: &Telegram<'a>) -> Result<ReplyTelegram<'a>, ReplyError> {
        let status = match (t.direction(), t.status()) {
            (Direction::Reply, Some(s)) => StatusByte(s),
            _ => return Err(ReplyError::NotAReply),
        };
        Ok(ReplyTelegram {
            lms_address: t.lms_address(),
            status,
            reply: Self::parse_data(t.code(), t.data())?,
        })
    }

    /// Decodes reply `code` with data `d` (after the code, without the status byte).
    pub fn parse_data(code: u8, d: &'a [u8]) -> Result<Reply<'a>, ReplyError> {
        let bad = ReplyError::Length { code, len: d.len() };
        let need = |n: usize| if d.len() == n { Ok(()) } else { Err(bad) };
        let w = |i: usize| u16::from_le_bytes([d[i], d[i + 1]]);
        Ok(match code {
            0x90 => Reply::PowerOn(d),
            0x91 => need(0).map(|_| Reply::ResetAck)?,
            0x92 => need(0).map(|_| Reply::IncorrectCommand)?,
            0xA0 => need(1).map(|_| Reply::ModeChange { result: d[0] })?,
            0xB0 => Reply::Values(MeasuredValues::parse(d)?),
            0xB1 => {
                need(STATUS_DATA_LEN)?;
                Reply::Status(LmsStatus { raw: d })
            }
            0xB2 => {
                if d.len() % 2 != 0 {
                    return Err(bad);
                }
                Reply::Errors(d)
            }
            0xB5 => {
                need(4)?;
                Reply::OperatingCounters {
                    hours_2h: w(0),
                    switch_ons: w(2),
                }
            }
            0xBA => Reply::Type(d),
            0xBB => {
                need(5)?;
                Reply::Variant {
                    accepted: d[0] == 1,
                    angle_deg: w(1),
                    resolution_cdeg: w(3),
                }
            }
            0xF4 => Reply::Config(Config::from_bytes(d).map_err(ReplyError::Config)?),
            0xF7 => {
                if d.len() != 1 + CONFIG_LEN {
                    return Err(bad);
                }
                Reply::ConfigWritten {
                    accepted: d[0] == 1,
                    config: Config::from_bytes(&d[1..]).map_err(ReplyError::Config)?,
                }
            }
            _ => Reply::Other { code, data: d },
        })
    }

    /// The B2h entries (empty for other replies).
    pub fn error_entries(&self) -> impl Iterator<Item = ErrorEntry> + 'a {
        let d: &'a [u8] = match self {
            Reply::Errors(d) => d,
            _ => &[],
        };
        d.chunks_exact(2).map(|c| ErrorEntry {
            kind: c[0] & 0x7F,
            historic: c[0] & 0x80 != 0,
            number: c[1],
        })
    }

    /// The variant of a BBh reply, if it is a documented one.
    pub fn variant(&self) -> Option<Variant> {
        match self {
            Reply::Variant {
                angle_deg,
                resolution_cdeg,
                ..
            } => Variant::from_words(*angle_deg, *resolution_cdeg),
            _ => None,
        }
    }
}

/// Whether `len` (the LEN field) is possible for reply `code`; used by the decoder to reject
/// false headers early (§9.3). Unknown codes ≥ 80h accept any LEN in 2…812.
pub fn plausible_reply_len(code: u8, len: usize) -> bool {
    match code {
        0x00..=0x7F => false,
        0x91 | 0x92 => len == 2,
        0xA0 => len == 3,
        // INFO + N words (+2 indices): LEN = 4 + 2N (+2), N ≤ 401 (and ≤ 1023 by the mask).
        0xB0 => len >= 4 && len % 2 == 0 && len <= 808,
        0xB1 => len == STATUS_DATA_LEN + 2,
        0xB2 => len % 2 == 0,
        0xB5 => len == 6,
        0xBB => len == 7,
        0xF4 => len == CONFIG_LEN + 2,
        0xF7 => len == CONFIG_LEN + 3,
        _ => (2..=crate::frame::MAX_LEN).contains(&len),
    }
}
