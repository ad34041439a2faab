//! IO glue (feature `serial`): the [`Session`] over a real serial port, with a [`Tap`] on the
//! line and the reconnection policy of [`crate::link`], and the [`EmulatorCore`] on a
//! pseudo-terminal.
//!
//! This is the only module that reads a clock or touches a port. The port is opened with
//! `serialport` without default features, so no libudev is needed; the pseudo-terminal comes
//! from `serialport::TTYPort::pair` (posix_openpt via nix), whose slave end also reports the
//! baud the host set, which the emulator uses to garble the line on a mismatch.

use crate::command::Baud;
use crate::emulator::{EmulatorConfig, EmulatorCore, EmulatorStats, Fault, ScanSource};
pub use crate::link::{Backoff, Cut, NoTap, Outage, Outages, Tap};
use crate::session::{
    Session, SessionConfig, SessionConfigError, SessionError, SessionEvent, Transmit,
};
use core::fmt;
use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Errors of the driver, each with the port path where it helps.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// The port does not exist (wrong path, adapter unplugged).
    #[error("serial port {path} not found (check the path, and that the adapter is plugged in)")]
    NotFound {
        /// The path.
        path: String,
    },
    /// No permission to open the port (on Linux: add the user to the `dialout` group).
    #[error("permission denied opening {path} (on Linux, add your user to the 'dialout' group)")]
    PermissionDenied {
        /// The path.
        path: String,
    },
    /// The LMS answered at no baud rate (cable, power, RS-232/422 jumper, crossed pins).
    #[error(
        "no answer from an LMS on {path} at 9600, 19200, 38400 or 500000 Bd (check power, cable, \
         the RS-232/RS-422 jumper, and that pins 2/3 are not double-crossed)"
    )]
    NoAnswer {
        /// The path.
        path: String,
    },
    /// The session failed for another reason.
    #[error("{path}: the session with the LMS failed")]
    Session {
        /// The path.
        path: String,
        /// The failure.
        source: SessionError,
    },
    /// Bad settings.
    #[error("cannot start the driver")]
    Config(#[source] SessionConfigError),
    /// The scanner was lost (the port, or the device's answers) for longer than
    /// [`DriverConfig::reconnect_timeout`].
    #[error(
        "{path}: scanner lost at {:.1} s ({cause}) and not back within the reconnect timeout of \
         {:.1} s",
        .lost_at.as_secs_f64(),
        .timeout.as_secs_f64()
    )]
    NotBack {
        /// The path.
        path: String,
        /// When the outage began (driver clock).
        lost_at: Duration,
        /// What was lost.
        cause: String,
        /// The reconnect timeout.
        timeout: Duration,
    },
    /// Any other IO or port error.
    #[error("cannot use {path} as a serial port")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: io::Error,
    },
}

/// An error and its causes, `outer: inner: …`.
fn with_causes(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}

fn open_error(path: &str, e: serialport::Error) -> DriverError {
    let path = path.to_owned();
    match e.kind() {
        serialport::ErrorKind::NoDevice => DriverError::NotFound { path },
        serialport::ErrorKind::Io(io::ErrorKind::NotFound) => DriverError::NotFound { path },
        serialport::ErrorKind::Io(io::ErrorKind::PermissionDenied) => {
            DriverError::PermissionDenied { path }
        }
        serialport::ErrorKind::Io(k) => DriverError::Io {
            path,
            source: io::Error::new(k, e.description),
        },
        _ => DriverError::Io {
            path,
            source: io::Error::other(e.description),
        },
    }
}

/// Opens `path` at `baud`, 8N1, no flow control.
pub fn open_port(path: &str, baud: Baud) -> Result<Box<dyn serialport::SerialPort>, DriverError> {
    if !std::path::Path::new(path).exists() {
        return Err(DriverError::NotFound {
            path: path.to_owned(),
        });
    }
    serialport::new(path, baud.bits_per_second())
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(Duration::from_millis(5))
        .open()
        .map_err(|e| open_error(path, e))
}

