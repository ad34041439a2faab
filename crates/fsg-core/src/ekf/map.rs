//! The stochastic map (Smith, Self and Cheeseman; SPmap of Castellanos et al., §10.2): the robot
//! location and `n` segment locations in W with the covariance `P` of the stacked perturbation
//! `p = [d_R; p_F1; …; p_Fn]` (size `3 + 2n`).
//!
//! `P` is stored row-major in one flat buffer with a fixed row stride `3 + 2·capacity`, allocated
//! once; the active block is the leading `(3 + 2n) × (3 + 2n)`. It is kept exactly symmetric.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, SMatrix};

use super::pairing::new_feature_jacobian;
use crate::frontend::segment::Segment;
use crate::geometry::{spmodel_jacobian, Pose2};

/// Validation state of a map feature (§10, optional policy of [`super::FeatureValidation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeatureStatus {
    /// Seen once or a few times; pruned if not confirmed in time (only with validation on).
    Tentative,
    /// Re-observed often enough, or validation is off (the paper's behaviour).
    Confirmed,
}

/// A segment feature of the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapFeature {
    /// Stable identifier, unique over the map's lifetime (indices change when features are pruned).
    pub id: u64,
    /// Location estimate `x̂_WF`: origin on the line, x along it, free space on the left (m, rad).
    pub location: Pose2,
    /// First endpoint's abscissa on F's x-axis (m).
    pub s_min: f64,
    /// Second endpoint's abscissa on F's x-axis (m), `≥ s_min`.
    pub s_max: f64,
    /// Times the feature was paired with an observation (the first sighting not counted).
    pub matches: u32,
    /// EKF update count (see [`super::EkfSlam::steps`]) when the feature was added.
    pub created_step: u64,
    /// EKF update count at the last pairing (equal to `created_step` before one).
    pub last_matched_step: u64,
    /// Validation state.
    pub status: FeatureStatus,
    /// EKF updates in which the feature was in view but not paired (count; see
    /// [`super::EkfConfig::prune_missed_after`]).
    pub missed: u32,
}

impl MapFeature {
    /// The feature as a [`Segment`] in W with its marginal covariance `cov` (m², m·rad, rad²).
    pub fn to_segment(&self, cov: Matrix2<f64>) -> Segment {
        Segment {
            location: self.location,
            covariance: cov,
            s_min: self.s_min,
            s_max: self.s_max,
            points: 0,
            first_beam: 0,
            last_beam: 0,
        }
    }
}

/// Robot and features with their joint perturbation covariance (§10.2).
#[derive(Debug, Clone)]
pub struct StochasticMap {
    robot: Pose2,
    features: Vec<MapFeature>,
    p: Vec<f64>,
    stride: usize,
    capacity: usize,
    next_id: u64,
}

/// Index of feature `j`'s first perturbation component (`d_y`) in `p`.
#[inline]
pub const fn feature_index(j: usize) -> usize {
    3 + 2 * j
}

impl StochasticMap {
    /// A map with room for `capacity` features, the robot at `robot` with the differential
    /// covariance `robot_cov` (m², m·rad, rad²). W is the robot's initial frame, so the usual
    /// start is the identity with a zero covariance.
    pub fn new(capacity: usize, robot: Pose2, robot_cov: &Matrix3<f64>) -> Self {
        let stride = 3 + 2 * capacity;
        let mut m = StochasticMap {
            robot,
            features: Vec::with_capacity(capacity),
            p: vec![0.0; stride * stride],
            stride,
            capacity,
            next_id: 0,
        };
        m.set_block(0, 0, robot_cov);
        m
    }

    /// The robot location estimate `x̂_WR` (m, rad).
    #[inline]
    pub fn robot(&self) -> Pose2 {
        self.robot
    }

    /// The robot's differential covariance `P_RR` (m², m·rad, rad²), in the robot frame.
    #[inline]
    pub fn robot_covariance(&self) -> Matrix3<f64> {
        self.block(0, 0)
    }

    /// Number of features `n`.
    #[inline]
    pub fn len(&self) -> usize {
        self.features.len()
    }

    /// True when the map has no feature.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }

