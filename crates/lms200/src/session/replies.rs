//! What the device sends: telegrams decoded into replies and scans, each reply advancing the
//! set-up (§9.2) or finishing an owner operation.

use crate::command::{Baud, Command};
use crate::config::MeasuringMode;
use crate::decoder::Event;
use crate::frame::Encoded;
use crate::reply::{Reply, ReplyTelegram};
use core::time::Duration;

use super::*;

impl Inner {
    pub(super) fn on_event(&mut self, now: Duration, ev: Event<'_>) {
        match ev {
            Event::Ack => {
                let step = match &self.pending {
                    Some(p) if matches!(p.wait, Wait::Ack(_)) => p.step,
                    _ => return, // unexpected ACKs are ignored (§4)
                };
                let t = self.reply_timeout(step);
                if let Some(p) = self.pending.as_mut() {
                    p.wait = Wait::Reply(now + t);
                }
            }
            Event::Nak => {
                self.stats.naks += 1;
                if matches!(self.pending.as_ref().map(|p| p.wait), Some(Wait::Ack(_))) {
                    self.retry(now, true);
                }
            }
            Event::Telegram(t) => {
                if self.cfg.emit_telegrams {
                    if let Ok(bytes) = Encoded::from_raw(t.as_bytes()) {
                        self.event(SessionEvent::Telegram {
                            received_at: now,
                            bytes,
                        });
                    }
                }
                match Reply::parse(&t) {
                    Ok(r) => self.on_reply(now, t.code(), r),
                    Err(_) => {
                        if self.pending.as_ref().map(|p| p.cmd.reply_code()) == Some(t.code()) {
                            self.fail(SessionError::BadReply { code: t.code() });
                        }
                    }
                }
            }
            Event::Skipped(_) | Event::CrcError { .. } => {}
        }
    }

    pub(super) fn on_reply(&mut self, now: Duration, code: u8, r: ReplyTelegram<'_>) {
        let fault = r.status.is_faulty();
        if fault && !self.last_status_fault {
            self.event(SessionEvent::DeviceFault(r.status));
        }
        self.last_status_fault = fault;
        match r.reply {
            Reply::Values(m) => {
                let mode = self
                    .device_config
                    .and_then(|c| c.mode())
                    .unwrap_or(MeasuringMode::Bits13FieldsAbDazzle);
                self.stats.measurements += 1;
                self.last_measurement = now;
                self.event(SessionEvent::Measurement(Measurement::from_values(
                    &m, r.status, mode, now,
                )));
                if self.pending.as_ref().map(|p| p.step) == Some(Step::RequestScan) {
                    self.pending = None;
                    self.run_ops(now);
                }
                return;
            }
            Reply::PowerOn(_) => {
                if self.state != State::Resetting {
                    self.event(SessionEvent::PowerOn);
                    self.ops.clear();
                }
                self.reset_deadline = None;
                self.pending = None;
                self.streaming = false;
                // The 90h arrived at the current host baud: probe there first.
                let idx = self
                    .cfg
                    .probe_order()
                    .iter()
                    .position(|b| *b == self.baud)
                    .unwrap_or(0);
                self.start_probe(idx, now);
                return;
            }
            _ => {}
        }
        let Some(p) = self.pending.clone() else {
            return;
        };
        if code == 0x92 {
            let e = SessionError::IncorrectCommand {
                command: p.cmd.code(),
            };
            self.pending = None;
            if self.state == State::Ready {
                self.event(SessionEvent::OperationFailed(e));
                self.run_ops(now);
            } else {
                self.fail(e);
            }
            return;
        }
        if code != p.cmd.reply_code() {
            return; // not ours (late duplicate, or unrelated)
        }
        self.pending = None;
        self.on_step_done(now, p, r.reply);
    }

    /// The reply that finished `p`'s step: the next step of the set-up, or the outcome of the
    /// owner's operation.
    pub(super) fn on_step_done(&mut self, now: Duration, p: Pending, reply: Reply<'_>) {
        match p.step {
            Step::Probe
            | Step::SwitchBaud
            | Step::ReadType
            | Step::ReadStatus
            | Step::ReadConfig => self.on_identify_reply(now, p, reply),
            Step::EnterInstall | Step::WriteConfig | Step::LeaveInstall | Step::SetVariant => {
                self.on_configure_reply(now, p, reply)
            }
            Step::StartStream
            | Step::StreamOn
            | Step::StopStream
            | Step::RequestScan
            | Step::Reset => self.on_operation_reply(now, p, reply),
        }
    }

    /// Sends the first attempt of `step`.
    fn send_step(&mut self, step: Step, now: Duration) {
        let cmd = self.command_for(step);
        self.send(step, cmd, 1, now);
    }

