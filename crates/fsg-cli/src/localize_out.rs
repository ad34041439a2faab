//! `--localize MAP_DIR` (`replay`, `demo`): the pose of every scan on a saved map
//! (`fsg_core::localize`), and its results folder: `trajectory.tum` (the localized scans),
//! `localization.csv` (every scan's status: lost, tracking, relocalized), `summary.json`.

use anyhow::Context;
use std::io::Write;
use std::path::{Path, PathBuf};

use fsg_core::localize::{LocalizeEstimate, LocalizeStatus, Localizer, LocalizerConfig};
use fsg_core::{PipelineConfig, Pose2};
use fsg_io::record::StampedPose;
use serde_json::{json, Value};

/// A localization run: the localizer and the estimate of every scan (about 100 bytes a scan
/// in memory).
pub struct Localization {
    /// The localizer.
    pub loc: Localizer,
    /// Every scan's output stamp (the log's own) and estimate.
    rows: Vec<(f64, LocalizeEstimate)>,
    skipped: usize,
    map_dir: PathBuf,
    map_points: usize,
    input: String,
    t0: std::time::Instant,
}

/// The localizer on the map folder `map_dir` with the scanner set-up of `config`.
pub fn open(map_dir: &Path, config: &PipelineConfig, input: &str) -> anyhow::Result<Localization> {
    let map = fsg_io::mapfolder::load_map_folder(map_dir)
        .with_context(|| format!("--localize {}", map_dir.display()))?;
    let loc = Localizer::new(LocalizerConfig::default(), config, &map.cloud)
        .map_err(|e| anyhow::anyhow!("--localize {}: {e}", map_dir.display()))?;
    Ok(Localization {
        loc,
        rows: Vec::new(),
        skipped: 0,
        map_dir: map_dir.to_path_buf(),
        map_points: map.cloud.len(),
        input: input.to_string(),
        t0: std::time::Instant::now(),
    })
}

impl Localization {
    /// One scan of ranges; `stamp` the log's, `fed_stamp` the non-decreasing one the
    /// estimator sees. A scan the localizer refuses is counted and skipped.
    pub fn ranges(
        &mut self,
        ranges: &[f32],
        angle_min: f64,
        angle_increment: f64,
        stamp: f64,
        fed_stamp: f64,
        odometry: Option<Pose2>,
    ) {
        match self
            .loc
            .step_ranges(ranges, angle_min, angle_increment, fed_stamp, odometry)
        {
            Ok(e) => self.rows.push((stamp, e)),
            Err(_) => self.skipped += 1,
        }
    }

    /// One scan of LMS 200 words.
    pub fn words(&mut self, words: &[u16], stamp: f64, odometry: Option<Pose2>) {
        match self.loc.step_words(words, stamp, odometry) {
            Ok(e) => self.rows.push((stamp, e)),
            Err(_) => self.skipped += 1,
        }
    }

    /// Scans localized so far.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// The localized scans as stamped poses.
    pub fn trajectory(&self) -> Vec<StampedPose> {
        self.rows
            .iter()
            .filter_map(|(t, e)| e.pose.map(|p| StampedPose::new(*t, p)))
            .collect()
    }

    /// Writes the results folder `out` (created by the caller's check); `truth` (simulator)
    /// and `relations` (a `.relations` file) add their metrics to the summary, which is
    /// returned.
    pub fn write(
        &self,
        out: &Path,
        truth: Option<&[StampedPose]>,
        relations: Option<&Path>,
    ) -> anyhow::Result<Value> {
        std::fs::create_dir_all(out).with_context(|| out.display().to_string())?;
        let traj = self.trajectory();
        let p = out.join("trajectory.tum");
        let f = std::io::BufWriter::new(
            std::fs::File::create(&p).with_context(|| p.display().to_string())?,
        );
        fsg_io::tum::write_tum(f, &traj).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        if let Some(t) = truth {
            let p = out.join("truth.tum");
            let f = std::io::BufWriter::new(
                std::fs::File::create(&p).with_context(|| p.display().to_string())?,
            );
            fsg_io::tum::write_tum(f, t).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        }
        self.write_csv(&out.join("localization.csv"))?;
        let s = self.summary(&traj, truth, relations)?;
        let p = out.join("summary.json");
        std::fs::write(&p, serde_json::to_string_pretty(&s)? + "\n")
            .with_context(|| p.display().to_string())?;
        Ok(s)
    }

