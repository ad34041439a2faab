//! The results folder of a run: trajectory (TUM), map (JSON), picture (SVG, PNG) and a JSON
//! summary of the metrics. Everything written here is a function of the estimates alone, so
//! the same input and configuration give the same bytes (timings go to `timing.json`).

use anyhow::{anyhow, bail, Context};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use fsg_core::Segment;
use fsg_io::record::StampedPose;
use serde_json::{json, Value};

use fsg_core::map_consistency::{OccupancyGrid, OCCUPIED};

use crate::picture::{colour, stroke, CellRun, LegendEntry, Mark, Picture, Role, Shape, View};
use crate::run::RunResult;
use fsg_core::global::hierarchy::CloseReport;

/// Distance (m) and angle (rad) within which a map segment lies on a true wall.
const ON_WALL_M: f64 = 0.25;
const ON_WALL_RAD: f64 = 0.175;

fn seg_to_wall_distance(p: [f64; 2], w: &[[f64; 2]; 2]) -> f64 {
    let (ax, ay, bx, by) = (w[0][0], w[0][1], w[1][0], w[1][1]);
    let (dx, dy) = (bx - ax, by - ay);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - ax) * dx + (p[1] - ay) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p[0] - ax - t * dx).powi(2) + (p[1] - ay - t * dy).powi(2)).sqrt()
}

/// True when the segment's centre lies on a true wall, parallel to it.
pub fn on_true_wall(s: &Segment, walls: &[[[f64; 2]; 2]]) -> bool {
    let c = s.center();
    walls.iter().any(|w| {
        let wall_angle = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
        let d = fsg_core::geometry::wrap_angle(s.location.phi - wall_angle);
        let parallel = d.abs().min(std::f64::consts::PI - d.abs()) < ON_WALL_RAD;
        parallel && seg_to_wall_distance([c.x, c.y], w) < ON_WALL_M
    })
}

/// RMS and final translational error (m) and RMS heading error (deg) of `est` against `truth`,
/// matching poses by stamp.
pub fn trajectory_error(est: &[StampedPose], truth: &[StampedPose]) -> Value {
    let mut sum_t = 0.0;
    let mut sum_r = 0.0;
    let mut n = 0usize;
    let mut last = 0.0;
    let mut j = 0usize;
    for e in est {
        while j + 1 < truth.len() && truth[j].stamp < e.stamp - 1e-9 {
            j += 1;
        }
        if (truth[j].stamp - e.stamp).abs() > 1e-6 {
            continue;
        }
        let d = truth[j].pose.between(&e.pose);
        let t2 = d.x * d.x + d.y * d.y;
        sum_t += t2;
        sum_r += d.phi.to_degrees().powi(2);
        last = t2.sqrt();
        n += 1;
    }
    if n == 0 {
        return Value::Null;
    }
    json!({
        "poses": n,
        "rms_translation_m": (sum_t / n as f64).sqrt(),
        "rms_rotation_deg": (sum_r / n as f64).sqrt(),
        "final_translation_m": last,
    })
}

/// The estimated trajectory as stamped poses, in memory (for the metrics that need it whole).
pub fn trajectory(r: &RunResult) -> anyhow::Result<Vec<StampedPose>> {
    r.estimates
        .iter()
        .map(|e| e.map(|e| StampedPose::new(e.stamp, e.pose)))
        .collect::<std::io::Result<_>>()
        .context("the run's estimates could not be read back")
}

/// The wheel odometry of the run, in memory (for the metrics that need it whole).
pub fn odometry(r: &RunResult) -> anyhow::Result<Vec<StampedPose>> {
    r.odometry
        .to_vec()
        .context("the run's wheel odometry could not be read back")
}

/// The ground-truth-free consistency score of a run (`fsg_core::map_consistency`): every
/// scan cast from its final pose (the trajectory's), the sensor at that pose ⊕ the mount.
pub fn consistency(r: &RunResult) -> fsg_core::map_consistency::ConsistencyScore {
    crate::occupancy_out::hit_miss_grid(r).score()
}

/// The consistency score as summary.json gives it.
fn consistency_json(r: &RunResult) -> Value {
    let c = consistency(r);
    let d = fsg_core::map_consistency::ConsistencyConfig::default();
    json!({
        "crisp_share": c.crisp_share, "mean_entropy_bits": c.mean_entropy_bits,
        "keyframes": c.keyframes, "rays": c.rays, "hit_cells": c.hit_cells, "cell_m": d.cell_m,
    })
}

