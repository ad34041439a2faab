//! The global level of hierarchical SLAM (Estrada, Neira, Tardós, IEEE T-RO 21(4), 2005): an
//! SE(2) pose graph over the bases `B_i` of the local maps.
//!
//! * Nodes are the locations `x_W,B_i` of the local-map bases; node 0 is the fixed gauge.
//! * An edge `i → j` carries the measured relative location `z = x̂_B_i,B_j` and the covariance
//!   of its SPmodel perturbation `d`: the true relative location is `z ⊕ d` (§3.2), exactly the
//!   form of the EKF's robot estimate at the end of a local map.
//! * [`PoseGraph::optimize`] minimises `Σ ρ(rᵀ Ω r)` over the nodes by Gauss–Newton with
//!   Levenberg–Marquardt damping, a robust (Cauchy) kernel on the loop edges and a sparse
//!   block Cholesky factor of the normal equations in a minimum-degree order
//!   ([`cholesky`], [`ordering`]), in buffers sized at construction.
//!
//! Residual of an edge (SPmodel differential form): with `x_ij = ⊖x_i ⊕ x_j`,
//! `e = ⊖z ⊕ x_ij` and `r = (e_x, e_y, wrap(e_φ))`, i.e. `x_ij = z ⊕ r`.
//! Node increments are right perturbations, `x ← x ⊕ δ`, consistent with the residual:
//!
//! * `∂r/∂δ_j = R3(e_φ)`, since `e(δ_j) = e ⊕ δ_j`;
//! * `∂r/∂δ_i = −R3(−z_φ) [[1, 0, −y_ij], [0, 1, x_ij], [0, 0, 1]]`, since
//!   `e(δ_i) = ⊖z ⊕ ⊖δ_i ⊕ x_ij` (the chain `J2⊕ · J1⊕ · J⊖` of §3.1 at `δ_i = 0`).
//!
//! [`PoseGraph::relative_covariance`] gives the covariance of `x_ij` from the Laplace
//! approximation at the estimate, and [`PoseGraph::innovation_chi2`] the χ²₃ distance of a loop
//! candidate to the graph's prediction with that covariance.
//!
//! Limits worth knowing when using it:
//!
//! * The kernel sees an edge's residual against its own covariance only. A **lone** loop edge,
//!   right or wrong, is absorbed by the sequential edges (nothing contradicts it), and after a
//!   long drift a correct loop edge looks as far off as a wrong one until the graph has moved.
//!   Gate candidates with [`PoseGraph::innovation_chi2`] before adding them: it accounts for the
//!   drift the graph allows between the two nodes.
//! * From a chain initial guess, least squares converged from 2.4 rad of accumulated heading
//!   error (two laps of a circle), the Cauchy kernel from 1.2 rad within the default 30
//!   iterations (23 iterations from 2.4 rad, none from 4.8 rad); beyond 2π the wrapped loop
//!   residuals have other minima. Optimising after every new loop keeps the drift small.
//!
//! The factor. Loop edges join distant nodes, so an envelope (skyline) factor in node order
//! fills the whole band between them and its cost grows with the run (measured on
//! `benches/benches/graph.rs`, laps of a building with a loop edge from every 10th node to a
//! seeded earlier lap: one `optimize` of 1,600 nodes took 4.5 s with it, at a load average of
//! 8–10). The minimum-degree order keeps the fill to the cycles the loops close, and the
//! left-looking block factor works on those blocks only (the same `optimize`: 32 ms; 400
//! nodes: 3.7 ms against 67 ms). A library's sparse Cholesky (faer's) was not adopted: its
//! symbolic analysis returns an owned structure it allocates, and the analysis must be redone
//! whenever a loop edge enters or leaves the graph, which would break the allocation-free
//! steady state.
//!
//! Nothing is allocated after [`PoseGraph::new`]: nodes, edges, the bit-set elimination graph of
//! the ordering, the factor's structure and blocks (sized for a full lower triangle, the worst
//! fill), the right-hand side, the step and a backup of the nodes for rejected steps all have
//! their capacity fixed there.

mod cholesky;
mod ordering;

use nalgebra::{Matrix3, Matrix3x6, Matrix6, Vector3};

use crate::geometry::{rot3, wrap_angle, Pose2};
use crate::ConfigError;
use cholesky::BlockCholesky;

