//! IO glue (feature `serial`): the [`Session`] over a real serial port, with reconnection, and
//! the [`EmulatorCore`] on a pseudo-terminal.
//!
//! This is the only module that reads a clock or touches a port. The port is opened with
//! `serialport` without default features, so no libudev is needed; the pseudo-terminal comes
//! from `serialport::TTYPort::pair` (posix_openpt via nix), whose slave end also reports the
//! baud the host set, which the emulator uses to garble the line on a mismatch.

use crate::command::Baud;
use crate::emulator::{EmulatorConfig, EmulatorCore, EmulatorStats, Fault, ScanSource};
use crate::session::{
    Session, SessionConfig, SessionConfigError, SessionError, SessionEvent, Transmit,
};
use core::fmt;
use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Errors of the driver, each with the port path where it helps.
#[derive(Debug)]
pub enum DriverError {
    /// The port does not exist (wrong path, adapter unplugged).
    NotFound {
        /// The path.
        path: String,
    },
    /// No permission to open the port (on Linux: add the user to the `dialout` group).
    PermissionDenied {
        /// The path.
        path: String,
    },
    /// The LMS answered at no baud rate (cable, power, RS-232/422 jumper, crossed pins).
    NoAnswer {
        /// The path.
        path: String,
    },
    /// The session failed for another reason.
    Session(SessionError),
    /// Bad settings.
    Config(SessionConfigError),
    /// Any other IO or port error.
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: io::Error,
    },
}

impl fmt::Display for DriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DriverError::NotFound { path } => write!(f, "serial port {path} not found"),
            DriverError::PermissionDenied { path } => write!(
                f,
                "permission denied opening {path} (on Linux, add your user to the 'dialout' group)"
            ),
            DriverError::NoAnswer { path } => write!(
                f,
                "no answer from an LMS on {path} at 9600, 19200, 38400 or 500000 Bd \
                 (check power, cable, the RS-232/RS-422 jumper, and that pins 2/3 are not double-crossed)"
            ),
            DriverError::Session(e) => write!(f, "{e}"),
            DriverError::Config(e) => write!(f, "{e}"),
            DriverError::Io { path, source } => write!(f, "{path}: {source}"),
        }
    }
}

impl std::error::Error for DriverError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            DriverError::Io { source, .. } => Some(source),
            DriverError::Session(e) => Some(e),
            DriverError::Config(e) => Some(e),
            _ => None,
        }
    }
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
    /// Interval between attempts to reopen a vanished port: 1 s (a USB adapter re-enumerates
    /// within about a second).
    pub reconnect_interval: Duration,
    /// Whether "no answer at any baud" after a reconnection is retried (true) or returned as an
    /// error (false, the default at first connection: a wrong port should fail fast).
    pub retry_no_answer: bool,
}

impl DriverConfig {
    /// Settings for `path` with default session settings.
    pub fn new(path: impl Into<String>) -> Self {
        DriverConfig {
            path: path.into(),
            session: SessionConfig::default(),
            reconnect_interval: Duration::from_secs(1),
            retry_no_answer: false,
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
    /// The port vanished or failed; the driver will try to reopen it.
    Disconnected,
    /// The port was reopened; the set-up restarts.
    Reconnected,
}

/// The session over a serial port.
pub struct Driver {
    cfg: DriverConfig,
    port: Option<Box<dyn serialport::SerialPort>>,
    session: Session,
    epoch: Instant,
    next_reconnect: Instant,
    pending: std::collections::VecDeque<DriverEvent>,
    was_connected_once: bool,
}

impl fmt::Debug for Driver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Driver")
            .field("path", &self.cfg.path)
            .field("connected", &self.port.is_some())
            .field("session", &self.session)
            .finish()
    }
}