/// The summary of a run (deterministic).
pub fn summary(r: &RunResult) -> anyhow::Result<Value> {
    let steps = &r.steps;
    let n = steps.count.max(1) as f64;
    let mean = |k: usize| steps.sums[k] / n;
    let mut s = json!({
        "input": r.input,
        "scans": r.estimates.len(),
        "skipped_scans": r.skipped,
        "ekf_steps": steps.count,
        "map_segments": r.map.len(),
        "mean_observations": mean(0),
        "mean_matched": mean(1),
        "mean_matching_ratio": mean(2),
        "mean_nis_per_dof": mean(3),
        "wlsm_increments": steps.increments[0],
        "fallback_increments": steps.increments[1],
        "final_pose": r.last_estimate().map(|e| json!([e.pose.x, e.pose.y, e.pose.phi])),
        "consistency": consistency_json(r),
    });
    if let Some(t) = &r.truth {
        let spurious = r.map.iter().filter(|m| !on_true_wall(m, &t.walls)).count();
        s["truth"] = json!({
            "trajectory_error": trajectory_error(&trajectory(r)?, &t.poses),
            "odometry_error": trajectory_error(&odometry(r)?, &t.poses),
            "map_segments_off_walls": spurious,
            "observed_segments": t.observations,
            "observed_segments_mostly_dynamic_or_mixed": t.spurious_observations,
        });
    }
    if let Some(h) = &r.local_maps {
        s["local_maps"] = json!({
            "maps": h.maps, "loop_edges": h.loop_edges, "loop_edges_rejected": h.loop_edges_rejected,
        });
        // Loop edges: candidate matches tried, edges that entered the graph, and of those the
        // ones in use and the ones switched off as false closures.
        s["loop_edges"] = json!({
            "candidates": steps.candidates,
            "proposed": h.loop_edges + h.loop_edges_rejected,
            "accepted": h.loop_edges, "rejected": h.loop_edges_rejected,
        });
    }
    if let Some((i, why)) = &r.first_skipped {
        s["first_skipped"] = json!({"scan": i, "reason": why});
    }
    if let Some(why) = &r.global_error {
        s["global_level_error"] = json!(why);
    }
    Ok(s)
}

/// Pose covariance ellipses drawn: about this many along the path.
const PICTURE_ELLIPSES: usize = 25;
/// Scale of the covariance ellipses (standard deviations).
const ELLIPSE_SIGMAS: f64 = 3.0;

/// The occupied cells of a grid as runs along its rows.
fn occupied_runs(g: &OccupancyGrid) -> Vec<CellRun> {
    let mut runs = Vec::new();
    for row in 0..g.height {
        let mut col = 0;
        while col < g.width {
            let start = col;
            while g.get(col, row) == Some(OCCUPIED) {
                col += 1;
            }
            if col > start {
                runs.push(CellRun {
                    row,
                    col: start,
                    len: col - start,
                });
            }
            col += 1;
        }
    }
    runs
}

/// The true walls and path of a simulated world.
fn push_truth(p: &mut Picture, t: &crate::run::Truth) {
    for w in &t.walls {
        p.push(
            Shape::Line {
                a: w[0],
                b: w[1],
                colour: colour::TRUTH,
                width: stroke::TRUTH,
            },
            Role::Framed,
        );
    }
    p.push(
        Shape::Polyline {
            points: t.poses.iter().map(|s| [s.pose.x, s.pose.y]).collect(),
            colour: colour::TRUE_PATH,
            width: stroke::PATH,
        },
        Role::Framed,
    );
}

