//! `fsg-cli replay LOG`: SLAM offline on a log; writes the results folder.

use crate::errors::log_error;
use anyhow::{anyhow, bail, Context};
use std::path::{Path, PathBuf};

use crate::args::{base_from, check_lidar_only, RangeModeArg};
use crate::{output, run, telegrams};

/// Arguments of `fsg-cli replay`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// The log: CARMEN (.clf, .clf.bz2, .clf.gz) or MCAP (.mcap: a `fsg-cli run --record`
    /// recording of raw LMS 200 telegrams, or a ROS 2 log with LaserScan and Odometry/TF).
    /// The format is told from the content. Read once, so a log may come from a pipe
    /// (`/dev/stdin`, `<(…)`) or a FIFO (an MCAP stream is copied into a temporary file first:
    /// its summary is at the end).
    pub log: PathBuf,
    /// Results folder.
    #[arg(long, default_value = "out/replay")]
    pub out: PathBuf,
    /// Which system (default hierarchical; not with --config, whose file says it).
    #[arg(long, value_enum)]
    pub mode: Option<fsg_core::System>,
    /// Pipeline configuration file (TOML; `fsg-cli config` prints the defaults). The flags
    /// below that are given override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Ignore the log's odometry (lidar-only; not with the baseline).
    #[arg(long)]
    pub lidar_only: bool,
    /// Range mode of the scanner that recorded the log: the error codes it marks as
    /// invalid. Classic CARMEN logs of an LMS in cm mode carry 81.83 m for "no return".
    /// (Raw telegram recordings carry their own.) Default: the --config file's, else inferred
    /// from the log's ranges (its no-return value: LMS error codes or a writer's cap, else its
    /// valid-range limit; `fsg_io::rangemode`). The no-return value is invalid in any mode.
    #[arg(long, value_enum)]
    pub range_mode: Option<RangeModeArg>,
    /// Extract features every N scans. Default 10, or the --config file's schedule.
    #[arg(long)]
    pub feature_every: Option<u32>,
    /// Ground-truth relations (Kümmerle et al. 2009) to evaluate the trajectory against;
    /// by default `LOG`'s name with `.relations` in place of `.clf[.bz2|.gz]`, when it exists.
    #[arg(long)]
    pub relations: Option<PathBuf>,
    /// LaserScan topic of a ROS 2 MCAP log (default: the only one).
    #[arg(long)]
    pub scan_topic: Option<String>,
    /// Odometry topic of a ROS 2 MCAP log (default: the only nav_msgs/Odometry one, else /tf).
    #[arg(long)]
    pub odom_topic: Option<String>,
    /// Inject wheel faults into the log's odometry (robustness checks): comma-separated
    /// `KIND@START[+DURATION]`, seconds from the log's first stamp, 10 s windows by default;
    /// kinds `reverse` (translation sign flipped), `stuck` (zero increments), `scaleS` (e.g.
    /// scale1.1), `headingA` (a persisting heading step of A rad). `spread`: five faults evenly
    /// over the log. See `fsg_io::faults`.
    #[arg(long, value_parser = parse_faults)]
    pub faults: Option<fsg_io::faults::FaultSpec>,
    /// Leave out every N-th scan (N ≥ 2; stability checks).
    #[arg(long)]
    pub drop_every: Option<u64>,
    /// Jitter the scan stamps the estimator sees by a seeded uniform ±J ms (stability checks);
    /// the outputs keep the logged stamps, which the relations are matched to.
    #[arg(long)]
    pub stamp_jitter_ms: Option<f64>,
    /// Seed of --stamp-jitter-ms.
    #[arg(long, default_value_t = fsg_io::perturb::DEFAULT_JITTER_SEED)]
    pub jitter_seed: u64,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
    /// Fail (non-zero exit, after writing the results) when anything in the input was
    /// dropped or repaired: bad lines or values, stamps that go back or repeat, lost
    /// telegrams, read errors (summary.json's `input_report`).
    #[arg(long)]
    pub strict: bool,
    /// Serve the live view of the run on ADDR:PORT (default 127.0.0.1:8765): the topics of
    /// results.mcap over the Foxglove WebSocket protocol as they are produced (Foxglove: Open
    /// connection). A slow viewer never holds up the mapping: what it cannot take is dropped
    /// for it and counted (summary.json's `live_view`).
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1,
          default_missing_value = crate::view::DEFAULT_ADDR, value_parser = crate::view::parse_addr)]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Feed the scans at R times the log's speed (1: as recorded; with --foxglove, to watch
    /// it). Default: as fast as they are mapped.
    #[arg(long, value_name = "R", value_parser = crate::view::parse_rate)]
    pub rate: Option<f64>,
    /// Localize the log on the saved map of this results folder (of an earlier `replay`,
    /// `demo` or `run`) instead of mapping it: the map is not changed; `--out` gets
    /// trajectory.tum (the localized scans), localization.csv (every scan: lost, tracking or
    /// relocalized) and summary.json.
    #[arg(long, value_name = "RESULTS_DIR", conflicts_with_all = ["foxglove", "rate"])]
    pub localize: Option<PathBuf>,
}