/// Configuration of the pose graph.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PoseGraphConfig {
    /// Capacity in nodes (count, ≥ 1; node 0 is the gauge). The factor's blocks are reserved
    /// for the worst fill, a full lower triangle of `(n−1)(n−2)/2` 3×3 f64 blocks: 9.4 MB of
    /// address space at 512 nodes (38 MB at 1024), of which only the pages the fill reaches are
    /// touched. 512: the Intel log gives about 100–400 local maps of tens of scans each. Time
    /// is not the limit: the sparse factor works on the fill of the minimum-degree order
    /// (measured: a whole [`PoseGraph::optimize`] of 1,600 nodes with loops in 32 ms;
    /// `benches/benches/graph.rs`).
    pub max_nodes: usize,
    /// Capacity in edges (count, ≥ 1). Default `4 · max_nodes`: one sequential edge per node and
    /// room for three loop edges per local map, far more than a lab's revisits produce.
    pub max_edges: usize,
    /// Gauss–Newton / Levenberg–Marquardt iterations per [`PoseGraph::optimize`] (count, ≥ 1).
    /// A pose graph initialised by composing its sequential edges converges in 3–10 Gauss–Newton
    /// steps; rejected LM steps and the re-weighting of the robust kernel add a few. 30 bounds
    /// the work of a pathological graph while leaving that margin.
    pub max_iterations: u32,
    /// Width `c` of the Cauchy kernel on the Mahalanobis distance `√(rᵀ Ω r)` of an edge
    /// (dimensionless, in standard deviations; 0 = plain least squares). The cost of the edge is
    /// `ρ(s) = c² ln(1 + s / c²)` with `s = rᵀ Ω r`, its IRLS weight `1 / (1 + s / c²)`. The
    /// influence `√s / (1 + s / c²)` of an edge is largest at `√s = c` and decreases beyond, so an
    /// edge meters off pulls the graph almost not at all. Default `√χ²₃(0.99) = 3.368`: edges
    /// inside the 99 % gate of 3 degrees of freedom keep most of their weight (0.79 at the mean
    /// `s = 3`), edges beyond it lose influence. Applied to loop edges only unless
    /// [`Self::robust_sequential`] is set.
    pub robust_kernel: f64,
    /// Whether the robust kernel also applies to the sequential edges. Default `false`: a
    /// sequential edge is the only link between consecutive local maps (a bridge of the graph
    /// until a loop closes), so it cannot be outvoted; and down-weighting it would let one wrong
    /// loop edge bend a few sequential edges and then, those being down-weighted, win.
    pub robust_sequential: bool,
    /// Convergence threshold (dimensionless for the cost; metres and radians for the step): stop
    /// when the largest component of an accepted step is below it or the cost decreased by less
    /// than `tolerance · cost`. Default 1e-6: a micrometre or microradian, far below any
    /// measurement noise of a laser scanner, and a relative cost change Gauss–Newton reaches
    /// in one step from there.
    pub tolerance: f64,
}

impl Default for PoseGraphConfig {
    fn default() -> Self {
        PoseGraphConfig {
            max_nodes: 512,
            max_edges: 4 * 512,
            max_iterations: 30,
            robust_kernel: 3.368,
            robust_sequential: false,
            tolerance: 1e-6,
        }
    }
}

/// Largest accepted [`PoseGraphConfig::max_nodes`]: 2048 nodes reserve 151 MB for the factor.
pub const MAX_NODES_LIMIT: usize = 2048;

