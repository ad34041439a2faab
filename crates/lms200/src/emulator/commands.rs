//! The device's side of a request: a valid request aborts the telegram being sent, then the
//! command is executed (or refused with 92h) and its reply queued.

use crate::command::{Command, ModeRequest};
use crate::frame::{Encoded, ACK, NAK};
use crate::reply::STATUS_DATA_LEN;
use core::time::Duration;

use super::*;

impl<S: ScanSource> EmulatorCore<S> {
    pub(super) fn on_request(&mut self, now: Duration, enc: &Encoded) {
        let Ok(t) = crate::frame::Telegram::parse(enc.as_bytes(), crate::Direction::Request) else {
            return;
        };
        let addr = t.lms_address();
        if addr != 0 && addr != self.cfg.lms_address {
            return; // wrong address: silence (§4)
        }
        self.stats.requests += 1;
        let nak = self.take_one_shot(Fault::NakNext) || {
            let p = self.cfg.faults.nak;
            self.chance(p)
        };
        if nak {
            self.send_raw(now, &[NAK]);
            return;
        }
        if self.cfg.faults.abort_on_request {
            self.abort_transmission();
        }
        let drop_ack = self.take_one_shot(Fault::DropAckNext) || {
            let p = self.cfg.faults.drop_ack;
            self.chance(p)
        };
        if !drop_ack {
            self.send_raw(now, &[ACK]);
        }
        let d = self.cfg.reply_delay;
        if self.take_one_shot(Fault::IncorrectCommandNext) {
            self.reply(now, 0x92, &[], d, After::None);
            return;
        }
        match Command::parse(&t) {
            Ok(cmd) => self.execute(now, cmd),
            Err(_) => self.reply(now, 0x92, &[], d, After::None),
        }
    }

    /// Aborts a scan telegram being sent and drops queued scans (§9.4).
    pub(super) fn abort_transmission(&mut self) {
        if let Some(front) = self.tx.front() {
            if front.scan && front.pos > 0 {
                self.tx.pop_front();
                self.stats.aborted_scans += 1;
            }
        }
        self.tx.retain(|o| !o.scan || o.pos > 0);
    }

    pub(super) fn execute(&mut self, now: Duration, cmd: Command) {
        let d = self.cfg.reply_delay;
        let install = self.mode == 0x00;
        match cmd {
            Command::SetMode(m) => self.set_mode(now, m),
            Command::Reset => {
                self.streaming = None;
                self.reply(now, 0x91, &[], d, After::PowerCycle);
            }
            Command::RequestValues(1) => self.reply_scan(now, false, d),
            Command::RequestValues(8) => self.reply_scan(now, true, d),
            Command::Status => {
                let s = self.status_block();
                self.reply(now, 0xB1, &s, d, After::None);
            }
            Command::Errors => self.reply(now, 0xB2, &[], d, After::None),
            Command::OperatingCounters
            | Command::Other {
                code: 0x35, len: 2, ..
            } => self.reply(now, 0xB5, &[0, 0, 1, 0], d, After::None),
            Command::Type => {
                let ts = self.cfg.type_string;
                self.reply(now, 0xBA, &ts[..ts.len().min(32)], d, After::None)
            }
            Command::SetVariant(v) => {
                let mut data = [0u8; 5];
                data[1..3].copy_from_slice(&v.angle_deg().to_le_bytes());
                data[3..5].copy_from_slice(&v.resolution_cdeg().to_le_bytes());
                if v.is_standard() {
                    self.variant = v;
                    data[0] = 1;
                }
                self.reply(now, 0xBB, &data, d, After::None);
            }
            Command::Permanent(x) if install && x <= 2 => {
                if x <= 1 {
                    self.permanent_baud = x == 1;
                }
                self.reply(now, 0xE6, &[1, x], d, After::None);
            }
            Command::ReadConfig => {
                let c = self.config.to_bytes();
                self.reply(now, 0xF4, &c, d, After::None);
            }
            Command::WriteConfig(c) if install => {
                let mut data = [0u8; 35];
                let ok = c.mode().is_some() && c.unit().is_some();
                if ok {
                    self.config = c;
                    self.stats.config_writes += 1;
                }
                data[0] = ok as u8;
                data[1..].copy_from_slice(&self.config.to_bytes());
                let delay = d + self.cfg.config_write_delay;
                self.reply(now, 0xF7, &data, delay, After::None);
            }
            Command::ReadConfig2 => self.reply(now, 0xFB, &[0u8; 84], d, After::None),
            // Not allowed in this state, or not emulated.
            _ => self.reply(now, 0x92, &[], d, After::None),
        }
    }

    pub(super) fn set_mode(&mut self, now: Duration, m: ModeRequest) {
        let d = self.cfg.reply_delay;
        let mut result = 0u8;
        let mut after = After::None;
        match m {
            ModeRequest::Installation { password } => {
                if password == self.cfg.password {
                    self.mode = 0x00;
                    self.streaming = None;
                } else {
                    result = 1;
                }
            }
            ModeRequest::TestPassword { password } => {
                result = (password != self.cfg.password) as u8
            }
            ModeRequest::SetBaud(b) => after = After::SwitchBaud(b),
            ModeRequest::StreamAll | ModeRequest::StreamPartial => {
                self.mode = m.sub();
                let first = now + d + self.scan_interval();
                self.streaming = Some(Streaming {
                    partial: m == ModeRequest::StreamPartial,
                    next_at: first,
                });
            }
            ModeRequest::Other { .. } => {
                self.reply(now, 0x92, &[], d, After::None);
                return;
            }
            _ => {
                // 25h and the other monitoring modes: no B0h stream.
                self.mode = m.sub();
                self.streaming = None;
            }
        }
        self.reply(now, 0xA0, &[result], d, after);
    }

    pub(super) fn status_block(&self) -> [u8; STATUS_DATA_LEN] {
        let mut s = [0u8; STATUS_DATA_LEN];
        // Offsets are B1h payload idx (1-based in the spec table, §6.5).
        let mut put = |idx: usize, b: &[u8]| s[idx - 1..idx - 1 + b.len()].copy_from_slice(b);
        put(1, b"V02.19 ");
        put(8, &[self.mode]);
        put(10, b"00000000");
        put(67, &148u16.to_le_bytes());
        put(102, &[self.config.measuring_mode]);
        put(107, &self.variant.angle_deg().to_le_bytes());
        put(109, &self.variant.resolution_cdeg().to_le_bytes());
        put(111, &[self.config.restart_mode]);
        put(116, &self.baud.status_code().to_le_bytes());
        put(118, &[self.config.multiple_evaluation]);
        put(119, &[self.permanent_baud as u8]);
        put(120, &[self.cfg.lms_address]);
        put(121, &[1]);
        put(122, &[self.config.units]);
        put(123, &[1]);
        put(124, b"V02.02 ");
        s
    }
}
