//! Host commands (`lms200-protocol.md` §6): typed values, encoding, and parsing (for the emulator).

use crate::config::{Config, CONFIG_LEN};
use crate::frame::{Encoded, FrameError, Telegram};
use core::fmt;

/// The default installation password, ASCII `SICK_LMS` (§6.2).
pub const DEFAULT_PASSWORD: [u8; 8] = *b"SICK_LMS";

/// Serial line rates of the LMS (§1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Baud {
    /// 9600 bit/s, the power-on default.
    B9600,
    /// 19200 bit/s.
    B19200,
    /// 38400 bit/s.
    B38400,
    /// 500 000 bit/s (RS-422 only).
    B500000,
}

impl Baud {
    /// All rates, in the probing order of §9.2 after the desired one: 9600, 38400, 19200, 500k.
    pub const ALL: [Baud; 4] = [Baud::B9600, Baud::B38400, Baud::B19200, Baud::B500000];

    /// Bits per second.
    pub const fn bits_per_second(self) -> u32 {
        match self {
            Baud::B9600 => 9600,
            Baud::B19200 => 19200,
            Baud::B38400 => 38400,
            Baud::B500000 => 500_000,
        }
    }

    /// From bits per second.
    pub const fn from_bits_per_second(bps: u32) -> Option<Self> {
        match bps {
            9600 => Some(Baud::B9600),
            19200 => Some(Baud::B19200),
            38400 => Some(Baud::B38400),
            500_000 => Some(Baud::B500000),
            _ => None,
        }
    }

    /// The 20h sub-command that selects this rate (40h, 41h, 42h, 48h).
    pub const fn mode_code(self) -> u8 {
        match self {
            Baud::B38400 => 0x40,
            Baud::B19200 => 0x41,
            Baud::B9600 => 0x42,
            Baud::B500000 => 0x48,
        }
    }

    /// The code in B1h idx 116-117 (§6.5): 8067h, 8033h, 8019h, 8001h.
    pub const fn status_code(self) -> u16 {
        match self {
            Baud::B9600 => 0x8067,
            Baud::B19200 => 0x8033,
            Baud::B38400 => 0x8019,
            Baud::B500000 => 0x8001,
        }
    }

    /// From the B1h baud code.
    pub const fn from_status_code(code: u16) -> Option<Self> {
        match code {
            0x8067 => Some(Baud::B9600),
            0x8033 => Some(Baud::B19200),
            0x8019 => Some(Baud::B38400),
            0x8001 => Some(Baud::B500000),
            _ => None,
        }
    }
}

/// Angular field of view of a variant (3Bh).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScanAngle {
    /// 100° (40°…140° of the 180° field).
    Deg100,
    /// 180° (0°…180°).
    Deg180,
}

/// Angular resolution of a variant (3Bh).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Resolution {
    /// 1°.
    Deg1,
    /// 0.5°.
    Half,
    /// 0.25°.
    Quarter,
}

/// A variant: field of view and resolution (§7.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Variant {
    /// Field of view.
    pub angle: ScanAngle,
    /// Angular step between values.
    pub resolution: Resolution,
}

impl Default for Variant {
    /// 180°/0.5°, the LMS default (§7.2).
    fn default() -> Self {
        Variant {
            angle: ScanAngle::Deg180,
            resolution: Resolution::Half,
        }
    }
}

impl Variant {
    /// Field of view, degrees (100 or 180).
    pub const fn angle_deg(&self) -> u16 {
        match self.angle {
            ScanAngle::Deg100 => 100,
            ScanAngle::Deg180 => 180,
        }
    }

    /// Resolution, 1/100 degree (100, 50, 25).
    pub const fn resolution_cdeg(&self) -> u16 {
        match self.resolution {
            Resolution::Deg1 => 100,
            Resolution::Half => 50,
            Resolution::Quarter => 25,
        }
    }

    /// From the 3Bh words (degrees, 1/100 degree).
    pub const fn from_words(angle_deg: u16, resolution_cdeg: u16) -> Option<Self> {
        let angle = match angle_deg {
            100 => ScanAngle::Deg100,
            180 => ScanAngle::Deg180,
            _ => return None,
        };
        let resolution = match resolution_cdeg {
            100 => Resolution::Deg1,
            50 => Resolution::Half,
            25 => Resolution::Quarter,
            _ => return None,
        };
        Some(Variant { angle, resolution })
    }

    /// Whether the LMS offers it: all but 180°/0.25° (§7.2; only via interlaced partial scans).
    pub const fn is_standard(&self) -> bool {
        !matches!(
            (self.angle, self.resolution),
            (ScanAngle::Deg180, Resolution::Quarter)
        )
    }