    fn write_csv(&self, path: &Path) -> anyhow::Result<()> {
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| path.display().to_string())?,
        );
        writeln!(w, "stamp,status,x,y,phi,score,matched")?;
        for (t, e) in &self.rows {
            let pose = e
                .pose
                .map_or(",,".to_string(), |p| format!("{},{},{}", p.x, p.y, p.phi));
            writeln!(
                w,
                "{t},{},{pose},{},{}",
                e.status.name(),
                e.score,
                u8::from(e.matched)
            )?;
        }
        w.flush().with_context(|| path.display().to_string())
    }

    fn summary(
        &self,
        traj: &[StampedPose],
        truth: Option<&[StampedPose]>,
        relations: Option<&Path>,
    ) -> anyhow::Result<Value> {
        let c = self.loc.counts();
        let t_first = self.rows.first().map_or(0.0, |r| r.0);
        let first_reloc = self
            .rows
            .iter()
            .find(|r| r.1.status == LocalizeStatus::Relocalized)
            .map(|r| r.0 - t_first);
        // The changes of state: lost after tracking, relocalized (at most 1000 listed).
        let mut events = Vec::new();
        let mut prev = LocalizeStatus::Lost;
        for (t, e) in &self.rows {
            let change = match (prev, e.status) {
                (LocalizeStatus::Lost, LocalizeStatus::Lost) => false,
                (_, LocalizeStatus::Lost) | (_, LocalizeStatus::Relocalized) => true,
                _ => false,
            };
            if change && events.len() < 1000 {
                events.push(json!({"stamp": t, "status": e.status.name()}));
            }
            prev = e.status;
        }
        let wall = self.t0.elapsed().as_secs_f64();
        let mut s = json!({
            "input": self.input,
            "localize": {
                "map": self.map_dir.display().to_string(),
                "map_points": self.map_points,
                "scans": self.rows.len(),
                "skipped_scans": self.skipped,
                "localized_scans": traj.len(),
                "matched_scans": c.matched,
                "lost_scans": c.lost_scans,
                "losses": c.losses,
                "relocalizations": c.relocalizations,
                "global_searches": c.searches,
                "first_relocalized_s": first_reloc,
                "events": events,
                "final_pose": traj.last().map(|p| json!([p.pose.x, p.pose.y, p.pose.phi])),
            },
            "wall_s": wall,
            "wall_ms_per_scan": 1e3 * wall / self.rows.len().max(1) as f64,
        });
        if let Some(t) = truth {
            s["truth"] = json!({"trajectory_error": crate::output::trajectory_error(traj, t)});
        }
        if let Some(path) = relations {
            use fsg_io::relations::{evaluate, read_relations, RelationsConfig};
            let rel = read_relations(path)?;
            let r = evaluate(&rel, traj, &RelationsConfig::default())?;
            eprintln!("relations, localized: {r}");
            s["relations"] = json!({
                "file": path.display().to_string(),
                "estimate": {
                    "relations": r.errors.len(), "unmatched": r.unmatched.len(),
                    "translation_m": {"mean": r.translation_m.mean, "std": r.translation_m.std},
                    "rotation_deg": {"mean": r.rotation_deg.mean, "std": r.rotation_deg.std},
                },
            });
        }
        Ok(s)
    }
}

/// `demo --localize`: the scenario's run (its seed) localized on a saved map, with its truth.
pub fn demo(
    scenario: &str,
    seed: u64,
    base: PipelineConfig,
    lidar_only: bool,
    map_dir: &Path,
    out: &Path,
) -> anyhow::Result<()> {
    let sc = crate::demo::preset(scenario)?;
    crate::output::prepare_dir(out, "results folder --out")?;
    let config = sc.configure(base);
    let mut sim = fsg_sim::Simulator::try_new(sc, seed)?;
    let mut l = open(map_dir, &config, scenario)?;
    let mut frame = fsg_sim::Frame::default();
    let mut truth = Vec::new();
    let mut origin = None;
    while sim.next_frame(&mut frame) {
        let o: Pose2 = *origin.get_or_insert(frame.true_pose);
        truth.push(StampedPose::new(frame.stamp, o.between(&frame.true_pose)));
        l.words(
            &frame.words,
            frame.stamp,
            (!lidar_only).then_some(frame.odometry),
        );
    }
    let s = l.write(out, Some(&truth), None)?;
    println!("{}", serde_json::to_string_pretty(&s)?);
    println!(
        "results in {}/ (trajectory.tum, localization.csv, summary.json, truth.tum)",
        out.display()
    );
    Ok(())
}

/// The map folder of a mapping run (`fsg_io::mapfolder`): the map cloud of its scans with
/// static beams at their final poses, the manifest and the segment map (`map.json`). Should
/// the run's scans fail to read back, the cloud holds those before the failure and stderr says
/// so.
pub fn save_map_folder(dir: &Path, r: &crate::run::RunResult) -> anyhow::Result<usize> {
    use fsg_core::localize::{MapCloudBuilder, MapCloudConfig};
    let config = MapCloudConfig::default();
    let mut b = MapCloudBuilder::new(config).expect("valid defaults");
    let mut poses = r.by_index.iter().peekable();
    let stop = |e: std::io::Error| {
        eprintln!("warning: the map cloud stops at a scan that could not be read back: {e}");
    };
    'scans: for s in r.scans.iter() {
        let s = match s {
            Ok(s) => s,
            Err(e) => {
                stop(e);
                break;
            }
        };
        let mut pose = None;
        while let Some(p) = poses.next_if(|p| p.as_ref().map_or(true, |p| p.index <= s.index)) {
            match p {
                Ok(p) => pose = (p.index == s.index).then_some(p.pose),
                Err(e) => {
                    stop(e);
                    break 'scans;
                }
            }
        }
        if let (Some(pose), Some(bits)) = (pose, s.static_beams.as_deref()) {
            b.add_scan(
                &pose.compose(&r.mount),
                s.angle_min,
                s.angle_increment,
                &s.ranges,
                bits,
            );
        }
    }
    let cloud = b.cloud();
    let n = cloud.len();
    fsg_io::mapfolder::save_map_folder(
        dir,
        &fsg_io::mapfolder::MapFolder {
            cloud,
            cloud_cell_m: config.cell_m,
            segments: fsg_io::segmap::SegmentMap {
                frame: "map".into(),
                segments: r.map.clone(),
            },
        },
    )?;
    Ok(n)
}
