//! `fsg-cli run --port PATH`: SLAM live on an LMS 200 (or `fsg-cli emulate`).
//!
//! The `lms200` session (baud detection, target baud, variant, mm units, streaming) runs over
//! the serial port in a loop like `lms200::driver::Driver`'s, with one addition: every byte
//! read is also given to a second decoder, the *tap*, whose CRC-valid telegrams are what the
//! pipeline is fed and what `--record` writes (see [`crate::telegrams`]). Feeding from the tap
//! rather than from the session's measurement events is what makes a replay of the recording
//! reproduce the run exactly: both apply [`telegrams::scan_words`] to the same telegram bytes
//! with the same receive times. The pipeline is built when the session is ready (the device's
//! measuring mode, hence the range mode, is then known); only telegrams after that are fed.
//!
//! Stamps: the receive time of a telegram, i.e. the host's monotonic clock since the run
//! started, read when the port read that completed the telegram returned (resolution: one read,
//! ≤ 10 ms of blocking). The LMS 200 has no clock of its own to stamp scans with.
//!
//! Reconnection: when the port fails (a USB adapter unplugged: the read or write errors, or
//! the read hits end of file and the path is gone), the run keeps its pipeline, recording and
//! results folder, reports the loss and tries to reopen the same path after 0.5 s, then at
//! intervals doubling to 5 s ([`Backoff`]), forever or until `--reconnect-timeout`. On the
//! reopened port the whole `lms200` set-up runs again (baud detection, target baud, variant,
//! continuous mode) and the same pipeline is fed on, with stamps on the same clock. Everything
//! read before the failure was already handled (each read goes to the session and the tap as it
//! returns); a telegram cut by the loss can never complete and is dropped, counted in the
//! summary (`live.partial_telegrams_dropped`). The same outage logic covers a device that stops
//! answering while the port stays (its power lost): once the pipeline runs, "no answer at any
//! baud" probes on instead of ending the run. The `lms200` driver's own reconnection is not used
//! because it does not expose the bytes the tap needs.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::args::{base_from, mode_name, ModeArg};
use crate::lmsformat::{core_variant, range_mode, range_mode_name};
use crate::telegrams::{self, stamp_of, TelegramWriter};
use crate::{output, run};
use fsg_core::sensor::RangeMode;
use fsg_core::PipelineConfig;
use lms200::decoder::{Decoder, DecoderConfig, Event};
use lms200::session::{Session, SessionConfig, SessionError, SessionEvent, Transmit, MAX_VALUES};
use lms200::{Baud, Variant};

/// Arguments of `fsg-cli run`.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Serial port of the LMS 200 (e.g. /dev/ttyUSB0, or the path `fsg-cli emulate` prints).
    #[arg(long)]
    pub port: PathBuf,
    /// Line rate to run at: 38400 (RS-232's fastest) or 500000 (RS-422). 9600 and 19200 work too.
    #[arg(long, default_value_t = 38400)]
    pub baud: u32,
    /// Variant to set, ANGLE/RESOLUTION in degrees.
    #[arg(long, default_value = "180/0.5")]
    pub variant: Variant,
    /// Which system (lidar-only either way: the LMS gives no odometry; the baseline then has
    /// no motion prediction).
    /// Default paper; not with --config.
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Pipeline configuration file (TOML; `fsg-cli config` prints the defaults). The variant,
    /// range mode and scan rate are the device's.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Record every received telegram to this MCAP file (replay it with `fsg-cli replay`).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Results folder.
    #[arg(long, default_value = "out/live")]
    pub out: PathBuf,
    /// Stop after this many scans fed to the pipeline.
    #[arg(long)]
    pub max_scans: Option<u64>,
    /// Stop after this many seconds from the start.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Keep probing the baud rates for this long (s) when the LMS does not answer at first:
    /// an LMS 200 switched on with the host needs about 30 s of self-test before it answers.
    #[arg(long, default_value_t = 40.0)]
    pub connect_timeout: f64,
    /// Give up (write the results and exit with an error) when the scanner is lost for longer
    /// than this (s): the port gone and not back, or the device not answering again. Default:
    /// retry forever (Ctrl-C ends the run).
    #[arg(long)]
    pub reconnect_timeout: Option<f64>,
    /// No status line.
    #[arg(long)]
    pub quiet: bool,
}