    /// Values per complete scan: 181, 361, 101, 201, 401 (721 for the non-standard 180°/0.25°).
    pub const fn values(&self) -> usize {
        (self.angle_deg() as usize * 100) / self.resolution_cdeg() as usize + 1
    }

    /// First angle in the LMS frame, degrees (0 or 40).
    pub const fn first_angle_deg(&self) -> f64 {
        match self.angle {
            ScanAngle::Deg100 => 40.0,
            ScanAngle::Deg180 => 0.0,
        }
    }

    /// Mirror revolutions per complete scan (1, 2, 4), each 13.32 ms (§8.1).
    pub const fn revolutions(&self) -> u32 {
        match self.resolution {
            Resolution::Deg1 => 1,
            Resolution::Half => 2,
            Resolution::Quarter => 4,
        }
    }
}

/// Sub-commands of 20h (§6.2). One per telegram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeRequest {
    /// 00h: installation mode, with the 8-byte password.
    Installation {
        /// The password (default [`DEFAULT_PASSWORD`]).
        password: [u8; 8],
    },
    /// 10h: diagnostic mode.
    Diagnostic,
    /// 20h: stream the minimum value per segment.
    MinPerSegment,
    /// 21h: minimum per segment when an object is in the field.
    MinPerSegmentOnObject,
    /// 22h: minimum vertical distance, continuous.
    MinVertical,
    /// 23h: minimum vertical distance, on object.
    MinVerticalOnObject,
    /// 24h: continuously output all values of every scan (B0h).
    StreamAll,
    /// 25h: output values only on request (30h); the default; also stops streaming.
    OnRequest,
    /// 26h: stream means of `n` scans (2…250).
    StreamMeans(u8),
    /// 27h: stream a sub-range (values `start`…`end`, 1…401; bit 15 of start = direct output).
    StreamSubRange {
        /// First value index (1-based, bit 15 = direct output).
        start: u16,
        /// Last value index (1-based).
        end: u16,
    },
    /// 28h: stream the mean of a sub-range. Sent with a BYTE `n` as [STB] does (the listing
    /// prints a WORD; ❓ §6.2).
    StreamMeanSubRange {
        /// Number of scans averaged.
        n: u8,
        /// First value index.
        start: u16,
        /// Last value index.
        end: u16,
    },
    /// 29h: stream values with field values (BEh).
    StreamWithFields {
        /// First value index.
        start: u16,
        /// Last value index.
        end: u16,
    },
    /// 2Ah: stream partial scans (interlaced).
    StreamPartial,
    /// 2Eh: navigation data records.
    Navigation,
    /// 30h: test the installation password (monitoring stays active).
    TestPassword {
        /// The password to test.
        password: [u8; 8],
    },
    /// 40h/41h/42h/48h: set the line rate. A0h arrives at the **old** rate.
    SetBaud(Baud),
    /// Any other sub-command with raw parameters (2Bh, 2Ch, 50h…), at most 16 bytes.
    Other {
        /// Sub-command byte.
        sub: u8,
        /// Parameter bytes (first `len` used).
        params: [u8; 16],
        /// Number of parameter bytes.
        len: u8,
    },
}

/// A host command (§6.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// 10h: initialise and reset (answered by 91h, then 90h).
    Reset,
    /// 20h: switch operating mode or baud.
    SetMode(ModeRequest),
    /// 30h: request measured values, with the mode byte (§6.3: 01 all values, 08 partial scan…).
    RequestValues(u8),
    /// 31h: request the status (B1h).
    Status,
    /// 32h: request the error/test messages (B2h).
    Errors,
    /// 35h: operating data counters (B5h).
    OperatingCounters,
    /// 36h: mean of `n` scans (2…250).
    MeanValues(u8),
    /// 37h: measured-value sub-range (first, last; 1…401; bit 15 of first = direct output).
    SubRange {
        /// First value index.
        first: u16,
        /// Last value index.
        last: u16,
    },
    /// 3Ah: request the type string (BAh).
    Type,
    /// 3Bh: switch variant (BBh).
    SetVariant(Variant),
    /// 3Eh: measured values with field values (≤ 100 values).
    ValuesWithFields {
        /// First value index.
        first: u16,
        /// Last value index.
        last: u16,
    },
    /// 66h: permanent baud / type (00 9600 at power-on, 01 keep the current baud, 02 keep the type).
    Permanent(u8),
    /// 74h: request the configuration (F4h).
    ReadConfig,
    /// 75h: values with reflectivity for up to 5 ranges.
    Reflectivity {
        /// (start, end) of each range; the first `count` are used.
        ranges: [(u16, u16); 5],
        /// Number of ranges, 1…5.
        count: u8,
    },
    /// 76h: Cartesian sub-range (≤ 200 values).
    Cartesian {
        /// First value index.
        first: u16,
        /// Last value index.
        last: u16,
    },
    /// 77h: write the configuration (EEPROM; installation mode only).
    WriteConfig(Config),
    /// 7Bh: request configuration part 2.
    ReadConfig2,
    /// 7Ch: write configuration part 2 (up to 84 bytes, mostly reserved 0).
    WriteConfig2 {
        /// The bytes (first `len` used).
        data: [u8; 84],
        /// Number of bytes used.
        len: u8,
    },
    /// Any other command code with raw data (at most 32 bytes).
    Other {
        /// Command byte (`00h`…`7Fh`).
        code: u8,
        /// Data bytes (first `len` used).
        data: [u8; 32],
        /// Number of data bytes.
        len: u8,
    },
}