    /// Maximum number of features.
    #[inline]
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Active state dimension `3 + 2n`.
    #[inline]
    pub fn dim(&self) -> usize {
        3 + 2 * self.features.len()
    }

    /// The features, in state order.
    #[inline]
    pub fn features(&self) -> &[MapFeature] {
        &self.features
    }

    /// Feature `j`.
    #[inline]
    pub fn feature(&self, j: usize) -> &MapFeature {
        &self.features[j]
    }

    /// Feature `j`'s marginal covariance of `(d_y, d_φ)` (m², m·rad, rad²).
    #[inline]
    pub fn feature_covariance(&self, j: usize) -> Matrix2<f64> {
        let k = feature_index(j);
        self.block(k, k)
    }

    /// Feature `j` as a [`Segment`] in W with its marginal covariance.
    pub fn feature_segment(&self, j: usize) -> Segment {
        self.features[j].to_segment(self.feature_covariance(j))
    }

    /// Element `(r, c)` of `P` (units of the perturbation components).
    #[inline]
    pub fn covariance(&self, r: usize, c: usize) -> f64 {
        self.p[r * self.stride + c]
    }

    /// The active `P` copied into a row-major `dim × dim` slice (for tests and exporters).
    pub fn copy_covariance_into(&self, out: &mut [f64]) {
        let n = self.dim();
        for r in 0..n {
            out[r * n..(r + 1) * n].copy_from_slice(&self.p[r * self.stride..r * self.stride + n]);
        }
    }

    /// The `R × C` block of `P` at `(r0, c0)`.
    #[inline]
    pub(crate) fn block<const R: usize, const C: usize>(
        &self,
        r0: usize,
        c0: usize,
    ) -> SMatrix<f64, R, C> {
        SMatrix::<f64, R, C>::from_fn(|i, j| self.p[(r0 + i) * self.stride + c0 + j])
    }

    /// Writes `m` at `(r0, c0)` and its transpose at `(c0, r0)`.
    #[inline]
    fn set_block<const R: usize, const C: usize>(
        &mut self,
        r0: usize,
        c0: usize,
        m: &SMatrix<f64, R, C>,
    ) {
        for i in 0..R {
            for j in 0..C {
                self.p[(r0 + i) * self.stride + c0 + j] = m[(i, j)];
                self.p[(c0 + j) * self.stride + r0 + i] = m[(i, j)];
            }
        }
    }

    /// Replaces the robot block `P_RR` (m², m·rad, rad²) by `cov`, leaving its correlations with
    /// the features as they are. `P` stays positive semi-definite when `cov − P_RR` is
    /// (extra process noise) or when `cov` is a value `P_RR` had with the same correlations.
    pub(crate) fn set_robot_covariance(&mut self, cov: &Matrix3<f64>) {
        self.set_block(0, 0, cov);
    }

    /// Raw row-major storage and its stride (for the update kernels).
    #[inline]
    pub(crate) fn raw_mut(&mut self) -> (&mut [f64], usize) {
        (&mut self.p, self.stride)
    }

    /// Raw row-major storage and its stride.
    #[inline]
    pub(crate) fn raw(&self) -> (&[f64], usize) {
        (&self.p, self.stride)
    }

    /// Mutable robot estimate.
    #[inline]
    pub(crate) fn robot_mut(&mut self) -> &mut Pose2 {
        &mut self.robot
    }

    /// Mutable features.
    #[inline]
    pub(crate) fn features_mut(&mut self) -> &mut [MapFeature] {
        &mut self.features
    }

    /// Prediction (§10.3): `x̂_WR ← x̂_WR ⊕ u`, `F = J(⊖u)`, `P_RR ← F P_RR Fᵀ + Q_d`,
    /// `P_RF ← F P_RF`. `q_d` is the SPmodel differential covariance of the displacement, i.e.
    /// of `d_odo` in `x_true = û ⊕ d_odo` (see [`crate::geometry::additive_to_differential`] for
    /// an additive covariance). O(n).
    pub fn predict(&mut self, u: &Pose2, q_d: &Matrix3<f64>) {
        let f = spmodel_jacobian(&u.inverse());
        self.robot = self.robot.compose(u);
        let n = self.dim();
        let s = self.stride;
        let prr: Matrix3<f64> = self.block(0, 0);
        let mut new_rr = f * prr * f.transpose() + q_d;
        crate::geometry::symmetrize3(&mut new_rr);
        for c in 3..n {
            let col = nalgebra::Vector3::new(self.p[c], self.p[s + c], self.p[2 * s + c]);
            let v = f * col;
            for r in 0..3 {
                self.p[r * s + c] = v[r];
                self.p[c * s + r] = v[r];
            }
        }
        self.set_block(0, 0, &new_rr);
    }

