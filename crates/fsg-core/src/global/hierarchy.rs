//! Hierarchical SLAM: bounded local maps of the paper's EKF under a global level of relative
//! transforms (Estrada, Neira and Tardós, "Hierarchical SLAM: real-time accurate mapping of large
//! environments", IEEE T-RO 21(4), 2005).
//!
//! The EKF of [`crate::ekf`] builds a *local map* whose frame is its base `B_i`, the robot's pose
//! when the map was started. When the map has covered [`HierarchyConfig::local_map_travel_m`]
//! (or holds [`HierarchyConfig::local_map_features`] features), it is closed: the robot's estimate
//! in it, `x̂_{B_i B_{i+1}}` with its covariance `P_RR`, becomes the *sequential edge* from `B_i`
//! to the next base, and the EKF starts an empty map there. Local maps are statistically
//! independent (each starts with zero uncertainty and shares no measurement with the others), so
//! the edges are independent measurements of a pose graph (`crate::global::graph`) over the bases.
//!
//! Each local map keeps a cloud of its points (the supported points of its feature scans, in
//! `B_i`). A closed map is matched against older maps whose cloud lies near it under the current
//! graph estimate (`crate::matching::correlative`, correlative matching); a match above
//! [`HierarchyConfig::min_score`] becomes a *loop edge* once a second match from a nearby map
//! agrees with it through the graph (pairwise consistency of the cycle they close, χ²₃; the
//! score alone cannot tell a look-alike room from the same room). After new loop edges the
//! graph is optimised,
//! and loop edges that the optimum cannot reconcile with the rest (χ²₃ above
//! [`HierarchyConfig::loop_gate_probability`]) are switched off and the graph optimised again.
//!
//! Why: one EKF map of a large, cluttered building becomes inconsistent (linearisation errors
//! and wrong pairings accumulate; Castellanos et al. 2004, Bailey et al. 2006). Small local maps
//! keep the EKF in its consistent regime, bound its O(n²) cost, and leave the loops to the
//! global level, whose nonlinear optimisation re-linearises the whole trajectory.
//!
//! All buffers are sized in [`Hierarchy::new`]; closing a map and matching allocate nothing.

use nalgebra::{Matrix3, Vector2};

use crate::chi2::chi2_quantile;
use crate::geometry::{spmodel_jacobian, Pose2};
use crate::global::graph::{EdgeKind, GraphError, OptimizeReport, PoseGraph, PoseGraphConfig};
use crate::matching::correlative::{LoopMatcher, LoopMatcherConfig};
use crate::ConfigError;