/// The estimated path in scan order (a feature scan's estimate is final after the scans that
/// follow it, so the run lists them out of order), and the 3σ position ellipse of about
/// [`PICTURE_ELLIPSES`] feature scans along it, drawn where they fall in the frame (a large one
/// would otherwise shrink the map); returns the path and the number of EKF steps from one
/// ellipse to the next, `None` when none is drawn.
fn push_ellipses(p: &mut Picture, r: &RunResult) -> anyhow::Result<(Vec<[f64; 2]>, Option<usize>)> {
    let back = "the run's estimates could not be read back";
    let mut features = 0usize;
    let mut path = Vec::new();
    for e in r.by_index.iter() {
        let e = e.context(back)?;
        features += usize::from(e.feature);
        path.push([e.pose.x, e.pose.y]);
    }
    let every = (features / PICTURE_ELLIPSES).max(1);
    let feature = r
        .by_index
        .iter()
        .filter(|e| e.as_ref().map_or(true, |e| e.feature));
    for e in feature.step_by(every) {
        let e = e.context(back)?;
        let c = e.covariance;
        p.push(
            Shape::Ellipse {
                centre: [e.pose.x, e.pose.y],
                covariance: [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
                sigmas: ELLIPSE_SIGMAS,
                colour: colour::ELLIPSE,
            },
            Role::Context,
        );
    }
    Ok((path, (features > 0).then_some(every)))
}

/// The legend label of the wheel odometry, saying how far it leaves the frame (m) if it does.
fn odometry_label(view: &View, odometry: &[[f64; 2]]) -> String {
    let farthest = odometry
        .iter()
        .map(|&p| view.distance(p))
        .fold(0.0, f64::max);
    if farthest > 0.0 {
        format!("wheel odometry (clipped: up to {farthest:.0} m outside)")
    } else {
        "wheel odometry".to_owned()
    }
}

/// The map picture, framed on the map and the estimated path: the occupied cells of the global
/// occupancy grid as a light background, true walls and path (simulator), wheel odometry
/// (clipped to the frame), 3σ position ellipses, the estimated path and the map segments.
pub fn picture(
    r: &RunResult,
    title: &str,
    grid: Option<&OccupancyGrid>,
) -> anyhow::Result<Picture> {
    let mut p = Picture {
        title: title.to_string(),
        ..Picture::default()
    };
    let grid = grid.filter(|g| !g.data.is_empty());
    if let Some(g) = grid {
        p.push(
            Shape::Cells {
                origin: g.origin,
                resolution: g.resolution,
                runs: occupied_runs(g),
                colour: colour::GRID,
            },
            Role::Framed,
        );
    }
    if let Some(t) = &r.truth {
        push_truth(&mut p, t);
    }
    let odometry: Vec<[f64; 2]> = r
        .odometry
        .iter()
        .map(|s| s.map(|s| [s.pose.x, s.pose.y]))
        .collect::<std::io::Result<_>>()
        .context("the run's wheel odometry could not be read back")?;
    if !odometry.is_empty() {
        p.push(
            Shape::Polyline {
                points: odometry.clone(),
                colour: colour::ODOMETRY,
                width: stroke::PATH,
            },
            Role::Context,
        );
    }
    let (path, ellipses_every) = push_ellipses(&mut p, r)?;
    p.push(
        Shape::Polyline {
            points: path,
            colour: colour::ESTIMATE,
            width: stroke::ESTIMATE,
        },
        Role::Framed,
    );
    for s in &r.map {
        let (a, b) = s.endpoints();
        let spurious = r.truth.as_ref().is_some_and(|t| !on_true_wall(s, &t.walls));
        p.push(
            Shape::Line {
                a: [a.x, a.y],
                b: [b.x, b.y],
                colour: if spurious {
                    colour::SPURIOUS
                } else {
                    colour::MAP
                },
                width: stroke::MAP,
            },
            Role::Framed,
        );
    }
    p.legend = legend(&p.view(), r, &odometry, grid, ellipses_every);
    Ok(p)
}

/// The legend, the map and the estimate first; the odometry's entry says how far it leaves
/// `view`.
fn legend(
    view: &View,
    r: &RunResult,
    odometry: &[[f64; 2]],
    grid: Option<&OccupancyGrid>,
    ellipses_every: Option<usize>,
) -> Vec<LegendEntry> {
    let mut l = vec![LegendEntry::new(
        "map segments",
        colour::MAP,
        Mark::Line(stroke::MAP),
    )];
    if r.truth.is_some() {
        l.push(LegendEntry::new(
            "segments off the walls",
            colour::SPURIOUS,
            Mark::Line(stroke::MAP),
        ));
    }
    l.push(LegendEntry::new(
        "estimated path",
        colour::ESTIMATE,
        Mark::Line(stroke::ESTIMATE),
    ));
    if !odometry.is_empty() {
        let label = odometry_label(view, odometry);
        l.push(LegendEntry::new(
            label,
            colour::ODOMETRY,
            Mark::Line(stroke::PATH),
        ));
    }
    if r.truth.is_some() {
        l.push(LegendEntry::new(
            "true walls",
            colour::TRUTH,
            Mark::Line(stroke::TRUTH),
        ));
        l.push(LegendEntry::new(
            "true path",
            colour::TRUE_PATH,
            Mark::Line(stroke::PATH),
        ));
    }
    if let Some(every) = ellipses_every {
        l.push(LegendEntry::new(
            format!("position 3-sigma, every {every} EKF steps"),
            colour::ELLIPSE,
            Mark::Ring,
        ));
    }
    if let Some(g) = grid {
        l.push(LegendEntry::new(
            format!("occupied cells ({:.0} cm grid)", g.resolution * 100.0),
            colour::GRID,
            Mark::Swatch,
        ));
    }
    l
}

/// The map as JSON (`fsg_io::segmap`, loads back with `load_segment_map`): every segment
/// with its SPmodel location, covariance, extent and endpoints, in the frame `map` (W, the
/// initial robot pose).
pub fn map_json(map: &[Segment]) -> Value {
    fsg_io::segmap::to_json(&fsg_io::segmap::SegmentMap {
        frame: "map".into(),
        segments: map.to_vec(),
    })
}

fn write_json(path: &Path, v: &Value) -> anyhow::Result<()> {
    let f = File::create(path).with_context(|| path.display().to_string())?;
    serde_json::to_writer_pretty(BufWriter::new(f), v).with_context(|| path.display().to_string())
}

fn create(path: &Path) -> anyhow::Result<BufWriter<File>> {
    File::create(path)
        .map(BufWriter::new)
        .with_context(|| path.display().to_string())
}

/// Streams `poses` into the TUM file `path`.
fn write_tum(
    path: &Path,
    poses: impl Iterator<Item = std::io::Result<StampedPose>>,
) -> anyhow::Result<()> {
    let name = || path.display().to_string();
    let mut w = fsg_io::tum::TumWriter::new(create(path)?);
    for p in poses {
        w.write(&p.with_context(name)?).with_context(name)?;
    }
    w.finish().map(|_| ()).with_context(name)
}

/// The trajectory in KITTI form (`trajectory.kitti`, 3×4 row-major per line) with its stamps
/// (`trajectory.times`), for evo's `kitti` input, streamed from the run's estimates.
fn write_kitti(dir: &Path, r: &RunResult) -> anyhow::Result<()> {
    let mut kitti = fsg_io::kitti::KittiWriter::new(create(&dir.join("trajectory.kitti"))?);
    let mut times = create(&dir.join("trajectory.times"))?;
    for (i, e) in r.estimates.iter().enumerate() {
        let e = e.context("the run's estimates could not be read back")?;
        kitti.write(&e.pose).context("trajectory.kitti")?;
        // One stamp a line, as `fsg_io::kitti::write_times` writes them.
        if !e.stamp.is_finite() {
            bail!("trajectory.times: line {}: a stamp is not finite", i + 1);
        }
        writeln!(times, "{}", e.stamp).context("trajectory.times")?;
    }
    kitti.finish().context("trajectory.kitti")?;
    times.flush().context("trajectory.times")?;
    Ok(())
}

/// The JSON record of one EKF step in `ekf_steps.json`, pretty-printed as an element of its
/// array (without the array's indentation); `sigma` is the pose σ of the step's scan (m, m,
/// rad).
pub fn ekf_step_json(
    e: &fsg_core::pipeline::EkfStep,
    sigma: Option<[f64; 3]>,
    closed: Option<&CloseReport>,
) -> String {
    let v = json!({
        "pose_sigma": sigma,
        "wlsm_increments": e.wlsm_increments, "fallback_increments": e.fallback_increments,
        "scan": e.index, "stamp": e.stamp,
        "observations": e.update.observations, "matched": e.update.matched,
        "matching_ratio": e.update.matching_ratio, "map_size": e.update.map_size,
        "nis": e.update.nis, "nis_dof": e.update.nis_dof,
        "closed_map": closed.map(|c| json!({
            "new_map": c.map, "candidates": c.candidates, "loops_added": c.loops_added,
            "loops_rejected": c.loops_rejected, "best_score": c.best_score,
            "optimization": c.optimization.map(|o| json!({
                "iterations": o.iterations, "initial_cost": o.initial_cost,
                "final_cost": o.final_cost, "converged": o.converged,
            })),
        })),
    });
    serde_json::to_string_pretty(&v).expect("a JSON value prints")
}

/// Writes pretty-printed JSON `items` as the array `serde_json::to_writer_pretty` writes:
/// each item's lines indented by `indent` + 2 spaces, the brackets by `indent`.
fn write_json_array(
    w: &mut impl Write,
    items: impl Iterator<Item = std::io::Result<String>>,
    indent: &str,
) -> anyhow::Result<()> {
    let mut first = true;
    for item in items {
        let item = item.context("the run's EKF steps could not be read back")?;
        w.write_all(if first { b"[\n" } else { b",\n" })?;
        first = false;
        for (k, line) in item.split('\n').enumerate() {
            if k > 0 {
                w.write_all(b"\n")?;
            }
            write!(w, "{indent}  {line}")?;
        }
    }
    if first {
        w.write_all(b"[]")?;
    } else {
        write!(w, "\n{indent}]")?;
    }
    Ok(())
}

/// `ekf_steps.json` and `timing.json`, streamed from the run's records.
fn write_steps(dir: &Path, r: &RunResult) -> anyhow::Result<()> {
    let p = dir.join("ekf_steps.json");
    let mut w = create(&p)?;
    write_json_array(&mut w, r.steps.json.iter(), "")
        .and_then(|()| w.flush().map_err(Into::into))
        .with_context(|| p.display().to_string())?;
    let p = dir.join("timing.json");
    let mut w = create(&p)?;
    let times = r
        .steps
        .times
        .iter()
        .map(|t| t.map(|t| serde_json::to_string(&json!(t)).expect("a JSON value prints")));
    (|| {
        w.write_all(b"{\n  \"estimation_time_s\": ")?;
        write_json_array(&mut w, times, "  ")?;
        w.write_all(b"\n}")?;
        w.flush().map_err(anyhow::Error::from)
    })()
    .with_context(|| p.display().to_string())
}

/// Makes the folder `dir` (with its parents) and checks that files can be written in it, by
/// creating and removing a probe file, so that a folder that cannot hold the results fails
/// before any work rather than after it. `what` names the folder in the error.
pub fn prepare_dir(dir: &Path, what: &str) -> anyhow::Result<()> {
    let fail = |e: std::io::Error| {
        anyhow!(
            "{what} {}: cannot be written: {e} (checked before starting)",
            dir.display()
        )
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(format!(".fsg-cli-write-probe-{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(fail)?;
    std::fs::remove_file(&probe).map_err(fail)
}

/// Checks that the file `path` can be written: its folder is made and probed
/// ([`prepare_dir`]); the file itself is not touched.
pub fn prepare_file(path: &Path, what: &str) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!("{what} {}: is a directory", path.display());
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    prepare_dir(dir, &format!("the folder of {what}"))
}

/// Writes the results folder. The outputs drawn from the whole run are written one after the
/// other, each from the run's records on disk, so that the memory of one is free for the next.
pub fn write_all(dir: &Path, r: &RunResult, title: &str) -> anyhow::Result<Value> {
    std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    let trajectory = r
        .estimates
        .iter()
        .map(|e| e.map(|e| StampedPose::new(e.stamp, e.pose)));
    write_tum(&dir.join("trajectory.tum"), trajectory)?;
    write_kitti(dir, r)?;
    if !r.odometry.is_empty() {
        write_tum(&dir.join("odometry.tum"), r.odometry.iter())?;
    }
    if let Some(t) = &r.truth {
        write_tum(&dir.join("truth.tum"), t.poses.iter().copied().map(Ok))?;
    }
    write_json(&dir.join("map.json"), &map_json(&r.map))?;
    // The map folder a localization run loads (map.json again, the same bytes).
    crate::localize_out::save_map_folder(dir, r)?;
    if let Some(c) = &r.config {
        let mut header = vec![
            format!("Configuration of the fsgslam run on {}.", r.input),
            "Give it back with --config to repeat the run.".to_owned(),
        ];
        header.extend(r.config_notes.iter().cloned());
        let text = crate::config::to_toml(c, &header)?;
        let p = dir.join("config.toml");
        std::fs::write(&p, text + "\n").with_context(|| p.display().to_string())?;
    }
    let occupancy = crate::occupancy_out::occupancy(r);
    let mut s = summary(r)?;
    if let Some(mut v) = r.view.borrow_mut().take() {
        v.map(r.scans.last_stamp().unwrap_or(0.0), &occupancy);
        let report = v.finish();
        s["live_view"] = json!({
            "port": report.port, "published": report.published, "dropped": report.dropped,
        });
    }
    write_json(&dir.join("summary.json"), &s)?;
    write_steps(dir, r)?;
    crate::occupancy_out::write_map(dir, "map", &occupancy)?;
    crate::results_mcap::write_results_mcap(&dir.join("results.mcap"), r, &occupancy)?;
    let pic = picture(r, title, Some(&occupancy))?;
    let p = dir.join("map.svg");
    std::fs::write(&p, pic.to_svg()).with_context(|| p.display().to_string())?;
    pic.save_png(&dir.join("map.png"))?;
    Ok(s)
}