// A clap value parser: clap prints the message with the option it belongs to.
fn parse_faults(s: &str) -> Result<fsg_io::faults::FaultSpec, String> {
    s.parse()
}

/// Runs `replay`.
pub fn replay(a: &ReplayArgs) -> anyhow::Result<()> {
    // The results folder is checked before the log is read: a replay can take minutes.
    output::prepare_dir(&a.out, "results folder --out")?;
    // The log is opened once; its topics (MCAP) come from the one open file.
    let mut input = fsg_io::input::LogInput::open(&a.log)?;
    let topics = input.mcap_topics().transpose().map_err(log_error)?;
    if topics
        .as_deref()
        .is_some_and(telegrams::has_telegram_channel)
    {
        if a.config.is_some() || a.mode.is_some() {
            bail!(
                "{}: a telegram recording replays with the live run's configuration \
                 (from its metadata): no --config or --mode",
                a.log.display()
            );
        }
        if a.faults.is_some() || a.drop_every.is_some() || a.stamp_jitter_ms.is_some() {
            bail!(
                "{}: a telegram recording replays as recorded: no --faults, --drop-every or \
                 --stamp-jitter-ms",
                a.log.display()
            );
        }
        let total = topics
            .as_deref()
            .and_then(|t| mcap_total(t, |t| t.schema == telegrams::SCHEMA_NAME));
        let reader = match input.into_mcap_file() {
            Some(f) => telegrams::TelegramReader::from_file(&a.log, f)?,
            // A rosbag2 directory: its one .mcap file.
            None => telegrams::TelegramReader::open(&fsg_io::mcap::resolve_mcap_path(&a.log)?)?,
        };
        if a.localize.is_some() {
            bail!(
                "{}: --localize takes a log of ranges (CARMEN or ROS MCAP), not a telegram \
                 recording",
                a.log.display()
            );
        }
        return replay_telegrams(a, reader, total);
    }
    let mut base = base_from(a.config.as_deref(), a.mode)?;
    check_lidar_only(base.system(), a.lidar_only)?;
    if let Some(rm) = a.range_mode {
        base.sensor.range_mode = rm.range_mode();
    }
    if let Some(n) = a.feature_every {
        base.schedule = fsg_core::pipeline::FeatureSchedule::EveryScans(n);
    }
    base.validate()?;
    let total = topics.as_deref().and_then(|t| {
        mcap_total(t, |t| match &a.scan_topic {
            Some(name) => &t.topic == name,
            None => t.schema.ends_with("LaserScan"),
        })
    });
    replay_log(a, base, input, total)
}

