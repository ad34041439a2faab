//! Running the pipeline over a source of scans (the simulator or a log) and collecting what the
//! outputs need. The pipeline does the work; this only drives it and keeps the results.

use fsg_core::global::graph::EdgeKind;
use fsg_core::global::hierarchy::CloseReport;
use fsg_core::pipeline::EkfStep;
use fsg_core::{Pipeline, PipelineConfig, Pose2, ScanEstimate, Segment};
use fsg_io::record::StampedPose;
use fsg_io::replay::FedStamps;
use fsg_sim::{BeamLabel, Frame, Simulator};

use crate::scan_log::ScanLog;

/// Ground truth of a simulated run, in W (the frame of the initial true pose).
#[derive(Debug, Clone, Default)]
pub struct Truth {
    /// True pose of every scan.
    pub poses: Vec<StampedPose>,
    /// True wall segments (m).
    pub walls: Vec<[[f64; 2]; 2]>,
    /// Observed segments (all feature scans) mostly made of dynamic-object or mixed-pixel
    /// points, and all observed segments.
    pub spurious_observations: usize,
    /// All observed segments.
    pub observations: usize,
}

/// One processed scan as the results MCAP shows it.
#[derive(Debug, Clone, Default)]
pub struct ScanTrace {
    /// Pipeline index of the scan.
    pub index: u64,
    /// The scan's own stamp (s).
    pub stamp: f64,
    /// Bearing of the first beam in the sensor frame (rad).
    pub angle_min: f64,
    /// Bearing step (rad).
    pub angle_increment: f64,
    /// Ranges as the sensor model read them (m, bias-corrected); NaN for invalid beams.
    pub ranges: Vec<f32>,
    /// Wheel odometry of the scan relative to the first (m, m, rad), when it had some.
    pub odometry: Option<Pose2>,
    /// Feature scans: the beams of the extracted segments (the points the FSG kept and the
    /// extraction used), ascending.
    pub kept: Option<Vec<u32>>,
    /// The beams the support grid held as static at the scan (bitset, see
    /// `crate::occupancy_out::static_beams`), for the occupancy grid; `None` when the ranges
    /// above are not the scan's own (feature scans, whose buffer the pipeline keeps).
    pub static_beams: Option<Vec<u64>>,
}

/// The support grid S at one moment, as `nav_msgs/OccupancyGrid` carries it: the window
/// cropped to the cells with evidence.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GridSnapshot {
    /// Pipeline index of the scan after which it was taken.
    pub scan: u64,
    /// That scan's stamp (s).
    pub stamp: f64,
    /// World (map) coordinates of the outer corner of cell (0, 0) (m).
    pub origin: [f64; 2],
    /// Cell size (m).
    pub resolution: f64,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Row-major from cell (0, 0), rows along y: `round(100·μ_S)`, or −1 for cells with no
    /// evidence (μ_E and μ_O both below 0.005, 0 % when rounded).
    pub data: Vec<i8>,
}

/// Log time between two grid snapshots (s): the grid is kept at the first EKF step at least
/// this long after the previous snapshot, and at the end. 5 s bounds the memory of a long log
/// (the Intel log: about 500 snapshots of a few tens of kB) while showing the grid following
/// the robot.
pub const GRID_PERIOD_S: f64 = 5.0;

