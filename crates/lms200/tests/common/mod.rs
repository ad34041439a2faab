//! Functions shared by the integration tests.
#![allow(dead_code)]

#[allow(unused_imports)] // not every test binary reads the shared data
pub use fsg_testkit::shared_data;

/// Parses space-separated hex bytes.
pub fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|t| u8::from_str_radix(t, 16).expect("hex byte"))
        .collect()
}

/// Repeats `word` (little-endian) `n` times.
pub fn words(word: u16, n: usize) -> Vec<u8> {
    (0..n).flat_map(|_| word.to_le_bytes()).collect()
}

use core::time::Duration;
use lms200::emulator::{EmulatorCore, ScanSource};
use lms200::frame::wire_time_us;
use lms200::session::{Session, SessionEvent, Transmit};
use lms200::Baud;
use std::collections::VecDeque;

/// A session and an emulated LMS joined by a simulated line, in simulated time (quinn-style
/// `Pair`): no sleeps, no threads.
pub struct Pair<S: ScanSource> {
    /// The host side.
    pub session: Session,
    /// The device side.
    pub device: EmulatorCore<S>,
    /// Simulated time.
    pub now: Duration,
    /// The host port's rate.
    pub host_baud: Baud,
    /// Host bytes in flight, delivered at the given time.
    in_flight: VecDeque<(Duration, Vec<u8>)>,
    /// Every event the session produced, with its time.
    pub events: Vec<(Duration, SessionEvent)>,
    /// Every byte the device sent (what a recorder would see).
    pub line: Vec<u8>,
    /// When false the device is "unplugged": nothing crosses the line.
    pub connected: bool,
}

impl<S: ScanSource> Pair<S> {
    /// Joins a session and a device at time `now`.
    pub fn new(session: Session, device: EmulatorCore<S>, now: Duration) -> Self {
        let mut p = Pair {
            session,
            device,
            now,
            host_baud: Baud::B9600,
            in_flight: VecDeque::new(),
            events: Vec::new(),
            line: Vec::new(),
            connected: true,
        };
        p.drain();
        p
    }

    fn drain(&mut self) {
        while let Some(t) = self.session.poll_transmit() {
            match t {
                Transmit::SetBaud(b) => {
                    self.host_baud = b;
                    self.device.set_host_baud(Some(b.bits_per_second()));
                }
                Transmit::Write(e) => {
                    let bytes = e.as_bytes().to_vec();
                    let start = self
                        .in_flight
                        .back()
                        .map_or(self.now, |x| x.0.max(self.now));
                    let t = start
                        + Duration::from_micros(wire_time_us(
                            bytes.len(),
                            self.host_baud.bits_per_second(),
                        ));
                    self.in_flight.push_back((t, bytes));
                }
            }
        }
        while let Some(e) = self.session.poll_event() {
            self.events.push((self.now, e));
        }
    }

    /// Advances to the next thing that happens (at least 0.5 ms, at most `limit`).
    pub fn step(&mut self, limit: Duration) {
        let next = [
            self.session.poll_timeout(),
            self.device.poll_timeout(),
            self.in_flight.front().map(|x| x.0),
        ]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(self.now + limit);
        let hi = self.now + limit;
        let t = next.clamp((self.now + Duration::from_micros(500)).min(hi), hi);
        self.now = t;
        while self.in_flight.front().is_some_and(|x| x.0 <= t) {
            let (_, b) = self.in_flight.pop_front().unwrap();
            if self.connected {
                self.device.handle_input(t, &b);
            }
        }
        let mut buf = [0u8; 4096];
        let n = self.device.poll_transmit(t, &mut buf);
        if self.connected && n > 0 {
            self.line.extend_from_slice(&buf[..n]);
            self.session.handle_input(t, &buf[..n]);
        }
        self.session.handle_timeout(t);
        self.drain();
    }

    /// Runs until `until` (simulated).
    pub fn run_until(&mut self, until: Duration) {
        while self.now < until {
            self.step(until - self.now);
        }
    }

    /// Runs until `pred` holds for an event, or `timeout` passes; returns whether it held.
    pub fn run_until_event(
        &mut self,
        timeout: Duration,
        pred: impl Fn(&SessionEvent) -> bool,
    ) -> bool {
        let end = self.now + timeout;
        let mut seen = self.events.len();
        while self.now < end {
            self.step(end - self.now);
            if self.events[seen..].iter().any(|(_, e)| pred(e)) {
                return true;
            }
            seen = self.events.len();
        }
        false
    }

    /// Number of measurements received so far.
    pub fn measurements(&self) -> usize {
        self.events
            .iter()
            .filter(|(_, e)| matches!(e, SessionEvent::Measurement(_)))
            .count()
    }
}
