//! The branch-and-bound correlative search over the likelihood pyramid: every rotation's
//! query cells, the top level's candidates, and the depth-first descent to the exact optimum.

use nalgebra::Vector2;

use crate::geometry::Pose2;

use super::config::rotation_half_capacity;
use super::*;

/// A node of the branch and bound: a block of `2^level` translations at one rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Candidate {
    pub(super) score: u32,
    pub(super) rot: u32,
    pub(super) ix: i32,
    pub(super) iy: i32,
}

/// Best first; ties by rotation then offsets (deterministic).
pub(super) fn by_score(a: &Candidate, b: &Candidate) -> std::cmp::Ordering {
    b.score
        .cmp(&a.score)
        .then(a.rot.cmp(&b.rot))
        .then(a.ix.cmp(&b.ix))
        .then(a.iy.cmp(&b.iy))
}
impl LoopMatcher {
    /// The branch-and-bound correlative search: the best discrete pose, its score (sum of
    /// 0..=255 likelihoods) and whether it lies on the window's border, or `None` when nothing
    /// scores.
    pub(super) fn search(
        &mut self,
        query: &[Vector2<f64>],
        guess: &Pose2,
    ) -> Option<(Pose2, u32, bool)> {
        let res = self.config.resolution_m;
        let (n_half, step) = self.rotation_steps(query);
        let n_rot = 2 * n_half + 1;
        for r in 0..n_rot {
            let phi = guess.phi + (r as f64 - n_half as f64) * step;
            let x = Pose2 {
                x: guess.x,
                y: guess.y,
                phi,
            };
            self.query_cells(query, &x, r);
        }
        let levels = self.field.pyramid.len();
        let top_level = levels - 1;
        let w = self.run_cells;
        self.top_candidates(top_level, n_rot);
        self.top.sort_unstable_by(by_score);
        let mut best: Option<Candidate> = None;
        for k in 0..self.top.len() {
            let c = self.top[k];
            if c.score == 0 || best.is_some_and(|b| c.score <= b.score) {
                break;
            }
            self.branch(top_level, c, &mut best);
        }
        let b = best?;
        let phi = guess.phi + (b.rot as f64 - n_half as f64) * step;
        let edge = b.ix.abs() == w
            || b.iy.abs() == w
            || (n_half > 0 && (b.rot == 0 || b.rot as usize == n_rot - 1));
        Some((
            Pose2::new(
                guess.x + b.ix as f64 * res,
                guess.y + b.iy as f64 * res,
                phi,
            ),
            b.score,
            edge,
        ))
    }

    /// The rotations of the search: half their number and their step (rad), so that the
    /// farthest query point moves by at most one cell per step.
    fn rotation_steps(&self, query: &[Vector2<f64>]) -> (usize, f64) {
        let res = self.config.resolution_m;
        let ext = self.config.extent_m;
        let d_max = query
            .iter()
            .map(|p| p.norm())
            .fold(0.0f64, f64::max)
            .clamp(res, ext);
        let phi_w = self.run_phi_rad;
        let n_half =
            ((phi_w * d_max / res).ceil() as usize).min(rotation_half_capacity(&self.config));
        let step = if n_half > 0 {
            phi_w / n_half as f64
        } else {
            0.0
        };
        (n_half, step)
    }

