//! Data association: individual compatibility and JCBB (Neira & Tardós 2001, §11).
//!
//! Individual compatibility (IC) of observation `E_i` with feature `F_j`: anti-parallel pairs and
//! pairs whose extents do not overlap (with a tolerance) are rejected outright; the others must
//! pass `D²_ij = hᵀ S⁻¹ h < χ²_{2,α}` with `S = H P Hᵀ + G C_E Gᵀ`. At most `max_candidates`
//! candidates per observation are kept, those with the smallest `D²`.
//!
//! JCBB searches the interpretation tree depth first, candidates in ascending `D²` before the
//! "unpaired" (star) branch, and keeps the hypothesis with the most pairings, ties broken by the
//! smaller joint `D²_H` (§14 point 9). The joint distance is computed incrementally with the
//! Cholesky factor of `C_H` kept as a stack, one block row per tree level (§11):
//! `D²_{H,i} = D²_{H,i−1} + νᵀ Σ_s⁻¹ ν`, which costs O(p²) per node for p pairings.
//!
//! Bound: a branch is explored only if it can still beat the best hypothesis: its pairings plus
//! the number of later observations with at least one candidate must exceed the best's pairings,
//! or equal them with a smaller `D²` so far (`D²` only grows along a path). This is the Zaragoza
//! `≥` bound, tightened by the tie-break.
//!
//! Work bound: every node (a joint-compatibility test or a star step) counts against a node
//! budget; when it is spent the search stops and returns the best hypothesis found so far.
//! Because candidates are tried in ascending `D²`, the first leaf reached is the greedy,
//! jointly compatible nearest-neighbour hypothesis, so an exhausted budget degrades to that.
//!
//! Several observations may pair with the same feature (a wall split by an occluder gives two
//! observed pieces of one map segment); the joint test decides whether that is consistent.

use nalgebra::{Matrix2, Vector2};

use super::map::{feature_index, StochasticMap};
use super::pairing::Pairing;
use crate::chi2::Chi2Table;

/// An individually compatible pairing of one observation with one feature.
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    /// Index of the map feature.
    pub feature: usize,
    /// Squared Mahalanobis distance `D² = hᵀ S⁻¹ h` (dimensionless).
    pub d2: f64,
    /// The linearised pairing.
    pub pairing: Pairing,
    /// Innovation covariance `S = H P Hᵀ + G C_E Gᵀ` (m², m·rad, rad²).
    pub s: Matrix2<f64>,
    /// Observation part `G C_E Gᵀ` of `S`.
    pub r: Matrix2<f64>,
}

impl Candidate {
    const EMPTY: Candidate = Candidate {
        feature: usize::MAX,
        d2: f64::INFINITY,
        pairing: Pairing {
            h: Vector2::new(0.0, 0.0),
            h_r: nalgebra::Matrix2x3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            h_f: Matrix2::new(0.0, 0.0, 0.0, 0.0),
            g: Matrix2::new(0.0, 0.0, 0.0, 0.0),
            x_fe: crate::geometry::Pose2::IDENTITY,
        },
        s: Matrix2::new(0.0, 0.0, 0.0, 0.0),
        r: Matrix2::new(0.0, 0.0, 0.0, 0.0),
    };
}

/// `H_a P H_bᵀ` for two pairings `a` (feature `fa`) and `b` (feature `fb`): the 2×2
/// cross-covariance of their innovations through the robot and the two features.
#[inline]
pub(crate) fn cross_cov(map: &StochasticMap, a: &Candidate, b: &Candidate) -> Matrix2<f64> {
    let (ka, kb) = (feature_index(a.feature), feature_index(b.feature));
    let prr: nalgebra::Matrix3<f64> = map.block(0, 0);
    let prb: nalgebra::Matrix3x2<f64> = map.block(0, kb);
    let par: nalgebra::Matrix2x3<f64> = map.block(ka, 0);
    let pab: Matrix2<f64> = map.block(ka, kb);
    let (ha, hb) = (&a.pairing, &b.pairing);
    ha.h_r * prr * hb.h_r.transpose()
        + ha.h_r * prb * hb.h_f.transpose()
        + ha.h_f * par * hb.h_r.transpose()
        + ha.h_f * pab * hb.h_f.transpose()
}

