//! Requests and their deadlines: the telegram of each step, sending it, the timeouts of the ACK
//! and the reply, the retries, and the baud probing.

use crate::command::{Baud, Command, ModeRequest};
use crate::frame::wire_time_us;
use core::time::Duration;

use super::*;

impl Inner {
    pub(super) fn event(&mut self, e: SessionEvent) {
        if self.events.len() >= QUEUE {
            // Keep the newest: drop the oldest event.
            self.events.pop_front();
            self.stats.dropped_events += 1;
        }
        self.events.push_back(e);
    }

    pub(super) fn fail(&mut self, e: SessionError) {
        self.pending = None;
        self.settle_until = None;
        self.state = State::Failed;
        self.event(SessionEvent::Failed(e));
    }

    pub(super) fn next_deadline(&self) -> Option<Duration> {
        let p = self.pending.as_ref().map(|p| match p.wait {
            Wait::Ack(t) | Wait::Reply(t) | Wait::Resend(t) => t,
        });
        let watchdog = (self.streaming && self.state == State::Ready)
            .then_some(self.last_measurement + self.cfg.timing.stream_timeout);
        [p, self.settle_until, self.reset_deadline, watchdog]
            .into_iter()
            .flatten()
            .min()
    }

    pub(super) fn set_baud(&mut self, b: Baud) {
        self.baud = b;
        self.tx.push_back(Transmit::SetBaud(b));
    }

    /// Starts a probing round at `idx` of the probe order.
    pub(super) fn start_probe(&mut self, idx: usize, now: Duration) {
        self.probes_tried = 0;
        self.start_probe_at(idx, now);
    }

    pub(super) fn start_probe_at(&mut self, idx: usize, now: Duration) {
        self.state = State::Probing(idx);
        let b = self.cfg.probe_order()[idx];
        self.set_baud(b);
        self.send(
            Step::Probe,
            Command::SetMode(ModeRequest::OnRequest),
            1,
            now,
        );
    }

    pub(super) fn command_for(&self, step: Step) -> Command {
        let cfg = &self.cfg;
        match step {
            Step::Probe | Step::LeaveInstall | Step::StopStream => {
                Command::SetMode(ModeRequest::OnRequest)
            }
            Step::SwitchBaud => Command::SetMode(ModeRequest::SetBaud(cfg.target_baud)),
            Step::ReadType => Command::Type,
            Step::ReadStatus => Command::Status,
            Step::ReadConfig => Command::ReadConfig,
            Step::EnterInstall => Command::SetMode(ModeRequest::Installation {
                password: cfg.password,
            }),
            Step::WriteConfig => {
                Command::WriteConfig(cfg.config.apply(&self.device_config.unwrap_or_default()))
            }
            Step::SetVariant => Command::SetVariant(cfg.variant.unwrap_or_default()),
            Step::StartStream | Step::StreamOn => Command::SetMode(ModeRequest::StreamAll),
            Step::RequestScan => Command::RequestValues(1),
            Step::Reset => Command::Reset,
        }
    }

    pub(super) fn send(&mut self, step: Step, cmd: Command, attempt: u32, now: Duration) {
        let enc = cmd.encode(self.cfg.lms_address);
        let wire = Duration::from_micros(wire_time_us(
            enc.as_bytes().len(),
            self.baud.bits_per_second(),
        ));
        self.tx.push_back(Transmit::Write(enc));
        self.stats.requests += 1;
        self.pending = Some(Pending {
            step,
            cmd,
            attempt,
            wait: Wait::Ack(now + wire + self.cfg.timing.ack_timeout),
            nak: false,
        });
    }

    pub(super) fn reply_timeout(&self, step: Step) -> Duration {
        let t = &self.cfg.timing;
        match step {
            Step::WriteConfig => t.config_timeout,
            Step::Probe => t.reply_timeout,
            Step::Reset => t.reply_timeout,
            _ => match self.command_for(step) {
                Command::SetMode(_) => t.mode_timeout,
                _ => t.reply_timeout,
            },
        }
    }

    /// Resend or give up after a NAK or timeout.
    pub(super) fn retry(&mut self, now: Duration, nak: bool) {
        let Some(p) = self.pending.clone() else {
            return;
        };
        let limit = if p.step == Step::Probe {
            self.cfg.probe_attempts
        } else {
            self.cfg.max_attempts
        };
        if p.attempt >= limit {
            self.pending = None;
            if let State::Probing(i) = self.state {
                if self.probes_tried + 1 < 4 {
                    self.probes_tried += 1;
                    self.start_probe_at((i + 1) % 4, now);
                } else {
                    self.fail(SessionError::NoAnswer);
                }
                return;
            }
            let command = p.cmd.code();
            let e = if nak || p.nak {
                SessionError::Nak { command }
            } else {
                SessionError::Timeout { command }
            };
            if self.state == State::Ready {
                self.event(SessionEvent::OperationFailed(e));
                self.run_ops(now);
            } else {
                self.fail(e);
            }
            return;
        }
        self.stats.retries += 1;
        self.event(SessionEvent::Retry {
            command: p.cmd.code(),
            attempt: p.attempt + 1,
        });
        if nak {
            self.pending = Some(Pending {
                wait: Wait::Resend(now + self.cfg.timing.nak_delay),
                nak: true,
                ..p
            });
        } else {
            self.send(p.step, p.cmd, p.attempt + 1, now);
            if let Some(q) = self.pending.as_mut() {
                q.nak = p.nak;
            }
        }
    }

    pub(super) fn on_timeout(&mut self, now: Duration) {
        if self.streaming
            && self.state == State::Ready
            && self.pending.is_none()
            && now >= self.last_measurement + self.cfg.timing.stream_timeout
        {
            self.event(SessionEvent::StreamLost);
            self.streaming = false;
            self.ops.clear();
            self.start_probe(0, now);
            return;
        }
        if let Some(t) = self.settle_until {
            if now >= t {
                self.settle_until = None;
                if let Some(step) = self.next_after_settle.take() {
                    let cmd = self.command_for(step);
                    self.send(step, cmd, 1, now);
                }
            }
        }
        if let Some(t) = self.reset_deadline {
            if now >= t {
                self.reset_deadline = None;
                // No 90h: probe anyway, it may have been missed.
                self.start_probe(0, now);
            }
        }
        let Some(p) = self.pending.clone() else {
            return;
        };
        match p.wait {
            Wait::Resend(t) if now >= t => {
                self.send(p.step, p.cmd, p.attempt + 1, now);
                if let Some(q) = self.pending.as_mut() {
                    q.nak = true;
                }
            }
            Wait::Ack(t) | Wait::Reply(t) if now >= t => self.retry(now, false),
            _ => {}
        }
    }
}
