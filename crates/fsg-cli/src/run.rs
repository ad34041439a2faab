//! Running the pipeline over a source of scans (the simulator or a log) and collecting what the
//! outputs need. The pipeline does the work; this only drives it and keeps the results.

use fsg_core::global::graph::EdgeKind;
use fsg_core::global::hierarchy::CloseReport;
use fsg_core::pipeline::EkfStep;
use fsg_core::{Pipeline, PipelineConfig, Pose2, ScanEstimate, Segment};
use fsg_io::record::StampedPose;
use fsg_io::replay::FedStamps;
use fsg_sim::{BeamLabel, Frame, Simulator};

use std::collections::VecDeque;

use std::net::SocketAddr;

use crate::scan_log::ScanLog;
use crate::spill::{ByIndex, Spill};
use crate::view::LiveView;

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

/// Everything a run produced. The per-scan records are on disk ([`crate::spill`],
/// [`ScanLog`]), so that the memory of a run does not grow with its length.
#[derive(Debug)]
pub struct RunResult {
    /// Name of the input (scenario or file).
    pub input: String,
    /// One estimate per processed scan, in the order they became final (a feature scan's after
    /// the scans that follow it), on their final poses once the run is finished.
    pub estimates: Spill<ScanEstimate>,
    /// The same estimates by scan index, once the run is finished.
    pub by_index: ByIndex,
    /// The EKF steps: their sums for the summary, their records for `ekf_steps.json`.
    pub steps: StepLog,
    /// Scans the pipeline refused (count).
    pub skipped: u64,
    /// The first scan the pipeline refused, with the reason.
    pub first_skipped: Option<(u64, String)>,
    /// The error of the global level's last result, taken at the end of the run (the results
    /// taken before it stand).
    pub global_error: Option<String>,
    /// Wheel odometry of every scan that had it, in W (its first pose at the origin).
    pub odometry: Spill<StampedPose>,
    /// The final map in W, with the 2×2 covariance of each segment.
    pub map: Vec<Segment>,
    /// Ground truth (simulator only).
    pub truth: Option<Truth>,
    /// Every processed scan, for the results MCAP and the occupancy grid (on disk).
    pub scans: ScanLog,
    /// Sensor mount x_RS (m, m, rad).
    pub mount: Pose2,
    /// The support grid now and then ([`GRID_PERIOD_S`]), for `/fsg` of the results MCAP.
    pub grids: Spill<GridSnapshot>,
    /// The configuration the run was given (before the per-input adaptations the notes
    /// name), written to `config.toml`; `--config config.toml` repeats the run.
    pub config: Option<PipelineConfig>,
    /// How the run adapted the given configuration to its input (comments of `config.toml`).
    pub config_notes: Vec<String>,
    /// The global level at the end, with local maps on.
    pub local_maps: Option<LocalMapsSummary>,
    /// The live view (`--foxglove`), still serving until the results folder is written.
    pub view: std::cell::RefCell<Option<LiveView>>,
}

impl RunResult {
    /// Nothing yet, for the input named `input` seen through the mount `mount`.
    pub fn new(input: &str, mount: Pose2) -> Self {
        RunResult {
            input: input.to_string(),
            estimates: Spill::new("the estimates"),
            by_index: ByIndex::new(),
            steps: StepLog::default(),
            skipped: 0,
            first_skipped: None,
            global_error: None,
            odometry: Spill::new("the wheel odometry"),
            map: Vec::new(),
            truth: None,
            scans: ScanLog::default(),
            mount,
            grids: Spill::new("the grid snapshots"),
            config: None,
            config_notes: Vec::new(),
            local_maps: None,
            view: std::cell::RefCell::new(None),
        }
    }

    /// The last estimate in the order they became final: the end of the trajectory.
    pub fn last_estimate(&self) -> Option<&ScanEstimate> {
        self.steps.last_estimate.as_ref()
    }
}

/// EKF steps waiting for their scan's estimate (whose covariance `ekf_steps.json` gives) or for
/// the global level's report on the map they closed, beyond which the oldest is written
/// without: a feature scan's estimate is final a few scans after its step, a report
/// `result_delay_s` after it or at the next closing.
const PENDING_STEPS: usize = 256;