/// The support grid of `grid` now, cropped to its cells with evidence; `None` before the
/// first update or without evidence.
pub fn grid_snapshot(grid: &fsg_core::FuzzyGrid, scan: u64, stamp: f64) -> Option<GridSnapshot> {
    let v = grid.view();
    let origin = v.origin()?;
    let n = v.cells_per_side();
    let evidence = |c: &fsg_core::CellSets| c.empty >= 0.005 || c.occupied >= 0.005;
    let (mut c0, mut c1, mut r0, mut r1) = (usize::MAX, 0, usize::MAX, 0);
    for row in 0..n {
        for col in 0..n {
            if v.sets(col, row).is_some_and(|c| evidence(&c)) {
                c0 = c0.min(col);
                c1 = c1.max(col);
                r0 = r0.min(row);
                r1 = r1.max(row);
            }
        }
    }
    if c0 > c1 {
        return None;
    }
    let mut data = Vec::with_capacity((c1 - c0 + 1) * (r1 - r0 + 1));
    for row in r0..=r1 {
        for col in c0..=c1 {
            let c = v.sets(col, row).unwrap_or_default();
            data.push(if evidence(&c) {
                (100.0 * c.support).round().clamp(0.0, 100.0) as i8
            } else {
                -1
            });
        }
    }
    let cell = v.cell_size();
    Some(GridSnapshot {
        scan,
        stamp,
        origin: [origin.x + c0 as f64 * cell, origin.y + r0 as f64 * cell],
        resolution: cell,
        width: (c1 - c0 + 1) as u32,
        height: (r1 - r0 + 1) as u32,
        data,
    })
}

/// Everything a run produced.
#[derive(Debug, Clone, Default)]
pub struct RunResult {
    /// Name of the input (scenario or file).
    pub input: String,
    /// One estimate per processed scan, in scan order.
    pub estimates: Vec<ScanEstimate>,
    /// The EKF steps.
    pub ekf_steps: Vec<EkfStep>,
    /// Scans the pipeline refused, with the reason.
    pub skipped: Vec<(u64, String)>,
    /// Wheel odometry of every scan that had it, in W (its first pose at the origin).
    pub odometry: Vec<StampedPose>,
    /// The final map in W, with the 2×2 covariance of each segment.
    pub map: Vec<Segment>,
    /// Ground truth (simulator only).
    pub truth: Option<Truth>,
    /// Every processed scan, for the results MCAP and the occupancy grid (on disk).
    pub scans: ScanLog,
    /// Sensor mount x_RS (m, m, rad).
    pub mount: Pose2,
    /// The support grid now and then ([`GRID_PERIOD_S`]), for `/fsg` of the results MCAP.
    pub grids: Vec<GridSnapshot>,
    /// The configuration the run was given (before the per-input adaptations the notes
    /// name), written to `config.toml`; `--config config.toml` repeats the run.
    pub config: Option<PipelineConfig>,
    /// How the run adapted the given configuration to its input (comments of `config.toml`).
    pub config_notes: Vec<String>,
    /// The global level at the end, with local maps on.
    pub local_maps: Option<LocalMapsSummary>,
    /// The global level's report on each closed local map, in order.
    pub closes: Vec<CloseReport>,
}

/// The global level of a run with local maps.
#[derive(Debug, Clone, Copy, Default)]
pub struct LocalMapsSummary {
    /// Local maps (nodes of the pose graph).
    pub maps: usize,
    /// Loop edges in use.
    pub loop_edges: usize,
    /// Loop edges switched off as false closures.
    pub loop_edges_rejected: usize,
}

/// Drives a pipeline, keeping results.
pub struct Runner {
    /// The pipeline.
    pub pipeline: Pipeline,
    /// What has been collected.
    pub result: RunResult,
    odometry_origin: Option<Pose2>,
    scans: u64,
    /// The stamp of every scan as given: the pipeline is fed a non-decreasing time (some logs,
    /// the Intel one among them, have stamps that go back), the outputs carry the scan's own.
    stamps: Vec<f64>,
    fed: FedStamps,
}

impl Runner {
    /// A runner for a configuration.
    pub fn new(config: PipelineConfig, input: &str) -> anyhow::Result<Self> {
        Ok(Runner {
            pipeline: Pipeline::new(config.clone())?,
            result: RunResult {
                input: input.to_string(),
                mount: config.mount,
                ..RunResult::default()
            },
            odometry_origin: None,
            scans: 0,
            stamps: Vec::new(),
            fed: FedStamps::new(),
        })
    }

