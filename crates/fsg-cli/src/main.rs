//! `fsg-cli`: the command-line front of fsgslam.

mod output;
mod picture;
mod run;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use fsg_core::sensor::RangeMode;
use fsg_core::{PipelineConfig, Pose2};
use fsg_io::record::LogRecord;
use fsg_sim::{Scenario, Simulator};

#[derive(Parser)]
#[command(
    name = "fsg-cli",
    version,
    about = "ROS-free 2D laser SLAM (fuzzy support grid + WLSM + EKF-SLAM)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    /// The paper's system: FSG-supported extraction and WLSM odometry.
    Paper,
    /// The baseline: split-and-merge on raw scans and wheel odometry.
    Baseline,
}

#[derive(Subcommand)]
enum Command {
    /// Full SLAM on a built-in simulator scenario; writes the results folder.
    Demo {
        /// Scenario (see `fsg-cli scenarios`).
        #[arg(long, default_value = "corridor-people")]
        scenario: String,
        /// Seed of the simulator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Which system.
        #[arg(long, value_enum, default_value_t = ModeArg::Paper)]
        mode: ModeArg,
        /// Ignore the wheel odometry (lidar-only; paper mode only).
        #[arg(long)]
        lidar_only: bool,
        /// Results folder.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
    },
    /// Lists the simulator scenarios.
    Scenarios,
    /// SLAM offline on a log (CARMEN .clf, .clf.bz2, .clf.gz); writes the results folder.
    Replay {
        /// The log.
        log: PathBuf,
        /// Results folder.
        #[arg(long, default_value = "out/replay")]
        out: PathBuf,
        /// Which system.
        #[arg(long, value_enum, default_value_t = ModeArg::Paper)]
        mode: ModeArg,
        /// Ignore the log's odometry (lidar-only; paper mode only).
        #[arg(long)]
        lidar_only: bool,
        /// Range mode of the scanner that recorded the log: the error codes it marks as
        /// invalid. Classic CARMEN logs of an LMS in cm mode carry 81.83 m for "no return".
        #[arg(long, value_enum, default_value_t = RangeModeArg::Cm80)]
        range_mode: RangeModeArg,
        /// Extract features every N scans.
        #[arg(long, default_value_t = 10)]
        feature_every: u32,
        /// Ground-truth relations (Kümmerle et al. 2009) to evaluate the trajectory against;
        /// by default `LOG`'s name with `.relations` in place of `.clf[.bz2|.gz]`, when it exists.
        #[arg(long)]
        relations: Option<PathBuf>,
        /// No progress line.
        #[arg(long)]
        quiet: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum RangeModeArg {
    /// 8 m, mm.
    #[value(name = "8m")]
    Mm8,
    /// 16 m, mm.
    #[value(name = "16m")]
    Mm16,
    /// 32 m, mm.
    #[value(name = "32m")]
    Mm32,
    /// 80 m, cm.
    #[value(name = "80m")]
    Cm80,
}

fn base_config(mode: ModeArg) -> PipelineConfig {
    match mode {
        ModeArg::Paper => PipelineConfig::paper(),
        ModeArg::Baseline => PipelineConfig::baseline(),
    }
}

fn demo(
    scenario: &str,
    seed: u64,
    mode: ModeArg,
    lidar_only: bool,
    out: &Path,
) -> Result<(), String> {
    let sc = Scenario::preset(scenario).ok_or_else(|| {
        format!(
            "unknown scenario {scenario:?}; known: {}",
            fsg_sim::SCENARIOS.join(", ")
        )
    })?;
    if lidar_only && matches!(mode, ModeArg::Baseline) {
        return Err(
            "the baseline needs wheel odometry: --lidar-only goes with --mode paper".into(),
        );
    }
    let sim = Simulator::try_new(sc, seed).map_err(|e| e.to_string())?;
    let result = run::run_simulation(sim, base_config(mode), !lidar_only)?;
    let title = format!("fsgslam: {scenario} (seed {seed})");
    let s = output::write_all(out, &result, &title)?;
    println!(
        "{}",
        serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?
    );
    println!(
        "results in {}/ (trajectory.tum, map.json, map.svg, map.png, summary.json)",
        out.display()
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn replay(
    log: &Path,
    out: &Path,
    mode: ModeArg,
    lidar_only: bool,
    range_mode: RangeModeArg,
    feature_every: u32,
    relations: Option<PathBuf>,
    quiet: bool,
) -> Result<(), String> {
    if lidar_only && matches!(mode, ModeArg::Baseline) {
        return Err(
            "the baseline needs wheel odometry: --lidar-only goes with --mode paper".into(),
        );
    }
    let mut reader =
        fsg_io::open_log(log, &fsg_io::OpenOptions::default()).map_err(|e| e.to_string())?;
    let mut config = base_config(mode);
    config.sensor.range_mode = match range_mode {
        RangeModeArg::Mm8 => RangeMode::Mm8,
        RangeModeArg::Mm16 => RangeMode::Mm16,
        RangeModeArg::Mm32 => RangeMode::Mm32,
        RangeModeArg::Cm80 => RangeMode::Cm80,
    };
    config.schedule = fsg_core::pipeline::FeatureSchedule::EveryScans(feature_every);
    // The first scans give the log's scan rate, to which the grid's per-update evidence is scaled.
    let mut records = reader.by_ref().filter_map(|rec| match rec {
        Ok(LogRecord::Scan(scan)) => Some(Ok(scan)),
        Ok(_) => None,
        Err(e) => Some(Err(e)),
    });
    let mut head = Vec::new();
    for rec in records.by_ref() {
        head.push(rec);
        if head.len() >= RATE_PROBE_SCANS {
            break;
        }
    }
    let rate = scan_rate_hz(head.iter().filter_map(|r| r.as_ref().ok()).map(|s| s.stamp));
    config.grid = config.grid.scaled_to_rate(rate);
    let mut runner: Option<run::Runner> = None;
    let mut bad_records = 0usize;
    let t0 = std::time::Instant::now();
    for rec in head.into_iter().chain(records) {
        let scan = match rec {
            Ok(r) => r,
            Err(e) => {
                bad_records += 1;
                if bad_records <= 5 {
                    eprintln!("warning: {e}");
                }
                continue;
            }
        };
        let r = match runner.as_mut() {
            Some(r) => r,
            None => {
                // The laser offset of the log is the sensor mount.
                config.mount = scan.laser_offset;
                runner.insert(run::Runner::new(
                    config.clone(),
                    &log.display().to_string(),
                )?)
            }
        };
        let odo: Option<Pose2> = if lidar_only { None } else { scan.odom };
        r.ranges(
            &scan.ranges,
            scan.angle_min,
            scan.angle_increment,
            scan.stamp,
            odo,
        );
        let n = r.result.estimates.len();
        if !quiet && n % 500 == 0 && n > 0 {
            let el = t0.elapsed().as_secs_f64();
            eprint!(
                "\r{n} scans, {:.0} scans/s, map {} segments   ",
                n as f64 / el,
                r.pipeline.ekf().map().len()
            );
        }
    }
    if !quiet {
        eprintln!();
    }
    let runner = runner.ok_or_else(|| format!("{}: no laser scan in the log", log.display()))?;
    let result = runner.finish();
    let title = format!("fsgslam: {}", log.display());
    let mut s = output::write_all(out, &result, &title)?;
    if let Some(path) = relations.or_else(|| default_relations(log)) {
        s["relations"] = evaluate_relations(&path, &result)?;
        let text = serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?;
        std::fs::write(out.join("summary.json"), text).map_err(|e| e.to_string())?;
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?
    );
    eprintln!(
        "{} scans in {:.1} s; results in {}/",
        result.estimates.len(),
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

/// Scans read ahead to measure a log's scan rate.
const RATE_PROBE_SCANS: usize = 50;

/// Median scan rate (Hz) of a sequence of stamps (s); NaN when it cannot be told.
fn scan_rate_hz(stamps: impl Iterator<Item = f64>) -> f64 {
    let stamps: Vec<f64> = stamps.collect();
    let mut dt: Vec<f64> = stamps
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if dt.is_empty() {
        return f64::NAN;
    }
    dt.sort_by(f64::total_cmp);
    1.0 / dt[dt.len() / 2]
}

/// The relations metric of the estimate and of the odometry.
fn evaluate_relations(path: &Path, result: &run::RunResult) -> Result<serde_json::Value, String> {
    use fsg_io::relations::{evaluate, read_relations, RelationsConfig, RelationsReport};
    let rel = read_relations(path).map_err(|e| e.to_string())?;
    let config = RelationsConfig::default();
    let est = evaluate(&rel, &output::trajectory(result), &config).map_err(|e| e.to_string())?;
    let odo = evaluate(&rel, &result.odometry, &config).map_err(|e| e.to_string())?;
    eprintln!("relations, estimate: {est}");
    eprintln!("relations, odometry: {odo}");
    let js = |r: &RelationsReport| {
        serde_json::json!({
            "relations": r.errors.len(), "unmatched": r.unmatched.len(),
            "translation_m": {"mean": r.translation_m.mean, "std": r.translation_m.std},
            "rotation_deg": {"mean": r.rotation_deg.mean, "std": r.rotation_deg.std},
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Demo {
            scenario,
            seed,
            mode,
            lidar_only,
            out,
        } => demo(&scenario, seed, mode, lidar_only, &out),
        Command::Scenarios => {
            for name in fsg_sim::SCENARIOS {
                let s = Scenario::preset(name).expect("listed presets exist");
                println!("{name:22} {}", s.description);
            }
            Ok(())
        }
        Command::Replay {
            log,
            out,
            mode,
            lidar_only,
            range_mode,
            feature_every,
            relations,
            quiet,
        } => replay(
            &log,
            &out,
            mode,
            lidar_only,
            range_mode,
            feature_every,
            relations,
            quiet,
        ),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
