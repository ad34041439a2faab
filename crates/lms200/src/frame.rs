//! Telegram framing (`lms200-protocol.md` §2): `STX ADDR LEN_lo LEN_hi CMD data… [STATUS] CRC_lo CRC_hi`.
//!
//! `LEN` counts the command byte, the data and (in replies) the status byte; the whole telegram is
//! `LEN + 6` bytes. There is no byte stuffing and no terminator: the CRC ends a telegram.

use crate::crc::crc16;
use core::fmt;

/// Start of text, the first byte of every telegram.
pub const STX: u8 = 0x02;
/// Acknowledge: a single unframed byte sent by the LMS before a reply (§4).
pub const ACK: u8 = 0x06;
/// Not acknowledged: a single unframed byte sent by the LMS on a bad CRC (§4).
pub const NAK: u8 = 0x15;
/// Bit set in the address of every telegram the LMS sends (`LMS address + 80h`).
pub const REPLY_ADDRESS_BIT: u8 = 0x80;
/// Largest `LEN` accepted (§2, §9.3): 812. The largest real reply, a 401-value B0h with real-time
/// indices, has `LEN` 808.
pub const MAX_LEN: usize = 812;
/// Bytes of framing around the `LEN` bytes: STX, ADDR, two LEN bytes and two CRC bytes.
pub const OVERHEAD: usize = 6;
/// Largest telegram on the wire, bytes (`MAX_LEN + 6`); also the decoder's buffer size.
pub const MAX_TELEGRAM: usize = MAX_LEN + OVERHEAD;

/// Which side sent a telegram; replies carry a status byte and an address with bit 7 set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Host → LMS: a command (no status byte, address `00h`…`7Fh`).
    Request,
    /// LMS → host: a reply (last byte before the CRC is the status byte, address `80h | lms`).
    Reply,
}

/// Why bytes are not a telegram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Fewer bytes than the header or the declared length needs.
    #[error("truncated telegram: {got} of {needed} bytes")]
    Truncated {
        /// Bytes needed, counting from STX.
        needed: usize,
        /// Bytes present.
        got: usize,
    },
    /// The first byte is not STX (`02h`).
    #[error("telegram starts with {0:02X}h, not STX")]
    NoStx(u8),
    /// `LEN` is 0 (no command byte), below 2 in a reply (no status), or above [`MAX_LEN`].
    #[error("impossible telegram length {0}")]
    BadLength(u16),
    /// The CRC over STX…last byte does not match the transmitted one.
    #[error("CRC mismatch: computed {computed:04X}h, received {received:04X}h")]
    Crc {
        /// CRC computed over the received bytes.
        computed: u16,
        /// CRC carried by the telegram.
        received: u16,
    },
    /// The encoded telegram does not fit the output buffer.
    #[error("output buffer too small ({needed} bytes needed)")]
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
    },
}

/// A checked telegram borrowed from a buffer: STX through the CRC, with a valid CRC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Telegram<'a> {
    bytes: &'a [u8],
    direction: Direction,
}

impl<'a> Telegram<'a> {
    /// Checks framing and CRC of exactly one telegram (`bytes` may be longer; the rest is ignored).
    pub fn parse(bytes: &'a [u8], direction: Direction) -> Result<Self, FrameError> {
        if bytes.len() < 4 {
            return Err(FrameError::Truncated {
                needed: 4,
                got: bytes.len(),
            });
        }
        if bytes[0] != STX {
            return Err(FrameError::NoStx(bytes[0]));
        }
        let len = u16::from_le_bytes([bytes[2], bytes[3]]);
        let min = match direction {
            Direction::Request => 1,
            Direction::Reply => 2,
        };
        if (len as usize) < min || len as usize > MAX_LEN {
            return Err(FrameError::BadLength(len));
        }
        let total = len as usize + OVERHEAD;
        if bytes.len() < total {
            return Err(FrameError::Truncated {
                needed: total,
                got: bytes.len(),
            });
        }
        let computed = crc16(&bytes[..total - 2]);
        let received = u16::from_le_bytes([bytes[total - 2], bytes[total - 1]]);
        if computed != received {
            return Err(FrameError::Crc { computed, received });
        }
        Ok(Telegram {
            bytes: &bytes[..total],
            direction,
        })
    }