    fn note_odometry(&mut self, stamp: f64, odometry: Option<Pose2>) -> Option<Pose2> {
        let o = odometry?;
        let origin = *self.odometry_origin.get_or_insert(o);
        let rel = origin.between(&o);
        self.result.odometry.push(StampedPose::new(stamp, rel));
        Some(rel)
    }

    /// Keeps the scan just processed (and the kept beams of a finished feature scan).
    fn trace(
        &mut self,
        stamp: f64,
        angle_min: f64,
        angle_increment: f64,
        odometry: Option<Pose2>,
        ekf: Option<&EkfStep>,
    ) {
        let ranges = self.pipeline.last_scan().ranges_f32().collect();
        self.result.scans.push(ScanTrace {
            index: self.scans - 1,
            stamp,
            angle_min,
            angle_increment,
            ranges,
            odometry,
            kept: None,
            static_beams: crate::occupancy_out::static_beams(
                &self.pipeline,
                self.scans - 1,
                self.result.estimates.last(),
            ),
        });
        if let Some(step) = ekf {
            let mut kept: Vec<u32> = (0..self.pipeline.last_segments().len())
                .flat_map(|s| self.pipeline.extractor().segment_beams(s).iter().copied())
                .collect();
            kept.sort_unstable();
            kept.dedup();
            if let Some(t) = self.result.scans.recent_mut(step.index) {
                t.kept = Some(kept);
            }
        }
    }

    fn collect(
        &mut self,
        out: Result<fsg_core::StepOutput, fsg_core::PipelineError>,
    ) -> Option<EkfStep> {
        self.scans += 1;
        match out {
            Ok(o) => {
                let stamps = &self.stamps;
                self.result
                    .estimates
                    .extend(o.finished().map(|e| ScanEstimate {
                        stamp: stamps[e.index as usize],
                        ..*e
                    }));
                if let Some(e) = o.ekf {
                    self.result.ekf_steps.push(e);
                    self.snapshot(false);
                }
                o.ekf
            }
            Err(e) => {
                self.result
                    .skipped
                    .push((self.scans - 1, crate::errors::with_causes(&e)));
                None
            }
        }
    }

    /// Keeps the grid when [`GRID_PERIOD_S`] has passed since the last snapshot (or `always`).
    fn snapshot(&mut self, always: bool) {
        let scan = self.scans.saturating_sub(1);
        let stamp = self.stamps.last().copied().unwrap_or(0.0);
        let due = self
            .result
            .grids
            .last()
            .is_none_or(|g| stamp - g.stamp >= GRID_PERIOD_S || !stamp.is_finite());
        let fresh = self.result.grids.last().is_none_or(|g| g.scan != scan);
        if (always || due) && fresh {
            if let Some(g) = grid_snapshot(self.pipeline.grid(), scan, stamp) {
                self.result.grids.push(g);
            }
        }
    }

    /// Keeps `stamp` for the outputs; the time fed to the pipeline is `fed`, made non-decreasing.
    fn feed_stamp(&mut self, stamp: f64, fed: f64) -> f64 {
        self.stamps.push(stamp);
        self.fed.feed(fed)
    }

    /// One scan of LMS 200 words.
    pub fn words(&mut self, words: &[u16], stamp: f64, odometry: Option<Pose2>) -> Option<EkfStep> {
        let rel = self.note_odometry(stamp, odometry);
        let fed = self.feed_stamp(stamp, stamp);
        let out = self.pipeline.step_words(words, fed, odometry);
        let ok = out.is_ok();
        let step = self.collect(out);
        if ok {
            let v = self.pipeline.config().sensor.variant;
            self.trace(
                stamp,
                v.angle_min_rad(),
                v.resolution.step_rad(),
                rel,
                step.as_ref(),
            );
        }
        step
    }