/// Feature estimates kept for the EKF steps that come after them.
const RECENT_FEATURES: usize = 8;

/// The EKF steps of a run: the sums the summary needs, and each step's JSON record
/// (`ekf_steps.json`) and time (`timing.json`) on disk, in step order.
#[derive(Debug)]
pub struct StepLog {
    /// Steps (count).
    pub count: u64,
    /// Sums over the steps, in step order: observations, matched, matching ratio, NIS per
    /// degree of freedom (0 without one).
    pub sums: [f64; 4],
    /// Sums of the WLSM and fallback increments (count).
    pub increments: [u64; 2],
    /// Loop candidates tried at map closings (count).
    pub candidates: usize,
    /// The JSON of every step, pretty-printed, in step order.
    pub json: Spill<String>,
    /// `estimation_time_s` of every step (s), in step order.
    pub times: Spill<f64>,
    /// Steps whose scan's estimate is not final yet, or whose closed map's report from the
    /// global level has not come yet: the step, its pose σ, the report.
    pending: VecDeque<(EkfStep, Option<[f64; 3]>, Option<CloseReport>)>,
    /// Reports of the global level received (count).
    pub reports: usize,
    /// The pose σ (m, m, rad) of the newest feature estimates, by scan index.
    recent: VecDeque<(u64, [f64; 3])>,
    last_estimate: Option<ScanEstimate>,
}

impl Default for StepLog {
    fn default() -> Self {
        // The sum of nothing as `Iterator::sum` gives it, so the means are those of a sum.
        let zero: f64 = std::iter::empty::<f64>().sum();
        StepLog {
            count: 0,
            sums: [zero; 4],
            increments: [0; 2],
            candidates: 0,
            json: Spill::new("the EKF steps"),
            times: Spill::new("the EKF step times"),
            pending: VecDeque::new(),
            reports: 0,
            recent: VecDeque::new(),
            last_estimate: None,
        }
    }
}

fn sigma(e: &ScanEstimate) -> [f64; 3] {
    let c = e.covariance;
    [c[(0, 0)].sqrt(), c[(1, 1)].sqrt(), c[(2, 2)].sqrt()]
}

impl StepLog {
    fn push(&mut self, e: EkfStep) {
        self.count += 1;
        let u = &e.update;
        let nis = if u.nis_dof > 0 {
            u.nis / u.nis_dof as f64
        } else {
            0.0
        };
        for (s, v) in self.sums.iter_mut().zip([
            u.observations as f64,
            u.matched as f64,
            u.matching_ratio,
            nis,
        ]) {
            *s += v;
        }
        self.increments[0] += u64::from(e.wlsm_increments);
        self.increments[1] += u64::from(e.fallback_increments);
        self.times.push(&e.estimation_time_s);
        let known = self.recent.iter().find(|r| r.0 == e.index).map(|r| r.1);
        self.pending.push_back((e, known, None));
        self.flush(false);
    }

    /// The global level's report on the map that a step closed (it may come several steps
    /// later, [`fsg_core::global::level`]).
    fn report(&mut self, r: CloseReport) {
        self.reports += 1;
        self.candidates += r.candidates;
        for p in self.pending.iter_mut().filter(|p| p.0.index == r.scan) {
            p.2.get_or_insert(r);
        }
        self.flush(false);
    }

    fn estimate(&mut self, e: &ScanEstimate) {
        self.last_estimate = Some(*e);
        if !e.feature {
            return;
        }
        let s = sigma(e);
        for p in self.pending.iter_mut().filter(|p| p.0.index == e.index) {
            p.1.get_or_insert(s);
        }
        self.recent.push_back((e.index, s));
        if self.recent.len() > RECENT_FEATURES {
            self.recent.pop_front();
        }
        self.flush(false);
    }