/// Replays a `fsg-cli run --record` recording: the same telegrams, through the same rule, with
/// the same stamps and configuration as the live run (taken from the channel's metadata), so
/// the trajectory is the live run's bit for bit. A read error (truncated file) ends the replay
/// after writing the results of what was read, and is returned.
fn replay_telegrams(
    a: &ReplayArgs,
    mut reader: telegrams::TelegramReader,
    total: Option<u64>,
) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    // Every telegram counts towards the total (most are scans once streaming).
    let mut progress = Progress::new(a.quiet, total);
    let mut report = InputReport::default();
    let mut runner: Option<run::Runner> = None;
    let mut words = [0u16; lms200::session::MAX_VALUES];
    let mut beams = 0usize;
    let mut fed_from = 0u32;
    let mut failure = None;
    let mut fed = 0u64;
    while let Some(rec) = reader.next() {
        let rec = match rec {
            Ok(r) => r,
            Err(e) => {
                report.read_errors += 1;
                failure = Some(e);
                break;
            }
        };
        report.telegram_sequence(rec.sequence);
        if runner.is_none() {
            let (config, from) = telegram_config(&reader.metadata, a)?;
            beams = config.sensor.variant.beam_count();
            fed_from = from;
            runner = Some(
                run::Runner::new(config, &a.log.display().to_string())?
                    .live_view(a.foxglove, a.rate)?,
            );
        }
        let r = runner.as_mut().expect("made above");
        if rec.sequence < fed_from {
            continue;
        }
        let Some(t) = telegrams::parse_reply(&rec.bytes) else {
            // The recorder keeps CRC-valid telegrams only: these bytes were damaged since.
            report.bad_lines += 1;
            continue;
        };
        if let Some(w) = telegrams::scan_words(&t, beams, &mut words) {
            let stamp = telegrams::stamp_of(rec.receive_time_ns);
            report.scan_stamp(stamp);
            r.words(w, stamp, None);
            fed += 1;
            progress.tick(fed, r.pipeline.ekf().map().len());
        }
    }
    progress.done();
    let runner = match runner {
        Some(r) => r,
        None => {
            return Err(failure
                .unwrap_or_else(|| anyhow!("{}: no telegram in the recording", a.log.display())))
        }
    };
    finish_with(runner, a, t0, None, serde_json::Map::new(), &report)?;
    match failure {
        Some(e) => Err(anyhow!(
            "{e:#} (results written for the {fed} scans read before)"
        )),
        None => strict_check(a, &report),
    }
}

/// The live run's configuration from the channel metadata, and the first fed sequence number.
fn telegram_config(
    meta: &std::collections::BTreeMap<String, String>,
    a: &ReplayArgs,
) -> anyhow::Result<(fsg_core::PipelineConfig, u32)> {
    let get = |k: &str| {
        meta.get(k).ok_or_else(|| {
            anyhow!(
                "{}: telegram channel without metadata {k:?}",
                a.log.display()
            )
        })
    };
    let bad = |k: &str, v: &str| anyhow!("{}: bad metadata {k} = {v:?}", a.log.display());
    let variant: lms200::Variant = get("variant")?
        .parse()
        .map_err(|_| bad("variant", get("variant").map_or("", |s| s)))?;
    let rm = get("range_mode")?;
    let range = crate::lmsformat::range_mode_from_name(rm).ok_or_else(|| bad("range_mode", rm))?;
    let b = get("baud")?;
    let baud: u32 = b.parse().map_err(|_| bad("baud", b))?;
    // Recordings of a run with --config carry the whole base configuration.
    let base = match meta.get("pipeline_config") {
        Some(text) => crate::config::from_toml(text)
            .with_context(|| format!("{}: metadata pipeline_config", a.log.display()))?,
        None => {
            let pm = get("pipeline_mode")?;
            let system: fsg_core::System = pm.parse().map_err(|_| bad("pipeline_mode", pm))?;
            fsg_core::PipelineConfig::for_system(system)
        }
    };
    let f = get("fed_from_sequence")?;
    let from: u32 = f.parse().map_err(|_| bad("fed_from_sequence", f))?;
    Ok((crate::live::live_config(base, variant, range, baud), from))
}