/// Configuration of the hierarchy: local maps and the global level.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct HierarchyConfig {
    /// Local maps and the global level on (true) or the paper's single EKF map (false).
    /// Default false: the paper's system, whose experiments (small worlds, Figs. 6–8) use one
    /// map. `fsg-cli` turns it on for logs of whole buildings.
    pub enabled: bool,
    /// A local map is closed at the first EKF step after the robot has travelled this far in it
    /// (m). Default 2 m: on the Intel log the EKF's local accuracy is best for maps of 1–2 m
    /// (relations under 10 s: 0.019 m at 2 m, 0.036 m at 10 m, 0.039 m with one map;
    /// `docs/ekf.md`), and a 2 m map still holds several scans of its surroundings to match.
    pub local_map_travel_m: f64,
    /// … or when its EKF map holds this many features. Default 150: keeps the O(n²) update of
    /// one step below a millisecond.
    pub local_map_features: usize,
    /// Standard deviation of the front end's heading error per radian the robot turned in a
    /// local map (rad/rad): `(k · Σ|Δφ|)²` is added to the heading variance of the map's
    /// sequential edge. The matches' own covariance holds their noise, not the error of their
    /// rotation scale, which adds up with every degree turned: without loop closing the front
    /// end's heading drifts by 0.3–0.9 % of the absolute rotation on ACES (16–55° over 5,936°),
    /// and the graph that does not admit it misses the revisits. Default 0.01, by the
    /// criterion of `docs/tuning.md` over 0, 0.005, 0.01, 0.02 (`docs/tuning-loops.md`).
    pub turn_scale_sigma: f64,
    /// Largest number of points kept in one local map's cloud. Default 2048: several LMS 200
    /// scans at the spacing below.
    pub cloud_points: usize,
    /// Along a scan, a point joins the cloud only this far from the last one kept (m).
    /// Default 0.05 m: the loop matcher's cell size; denser points add cost, not information.
    pub cloud_spacing_m: f64,
    /// Loop closing between local maps on (true) or only the chain of sequential edges.
    pub loop_closure: bool,
    /// A loop match enters the graph only when another one between the same two
    /// neighbourhoods, leaving from within this many maps along the chain (count), agrees with
    /// it through the chain: one look-alike place (the rooms and doors of an office repeat) is
    /// enough to bend the whole graph, and a single loop edge can never be caught afterwards,
    /// since the sequential edges absorb it. Default 3: 6 m of travel at the default map size,
    /// short enough for the chain between the two matches to be accurate.
    pub confirm_window: usize,
    /// Older maps are matched when their cloud's centroid lies this close to the closed map's
    /// under the current graph (m). Default 6 m: an LMS 200 map of a room or a corridor stretch
    /// spans a few metres around its centroid; beyond that two clouds hardly overlap.
    pub candidate_radius_m: f64,
    /// At most this many candidates, the nearest first, per closed map. Default 3.
    pub max_candidates: usize,
    /// When no candidate within [`Self::candidate_radius_m`] gives a match, older maps are
    /// sought by the graph's uncertainty: a map is a candidate when the offset of its cloud's
    /// centroid from the closed map's, less [`Self::candidate_radius_m`], is within the χ²₂ gate
    /// of this probability under the marginal covariance of the two bases' relative pose, and
    /// it is searched within the χ² bound of that covariance (χ²₂ in translation, χ²₁ in
    /// rotation). Default 0.99: a true revisit is missed once in a hundred.
    pub candidate_probability: f64,
    /// At most this many maps are searched so per closed map, and at most
    /// [`Self::wide_checks`] marginal covariances computed for them. Default 3, by the
    /// criterion of `docs/tuning-sweeps.md` (there the third reached ACES's two long revisits);
    /// the confirmation needs a second match from the next map.
    pub wide_candidates: usize,
    /// Marginal covariances computed per closed map for the search above, the nearest maps (by
    /// the shrunk centroid offset) first among those the chain's own compounded covariance
    /// admits (count). Default 6: six back-substitution sextets, a fraction of one
    /// optimisation.
    pub wide_checks: usize,
    /// Largest translation half-width of that search (m, per axis). Default 16 m: twice the
    /// drift of the chain around a building-sized loop (ACES: σ 2.5–4.7 m per axis after the
    /// square); with the rotation cap below, the one change of the caps that no evaluation of
    /// the criterion speaks against (`docs/tuning-sweeps.md`, "Wide loop search").
    pub wide_search_xy_m: f64,
    /// Largest rotation half-width of that search (rad). Default 60°: ACES's revisit of its
    /// start lies 17–19° off the graph, beyond the ±22° its covariance asks for at 45°.
    pub wide_search_phi_rad: f64,
    /// Maps closed just before the current one are not loop candidates: their overlap is
    /// already in the sequential edges. Default 2 (the previous map).
    pub min_separation: usize,
    /// Smallest match score ([`crate::matching::correlative::LoopMatch::score`], the fraction of query
    /// points explained) of a loop candidate. Default 0.5: on the simulator, correct matches of
    /// partly overlapping maps score their overlap, 0.5–0.7, while a wrong corridor of the same
    /// office reaches 0.8 (`tests/tests/loopclose_*.rs`), so the score only screens out
    /// matches that explain less than half the cloud; the confirmation ([`Self::confirm_window`]) separates right
    /// from wrong.
    pub min_score: f64,
    /// Probability of the χ²₃ gate on an optimised loop edge's residual: above it the edge is
    /// switched off as a false closure. Default 0.999 (16.3): a true closure fails it once in
    /// a thousand.
    pub loop_gate_probability: f64,
    /// The global level. Default: [`PoseGraphConfig`]'s, with the robust kernel on the
    /// sequential edges too: a front-end slip the chain's covariance does not admit (a
    /// corridor) is then outvoted by the loop edges across it, which [`Hierarchy`] allows only
    /// to several consistent loop edges from more than one map (`docs/tuning-loops.md`).
    pub graph: PoseGraphConfig,
    /// The loop-closure matcher.
    pub matcher: LoopMatcherConfig,
    /// Loop search and graph optimisation on a worker thread beside the scan thread (true) or
    /// on the scan thread, which then waits for them at every closing (false;
    /// [`crate::global::level`]). Default true: a closing costs up to tens of milliseconds,
    /// several LMS 200 scan periods (13.3 ms at 75 Hz).
    pub background: bool,
    /// The result of a closing (the optimised bases) takes effect at the first scan this long
    /// after the closing (s of scan time), at the next closing or at the end, whichever comes
    /// first: a fixed point of the input, so that a replay is bit-identical to the live run.
    /// Default 2 s: longer than every closing measured on the logs (CPU time per closing on
    /// ACES lidar-only: median 61 ms, 99th percentile 0.73 s, longest 1.66 s), so that the
    /// scan thread does not wait for the worker; online poses lag a loop correction by two
    /// seconds at most, and the final trajectory does not depend on it
    /// (`docs/tuning-loops.md`, "The global level beside the scan thread").
    pub result_delay_s: f64,
}

impl Default for HierarchyConfig {
    fn default() -> Self {
        let matcher = LoopMatcherConfig::default();
        HierarchyConfig {
            enabled: false,
            local_map_travel_m: 2.0,
            local_map_features: 150,
            turn_scale_sigma: 0.01,
            cloud_points: 2048,
            cloud_spacing_m: 0.05,
            loop_closure: true,
            confirm_window: 3,
            candidate_radius_m: 6.0,
            max_candidates: 3,
            candidate_probability: 0.99,
            wide_candidates: 3,
            wide_checks: 6,
            wide_search_xy_m: 16.0,
            wide_search_phi_rad: 60f64.to_radians(),
            min_separation: 2,
            min_score: 0.5,
            loop_gate_probability: 0.999,
            graph: PoseGraphConfig {
                robust_sequential: true,
                ..PoseGraphConfig::default()
            },
            matcher,
            background: true,
            result_delay_s: 2.0,
        }
    }
}