    /// Writes the steps whose σ (and report, for a step that closed a map) is known, in order
    /// (all of them at the end).
    fn flush(&mut self, all: bool) {
        while let Some((e, s, r)) = self.pending.front() {
            let known = s.is_some() && (r.is_some() || !e.closed_map);
            if !known && !all && self.pending.len() <= PENDING_STEPS {
                break;
            }
            let text = crate::output::ekf_step_json(e, *s, r.as_ref());
            self.json.push(&text);
            self.pending.pop_front();
        }
    }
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
    /// The stamp of every scan as given, from the oldest without a final estimate: the
    /// pipeline is fed a non-decreasing time (some logs, the Intel one among them, have stamps
    /// that go back), the outputs carry the scan's own.
    stamps: VecDeque<(f64, bool)>,
    /// Scan index of the front of `stamps`.
    stamps_from: u64,
    /// The estimates as they became final, on their poses then.
    raw: Spill<ScanEstimate>,
    /// The given stamp of the last scan (s; 0 before the first).
    last_stamp: f64,
    /// Scan index and stamp of the last grid snapshot.
    last_grid: Option<(u64, f64)>,
    fed: FedStamps,
    /// The live view (`--foxglove`).
    view: Option<LiveView>,
}

impl Runner {
    /// A runner for a configuration.
    pub fn new(config: PipelineConfig, input: &str) -> anyhow::Result<Self> {
        Ok(Runner {
            pipeline: Pipeline::new(config.clone())?,
            result: RunResult::new(input, config.mount),
            odometry_origin: None,
            scans: 0,
            stamps: VecDeque::new(),
            stamps_from: 0,
            raw: Spill::new("the estimates"),
            last_stamp: 0.0,
            last_grid: None,
            fed: FedStamps::new(),
            view: None,
        })
    }

    /// Serves the live view on `addr` (`--foxglove`), the scans paced at `rate` times the
    /// log's speed (`--rate`; `None`: as fast as they come).
    pub fn live_view(
        mut self,
        addr: Option<SocketAddr>,
        rate: Option<f64>,
    ) -> anyhow::Result<Self> {
        if let Some(addr) = addr {
            self.view = Some(LiveView::start(addr, rate, self.result.mount)?);
        }
        Ok(self)
    }