fn replay_log(
    a: &ReplayArgs,
    mut base: fsg_core::PipelineConfig,
    input: fsg_io::input::LogInput,
    total: Option<u64>,
) -> anyhow::Result<()> {
    use fsg_io::{faults, perturb, rangemode};
    let log = &a.log;
    let mut options = fsg_io::OpenOptions::default();
    options.mcap.scan_topic = a.scan_topic.clone();
    options.mcap.odom_topic = a.odom_topic.clone();
    let plan = match &a.faults {
        // `spread` needs the log's span before its first scan: a second read, which only a
        // file allows.
        Some(faults::FaultSpec::Spread) if input.is_stream() => {
            bail!(
                "{}: --faults spread reads the log twice (for its span): give a file, not a \
                 pipe",
                log.display()
            );
        }
        Some(spec) => spec.plan_for(log, &options).map_err(anyhow::Error::msg)?,
        None => faults::FaultPlan::default(),
    };
    let jitter = a
        .stamp_jitter_ms
        .map(|ms| perturb::StampJitter::from_ms(ms, a.jitter_seed))
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let drop_every = a.drop_every.unwrap_or(0);
    if a.drop_every.is_some() && drop_every < 2 {
        bail!("--drop-every: N must be at least 2");
    }
    // The log's one reader chain and set-up (fsg_io::prepare): odometry re-timed where held,
    // wheel faults, odometry synchronised onto the scans, thinning; the grid scaled to the scan
    // rate, the range mode inferred (neither --range-mode nor a configuration file), σ_r scaled
    // to the range noise (without a configuration file), the first scan's laser offset as mount.
    let inferred_mode = a.range_mode.is_none() && a.config.is_none();
    let prepare = fsg_io::prepare::PrepareOptions {
        read: fsg_io::prepare::ReadOptions {
            open: options,
            faults: plan,
            drop_every,
            jitter,
        },
        infer_range_mode: inferred_mode,
        measure_range_noise: a.config.is_none(),
        lidar_only: a.lidar_only,
    };
    let mut log_scans =
        fsg_io::prepare::PreparedLog::new(input, base.clone(), &prepare).map_err(log_error)?;
    let config = log_scans.config().clone();
    let found = log_scans.preparation().clone();
    let rate = found.scan_rate_hz;
    let inference = &found.range_mode;
    // A configuration file's range mode that cannot hold the log's ranges is most likely the
    // file's default, not a choice: say so (an explicit --range-mode is a choice).
    if let (true, Some(range_max)) = (
        a.range_mode.is_none() && a.config.is_some(),
        found.first_range_max,
    ) {
        let needed = fsg_core::sensor::RangeMode::covering(range_max);
        if needed.max_range_m() > config.sensor.range_mode.max_range_m() {
            eprintln!(
                "warning: {}: the log's ranges reach {:.2} m but the range mode {:?} stops at \
                 {:.2} m, so longer ranges count as out of range (--range-mode sets it)",
                log.display(),
                range_max,
                config.sensor.range_mode,
                config.sensor.range_mode.max_range_m()
            );
        }
    }
    // Recorded as given, so that `--config results/config.toml` repeats the run.
    if found.range_mode_inferred {
        base.sensor.range_mode = config.sensor.range_mode;
    }
    let no_return = inference.no_return;
    let range_noise = &found.range_noise;
    if let Some(n) = range_noise {
        base.sensor.sigma_r_scale = n.scale;
    }
    if let Some(map) = &a.localize {
        return localize_log(a, map, &config, log_scans);
    }
    let mut runner: Option<run::Runner> = None;
    let mut bad_records = 0usize;
    let mut fatal = None;
    // A stream's length is unknown: the progress line then has no total.
    let mut progress = Progress::new(a.quiet, total);
    let t0 = std::time::Instant::now();
    for rec in log_scans.by_ref() {
        let Some(scan) = usable(rec, &mut bad_records, &mut fatal) else {
            continue;
        };
        let r = match runner.as_mut() {
            Some(r) => r,
            None => runner.insert(
                run::Runner::new(config.clone(), &log.display().to_string())?
                    .live_view(a.foxglove, a.rate)?,
            ),
        };
        let s = &scan.scan;
        r.ranges(
            &s.ranges,
            s.angle_min,
            s.angle_increment,
            s.stamp,
            scan.fed_stamp,
            s.odom,
        );
        progress.tick(r.result.scans.len(), r.pipeline.ekf().map().len());
    }
    progress.done();
    let chain = log_scans.scans();
    let dropped = chain.dropped();
    let report = chain.report().clone();
    let no_returns = log_scans.no_returns_marked();
    let Some(runner) = runner else {
        return Err(fatal.unwrap_or_else(|| anyhow!("{}: no laser scan in the log", log.display())));
    };
    let mut notes = vec![format!(
        "The replay scaled the grid evidence to the log's scan rate ({rate:.3} Hz) and took \
             the mount from the log's laser offset ({:.4} m, {:.4} m, {:.5} rad).",
        config.mount.x, config.mount.y, config.mount.phi
    )];
    if inferred_mode {
        notes.push(format!(
            "The range mode ({}) was inferred from the log's ranges: {}.",
            rangemode::mode_name(config.sensor.range_mode),
            inference.reason
        ));
    }
    let retime = chain.retime_decision();
    if let Some(d) = retime.filter(|d| d.retimed) {
        notes.push(format!(
            "The scans' odometry was a held copy of the log's odometry records (all {} scans \
             of the probe taken while moving) and their stamps acquisition times: each scan got \
             the odometry interpolated at its stamp (fsg_io::retime).",
            d.moving_scans
        ));
    }
    if let Some(n) = range_noise {
        notes.push(format!(
            "σ_r was scaled by {:.3} to the range noise measured on the log's scans \
             (fsg_io::noise): {}.",
            n.scale, n.reason
        ));
    }
    let mut extra = serde_json::Map::new();
    if let Some(n) = range_noise {
        extra.insert(
            "range_noise".into(),
            serde_json::json!({
                "sigma_r_scale": n.scale,
                "first_median_chi2": finite(n.first_median_chi2),
                "last_median_chi2": finite(n.last_median_chi2),
                "matches": n.matches,
                "passes": n.passes,
                "probe_scans": n.probe_scans,
                "reason": n.reason,
            }),
        );
    }
    if let Some(d) = retime {
        extra.insert(
            "odometry_timing".into(),
            serde_json::json!({
                "retimed": d.retimed,
                "probe_scans": d.probe_scans,
                "odometry_records": d.odometry_records,
                "own_odometry_scans": d.own_odometry_scans,
                "moving_scans": d.moving_scans,
                "held_scans": d.held_scans,
                "short_interval_share": finite(d.short_interval_share),
                "reason": d.reason(),
            }),
        );
    }
    extra.insert(
        "range_mode".into(),
        serde_json::json!({
            "mode": rangemode::mode_name(config.sensor.range_mode),
            "inferred": inferred_mode,
            "no_return_m": no_return.map(|n| n.threshold_decimal_m()),
            "basis": inference.basis.name(),
            "reason": inference.reason,
            "probe_scans": inference.probe_scans,
            "no_returns_marked": no_returns,
        }),
    );
    if !chain.faults().faults.is_empty() {
        extra.insert(
            "faults".into(),
            serde_json::json!({
                "spec": chain.faults().to_string(),
                "odometry_poses_changed": chain.fault_counts(),
            }),
        );
    }
    if a.drop_every.is_some() || jitter.is_some() {
        extra.insert(
            "perturbations".into(),
            serde_json::json!({
                "drop_every": a.drop_every,
                "scans_dropped": dropped,
                "stamp_jitter_ms": a.stamp_jitter_ms,
                "jitter_seed": jitter.map(|j| j.seed),
            }),
        );
    }
    finish_with(runner, a, t0, Some((base, notes)), extra, &report)?;
    match fatal {
        Some(e) => Err(anyhow!("{e:#} (results written for what was read before)")),
        None => strict_check(a, &report),
    }
}