/// Driver settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DriverConfig {
    /// Port path, e.g. `/dev/ttyUSB0`.
    pub path: String,
    /// The session's settings.
    pub session: SessionConfig,
    /// First wait before reopening a lost port: 0.5 s (a quick replug, or a USB adapter
    /// re-enumerating in about a second, is caught at the first or second attempt).
    pub reconnect_interval: Duration,
    /// Longest wait between reopening attempts, which double from `reconnect_interval`: 5 s (a
    /// replug is noticed within 5 s, while a long outage costs one `open` per 5 s).
    pub reconnect_max_interval: Duration,
    /// How long an outage may last before [`Driver::poll`] returns [`DriverError::NotBack`];
    /// `None` (the default): retry forever.
    pub reconnect_timeout: Option<Duration>,
    /// How long "no answer at any baud" probes again instead of failing, from the start and
    /// from every reopening of the port. Zero by default (a wrong port fails fast); an LMS 200
    /// switched on with the host needs about 30 s of self-test before it answers.
    pub connect_timeout: Duration,
    /// Whether, once the device has been ready, a failed set-up that may be transient (no
    /// answer, no ACK or reply, NAKs, a malformed reply) starts an outage and restarts the
    /// set-up on the same port (true), or is returned as an error (false, the default).
    /// Refusals (configuration, variant, mode) are returned either way.
    pub retry_after_ready: bool,
}

impl DriverConfig {
    /// Settings for `path` with default session settings.
    pub fn new(path: impl Into<String>) -> Self {
        DriverConfig {
            path: path.into(),
            session: SessionConfig::default(),
            reconnect_interval: Duration::from_millis(500),
            reconnect_max_interval: Duration::from_secs(5),
            reconnect_timeout: None,
            connect_timeout: Duration::ZERO,
            retry_after_ready: false,
        }
    }
}

/// What the driver reports.
// Inline like `SessionEvent` (no allocation per scan).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum DriverEvent {
    /// An event of the session.
    Session(SessionEvent),
    /// The port vanished or failed ([`Driver::port_error`] says how); the driver will try to
    /// reopen it.
    Disconnected,
    /// An attempt to reopen the lost port failed.
    ReopenFailed {
        /// Why.
        error: String,
        /// Wait until the next attempt.
        retry_in: Duration,
    },
    /// The port was reopened; the set-up restarts.
    Reconnected,
    /// The set-up failed after the device had been ready; it restarts on the same port
    /// (with [`DriverConfig::retry_after_ready`]).
    SetupRestarted {
        /// The failure, with the port path.
        cause: String,
    },
    /// The device is ready again after an outage that began once it had been ready (it
    /// follows the [`SessionEvent::Ready`] that ended it).
    Recovered {
        /// How long the outage lasted.
        lost_for: Duration,
    },
}

/// Bytes read at most per read call.
const READ_CHUNK: usize = 1024;

/// The session over a serial port, with a [`Tap`] on the line and the reconnection policy of
/// its [`DriverConfig`].
pub struct Driver<T: Tap = NoTap> {
    cfg: DriverConfig,
    port: Option<Box<dyn serialport::SerialPort>>,
    session: Session,
    tap: T,
    epoch: Instant,
    backoff: Backoff,
    outages: Outages,
    pending: VecDeque<DriverEvent>,
    was_ready: bool,
    /// Until when "no answer at any baud" probes again.
    probe_until: Duration,
    /// When the line was last seen (the return of the last read): the session's timers and
    /// the events of a read are judged at that instant, not after the owner's work on the
    /// bytes, which would count processing time as line silence.
    line_seen: Duration,
    /// The last read (time, length in `buf`), whose tap call and timers wait until the owner
    /// has taken the events it caused.
    unfinished: Option<(Duration, usize)>,
    port_error: Option<String>,
    buf: [u8; READ_CHUNK],
}

impl<T: Tap> fmt::Debug for Driver<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Driver")
            .field("path", &self.cfg.path)
            .field("connected", &self.port.is_some())
            .field("session", &self.session)
            .field("outages", &self.outages)
            .finish()
    }
}