    fn note_odometry(&mut self, stamp: f64, odometry: Option<Pose2>) -> Option<Pose2> {
        let o = odometry?;
        let origin = *self.odometry_origin.get_or_insert(o);
        let rel = origin.between(&o);
        self.result.odometry.push(&StampedPose::new(stamp, rel));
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
        let trace = ScanTrace {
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
                self.result.last_estimate(),
            ),
        };
        if let Some(v) = &mut self.view {
            v.scan(&trace);
        }
        self.result.scans.push(trace);
        if let Some(step) = ekf {
            let mut kept: Vec<u32> = (0..self.pipeline.last_segments().len())
                .flat_map(|s| self.pipeline.extractor().segment_beams(s).iter().copied())
                .collect();
            kept.sort_unstable();
            kept.dedup();
            if let Some(t) = self.result.scans.recent_mut(step.index) {
                if let Some(v) = &mut self.view {
                    v.kept(t, &kept);
                }
                t.kept = Some(kept);
            }
        }
    }

    /// The given stamp of scan `index` (the estimate of which has become final).
    fn stamp_of(&mut self, index: u64) -> f64 {
        let k = index
            .checked_sub(self.stamps_from)
            .and_then(|k| usize::try_from(k).ok());
        let Some(slot) = k.and_then(|k| self.stamps.get_mut(k)) else {
            // Not a scan of this run's (the pipeline counts the scans it was given).
            return f64::NAN;
        };
        slot.1 = true;
        let stamp = slot.0;
        self.release_stamps();
        stamp
    }

    /// Forgets the stamps of the oldest scans that are done with.
    fn release_stamps(&mut self) {
        while self.stamps.front().is_some_and(|s| s.1) {
            self.stamps.pop_front();
            self.stamps_from += 1;
        }
    }

    fn keep_estimate(&mut self, e: ScanEstimate) {
        if let Some(v) = &mut self.view {
            let odometry = self
                .result
                .scans
                .recent_mut(e.index)
                .and_then(|t| t.odometry);
            v.estimate(&e, odometry);
        }
        self.raw.push(&e);
        self.result.steps.estimate(&e);
    }

    fn collect(
        &mut self,
        out: Result<fsg_core::StepOutput, fsg_core::PipelineError>,
    ) -> Option<EkfStep> {
        self.scans += 1;
        match out {
            Ok(o) => {
                for e in o.finished() {
                    let stamp = self.stamp_of(e.index);
                    self.keep_estimate(ScanEstimate { stamp, ..*e });
                }
                if let Some(e) = o.ekf {
                    self.result.steps.push(e);
                    if let Some(v) = &mut self.view {
                        v.step(e.stamp, self.pipeline.world_map());
                    }
                    self.snapshot(false);
                }
                if let Some(r) = o.closed_map {
                    self.result.steps.report(r);
                }
                o.ekf
            }
            Err(e) => {
                // A refused scan gets no estimate: its stamp is done with.
                if let Some(s) = self.stamps.back_mut() {
                    s.1 = true;
                }
                self.release_stamps();
                self.result.skipped += 1;
                if self.result.first_skipped.is_none() {
                    self.result.first_skipped =
                        Some((self.scans - 1, crate::errors::with_causes(&e)));
                }
                None
            }
        }
    }

    /// Keeps the grid when [`GRID_PERIOD_S`] has passed since the last snapshot (or `always`).
    fn snapshot(&mut self, always: bool) {
        let scan = self.scans.saturating_sub(1);
        let stamp = self.last_stamp;
        let due = self
            .last_grid
            .is_none_or(|g| stamp - g.1 >= GRID_PERIOD_S || !stamp.is_finite());
        let fresh = self.last_grid.is_none_or(|g| g.0 != scan);
        if (always || due) && fresh {
            if let Some(g) = grid_snapshot(self.pipeline.grid(), scan, stamp) {
                self.last_grid = Some((g.scan, g.stamp));
                if let Some(v) = &mut self.view {
                    v.grid(&g);
                }
                self.result.grids.push(&g);
            }
        }
    }

    /// Keeps `stamp` for the outputs; the time fed to the pipeline is `fed`, made non-decreasing.
    fn feed_stamp(&mut self, stamp: f64, fed: f64) -> f64 {
        self.stamps.push_back((stamp, false));
        self.last_stamp = stamp;
        self.fed.feed(fed)
    }

    /// One scan of LMS 200 words.
    pub fn words(&mut self, words: &[u16], stamp: f64, odometry: Option<Pose2>) -> Option<EkfStep> {
        if let Some(v) = &mut self.view {
            v.pace(stamp);
        }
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
        if let Some(v) = &mut self.view {
            v.pace(stamp);
        }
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

    /// Closes the run: the pending feature scan, the final map, and every estimate on its
    /// final pose (with local maps, its map's final base).
    pub fn finish(mut self) -> RunResult {
        let last = self.pipeline.finish().unwrap_or_else(|e| {
            let why = crate::errors::with_causes(&e);
            eprintln!("warning: the global level's last result: {why}");
            self.result.global_error = Some(why);
            // The feature scan still pending.
            self.pipeline.finish().ok().flatten()
        });
        if let Some(e) = last {
            let stamp = self.stamp_of(e.index);
            self.keep_estimate(ScanEstimate { stamp, ..e });
        }
        // The global level's last result, taken by `finish`.
        if let Some(g) = self.pipeline.global_level() {
            for &r in &g.reports()[self.result.steps.reports.min(g.reports().len())..] {
                self.result.steps.report(r);
            }
        }
        self.result.steps.flush(true);
        self.snapshot(true);
        self.result.map = self.pipeline.world_map().collect();
        if let Some(h) = self.pipeline.hierarchy() {
            self.result.local_maps = Some(LocalMapsSummary {
                maps: h.maps(),
                loop_edges: h.edge_count(EdgeKind::Loop, true),
                loop_edges_rejected: h.edge_count(EdgeKind::Loop, false),
            });
        }
        let mut last = None;
        for e in self.raw.iter() {
            let mut e = match e {
                Ok(e) => e,
                Err(err) => {
                    eprintln!(
                        "warning: the trajectory stops at an estimate that could not be read \
                         back: {err}"
                    );
                    break;
                }
            };
            if self.pipeline.global_level().is_some() {
                e.pose = self.pipeline.smoothed_pose(&e);
            }
            self.result.estimates.push(&e);
            self.result.by_index.put(&e);
            last = Some(e);
        }
        self.result.steps.last_estimate = last;
        self.result.view = std::cell::RefCell::new(self.view.take());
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