/// Preallocated IC table and JCBB search state.
#[derive(Debug, Clone)]
pub struct Association {
    max_obs: usize,
    max_cand: usize,
    /// `cands[i * max_cand + c]`, sorted by ascending `D²` for each observation.
    cands: Vec<Candidate>,
    counts: Vec<usize>,
    m: usize,
    /// Suffix counts: observations in `i..m` with at least one candidate.
    remaining: Vec<usize>,
    /// Lower-triangular Cholesky factor of `C_H` along the current path, row-major, stride 2·max_obs.
    l: Vec<f64>,
    /// Whitened innovation `L⁻¹ h_H` along the current path.
    y: Vec<f64>,
    /// Current path: `(observation, candidate slot)` per pairing.
    path: Vec<(usize, usize)>,
    path_len: usize,
    /// Best hypothesis: candidate slot per observation (`usize::MAX` = unpaired).
    best: Vec<usize>,
    current: Vec<usize>,
    best_pairs: usize,
    best_d2: f64,
    nodes: u64,
    budget: u64,
    exhausted: bool,
}

impl Association {
    /// Buffers for up to `max_obs` observations with `max_cand` candidates each.
    pub fn new(max_obs: usize, max_cand: usize, budget: u64) -> Self {
        let z = 2 * max_obs;
        Association {
            max_obs,
            max_cand,
            cands: vec![Candidate::EMPTY; max_obs * max_cand],
            counts: vec![0; max_obs],
            m: 0,
            remaining: vec![0; max_obs + 1],
            l: vec![0.0; z * z],
            y: vec![0.0; z],
            path: vec![(0, 0); max_obs],
            path_len: 0,
            best: vec![usize::MAX; max_obs],
            current: vec![usize::MAX; max_obs],
            best_pairs: 0,
            best_d2: f64::INFINITY,
            nodes: 0,
            budget,
            exhausted: false,
        }
    }

    /// Starts a new association round for `m ≤ max_obs` observations.
    pub(crate) fn reset(&mut self, m: usize) {
        debug_assert!(m <= self.max_obs);
        self.m = m;
        self.counts[..m].fill(0);
        self.best[..m].fill(usize::MAX);
        self.current[..m].fill(usize::MAX);
        self.best_pairs = 0;
        self.best_d2 = f64::INFINITY;
        self.nodes = 0;
        self.exhausted = false;
        self.path_len = 0;
    }

    /// Offers an individually compatible candidate for observation `i`, kept if among the
    /// `max_cand` smallest `D²` (insertion into a sorted fixed-size list).
    pub(crate) fn offer(&mut self, i: usize, cand: Candidate) {
        let base = i * self.max_cand;
        let n = self.counts[i];
        let slots = &mut self.cands[base..base + self.max_cand];
        let mut pos = n;
        while pos > 0 && slots[pos - 1].d2 > cand.d2 {
            pos -= 1;
        }
        if pos >= self.max_cand {
            return;
        }
        let end = if n < self.max_cand {
            n
        } else {
            self.max_cand - 1
        };
        let mut k = end;
        while k > pos {
            slots[k] = slots[k - 1];
            k -= 1;
        }
        slots[pos] = cand;
        if n < self.max_cand {
            self.counts[i] = n + 1;
        }
    }

    /// Number of IC candidates of observation `i`.
    pub fn candidate_count(&self, i: usize) -> usize {
        self.counts[i]
    }

    /// Candidate `c` of observation `i` (ascending `D²`).
    pub fn candidate(&self, i: usize, c: usize) -> &Candidate {
        &self.cands[i * self.max_cand + c]
    }

    /// The chosen feature of observation `i`, if paired.
    pub fn paired_feature(&self, i: usize) -> Option<usize> {
        let c = self.best[i];
        (c != usize::MAX).then(|| self.candidate(i, c).feature)
    }

    /// The chosen candidate of observation `i`, if paired.
    pub fn paired_candidate(&self, i: usize) -> Option<&Candidate> {
        let c = self.best[i];
        (c != usize::MAX).then(|| self.candidate(i, c))
    }

    /// Number of pairings of the chosen hypothesis.
    pub fn pairings(&self) -> usize {
        self.best_pairs
    }

    /// Joint `D²_H` of the chosen hypothesis (0 when empty).
    pub fn joint_d2(&self) -> f64 {
        if self.best_pairs == 0 {
            0.0
        } else {
            self.best_d2
        }
    }

    /// Nodes explored by the last search.
    pub fn nodes(&self) -> u64 {
        self.nodes
    }

    /// True when the last search stopped on its node budget.
    pub fn budget_exhausted(&self) -> bool {
        self.exhausted
    }

    /// Runs JCBB over the candidates offered since [`Self::reset`].
    pub(crate) fn search(&mut self, map: &StochasticMap, chi2: &Chi2Table) {
        let m = self.m;
        self.remaining[m] = 0;
        for i in (0..m).rev() {
            self.remaining[i] = self.remaining[i + 1] + usize::from(self.counts[i] > 0);
        }
        self.recurse(map, chi2, 0, 0.0);
    }

