//! Hand-written CDR (ROS 2, XCDR1 plain CDR) and ROS 1 serialisation (`formats.md` §2.2, §3).
//!
//! CDR: a 4-byte encapsulation header (`00 01 00 00` little-endian, `00 00 00 00` big-endian),
//! then primitives aligned to their size counted from the byte after the header; strings as
//! a uint32 length including the NUL, the bytes and the NUL; sequences as a uint32 count and
//! the elements; fixed arrays without a count. ROS 1: little-endian, no alignment, strings
//! without NUL.

use std::fmt;

/// Why a message could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DecodeError {
    /// The message ended before field `field` at payload offset `offset` (bytes).
    Truncated {
        /// Name of the field being read.
        field: &'static str,
        /// Payload offset (bytes).
        offset: usize,
    },
    /// The encapsulation header is not plain CDR (`00 00` or `00 01`).
    BadEncapsulation([u8; 2]),
    /// A string is not UTF-8 or lacks its NUL.
    BadString {
        /// Name of the field.
        field: &'static str,
    },
    /// A protobuf field has a wire type this decoder does not expect.
    BadWireType {
        /// Protobuf field number.
        field: u32,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::Truncated { field, offset } => {
                write!(
                    f,
                    "message ends before field {field} (payload offset {offset})"
                )
            }
            DecodeError::BadEncapsulation(h) => {
                write!(f, "unsupported CDR encapsulation {:02x} {:02x}", h[0], h[1])
            }
            DecodeError::BadString { field } => write!(f, "field {field} is not a valid string"),
            DecodeError::BadWireType { field } => {
                write!(f, "protobuf field {field} has an unexpected wire type")
            }
        }
    }
}

impl std::error::Error for DecodeError {}

/// A reader over one serialised message.
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    little: bool,
    align: bool,
    /// ROS 1 strings have no NUL.
    nul: bool,
}

impl<'a> Reader<'a> {
    /// A CDR reader: checks and skips the encapsulation header.
    pub fn cdr(data: &'a [u8]) -> Result<Self, DecodeError> {
        if data.len() < 4 {
            return Err(DecodeError::Truncated {
                field: "encapsulation header",
                offset: 0,
            });
        }
        let little = match [data[0], data[1]] {
            [0, 1] => true,
            [0, 0] => false,
            h => return Err(DecodeError::BadEncapsulation(h)),
        };
        Ok(Reader {
            buf: &data[4..],
            pos: 0,
            little,
            align: true,
            nul: true,
        })
    }

    /// A ROS 1 reader.
    pub fn ros1(data: &'a [u8]) -> Self {
        Reader {
            buf: data,
            pos: 0,
            little: true,
            align: false,
            nul: false,
        }
    }

    fn take<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], DecodeError> {
        if self.align {
            let rem = self.pos % N;
            if rem != 0 {
                self.pos += N - rem;
            }
        }
        let end = self.pos.checked_add(N);
        match end.and_then(|e| self.buf.get(self.pos..e)) {
            Some(s) => {
                let mut out = [0u8; N];
                out.copy_from_slice(s);
                self.pos += N;
                Ok(out)
            }
            None => Err(DecodeError::Truncated {
                field,
                offset: self.pos,
            }),
        }
    }

    /// uint32.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, DecodeError> {
        let b = self.take::<4>(field)?;
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// int32.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, DecodeError> {
        self.u32(field).map(|v| v as i32)
    }

    /// int8 / uint8 / bool.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, DecodeError> {
        Ok(self.take::<1>(field)?[0])
    }

    /// float32.
    pub fn f32(&mut self, field: &'static str) -> Result<f32, DecodeError> {
        self.u32(field).map(f32::from_bits)
    }

    /// float64.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, DecodeError> {
        let b = self.take::<8>(field)?;
        Ok(f64::from_bits(if self.little {
            u64::from_le_bytes(b)
        } else {
            u64::from_be_bytes(b)
        }))
    }

    /// A string (borrowed).
    pub fn string(&mut self, field: &'static str) -> Result<&'a str, DecodeError> {
        let n = self.u32(field)? as usize;
        let start = self.pos;
        let bytes = start
            .checked_add(n)
            .and_then(|e| self.buf.get(start..e))
            .ok_or(DecodeError::Truncated {
                field,
                offset: start,
            })?;
        self.pos += n;
        let bytes = if self.nul {
            match bytes.split_last() {
                Some((0, rest)) => rest,
                // An empty CDR string still carries its NUL; tolerate length 0.
                None => bytes,
                Some(_) => return Err(DecodeError::BadString { field }),
            }
        } else {
            bytes
        };
        std::str::from_utf8(bytes).map_err(|_| DecodeError::BadString { field })
    }

    /// A sequence length, checked against the bytes left for elements of `elem` bytes each.
    pub fn seq_len(&mut self, field: &'static str, elem: usize) -> Result<usize, DecodeError> {
        let n = self.u32(field)? as usize;
        if n.saturating_mul(elem) > self.buf.len().saturating_sub(self.pos) {
            return Err(DecodeError::Truncated {
                field,
                offset: self.pos,
            });
        }
        Ok(n)
    }

    /// A `float32[]` sequence.
    pub fn f32_seq(&mut self, field: &'static str, out: &mut Vec<f32>) -> Result<(), DecodeError> {
        let n = self.seq_len(field, 4)?;
        out.clear();
        out.reserve(n);
        for _ in 0..n {
            out.push(self.f32(field)?);
        }
        Ok(())
    }

    /// Skips `n` bytes with alignment `align`.
    pub fn skip(&mut self, field: &'static str, n: usize, align: usize) -> Result<(), DecodeError> {
        if self.align && align > 1 {
            let rem = self.pos % align;
            if rem != 0 {
                self.pos += align - rem;
            }
        }
        if self.pos.saturating_add(n) > self.buf.len() {
            return Err(DecodeError::Truncated {
                field,
                offset: self.pos,
            });
        }
        self.pos += n;
        Ok(())
    }
}

/// A CDR little-endian writer (ROS 2).
pub struct Writer {
    buf: Vec<u8>,
}

impl Default for Writer {
    fn default() -> Self {
        Writer::new()
    }
}

impl Writer {
    /// A writer holding the encapsulation header `00 01 00 00`.
    pub fn new() -> Self {
        let mut buf = Vec::with_capacity(256);
        buf.extend_from_slice(&[0, 1, 0, 0]);
        Writer { buf }
    }

    /// Clears to just the encapsulation header (reuse the buffer).
    pub fn reset(&mut self) {
        self.buf.truncate(4);
    }

    fn pad(&mut self, align: usize) {
        let pos = self.buf.len() - 4;
        let rem = pos % align;
        if rem != 0 {
            self.buf.resize(self.buf.len() + align - rem, 0);
        }
    }

    /// uint32.
    pub fn u32(&mut self, v: u32) {
        self.pad(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// int32.
    pub fn i32(&mut self, v: i32) {
        self.u32(v as u32);
    }

    /// uint8 / int8 / bool.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// float32.
    pub fn f32(&mut self, v: f32) {
        self.u32(v.to_bits());
    }

    /// float64.
    pub fn f64(&mut self, v: f64) {
        self.pad(8);
        self.buf.extend_from_slice(&v.to_bits().to_le_bytes());
    }

    /// A string with its NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `float32[]` sequence.
    pub fn f32_seq(&mut self, v: &[f32]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f32(x);
        }
    }

    /// The serialised message.
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }
}