impl HierarchyConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.local_map_travel_m) {
            return Err(ConfigError::new(
                "hierarchy.local_map_travel_m",
                "must be finite and > 0",
            ));
        }
        if self.local_map_features == 0 {
            return Err(ConfigError::new(
                "hierarchy.local_map_features",
                "must be ≥ 1",
            ));
        }
        if self.cloud_points < 16 {
            return Err(ConfigError::new("hierarchy.cloud_points", "must be ≥ 16"));
        }
        if !(self.cloud_spacing_m.is_finite() && self.cloud_spacing_m >= 0.0) {
            return Err(ConfigError::new(
                "hierarchy.cloud_spacing_m",
                "must be finite and ≥ 0",
            ));
        }
        if !positive(self.candidate_radius_m) {
            return Err(ConfigError::new(
                "hierarchy.candidate_radius_m",
                "must be finite and > 0",
            ));
        }
        if self.max_candidates == 0 || self.max_candidates > MAX_CANDIDATES {
            return Err(ConfigError::new(
                "hierarchy.max_candidates",
                "must be in 1..=16",
            ));
        }
        if !(self.candidate_probability > 0.0 && self.candidate_probability < 1.0) {
            return Err(ConfigError::new(
                "hierarchy.candidate_probability",
                "must be in (0, 1)",
            ));
        }
        if self.wide_candidates > MAX_CANDIDATES || self.wide_checks > MAX_CANDIDATES {
            return Err(ConfigError::new(
                "hierarchy.wide_candidates",
                "wide_candidates and wide_checks must be at most 16",
            ));
        }
        if !(positive(self.wide_search_xy_m) && positive(self.wide_search_phi_rad)) {
            return Err(ConfigError::new(
                "hierarchy.wide_search_xy_m",
                "wide_search_xy_m and wide_search_phi_rad must be finite and > 0",
            ));
        }
        if !(self.result_delay_s.is_finite() && self.result_delay_s >= 0.0) {
            return Err(ConfigError::new(
                "hierarchy.result_delay_s",
                "must be finite and ≥ 0",
            ));
        }
        if !(self.turn_scale_sigma.is_finite() && self.turn_scale_sigma >= 0.0) {
            return Err(ConfigError::new(
                "hierarchy.turn_scale_sigma",
                "must be finite and ≥ 0",
            ));
        }
        if self.confirm_window == 0 {
            return Err(ConfigError::new("hierarchy.confirm_window", "must be ≥ 1"));
        }
        if self.min_separation == 0 {
            return Err(ConfigError::new("hierarchy.min_separation", "must be ≥ 1"));
        }
        if !(self.min_score.is_finite() && (0.0..=1.0).contains(&self.min_score)) {
            return Err(ConfigError::new("hierarchy.min_score", "must be in [0, 1]"));
        }
        if !(self.loop_gate_probability > 0.0 && self.loop_gate_probability < 1.0) {
            return Err(ConfigError::new(
                "hierarchy.loop_gate_probability",
                "must be in (0, 1)",
            ));
        }
        if self.cloud_points > self.matcher.max_reference_points
            || self.cloud_points > self.matcher.max_query_points
        {
            return Err(ConfigError::new(
                "hierarchy.cloud_points",
                "must fit the matcher's max_reference_points and max_query_points",
            ));
        }
        self.graph.validate()?;
        self.matcher.validate()?;
        self.wide_matcher().validate()
    }

    /// The matcher of the search by the graph's uncertainty: [`Self::matcher`] with the
    /// largest window.
    fn wide_matcher(&self) -> LoopMatcherConfig {
        LoopMatcherConfig {
            search_xy_m: self.wide_search_xy_m.max(self.matcher.search_xy_m),
            search_phi_rad: self.wide_search_phi_rad.max(self.matcher.search_phi_rad),
            ..self.matcher
        }
    }
}

/// Largest `max_candidates` (the candidate list is a fixed array).
const MAX_CANDIDATES: usize = 16;

/// Loop edges that must agree before the optimum may break a sequential edge: a confirmed
/// pair can be one look-alike place seen twice, three from two maps hardly are.
const MIN_VOTES: usize = 3;

/// Loop matches that can wait for confirmation at once (the oldest is dropped beyond).
const PENDING: usize = 64;

/// Why closing a local map failed. The hierarchy stays usable.
#[derive(Debug, Clone, PartialEq)]
pub enum HierarchyError {
    /// The global level refused a node or an edge, or its optimisation failed.
    Graph(GraphError),
    /// The worker thread of the global level failed while closing a map (a bug: please report
    /// it with the input).
    WorkerFailed,
}

impl std::fmt::Display for HierarchyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The graph's error is the source, not repeated here.
        match self {
            HierarchyError::Graph(_) => f.write_str("the pose graph refused the closed map"),
            HierarchyError::WorkerFailed => {
                f.write_str("the global level's worker thread failed while closing a map")
            }
        }
    }
}

impl std::error::Error for HierarchyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            HierarchyError::Graph(e) => Some(e),
            HierarchyError::WorkerFailed => None,
        }
    }
}

/// What closing a local map did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CloseReport {
    /// Index of the scan whose EKF step closed the map.
    pub scan: u64,
    /// Index of the new local map.
    pub map: usize,
    /// Older maps matched against the closed one.
    pub candidates: usize,
    /// Loop edges added (score at least [`HierarchyConfig::min_score`]).
    pub loops_added: usize,
    /// Loop edges switched off by the χ² gate after optimisation (over the whole graph).
    pub loops_rejected: usize,
    /// Best score among the candidates (0 without candidates).
    pub best_score: f64,
    /// The optimisation, when loop edges were added.
    pub optimization: Option<OptimizeReport>,
}

/// Counts of loop closures over the whole run, for reports ([`Hierarchy::loop_stats`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LoopStats {
    /// Older maps matched against a closed one (count).
    pub matched: usize,
    /// Matches that passed the score and became loop candidates (count).
    pub proposed: usize,
    /// Candidates that entered the graph as loop edges after their confirmation (count).
    pub confirmed: usize,
    /// Loop edges switched off by the optimised graph (count; an edge switched off twice counts
    /// twice).
    pub rejected: usize,
    /// Loop edges in use in the graph now (count).
    pub accepted: usize,
}

