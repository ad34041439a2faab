//! Command-line values shared by several subcommands.

use anyhow::bail;
use fsg_core::sensor::RangeMode;
use fsg_core::PipelineConfig;

/// The value of `--mode`: the core's system, by its one name.
pub use fsg_core::System as ModeArg;

/// Range mode of a scanner, as on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RangeModeArg {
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

impl RangeModeArg {
    /// The sensor model's range mode.
    pub fn range_mode(self) -> RangeMode {
        match self {
            RangeModeArg::Mm8 => RangeMode::Mm8,
            RangeModeArg::Mm16 => RangeMode::Mm16,
            RangeModeArg::Mm32 => RangeMode::Mm32,
            RangeModeArg::Cm80 => RangeMode::Cm80,
        }
    }
}

/// The pipeline configuration of a system.
pub fn base_config(system: ModeArg) -> PipelineConfig {
    PipelineConfig::for_system(system)
}

/// The base configuration of a run: the file's with `--config` (then `--mode` must not be
/// given: the file says the mode), else the system `--mode` names (default the default
/// system).
pub fn base_from(
    config: Option<&std::path::Path>,
    mode: Option<ModeArg>,
) -> anyhow::Result<PipelineConfig> {
    match (config, mode) {
        (Some(_), Some(_)) => {
            bail!("--mode goes without --config: the configuration file says the mode (mode = ...)")
        }
        (Some(path), None) => crate::config::load(path),
        (None, m) => Ok(base_config(m.unwrap_or_default())),
    }
}

/// The name of a pipeline mode, as in the files and metadata.
pub fn mode_name(mode: fsg_core::Mode) -> &'static str {
    match mode {
        fsg_core::Mode::Paper => "paper",
        fsg_core::Mode::Baseline => "baseline",
    }
}

/// Refuses a system that needs wheel odometry (the baseline) without it.
pub fn check_lidar_only(system: fsg_core::System, lidar_only: bool) -> anyhow::Result<()> {
    if lidar_only && system.needs_odometry() {
        bail!(
            "the {system} needs wheel odometry: --lidar-only goes with --mode {} or {}",
            fsg_core::System::Hierarchical,
            fsg_core::System::Paper
        );
    }
    Ok(())
}