/// Why a request telegram is not a valid command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    /// The data length does not fit the command.
    #[error("command {code:02X}h with {len} data bytes")]
    Length {
        /// Command code.
        code: u8,
        /// Data bytes received.
        len: usize,
    },
    /// A parameter is out of its documented domain.
    #[error("bad parameter for command {code:02X}h")]
    Parameter {
        /// Command code.
        code: u8,
    },
    /// Framing error while encoding.
    #[error("cannot frame the command")]
    Frame(#[source] FrameError),
}

fn word(d: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([d[i], d[i + 1]])
}

fn put_words(out: &mut [u8], words: &[u16]) -> usize {
    for (i, w) in words.iter().enumerate() {
        out[2 * i..2 * i + 2].copy_from_slice(&w.to_le_bytes());
    }
    2 * words.len()
}

impl ModeRequest {
    /// The sub-command byte.
    pub const fn sub(&self) -> u8 {
        match self {
            ModeRequest::Installation { .. } => 0x00,
            ModeRequest::Diagnostic => 0x10,
            ModeRequest::MinPerSegment => 0x20,
            ModeRequest::MinPerSegmentOnObject => 0x21,
            ModeRequest::MinVertical => 0x22,
            ModeRequest::MinVerticalOnObject => 0x23,
            ModeRequest::StreamAll => 0x24,
            ModeRequest::OnRequest => 0x25,
            ModeRequest::StreamMeans(_) => 0x26,
            ModeRequest::StreamSubRange { .. } => 0x27,
            ModeRequest::StreamMeanSubRange { .. } => 0x28,
            ModeRequest::StreamWithFields { .. } => 0x29,
            ModeRequest::StreamPartial => 0x2A,
            ModeRequest::Navigation => 0x2E,
            ModeRequest::TestPassword { .. } => 0x30,
            ModeRequest::SetBaud(b) => b.mode_code(),
            ModeRequest::Other { sub, .. } => *sub,
        }
    }

    /// Writes sub-command + parameters into `out`; returns the byte count.
    fn write(&self, out: &mut [u8]) -> usize {
        out[0] = self.sub();
        let p = &mut out[1..];
        1 + match self {
            ModeRequest::Installation { password } | ModeRequest::TestPassword { password } => {
                p[..8].copy_from_slice(password);
                8
            }
            ModeRequest::StreamMeans(n) => {
                p[0] = *n;
                1
            }
            ModeRequest::StreamSubRange { start, end }
            | ModeRequest::StreamWithFields { start, end } => put_words(p, &[*start, *end]),
            ModeRequest::StreamMeanSubRange { n, start, end } => {
                p[0] = *n;
                1 + put_words(&mut p[1..], &[*start, *end])
            }
            ModeRequest::Other { params, len, .. } => {
                let n = *len as usize;
                p[..n].copy_from_slice(&params[..n]);
                n
            }
            _ => 0,
        }
    }

