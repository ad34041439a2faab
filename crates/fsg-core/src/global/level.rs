//! The global level beside the scan thread, as Cartographer runs its constraint search in the
//! background: the scan thread hands a closed local map over and goes on with the next one,
//! while loop search and graph optimisation ([`Hierarchy::close`]) run on a worker thread. Their
//! result, the optimised bases, is taken at a fixed point of the input:
//! [`HierarchyConfig::result_delay_s`] of scan time after the closing, or at the next closing,
//! or at the end, whichever comes first. A replay therefore gives bit-identical output however
//! fast the machine is, and equals the live run it replays; the scan thread waits only when the
//! worker is late at that point.
//!
//! The scan thread reads a mirror of what it needs (the bases, the sequential edges, the closed
//! maps' features, the base covariance); between a closing and its result, the new base sits on
//! the chain of sequential edges, its covariance compounded along it. The final trajectory does
//! not depend on when the result is taken: the local level never reads the global one.
//!
//! Every buffer is sized at construction; handing over and taking back copy into them and
//! allocate nothing, on either thread.

use std::ops::Deref;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

use nalgebra::{Matrix3, Vector2};

use crate::frontend::segment::Segment;
use crate::geometry::{compound_differential, Pose2};
use crate::global::hierarchy::{
    push_spaced, CloseReport, Hierarchy, HierarchyConfig, HierarchyError,
};
use crate::ConfigError;

/// The scan thread's side of the global level: the mirror it reads, and the hierarchy, on a
/// worker or inline.
pub struct GlobalLevel {
    config: HierarchyConfig,
    /// Base of every local map in W, the current one last (m, rad).
    bases: Vec<Pose2>,
    /// Per closed map: the sequential edge's measurement (the robot's estimate at the close, in
    /// the map's base), and whether the optimum leaves it within the loop gate.
    seq_end: Vec<(Pose2, bool)>,
    /// The features of every closed map, in its base frame, one map after the other.
    segments: Vec<Segment>,
    /// Start of each closed map's features in `segments`, and the end of the last.
    segment_starts: Vec<usize>,
    /// The current map's cloud, in its base frame (m).
    cloud: Vec<Vector2<f64>>,
    /// Differential covariance of the current map's base in W (m², m·rad, rad²).
    base_covariance: Matrix3<f64>,
    /// Edges of the global level, as of the last result taken plus the sequential edges since.
    edges: usize,
    full: bool,
    /// A closing handed over whose result is not taken yet: the scan that closed it, and the
    /// scan time its result is due at (s).
    due_at: Option<(u64, f64)>,
    /// The report of every closing whose result was taken, in order.
    reports: Vec<CloseReport>,
    back: Back,
}

enum Back {
    /// On the scan thread: the result is there at once.
    Inline {
        hierarchy: Box<Hierarchy>,
        result: Option<Result<Option<CloseReport>, HierarchyError>>,
    },
    /// On the worker thread; with no thread (the system gave none), the job handed over is
    /// done on the scan thread where its result or the hierarchy is wanted: the same result,
    /// taken at the same point of the input.
    Worker {
        shared: Arc<Shared>,
        thread: Option<JoinHandle<()>>,
    },
}

struct Shared {
    state: Mutex<State>,
    wake: Condvar,
}

/// What the two threads share: the hierarchy, the job handed over and its result.
struct State {
    hierarchy: Hierarchy,
    /// The closed map's end and covariance, until the worker takes them.
    job: Option<(Pose2, Matrix3<f64>)>,
    /// The closed map's cloud (m, base frame).
    cloud: Vec<Vector2<f64>>,
    result: Option<Result<Option<CloseReport>, HierarchyError>>,
    stop: bool,
}

fn lock(shared: &Shared) -> MutexGuard<'_, State> {
    shared.state.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The worker: closes every map handed over, one at a time.
fn work(shared: Arc<Shared>) {
    let mut s = lock(&shared);
    loop {
        s = shared
            .wake
            .wait_while(s, |s| s.job.is_none() && !s.stop)
            .unwrap_or_else(PoisonError::into_inner);
        if s.stop {
            return;
        }
        if do_job(&mut s) {
            shared.wake.notify_all();
        }
    }
}