/// Local maps and the global level.
#[derive(Debug, Clone)]
pub struct Hierarchy {
    config: HierarchyConfig,
    graph: PoseGraph,
    matcher: LoopMatcher,
    /// The matcher of the search by the graph's uncertainty (its buffers fit the largest window).
    wide: LoopMatcher,
    /// Covariance of each sequential edge `k → k + 1` (m², m·rad, rad²), for the chain's
    /// compounded covariance.
    seq_cov: Vec<Matrix3<f64>>,
    /// Measurement of each sequential edge `k → k + 1`: the robot's estimate at the end of map
    /// `k` in its base's frame (m, m, rad), and the edge's index in the graph.
    seq_end: Vec<(Pose2, usize)>,
    /// Per older map, the chain's compounded covariance of its base relative to the closed one
    /// (scratch of the search by uncertainty).
    chain_cov: Vec<Matrix3<f64>>,
    /// χ²₂ and χ²₁ bounds of [`HierarchyConfig::candidate_probability`].
    cand_chi2: (f64, f64),
    /// Every map's cloud, one after the other, each in its base frame (m).
    points: Vec<Vector2<f64>>,
    /// Start of each map's cloud in `points`; the current map's runs to the end.
    starts: Vec<usize>,
    /// Centroid of each closed map's cloud, in its base frame (m).
    centroids: Vec<Vector2<f64>>,
    /// Per closed map, the isotropic spread of its cloud's scan poses: half the robot's
    /// covariance at the map's end (m², m², rad², diagonal).
    spreads: Vec<Matrix3<f64>>,
    /// True when the global level is full: the current map then just goes on.
    full: bool,
    /// See [`Hierarchy::base_covariance`].
    base_covariance: Matrix3<f64>,
    /// Loop matches waiting for a consistent partner (the confirmation ([`HierarchyConfig::confirm_window`])).
    pending: Vec<Candidate>,
    gate_chi2: f64,
    /// See [`Hierarchy::loop_stats`].
    stats: LoopStats,
}