/// Scans per second the LMS delivers in continuous mode at a baud (one B0h every N scan
/// periods, N = ⌈wire time / scan period⌉, `lms200-protocol.md` §8.3): the rate the grid's
/// per-update evidence is scaled to.
pub fn delivered_rate_hz(baud_bps: u32, variant: fsg_core::sensor::Variant) -> f64 {
    let bytes = 2 * variant.beam_count() + 10; // STX, address, length 2, B0h, info 2, values, status, CRC 2
    let wire_s = bytes as f64 * 10.0 / f64::from(baud_bps.max(1));
    let period = variant.scan_period_s();
    let n = (wire_s / period).ceil().max(1.0);
    1.0 / (n * period)
}

/// The pipeline configuration of a live run (and of the replay of its recording).
pub fn live_config(
    base: PipelineConfig,
    variant: Variant,
    range: RangeMode,
    baud_bps: u32,
) -> PipelineConfig {
    let mut c = base;
    c.sensor.variant = core_variant(variant);
    c.sensor.range_mode = range;
    c.grid = c
        .grid
        .scaled_to_rate(delivered_rate_hz(baud_bps, c.sensor.variant));
    c
}

/// Telegrams kept before the session is ready, to be recorded once the channel exists (the
/// set-up takes a few seconds: a few dozen telegrams); beyond this they are not recorded.
const MAX_SETUP_TELEGRAMS: usize = 4096;

/// What the tap does with telegrams.
struct Tap {
    decoder: Decoder,
    rec: Option<TelegramWriter>,
    setup: Vec<(u64, Vec<u8>)>,
    setup_dropped: u64,
    runner: Option<run::Runner>,
    beams: usize,
    words: [u16; MAX_VALUES],
    fed: u64,
    not_scans: u64,
    error: Option<String>,
    /// Receive time given to the last telegram (ns).
    last_ns: u64,
}

impl Tap {
    /// Takes `bytes`, read at `now` from a line at `baud_bps`. A read that completes several
    /// telegrams (the adapter or a busy host delivered them in one burst) would give them one
    /// receive time; a telegram cannot complete sooner after the one before than its own bytes
    /// take on the wire (10 bits a byte), so each gets at least that much after the previous
    /// one: stamps keep increasing, and the recording holds the times the pipeline used.
    fn feed(&mut self, now: Duration, bytes: &[u8], baud_bps: u32) {
        let read_ns = u64::try_from(now.as_nanos()).unwrap_or(u64::MAX);
        let Tap {
            decoder,
            rec,
            setup,
            setup_dropped,
            runner,
            beams,
            words,
            fed,
            not_scans,
            error,
            last_ns,
        } = self;
        decoder.feed(bytes, |ev| {
            let Event::Telegram(t) = ev else { return };
            let wire_ns = t.as_bytes().len() as u64 * 10_000_000_000 / u64::from(baud_bps.max(1));
            let ns = read_ns.max(last_ns.saturating_add(wire_ns));
            *last_ns = ns;
            if let Some(w) = rec.as_mut() {
                let r = if runner.is_some() {
                    w.write(ns, t.as_bytes())
                } else {
                    if setup.len() < MAX_SETUP_TELEGRAMS {
                        setup.push((ns, t.as_bytes().to_vec()));
                    } else {
                        *setup_dropped += 1;
                    }
                    Ok(())
                };
                if let Err(e) = r {
                    error.get_or_insert(e);
                }
            }
            if let Some(r) = runner.as_mut() {
                match telegrams::scan_words(&t, *beams, words) {
                    Some(w) => {
                        r.words(w, stamp_of(ns), None);
                        *fed += 1;
                    }
                    None => *not_scans += 1,
                }
            }
        });
    }
}