impl Driver {
    /// Opens the port and starts the session (baud detection first).
    pub fn open(cfg: DriverConfig) -> Result<Self, DriverError> {
        cfg.session.validate().map_err(DriverError::Config)?;
        let first = cfg.session.probe_order()[0];
        let port = open_port(&cfg.path, first)?;
        let epoch = Instant::now();
        let session = Session::new(cfg.session, Duration::ZERO).map_err(DriverError::Config)?;
        Ok(Driver {
            next_reconnect: epoch,
            cfg,
            port: Some(port),
            session,
            epoch,
            pending: std::collections::VecDeque::with_capacity(8),
            was_connected_once: false,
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

    /// Time since the driver started (the clock the session and measurements use).
    pub fn elapsed(&self) -> Duration {
        self.now()
    }

    fn disconnect(&mut self) {
        if self.port.take().is_some() {
            self.pending.push_back(DriverEvent::Disconnected);
        }
        self.next_reconnect = Instant::now() + self.cfg.reconnect_interval;
    }

    fn flush_transmits(&mut self) {
        while let Some(t) = self.session.poll_transmit() {
            let Some(port) = self.port.as_mut() else {
                return;
            };
            let r = match t {
                Transmit::SetBaud(b) => port
                    .set_baud_rate(b.bits_per_second())
                    .and_then(|_| port.clear(serialport::ClearBuffer::Input))
                    .map_err(io::Error::from),
                Transmit::Write(e) => port.write_all(e.as_bytes()).and_then(|_| port.flush()),
            };
            if r.is_err() {
                self.disconnect();
                return;
            }
        }
    }

    /// Runs IO for at most `max_wait` and returns the next event, if any.
    pub fn poll(&mut self, max_wait: Duration) -> Result<Option<DriverEvent>, DriverError> {
        let deadline = Instant::now() + max_wait;
        loop {
            if let Some(e) = self.pending.pop_front() {
                return Ok(Some(e));
            }
            if let Some(e) = self.session.poll_event() {
                match e {
                    SessionEvent::Failed(SessionError::NoAnswer) => {
                        if self.cfg.retry_no_answer && self.was_connected_once {
                            self.disconnect();
                        } else {
                            return Err(DriverError::NoAnswer {
                                path: self.cfg.path.clone(),
                            });
                        }
                    }
                    SessionEvent::Failed(err) => return Err(DriverError::Session(err)),
                    SessionEvent::Ready => {
                        self.was_connected_once = true;
                        return Ok(Some(DriverEvent::Session(SessionEvent::Ready)));
                    }
                    e => return Ok(Some(DriverEvent::Session(e))),
                }
                continue;
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            if self.port.is_none() {
                if Instant::now() < self.next_reconnect {
                    std::thread::sleep(
                        Duration::from_millis(20).min(deadline - Instant::now().min(deadline)),
                    );
                    continue;
                }
                match open_port(&self.cfg.path, self.cfg.session.probe_order()[0]) {
                    Ok(p) => {
                        self.port = Some(p);
                        let now = self.now();
                        self.session.restart(now);
                        self.pending.push_back(DriverEvent::Reconnected);
                    }
                    Err(_) => self.next_reconnect = Instant::now() + self.cfg.reconnect_interval,
                }
                continue;
            }
            self.flush_transmits();
            let now = self.now();
            let wait = self
                .session
                .poll_timeout()
                .map_or(Duration::from_millis(10), |t| t.saturating_sub(now))
                .clamp(Duration::from_millis(1), Duration::from_millis(10));
            let mut buf = [0u8; 1024];
            let Some(port) = self.port.as_mut() else {
                continue;
            };
            let _ = port.set_timeout(wait);
            match port.read(&mut buf) {
                // End of file on a hung-up tty whose device node is gone (unplugged).
                Ok(0) if !std::path::Path::new(&self.cfg.path).exists() => self.disconnect(),
                Ok(0) => {}
                Ok(n) => {
                    let now = self.now();
                    self.session.handle_input(now, &buf[..n]);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut
                            | io::ErrorKind::WouldBlock
                            | io::ErrorKind::Interrupted
                    ) => {}
                Err(_) => self.disconnect(),
            }
            let now = self.now();
            self.session.handle_timeout(now);
            self.flush_transmits();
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