impl Driver<NoTap> {
    /// Opens the port and starts the session (baud detection first).
    pub fn open(cfg: DriverConfig) -> Result<Self, DriverError> {
        Driver::with_tap(cfg, NoTap)
    }
}

/// Whether a session failure may be transient: the line or device may have been in
/// transition (replug, reboot). Refusals are final.
fn retriable(e: SessionError) -> bool {
    matches!(
        e,
        SessionError::NoAnswer
            | SessionError::Timeout { .. }
            | SessionError::Nak { .. }
            | SessionError::BadReply { .. }
    )
}

impl<T: Tap> Driver<T> {
    /// Opens the port and starts the session, with `tap` on the line.
    pub fn with_tap(cfg: DriverConfig, tap: T) -> Result<Self, DriverError> {
        cfg.session.validate().map_err(DriverError::Config)?;
        let port = open_port(&cfg.path, cfg.session.probe_order()[0])?;
        let epoch = Instant::now();
        let session = Session::new(cfg.session, Duration::ZERO).map_err(DriverError::Config)?;
        Ok(Driver {
            backoff: Backoff::start(
                Duration::ZERO,
                cfg.reconnect_interval,
                cfg.reconnect_max_interval,
            ),
            probe_until: cfg.connect_timeout,
            cfg,
            port: Some(port),
            session,
            tap,
            epoch,
            outages: Outages::default(),
            pending: VecDeque::with_capacity(8),
            was_ready: false,
            line_seen: Duration::ZERO,
            unfinished: None,
            port_error: None,
            buf: [0; READ_CHUNK],
        })
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// The session (for its state and counters).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The session, to request operations (streaming on/off, one scan, reset).
    pub fn session_mut(&mut self) -> &mut Session {
        &mut self.session
    }

    /// The tap.
    pub fn tap(&self) -> &T {
        &self.tap
    }

    /// The tap, to act on what it has seen.
    pub fn tap_mut(&mut self) -> &mut T {
        &mut self.tap
    }

    /// Every loss of the scanner so far, and the ports reopened.
    pub fn outages(&self) -> &Outages {
        &self.outages
    }

    /// How the port was last lost (with its path), if it was.
    pub fn port_error(&self) -> Option<&str> {
        self.port_error.as_deref()
    }

    /// Time since the driver started (the clock the session, the tap and the outages use).
    pub fn elapsed(&self) -> Duration {
        self.now()
    }

    /// Returns the next event, running IO until one is ready or `max_wait` has passed. When no
    /// event is pending it runs at least one turn: a read (blocking at most 10 ms) or, while
    /// the port is lost, a reopening attempt or a wait of at most 20 ms for the next one. With
    /// `max_wait` zero it runs one turn per call, so that the owner acts between turns; a
    /// read's bytes reach the tap in the call after the one that returned their first event
    /// (in the same call when they caused none).
    pub fn poll(&mut self, max_wait: Duration) -> Result<Option<DriverEvent>, DriverError> {
        let deadline = Instant::now() + max_wait;
        let mut turned = false;
        loop {
            if let Some(e) = self.pending.pop_front() {
                return Ok(Some(e));
            }
            if let Some(e) = self.session.poll_event() {
                match self.on_session_event(e)? {
                    Some(e) => return Ok(Some(e)),
                    None => continue,
                }
            }
            if let Some((at, n)) = self.unfinished.take() {
                self.finish_read(at, n);
                turned = true;
                continue;
            }
            if turned && Instant::now() >= deadline {
                return Ok(None);
            }
            self.check_outage_length()?;
            if self.port.is_some() {
                self.read_turn();
            } else {
                self.reopen_turn();
            }
            turned = true;
        }
    }

    /// Applies the reconnection policy to a session event; `None` when it is handled here.
    fn on_session_event(&mut self, e: SessionEvent) -> Result<Option<DriverEvent>, DriverError> {
        let now = self.line_seen;
        let path = &self.cfg.path;
        Ok(Some(match e {
            SessionEvent::Failed(SessionError::NoAnswer) if now < self.probe_until => {
                // Not answering yet (still booting): probe again.
                self.session.restart(now);
                return Ok(None);
            }
            SessionEvent::Failed(err)
                if self.was_ready && self.cfg.retry_after_ready && retriable(err) =>
            {
                let cause = match err {
                    SessionError::NoAnswer => {
                        DriverError::NoAnswer { path: path.clone() }.to_string()
                    }
                    e => format!("{path}: {e}"),
                };
                self.outages.lose(now, cause.as_str());
                self.session.restart(now);
                DriverEvent::SetupRestarted { cause }
            }
            SessionEvent::Failed(SessionError::NoAnswer) => {
                return Err(DriverError::NoAnswer { path: path.clone() })
            }
            SessionEvent::Failed(source) => {
                return Err(DriverError::Session {
                    path: path.clone(),
                    source,
                })
            }
            SessionEvent::Ready => {
                let resumed = std::mem::replace(&mut self.was_ready, true);
                if let Some(o) = self.outages.ready(now) {
                    if resumed {
                        let lost_for = now.saturating_sub(o.lost_at);
                        self.pending.push_back(DriverEvent::Recovered { lost_for });
                    }
                }
                DriverEvent::Session(SessionEvent::Ready)
            }
            SessionEvent::PowerOn if self.was_ready => {
                self.outages
                    .lose(now, format!("{path}: LMS power-on (90h)"));
                DriverEvent::Session(SessionEvent::PowerOn)
            }
            SessionEvent::StreamLost if self.was_ready => {
                let cause = format!("{path}: no scan within the stream timeout");
                self.outages.lose(now, cause);
                DriverEvent::Session(SessionEvent::StreamLost)
            }
            e => DriverEvent::Session(e),
        }))
    }

    fn check_outage_length(&self) -> Result<(), DriverError> {
        let (Some(o), Some(timeout)) = (self.outages.in_progress(), self.cfg.reconnect_timeout)
        else {
            return Ok(());
        };
        if self.now() < o.lost_at + timeout {
            return Ok(());
        }
        Err(DriverError::NotBack {
            path: self.cfg.path.clone(),
            lost_at: o.lost_at,
            cause: o.cause.clone(),
            timeout,
        })
    }

    /// Writes what the session asks for, reads once and hands the bytes to the session.
    fn read_turn(&mut self) {
        self.line_seen = self.now();
        if let Err(e) = self.flush_transmits() {
            return self.lose_port(e);
        }
        let now = self.now();
        let wait = self
            .session
            .poll_timeout()
            .map_or(Duration::from_millis(10), |t| t.saturating_sub(now))
            .clamp(Duration::from_millis(1), Duration::from_millis(10));
        let Some(port) = self.port.as_mut() else {
            return;
        };
        let _ = port.set_timeout(wait);
        let r = port.read(&mut self.buf);
        self.line_seen = self.now();
        match r {
            // End of file on a hung-up tty whose device node is gone (unplugged).
            Ok(0) if !std::path::Path::new(&self.cfg.path).exists() => {
                self.lose_port(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "end of file, and the port is gone",
                ))
            }
            Ok(n) => {
                let n = n.min(READ_CHUNK);
                self.session.handle_input(self.line_seen, &self.buf[..n]);
                self.unfinished = Some((self.line_seen, n));
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::WouldBlock
                        | io::ErrorKind::Interrupted
                ) =>
            {
                self.unfinished = Some((self.line_seen, 0));
            }
            Err(e) => self.lose_port(e),
        }
    }

