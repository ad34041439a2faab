//! The reference: the scans' points joined into a polyline (deskewed and placed), its tangents
//! from local fits, and the angular index that finds the closest segment to a point.

use std::f64::consts::PI;

use nalgebra::{Vector2, Vector3};

use crate::geometry::{rot2, wrap_angle, Pose2};
use crate::sensor::scan::Scan;

use super::*;

/// Largest error of [`fast_atan2`] (rad), with a tenfold margin over the measured 1e-5 rad
/// (`fast_atan2_is_accurate` test).
pub(super) const FAST_ATAN2_ERROR: f64 = 1e-4;

/// `atan2(y, x)` (rad) by a degree-11 odd polynomial on [0, 1] and the octant symmetries: five
/// times cheaper than libm's; its error bound enters the search's angular margins.
#[inline]
pub(super) fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den, swap) = if ay > ax {
        (ax, ay, true)
    } else {
        (ay, ax, false)
    };
    if den == 0.0 {
        return 0.0;
    }
    let t = num / den;
    let t2 = t * t;
    let mut a = t
        * (0.999_977_26
            + t2 * (-0.332_623_47
                + t2 * (0.193_543_46
                    + t2 * (-0.116_432_87 + t2 * (0.052_653_32 + t2 * -0.011_721_20)))));
    if swap {
        a = 0.5 * PI - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        -a
    } else {
        a
    }
}

/// Squared distance of `q` to the segment from `a` along unit `t` with length `len`, and the
/// unclamped fraction of the foot.
#[inline]
pub(super) fn segment_distance2(
    q: &Vector2<f64>,
    a: &Vector2<f64>,
    t: &Vector2<f64>,
    len: f64,
) -> (f64, f64) {
    let d = q - a;
    let along = d.dot(t);
    let s = along / len;
    let sc = s.clamp(0.0, 1.0) * len;
    let e = d - t * sc;
    (e.norm_squared(), s)
}

/// Vertex `k` and segment `k` (from vertex k to k + 1) of the reference, packed.
#[derive(Debug, Clone, Copy)]
pub(super) struct SegGeom {
    pub(super) a: Vector2<f64>,
    pub(super) dir: Vector2<f64>,
    pub(super) len: f64,
    pub(super) joined: bool,
}
impl Matcher {
    /// Prepares `reference` as scan 1: its polyline (§8.3) and angular index. It stays the
    /// reference for every following [`Matcher::match_to_reference`] until replaced.
    pub fn set_reference(&mut self, reference: &Scan) -> Result<(), MatchError> {
        self.set_reference_moving(reference, &Vector3::zeros())
    }

    /// Sets the time of every beam relative to its scan's stamp (s), for the motion correction
    /// of [`Matcher::set_reference_moving`] and [`Matcher::match_to_reference_moving`]: a
    /// scanner that sweeps its beams over tens of milliseconds (the LMS 200 takes two mirror
    /// revolutions, 26.6 ms, at 0.5°) sees each beam from a different pose while the robot
    /// moves, and uncorrected scans bias the matched rotation (in the simulator by 7 % of the
    /// turn). An empty slice turns the correction off (the default), and so does a scan whose beam
    /// count differs from the slice's.
    pub fn set_beam_times(&mut self, offsets: &[f64]) -> Result<(), MatchError> {
        if offsets.len() > self.capacity {
            return Err(MatchError::TooManyBeams {
                got: offsets.len(),
                capacity: self.capacity,
            });
        }
        if !offsets.iter().all(|t| t.is_finite()) {
            return Err(MatchError::NonFiniteGuess);
        }
        self.beam_times.clear();
        self.beam_times.extend_from_slice(offsets);
        Ok(())
    }