    /// One scan of ranges in metres, with the pipeline fed the time `fed` (s): the scan's own
    /// `stamp`, which the outputs keep, or a perturbed one (a replay with jittered stamps is
    /// scored on the logged ones).
    pub fn ranges(
        &mut self,
        ranges: &[f32],
        angle_min: f64,
        angle_increment: f64,
        stamp: f64,
        fed: f64,
        odometry: Option<Pose2>,
    ) -> Option<EkfStep> {
        let rel = self.note_odometry(stamp, odometry);
        let fed = self.feed_stamp(stamp, fed);
        let out = self
            .pipeline
            .step_ranges(ranges, angle_min, angle_increment, fed, odometry);
        let ok = out.is_ok();
        let step = self.collect(out);
        if ok {
            self.trace(stamp, angle_min, angle_increment, rel, step.as_ref());
        }
        step
    }

    /// Closes the run: the pending feature scan, and the final map.
    pub fn finish(mut self) -> RunResult {
        if let Some(e) = self.pipeline.finish() {
            let stamp = self.stamps[e.index as usize];
            self.result.estimates.push(ScanEstimate { stamp, ..e });
        }
        self.snapshot(true);
        self.result.map = self.pipeline.world_map().collect();
        if let Some(g) = self.pipeline.global_level() {
            self.result.closes = g.reports().to_vec();
        }
        // Local maps: every estimate on its map's final base.
        if let Some(h) = self.pipeline.hierarchy() {
            self.result.local_maps = Some(LocalMapsSummary {
                maps: h.maps(),
                loop_edges: h.edge_count(EdgeKind::Loop, true),
                loop_edges_rejected: h.edge_count(EdgeKind::Loop, false),
            });
            for e in &mut self.result.estimates {
                e.pose = self.pipeline.smoothed_pose(e);
            }
        }
        self.result
    }
}

/// Runs a whole simulated scenario through a pipeline built from `config` (its sensor and mount
/// are taken from the scenario, and the nominal odometry model from the scenario unless
/// `keep_odometry_model`).
pub fn run_simulation(
    mut sim: Simulator,
    config: PipelineConfig,
    use_odometry: bool,
) -> anyhow::Result<RunResult> {
    let scenario = sim.scenario().clone();
    let config = scenario.configure(config);
    let mut runner = Runner::new(config, &scenario.name)?;
    let mut frame = Frame::with_capacity(scenario.sensor.variant.beam_count());
    let mut truth = Truth::default();
    let mut origin: Option<Pose2> = None;
    // Labels of the last feature scan: its EKF step arrives one scan later.
    let mut labels_of: Vec<(u64, Vec<BeamLabel>)> = Vec::new();
    while sim.next_frame(&mut frame) {
        let o = *origin.get_or_insert(frame.true_pose);
        truth
            .poses
            .push(StampedPose::new(frame.stamp, o.between(&frame.true_pose)));
        labels_of.push((u64::from(frame.index), frame.labels.clone()));
        if labels_of.len() > 3 {
            labels_of.remove(0);
        }
        let odo = use_odometry.then_some(frame.odometry);
        if let Some(step) = runner.words(&frame.words, frame.stamp, odo) {
            if let Some((_, labels)) = labels_of.iter().find(|(i, _)| *i == step.index) {
                let segs = runner.pipeline.last_segments().len();
                for s in 0..segs {
                    let beams = runner.pipeline.extractor().segment_beams(s);
                    let bad = beams
                        .iter()
                        .filter(|&&b| {
                            matches!(
                                labels[b as usize],
                                BeamLabel::Dynamic { .. } | BeamLabel::MixedPixel
                            )
                        })
                        .count();
                    truth.observations += 1;
                    if 2 * bad > beams.len() {
                        truth.spurious_observations += 1;
                    }
                }
            }
        }
    }
    let o = origin.unwrap_or(Pose2::IDENTITY).inverse();
    truth.walls = scenario
        .world
        .walls
        .iter()
        .map(|w| {
            let a = o.transform_point(&w.a);
            let b = o.transform_point(&w.b);
            [[a.x, a.y], [b.x, b.y]]
        })
        .collect();
    let mut result = runner.finish();
    result.truth = Some(truth);
    Ok(result)
}