    /// The rest of a read, once its events are taken: the tap sees the bytes, then the
    /// session's timers run at the read's time.
    fn finish_read(&mut self, at: Duration, n: usize) {
        if n > 0 {
            self.tap.received(at, self.session.baud(), &self.buf[..n]);
        }
        self.session.handle_timeout(at);
    }

    fn flush_transmits(&mut self) -> io::Result<()> {
        while let Some(t) = self.session.poll_transmit() {
            let Some(port) = self.port.as_mut() else {
                return Ok(());
            };
            let now = self.epoch.elapsed();
            match t {
                Transmit::SetBaud(b) => {
                    self.tap.cut(now, Cut::BaudSet(b));
                    port.set_baud_rate(b.bits_per_second())
                        .and_then(|_| port.clear(serialport::ClearBuffer::Input))
                        .map_err(io::Error::from)?;
                }
                Transmit::Write(e) => {
                    port.write_all(e.as_bytes()).and_then(|_| port.flush())?;
                    self.tap.sent(now, e.as_bytes());
                }
            }
        }
        Ok(())
    }

    /// The port failed: an outage starts (unless one is in progress), reopening is scheduled.
    fn lose_port(&mut self, e: io::Error) {
        let now = self.now();
        self.tap.cut(now, Cut::PortLost);
        self.port = None;
        self.unfinished = None;
        self.backoff = Backoff::start(
            now,
            self.cfg.reconnect_interval,
            self.cfg.reconnect_max_interval,
        );
        let cause = format!("{}: {e}", self.cfg.path);
        self.outages.lose(now, cause.as_str());
        self.port_error = Some(cause);
        self.pending.push_back(DriverEvent::Disconnected);
    }