impl PoseGraphConfig {
    /// Checks every parameter's domain.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_nodes == 0 || self.max_nodes > MAX_NODES_LIMIT {
            return Err(ConfigError::new("graph.max_nodes", "must be in 1..=2048"));
        }
        if self.max_edges == 0 || self.max_edges > 64 * MAX_NODES_LIMIT {
            return Err(ConfigError::new("graph.max_edges", "must be in 1..=131072"));
        }
        if self.max_iterations == 0 || self.max_iterations > 10_000 {
            return Err(ConfigError::new(
                "graph.max_iterations",
                "must be in 1..=10000",
            ));
        }
        if !(self.robust_kernel.is_finite() && self.robust_kernel >= 0.0) {
            return Err(ConfigError::new(
                "graph.robust_kernel",
                "must be finite and ≥ 0 (0 = least squares)",
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(ConfigError::new(
                "graph.tolerance",
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }
}

/// What an edge stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum EdgeKind {
    /// Between consecutive local maps: the robot location at the end of local map `i`, which is
    /// the base of map `i + 1`.
    Sequential,
    /// A loop closure found by matching two local maps; subject to the robust kernel.
    Loop,
}

/// A relative-location constraint between two nodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// Index of the node the measurement is taken from.
    pub from: usize,
    /// Index of the node measured.
    pub to: usize,
    /// Measured `x_from,to` (m, m, rad).
    pub measurement: Pose2,
    /// Information matrix `Ω = C⁻¹` of the SPmodel perturbation of the measurement (units
    /// 1/m², 1/(m·rad), 1/rad²).
    pub information: Matrix3<f64>,
    /// Sequential or loop.
    pub kind: EdgeKind,
    /// Whether the edge takes part in [`PoseGraph::optimize`].
    pub active: bool,
}

/// Bad input to the graph, or an unsolvable graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraphError {
    /// [`PoseGraphConfig::max_nodes`] nodes are already in the graph.
    NodesFull,
    /// [`PoseGraphConfig::max_edges`] edges are already in the graph.
    EdgesFull,
    /// No node with this index.
    UnknownNode(usize),
    /// An edge from a node to itself.
    SelfLoop(usize),
    /// A location or covariance has a NaN or infinite component.
    NotFinite,
    /// The covariance of an edge is not symmetric positive definite.
    NotPositiveDefinite,
    /// The normal equations are singular: some node is not connected to node 0 by active edges.
    Singular,
}

impl std::fmt::Display for GraphError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GraphError::NodesFull => write!(f, "the pose graph is full (max_nodes)"),
            GraphError::EdgesFull => write!(f, "the pose graph has no room for edges (max_edges)"),
            GraphError::UnknownNode(i) => write!(f, "no node {i} in the pose graph"),
            GraphError::SelfLoop(i) => write!(f, "an edge from node {i} to itself"),
            GraphError::NotFinite => write!(f, "a location or covariance is not finite"),
            GraphError::NotPositiveDefinite => {
                write!(f, "an edge covariance is not symmetric positive definite")
            }
            GraphError::Singular => write!(
                f,
                "singular pose graph: a node is not connected to node 0 by active edges"
            ),
        }
    }
}

impl std::error::Error for GraphError {}

/// Outcome of one [`PoseGraph::optimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizeReport {
    /// Linearisations performed (count), accepted or rejected steps alike.
    pub iterations: u32,
    /// Cost `Σ ρ(rᵀ Ω r)` over the active edges before the first step (dimensionless; the χ² of
    /// the graph with `robust_kernel = 0`).
    pub initial_cost: f64,
    /// The same cost at the returned estimate (dimensionless).
    pub final_cost: f64,
    /// Whether a convergence test was met before [`PoseGraphConfig::max_iterations`].
    pub converged: bool,
}

/// An SE(2) pose graph with a fixed capacity. See the [module documentation](self).
#[derive(Debug, Clone)]
pub struct PoseGraph {
    config: PoseGraphConfig,
    nodes: Vec<Pose2>,
    backup: Vec<Pose2>,
    edges: Vec<Edge>,
    /// The normal matrix on the structure of its factor, then the factor.
    chol: BlockCholesky,
    /// Right-hand side `b` of `H δ = −b` (node blocks); a unit vector for the covariances.
    b: Vec<f64>,
    /// The step, or a column of `H⁻¹`.
    dx: Vec<f64>,
    /// Whether `chol` holds the order and structure of the current active edges.
    analysed: bool,
    /// Whether `chol` holds the undamped factor at the current estimate (for the covariances).
    factored: bool,
}

/// Residual `r` of an edge (module documentation) at nodes `xi`, `xj`.
#[inline]
pub fn edge_residual(xi: &Pose2, xj: &Pose2, z: &Pose2) -> Vector3<f64> {
    let e = z.inverse().compose(&xi.between(xj));
    Vector3::new(e.x, e.y, wrap_angle(e.phi))
}

/// Residual and its Jacobians `(r, ∂r/∂δ_i, ∂r/∂δ_j)` under right perturbations
/// `x_i ← x_i ⊕ δ_i`, `x_j ← x_j ⊕ δ_j` (module documentation).
#[inline]
pub fn edge_jacobians(
    xi: &Pose2,
    xj: &Pose2,
    z: &Pose2,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let xij = xi.between(xj);
    let e = z.inverse().compose(&xij);
    let r = Vector3::new(e.x, e.y, wrap_angle(e.phi));
    let jj = rot3(e.phi);
    let k = Matrix3::new(1.0, 0.0, -xij.y, 0.0, 1.0, xij.x, 0.0, 0.0, 1.0);
    let ji = -(rot3(-z.phi) * k);
    (r, ji, jj)
}

