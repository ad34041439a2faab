//! `fsg-cli`: the command-line front of fsgslam. This file only parses and dispatches.

mod args;
mod bitmap_font;
mod config;
mod decode;
mod demo;
mod emulate;
mod errors;
mod le;
mod live;
mod lmsformat;
mod localize_out;
mod occupancy_out;
mod output;
mod picture;
mod replay;
mod results_mcap;
mod run;
mod scan_log;
mod sim_source;
mod simlog;
mod spill;
mod telegrams;
mod view;

use std::path::PathBuf;

use anyhow::anyhow;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use fsg_core::{PipelineConfig, System};
use fsg_sim::Scenario;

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
        /// Which system (default hierarchical; not with --config).
        #[arg(long, value_enum)]
        mode: Option<System>,
        /// Pipeline configuration file (TOML; `fsg-cli config` prints the defaults).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Ignore the wheel odometry (lidar-only; not with the baseline).
        #[arg(long)]
        lidar_only: bool,
        /// Results folder.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        /// Localize the run on the saved map of this results folder (of an earlier `demo` or
        /// `replay`) instead of mapping: trajectory.tum, localization.csv, summary.json.
        #[arg(long, value_name = "RESULTS_DIR")]
        localize: Option<PathBuf>,
    },
    /// Prints the default pipeline configuration as commented TOML (for --config).
    Config {
        /// Whose defaults (default hierarchical, the default system of every command).
        #[arg(long, value_enum)]
        mode: Option<System>,
        /// The baseline's defaults (the same as `--mode baseline`).
        #[arg(long, conflicts_with = "mode")]
        baseline: bool,
    },
    /// Lists the simulator scenarios.
    Scenarios,
    /// SLAM offline on a log (CARMEN .clf[.bz2|.gz], or .mcap); writes the results folder.
    Replay(replay::ReplayArgs),
    /// SLAM live on an LMS 200 (or `fsg-cli emulate`); writes the results folder.
    Run(live::RunArgs),
    /// Converts a log (CARMEN .clf[.bz2|.gz], or any log `replay` reads) into a ROS 2 MCAP log:
    /// /scan LaserScan, /odom Odometry, /tf odom→base_link, /tf_static base_link→laser.
    Convert {
        /// The input log.
        input: PathBuf,
        /// The MCAP file to write.
        output: PathBuf,
    },
    /// Writes a simulator run as a ROS 2 MCAP log (scans, wheel odometry, /tf) with ground
    /// truth (/ground_truth/odom, /ground_truth/walls); `replay` reads it.
    Sim {
        /// Scenario (see `fsg-cli scenarios`).
        scenario: String,
        /// The MCAP file to write.
        output: PathBuf,
        /// Seed of the simulator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Stop after this many scans (default: the whole scenario).
        #[arg(long)]
        scans: Option<u64>,
    },
    /// Rewrites the readable part of an MCAP file cut short (a recording whose process was
    /// killed) as a finished MCAP file with a summary; says what it kept and dropped.
    Recover {
        /// The MCAP file to read.
        input: PathBuf,
        /// The MCAP file to write (default: the input's name with `.recovered.mcap`).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Decodes a raw LMS 200 byte capture into JSON lines.
    Decode(decode::DecodeArgs),
    /// An emulated LMS 200 on a pseudo-terminal, scanning a simulator scenario.
    Emulate {
        /// Simulator scenario the emulated scanner sees (see `fsg-cli scenarios`); it loops.
        #[arg(long, default_value = "corridor-people")]
        world: String,
        /// Seed of the simulator.
        #[arg(long, default_value_t = 1)]
        world_seed: u64,
        #[command(flatten)]
        args: emulate::EmulateArgs,
    },
}

/// `fsg-cli recover`: the counts go to stderr; what was dropped is reported, not an error.
fn recover(input: &std::path::Path, output: Option<&std::path::Path>) -> anyhow::Result<()> {
    let output = match output {
        Some(o) => o.to_path_buf(),
        None => input.with_extension("recovered.mcap"),
    };
    output::prepare_file(&output, "output")?;
    let r = fsg_io::mcap::recover(input, &output)?;
    eprintln!(
        "{}: kept {} messages from {} complete chunks ({} bytes of {}); dropped {} bytes at the tail",
        output.display(),
        r.messages,
        r.chunks,
        r.kept_bytes,
        input.display(),
        r.dropped_bytes
    );
    if let Some(why) = &r.stopped_by {
        eprintln!("reading stopped: {why}");
    }
    Ok(())
}

/// `fsg-cli convert`: the MCAP is complete and readable even when the input ends early; that
/// error is reported after it is written.
fn convert(input: &std::path::Path, output: &std::path::Path) -> anyhow::Result<()> {
    output::prepare_file(output, "output")?;
    let mut reader =
        fsg_io::open_log(input, &fsg_io::OpenOptions::default()).map_err(errors::log_error)?;
    let s = fsg_io::convert::convert_to_mcap(
        reader.as_mut(),
        output,
        &fsg_io::convert::ConvertOptions::default(),
    )?;
    for e in &s.first_errors {
        eprintln!("warning: {e}");
    }
    let odometry = if s.odometry_retimed {
        "the scans' held odometry dropped for the odometry records, interpolated at the scan \
         stamps on replay"
            .to_string()
    } else {
        format!(
            "{} odometry records left out: the scans carry their own",
            s.odometry_records_left_out
        )
    };
    eprintln!(
        "{}: {} scans, {} odometry messages ({odometry}), {} bad records skipped",
        output.display(),
        s.scans,
        s.odometry,
        s.bad_records
    );
    match s.fatal {
        Some(e) => Err(anyhow!("{e} (the MCAP holds what was read before)")),
        None if s.scans == 0 => Err(anyhow!("{}: no laser scan in the log", input.display())),
        None => Ok(()),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Demo {
            scenario,
            seed,
            mode,
            config,
            lidar_only,
            out,
            localize,
        } => args::base_from(config.as_deref(), mode).and_then(|base| match &localize {
            Some(map) => localize_out::demo(&scenario, seed, base, lidar_only, map, &out),
            None => demo::demo(&scenario, seed, base, lidar_only, &out),
        }),
        Command::Config { mode, baseline } => {
            let c = PipelineConfig::for_system(if baseline {
                System::Baseline
            } else {
                mode.unwrap_or_default()
            });
            config::to_toml(&c, &config::defaults_header()).map(|t| println!("{t}"))
        }
        Command::Scenarios => {
            for name in fsg_sim::SCENARIOS {
                let s = Scenario::preset(name).expect("listed presets exist");
                println!("{name:22} {}", s.description);
            }
            Ok(())
        }
        Command::Replay(a) => replay::replay(&a),
        Command::Run(a) => live::run(&a),
        Command::Convert { input, output } => convert(&input, &output),
        Command::Sim {
            scenario,
            output,
            seed,
            scans,
        } => output::prepare_file(&output, "output")
            .and_then(|()| simlog::write_sim_log(&scenario, seed, scans, &output))
            .map(|s| {
                eprintln!(
                    "{}: {} scans of {scenario} (seed {seed})",
                    output.display(),
                    s.scans
                )
            }),
        Command::Recover { input, output } => recover(&input, output.as_deref()),
        Command::Decode(a) => decode::run(&a),
        Command::Emulate {
            world,
            world_seed,
            args,
        } => demo::preset(&world)
            .and_then(|sc| sim_source::SimSource::new(sc, world_seed))
            .and_then(|src| emulate::run(&args, Box::new(src))),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The message, then its causes: `what failed: why`.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