    #[inline]
    fn can_beat(&self, pairs: usize, d2: f64) -> bool {
        pairs > self.best_pairs || (pairs == self.best_pairs && d2 < self.best_d2)
    }

    fn recurse(&mut self, map: &StochasticMap, chi2: &Chi2Table, i: usize, d2: f64) {
        let np = self.path_len;
        if i == self.m {
            if self.can_beat(np, d2) {
                self.best_pairs = np;
                self.best_d2 = d2;
                self.best[..self.m].copy_from_slice(&self.current[..self.m]);
            }
            return;
        }
        let after = self.remaining[i + 1];
        for c in 0..self.counts[i] {
            if !self.can_beat(np + 1 + after, d2) {
                break;
            }
            if self.nodes >= self.budget {
                self.exhausted = true;
                return;
            }
            self.nodes += 1;
            if let Some(d2_new) = self.try_extend(map, chi2, i, c, d2) {
                if self.can_beat(np + 1 + after, d2_new) {
                    self.path[np] = (i, c);
                    self.path_len = np + 1;
                    self.current[i] = c;
                    self.recurse(map, chi2, i + 1, d2_new);
                    self.current[i] = usize::MAX;
                    self.path_len = np;
                }
            }
        }
        if self.can_beat(np + after, d2) {
            if self.nodes >= self.budget {
                self.exhausted = true;
                return;
            }
            self.nodes += 1;
            self.recurse(map, chi2, i + 1, d2);
        }
    }

    /// Joint compatibility of the current path extended with candidate `c` of observation `i`:
    /// writes the new block row of the Cholesky factor and the whitened innovation at level
    /// `path_len`, and returns the new `D²_H` if it passes the `χ²_{2(p+1), α}` gate.
    fn try_extend(
        &mut self,
        map: &StochasticMap,
        chi2: &Chi2Table,
        i: usize,
        c: usize,
        d2: f64,
    ) -> Option<f64> {
        let np = self.path_len;
        let z = 2 * self.max_obs;
        let q = 2 * np; // columns before the new block
        let a = self.cands[i * self.max_cand + c];
        let (r0, r1) = (q, q + 1);
        // c_kᵀ = H_a P H_bᵀ for every pairing b on the path: the new block row of C_H.
        for k in 0..np {
            let (ib, cb) = self.path[k];
            let b = &self.cands[ib * self.max_cand + cb];
            let x = cross_cov(map, &a, b);
            self.l[r0 * z + 2 * k] = x[(0, 0)];
            self.l[r0 * z + 2 * k + 1] = x[(0, 1)];
            self.l[r1 * z + 2 * k] = x[(1, 0)];
            self.l[r1 * z + 2 * k + 1] = x[(1, 1)];
        }
        // Forward substitution in place: row_t ← L⁻¹ c_t (the new rows of the factor).
        for r in [r0, r1] {
            for col in 0..q {
                let mut v = self.l[r * z + col];
                for s in 0..col {
                    v -= self.l[col * z + s] * self.l[r * z + s];
                }
                self.l[r * z + col] = v / self.l[col * z + col];
            }
        }
        let (mut s00, mut s01, mut s11) =
            (a.s[(0, 0)], 0.5 * (a.s[(0, 1)] + a.s[(1, 0)]), a.s[(1, 1)]);
        let (mut n0, mut n1) = (a.pairing.h[0], a.pairing.h[1]);
        for col in 0..q {
            let (w0, w1) = (self.l[r0 * z + col], self.l[r1 * z + col]);
            s00 -= w0 * w0;
            s01 -= w0 * w1;
            s11 -= w1 * w1;
            n0 -= w0 * self.y[col];
            n1 -= w1 * self.y[col];
        }
        // Cholesky of the Schur complement Σ_s.
        if s00.is_nan() || s00 <= 0.0 {
            return None;
        }
        let l00 = s00.sqrt();
        let l10 = s01 / l00;
        let t = s11 - l10 * l10;
        if t.is_nan() || t <= 0.0 {
            return None;
        }
        let l11 = t.sqrt();
        let y0 = n0 / l00;
        let y1 = (n1 - l10 * y0) / l11;
        let d2_new = d2 + y0 * y0 + y1 * y1;
        if d2_new.is_nan() || d2_new >= chi2.get(2 * (np + 1)) {
            return None;
        }
        self.l[r0 * z + q] = l00;
        self.l[r0 * z + q + 1] = 0.0;
        self.l[r1 * z + q] = l10;
        self.l[r1 * z + q + 1] = l11;
        self.y[r0] = y0;
        self.y[r1] = y1;
        Some(d2_new)
    }
}