/// `replay --localize`: every prepared scan through the localizer on the saved map.
fn localize_log(
    a: &ReplayArgs,
    map: &Path,
    config: &fsg_core::PipelineConfig,
    mut log_scans: fsg_io::prepare::PreparedLog,
) -> anyhow::Result<()> {
    let mut l = crate::localize_out::open(map, config, &a.log.display().to_string())?;
    let mut progress = Progress::new(a.quiet, None);
    let mut fatal = None;
    let mut bad_records = 0usize;
    for rec in log_scans.by_ref() {
        let Some(scan) = usable(rec, &mut bad_records, &mut fatal) else {
            continue;
        };
        let s = &scan.scan;
        l.ranges(
            &s.ranges,
            s.angle_min,
            s.angle_increment,
            s.stamp,
            scan.fed_stamp,
            s.odom,
        );
        progress.tick(l.len() as u64, 0);
    }
    progress.done();
    if l.len() == 0 {
        return Err(
            fatal.unwrap_or_else(|| anyhow!("{}: no laser scan in the log", a.log.display()))
        );
    }
    let relations = a.relations.clone().or_else(|| default_relations(&a.log));
    let s = l.write(&a.out, None, relations.as_deref())?;
    println!("{}", serde_json::to_string_pretty(&s)?);
    eprintln!(
        "{} scans localized; results in {}/",
        l.len(),
        a.out.display()
    );
    match fatal {
        Some(e) => Err(anyhow!("{e:#} (results written for what was read before)")),
        None => strict_check(a, log_scans.scans().report()),
    }
}