    /// Lost: reopens the same path when the backoff says so, else waits a little.
    fn reopen_turn(&mut self) {
        let now = self.now();
        self.line_seen = now;
        if !self.backoff.due(now) {
            // Short sleeps: the owner's checks (Ctrl-C, limits) stay responsive.
            let left = self.backoff.next_at().saturating_sub(now);
            std::thread::sleep(left.min(Duration::from_millis(20)));
            return;
        }
        self.outages.attempt();
        match open_port(&self.cfg.path, self.session.baud()) {
            Ok(p) => {
                self.port = Some(p);
                self.outages.reopened_at(now);
                self.probe_until = now + self.cfg.connect_timeout;
                self.tap.cut(now, Cut::PortReopened);
                // The whole set-up again: the device may have been power-cycled too.
                self.session.restart(now);
                self.pending.push_back(DriverEvent::Reconnected);
            }
            Err(e) => {
                self.backoff.failed(now);
                self.pending.push_back(DriverEvent::ReopenFailed {
                    error: with_causes(&e),
                    retry_in: self.backoff.delay(),
                });
            }
        }
    }
}

/// What the emulator thread is told.
enum Control {
    Fault(Fault),
    /// Close the pseudo-terminal, keep the device running; acknowledged when closed.
    Unplug(mpsc::Sender<()>),
    /// Open a new pseudo-terminal on the same device; answered with its path.
    Plug(mpsc::Sender<io::Result<String>>),
}

/// A new pseudo-terminal pair: master (1 ms read timeout), slave, slave path.
///
/// Both ends are replaced by close-on-exec duplicates: `TTYPort::pair` opens them inheritable,
/// and a child process started meanwhile (the host program in a test) would otherwise keep
/// the master open, so that closing it here would never hang the host's port up. (A child
/// forked in the few system calls between `pair` and the duplication still inherits them.)
fn pty_pair() -> io::Result<(serialport::TTYPort, serialport::TTYPort, String)> {
    use serialport::SerialPort;
    let (master, slave) = serialport::TTYPort::pair().map_err(io::Error::from)?;
    let mut master = master.try_clone_native().map_err(io::Error::from)?;
    let slave = slave.try_clone_native().map_err(io::Error::from)?;
    let path = slave
        .name()
        .ok_or_else(|| io::Error::other("pseudo-terminal without a name"))?;
    master
        .set_timeout(Duration::from_millis(1))
        .map_err(io::Error::from)?;
    Ok((master, slave, path))
}

/// Control of an emulator running on a pseudo-terminal in its own thread.
pub struct PtyEmulator {
    path: String,
    stop: Arc<AtomicBool>,
    control: mpsc::Sender<Control>,
    stats: Arc<Mutex<EmulatorStats>>,
    thread: Option<JoinHandle<()>>,
}

