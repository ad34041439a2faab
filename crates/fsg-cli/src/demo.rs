//! `fsg-cli demo`: full SLAM on a built-in simulator scenario.

use anyhow::Context;
use std::path::Path;

use fsg_core::PipelineConfig;

use crate::args::check_lidar_only;
use crate::{output, run};
use fsg_sim::{Scenario, Simulator};

/// The preset called `name`, or an error listing the presets.
pub fn preset(name: &str) -> anyhow::Result<Scenario> {
    Scenario::preset(name).with_context(|| {
        format!(
            "unknown scenario {name:?}; known: {}",
            fsg_sim::SCENARIOS.join(", ")
        )
    })
}

/// Runs the demo and writes the results folder.
pub fn demo(
    scenario: &str,
    seed: u64,
    base: PipelineConfig,
    lidar_only: bool,
    out: &Path,
) -> anyhow::Result<()> {
    let sc = preset(scenario)?;
    check_lidar_only(base.system(), lidar_only)?;
    output::prepare_dir(out, "results folder --out")?;
    let sim = Simulator::try_new(sc, seed)?;
    let mut result = run::run_simulation(sim, base.clone(), !lidar_only)?;
    result.config = Some(base);
    result.config_notes = vec![format!(
        "The scenario {scenario} then sets the sensor, the mount and the odometry noise, and \
         scales the grid evidence to its scan rate."
    )];
    let title = format!("fsgslam: {scenario} (seed {seed})");
    let s = output::write_all(out, &result, &title)?;
    println!("{}", serde_json::to_string_pretty(&s)?);
    println!(
        "results in {}/ (trajectory.tum, map.json, map.svg, map.png, summary.json, config.toml)",
        out.display()
    );
    Ok(())
}