    /// The replies of the baud detection and switch, and of the reads of the device (§9.2 steps 1–3).
    fn on_identify_reply(&mut self, now: Duration, p: Pending, reply: Reply<'_>) {
        match (p.step, reply) {
            (Step::Probe, Reply::ModeChange { result: 0 }) => {
                self.state = State::Configuring;
                self.event(SessionEvent::BaudDetected(self.baud));
                if self.baud != self.cfg.target_baud {
                    self.send_step(Step::SwitchBaud, now);
                } else {
                    self.send_step(Step::ReadType, now);
                }
            }
            (Step::SwitchBaud, Reply::ModeChange { result: 0 }) => {
                let b = self.cfg.target_baud;
                self.set_baud(b);
                self.event(SessionEvent::BaudChanged(b));
                self.settle_until = Some(now + self.cfg.timing.baud_settle);
                self.next_after_settle = Some(Step::ReadType);
            }
            (Step::ReadType, Reply::Type(s)) => {
                let mut bytes = [0u8; 32];
                let len = s.len().min(32);
                bytes[..len].copy_from_slice(&s[..len]);
                self.event(SessionEvent::DeviceType { bytes, len });
                self.send_step(Step::ReadStatus, now);
            }
            (Step::ReadStatus, Reply::Status(st)) => {
                self.device_variant = st.variant();
                self.send_step(Step::ReadConfig, now);
            }
            (Step::ReadConfig, Reply::Config(c)) => {
                self.device_config = Some(c);
                self.event(SessionEvent::ConfigRead(c));
                if self.cfg.config.apply(&c) != c {
                    self.send_step(Step::EnterInstall, now);
                } else {
                    self.after_config(now);
                }
            }
            (_, r) => self.unexpected_reply(now, &p, r),
        }
    }

    /// The replies of the configuration write and of the variant (§9.2 steps 4–5).
    fn on_configure_reply(&mut self, now: Duration, p: Pending, reply: Reply<'_>) {
        match (p.step, reply) {
            (Step::EnterInstall, Reply::ModeChange { result: 0 }) => {
                self.send_step(Step::WriteConfig, now)
            }
            (Step::WriteConfig, Reply::ConfigWritten { accepted, config }) => {
                let want = match p.cmd {
                    Command::WriteConfig(c) => c,
                    _ => unreachable!("WriteConfig step sends 77h"),
                };
                if !accepted || config != want {
                    self.device_config = Some(config);
                    self.fail(SessionError::ConfigRejected);
                    return;
                }
                self.device_config = Some(config);
                self.event(SessionEvent::ConfigWritten(config));
                self.send_step(Step::LeaveInstall, now);
            }
            (Step::LeaveInstall, Reply::ModeChange { result: 0 }) => self.after_config(now),
            (Step::SetVariant, r @ Reply::Variant { accepted, .. }) => {
                let want = self.cfg.variant.unwrap_or_default();
                if !accepted || r.variant() != Some(want) {
                    self.fail(SessionError::VariantRefused);
                    return;
                }
                self.device_variant = Some(want);
                self.event(SessionEvent::VariantSet(want));
                self.after_variant(now);
            }
            (_, r) => self.unexpected_reply(now, &p, r),
        }
    }

    /// The replies that start the stream (§9.2 step 6) and those of the owner's operations.
    fn on_operation_reply(&mut self, now: Duration, p: Pending, reply: Reply<'_>) {
        match (p.step, reply) {
            (Step::StartStream, Reply::ModeChange { result: 0 }) => {
                self.streaming = true;
                self.last_measurement = now;
                self.event(SessionEvent::StreamingStarted);
                self.become_ready(now);
            }
            (Step::StreamOn, Reply::ModeChange { result: 0 }) => {
                self.streaming = true;
                self.last_measurement = now;
                self.event(SessionEvent::StreamingStarted);
                self.run_ops(now);
            }
            (Step::StopStream, Reply::ModeChange { result: 0 }) => {
                self.streaming = false;
                self.event(SessionEvent::StreamingStopped);
                self.run_ops(now);
            }
            (Step::Reset, Reply::ResetAck) => {
                self.state = State::Resetting;
                self.streaming = false;
                // The LMS restarts at its power-on baud (9600 unless made permanent, §6.7).
                self.set_baud(Baud::B9600);
                self.reset_deadline = Some(now + self.cfg.timing.reset_timeout);
            }
            (_, r) => self.unexpected_reply(now, &p, r),
        }
    }

    /// A reply that does not finish `p`'s step: a refused mode change (an owner's stream
    /// operation fails alone; anything else fails the session), or a reply of the wrong kind.
    fn unexpected_reply(&mut self, now: Duration, p: &Pending, reply: Reply<'_>) {
        match (p.step, reply) {
            (step, Reply::ModeChange { result }) => {
                let sub = match p.cmd {
                    Command::SetMode(m) => m.sub(),
                    _ => 0,
                };
                let e = SessionError::ModeRefused { sub, result };
                if self.state == State::Ready && matches!(step, Step::StreamOn | Step::StopStream) {
                    self.event(SessionEvent::OperationFailed(e));
                    self.run_ops(now);
                } else {
                    self.fail(e);
                }
            }
            (_, _) => self.fail(SessionError::BadReply {
                code: p.cmd.reply_code(),
            }),
        }
    }

    pub(super) fn after_config(&mut self, now: Duration) {
        match self.cfg.variant {
            Some(v) if self.device_variant != Some(v) => {
                let cmd = self.command_for(Step::SetVariant);
                self.send(Step::SetVariant, cmd, 1, now);
            }
            _ => self.after_variant(now),
        }
    }

    pub(super) fn after_variant(&mut self, now: Duration) {
        if self.cfg.stream {
            let cmd = self.command_for(Step::StartStream);
            self.send(Step::StartStream, cmd, 1, now);
        } else {
            self.become_ready(now);
        }
    }

    pub(super) fn become_ready(&mut self, now: Duration) {
        self.state = State::Ready;
        self.event(SessionEvent::Ready);
        self.run_ops(now);
    }

    /// Starts the next owner operation if none is in flight.
    pub(super) fn run_ops(&mut self, now: Duration) {
        if self.pending.is_some() || self.state != State::Ready {
            return;
        }
        if let Some(step) = self.ops.pop_front() {
            let cmd = self.command_for(step);
            self.send(step, cmd, 1, now);
        }
    }
}
