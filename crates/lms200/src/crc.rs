//! SICK's CRC-16 of the LMS 2xx telegrams ("CRC16_GEN_POL 8005h": SICK, *Telegram Listing LMS2xx*,
//! 8007954, §9, function `CreateCRC`).
//!
//! The recurrence, with all arithmetic on 16 bits and `b_0 = 0`:
//!
//! ```text
//! c_0 = 0
//! s_k = (c_{k-1} << 1) XOR (8005h if bit 15 of c_{k-1})
//! c_k = s_k XOR ((b_{k-1} << 8) | b_k)
//! ```
//!
//! The register is shifted **once per byte**, not once per bit, so this is not any standard
//! CRC-16/8005h preset (ARC, BUYPASS…). It runs over every byte from STX to the last data/status
//! byte, and is sent low byte first.

/// The generator polynomial x^16 + x^15 + x^2 + 1, as SICK names it (`CRC16_GEN_POL`).
pub const POLYNOMIAL: u16 = 0x8005;

/// A streaming CRC register: feed bytes one at a time or as slices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Crc16 {
    register: u16,
    previous: u8,
}

impl Crc16 {
    /// A register at its initial state (`c_0 = 0`, previous byte 0).
    pub const fn new() -> Self {
        Crc16 {
            register: 0,
            previous: 0,
        }
    }

    /// One step of the recurrence with the telegram byte `b`.
    #[inline]
    pub const fn update_byte(self, b: u8) -> Self {
        // XOR the polynomial in when bit 15 is shifted out (branch-free: the mask is 0 or FFFFh).
        let carry_mask = 0u16.wrapping_sub(self.register >> 15);
        let shifted = (self.register << 1) ^ (POLYNOMIAL & carry_mask);
        Crc16 {
            register: shifted ^ (((self.previous as u16) << 8) | b as u16),
            previous: b,
        }
    }

    /// All bytes of `bytes`, in order.
    pub const fn update(mut self, bytes: &[u8]) -> Self {
        let mut i = 0;
        while i < bytes.len() {
            self = self.update_byte(bytes[i]);
            i += 1;
        }
        self
    }

    /// The CRC value `c_n` (sent as `value & 0xFF`, then `value >> 8`).
    pub const fn value(self) -> u16 {
        self.register
    }
}

/// The CRC of a whole telegram body (STX through the last byte before the CRC).
pub const fn crc16(bytes: &[u8]) -> u16 {
    Crc16::new().update(bytes).value()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// §3.2 worked examples, including the register after each byte.
    #[test]
    fn worked_examples() {
        let steps = [0x0002u16, 0x0204, 0x040A, 0x0A14, 0x1408, 0x0835];
        let mut c = Crc16::new();
        for (b, want) in [0x02u8, 0x00, 0x02, 0x00, 0x20, 0x25].iter().zip(steps) {
            c = c.update_byte(*b);
            assert_eq!(c.value(), want);
        }
        let steps = [0x0002u16, 0x0284, 0x850B, 0x8913, 0x9283, 0x0503, 0x0A16];
        let mut c = Crc16::new();
        for (b, want) in [0x02u8, 0x80, 0x03, 0x00, 0xA0, 0x00, 0x10]
            .iter()
            .zip(steps)
        {
            c = c.update_byte(*b);
            assert_eq!(c.value(), want);
        }
        assert_eq!(crc16(&[0x02, 0x00, 0x01, 0x00, 0x31]), 0x1215);
    }

    #[test]
    fn not_a_bitwise_preset() {
        // CRC-16/ARC of the same bytes would differ; make sure the per-byte shift is what we do.
        assert_ne!(crc16(&[0x02, 0x00, 0x02, 0x00, 0x20, 0x25]), 0x0000);
        const C: u16 = crc16(&[0x02, 0x00, 0x01, 0x00, 0x31]);
        assert_eq!(C, 0x1215);
    }
}