    /// Adds the observed segment `obs` (robot frame) as a new feature (§10.7):
    /// `x̂_WE = x̂_WR ⊕ x̂_RE`, `P_EE = A P_RR Aᵀ + C_E`, `P_EX = A P_RX`, `A = B J(x̂_ER)`.
    /// Returns the new feature's index, or `None` when the map is full. O(n).
    pub fn augment(&mut self, obs: &Segment, step: u64, status: FeatureStatus) -> Option<usize> {
        if self.features.len() == self.capacity {
            return None;
        }
        let a: Matrix2x3<f64> = new_feature_jacobian(&obs.location);
        let n = self.dim();
        let s = self.stride;
        let k = n; // the new feature's d_y index
        for c in 0..n {
            let col = nalgebra::Vector3::new(self.p[c], self.p[s + c], self.p[2 * s + c]);
            let v = a * col;
            for r in 0..2 {
                self.p[(k + r) * s + c] = v[r];
                self.p[c * s + k + r] = v[r];
            }
        }
        let prr: Matrix3<f64> = self.block(0, 0);
        let mut pee = a * prr * a.transpose() + obs.covariance;
        pee[(0, 1)] = 0.5 * (pee[(0, 1)] + pee[(1, 0)]);
        pee[(1, 0)] = pee[(0, 1)];
        self.set_block(k, k, &pee);
        self.features.push(MapFeature {
            id: self.next_id,
            location: self.robot.compose(&obs.location),
            s_min: obs.s_min,
            s_max: obs.s_max,
            matches: 0,
            created_step: step,
            last_matched_step: step,
            status,
            missed: 0,
        });
        self.next_id += 1;
        Some(self.features.len() - 1)
    }

    /// Empties the map and puts the robot at the origin with zero uncertainty: the start of a
    /// new local map, whose base frame is the robot's pose now (hierarchical SLAM, Estrada,
    /// Neira and Tardós 2005). Feature ids go on from the previous map's. O(n²).
    pub fn restart(&mut self) {
        let (n, s) = (self.dim(), self.stride);
        for r in 0..n {
            self.p[r * s..r * s + n].fill(0.0);
        }
        self.features.clear();
        self.robot = Pose2::IDENTITY;
    }

    /// Removes feature `j` by marginalisation (deleting its rows and columns, exact for a
    /// Gaussian). The last feature moves into slot `j` (so indices change, ids do not). O(n).
    pub fn remove_feature(&mut self, j: usize) {
        let last = self.features.len() - 1;
        let s = self.stride;
        if j != last {
            let (kj, kl) = (feature_index(j), feature_index(last));
            let n = self.dim();
            // Rows: copy the last feature's rows into j's (columns permuted below).
            for t in 0..2 {
                self.p
                    .copy_within((kl + t) * s..(kl + t) * s + n, (kj + t) * s);
            }
            // Columns: copy column kl+t into kj+t for every row.
            for r in 0..n {
                for t in 0..2 {
                    self.p[r * s + kj + t] = self.p[r * s + kl + t];
                }
            }
            // The 2×2 diagonal block of the moved feature: row kj+t now holds row kl+t with its
            // columns permuted; its element (kl, kl) was moved to (kj, kl) then to (kj, kj). ✓
            self.features[j] = self.features[last];
        }
        self.features.pop();
        // Clear the vacated rows/columns so that a later augmentation starts clean.
        let k = feature_index(last);
        let n = k + 2;
        for t in 0..2 {
            for c in 0..n {
                self.p[(k + t) * s + c] = 0.0;
                self.p[c * s + k + t] = 0.0;
            }
        }
    }
}