impl Hierarchy {
    /// The hierarchy with map 0 started at W's origin; every buffer is allocated here.
    pub fn new(config: HierarchyConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let mut graph = PoseGraph::new(config.graph.clone())?;
        let n = config.graph.max_nodes;
        graph
            .add_node(Pose2::IDENTITY)
            .map_err(|_| ConfigError::new("hierarchy.graph.max_nodes", "must be ≥ 1"))?;
        let mut starts = Vec::with_capacity(n + 1);
        starts.push(0);
        Ok(Hierarchy {
            matcher: LoopMatcher::new(config.matcher)?,
            wide: LoopMatcher::new(config.wide_matcher())?,
            seq_cov: Vec::with_capacity(n),
            seq_end: Vec::with_capacity(n),
            chain_cov: vec![Matrix3::zeros(); n],
            cand_chi2: (
                chi2_quantile(config.candidate_probability, 2),
                chi2_quantile(config.candidate_probability, 1),
            ),
            points: Vec::with_capacity(n * config.cloud_points),
            starts,
            centroids: Vec::with_capacity(n),
            spreads: Vec::with_capacity(n),
            full: false,
            base_covariance: Matrix3::zeros(),
            pending: Vec::with_capacity(PENDING),
            gate_chi2: chi2_quantile(config.loop_gate_probability, 3),
            stats: LoopStats::default(),
            graph,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &HierarchyConfig {
        &self.config
    }

    /// The global level.
    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    /// Index of the current local map.
    pub fn current(&self) -> usize {
        self.graph.len() - 1
    }

    /// Number of local maps, the current one included.
    pub fn maps(&self) -> usize {
        self.graph.len()
    }

    /// The base of local map `i` in W under the current global estimate (m, rad).
    pub fn base(&self, i: usize) -> Pose2 {
        self.graph.node(i)
    }

    /// The end of closed map `i` as its sequential edge measured it (the robot's estimate at the
    /// close, in the map's base frame); None for the map being built.
    pub fn sequential_end(&self, i: usize) -> Option<Pose2> {
        self.seq_end.get(i).map(|(z, _)| *z)
    }

    /// Whether the optimum leaves closed map `i`'s sequential edge within the gate of
    /// [`HierarchyConfig::loop_gate_probability`] (χ²₃): its residual is then the chain's
    /// random error, not a slip that the loops broke it at.
    pub fn sequential_within_gate(&self, i: usize) -> bool {
        self.seq_end
            .get(i)
            .is_some_and(|&(_, e)| self.graph.edge_chi2(e) <= self.gate_chi2)
    }

    /// A pose given in local map `i`'s frame, in W under the current global estimate.
    pub fn to_world(&self, i: usize, local: &Pose2) -> Pose2 {
        self.graph.node(i).compose(local)
    }

    /// The cloud of local map `i`, in its base frame (m).
    pub fn cloud(&self, i: usize) -> &[Vector2<f64>] {
        let end = self.starts.get(i + 1).copied().unwrap_or(self.points.len());
        &self.points[self.starts[i]..end]
    }

    /// Number of edges of the global level of `kind` that are in use (`active`) or switched
    /// off (count).
    pub fn edge_count(&self, kind: EdgeKind, active: bool) -> usize {
        self.graph
            .edges()
            .iter()
            .filter(|e| e.kind == kind && e.active == active)
            .count()
    }

    /// Loop-closure counts since the start: matched, proposed, confirmed, rejected by the
    /// optimised graph, and in use now.
    pub fn loop_stats(&self) -> LoopStats {
        LoopStats {
            accepted: self.edge_count(EdgeKind::Loop, true),
            ..self.stats
        }
    }

    /// True when the global level has no room for another map (the current one goes on).
    pub fn is_full(&self) -> bool {
        self.full
    }

    /// Adds the points of one scan, seen from `pose` in the current map's frame, to the current
    /// map's cloud: `points` in the robot frame, in scan order; a point joins only when it lies
    /// [`HierarchyConfig::cloud_spacing_m`] from the last one kept of the same scan. Points
    /// beyond the cloud's capacity are dropped.
    pub fn add_points(&mut self, pose: &Pose2, points: impl Iterator<Item = Vector2<f64>>) {
        let start = self.starts[self.current()];
        let (cap, spacing) = (self.config.cloud_points, self.config.cloud_spacing_m);
        push_spaced(&mut self.points, start, cap, spacing, pose, points);
    }

    /// Adds points already in the current map's frame and spaced (m) to its cloud, up to its
    /// capacity.
    pub fn extend_cloud(&mut self, points: &[Vector2<f64>]) {
        let have = self.points.len() - self.starts[self.current()];
        let room = self.config.cloud_points.saturating_sub(have);
        self.points
            .extend_from_slice(&points[..points.len().min(room)]);
    }

    /// Whether a global level of `config` with `nodes` nodes and `edges` edges has room for the
    /// next map: a node, its sequential edge, and the loop edges of one closing.
    pub fn has_room(config: &HierarchyConfig, nodes: usize, edges: usize) -> bool {
        nodes < config.graph.max_nodes
            && edges + 1 + config.max_candidates <= config.graph.max_edges
    }

    /// A closed map's covariance with a floor, so that its edge has an information matrix: a
    /// map with no motion and no update has a zero covariance (1 µm, 1 µrad: far below any
    /// real uncertainty).
    pub fn floored(covariance: &Matrix3<f64>) -> Matrix3<f64> {
        let mut cov = *covariance;
        for k in 0..3 {
            cov[(k, k)] = cov[(k, k)].max(1e-12);
        }
        cov
    }

    /// True when the current map is due to be closed after `travel_m` (m) of motion in it with
    /// `features` features in its EKF map.
    pub fn due(&self, travel_m: f64, features: usize) -> bool {
        !self.full
            && (travel_m >= self.config.local_map_travel_m
                || features >= self.config.local_map_features)
    }

    /// Closes the current local map: `end` is the robot's estimate in it and `covariance` its
    /// differential covariance (the EKF's `x̂_{B_i R}`, `P_RR`), which become the base of the next
    /// map and the sequential edge to it. Then the closed map is matched against older maps near
    /// it, and the graph optimised when loop edges were added. Returns `Ok(None)` without
    /// closing when the global level is full.
    pub fn close(
        &mut self,
        end: &Pose2,
        covariance: &Matrix3<f64>,
    ) -> Result<Option<CloseReport>, HierarchyError> {
        if self.full {
            return Ok(None);
        }
        let closed = self.current();
        if !Hierarchy::has_room(&self.config, self.graph.len(), self.graph.edges().len()) {
            self.full = true;
            return Ok(None);
        }
        let cov = Hierarchy::floored(covariance);
        let next = self
            .graph
            .add_node(self.graph.node(closed).compose(end))
            .map_err(HierarchyError::Graph)?;
        let edge = self.graph.edges().len();
        self.graph
            .add_edge(closed, next, *end, &cov, EdgeKind::Sequential)
            .map_err(HierarchyError::Graph)?;
        let centroid = centroid(self.cloud(closed));
        self.centroids.push(centroid);
        self.spreads.push(cloud_spread(&cov));
        self.seq_cov.push(cov);
        self.seq_end.push((*end, edge));
        self.starts.push(self.points.len());
        let mut report = CloseReport {
            map: next,
            ..CloseReport::default()
        };
        if self.config.loop_closure {
            self.close_loops(closed, &mut report)?;
        }
        // The new base's uncertainty in W, for the online estimates of the scans in its map.
        self.base_covariance = self
            .graph
            .relative_covariance(0, next)
            .map_err(HierarchyError::Graph)?;
        Ok(Some(report))
    }

    /// Differential covariance of the current map's base in W (m², m·rad, rad²), from the
    /// global level when the map was started (Laplace approximation of the graph; zero for
    /// map 0, whose base is W's origin).
    pub fn base_covariance(&self) -> Matrix3<f64> {
        self.base_covariance
    }

    /// Adds `c` to the graph when another loop edge or waiting candidate between the same two
    /// neighbourhoods agrees with it (a cycle of two loop matches and two short chains of
    /// sequential edges closes within the χ²₃ gate): one match can be a look-alike place, two
    /// mutually consistent ones at neighbouring maps hardly are (pairwise consistency, Olson
    /// 2009). Otherwise `c` waits for a partner. Returns the number of loop edges added.
    fn confirm(&mut self, c: Candidate) -> Result<usize, HierarchyError> {
        for e in 0..self.graph.edges().len() {
            let edge = self.graph.edges()[e];
            if !(edge.active && edge.kind == EdgeKind::Loop) {
                continue;
            }
            let Some(cov) = edge.information.try_inverse() else {
                continue;
            };
            let other = Candidate {
                from: edge.from,
                to: edge.to,
                measurement: edge.measurement,
                covariance: cov,
            };
            if self.near(&c, &other) && self.consistent(&c, &other)? {
                self.add_loop(&c)?;
                return Ok(1);
            }
        }
        for k in 0..self.pending.len() {
            let other = self.pending[k];
            if self.near(&c, &other) && self.consistent(&c, &other)? {
                self.pending.swap_remove(k);
                self.add_loop(&other)?;
                self.add_loop(&c)?;
                return Ok(2);
            }
        }
        if self.pending.len() == self.pending.capacity() {
            self.pending.remove(0);
        }
        self.pending.push(c);
        Ok(0)
    }

    /// True when two loop matches leave from nearby maps of the chain (their old ends may be
    /// anywhere: the graph knows how they are related, and with what uncertainty).
    fn near(&self, a: &Candidate, b: &Candidate) -> bool {
        a.to != b.to && a.to.abs_diff(b.to) <= self.config.confirm_window
    }

    /// The χ²₃ test of the cycle `a.from → a.to → b.to → b.from → a.from`: `a ⊕ x_{a.to b.to}`
    /// against `x_{a.from b.from} ⊕ b`, with the chains' relative locations and covariances from
    /// the graph (first order, every perturbation moved into the frame of `b.to`).
    fn consistent(&mut self, a: &Candidate, b: &Candidate) -> Result<bool, HierarchyError> {
        let chain_to = self.graph.node(a.to).between(&self.graph.node(b.to));
        let chain_from = self.graph.node(a.from).between(&self.graph.node(b.from));
        let c_to = self
            .graph
            .relative_covariance(a.to, b.to)
            .map_err(HierarchyError::Graph)?;
        let c_from = self
            .graph
            .relative_covariance(a.from, b.from)
            .map_err(HierarchyError::Graph)?;
        let left = a.measurement.compose(&chain_to);
        let right = chain_from.compose(&b.measurement);
        let d = right.between(&left);
        let r = nalgebra::Vector3::new(d.x, d.y, crate::geometry::wrap_angle(d.phi));
        let ja = spmodel_jacobian(&chain_to.inverse());
        let jf = spmodel_jacobian(&b.measurement.inverse());
        let s =
            ja * a.covariance * ja.transpose() + c_to + b.covariance + jf * c_from * jf.transpose();
        Ok(s.try_inverse()
            .is_some_and(|si| (r.transpose() * si * r)[(0, 0)] <= self.gate_chi2))
    }

    /// Whether the active loop edges across sequential edge `s` (from a map at or before its
    /// start to one at or after its end) that the optimum explains (χ² within the gate) are
    /// enough to break the chain there: at least [`MIN_VOTES`] of them, leaving from at least
    /// two maps (the matches of one map against its neighbours share that map's cloud).
    fn outvoted(&self, s: usize) -> bool {
        let (a, b) = (self.graph.edges()[s].from, self.graph.edges()[s].to);
        let (mut edges, mut maps, mut last) = (0, 0, usize::MAX);
        for (e, edge) in self.graph.edges().iter().enumerate() {
            if edge.active
                && edge.kind == EdgeKind::Loop
                && edge.from <= a
                && edge.to >= b
                && self.graph.edge_chi2(e) <= self.gate_chi2
            {
                edges += 1;
                if edge.to != last {
                    maps += 1;
                    last = edge.to;
                }
            }
        }
        edges >= MIN_VOTES && maps >= 2
    }

    fn add_loop(&mut self, c: &Candidate) -> Result<(), HierarchyError> {
        self.graph
            .add_edge(c.from, c.to, c.measurement, &c.covariance, EdgeKind::Loop)
            .map(|_| ())
            .map_err(HierarchyError::Graph)
    }

    /// Matches closed map `i` against the older maps near it; adds the loop edges and optimises.
    fn close_loops(&mut self, i: usize, report: &mut CloseReport) -> Result<(), HierarchyError> {
        if self.cloud(i).len() < 16 || i < self.config.min_separation {
            return Ok(());
        }
        let first_new = self.graph.edges().len();
        let here = self.graph.node(i).transform_point(&self.centroids[i]);
        let r2 = self.config.candidate_radius_m * self.config.candidate_radius_m;
        // The nearest candidates, kept sorted in a fixed array (no allocation).
        let mut best = [(f64::INFINITY, usize::MAX); MAX_CANDIDATES];
        let k = self.config.max_candidates;
        for j in 0..=(i - self.config.min_separation) {
            if self.cloud(j).len() < 16 {
                continue;
            }
            let d2 = (self.graph.node(j).transform_point(&self.centroids[j]) - here).norm_squared();
            if d2 > r2 || d2 >= best[k - 1].0 {
                continue;
            }
            let mut slot = k - 1;
            while slot > 0 && best[slot - 1].0 > d2 {
                best[slot] = best[slot - 1];
                slot -= 1;
            }
            best[slot] = (d2, j);
        }
        let mut proposed = false;
        for &(_, j) in best[..k].iter().filter(|c| c.1 != usize::MAX) {
            report.candidates += 1;
            self.stats.matched += 1;
            let guess = self.graph.node(j).between(&self.graph.node(i));
            let (start_j, end_j) = (self.starts[j], self.starts[j + 1]);
            let (start_i, end_i) = (self.starts[i], self.starts[i + 1]);
            let mut m = match self
                .matcher
                .set_reference(&self.points[start_j..end_j])
                .and_then(|()| {
                    self.matcher
                        .match_points(&self.points[start_i..end_i], &guess)
                }) {
                Ok(m) => m,
                // Too few points in the field or a degenerate match: no closure with this map.
                Err(_) => continue,
            };
            report.best_score = report.best_score.max(m.score);
            // The clouds are not rigid: their scans sit at EKF poses with their own errors, which
            // the match inherits (half the robot covariance at each map's end, `cloud_spread`).
            m.covariance += self.spreads[i] + self.spreads[j];
            if m.score < self.config.min_score || !m.pose.is_finite() {
                continue;
            }
            let candidate = Candidate {
                from: j,
                to: i,
                measurement: m.pose,
                covariance: m.covariance,
            };
            self.stats.proposed += 1;
            proposed = true;
            let added = self.confirm(candidate)?;
            self.stats.confirmed += added;
            report.loops_added += added;
        }
        if !proposed && self.config.wide_candidates > 0 {
            self.wide_loops(i, &best[..k], report)?;
        }
        // Unconfirmed candidates that fell out of the window are forgotten.
        let w = self.config.confirm_window;
        self.pending.retain(|c| c.to + w >= i);
        if report.loops_added == 0 {
            return Ok(());
        }
        self.settle(first_new, report)
    }

    /// The search by the graph's uncertainty (Cartographer's global constraint search, Karto's
    /// loop search), when the candidates near the closed map `i` gave nothing: older maps whose
    /// cloud may overlap map `i`'s under the marginal covariance of their relative pose are
    /// matched within the window that covariance asks for (capped), unless the near search
    /// already covered it (`near`: the maps searched there). The matches go through the same
    /// refusals and the same confirmation.
    fn wide_loops(
        &mut self,
        i: usize,
        near: &[(f64, usize)],
        report: &mut CloseReport,
    ) -> Result<(), HierarchyError> {
        let last = i - self.config.min_separation;
        // The chain's compounded covariance of x_{B_j B_i} for every j < i (differential, in
        // B_i): x_{j,i} = e_j ⊕ x_{j+1,i}. It ignores the loops, so it bounds the marginal.
        self.chain_cov[i] = Matrix3::zeros();
        for j in (0..i).rev() {
            let rest = self.graph.node(j + 1).between(&self.graph.node(i));
            let jr = spmodel_jacobian(&rest.inverse());
            self.chain_cov[j] = jr * self.seq_cov[j] * jr.transpose() + self.chain_cov[j + 1];
        }
        let (g2, g1) = self.cand_chi2;
        // The nearest maps (shrunk centroid offset) the chain's covariance admits.
        let checks = self.config.wide_checks.max(self.config.wide_candidates);
        let mut order = [(f64::INFINITY, usize::MAX); MAX_CANDIDATES];
        for j in 0..=last {
            if self.cloud(j).len() < 16 {
                continue;
            }
            let Some((shrunk, m2)) = self.overlap(j, i, &self.chain_cov[j]) else {
                continue;
            };
            // The maps searched near: again only when the chain allows more than that window.
            if near.iter().any(|c| c.1 == j) && !self.wider(&self.chain_cov[j]) {
                continue;
            }
            if m2 > g2 || shrunk >= order[checks - 1].0 {
                continue;
            }
            let mut slot = checks - 1;
            while slot > 0 && order[slot - 1].0 > shrunk {
                order[slot] = order[slot - 1];
                slot -= 1;
            }
            order[slot] = (shrunk, j);
        }
        let (cheap_xy, cheap_phi) = (
            self.config.matcher.search_xy_m,
            self.config.matcher.search_phi_rad,
        );
        let mut searched = 0;
        for &(_, j) in order[..checks].iter().filter(|c| c.1 != usize::MAX) {
            if searched == self.config.wide_candidates {
                break;
            }
            let cov = self
                .graph
                .relative_covariance(j, i)
                .map_err(HierarchyError::Graph)?;
            let Some((_, m2)) = self.overlap(j, i, &cov) else {
                continue;
            };
            if m2 > g2 {
                continue;
            }
            let sxy = cov
                .fixed_view::<2, 2>(0, 0)
                .symmetric_eigenvalues()
                .max()
                .max(0.0);
            let win_xy = (g2 * sxy)
                .sqrt()
                .clamp(cheap_xy, self.config.wide_search_xy_m);
            let win_phi = (g1 * cov[(2, 2)].max(0.0))
                .sqrt()
                .clamp(cheap_phi, self.config.wide_search_phi_rad);
            let covered = win_xy <= cheap_xy && win_phi <= cheap_phi;
            if covered && near.iter().any(|c| c.1 == j) {
                continue;
            }
            searched += 1;
            report.candidates += 1;
            self.stats.matched += 1;
            let guess = self.graph.node(j).between(&self.graph.node(i));
            let (start_j, end_j) = (self.starts[j], self.starts[j + 1]);
            let (start_i, end_i) = (self.starts[i], self.starts[i + 1]);
            let mut m = match self
                .wide
                .set_reference(&self.points[start_j..end_j])
                .and_then(|()| {
                    self.wide.match_points_within(
                        &self.points[start_i..end_i],
                        &guess,
                        win_xy,
                        win_phi,
                    )
                }) {
                Ok(m) => m,
                Err(_) => continue,
            };
            report.best_score = report.best_score.max(m.score);
            m.covariance += self.spreads[i] + self.spreads[j];
            if m.score < self.config.min_score || !m.pose.is_finite() {
                continue;
            }
            self.stats.proposed += 1;
            let added = self.confirm(Candidate {
                from: j,
                to: i,
                measurement: m.pose,
                covariance: m.covariance,
            })?;
            self.stats.confirmed += added;
            report.loops_added += added;
        }
        Ok(())
    }

    /// True when `cov` (of a relative pose) asks for a wider window than the near search's.
    fn wider(&self, cov: &Matrix3<f64>) -> bool {
        let (g2, g1) = self.cand_chi2;
        let sxy = cov
            .fixed_view::<2, 2>(0, 0)
            .symmetric_eigenvalues()
            .max()
            .max(0.0);
        (g2 * sxy).sqrt() > self.config.matcher.search_xy_m
            || (g1 * cov[(2, 2)].max(0.0)).sqrt() > self.config.matcher.search_phi_rad
    }

    /// The offset of map `j`'s cloud centroid from map `i`'s under the current graph, less
    /// [`HierarchyConfig::candidate_radius_m`] (m, zero when within it), and its squared
    /// Mahalanobis distance under `cov`, the differential covariance of `x_{B_j B_i}` (moved to
    /// the centroid: `∂(x ⊕ d ⊕ c)/∂d = R(φ_x) [I | (−c_y, c_x)ᵀ]`).
    fn overlap(&self, j: usize, i: usize, cov: &Matrix3<f64>) -> Option<(f64, f64)> {
        let x = self.graph.node(j).between(&self.graph.node(i));
        let c = self.centroids[i];
        let delta = x.transform_point(&c) - self.centroids[j];
        let dist = delta.norm();
        let radius = self.config.candidate_radius_m;
        if dist <= radius {
            return Some((0.0, 0.0));
        }
        let shrunk = delta * (1.0 - radius / dist);
        let (s, co) = x.phi.sin_cos();
        let rot = nalgebra::Matrix2::new(co, -s, s, co);
        let lever = nalgebra::Matrix2x3::new(1.0, 0.0, -c.y, 0.0, 1.0, c.x);
        let jac = rot * lever;
        let sd = jac * cov * jac.transpose();
        let inv = sd.try_inverse()?;
        let m2 = (shrunk.transpose() * inv * shrunk)[(0, 0)];
        m2.is_finite().then_some((dist - radius, m2))
    }

    /// Optimises the graph after new loop edges (those from edge index `first_new` on) and
    /// switches off the loop edges the optimum does not support.
    fn settle(&mut self, first_new: usize, report: &mut CloseReport) -> Result<(), HierarchyError> {
        let mut opt = self.graph.optimize().map_err(HierarchyError::Graph)?;
        // Switch off the loop edges the optimum cannot reconcile, worst first, one at a time:
        // a false closure also inflates the residuals of the true edges around it.
        loop {
            let worst = (0..self.graph.edges().len())
                .filter(|&e| {
                    let edge = &self.graph.edges()[e];
                    edge.active && edge.kind == EdgeKind::Loop
                })
                .map(|e| (self.graph.edge_chi2(e), e))
                .fold(None, |acc: Option<(f64, usize)>, c| match acc {
                    Some(a) if a.0 >= c.0 => Some(a),
                    _ => Some(c),
                });
            match worst {
                Some((chi2, e)) if chi2 > self.gate_chi2 => {
                    self.graph.set_edge_active(e, false);
                    report.loops_rejected += 1;
                    self.stats.rejected += 1;
                    opt = self.graph.optimize().map_err(HierarchyError::Graph)?;
                }
                _ => break,
            }
        }
        // With the kernel on the sequential edges too, loop edges can outvote a sequential edge
        // (a slip of the front end the chain's covariance does not admit). Only a vote of
        // several mutually consistent loop edges across it may do so: a sequential edge the
        // optimum breaks with fewer behind it was broken by the new loop edges, which go.
        while self.config.graph.robust_sequential {
            let broken = (0..self.graph.edges().len())
                .filter(|&e| {
                    let edge = &self.graph.edges()[e];
                    edge.active && edge.kind == EdgeKind::Sequential
                })
                .map(|e| (self.graph.edge_chi2(e), e))
                .filter(|&(chi2, e)| chi2 > self.gate_chi2 && !self.outvoted(e))
                .fold(None, |acc: Option<(f64, usize)>, c| match acc {
                    Some(a) if a.0 >= c.0 => Some(a),
                    _ => Some(c),
                });
            let Some((_, s)) = broken else { break };
            let (a, b) = (self.graph.edges()[s].from, self.graph.edges()[s].to);
            let mut off = 0;
            for e in first_new..self.graph.edges().len() {
                let edge = self.graph.edges()[e];
                if edge.active && edge.from <= a && edge.to >= b {
                    self.graph.set_edge_active(e, false);
                    off += 1;
                }
            }
            if off == 0 {
                break;
            }
            report.loops_rejected += off;
            self.stats.rejected += off;
            opt = self.graph.optimize().map_err(HierarchyError::Graph)?;
        }
        report.optimization = Some(opt);
        Ok(())
    }
}

/// A loop match waiting for confirmation, or being checked.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    from: usize,
    to: usize,
    /// `x_{B_from B_to}` (m, rad).
    measurement: Pose2,
    /// Differential covariance of the measurement (m², m·rad, rad²).
    covariance: Matrix3<f64>,
}

/// Appends to `points` (a cloud starting at `start`, of at most `cap` points) the `points` of
/// one scan seen from `pose`, in scan order: a point joins only when it lies `spacing` (m) from
/// the last one kept of the same scan.
pub(crate) fn push_spaced(
    cloud: &mut Vec<Vector2<f64>>,
    start: usize,
    cap: usize,
    spacing: f64,
    pose: &Pose2,
    points: impl Iterator<Item = Vector2<f64>>,
) {
    let spacing2 = spacing * spacing;
    let mut last: Option<Vector2<f64>> = None;
    for p in points {
        if cloud.len() - start >= cap {
            break;
        }
        if last.is_some_and(|q| (p - q).norm_squared() < spacing2) {
            continue;
        }
        last = Some(p);
        cloud.push(pose.transform_point(&p));
    }
}

/// The uncertainty a local map's cloud carries from its scan poses, as a diagonal covariance
/// that does not depend on the frame: the robot's uncertainty grows from zero at the base to
/// `end` (differential, at the map's end), so a scan's pose has on average half of it; its
/// translation part is spread evenly over both axes.
fn cloud_spread(end: &Matrix3<f64>) -> Matrix3<f64> {
    let xy = 0.25 * (end[(0, 0)] + end[(1, 1)]);
    Matrix3::from_diagonal(&nalgebra::Vector3::new(xy, xy, 0.5 * end[(2, 2)]))
}

/// Mean of a cloud (the origin for an empty one).
fn centroid(points: &[Vector2<f64>]) -> Vector2<f64> {
    if points.is_empty() {
        return Vector2::zeros();
    }
    points.iter().sum::<Vector2<f64>>() / points.len() as f64
}

#[cfg(test)]
mod tests;