/// The scan of one record of a prepared log, or None: an error that ends the input (a truncated
/// or unreadable file) is kept in `fatal`, so that the results of what was read are still
/// written before it is reported; any other bad record is counted in `bad_records`, warned
/// about (the first five) and skipped.
fn usable(
    rec: Result<fsg_io::prepare::PreparedScan, fsg_io::LogError>,
    bad_records: &mut usize,
    fatal: &mut Option<anyhow::Error>,
) -> Option<fsg_io::prepare::PreparedScan> {
    match rec {
        Ok(r) => Some(r),
        Err(e) if e.ends_input() => {
            *fatal = Some(log_error(e));
            None
        }
        Err(e) => {
            *bad_records += 1;
            if *bad_records <= 5 {
                eprintln!("warning: {e}");
            }
            None
        }
    }
}

/// With `--strict`, anything dropped or repaired in the input fails the replay (the results
/// are written by then).
fn strict_check(a: &ReplayArgs, report: &InputReport) -> anyhow::Result<()> {
    if a.strict && report.total() > 0 {
        bail!(
            "{}: --strict: the input had {} records dropped or repaired ({report})",
            a.log.display(),
            report.total()
        );
    }
    Ok(())
}

/// The `input_report` object of summary.json.
fn report_json(report: &InputReport, strict: bool) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for (k, n) in report.counts() {
        m.insert(k.into(), serde_json::json!(n));
    }
    m.insert("total".into(), serde_json::json!(report.total()));
    m.insert("strict".into(), serde_json::json!(strict));
    serde_json::Value::Object(m)
}