fn no_answer(port: &str) -> String {
    format!(
        "no answer from an LMS on {port} at 9600, 19200, 38400 or 500000 Bd (check power, cable, \
         the RS-232/RS-422 jumper, and that pins 2/3 are not double-crossed)"
    )
}

/// First wait before reopening a lost port: a quick replug, or a USB adapter re-enumerating
/// (about a second), is caught on the first or second attempt.
const REOPEN_FIRST: Duration = Duration::from_millis(500);
/// Longest wait between reopening attempts: a replug is noticed within 5 s, while a long
/// outage costs one `open` (and one log line) per 5 s.
const REOPEN_MAX: Duration = Duration::from_secs(5);

/// When to try reopening a lost port next: [`REOPEN_FIRST`] after the loss, then intervals
/// doubling up to [`REOPEN_MAX`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Backoff {
    next_at: Duration,
    delay: Duration,
}

impl Backoff {
    fn start(now: Duration) -> Self {
        Backoff {
            next_at: now + REOPEN_FIRST,
            delay: REOPEN_FIRST,
        }
    }

    fn due(&self, now: Duration) -> bool {
        now >= self.next_at
    }

    /// An attempt at `now` failed: wait twice as long (at most [`REOPEN_MAX`]).
    fn failed(&mut self, now: Duration) {
        self.delay = (self.delay * 2).min(REOPEN_MAX);
        self.next_at = now + self.delay;
    }
}

/// One loss of the scanner (times since the run started), for the summary.
#[derive(Debug, Clone)]
struct Outage {
    cause: String,
    lost_at: Duration,
    reopen_attempts: u32,
    reopened_at: Option<Duration>,
    ready_at: Option<Duration>,
}

impl Outage {
    fn json(&self) -> serde_json::Value {
        let s = |d: Option<Duration>| d.map(|d| d.as_secs_f64());
        serde_json::json!({
            "cause": self.cause,
            "lost_at_s": self.lost_at.as_secs_f64(),
            "reopen_attempts": self.reopen_attempts,
            "reopened_at_s": s(self.reopened_at),
            "ready_at_s": s(self.ready_at),
        })
    }
}

/// The link to the scanner across losses.
struct Link {
    /// Every loss; the last is in progress while its `ready_at` is `None`.
    outages: Vec<Outage>,
    /// Until when "no answer at any baud" just probes again: the connect timeout from the
    /// start, and again from every reopening (a replugged LMS may be booting).
    probe_until: Duration,
    /// Range mode and line rate the pipeline was built for.
    built_for: Option<(RangeMode, u32)>,
    /// Ports reopened.
    reopened: u64,
    /// Telegrams cut by a loss of the port (begun, never completed).
    partial_dropped: u64,
    /// Bytes buffered in the tap when the port was lost (the cut telegrams' beginnings).
    bytes_dropped: u64,
}

impl Link {
    fn in_outage(&self) -> Option<&Outage> {
        self.outages.last().filter(|o| o.ready_at.is_none())
    }

    /// Starts an outage at `now` unless one is in progress; true when it started one.
    fn lose(&mut self, now: Duration, cause: String) -> bool {
        if self.in_outage().is_some() {
            return false;
        }
        self.outages.push(Outage {
            cause,
            lost_at: now,
            reopen_attempts: 0,
            reopened_at: None,
            ready_at: None,
        });
        true
    }
}

/// Whether a session failure after the pipeline was built is worth another set-up: the line
/// or device may have been in transition (replug, reboot). Refusals are final.
fn retriable(e: SessionError) -> bool {
    matches!(
        e,
        SessionError::NoAnswer
            | SessionError::Timeout { .. }
            | SessionError::Nak { .. }
            | SessionError::BadReply { .. }
    )
}