    /// Parses the data of a 20h telegram (sub-command first).
    pub fn parse(d: &[u8]) -> Result<Self, CommandError> {
        let bad = CommandError::Length {
            code: 0x20,
            len: d.len(),
        };
        let (&sub, p) = d.split_first().ok_or(bad)?;
        let need = |n: usize| if p.len() == n { Ok(()) } else { Err(bad) };
        let pw = |p: &[u8]| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&p[..8]);
            a
        };
        Ok(match sub {
            0x00 => {
                need(8)?;
                ModeRequest::Installation { password: pw(p) }
            }
            0x30 => {
                need(8)?;
                ModeRequest::TestPassword { password: pw(p) }
            }
            0x10 | 0x20..=0x25 | 0x2A | 0x2E | 0x40 | 0x41 | 0x42 | 0x48 => {
                need(0)?;
                match sub {
                    0x10 => ModeRequest::Diagnostic,
                    0x20 => ModeRequest::MinPerSegment,
                    0x21 => ModeRequest::MinPerSegmentOnObject,
                    0x22 => ModeRequest::MinVertical,
                    0x23 => ModeRequest::MinVerticalOnObject,
                    0x24 => ModeRequest::StreamAll,
                    0x25 => ModeRequest::OnRequest,
                    0x2A => ModeRequest::StreamPartial,
                    0x2E => ModeRequest::Navigation,
                    0x40 => ModeRequest::SetBaud(Baud::B38400),
                    0x41 => ModeRequest::SetBaud(Baud::B19200),
                    0x42 => ModeRequest::SetBaud(Baud::B9600),
                    _ => ModeRequest::SetBaud(Baud::B500000),
                }
            }
            0x26 => {
                need(1)?;
                ModeRequest::StreamMeans(p[0])
            }
            0x27 | 0x29 => {
                need(4)?;
                let (start, end) = (word(p, 0), word(p, 2));
                if sub == 0x27 {
                    ModeRequest::StreamSubRange { start, end }
                } else {
                    ModeRequest::StreamWithFields { start, end }
                }
            }
            0x28 => {
                need(5)?;
                ModeRequest::StreamMeanSubRange {
                    n: p[0],
                    start: word(p, 1),
                    end: word(p, 3),
                }
            }
            _ => {
                if p.len() > 16 {
                    return Err(bad);
                }
                let mut params = [0u8; 16];
                params[..p.len()].copy_from_slice(p);
                ModeRequest::Other {
                    sub,
                    params,
                    len: p.len() as u8,
                }
            }
        })
    }
}

impl Command {
    /// The command byte.
    pub const fn code(&self) -> u8 {
        match self {
            Command::Reset => 0x10,
            Command::SetMode(_) => 0x20,
            Command::RequestValues(_) => 0x30,
            Command::Status => 0x31,
            Command::Errors => 0x32,
            Command::OperatingCounters => 0x35,
            Command::MeanValues(_) => 0x36,
            Command::SubRange { .. } => 0x37,
            Command::Type => 0x3A,
            Command::SetVariant(_) => 0x3B,
            Command::ValuesWithFields { .. } => 0x3E,
            Command::Permanent(_) => 0x66,
            Command::ReadConfig => 0x74,
            Command::Reflectivity { .. } => 0x75,
            Command::Cartesian { .. } => 0x76,
            Command::WriteConfig(_) => 0x77,
            Command::ReadConfig2 => 0x7B,
            Command::WriteConfig2 { .. } => 0x7C,
            Command::Other { code, .. } => *code,
        }
    }

    /// The reply code the LMS answers with: code + 80h, except 10h (91h, then 90h).
    pub const fn reply_code(&self) -> u8 {
        match self {
            Command::Reset => 0x91,
            _ => self.code() | 0x80,
        }
    }

    /// Writes the data bytes (after the command byte) into `out` (≥ 84 bytes); returns the count.
    pub fn write_data(&self, out: &mut [u8; 96]) -> usize {
        match self {
            Command::SetMode(m) => m.write(out),
            Command::RequestValues(b) | Command::MeanValues(b) | Command::Permanent(b) => {
                out[0] = *b;
                1
            }
            Command::SubRange { first, last }
            | Command::ValuesWithFields { first, last }
            | Command::Cartesian { first, last } => put_words(out, &[*first, *last]),
            Command::SetVariant(v) => put_words(out, &[v.angle_deg(), v.resolution_cdeg()]),
            Command::Reflectivity { ranges, count } => {
                let n = (*count as usize).min(5);
                let mut k = put_words(out, &[n as u16]);
                for (s, e) in &ranges[..n] {
                    k += put_words(&mut out[k..], &[*s, *e]);
                }
                k
            }
            Command::WriteConfig(c) => {
                out[..CONFIG_LEN].copy_from_slice(&c.to_bytes());
                CONFIG_LEN
            }
            Command::WriteConfig2 { data, len } => {
                let n = (*len as usize).min(84);
                out[..n].copy_from_slice(&data[..n]);
                n
            }
            Command::Other { data, len, .. } => {
                let n = (*len as usize).min(32);
                out[..n].copy_from_slice(&data[..n]);
                n
            }
            Command::Reset
            | Command::Status
            | Command::Errors
            | Command::OperatingCounters
            | Command::Type
            | Command::ReadConfig
            | Command::ReadConfig2 => 0,
        }
    }

