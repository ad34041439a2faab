//! The line: telegrams queued with their processing delay, the bytes paced at the baud rate,
//! and the scans built from the source in the current format.

use crate::command::Baud;
use crate::frame::{wire_time_us, Encoded, REPLY_ADDRESS_BIT};
use crate::reply::PartialScan;
use core::time::Duration;

use super::*;

impl<S: ScanSource> EmulatorCore<S> {
    pub(super) fn send_raw(&mut self, now: Duration, b: &[u8]) {
        if let Ok(data) = Encoded::from_raw(b) {
            self.queue(now, data, false, After::None);
        }
    }

    pub(super) fn queue(&mut self, now: Duration, mut data: Encoded, scan: bool, after: After) {
        let mut len = data.as_bytes().len();
        if len > 1 {
            let corrupt = self.take_one_shot(Fault::CorruptNext) || {
                let p = self.cfg.faults.corrupt;
                self.chance(p) && {
                    self.stats.faults += 1;
                    true
                }
            };
            if corrupt {
                let r = self.rand() as usize;
                let k = 1 + r % (len - 1);
                data.as_mut_bytes()[k] ^= 1 << ((r >> 16) % 8);
            }
            let drop = self.take_one_shot(Fault::DropByteNext) || {
                let p = self.cfg.faults.drop_byte;
                self.chance(p) && {
                    self.stats.faults += 1;
                    true
                }
            };
            if drop {
                let k = 1 + self.rand() as usize % (len - 1);
                data.as_mut_bytes().copy_within(k + 1..len, k);
                len -= 1;
            }
        }
        if self.tx.is_empty() && self.line_free_at < now {
            self.line_free_at = now;
        }
        if self.tx.len() < self.tx.capacity() {
            self.tx.push_back(Out {
                data,
                len,
                pos: 0,
                scan,
                after,
            });
        }
    }

    pub(super) fn reply(
        &mut self,
        now: Duration,
        code: u8,
        data: &[u8],
        delay: Duration,
        after: After,
    ) {
        let addr = REPLY_ADDRESS_BIT | self.cfg.lms_address;
        if let Ok(enc) = Encoded::new(addr, code, data, Some(self.cfg.status)) {
            if self.replies.len() < self.replies.capacity() {
                self.replies.push_back((now + delay, enc, after));
            }
        }
    }

    /// Time between transmitted scans: N scan periods, N = ⌈wire time / scan period⌉ (§8.3).
    pub fn scan_interval(&self) -> Duration {
        let partial = matches!(self.streaming, Some(Streaming { partial: true, .. }));
        let (values, revs) = if partial {
            (181, 1)
        } else {
            (self.variant.values(), self.variant.revolutions())
        };
        let extra = if self.config.realtime_indices() { 2 } else { 0 };
        let bytes = 4 + 2 + 2 * values + extra + 1 + 2 + 1;
        let period = REVOLUTION * revs;
        let wire = Duration::from_micros(self.byte_time_ns(true) * bytes as u64 / 1000);
        let n = wire.as_nanos().div_ceil(period.as_nanos()).max(1) as u32;
        period * n
    }

    /// Time per byte in nanoseconds (10 bits/byte); scans at 500k are capped at 508 bytes per
    /// revolution (§8.3).
    pub(super) fn byte_time_ns(&self, scan: bool) -> u64 {
        let ns = wire_time_us(1000, self.baud.bits_per_second());
        if scan && self.baud == Baud::B500000 {
            ns.max(REVOLUTION.as_nanos() as u64 / MAX_BYTES_PER_REVOLUTION)
        } else {
            ns
        }
    }

    pub(super) fn build_scan(&mut self, now: Duration, partial: bool) -> Option<Encoded> {
        let fmt = self.scan_format();
        if self.format_sent != Some(fmt) {
            self.source.format_changed(fmt);
            self.format_sent = Some(fmt);
        }
        let (n, raster) = if partial {
            let k = self.partial_counter % 4;
            self.partial_counter = self.partial_counter.wrapping_add(1);
            let r = match k {
                0 => PartialScan::Deg00,
                1 => PartialScan::Deg25,
                2 => PartialScan::Deg50,
                _ => PartialScan::Deg75,
            };
            (if k == 0 { 181 } else { 180 }, Some((k as u16, r)))
        } else {
            (self.variant.values(), None)
        };
        self.scan_words[..n].fill(0);
        self.source.next_scan(&mut self.scan_words[..n]);
        let mut info = (fmt.units.code() as u16) << 14 | n as u16;
        if let Some((k, _)) = raster {
            info |= 0x2000 | k << 11;
        }
        let mut data = [0u8; 2 + 802 + 2];
        data[0..2].copy_from_slice(&info.to_le_bytes());
        for (i, w) in self.scan_words[..n].iter().enumerate() {
            data[2 + 2 * i..4 + 2 * i].copy_from_slice(&w.to_le_bytes());
        }
        let mut len = 2 + 2 * n;
        if self.config.realtime_indices() {
            let revs = (now.saturating_sub(self.epoch).as_micros() / REVOLUTION.as_micros()) as u8;
            data[len] = revs;
            data[len + 1] = self.telegram_index;
            len += 2;
        }
        self.telegram_index = self.telegram_index.wrapping_add(1);
        if n >= 2 && self.chance(self.cfg.faults.false_header) {
            self.stats.faults += 1;
            let k = 2 + 2 * (self.rand() as usize % (n - 1));
            data[k] = 0x02;
            data[k + 1] = 0x80;
        }
        self.stats.scans += 1;
        Encoded::new(
            REPLY_ADDRESS_BIT | self.cfg.lms_address,
            0xB0,
            &data[..len],
            Some(self.cfg.status),
        )
        .ok()
    }

    pub(super) fn reply_scan(&mut self, now: Duration, partial: bool, delay: Duration) {
        if let Some(enc) = self.build_scan(now, partial) {
            if self.replies.len() < self.replies.capacity() {
                self.replies.push_back((now + delay, enc, After::None));
            }
        }
    }
}