/// Closes the map handed over, if any, and leaves its result; true when there was one.
fn do_job(state: &mut State) -> bool {
    let Some((end, cov)) = state.job.take() else {
        return false;
    };
    state.hierarchy.extend_cloud(&state.cloud);
    state.cloud.clear();
    let hierarchy = &mut state.hierarchy;
    // A panic must not leave the scan thread waiting for ever.
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| hierarchy.close(&end, &cov)))
        .unwrap_or(Err(HierarchyError::WorkerFailed));
    state.result = Some(r);
    true
}

/// The worker thread of `shared`; None when the system has no thread to give, the jobs then
/// done on the scan thread ([`Back::Worker`]).
fn spawn_worker(shared: &Arc<Shared>) -> Option<JoinHandle<()>> {
    let s = Arc::clone(shared);
    std::thread::Builder::new()
        .name("fsg-global".into())
        .spawn(move || work(s))
        .ok()
}

/// The state once the job handed over is done: by the worker thread (which holds the lock
/// while it works), or here when there is none.
fn settled<'a>(shared: &'a Shared, thread: &Option<JoinHandle<()>>) -> MutexGuard<'a, State> {
    let mut s = lock(shared);
    if thread.is_none() {
        do_job(&mut s);
    }
    shared
        .wake
        .wait_while(s, |s| s.job.is_some())
        .unwrap_or_else(PoisonError::into_inner)
}

/// The hierarchy as the scan thread may read it (after the worker has done what it was given;
/// the worker waits while this is held).
pub struct HierarchyRef<'a>(Guard<'a>);

enum Guard<'a> {
    Inline(&'a Hierarchy),
    Worker(MutexGuard<'a, State>),
}

impl Deref for HierarchyRef<'_> {
    type Target = Hierarchy;
    fn deref(&self) -> &Hierarchy {
        match &self.0 {
            Guard::Inline(h) => h,
            Guard::Worker(s) => &s.hierarchy,
        }
    }
}