    /// The telegram for an LMS at `address` (0 = broadcast, every shipped unit).
    pub fn encode(&self, address: u8) -> Encoded {
        let mut data = [0u8; 96];
        let n = self.write_data(&mut data);
        // At most 85 bytes of LEN: always below MAX_LEN.
        Encoded::new(address & 0x7F, self.code(), &data[..n], None)
            .unwrap_or_else(|_| unreachable!("host commands are at most 91 bytes"))
    }

    /// Parses a request telegram (the emulator's side).
    pub fn parse(t: &Telegram<'_>) -> Result<Self, CommandError> {
        let code = t.code();
        let d = t.data();
        let bad = CommandError::Length { code, len: d.len() };
        let need = |n: usize| if d.len() == n { Ok(()) } else { Err(bad) };
        Ok(match code {
            0x10 => need(0).map(|_| Command::Reset)?,
            0x20 => Command::SetMode(ModeRequest::parse(d)?),
            0x30 => need(1).map(|_| Command::RequestValues(d[0]))?,
            0x31 => need(0).map(|_| Command::Status)?,
            0x32 => need(0).map(|_| Command::Errors)?,
            // [TL] Table 7-40 shows a WORD, its example none (❓ §6.1): the WORD form parses as
            // `Other` so that it re-encodes byte for byte.
            0x35 if d.is_empty() => Command::OperatingCounters,
            0x36 => need(1).map(|_| Command::MeanValues(d[0]))?,
            0x37 | 0x3E | 0x76 => {
                need(4)?;
                let (first, last) = (word(d, 0), word(d, 2));
                match code {
                    0x37 => Command::SubRange { first, last },
                    0x3E => Command::ValuesWithFields { first, last },
                    _ => Command::Cartesian { first, last },
                }
            }
            0x3A => need(0).map(|_| Command::Type)?,
            0x3B => {
                need(4)?;
                Command::SetVariant(
                    Variant::from_words(word(d, 0), word(d, 2))
                        .ok_or(CommandError::Parameter { code })?,
                )
            }
            0x66 => need(1).map(|_| Command::Permanent(d[0]))?,
            0x74 => need(0).map(|_| Command::ReadConfig)?,
            0x75 => {
                if d.len() < 2 {
                    return Err(bad);
                }
                let n = word(d, 0) as usize;
                if !(1..=5).contains(&n) {
                    return Err(CommandError::Parameter { code });
                }
                need(2 + 4 * n)?;
                let mut ranges = [(0u16, 0u16); 5];
                for (i, r) in ranges.iter_mut().take(n).enumerate() {
                    *r = (word(d, 2 + 4 * i), word(d, 4 + 4 * i));
                }
                Command::Reflectivity {
                    ranges,
                    count: n as u8,
                }
            }
            0x77 => {
                need(CONFIG_LEN)?;
                Command::WriteConfig(Config::from_bytes(d).map_err(|_| bad)?)
            }
            0x7B => need(0).map(|_| Command::ReadConfig2)?,
            0x7C if d.len() <= 84 => {
                let mut data = [0u8; 84];
                data[..d.len()].copy_from_slice(d);
                Command::WriteConfig2 {
                    data,
                    len: d.len() as u8,
                }
            }
            c if c < 0x80 && d.len() <= 32 => {
                let mut data = [0u8; 32];
                data[..d.len()].copy_from_slice(d);
                Command::Other {
                    code,
                    data,
                    len: d.len() as u8,
                }
            }
            _ => return Err(bad),
        })
    }
}

/// A variant string that is not `ANGLE/RESOLUTION` with a documented pair.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid variant '{0}': expected 180/1, 180/0.5, 100/1, 100/0.5 or 100/0.25")]
pub struct ParseVariantError(pub String);

impl core::str::FromStr for Variant {
    type Err = ParseVariantError;

    /// Parses `ANGLE/RESOLUTION` in degrees, e.g. `180/0.5` or `100/0.25`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || ParseVariantError(s.to_owned());
        let (a, r) = s.split_once('/').ok_or_else(err)?;
        let a: u16 = a.trim().parse().map_err(|_| err())?;
        let r: f64 = r.trim().parse().map_err(|_| err())?;
        if !r.is_finite() || r <= 0.0 || r > 1.0 {
            return Err(err());
        }
        Variant::from_words(a, (r * 100.0).round() as u16).ok_or_else(err)
    }
}

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = match self.resolution {
            Resolution::Deg1 => "1",
            Resolution::Half => "0.5",
            Resolution::Quarter => "0.25",
        };
        write!(f, "{}/{}", self.angle_deg(), r)
    }
}
