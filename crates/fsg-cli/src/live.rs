//! `fsg-cli run --port PATH`: SLAM live on an LMS 200 (or `fsg-cli emulate`).
//!
//! The `lms200` driver runs the session (baud detection, target baud, variant, mm units,
//! streaming) over the serial port and owns the reconnection; this module is one loop over its
//! events. The driver's tap ([`LiveTap`]) sees every byte read and gives it to a second decoder,
//! whose CRC-valid telegrams are what the pipeline is fed and what `--record` writes (see
//! [`crate::telegrams`]). Feeding from the tap rather than from the session's measurement events
//! is what makes a replay of the recording reproduce the run exactly: both apply
//! [`telegrams::scan_words`] to the same telegram bytes with the same receive times. The
//! pipeline is built when the session is ready (the device's measuring mode, hence the range
//! mode, is then known); only telegrams after that are fed.
//!
//! Stamps: the receive time of a telegram, i.e. the driver's monotonic clock since the run
//! started, read when the port read that completed the telegram returned (resolution: one read,
//! ≤ 10 ms of blocking). The LMS 200 has no clock of its own to stamp scans with.
//!
//! Reconnection (the driver's policy): when the port fails (a USB adapter unplugged: the read or
//! write errors, or the read hits end of file and the path is gone), the run keeps its pipeline,
//! recording and results folder, reports the loss and the driver reopens the same path after
//! 0.5 s, then at intervals doubling to 5 s, forever or until `--reconnect-timeout`. On the
//! reopened port the whole `lms200` set-up runs again (baud detection, target baud, variant,
//! continuous mode) and the same pipeline is fed on, with stamps on the same clock. Everything
//! read before the failure was already handled; a telegram cut by the loss can never complete
//! and is dropped, counted in the summary (`live.partial_telegrams_dropped`). The same outage
//! logic covers a device that stops answering while the port stays (its power lost): once the
//! device has been ready, "no answer at any baud" probes on instead of ending the run.

use anyhow::{anyhow, bail, Context};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::args::{base_from, mode_name, ModeArg};
use crate::lmsformat::{core_variant, range_mode, range_mode_name};
use crate::telegrams::{self, stamp_of, TelegramWriter};
use crate::{output, run};
use fsg_core::sensor::RangeMode;
use fsg_core::PipelineConfig;
use lms200::decoder::{Decoder, DecoderConfig, Event};
use lms200::driver::{Cut, Driver, DriverConfig, DriverEvent, Outage, Tap};
use lms200::session::{Session, SessionConfig, SessionEvent, MAX_VALUES};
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
    /// Default hierarchical, the default system; not with --config.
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
    /// Serve the live view of the run on ADDR:PORT (default 127.0.0.1:8765): the topics of
    /// results.mcap over the Foxglove WebSocket protocol as they are produced (Foxglove: Open
    /// connection). A slow viewer never holds up the mapping: what it cannot take is dropped
    /// for it and counted (summary.json's `live_view`).
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1,
          default_missing_value = crate::view::DEFAULT_ADDR, value_parser = crate::view::parse_addr)]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Localize on the saved map of this results folder instead of mapping: the map is not
    /// changed; `--out` gets trajectory.tum, localization.csv (every scan: lost, tracking or
    /// relocalized) and summary.json.
    #[arg(long, value_name = "RESULTS_DIR", conflicts_with = "foxglove")]
    pub localize: Option<PathBuf>,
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

/// First wait before reopening a lost port; the driver doubles it up to 5 s.
const REOPEN_FIRST: Duration = Duration::from_millis(500);

/// What the run does with the bytes the driver reads: decodes them into telegrams, records
/// them and feeds the scans to the pipeline.
struct LiveTap {
    decoder: Decoder,
    rec: Option<TelegramWriter>,
    setup: Vec<(u64, Vec<u8>)>,
    setup_dropped: u64,
    runner: Option<run::Runner>,
    /// With `--localize`, in place of the runner.
    localizer: Option<crate::localize_out::Localization>,
    beams: usize,
    words: [u16; MAX_VALUES],
    fed: u64,
    not_scans: u64,
    error: Option<anyhow::Error>,
    /// Receive time given to the last telegram (ns).
    last_ns: u64,
    /// Telegrams cut by a loss of the port (begun, never completed).
    partial_dropped: u64,
    /// Bytes buffered in the decoder when the port was lost (the cut telegrams' beginnings).
    bytes_dropped: u64,
}