    /// The cells of the likelihood field that the query points fall in at pose `x` (rotation
    /// `r`), each with its count of points.
    fn query_cells(&mut self, query: &[Vector2<f64>], x: &Pose2, r: usize) {
        let res = self.config.resolution_m;
        let ext = self.config.extent_m;
        let pad = self.field.pad as i64;
        // A padded cell c scores for some offset of the window [−w, w] iff −w ≤ c < wp + w;
        // the others add 0 to every score and are left out.
        let (lo, hi) = (
            -self.window as i64,
            self.field.wp as i64 + self.window as i64,
        );
        // Stored index of padded cell (x, y) at offset (−w, −w): the border is 2w.
        let (wb, w) = (self.field.wb, self.window as usize);
        let cap = self.config.max_query_points;
        let index = &mut self.cell_index[r * cap..(r + 1) * cap];
        let count = &mut self.cell_count[r * cap..(r + 1) * cap];
        let mut len = 0usize;
        for p in query {
            let t = x.transform_point(p);
            let ci = floor_i64((t.x + ext) / res).saturating_add(pad);
            let cj = floor_i64((t.y + ext) / res).saturating_add(pad);
            if !(ci >= lo && ci < hi && cj >= lo && cj < hi) {
                continue;
            }
            // In [0, wb): ci + w ≥ 0 and ci + w < wp + 2w.
            let k = (cj + w as i64) as usize * wb + (ci + w as i64) as usize;
            // Points sharing a cell add the same likelihood to every score (integers: the
            // sums are exact in any order): one entry with a count.
            let m = &mut self.mark[k];
            if *m != 0 && count[*m as usize - 1] < u16::MAX {
                count[*m as usize - 1] += 1;
            } else {
                index[len] = k as u32;
                count[len] = 1;
                len += 1;
                *m = len as u32;
            }
        }
        for &k in &index[..len] {
            self.mark[k as usize] = 0;
        }
        self.rot_len[r] = len as u32;
    }

    /// Every candidate of the pyramid's top level (blocks of `2^top_level` cells), scored.
    fn top_candidates(&mut self, top_level: usize, n_rot: usize) {
        let d = 1i32 << top_level;
        let w = self.run_cells;
        self.top.clear();
        for r in 0..n_rot {
            let mut ix = -w;
            while ix <= w {
                let mut iy = -w;
                while iy <= w {
                    let score = self.score(top_level, r, ix, iy);
                    self.top.push(Candidate {
                        score,
                        rot: r as u32,
                        ix,
                        iy,
                    });
                    iy += d;
                }
                ix += d;
            }
        }
    }

    /// Depth-first branch and bound below candidate `c` of `level`.
    pub(super) fn branch(&self, level: usize, c: Candidate, best: &mut Option<Candidate>) {
        if level == 0 {
            if best.is_none_or(|b| c.score > b.score) {
                *best = Some(c);
            }
            return;
        }
        let h = 1i32 << (level - 1);
        let mut kids = [c; 4];
        let mut n = 0;
        for (ax, ay) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (ix, iy) = (c.ix + ax * h, c.iy + ay * h);
            if ix > self.run_cells || iy > self.run_cells {
                continue;
            }
            kids[n] = Candidate {
                score: self.score(level - 1, c.rot as usize, ix, iy),
                rot: c.rot,
                ix,
                iy,
            };
            n += 1;
        }
        let kids = &mut kids[..n];
        kids.sort_unstable_by(by_score);
        for k in kids.iter() {
            if k.score == 0 || best.is_some_and(|b| k.score <= b.score) {
                break;
            }
            self.branch(level - 1, *k, best);
        }
    }

    /// `Σ_i M_level(cell_i + (ix, iy))` over the query points at rotation `rot`, for
    /// `|ix|, |iy| ≤ window` (`M` is 0 outside the grid).
    #[inline]
    pub(super) fn score(&self, level: usize, rot: usize, ix: i32, iy: i32) -> u32 {
        let g = &self.field.pyramid[level];
        let cap = self.config.max_query_points;
        let len = self.rot_len[rot] as usize;
        let index = &self.cell_index[rot * cap..rot * cap + len];
        let count = &self.cell_count[rot * cap..rot * cap + len];
        // The entries are at offset (−w, −w): shift by (ix + w, iy + w) ≥ 0.
        let w = self.window;
        let off = ((iy + w) as usize * self.field.wb + (ix + w) as usize) as u32;
        let mut s = 0u32;
        for (&k, &m) in index.iter().zip(count) {
            s += g[(k + off) as usize] as u32 * m as u32;
        }
        s
    }
}

/// `⌊v⌋` of a finite `v`, saturated to the `i64` range: `f64::floor` is a libm call on
/// baseline x86-64, and this runs for every query point at every rotation of the search.
#[inline]
pub(super) fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    // `t` truncates toward zero: one less for a negative non-integer.
    t.saturating_sub(((t as f64) > v) as i64)
}
