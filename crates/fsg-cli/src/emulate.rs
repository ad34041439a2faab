//! `fsg-cli emulate`: an emulated LMS 200 on a pseudo-terminal. Prints the port path (first line
//! of standard output), then serves scans from the given source at the real timing until the
//! duration ends (or forever), and prints the emulator's counters as a JSON line at the end.

use anyhow::Context;
use lms200::driver::PtyEmulator;
use lms200::emulator::{EmulatorConfig, FaultConfig, ScanSource};
use lms200::{Baud, Variant};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Fault scenarios.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// No faults (the device still aborts a scan when a request arrives, as the real one does).
    Clean,
    /// Occasional faults: 2 % corrupted and 1 % shortened telegrams, 5 % NAKs and lost ACKs,
    /// 10 % false `02 80` headers inside scan data.
    Faulty,
    /// Heavy faults: 10 % corrupted, 5 % shortened, 20 % NAKs and lost ACKs, 30 % false headers.
    Hostile,
}

impl Scenario {
    /// The fault settings of the scenario.
    pub fn faults(self, seed: u64) -> FaultConfig {
        let (corrupt, drop_byte, nak, drop_ack, false_header) = match self {
            Scenario::Clean => (0.0, 0.0, 0.0, 0.0, 0.0),
            Scenario::Faulty => (0.02, 0.01, 0.05, 0.05, 0.10),
            Scenario::Hostile => (0.10, 0.05, 0.20, 0.20, 0.30),
        };
        FaultConfig {
            corrupt,
            drop_byte,
            nak,
            drop_ack,
            false_header,
            abort_on_request: true,
            seed,
        }
    }
}

/// Arguments of `fsg-cli emulate`.
#[derive(clap::Args, Debug, Clone)]
pub struct EmulateArgs {
    /// Fault scenario.
    #[arg(long, value_enum, default_value_t = Scenario::Clean)]
    pub scenario: Scenario,
    /// Seed of the fault generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Baud at power-on (9600 on a factory unit; 19200, 38400 or 500000 as if made permanent).
    #[arg(long, default_value_t = 9600)]
    pub power_on_baud: u32,
    /// Variant at power-on, ANGLE/RESOLUTION in degrees.
    #[arg(long, default_value = "180/0.5")]
    pub variant: Variant,
    /// Delay from start to the 90h power-on telegram, milliseconds.
    #[arg(long, default_value_t = 500)]
    pub power_on_delay_ms: u64,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Also create a symbolic link at this path to the pseudo-terminal (a stable port name).
    #[arg(long)]
    pub link: Option<PathBuf>,
}

/// Runs `emulate` with scans from `source` (the simulator, in `fsg-cli`).
pub fn run(args: &EmulateArgs, source: Box<dyn ScanSource + Send>) -> anyhow::Result<()> {
    let baud = Baud::from_bits_per_second(args.power_on_baud).with_context(|| {
        format!(
            "unsupported baud {}: use 9600, 19200, 38400 or 500000",
            args.power_on_baud
        )
    })?;
    if let Some(d) = args.duration {
        if !d.is_finite() || d < 0.0 {
            anyhow::bail!("invalid duration {d}");
        }
    }
    let cfg = EmulatorConfig {
        power_on_baud: baud,
        power_on_delay: Duration::from_millis(args.power_on_delay_ms),
        variant: args.variant,
        faults: args.scenario.faults(args.seed),
        ..EmulatorConfig::default()
    };
    let emu = PtyEmulator::spawn(cfg, source)?;
    if let Some(link) = &args.link {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(emu.path(), link)
            .with_context(|| format!("cannot create link {}", link.display()))?;
    }
    {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{}", emu.path())?;
        out.flush()?;
    }
    let start = Instant::now();
    while emu.is_running() {
        if let Some(d) = args.duration {
            if start.elapsed().as_secs_f64() >= d {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let s = emu.stats();
    emu.stop();
    if let Some(link) = &args.link {
        let _ = std::fs::remove_file(link);
    }
    println!(
        "{}",
        serde_json::json!({
            "type": "emulator_summary",
            "requests": s.requests, "crc_errors": s.crc_errors, "scans": s.scans,
            "aborted_scans": s.aborted_scans, "faults": s.faults, "bytes_sent": s.bytes_sent,
            "config_writes": s.config_writes,
        })
    );
    Ok(())
}