    /// The twist to correct `scan` with: none when the beam times set are for another beam
    /// count (a 180-beam 1° log replayed with the 361-beam timing of the 0.5° mode would move
    /// every other beam by half a sweep's motion).
    #[inline]
    pub(super) fn correction_twist<'a>(
        &self,
        scan: &Scan,
        twist: &'a Vector3<f64>,
        still: &'a Vector3<f64>,
    ) -> &'a Vector3<f64> {
        if self.beam_times.len() == scan.len() {
            twist
        } else {
            still
        }
    }

    /// The point of beam `i` in the robot frame at the scan's stamp, for a robot moving with
    /// `twist` (m/s, m/s, rad/s, in its own frame): `exp(τ_i ξ) ⊕ p`.
    #[inline]
    pub(super) fn deskew(&self, i: usize, p: &Vector2<f64>, twist: &Vector3<f64>) -> Vector2<f64> {
        match self.beam_times.get(i) {
            Some(&tau) if tau != 0.0 && twist.iter().any(|&v| v != 0.0) => {
                se2_exp(&(twist * tau)).transform_point(p)
            }
            _ => *p,
        }
    }

    /// [`Matcher::set_reference`] for a scan taken while the robot moved with `twist`
    /// (m/s, m/s, rad/s, robot frame); see [`Matcher::set_beam_times`].
    pub fn set_reference_moving(
        &mut self,
        reference: &Scan,
        twist: &Vector3<f64>,
    ) -> Result<(), MatchError> {
        self.has_reference = false;
        if !twist.iter().all(|v| v.is_finite()) {
            return Err(MatchError::NonFiniteGuess);
        }
        if reference.len() > self.capacity {
            return Err(MatchError::TooManyBeams {
                got: reference.len(),
                capacity: self.capacity,
            });
        }
        let still = Vector3::zeros();
        let twist = self.correction_twist(reference, twist, &still);
        self.ref_pts.clear();
        self.ref_cov.clear();
        self.joined.clear();
        self.seg_dir.clear();
        self.seg_len.clear();
        // The index (tangents, packed segments, angular order) is rebuilt from scratch.
        self.append_polyline(reference, twist, None);
        self.index_reference();
        self.has_reference = true;
        Ok(())
    }

    /// Appends the valid points of `reference` (motion-corrected with `twist`, then moved by
    /// `pose` into the reference frame when given) as new polylines; no segment joins them to
    /// the points already there.
    pub(super) fn append_polyline(
        &mut self,
        reference: &Scan,
        twist: &Vector3<f64>,
        pose: Option<&Pose2>,
    ) {
        let step = if reference.angle_increment.is_finite() {
            reference.angle_increment.abs()
        } else {
            0.0
        };
        // (beam index, range) of the last kept vertex.
        let mut last: Option<(usize, f64)> = None;
        for (i, b) in reference.beams().iter().enumerate() {
            if !(b.is_valid()
                && b.point.x.is_finite()
                && b.point.y.is_finite()
                && b.range.is_finite())
            {
                continue;
            }
            if !(b.covariance.iter().all(|v| v.is_finite())) {
                continue;
            }
            if let Some((li, lr)) = last {
                let k = self.ref_pts.len() - 1;
                let d = self.place(i, &b.point, twist, pose) - self.ref_pts[k];
                let len = d.norm();
                let skipped = (i - li) as f64;
                let gap = self.config.gap_absolute_m
                    + self.config.gap_relative * lr.min(b.range) * step * skipped;
                // At most one invalid beam may lie in between; a longer dropout breaks the polyline.
                if i - li <= 2 && len <= gap && len > 1e-9 {
                    self.joined[k] = true;
                    self.seg_dir[k] = d / len;
                    self.seg_len[k] = len;
                }
            }
            self.ref_pts.push(self.place(i, &b.point, twist, pose));
            self.ref_cov.push(match pose {
                Some(x) => {
                    let r = rot2(x.phi);
                    r * b.covariance * r.transpose()
                }
                None => b.covariance,
            });
            self.joined.push(false);
            self.seg_dir.push(Vector2::zeros());
            self.seg_len.push(0.0);
            last = Some((i, b.range));
        }
    }

    /// Point of beam `i`, motion-corrected, in the reference frame.
    #[inline]
    pub(super) fn place(
        &self,
        i: usize,
        p: &Vector2<f64>,
        twist: &Vector3<f64>,
        pose: Option<&Pose2>,
    ) -> Vector2<f64> {
        let q = self.deskew(i, p, twist);
        match pose {
            Some(x) => x.transform_point(&q),
            None => q,
        }
    }

    /// The angular index, the surface tangents and the packed segments of the reference points.
    pub(super) fn index_reference(&mut self) {
        self.seg_tangent.clear();
        self.seg_geom.clear();
        self.prefix.clear();
        self.order.clear();
        self.sorted_angle.clear();
        self.vertex_angle.clear();
        self.seg_span_max = 0.0;
        let n = self.ref_pts.len();
        for k in 0..n {
            let p = self.ref_pts[k];
            self.order.push(k as u32);
            self.vertex_angle.push(fast_atan2(p.y, p.x));
        }
        {
            let ang = &self.vertex_angle;
            self.order.sort_unstable_by(|&a, &b| {
                ang[a as usize].total_cmp(&ang[b as usize]).then(a.cmp(&b))
            });
        }
        for &k in &self.order {
            self.sorted_angle.push(self.vertex_angle[k as usize]);
        }
        for k in 0..n.saturating_sub(1) {
            if self.joined[k] {
                let span = wrap_angle(self.vertex_angle[k + 1] - self.vertex_angle[k]).abs();
                self.seg_span_max = self.seg_span_max.max(span);
            }
        }
        self.fit_tangents();
        for k in 0..n {
            self.seg_geom.push(SegGeom {
                a: self.ref_pts[k],
                dir: self.seg_dir[k],
                len: self.seg_len[k],
                joined: self.joined[k],
            });
        }
    }

    /// Adds `scan`, taken at `pose` in the reference's frame (m, m, rad) while moving with
    /// `twist`, to the reference set last: a local map of several scans (their points are
    /// matched as if exact relative to each other). Needs room for its points in the reference
    /// capacity ([`Matcher::with_reference_capacity`]).
    pub fn add_to_reference_moving(
        &mut self,
        scan: &Scan,
        pose: &Pose2,
        twist: &Vector3<f64>,
    ) -> Result<(), MatchError> {
        if !self.has_reference {
            return Err(MatchError::NoReference);
        }
        if !(twist.iter().all(|v| v.is_finite()) && pose.is_finite()) {
            return Err(MatchError::NonFiniteGuess);
        }
        if scan.len() > self.capacity || self.ref_pts.len() + scan.len() > self.ref_capacity {
            return Err(MatchError::TooManyBeams {
                got: self.ref_pts.len() + scan.len(),
                capacity: self.ref_capacity,
            });
        }
        let still = Vector3::zeros();
        let twist = self.correction_twist(scan, twist, &still);
        let (first, span0) = (self.ref_pts.len(), self.seg_span_max);
        self.append_polyline(scan, twist, Some(pose));
        // A segment of the added scan that subtends a wider angle at this frame's origin than
        // any of the first scan's is seen edge-on from here (or passes next to the origin):
        // it is left out, since the search's stopping bound grows with the widest segment and
        // one such segment would make every query walk far (it doubled the pipeline's cost).
        for k in first..self.ref_pts.len().saturating_sub(1) {
            if self.joined[k] {
                let (a, b) = (self.ref_pts[k], self.ref_pts[k + 1]);
                let span = wrap_angle(fast_atan2(b.y, b.x) - fast_atan2(a.y, a.x)).abs();
                if span > span0 {
                    self.joined[k] = false;
                }
            }
        }
        self.index_reference();
        Ok(())
    }

    /// The surface tangent of every segment from a total-least-squares line through the
    /// vertices within `tangent_window_m` of arc length around it (same polyline only). Two
    /// neighbouring points a centimetre apart with millimetres of noise give a tangent that is
    /// off by tens of degrees, which would invent information along the surface (a corridor
    /// would look constrained along its axis); the local fit averages that out. Near a corner
    /// the window is halved until the fit residual is compatible with the point noise, so the
    /// fit does not straddle two walls.
    pub(super) fn fit_tangents(&mut self) {
        let n = self.ref_pts.len();
        let mut acc = [0.0f64; 7];
        self.prefix.push(acc);
        for j in 0..n {
            let p = self.ref_pts[j];
            if j > 0 && self.joined[j - 1] {
                acc[0] += self.seg_len[j - 1];
            }
            acc[1] += p.x;
            acc[2] += p.y;
            acc[3] += p.x * p.x;
            acc[4] += p.x * p.y;
            acc[5] += p.y * p.y;
            acc[6] += self.ref_cov[j].trace();
            self.prefix.push(acc);
        }
        let window = self.config.tangent_window_m;
        let mut c0 = 0; // first vertex of the current polyline
        let mut c1 = 0; // its last vertex (valid once c1 > k)
        for k in 0..n {
            if k > 0 && !self.joined[k - 1] {
                c0 = k;
            }
            let seg = self.seg_dir[k];
            self.seg_tangent.push(seg);
            if !self.joined[k] || window <= 0.0 {
                continue;
            }
            // Last vertex of this polyline, found once per polyline.
            if c1 <= k {
                c1 = k + 1;
                while c1 + 1 < n && self.joined[c1] {
                    c1 += 1;
                }
            }
            // Arc length of vertex j: prefix[j + 1][0].
            let arc = |j: usize| self.prefix[j + 1][0];
            let mid = 0.5 * (arc(k) + arc(k + 1));
            let mut half = 0.5 * window;
            while half > 0.0 {
                // lo: first vertex of [c0, k] with arc ≥ mid − half; hi: last of [k+1, c1] ≤ mid + half.
                // Arc lengths are non-decreasing along a polyline: binary searches.
                let arcs = &self.prefix[c0 + 1..=c1 + 1];
                let lo = c0 + arcs[..=k - c0].partition_point(|p| p[0] < mid - half);
                let hi = k + arcs[k + 1 - c0..].partition_point(|p| p[0] <= mid + half);
                let (lo, hi) = (lo.min(k), hi.max(k + 1));
                let m = (hi - lo + 1) as f64;
                if m < 3.0 {
                    break;
                }
                let (a, b) = (self.prefix[hi + 1], self.prefix[lo]);
                let d = |i: usize| a[i] - b[i];
                let (mx, my) = (d(1) / m, d(2) / m);
                let sxx = d(3) / m - mx * mx;
                let sxy = d(4) / m - mx * my;
                let syy = d(5) / m - my * my;
                let noise = d(6) / m;
                // Principal axis of the scatter [[sxx, sxy], [sxy, syy]], without trigonometry.
                let root = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
                let (lmax, lmin) = (0.5 * (sxx + syy) + root, 0.5 * (sxx + syy) - root);
                if lmin <= 3.0 * noise {
                    let (u, w) = (Vector2::new(sxy, lmax - sxx), Vector2::new(lmax - syy, sxy));
                    let v = if u.norm_squared() >= w.norm_squared() {
                        u
                    } else {
                        w
                    };
                    let len = v.norm();
                    if len > 0.0 {
                        let t = v / len;
                        self.seg_tangent[k] = if t.dot(&seg) < 0.0 { -t } else { t };
                    }
                    break;
                }
                half *= 0.5;
            }
        }
    }

    /// Where bearing `alpha` falls in the angular index: a short walk from the previous query's
    /// position `hint` (the current points come in bearing order), else a binary search; the
    /// position is left in `hint` for the next query.
    fn index_position(&self, alpha: f64, hint: &std::cell::Cell<usize>) -> usize {
        let n = self.order.len();
        let mut start = hint.get().min(n);
        let sa = &self.sorted_angle;
        let mut steps = 0;
        loop {
            if start > 0 && sa[start - 1] >= alpha {
                start -= 1;
            } else if start < n && sa[start] < alpha {
                start += 1;
            } else {
                break;
            }
            steps += 1;
            if steps > 8 {
                start = sa.partition_point(|&a| a < alpha);
                break;
            }
        }
        hint.set(start);
        start
    }

    /// Closest reference segment to `q` within `gate` (m): (segment, unclamped s, distance²).
    ///
    /// Two walkers leave the bearing of `q` in the angular index, one each way, and stop when no
    /// vertex further out can be closer than the best so far: a vertex at angular distance δ
    /// from `q` (about the origin) is at least `|q| sin δ` away (`|q|` beyond 90°). Every segment
    /// not yet tested has both endpoints beyond the walkers (its vertices' segments are tested
    /// when a vertex is visited), so the bound covers it once δ exceeds the largest angle a
    /// segment subtends.
    pub(super) fn closest_segment(
        &self,
        q: &Vector2<f64>,
        gate: f64,
        hint: &std::cell::Cell<usize>,
    ) -> Option<(usize, f64, f64)> {
        let n = self.order.len();
        if n == 0 {
            return None;
        }
        let rho2 = q.norm_squared();
        let alpha = fast_atan2(q.y, q.x);
        let mut best: Option<(usize, f64, f64)> = None;
        let mut best_d2 = gate * gate;
        let span = self.seg_span_max;
        let segs = &self.seg_geom[..n];
        let visit = |idx: usize, best: &mut Option<(usize, f64, f64)>, best_d2: &mut f64| {
            let v = self.order[idx] as usize;
            // The segments on both sides of vertex v.
            let k0 = v.saturating_sub(1);
            for (k, g) in segs[k0..=v].iter().enumerate().map(|(j, g)| (k0 + j, g)) {
                if !g.joined {
                    continue;
                }
                let (d2, s) = segment_distance2(q, &g.a, &g.dir, g.len);
                if d2 < *best_d2 || (d2 == *best_d2 && best.is_some_and(|b| k < b.0)) {
                    *best_d2 = d2;
                    *best = Some((k, s, d2));
                }
            }
        };
        let done = |idx: usize, best_d2: f64| {
            // True angular distance ≥ the approximate one less both angles' errors.
            let d = wrap_angle(self.sorted_angle[idx] - alpha).abs() - 2.0 * FAST_ATAN2_ERROR;
            if d < span {
                return false;
            }
            // sin d ≥ d − d³/6 on [0, π/2].
            let lb2 = if d >= 0.5 * PI {
                rho2
            } else {
                rho2 * (d - d * d * d / 6.0).powi(2)
            };
            lb2 >= best_d2
        };
        let start = self.index_position(alpha, hint);
        // The walkers' indices, wrapped around the index without a division per step.
        let mut right = if start == n { 0 } else { start };
        let mut left = if start == 0 { n - 1 } else { start - 1 };
        let (mut right_open, mut left_open) = (true, true);
        let mut visited = 0;
        while visited < n && (right_open || left_open) {
            if right_open {
                if done(right, best_d2) {
                    right_open = false;
                } else {
                    visit(right, &mut best, &mut best_d2);
                    right = if right + 1 == n { 0 } else { right + 1 };
                    visited += 1;
                }
            }
            if left_open && visited < n {
                if done(left, best_d2) {
                    left_open = false;
                } else {
                    visit(left, &mut best, &mut best_d2);
                    left = if left == 0 { n - 1 } else { left - 1 };
                    visited += 1;
                }
            }
        }
        best
    }
}