    /// A view of bytes already checked by [`Telegram::parse`] (exact length, valid CRC).
    pub(crate) fn from_checked(bytes: &'a [u8], direction: Direction) -> Self {
        Telegram { bytes, direction }
    }

    /// The whole telegram, STX through CRC.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Sender direction the telegram was parsed as.
    pub fn direction(&self) -> Direction {
        self.direction
    }

    /// The address byte as sent (`80h | lms` in replies).
    pub fn address(&self) -> u8 {
        self.bytes[1]
    }

    /// The LMS address (0…127): the address byte without bit 7.
    pub fn lms_address(&self) -> u8 {
        self.bytes[1] & 0x7F
    }

    /// The command (requests) or reply code (replies).
    pub fn code(&self) -> u8 {
        self.bytes[4]
    }

    /// The data bytes after the code, without the status byte of a reply.
    pub fn data(&self) -> &'a [u8] {
        let end = self.bytes.len() - 2;
        match self.direction {
            Direction::Request => &self.bytes[5..end],
            Direction::Reply => &self.bytes[5..end - 1],
        }
    }

    /// The status byte of a reply (§5); `None` for requests.
    pub fn status(&self) -> Option<u8> {
        match self.direction {
            Direction::Request => None,
            Direction::Reply => Some(self.bytes[self.bytes.len() - 3]),
        }
    }

    /// The transmitted CRC.
    pub fn crc(&self) -> u16 {
        let n = self.bytes.len();
        u16::from_le_bytes([self.bytes[n - 2], self.bytes[n - 1]])
    }
}

/// Writes a telegram `STX addr LEN code data [status] CRC` into `out`; returns its length.
pub fn encode_into(
    out: &mut [u8],
    address: u8,
    code: u8,
    data: &[u8],
    status: Option<u8>,
) -> Result<usize, FrameError> {
    let len = 1 + data.len() + status.is_some() as usize;
    if len > MAX_LEN {
        return Err(FrameError::BadLength(len.min(u16::MAX as usize) as u16));
    }
    let total = len + OVERHEAD;
    if out.len() < total {
        return Err(FrameError::BufferTooSmall { needed: total });
    }
    out[0] = STX;
    out[1] = address;
    out[2..4].copy_from_slice(&(len as u16).to_le_bytes());
    out[4] = code;
    out[5..5 + data.len()].copy_from_slice(data);
    if let Some(s) = status {
        out[5 + data.len()] = s;
    }
    let crc = crc16(&out[..total - 2]);
    out[total - 2..total].copy_from_slice(&crc.to_le_bytes());
    Ok(total)
}

/// An owned encoded telegram (fixed capacity, no allocation).
#[derive(Clone, PartialEq, Eq)]
pub struct Encoded {
    buf: [u8; MAX_TELEGRAM],
    len: usize,
}

impl Encoded {
    /// Encodes a telegram; fails only when the data is longer than `MAX_LEN` allows.
    pub fn new(address: u8, code: u8, data: &[u8], status: Option<u8>) -> Result<Self, FrameError> {
        let mut buf = [0u8; MAX_TELEGRAM];
        let len = encode_into(&mut buf, address, code, data, status)?;
        Ok(Encoded { buf, len })
    }

    /// Raw bytes as they are (no framing added), e.g. a bare ACK, or a copy of a received telegram.
    pub fn from_raw(bytes: &[u8]) -> Result<Self, FrameError> {
        if bytes.len() > MAX_TELEGRAM {
            return Err(FrameError::BufferTooSmall {
                needed: bytes.len(),
            });
        }
        let mut buf = [0u8; MAX_TELEGRAM];
        buf[..bytes.len()].copy_from_slice(bytes);
        Ok(Encoded {
            buf,
            len: bytes.len(),
        })
    }

    /// The bytes on the wire.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    /// Mutable access, for fault injection (the CRC is not recomputed).
    pub fn as_mut_bytes(&mut self) -> &mut [u8] {
        &mut self.buf[..self.len]
    }
}

impl fmt::Debug for Encoded {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Encoded(")?;
        for b in self.as_bytes() {
            write!(f, "{b:02X} ")?;
        }
        write!(f, ")")
    }
}

/// Wire time of `bytes` bytes at `baud` bits/s, with 10 bits per byte (8N1, §1), in microseconds.
pub const fn wire_time_us(bytes: usize, baud: u32) -> u64 {
    (bytes as u64 * 10 * 1_000_000).div_ceil(baud as u64)
}