/// Runs `run`.
pub fn run(a: &RunArgs) -> Result<(), String> {
    let baud = Baud::from_bits_per_second(a.baud).ok_or_else(|| {
        format!(
            "unsupported baud {}: use 9600, 19200, 38400 or 500000",
            a.baud
        )
    })?;
    if let Some(d) = a.duration {
        if !d.is_finite() || d <= 0.0 {
            return Err(format!("invalid duration {d}"));
        }
    }
    if !a.connect_timeout.is_finite() || a.connect_timeout < 0.0 {
        return Err(format!("invalid connect timeout {}", a.connect_timeout));
    }
    let reconnect_timeout = match a.reconnect_timeout {
        Some(t) if !t.is_finite() || t < 0.0 => {
            return Err(format!("invalid reconnect timeout {t}"))
        }
        t => t.map(Duration::from_secs_f64),
    };
    // Where the results and the recording go is checked before the sensor is touched: a live
    // session cannot be repeated.
    crate::output::prepare_dir(&a.out, "results folder --out")?;
    if let Some(p) = &a.record {
        crate::output::prepare_file(p, "recording --record")?;
    }
    let port_name = a
        .port
        .to_str()
        .ok_or_else(|| format!("port path {} is not UTF-8", a.port.display()))?
        .to_owned();
    let scfg = SessionConfig {
        target_baud: baud,
        variant: Some(a.variant),
        stream: true,
        ..SessionConfig::default()
    };
    scfg.validate().map_err(|e| e.to_string())?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .map_err(|e| format!("cannot install the Ctrl-C handler: {e}"))?;
    }
    // A wrong path fails fast; only a port that was open is waited for.
    let mut port = Some(
        lms200::driver::open_port(&port_name, scfg.probe_order()[0]).map_err(|e| e.to_string())?,
    );
    let rec = match &a.record {
        Some(p) => Some(TelegramWriter::create(p)?),
        None => None,
    };
    let epoch = Instant::now();
    let mut session = Session::new(scfg, Duration::ZERO).map_err(|e| e.to_string())?;
    let beams = core_variant(a.variant).beam_count();
    let mut tap = Tap {
        decoder: Decoder::new(DecoderConfig::default()),
        rec,
        setup: Vec::new(),
        setup_dropped: 0,
        runner: None,
        beams,
        words: [0; MAX_VALUES],
        fed: 0,
        not_scans: 0,
        error: None,
        last_ns: 0,
    };
    let mut link = Link {
        outages: Vec::new(),
        probe_until: Duration::from_secs_f64(a.connect_timeout),
        built_for: None,
        reopened: 0,
        partial_dropped: 0,
        bytes_dropped: 0,
    };
    let mut backoff = Backoff::start(Duration::ZERO);
    let mut buf = [0u8; 1024];
    let mut status_at = Duration::ZERO;
    let mut status_fed = 0u64;
    let mut end_reason = "ctrl-c";
    let mut failure: Option<String> = None;
    loop {
        if let Some(w) = tap.rec.as_mut() {
            if let Err(e) = w.tick(epoch.elapsed()) {
                tap.error.get_or_insert(e);
            }
        }
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if a.max_scans.is_some_and(|m| tap.fed >= m) {
            end_reason = "max-scans";
            break;
        }
        if a.duration
            .is_some_and(|d| epoch.elapsed().as_secs_f64() >= d)
        {
            end_reason = "duration";
            break;
        }
        if let Some(e) = tap.error.take() {
            failure = Some(e);
            break;
        }
        if let (Some(o), Some(t)) = (link.in_outage(), reconnect_timeout) {
            if epoch.elapsed() >= o.lost_at + t {
                failure = Some(format!(
                    "{port_name}: scanner lost at {:.1} s ({}) and not back within the \
                     reconnect timeout of {:.1} s",
                    o.lost_at.as_secs_f64(),
                    o.cause,
                    t.as_secs_f64()
                ));
                break;
            }
        }
        let Some(p) = port.as_mut() else {
            // Lost: reopen the same path when the backoff says so.
            let now = epoch.elapsed();
            if !backoff.due(now) {
                let left = backoff.next_at.saturating_sub(now);
                // Short sleeps: Ctrl-C and the limits stay responsive.
                std::thread::sleep(left.min(Duration::from_millis(20)));
                continue;
            }
            if let Some(o) = link.outages.last_mut() {
                o.reopen_attempts += 1;
            }
            match lms200::driver::open_port(&port_name, session.baud()) {
                Ok(p) => {
                    port = Some(p);
                    link.reopened += 1;
                    link.probe_until = now + Duration::from_secs_f64(a.connect_timeout);
                    if let Some(o) = link.outages.last_mut() {
                        o.reopened_at = Some(now);
                    }
                    // The whole set-up again: the device may have been power-cycled too.
                    tap.decoder.clear();
                    session.restart(now);
                    if !a.quiet {
                        eprintln!("\n{port_name} reopened: set-up restarts");
                    }
                }
                Err(e) => {
                    backoff.failed(now);
                    if !a.quiet {
                        eprint!(
                            "\r{port_name} lost ({e}); next attempt in {:.1} s   ",
                            backoff.delay.as_secs_f64()
                        );
                    }
                }
            }
            continue;
        };
        // Line output the session asks for.
        let mut port_error = None;
        // When the line was last seen (the read's return): the session's timers (inter-byte,
        // ACK, stream watchdog) are judged at that instant, not after the pipeline's work on
        // the bytes, which would count processing time as line silence.
        let mut line_seen = epoch.elapsed();
        while let Some(t) = session.poll_transmit() {
            let r = match t {
                Transmit::SetBaud(b) => {
                    tap.decoder.clear();
                    p.set_baud_rate(b.bits_per_second())
                        .and_then(|_| p.clear(serialport::ClearBuffer::Input))
                        .map_err(std::io::Error::from)
                }
                Transmit::Write(e) => p.write_all(e.as_bytes()).and_then(|_| p.flush()),
            };
            if let Err(e) = r {
                port_error = Some(e);
                break;
            }
        }
        let now = epoch.elapsed();
        let wait = session
            .poll_timeout()
            .map_or(Duration::from_millis(10), |t| t.saturating_sub(now))
            .clamp(Duration::from_millis(1), Duration::from_millis(10));
        if port_error.is_none() {
            let _ = p.set_timeout(wait);
            let r = p.read(&mut buf);
            line_seen = epoch.elapsed();
            match r {
                // End of file: a hung-up tty whose device node is gone (unplugged).
                Ok(0) if !a.port.exists() => {
                    port_error = Some(std::io::Error::new(
                        std::io::ErrorKind::UnexpectedEof,
                        "end of file, and the port is gone",
                    ))
                }
                Ok(0) => {}
                Ok(n) => {
                    let now = line_seen;
                    session.handle_input(now, &buf[..n]);
                    if let Err(e) = drain(&mut session, &mut tap, &mut link, a, &port_name, now) {
                        failure = Some(e);
                        break;
                    }
                    tap.feed(now, &buf[..n], session.baud().bits_per_second());
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::Interrupted
                    ) => {}
                Err(e) => port_error = Some(e),
            }
        }
        if let Some(e) = port_error {
            // Everything read so far has been handled; only a telegram the loss cut is lost.
            let now = epoch.elapsed();
            if tap.decoder.has_partial() {
                link.partial_dropped += 1;
            }
            link.bytes_dropped += tap.decoder.buffered() as u64;
            tap.decoder.clear();
            port = None;
            backoff = Backoff::start(now);
            let cause = format!("{port_name}: {e}");
            if !a.quiet {
                eprintln!(
                    "\n{cause}: scanner lost after {} scans; the map is kept, reopening in {:.1} s",
                    tap.fed,
                    REOPEN_FIRST.as_secs_f64()
                );
            }
            link.lose(now, cause);
            continue;
        }
        session.handle_timeout(line_seen);
        if let Err(e) = drain(&mut session, &mut tap, &mut link, a, &port_name, line_seen) {
            failure = Some(e);
            break;
        }
        let now = epoch.elapsed();
        if !a.quiet && now >= status_at + Duration::from_millis(500) {
            let dt = (now - status_at).as_secs_f64();
            let d = session.decoder_stats();
            eprint!(
                "\r{} scans, {:.1} Hz, CRC errors {}, skipped {} B, map {} segments   ",
                tap.fed,
                (tap.fed - status_fed) as f64 / dt,
                d.crc_errors,
                d.skipped_bytes,
                tap.runner
                    .as_ref()
                    .map_or(0, |r| r.pipeline.ekf().map().len())
            );
            status_at = now;
            status_fed = tap.fed;
        }
    }
    if !a.quiet {
        eprintln!();
    }
    let elapsed = epoch.elapsed().as_secs_f64();
    let d = session.decoder_stats();
    let st = session.stats();
    if let Some(w) = tap.rec.take() {
        w.finish()?;
    }
    let Some(runner) = tap.runner.take() else {
        return Err(failure.unwrap_or_else(|| {
            format!("{port_name}: the session never became ready; no scan was processed")
        }));
    };
    let mut result = runner.finish();
    result.config = a
        .config
        .as_deref()
        .map(crate::config::load)
        .transpose()?
        .or_else(|| Some(crate::args::base_config(a.mode.unwrap_or(ModeArg::Paper))));
    result.config_notes = vec![
        "The live run then took the variant and range mode from the device and scaled the \
         grid evidence to the delivered scan rate."
            .into(),
    ];
    let title = format!("fsgslam live: {port_name}");
    let mut s = output::write_all(&a.out, &result, &title)?;
    s["live"] = serde_json::json!({
        "port": port_name,
        "end": if failure.is_some() { "error" } else { end_reason },
        "error": failure,
        "seconds": elapsed,
        "scans_fed": tap.fed,
        "other_telegrams": tap.not_scans,
        "telegrams": d.telegrams,
        "crc_errors": d.crc_errors,
        "skipped_bytes": d.skipped_bytes,
        "rejected_headers": d.rejected_headers,
        "inter_byte_timeouts": d.timeouts,
        "requests": st.requests,
        "retries": st.retries,
        "naks": st.naks,
        "measurements": st.measurements,
        "setup_telegrams_not_recorded": tap.setup_dropped,
        "record": a.record.as_ref().map(|p| p.display().to_string()),
        "reconnects": link.reopened,
        "partial_telegrams_dropped": link.partial_dropped,
        "bytes_dropped_at_losses": link.bytes_dropped,
        "outages": link.outages.iter().map(Outage::json).collect::<Vec<_>>(),
    });
    let text = serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?;
    std::fs::write(a.out.join("summary.json"), &text).map_err(|e| e.to_string())?;
    println!("{text}");
    eprintln!(
        "{} scans in {elapsed:.1} s; results in {}/",
        tap.fed,
        a.out.display()
    );
    match failure {
        // The results of what was read are written; the failure is still an error.
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// How a ready session's device measures: units, measuring mode and their range mode.
fn measuring(
    session: &Session,
    port: &str,
) -> Result<(lms200::Units, lms200::MeasuringMode, RangeMode), String> {
    let cfg = session
        .device_config()
        .ok_or_else(|| format!("{port}: ready without a device configuration"))?;
    let units = cfg.unit().unwrap_or(lms200::Units::Millimetres);
    let mode = cfg
        .mode()
        .unwrap_or(lms200::MeasuringMode::Bits13FieldsAbDazzle);
    let range = range_mode(units, mode).ok_or_else(|| {
        format!(
            "{port}: measuring mode {:#04x} in {units:?} is not a range mode the sensor model \
             knows",
            mode.code()
        )
    })?;
    Ok((units, mode, range))
}

/// Handles the session's events; builds the pipeline (and opens the recording's channel) when
/// the session becomes ready, and tracks losses of the device while the port stays.
fn drain(
    session: &mut Session,
    tap: &mut Tap,
    link: &mut Link,
    a: &RunArgs,
    port: &str,
    now: Duration,
) -> Result<(), String> {
    while let Some(e) = session.poll_event() {
        match e {
            SessionEvent::Failed(SessionError::NoAnswer) if now < link.probe_until => {
                // Not answering yet (still booting): probe again.
                session.restart(now);
            }
            SessionEvent::Failed(e) if tap.runner.is_some() && retriable(e) => {
                // The pipeline runs: keep its state and set up again until the device is back
                // (or the reconnect timeout ends the run).
                let cause = match e {
                    SessionError::NoAnswer => no_answer(port),
                    e => format!("{port}: {e}"),
                };
                if !a.quiet {
                    eprintln!("\n{cause}; set-up restarts");
                }
                link.lose(now, cause);
                session.restart(now);
            }
            SessionEvent::Failed(SessionError::NoAnswer) => return Err(no_answer(port)),
            SessionEvent::Failed(e) => return Err(format!("{port}: {e}")),
            SessionEvent::Ready if tap.runner.is_some() => {
                // Back after a loss (of the port, the stream or the device's power): the same
                // pipeline goes on, if the device still measures the same way.
                let (_, _, range) = measuring(session, port)?;
                let baud = session.baud().bits_per_second();
                if let Some((r0, b0)) = link.built_for.filter(|b| *b != (range, baud)) {
                    return Err(format!(
                        "{port}: after the reconnection the LMS measures in the {} range at \
                         {baud} Bd, not the {} range at {b0} Bd the map was built with",
                        range_mode_name(range),
                        range_mode_name(r0)
                    ));
                }
                if let Some(o) = link.outages.last_mut().filter(|o| o.ready_at.is_none()) {
                    o.ready_at = Some(now);
                    if !a.quiet {
                        eprintln!(
                            "\nscanner back after {:.1} s: {port}, run continues at scan {}",
                            (now - o.lost_at).as_secs_f64(),
                            tap.fed
                        );
                    }
                }
            }
            SessionEvent::Ready => {
                let (units, mode, range) = measuring(session, port)?;
                let baud = session.baud().bits_per_second();
                let base = base_from(a.config.as_deref(), a.mode)?;
                let config = live_config(base.clone(), a.variant, range, baud);
                tap.runner = Some(run::Runner::new(config, port)?);
                link.built_for = Some((range, baud));
                // A loss during the first set-up ends here too.
                if let Some(o) = link.outages.last_mut().filter(|o| o.ready_at.is_none()) {
                    o.ready_at = Some(now);
                }
                if let Some(w) = tap.rec.as_mut() {
                    let fed_from = u64::from(w.sequence()) + tap.setup.len() as u64;
                    let meta: BTreeMap<String, String> = [
                        ("port", port.to_owned()),
                        ("baud", baud.to_string()),
                        ("variant", a.variant.to_string()),
                        (
                            "units",
                            match units {
                                lms200::Units::Millimetres => "mm",
                                lms200::Units::Centimetres => "cm",
                            }
                            .to_owned(),
                        ),
                        ("measuring_mode", mode.code().to_string()),
                        ("range_mode", range_mode_name(range).to_owned()),
                        ("pipeline_mode", mode_name(base.mode).to_owned()),
                        (
                            "pipeline_config",
                            toml::to_string(&base).map_err(|e| e.to_string())?,
                        ),
                        ("fed_from_sequence", fed_from.to_string()),
                    ]
                    .into_iter()
                    .map(|(k, v)| (k.to_owned(), v))
                    .collect();
                    w.open_channel(&meta)?;
                    for (ns, b) in std::mem::take(&mut tap.setup) {
                        w.write(ns, &b)?;
                    }
                }
                if !a.quiet {
                    eprintln!(
                        "ready: {port} at {baud} Bd, {} in {units:?}, measuring mode {:#04x}",
                        a.variant,
                        mode.code()
                    );
                }
            }
            SessionEvent::PowerOn if tap.runner.is_some() => {
                link.lose(now, format!("{port}: LMS power-on (90h)"));
                if !a.quiet {
                    eprintln!("\nLMS power-on: set-up restarts");
                }
            }
            SessionEvent::StreamLost if tap.runner.is_some() => {
                link.lose(now, format!("{port}: no scan within the stream timeout"));
                if !a.quiet {
                    eprintln!("\nno scan within the stream timeout: set-up restarts");
                }
            }
            SessionEvent::PowerOn if !a.quiet => eprintln!("\nLMS power-on: set-up restarts"),
            SessionEvent::DeviceFault(s) if !a.quiet => {
                eprintln!("\nLMS status reports a fault: {:02x}h", s.0)
            }
            SessionEvent::OperationFailed(e) if !a.quiet => eprintln!("\n{e}"),
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reopening_waits_half_a_second_then_doubling_to_five() {
        let t0 = Duration::from_secs(10);
        let mut b = Backoff::start(t0);
        assert!(!b.due(t0 + Duration::from_millis(499)));
        assert!(b.due(t0 + Duration::from_millis(500)));
        let mut now = b.next_at;
        let mut waits = Vec::new();
        for _ in 0..6 {
            b.failed(now);
            waits.push((b.next_at - now).as_secs_f64());
            now = b.next_at;
        }
        assert_eq!(waits, [1.0, 2.0, 4.0, 5.0, 5.0, 5.0]);
    }

    #[test]
    fn one_outage_until_the_session_is_ready_again() {
        let mut l = Link {
            outages: Vec::new(),
            probe_until: Duration::ZERO,
            built_for: None,
            reopened: 0,
            partial_dropped: 0,
            bytes_dropped: 0,
        };
        assert!(l.in_outage().is_none());
        assert!(l.lose(Duration::from_secs(1), "port".into()));
        // The stream watchdog or a failed set-up during the same outage adds none.
        assert!(!l.lose(Duration::from_secs(2), "stream".into()));
        assert_eq!(l.in_outage().map(|o| o.cause.as_str()), Some("port"));
        l.outages[0].ready_at = Some(Duration::from_secs(3));
        assert!(l.in_outage().is_none());
        assert!(l.lose(Duration::from_secs(4), "power-on".into()));
        assert_eq!(l.outages.len(), 2);
        assert!(retriable(SessionError::NoAnswer));
        assert!(!retriable(SessionError::ConfigRejected));
        assert!(!retriable(SessionError::VariantRefused));
    }

    #[test]
    fn delivered_rate_follows_the_wire_time() {
        let v = core_variant("180/0.5".parse().unwrap());
        // 732 bytes: 14.6 ms at 500 kBd < one 26.64 ms scan period → every scan.
        assert!((delivered_rate_hz(500_000, v) - 1.0 / 0.026_64).abs() < 1e-9);
        // 190.6 ms at 38400 Bd → every 8th scan, 213.1 ms (formats.md §5.1).
        assert!((1.0 / delivered_rate_hz(38_400, v) - 8.0 * 0.026_64).abs() < 1e-9);
        let v = core_variant("100/1".parse().unwrap());
        // 212 bytes at 9600 Bd: 220.8 ms over 13.32 ms periods → 17 periods.
        assert!((1.0 / delivered_rate_hz(9_600, v) - 17.0 * 0.013_32).abs() < 1e-9);
    }
}