impl Tap for LiveTap {
    fn received(&mut self, at: Duration, baud: Baud, bytes: &[u8]) {
        self.feed(at, bytes, baud.bits_per_second());
    }

    fn cut(&mut self, _at: Duration, why: Cut) {
        // Everything read so far has been handled; only a telegram the loss cut is lost.
        if why == Cut::PortLost {
            if self.decoder.has_partial() {
                self.partial_dropped += 1;
            }
            self.bytes_dropped += self.decoder.buffered() as u64;
        }
        self.decoder.clear();
    }
}

impl LiveTap {
    fn new(beams: usize) -> Self {
        LiveTap {
            decoder: Decoder::new(DecoderConfig::default()),
            rec: None,
            setup: Vec::new(),
            setup_dropped: 0,
            runner: None,
            localizer: None,
            beams,
            words: [0; MAX_VALUES],
            fed: 0,
            not_scans: 0,
            error: None,
            last_ns: 0,
            partial_dropped: 0,
            bytes_dropped: 0,
        }
    }

    /// Takes `bytes`, read at `now` from a line at `baud_bps`. A read that completes several
    /// telegrams (the adapter or a busy host delivered them in one burst) would give them one
    /// receive time; a telegram cannot complete sooner after the one before than its own bytes
    /// take on the wire (10 bits a byte), so each gets at least that much after the previous
    /// one: stamps keep increasing, and the recording holds the times the pipeline used.
    fn feed(&mut self, now: Duration, bytes: &[u8], baud_bps: u32) {
        let read_ns = u64::try_from(now.as_nanos()).unwrap_or(u64::MAX);
        let LiveTap {
            decoder,
            rec,
            setup,
            setup_dropped,
            runner,
            localizer,
            beams,
            words,
            fed,
            not_scans,
            error,
            last_ns,
            ..
        } = self;
        decoder.feed(bytes, |ev| {
            let Event::Telegram(t) = ev else { return };
            let wire_ns = t.as_bytes().len() as u64 * 10_000_000_000 / u64::from(baud_bps.max(1));
            let ns = read_ns.max(last_ns.saturating_add(wire_ns));
            *last_ns = ns;
            if let Some(w) = rec.as_mut() {
                let r = if runner.is_some() || localizer.is_some() {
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
            if let Some(l) = localizer.as_mut() {
                match telegrams::scan_words(&t, *beams, words) {
                    Some(w) => {
                        l.words(w, stamp_of(ns), None);
                        *fed += 1;
                    }
                    None => *not_scans += 1,
                }
            } else if let Some(r) = runner.as_mut() {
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

/// The JSON of an outage (times in s since the run started), for the summary.
fn outage_json(o: &Outage) -> serde_json::Value {
    let s = |d: Option<Duration>| d.map(|d| d.as_secs_f64());
    serde_json::json!({
        "cause": o.cause,
        "lost_at_s": o.lost_at.as_secs_f64(),
        "reopen_attempts": o.reopen_attempts,
        "reopened_at_s": s(o.reopened_at),
        "ready_at_s": s(o.ready_at),
    })
}

/// The checked limits of a run.
struct Limits {
    baud: Baud,
    connect_timeout: Duration,
    reconnect_timeout: Option<Duration>,
}

fn check_args(a: &RunArgs) -> anyhow::Result<Limits> {
    let baud = Baud::from_bits_per_second(a.baud).with_context(|| {
        format!(
            "unsupported baud {}: use 9600, 19200, 38400 or 500000",
            a.baud
        )
    })?;
    if let Some(d) = a.duration {
        if !d.is_finite() || d <= 0.0 {
            bail!("invalid duration {d}");
        }
    }
    if !a.connect_timeout.is_finite() || a.connect_timeout < 0.0 {
        bail!("invalid connect timeout {}", a.connect_timeout);
    }
    let reconnect_timeout = match a.reconnect_timeout {
        Some(t) if !t.is_finite() || t < 0.0 => {
            bail!("invalid reconnect timeout {t}")
        }
        t => t.map(Duration::from_secs_f64),
    };
    Ok(Limits {
        baud,
        connect_timeout: Duration::from_secs_f64(a.connect_timeout),
        reconnect_timeout,
    })
}

/// Opens the port with the driver and the tap on it (the recording file is created once the
/// port is open: a wrong path fails fast and leaves no file).
fn open(a: &RunArgs, port: &str, limits: &Limits) -> anyhow::Result<Driver<LiveTap>> {
    let session = SessionConfig {
        target_baud: limits.baud,
        variant: Some(a.variant),
        stream: true,
        ..SessionConfig::default()
    };
    session.validate()?;
    let cfg = DriverConfig {
        session,
        reconnect_interval: REOPEN_FIRST,
        reconnect_max_interval: Duration::from_secs(5),
        reconnect_timeout: limits.reconnect_timeout,
        connect_timeout: limits.connect_timeout,
        retry_after_ready: true,
        ..DriverConfig::new(port)
    };
    let tap = LiveTap::new(core_variant(a.variant).beam_count());
    let mut driver = Driver::with_tap(cfg, tap)?;
    if let Some(p) = &a.record {
        driver.tap_mut().rec = Some(TelegramWriter::create(p)?);
    }
    Ok(driver)
}

/// Runs `run`.
pub fn run(a: &RunArgs) -> anyhow::Result<()> {
    let limits = check_args(a)?;
    // Where the results and the recording go is checked before the sensor is touched: a live
    // session cannot be repeated.
    crate::output::prepare_dir(&a.out, "results folder --out")?;
    if let Some(p) = &a.record {
        crate::output::prepare_file(p, "recording --record")?;
    }
    let port = a
        .port
        .to_str()
        .with_context(|| format!("port path {} is not UTF-8", a.port.display()))?
        .to_owned();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot install the Ctrl-C handler")?;
    }
    let driver = open(a, &port, &limits)?;
    let mut live = Live {
        a,
        port,
        driver,
        built_for: None,
        status_at: Duration::ZERO,
        status_fed: 0,
    };
    let (end_reason, failure) = live.run_loop(&stop);
    live.finish(end_reason, failure)
}

/// The state of a live run around its driver.
struct Live<'a> {
    a: &'a RunArgs,
    port: String,
    driver: Driver<LiveTap>,
    /// Range mode and line rate the pipeline was built for.
    built_for: Option<(RangeMode, u32)>,
    status_at: Duration,
    status_fed: u64,
}

impl Live<'_> {
    /// Feeds the driver's events to the run until a limit, Ctrl-C or an error; returns the end
    /// reason and the error.
    fn run_loop(&mut self, stop: &AtomicBool) -> (&'static str, Option<anyhow::Error>) {
        let a = self.a;
        loop {
            let now = self.driver.elapsed();
            let tap = self.driver.tap_mut();
            if let Some(w) = tap.rec.as_mut() {
                if let Err(e) = w.tick(now) {
                    tap.error.get_or_insert(e);
                }
            }
            if stop.load(Ordering::Relaxed) {
                return ("ctrl-c", None);
            }
            if a.max_scans.is_some_and(|m| tap.fed >= m) {
                return ("max-scans", None);
            }
            if a.duration.is_some_and(|d| now.as_secs_f64() >= d) {
                return ("duration", None);
            }
            if let Some(e) = tap.error.take() {
                return ("error", Some(e));
            }
            let r = match self.driver.poll(Duration::ZERO) {
                Ok(Some(ev)) => self.on_event(ev),
                Ok(None) => Ok(()),
                Err(e) => Err(e.into()),
            };
            if let Err(e) = r {
                return ("error", Some(e));
            }
            self.status_line();
        }
    }

    fn status_line(&mut self) {
        let now = self.driver.elapsed();
        if self.a.quiet || now < self.status_at + Duration::from_millis(500) {
            return;
        }
        let dt = (now - self.status_at).as_secs_f64();
        let d = self.driver.session().decoder_stats();
        let tap = self.driver.tap();
        eprint!(
            "\r{} scans, {:.1} Hz, CRC errors {}, skipped {} B, map {} segments   ",
            tap.fed,
            (tap.fed - self.status_fed) as f64 / dt,
            d.crc_errors,
            d.skipped_bytes,
            tap.runner
                .as_ref()
                .map_or(0, |r| r.pipeline.ekf().map().len())
        );
        self.status_fed = tap.fed;
        self.status_at = now;
    }

    /// Handles one event of the driver: builds the pipeline when the session first becomes
    /// ready, checks the device after a reconnection, reports losses.
    fn on_event(&mut self, ev: DriverEvent) -> anyhow::Result<()> {
        let quiet = self.a.quiet;
        let port = &self.port;
        let driver = &self.driver;
        let fed = driver.tap().fed;
        let started = driver.tap().runner.is_some() || driver.tap().localizer.is_some();
        match ev {
            DriverEvent::Session(SessionEvent::Ready) if started => self.check_resumed()?,
            DriverEvent::Session(SessionEvent::Ready) => self.start()?,
            _ if quiet => {}
            DriverEvent::Recovered { lost_for } => eprintln!(
                "\nscanner back after {:.1} s: {port}, run continues at scan {fed}",
                lost_for.as_secs_f64()
            ),
            DriverEvent::Disconnected => eprintln!(
                "\n{}: scanner lost after {fed} scans; the map is kept, reopening in {:.1} s",
                driver.port_error().unwrap_or(port),
                REOPEN_FIRST.as_secs_f64()
            ),
            DriverEvent::ReopenFailed { error, retry_in } => eprint!(
                "\r{port} lost ({error}); next attempt in {:.1} s   ",
                retry_in.as_secs_f64()
            ),
            DriverEvent::Reconnected => eprintln!("\n{port} reopened: set-up restarts"),
            DriverEvent::SetupRestarted { cause } => eprintln!("\n{cause}; set-up restarts"),
            DriverEvent::Session(SessionEvent::PowerOn) => {
                eprintln!("\nLMS power-on: set-up restarts")
            }
            DriverEvent::Session(SessionEvent::StreamLost) if started => {
                eprintln!("\nno scan within the stream timeout: set-up restarts")
            }
            DriverEvent::Session(SessionEvent::DeviceFault(s)) => {
                eprintln!("\nLMS status reports a fault: {:02x}h", s.0)
            }
            DriverEvent::Session(SessionEvent::OperationFailed(e)) => eprintln!("\n{e}"),
            _ => {}
        }
        Ok(())
    }

    /// Back after a loss (of the port, the stream or the device's power): the same pipeline
    /// goes on, if the device still measures the same way.
    fn check_resumed(&mut self) -> anyhow::Result<()> {
        let port = &self.port;
        let session = self.driver.session();
        let (_, _, range) = measuring(session, port)?;
        let baud = session.baud().bits_per_second();
        if let Some((r0, b0)) = self.built_for.filter(|b| *b != (range, baud)) {
            bail!(
                "{port}: after the reconnection the LMS measures in the {} range at {baud} Bd, \
                 not the {} range at {b0} Bd the map was built with",
                range_mode_name(range),
                range_mode_name(r0)
            );
        }
        Ok(())
    }

    /// The session is ready for the first time: builds the pipeline and opens the recording's
    /// channel, with the telegrams of the set-up first.
    fn start(&mut self) -> anyhow::Result<()> {
        let a = self.a;
        let port = &self.port;
        let driver = &mut self.driver;
        let (units, mode, range) = measuring(driver.session(), port)?;
        let baud = driver.session().baud().bits_per_second();
        let base = base_from(a.config.as_deref(), a.mode)?;
        let config = live_config(base.clone(), a.variant, range, baud);
        let tap = driver.tap_mut();
        match &a.localize {
            Some(map) => tap.localizer = Some(crate::localize_out::open(map, &config, port)?),
            None => tap.runner = Some(run::Runner::new(config, port)?.live_view(a.foxglove, None)?),
        }
        if let Some(w) = tap.rec.as_mut() {
            let fed_from = u64::from(w.sequence()) + tap.setup.len() as u64;
            let units = match units {
                lms200::Units::Millimetres => "mm",
                lms200::Units::Centimetres => "cm",
            };
            let meta: BTreeMap<String, String> = [
                ("port", port.clone()),
                ("baud", baud.to_string()),
                ("variant", a.variant.to_string()),
                ("units", units.to_owned()),
                ("measuring_mode", mode.code().to_string()),
                ("range_mode", range_mode_name(range).to_owned()),
                ("pipeline_mode", mode_name(base.mode).to_owned()),
                ("pipeline_config", toml::to_string(&base)?),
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
        self.built_for = Some((range, baud));
        if !a.quiet {
            eprintln!(
                "ready: {port} at {baud} Bd, {} in {units:?}, measuring mode {:#04x}",
                a.variant,
                mode.code()
            );
        }
        Ok(())
    }

    /// Writes the results of what was read (also after an error, which is still returned).
    fn finish(mut self, end_reason: &str, failure: Option<anyhow::Error>) -> anyhow::Result<()> {
        let a = self.a;
        if !a.quiet {
            eprintln!();
        }
        let driver = &mut self.driver;
        let elapsed = driver.elapsed().as_secs_f64();
        if let Some(w) = driver.tap_mut().rec.take() {
            w.finish()?;
        }
        if let Some(l) = driver.tap_mut().localizer.take() {
            let mut s = l.write(&a.out, None, None)?;
            s["live"] = live_json(a, &self.port, driver, end_reason, &failure, elapsed);
            let text = serde_json::to_string_pretty(&s)?;
            std::fs::write(a.out.join("summary.json"), &text)?;
            println!("{text}");
            eprintln!(
                "{} scans localized; results in {}/",
                l.len(),
                a.out.display()
            );
            return failure.map_or(Ok(()), Err);
        }
        let Some(runner) = driver.tap_mut().runner.take() else {
            return Err(failure.unwrap_or_else(|| {
                anyhow!(
                    "{}: the session never became ready; no scan was processed",
                    self.port
                )
            }));
        };
        let mut result = runner.finish();
        result.config = a
            .config
            .as_deref()
            .map(crate::config::load)
            .transpose()?
            .or_else(|| Some(crate::args::base_config(a.mode.unwrap_or_default())));
        result.config_notes = vec![
            "The live run then took the variant and range mode from the device and scaled the \
             grid evidence to the delivered scan rate."
                .into(),
        ];
        let title = format!("fsgslam live: {}", self.port);
        let mut s = output::write_all(&a.out, &result, &title)?;
        s["live"] = live_json(a, &self.port, driver, end_reason, &failure, elapsed);
        let text = serde_json::to_string_pretty(&s)?;
        std::fs::write(a.out.join("summary.json"), &text)?;
        println!("{text}");
        eprintln!(
            "{} scans in {elapsed:.1} s; results in {}/",
            driver.tap().fed,
            a.out.display()
        );
        match failure {
            // The results of what was read are written; the failure is still an error.
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// The `live` section of summary.json.
fn live_json(
    a: &RunArgs,
    port: &str,
    driver: &Driver<LiveTap>,
    end_reason: &str,
    failure: &Option<anyhow::Error>,
    elapsed: f64,
) -> serde_json::Value {
    let (d, st, tap) = (
        driver.session().decoder_stats(),
        driver.session().stats(),
        driver.tap(),
    );
    let outages = driver.outages();
    serde_json::json!({
        "port": port,
        "end": if failure.is_some() { "error" } else { end_reason },
        "error": failure.as_ref().map(|e| format!("{e:#}")),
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
        "reconnects": outages.reopened(),
        "partial_telegrams_dropped": tap.partial_dropped,
        "bytes_dropped_at_losses": tap.bytes_dropped,
        "outages": outages.all().iter().map(outage_json).collect::<Vec<_>>(),
    })
}

/// How a ready session's device measures: units, measuring mode and their range mode.
fn measuring(
    session: &Session,
    port: &str,
) -> anyhow::Result<(lms200::Units, lms200::MeasuringMode, RangeMode)> {
    let cfg = session
        .device_config()
        .with_context(|| format!("{port}: ready without a device configuration"))?;
    let units = cfg.unit().unwrap_or(lms200::Units::Millimetres);
    let mode = cfg
        .mode()
        .unwrap_or(lms200::MeasuringMode::Bits13FieldsAbDazzle);
    let range = range_mode(units, mode).with_context(|| {
        format!(
            "{port}: measuring mode {:#04x} in {units:?} is not a range mode the sensor model \
             knows",
            mode.code()
        )
    })?;
    Ok((units, mode, range))
}

#[cfg(test)]
mod tests {
    use super::*;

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