/// A JSON number, or null when not finite (JSON has no NaN).
fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// Finishes a replay: results folder, relations, summary on stdout; with the given
/// configuration and its notes for `config.toml` (else the pipeline's own) and `extra` fields
/// of `summary.json`.
fn finish_with(
    runner: run::Runner,
    a: &ReplayArgs,
    t0: std::time::Instant,
    given: Option<(fsg_core::PipelineConfig, Vec<String>)>,
    mut extra: serde_json::Map<String, serde_json::Value>,
    report: &InputReport,
) -> anyhow::Result<()> {
    extra.insert("input_report".into(), report_json(report, a.strict));
    let own = runner.pipeline.config().clone();
    let mut result = runner.finish();
    let (config, notes) = given.unwrap_or_else(|| {
        (
            own,
            vec!["The live run's configuration, rebuilt from the recording's metadata.".into()],
        )
    });
    result.config = Some(config);
    result.config_notes = notes;
    let title = format!("fsgslam: {}", a.log.display());
    let mut s = output::write_all(&a.out, &result, &title)?;
    let relations = a.relations.clone().or_else(|| default_relations(&a.log));
    let rewrite = relations.is_some() || !extra.is_empty();
    for (k, v) in extra {
        s[k] = v;
    }
    if let Some(path) = relations {
        s["relations"] = evaluate_relations(&path, &result)?;
    }
    if rewrite {
        let text = serde_json::to_string_pretty(&s)?;
        std::fs::write(a.out.join("summary.json"), text)?;
    }
    println!("{}", serde_json::to_string_pretty(&s)?);
    eprintln!(
        "{} scans in {:.1} s; results in {}/",
        result.estimates.len(),
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    // One closing line of what the input lost or had repaired, zeros included.
    eprintln!("input: {report}");
    Ok(())
}

use fsg_io::input::InputReport;

/// The relations metric of the estimate and of the odometry.
fn evaluate_relations(path: &Path, result: &run::RunResult) -> anyhow::Result<serde_json::Value> {
    use fsg_io::relations::{evaluate, read_relations, RelationsConfig, RelationsReport};
    let rel = read_relations(path)?;
    let config = RelationsConfig::default();
    let est = evaluate(&rel, &output::trajectory(result)?, &config)?;
    let odo = evaluate(&rel, &output::odometry(result)?, &config)?;
    eprintln!("relations, estimate: {est}");
    eprintln!("relations, odometry: {odo}");
    let js = |r: &RelationsReport| {
        serde_json::json!({
            "relations": r.errors.len(), "unmatched": r.unmatched.len(),
            "translation_m": {"mean": r.translation_m.mean, "std": r.translation_m.std},
            "rotation_deg": {"mean": r.rotation_deg.mean, "std": r.rotation_deg.std},
            "within_10s": {
                "relations": r.short_translation_m.count,
                "translation_m": {"mean": r.short_translation_m.mean, "std": r.short_translation_m.std},
                "rotation_deg": {"mean": r.short_rotation_deg.mean, "std": r.short_rotation_deg.std},
            },
        })
    };
    Ok(
        serde_json::json!({ "file": path.display().to_string(), "estimate": js(&est), "odometry": js(&odo) }),
    )
}

/// `intel.clf.bz2` → `intel.relations`, when that file exists.
fn default_relations(log: &Path) -> Option<PathBuf> {
    let name = log.file_name()?.to_str()?;
    let stem = name.split(".clf").next()?;
    let p = log.with_file_name(format!("{stem}.relations"));
    p.exists().then_some(p)
}

/// Messages of the topics `pick` selects among an MCAP file's topics, when its statistics say
/// (the total of the progress line).
fn mcap_total(
    topics: &[fsg_io::mcap::TopicInfo],
    pick: impl Fn(&fsg_io::mcap::TopicInfo) -> bool,
) -> Option<u64> {
    let picked: Vec<_> = topics.iter().filter(|t| pick(t)).collect();
    if picked.len() != 1 {
        return None;
    }
    picked[0].messages
}

/// The progress line of a replay on stderr: scans, rate, and with a known total the share
/// done and the ETA; refreshed twice a second (wall clock: display only, never in results).
struct Progress {
    quiet: bool,
    total: Option<u64>,
    start: std::time::Instant,
    next: std::time::Duration,
    shown: bool,
}

impl Progress {
    fn new(quiet: bool, total: Option<u64>) -> Self {
        Progress {
            quiet,
            total,
            start: std::time::Instant::now(),
            next: std::time::Duration::from_millis(500),
            shown: false,
        }
    }

    fn tick(&mut self, n: u64, map: usize) {
        if self.quiet {
            return;
        }
        let el = self.start.elapsed();
        if el < self.next {
            return;
        }
        self.next = el + std::time::Duration::from_millis(500);
        let rate = n as f64 / el.as_secs_f64().max(1e-9);
        let eta = match self.total {
            Some(t) if t >= n && rate > 0.0 => format!(
                "/{t} ({:.0} %), ETA {:.0} s",
                100.0 * n as f64 / t.max(1) as f64,
                (t - n) as f64 / rate
            ),
            _ => String::new(),
        };
        eprint!("\r{n}{eta} scans, {rate:.0} scans/s, map {map} segments   ");
        self.shown = true;
    }

    fn done(&self) {
        if self.shown {
            eprintln!();
        }
    }
}