impl fmt::Debug for PtyEmulator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PtyEmulator")
            .field("path", &self.path)
            .finish()
    }
}

impl PtyEmulator {
    /// Starts an emulated LMS on a new pseudo-terminal pair; the host opens [`PtyEmulator::path`].
    pub fn spawn<S: ScanSource + Send + 'static>(
        cfg: EmulatorConfig,
        source: S,
    ) -> io::Result<Self> {
        use serialport::SerialPort;
        let (master, slave, path) = pty_pair()?;
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Mutex::new(EmulatorStats::default()));
        let (tx, rx) = mpsc::channel::<Control>();
        let (stop2, stats2) = (stop.clone(), stats.clone());
        let thread = std::thread::Builder::new()
            .name("lms200-emulator".into())
            .spawn(move || {
                let epoch = Instant::now();
                let mut dev = EmulatorCore::new(cfg, source, Duration::ZERO);
                let mut buf = [0u8; 4096];
                let mut line = Some((master, slave));
                while !stop2.load(Ordering::Relaxed) {
                    while let Ok(c) = rx.try_recv() {
                        match c {
                            Control::Fault(f) => dev.inject(f),
                            Control::Unplug(ack) => {
                                line = None;
                                let _ = ack.send(());
                            }
                            Control::Plug(ack) => {
                                let r = pty_pair().map(|(m, s, p)| {
                                    line = Some((m, s));
                                    p
                                });
                                let _ = ack.send(r);
                            }
                        }
                    }
                    let Some((master, slave)) = line.as_mut() else {
                        // Unplugged: the device runs on; what it sends is lost.
                        dev.set_host_baud(None);
                        let _ = dev.poll_transmit(epoch.elapsed(), &mut buf);
                        std::thread::sleep(Duration::from_millis(1));
                        continue;
                    };
                    // The host's termios on the shared slave tells its baud.
                    dev.set_host_baud(slave.baud_rate().ok());
                    match master.read(&mut buf) {
                        Ok(n) if n > 0 => dev.handle_input(epoch.elapsed(), &buf[..n]),
                        _ => {}
                    }
                    let n = dev.poll_transmit(epoch.elapsed(), &mut buf);
                    if n > 0 {
                        // Nobody reading: the bytes are lost, as on a real line.
                        let _ = master.write_all(&buf[..n]);
                    }
                    if let Ok(mut s) = stats2.lock() {
                        *s = dev.stats();
                    }
                }
                drop(line);
            })?;
        Ok(PtyEmulator {
            path,
            stop,
            control: tx,
            stats,
            thread: Some(thread),
        })
    }

    /// Unplugs the cable: closes the pseudo-terminal (the host's port hangs up and its path
    /// vanishes) while the emulated LMS stays powered, keeping its baud, configuration and
    /// mode (a streaming device streams on, into the void). Returns once closed.
    pub fn unplug(&self) {
        let (ack, done) = mpsc::channel();
        if self.control.send(Control::Unplug(ack)).is_ok() {
            let _ = done.recv();
        }
    }

    /// Plugs the cable back in: a new pseudo-terminal on the same emulated device; returns its
    /// path (also [`PtyEmulator::path`] from now on).
    pub fn replug(&mut self) -> io::Result<&str> {
        let (ack, answer) = mpsc::channel();
        self.control
            .send(Control::Plug(ack))
            .map_err(|_| io::Error::other("emulator stopped"))?;
        self.path = answer
            .recv()
            .map_err(|_| io::Error::other("emulator stopped"))??;
        Ok(&self.path)
    }

    /// The port path for the host (the pty's slave end, e.g. `/dev/pts/7`).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Injects a one-shot fault.
    pub fn inject(&self, f: Fault) {
        let _ = self.control.send(Control::Fault(f));
    }

    /// The emulator's counters.
    pub fn stats(&self) -> EmulatorStats {
        self.stats.lock().map(|s| *s).unwrap_or_default()
    }

    /// Whether the emulator thread is still running.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the emulator and closes the pseudo-terminal ("unplugs" it).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for PtyEmulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}
