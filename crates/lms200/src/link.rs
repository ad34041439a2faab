//! The link to the scanner across losses: when to reopen a lost port ([`Backoff`]), the record
//! of each loss ([`Outage`], [`Outages`]) and the observer of the line ([`Tap`]).
//!
//! Sans-IO like the session: every method is handed the time (the driver's clock, time since it
//! started); the driver (feature `serial`) applies them to a real port.

use crate::command::Baud;
use core::time::Duration;

/// An observer of every byte on the line, with its time: the middleware between the session
/// and the port (as a pcap writer sits over a network device). The driver calls it for every
/// chunk it reads and every telegram it writes, and tells it where the byte stream is cut.
pub trait Tap {
    /// Bytes read from the port at `at`, the host's line running at `baud`. Called once the
    /// events these bytes caused have been returned by `Driver::poll`, in the order read.
    fn received(&mut self, at: Duration, baud: Baud, bytes: &[u8]);

    /// A telegram written to the port at `at` (after the write succeeded).
    fn sent(&mut self, at: Duration, bytes: &[u8]) {
        let _ = (at, bytes);
    }

    /// The byte stream is cut at `at`: no byte received before continues a telegram after.
    fn cut(&mut self, at: Duration, why: Cut) {
        let _ = (at, why);
    }
}

/// Why the received byte stream is cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cut {
    /// The host's baud was set (pending input is discarded).
    BaudSet(Baud),
    /// The port failed or vanished.
    PortLost,
    /// The port was reopened.
    PortReopened,
}

/// A tap that sees nothing (the driver's default).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoTap;

impl Tap for NoTap {
    fn received(&mut self, _: Duration, _: Baud, _: &[u8]) {}
}

impl<T: Tap + ?Sized> Tap for &mut T {
    fn received(&mut self, at: Duration, baud: Baud, bytes: &[u8]) {
        (**self).received(at, baud, bytes);
    }
    fn sent(&mut self, at: Duration, bytes: &[u8]) {
        (**self).sent(at, bytes);
    }
    fn cut(&mut self, at: Duration, why: Cut) {
        (**self).cut(at, why);
    }
}

/// When to try reopening a lost port next: `first` after the loss, then intervals doubling up
/// to `max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    next_at: Duration,
    delay: Duration,
    max: Duration,
}

impl Backoff {
    /// The port was lost at `now`.
    pub fn start(now: Duration, first: Duration, max: Duration) -> Self {
        Backoff {
            next_at: now + first,
            delay: first,
            max: max.max(first),
        }
    }

    /// Whether an attempt is due at `now`.
    pub fn due(&self, now: Duration) -> bool {
        now >= self.next_at
    }

    /// When the next attempt is due.
    pub fn next_at(&self) -> Duration {
        self.next_at
    }

    /// The wait before the next attempt, from the last one (or the loss).
    pub fn delay(&self) -> Duration {
        self.delay
    }

    /// An attempt at `now` failed: wait twice as long (at most `max`).
    pub fn failed(&mut self, now: Duration) {
        self.delay = (self.delay * 2).min(self.max);
        self.next_at = now + self.delay;
    }
}

/// One loss of the scanner: of the port, or of the device while the port stayed (no answer,
/// power-on, stream lost). Times are the driver's clock.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outage {
    /// What was lost, with the port path (e.g. `/dev/ttyUSB0: end of file, and the port is gone`).
    pub cause: String,
    /// When the loss was noticed.
    pub lost_at: Duration,
    /// Attempts to reopen the port during this outage.
    pub reopen_attempts: u32,
    /// When the port was reopened (the last time, if it was reopened more than once).
    pub reopened_at: Option<Duration>,
    /// When the set-up finished again; `None` while the outage lasts.
    pub ready_at: Option<Duration>,
}

/// Every loss of a link, in order; the last is in progress while its `ready_at` is `None`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Outages {
    list: Vec<Outage>,
    reopened: u64,
}

impl Outages {
    /// Every outage so far.
    pub fn all(&self) -> &[Outage] {
        &self.list
    }

    /// Ports reopened so far.
    pub fn reopened(&self) -> u64 {
        self.reopened
    }

    /// The outage in progress.
    pub fn in_progress(&self) -> Option<&Outage> {
        self.list.last().filter(|o| o.ready_at.is_none())
    }

    fn in_progress_mut(&mut self) -> Option<&mut Outage> {
        self.list.last_mut().filter(|o| o.ready_at.is_none())
    }

    /// Starts an outage at `now` unless one is in progress (a failed set-up or the stream
    /// watchdog during an outage adds none); true when it started one.
    pub fn lose(&mut self, now: Duration, cause: impl Into<String>) -> bool {
        if self.in_progress().is_some() {
            return false;
        }
        self.list.push(Outage {
            cause: cause.into(),
            lost_at: now,
            reopen_attempts: 0,
            reopened_at: None,
            ready_at: None,
        });
        true
    }

    /// An attempt to reopen the port is made.
    pub fn attempt(&mut self) {
        if let Some(o) = self.in_progress_mut() {
            o.reopen_attempts += 1;
        }
    }

    /// The port was reopened at `now`.
    pub fn reopened_at(&mut self, now: Duration) {
        self.reopened += 1;
        if let Some(o) = self.in_progress_mut() {
            o.reopened_at = Some(now);
        }
    }

    /// The set-up finished at `now`: ends the outage in progress and returns it.
    pub fn ready(&mut self, now: Duration) -> Option<&Outage> {
        let o = self.in_progress_mut()?;
        o.ready_at = Some(now);
        Some(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reopening_waits_half_a_second_then_doubling_to_five() {
        let t0 = Duration::from_secs(10);
        let mut b = Backoff::start(t0, Duration::from_millis(500), Duration::from_secs(5));
        assert!(!b.due(t0 + Duration::from_millis(499)));
        assert!(b.due(t0 + Duration::from_millis(500)));
        let mut now = b.next_at();
        let mut waits = Vec::new();
        for _ in 0..6 {
            b.failed(now);
            waits.push((b.next_at() - now).as_secs_f64());
            now = b.next_at();
        }
        assert_eq!(waits, [1.0, 2.0, 4.0, 5.0, 5.0, 5.0]);
    }

    #[test]
    fn one_outage_until_the_session_is_ready_again() {
        let mut l = Outages::default();
        assert!(l.in_progress().is_none());
        assert!(l.lose(Duration::from_secs(1), "port"));
        // The stream watchdog or a failed set-up during the same outage adds none.
        assert!(!l.lose(Duration::from_secs(2), "stream"));
        assert_eq!(l.in_progress().map(|o| o.cause.as_str()), Some("port"));
        l.attempt();
        l.reopened_at(Duration::from_millis(2500));
        let o = l.ready(Duration::from_secs(3)).cloned().unwrap();
        assert_eq!(o.reopen_attempts, 1);
        assert_eq!(o.reopened_at, Some(Duration::from_millis(2500)));
        assert!(l.in_progress().is_none());
        assert!(l.ready(Duration::from_secs(4)).is_none());
        assert!(l.lose(Duration::from_secs(4), "power-on"));
        assert_eq!((l.all().len(), l.reopened()), (2, 1));
    }
}