/// Jacobians of the residual `r = ⊖(z ⊕ d_z) ⊕ x_ij ⊕ d_ij` with respect to `d_ij` and `d_z`
/// at `d = 0`, given `e = ⊖z ⊕ x_ij`: `(R3(e_φ), −[[1, 0, −e_y], [0, 1, e_x], [0, 0, 1]])`.
#[inline]
fn innovation_jacobians(e: &Pose2) -> (Matrix3<f64>, Matrix3<f64>) {
    (
        rot3(e.phi),
        -Matrix3::new(1.0, 0.0, -e.y, 0.0, 1.0, e.x, 0.0, 0.0, 1.0),
    )
}

impl PoseGraph {
    /// A new empty graph; every buffer is allocated here.
    pub fn new(config: PoseGraphConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let nv = 3 * (config.max_nodes - 1);
        Ok(PoseGraph {
            nodes: Vec::with_capacity(config.max_nodes),
            backup: Vec::with_capacity(config.max_nodes),
            edges: Vec::with_capacity(config.max_edges),
            chol: BlockCholesky::new(config.max_nodes - 1),
            b: vec![0.0; nv],
            dx: vec![0.0; nv],
            analysed: false,
            factored: false,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PoseGraphConfig {
        &self.config
    }

    /// Adds a node at the initial estimate `initial` (`x_W,B`: m, m, rad) and returns its index.
    /// Node 0 is the gauge and never moves.
    pub fn add_node(&mut self, initial: Pose2) -> Result<usize, GraphError> {
        self.factored = false;
        self.analysed = false;
        if !initial.is_finite() {
            return Err(GraphError::NotFinite);
        }
        if self.nodes.len() == self.config.max_nodes {
            return Err(GraphError::NodesFull);
        }
        self.nodes
            .push(Pose2::new(initial.x, initial.y, initial.phi));
        Ok(self.nodes.len() - 1)
    }

    /// Adds the constraint "`x_from,to = measurement ⊕ d`, `d ~ N(0, covariance)`" and returns
    /// its index. `covariance` is the SPmodel (differential) covariance of `d`, in the frame of
    /// the `to` node seen from `from` (m², m·rad, rad²). The edge starts active.
    pub fn add_edge(
        &mut self,
        from: usize,
        to: usize,
        measurement: Pose2,
        covariance: &Matrix3<f64>,
        kind: EdgeKind,
    ) -> Result<usize, GraphError> {
        self.factored = false;
        self.analysed = false;
        for i in [from, to] {
            if i >= self.nodes.len() {
                return Err(GraphError::UnknownNode(i));
            }
        }
        if from == to {
            return Err(GraphError::SelfLoop(from));
        }
        if !measurement.is_finite() || covariance.iter().any(|v| !v.is_finite()) {
            return Err(GraphError::NotFinite);
        }
        let information = information_of(covariance)?;
        if self.edges.len() == self.config.max_edges {
            return Err(GraphError::EdgesFull);
        }
        self.edges.push(Edge {
            from,
            to,
            measurement: Pose2::new(measurement.x, measurement.y, measurement.phi),
            information,
            kind,
            active: true,
        });
        Ok(self.edges.len() - 1)
    }

    /// The estimate of node `i` (`x_W,B_i`: m, m, rad). Panics if `i >= self.len()`.
    pub fn node(&self, i: usize) -> Pose2 {
        self.nodes[i]
    }

    /// All node estimates, in index order.
    pub fn nodes(&self) -> &[Pose2] {
        &self.nodes
    }

    /// Replaces the estimate of node `i` (m, m, rad), e.g. to re-initialise the graph. Node 0 is
    /// the gauge: moving it moves the frame the graph is expressed in.
    pub fn set_node(&mut self, i: usize, pose: Pose2) -> Result<(), GraphError> {
        self.factored = false;
        if i >= self.nodes.len() {
            return Err(GraphError::UnknownNode(i));
        }
        if !pose.is_finite() {
            return Err(GraphError::NotFinite);
        }
        self.nodes[i] = Pose2::new(pose.x, pose.y, pose.phi);
        Ok(())
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the graph has no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// All edges, in index order.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// `rᵀ Ω r` of edge `e` at the current estimate (dimensionless; χ²₃-distributed for a correct
    /// edge at the true locations), active or not. Panics if `e >= self.edges().len()`.
    pub fn edge_chi2(&self, e: usize) -> f64 {
        let edge = &self.edges[e];
        let r = edge_residual(
            &self.nodes[edge.from],
            &self.nodes[edge.to],
            &edge.measurement,
        );
        r.dot(&(edge.information * r))
    }

    /// Includes edge `e` in, or excludes it from, the optimisation. An unknown index is ignored.
    pub fn set_edge_active(&mut self, e: usize, active: bool) {
        self.factored = false;
        self.analysed = false;
        if let Some(edge) = self.edges.get_mut(e) {
            edge.active = active;
        }
    }

    /// Removes every node and edge; the capacity is kept.
    pub fn clear(&mut self) {
        self.factored = false;
        self.analysed = false;
        self.nodes.clear();
        self.edges.clear();
    }

    /// The cost `Σ ρ(rᵀ Ω r)` of the active edges at the current estimate (dimensionless).
    pub fn cost(&self) -> f64 {
        self.edges
            .iter()
            .enumerate()
            .filter(|(_, e)| e.active)
            .map(|(k, e)| self.rho(e.kind, self.edge_chi2(k)))
            .sum()
    }

    /// Whether the robust kernel applies to an edge of this kind.
    #[inline]
    fn robust(&self, kind: EdgeKind) -> bool {
        self.config.robust_kernel > 0.0 && (kind == EdgeKind::Loop || self.config.robust_sequential)
    }

    /// The kernel `ρ(s)` of an edge with `s = rᵀ Ω r`.
    #[inline]
    fn rho(&self, kind: EdgeKind, s: f64) -> f64 {
        if self.robust(kind) {
            let c2 = self.config.robust_kernel * self.config.robust_kernel;
            c2 * (s / c2).ln_1p()
        } else {
            s
        }
    }

    /// The IRLS weight `ρ'(s)`.
    #[inline]
    fn weight(&self, kind: EdgeKind, s: f64) -> f64 {
        if self.robust(kind) {
            let c2 = self.config.robust_kernel * self.config.robust_kernel;
            1.0 / (1.0 + s / c2)
        } else {
            1.0
        }
    }

    /// Minimises the cost over nodes `1..len()` (node 0 fixed) by Gauss–Newton with
    /// Levenberg–Marquardt damping and IRLS weights. A step that does not decrease the cost is
    /// rejected and the damping raised. On [`GraphError::Singular`] the nodes keep the last
    /// accepted step (the graph is unchanged when the structure is the cause, found at the first
    /// factorisation).
    pub fn optimize(&mut self) -> Result<OptimizeReport, GraphError> {
        self.factored = false;
        let n = self.nodes.len();
        let cost0 = self.cost();
        let mut report = OptimizeReport {
            iterations: 0,
            initial_cost: cost0,
            final_cost: cost0,
            converged: true,
        };
        if n <= 1 {
            return Ok(report);
        }
        if !cost0.is_finite() {
            return Err(GraphError::NotFinite);
        }
        let nv = 3 * (n - 1);
        self.analyse();
        let mut cost = cost0;
        let mut lambda = 0.0_f64;
        report.converged = false;
        while report.iterations < self.config.max_iterations {
            report.iterations += 1;
            self.linearise(nv);
            if lambda > 0.0 {
                self.chol.damp(lambda);
            }
            self.factor()?;
            self.solve(nv);
            let step = self.dx[..nv].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            if !step.is_finite() {
                return Err(GraphError::Singular);
            }
            self.backup.clear();
            self.backup.extend_from_slice(&self.nodes);
            for k in 1..n {
                let o = 3 * (k - 1);
                let d = Pose2::new(self.dx[o], self.dx[o + 1], self.dx[o + 2]);
                self.nodes[k] = self.nodes[k].compose(&d);
            }
            let new_cost = self.cost();
            if new_cost.is_finite() && new_cost <= cost {
                let decrease = cost - new_cost;
                cost = new_cost;
                lambda = if lambda < 1e-6 { 0.0 } else { lambda / 10.0 };
                if step < self.config.tolerance || decrease <= self.config.tolerance * cost {
                    report.converged = true;
                    break;
                }
            } else {
                self.nodes.copy_from_slice(&self.backup);
                if step < self.config.tolerance || lambda > 1e10 {
                    // No descent left at this resolution: a minimum.
                    report.converged = true;
                    break;
                }
                lambda = if lambda == 0.0 { 1e-4 } else { lambda * 10.0 };
            }
        }
        report.final_cost = cost;
        Ok(report)
    }

    /// SPmodel covariance of the relative location `x_ij = ⊖x_i ⊕ x_j` at the current estimate
    /// (m², m·rad, rad²; the perturbation `d` of `x_ij ⊕ d`, in frame `j`), from the Laplace
    /// approximation `Σ = H⁻¹` of the cost at the current estimate (the Gauss–Newton normal
    /// matrix with the IRLS weights, node 0 fixed). With `i = 0` it is the covariance of node
    /// `j` in the gauge frame. First-order: with `e = 0` the Jacobians of the residual of the
    /// edge `z = x_ij` give `d ≈ ∂r/∂δ_i δ_i + δ_j`, so `C = [J_i I] Σ_ij,ij [J_i I]ᵀ`.
    ///
    /// The normal matrix is factored on the first call after a change of the graph (as one
    /// iteration of [`Self::optimize`]); each call then solves for six columns of `H⁻¹`, each
    /// in time linear in the factor's blocks. Exact up to rounding. Allocates nothing.
    pub fn relative_covariance(&mut self, i: usize, j: usize) -> Result<Matrix3<f64>, GraphError> {
        for k in [i, j] {
            if k >= self.nodes.len() {
                return Err(GraphError::UnknownNode(k));
            }
        }
        if i == j {
            return Ok(Matrix3::zeros());
        }
        let nv = 3 * (self.nodes.len() - 1);
        if !self.factored {
            self.analyse();
            self.linearise(nv);
            self.factor()?;
            self.factored = true;
        }
        // Variable indices of δ_i and δ_j (node 0 has none) and the 6×6 block of H⁻¹.
        let var = |k: usize, a: usize| (k > 0).then(|| 3 * (k - 1) + a);
        let mut idx = [None; 6];
        for a in 0..3 {
            idx[a] = var(i, a);
            idx[3 + a] = var(j, a);
        }
        let mut sigma = Matrix6::zeros();
        for (c, col) in idx.iter().enumerate() {
            let Some(col) = *col else { continue };
            self.b[..nv].fill(0.0);
            self.b[col] = 1.0;
            self.chol.solve(&self.b[..nv], &mut self.dx[..nv]);
            for (r, row) in idx.iter().enumerate() {
                if let Some(row) = *row {
                    sigma[(r, c)] = self.dx[row];
                }
            }
        }
        let sigma = (sigma + sigma.transpose()) * 0.5;
        let (xi, xj) = (self.nodes[i], self.nodes[j]);
        let (_, ji, jj) = edge_jacobians(&xi, &xj, &xi.between(&xj));
        let mut jac = Matrix3x6::zeros();
        jac.fixed_view_mut::<3, 3>(0, 0).copy_from(&ji);
        jac.fixed_view_mut::<3, 3>(0, 3).copy_from(&jj);
        let c = jac * sigma * jac.transpose();
        Ok((c + c.transpose()) * 0.5)
    }

    /// Squared Mahalanobis distance of a candidate edge `i → j` (measurement `z = x_ij`, SPmodel
    /// covariance `covariance`, as for [`Self::add_edge`]) against the current estimate and its
    /// uncertainty: `rᵀ S⁻¹ r` with `r` the edge residual and
    /// `S = R3(e_φ) C_ij R3(e_φ)ᵀ + J_z C_z J_zᵀ`, `C_ij` from [`Self::relative_covariance`] and
    /// `J_z = ∂r/∂d_z = −[[1, 0, −e_y], [0, 1, e_x], [0, 0, 1]]` (`r = ⊖d_z ⊕ e ⊕ d_ij`).
    /// χ²₃-distributed for a correct candidate. Unlike [`Self::edge_chi2`] of an added edge, it
    /// accounts for the drift the graph allows between `i` and `j`, so it can gate loop
    /// candidates before they enter the graph: a lone loop edge is absorbed by the sequential
    /// edges once added, whatever its error. Allocates nothing.
    pub fn innovation_chi2(
        &mut self,
        i: usize,
        j: usize,
        measurement: &Pose2,
        covariance: &Matrix3<f64>,
    ) -> Result<f64, GraphError> {
        if !measurement.is_finite() || covariance.iter().any(|v| !v.is_finite()) {
            return Err(GraphError::NotFinite);
        }
        information_of(covariance)?;
        let cij = self.relative_covariance(i, j)?;
        let (xi, xj) = (self.nodes[i], self.nodes[j]);
        let e = measurement.inverse().compose(&xi.between(&xj));
        let r = Vector3::new(e.x, e.y, wrap_angle(e.phi));
        let (jr, jz) = innovation_jacobians(&e);
        let s = jr * cij * jr.transpose() + jz * covariance * jz.transpose();
        let s = (s + s.transpose()) * 0.5;
        let chol = s.cholesky().ok_or(GraphError::NotPositiveDefinite)?;
        Ok(r.dot(&chol.solve(&r)))
    }

    /// Orders the free nodes and lays out the factor's structure from the active edges, when
    /// they changed since the last analysis.
    fn analyse(&mut self) {
        if self.analysed {
            return;
        }
        let n = self.nodes.len().saturating_sub(1);
        let pairs = self
            .edges
            .iter()
            .filter(|e| e.active && e.from != 0 && e.to != 0)
            .map(|e| (e.from - 1, e.to - 1));
        self.chol.analyse(n, pairs);
        self.analysed = true;
    }

    /// Builds the weighted normal equations `H δ = −b` at the current estimate.
    fn linearise(&mut self, nv: usize) {
        self.chol.clear();
        self.b[..nv].fill(0.0);
        for k in 0..self.edges.len() {
            let e = self.edges[k];
            if !e.active {
                continue;
            }
            let (r, ji, jj) =
                edge_jacobians(&self.nodes[e.from], &self.nodes[e.to], &e.measurement);
            let w = self.weight(e.kind, r.dot(&(e.information * r)));
            let om = e.information * w;
            let omr = om * r;
            let ji_t_om = ji.transpose() * om;
            let jj_t_om = jj.transpose() * om;
            if e.from != 0 {
                let p = e.from - 1;
                self.chol.add(p, p, &(ji_t_om * ji));
                self.add_rhs(p, &(ji.transpose() * omr));
            }
            if e.to != 0 {
                let q = e.to - 1;
                self.chol.add(q, q, &(jj_t_om * jj));
                self.add_rhs(q, &(jj.transpose() * omr));
            }
            if e.from != 0 && e.to != 0 {
                self.chol.add(e.from - 1, e.to - 1, &(ji_t_om * jj));
            }
        }
    }

    #[inline]
    fn add_rhs(&mut self, p: usize, v: &Vector3<f64>) {
        for a in 0..3 {
            self.b[3 * p + a] += v[a];
        }
    }

    /// Factors the normal matrix in place ([`cholesky`]).
    fn factor(&mut self) -> Result<(), GraphError> {
        self.chol.factor().map_err(|_| GraphError::Singular)
    }

    /// Solves `H δ = −b` into `dx` with the factor.
    fn solve(&mut self, nv: usize) {
        self.chol.solve(&self.b[..nv], &mut self.dx[..nv]);
        for v in &mut self.dx[..nv] {
            *v = -*v;
        }
    }
}

/// `Ω = C⁻¹` of a symmetric positive-definite `C` (asymmetry up to 1e-9 of the diagonal scale
/// is rounding and is averaged out).
fn information_of(c: &Matrix3<f64>) -> Result<Matrix3<f64>, GraphError> {
    let scale = c[(0, 0)].abs() + c[(1, 1)].abs() + c[(2, 2)].abs();
    let asym = (c - c.transpose()).abs().max();
    if scale.is_nan() || scale <= 0.0 || asym > 1e-9 * scale {
        return Err(GraphError::NotPositiveDefinite);
    }
    let sym = (c + c.transpose()) * 0.5;
    let chol = sym.cholesky().ok_or(GraphError::NotPositiveDefinite)?;
    let info = chol.inverse();
    let info = (info + info.transpose()) * 0.5;
    if info.iter().any(|v| !v.is_finite()) {
        return Err(GraphError::NotPositiveDefinite);
    }
    Ok(info)
}

#[cfg(test)]
mod tests;