impl GlobalLevel {
    /// The global level with map 0 started at W's origin; with
    /// [`HierarchyConfig::background`], its worker thread is started here (when the system
    /// gives none, its work is done on the scan thread, with the same results).
    pub fn new(config: HierarchyConfig) -> Result<Self, ConfigError> {
        let hierarchy = Hierarchy::new(config.clone())?;
        let n = config.graph.max_nodes;
        let back = if config.background {
            let shared = Arc::new(Shared {
                state: Mutex::new(State {
                    hierarchy,
                    job: None,
                    cloud: Vec::with_capacity(config.cloud_points),
                    result: None,
                    stop: false,
                }),
                wake: Condvar::new(),
            });
            let thread = spawn_worker(&shared);
            Back::Worker { shared, thread }
        } else {
            Back::Inline {
                hierarchy: Box::new(hierarchy),
                result: None,
            }
        };
        let mut bases = Vec::with_capacity(n);
        bases.push(Pose2::IDENTITY);
        let mut segment_starts = Vec::with_capacity(n + 1);
        segment_starts.push(0);
        Ok(GlobalLevel {
            bases,
            seq_end: Vec::with_capacity(n),
            segments: Vec::with_capacity(n * config.local_map_features),
            segment_starts,
            cloud: Vec::with_capacity(config.cloud_points),
            base_covariance: Matrix3::zeros(),
            edges: 0,
            full: false,
            due_at: None,
            reports: Vec::with_capacity(n),
            back,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &HierarchyConfig {
        &self.config
    }

    /// Index of the current local map.
    pub fn current(&self) -> usize {
        self.bases.len() - 1
    }

    /// Number of local maps, the current one included.
    pub fn maps(&self) -> usize {
        self.bases.len()
    }

    /// The base of local map `i` in W as the scan thread has it (m, rad).
    pub fn base(&self, i: usize) -> Pose2 {
        self.bases[i]
    }

    /// A pose given in local map `i`'s frame, in W on the scan thread's bases.
    pub fn to_world(&self, i: usize, local: &Pose2) -> Pose2 {
        self.bases[i].compose(local)
    }

    /// Differential covariance of the current map's base in W (m², m·rad, rad²).
    pub fn base_covariance(&self) -> Matrix3<f64> {
        self.base_covariance
    }

    /// The end of closed map `i` as its sequential edge measured it; None for the current map.
    pub fn sequential_end(&self, i: usize) -> Option<Pose2> {
        self.seq_end.get(i).map(|s| s.0)
    }

    /// Whether the optimum leaves closed map `i`'s sequential edge within the loop gate
    /// ([`Hierarchy::sequential_within_gate`]), as of the last result taken.
    pub fn sequential_within_gate(&self, i: usize) -> bool {
        self.seq_end.get(i).is_some_and(|s| s.1)
    }

    /// The features of closed local map `i` in its base frame (empty for the current map).
    pub fn map_segments(&self, i: usize) -> &[Segment] {
        match (self.segment_starts.get(i), self.segment_starts.get(i + 1)) {
            (Some(&a), Some(&b)) => &self.segments[a..b],
            _ => &[],
        }
    }

    /// The current map's cloud, in its base frame (m).
    pub fn current_cloud(&self) -> &[Vector2<f64>] {
        &self.cloud
    }

    /// True when the global level has no room for another map (the current one goes on).
    pub fn is_full(&self) -> bool {
        self.full
    }

    /// Adds the points of one scan to the current map's cloud ([`Hierarchy::add_points`]).
    pub fn add_points(&mut self, pose: &Pose2, points: impl Iterator<Item = Vector2<f64>>) {
        let spacing = self.config.cloud_spacing_m;
        push_spaced(
            &mut self.cloud,
            0,
            self.config.cloud_points,
            spacing,
            pose,
            points,
        );
    }

    /// True when the current map is due to be closed ([`Hierarchy::due`]).
    pub fn due(&self, travel_m: f64, features: usize) -> bool {
        !self.full
            && (travel_m >= self.config.local_map_travel_m
                || features >= self.config.local_map_features)
    }

    /// Takes the result of the closing handed over when it is due at scan time `stamp` (s):
    /// the result of the search and the optimisation, or None when there is nothing to take.
    pub fn poll(&mut self, stamp: f64) -> Result<Option<CloseReport>, HierarchyError> {
        match self.due_at {
            Some((_, t)) if stamp >= t => self.take(),
            _ => Ok(None),
        }
    }

    /// Waits for the closing handed over and takes its result (None when there was none).
    pub fn take(&mut self) -> Result<Option<CloseReport>, HierarchyError> {
        let Some((scan, _)) = self.due_at.take() else {
            return Ok(None);
        };
        let GlobalLevel {
            bases,
            seq_end,
            base_covariance,
            edges,
            back,
            ..
        } = self;
        let mut mirror = |h: &Hierarchy| {
            bases.clear();
            bases.extend_from_slice(h.graph().nodes());
            for (i, s) in seq_end.iter_mut().enumerate() {
                s.1 = h.sequential_within_gate(i);
            }
            *base_covariance = h.base_covariance();
            *edges = h.graph().edges().len();
        };
        let result = match back {
            Back::Inline { hierarchy, result } => {
                mirror(hierarchy);
                result.take()
            }
            Back::Worker { shared, thread } => {
                let mut s = shared
                    .wake
                    .wait_while(settled(shared, thread), |s| s.result.is_none())
                    .unwrap_or_else(PoisonError::into_inner);
                mirror(&s.hierarchy);
                s.result.take()
            }
        };
        let result = result.unwrap_or(Ok(None));
        if let Ok(Some(mut r)) = result {
            r.scan = scan;
            if self.reports.len() < self.reports.capacity() {
                self.reports.push(r);
            }
            return Ok(Some(r));
        }
        result
    }

    /// The report of every closing whose result was taken, in the order of the closings.
    pub fn reports(&self) -> &[CloseReport] {
        &self.reports
    }

    /// Closes the current map, which scan `scan` at time `stamp` (s) ends: `end` is the robot's
    /// estimate in it and `covariance` its differential covariance ([`Hierarchy::close`]),
    /// `features` the map's. The sequential part is done here; the search and the
    /// optimisation are handed over, and their result comes from [`Self::poll`] or
    /// [`Self::take`] (at once on the scan thread or without delay). The result of the previous
    /// closing is taken first. Returns whether the map was closed (not when the global level
    /// is full), and the result taken, if any.
    pub fn close(
        &mut self,
        scan: u64,
        stamp: f64,
        end: &Pose2,
        covariance: &Matrix3<f64>,
        features: impl Iterator<Item = Segment>,
    ) -> (bool, Result<Option<CloseReport>, HierarchyError>) {
        let earlier = self.take();
        if earlier.is_err() {
            return (false, earlier);
        }
        if self.full || !Hierarchy::has_room(&self.config, self.maps(), self.edges) {
            self.full = true;
            return (false, earlier);
        }
        let closed = self.current();
        // Until the result, the new base sits on the chain, its covariance compounded along it.
        let cov = Hierarchy::floored(covariance);
        let (next, next_cov) =
            compound_differential(&self.bases[closed], &self.base_covariance, end, &cov);
        self.bases.push(next);
        self.seq_end.push((*end, true));
        self.base_covariance = next_cov;
        self.edges += 1;
        let room = self.segments.capacity() - self.segments.len();
        self.segments
            .extend(features.take(room.min(self.config.local_map_features)));
        self.segment_starts.push(self.segments.len());
        match &mut self.back {
            Back::Inline { hierarchy, result } => {
                hierarchy.extend_cloud(&self.cloud);
                *result = Some(hierarchy.close(end, covariance));
            }
            Back::Worker { shared, .. } => {
                let mut s = lock(shared);
                s.cloud.clear();
                s.cloud.extend_from_slice(&self.cloud);
                s.job = Some((*end, *covariance));
                shared.wake.notify_all();
            }
        }
        self.cloud.clear();
        self.due_at = Some((scan, stamp + self.config.result_delay_s));
        // On the scan thread, or with no delay, the result is taken at once.
        let now_due = match self.back {
            Back::Inline { .. } => true,
            Back::Worker { .. } => self.config.result_delay_s <= 0.0,
        };
        if now_due {
            return (true, self.take());
        }
        (true, earlier)
    }

    /// The hierarchy, once the worker has done what it was given (the mirror may be behind it
    /// until [`Self::take`]).
    pub fn hierarchy(&self) -> HierarchyRef<'_> {
        match &self.back {
            Back::Inline { hierarchy, .. } => HierarchyRef(Guard::Inline(hierarchy)),
            Back::Worker { shared, thread } => HierarchyRef(Guard::Worker(settled(shared, thread))),
        }
    }
}

impl Drop for GlobalLevel {
    fn drop(&mut self) {
        if let Back::Worker { shared, thread } = &mut self.back {
            lock(shared).stop = true;
            shared.wake.notify_all();
            if let Some(t) = thread.take() {
                let _ = t.join();
            }
        }
    }
}

impl Clone for GlobalLevel {
    /// A copy with its own worker: the hierarchy as the worker has it after what it was given,
    /// the result still to take included.
    fn clone(&self) -> Self {
        let (hierarchy, result) = match &self.back {
            Back::Inline { hierarchy, result } => ((**hierarchy).clone(), result.clone()),
            Back::Worker { shared, thread } => {
                let s = settled(shared, thread);
                (s.hierarchy.clone(), s.result.clone())
            }
        };
        let back = match &self.back {
            Back::Inline { .. } => Back::Inline {
                hierarchy: Box::new(hierarchy),
                result,
            },
            Back::Worker { .. } => {
                let shared = Arc::new(Shared {
                    state: Mutex::new(State {
                        hierarchy,
                        job: None,
                        cloud: Vec::with_capacity(self.config.cloud_points),
                        result,
                        stop: false,
                    }),
                    wake: Condvar::new(),
                });
                let thread = spawn_worker(&shared);
                Back::Worker { shared, thread }
            }
        };
        GlobalLevel {
            config: self.config.clone(),
            bases: with_capacity_of(&self.bases),
            seq_end: with_capacity_of(&self.seq_end),
            segments: with_capacity_of(&self.segments),
            segment_starts: with_capacity_of(&self.segment_starts),
            cloud: with_capacity_of(&self.cloud),
            base_covariance: self.base_covariance,
            edges: self.edges,
            full: self.full,
            due_at: self.due_at,
            reports: with_capacity_of(&self.reports),
            back,
        }
    }
}

/// A copy with the same capacity (`Vec::clone` keeps only the length), so that the copy does
/// not allocate where the original would not.
fn with_capacity_of<T: Clone>(v: &Vec<T>) -> Vec<T> {
    let mut c = Vec::with_capacity(v.capacity());
    c.extend_from_slice(v);
    c
}

impl std::fmt::Debug for GlobalLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GlobalLevel")
            .field("maps", &self.maps())
            .field("edges", &self.edges)
            .field("full", &self.full)
            .field("due_at", &self.due_at)
            .field("background", &matches!(self.back, Back::Worker { .. }))
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// The walls of a 6 m × 4 m room with W's origin at (1, 1), seen from `pose` (in W).
    fn room_from(pose: &Pose2) -> Vec<Vector2<f64>> {
        let mut walls = Vec::new();
        for i in 0..=120 {
            let t = f64::from(i) * 0.05;
            walls.push(Vector2::new(t, 0.0));
            walls.push(Vector2::new(t, 4.0));
        }
        for i in 0..=80 {
            let t = f64::from(i) * 0.05;
            walls.push(Vector2::new(0.0, t));
            walls.push(Vector2::new(6.0, t));
        }
        let origin = Pose2::new(1.0, 1.0, 0.0);
        walls
            .iter()
            .map(|p| pose.inverse_transform_point(&origin.inverse_transform_point(p)))
            .collect()
    }

    /// Closes local maps of 2 m round the room and back along its first leg (with a heading
    /// drift), taking each result at its due scan time: the bases and the result after each
    /// closing.
    fn round_the_room(level: &mut GlobalLevel) -> Vec<(Vec<Pose2>, String)> {
        let path = [
            (0.0, 0.0),
            (2.0, 0.0),
            (4.0, 0.0),
            (4.0, 2.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (0.0, 0.0),
            (2.0, 0.0),
            (4.0, 0.0),
        ];
        let poses: Vec<Pose2> = path
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| Pose2::new(x, y, 0.01 * k as f64))
            .collect();
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-5));
        let mut out = Vec::new();
        for (k, w) in poses.windows(2).enumerate() {
            level.add_points(&Pose2::IDENTITY, room_from(&w[0]).into_iter());
            let end = w[0].between(&w[1]);
            let stamp = 10.0 * k as f64;
            let (closed, earlier) = level.close(k as u64, stamp, &end, &cov, std::iter::empty());
            assert!(closed && earlier.is_ok(), "map {k}: {earlier:?}");
            let taken = level.poll(stamp + 5.0);
            out.push((
                (0..level.maps()).map(|i| level.base(i)).collect(),
                format!("{taken:?}"),
            ));
        }
        out
    }

    /// The worker's thread stopped and gone, as if the system had given none.
    fn without_thread(level: &mut GlobalLevel) {
        let Back::Worker { shared, thread } = &mut level.back else {
            panic!("a worker");
        };
        lock(shared).stop = true;
        shared.wake.notify_all();
        thread.take().expect("a thread").join().expect("joins");
        lock(shared).stop = false;
    }

    #[test]
    fn without_a_thread_the_worker_gives_the_same_results_on_the_scan_thread() {
        let config = HierarchyConfig {
            enabled: true,
            ..HierarchyConfig::default()
        };
        assert!(config.background);
        let mut threaded = GlobalLevel::new(config.clone()).unwrap();
        let expected = round_the_room(&mut threaded);
        assert!(
            expected.iter().any(|(_, r)| r.contains("Some")),
            "results taken: {expected:?}"
        );
        let mut bare = GlobalLevel::new(config).unwrap();
        without_thread(&mut bare);
        assert_eq!(round_the_room(&mut bare), expected);
        assert_eq!(bare.reports(), threaded.reports());
        // A copy made with a closing handed over gives its result too.
        bare.add_points(&Pose2::IDENTITY, room_from(&Pose2::IDENTITY).into_iter());
        let cov = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-5));
        let end = Pose2::new(2.0, 0.0, 0.0);
        let (closed, _) = bare.close(99, 1000.0, &end, &cov, std::iter::empty());
        assert!(closed);
        let mut copy = bare.clone();
        assert_eq!(format!("{:?}", copy.take()), format!("{:?}", bare.take()));
    }
}
