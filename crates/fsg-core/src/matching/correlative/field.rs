//! The rasterised reference of the loop matcher: a nearest-point grid, the likelihood field
//! derived from it (Olson 2009 §III) and its max-pooled pyramid for branch and bound (Hess et
//! al. 2016 §V, "precomputation grids").
//!
//! The fine grid has `n × n` cells of side `res` covering `[−extent, extent)²` around the
//! reference origin. The pyramid grids are padded with `pad = 2^(levels−1) − 1` cells on the low
//! side so that a block of level `k` may start up to `2^k − 1` cells before the fine grid, and
//! stored with a zero border of `border` cells on every side, so that the search reads any
//! padded cell within `border` of the grid without a bounds test (its value there is 0, as
//! outside the grid).

use nalgebra::Vector2;

/// Marks a fine cell with no reference point within the splat radius.
pub(crate) const NONE: u32 = u32::MAX;

/// The fine grids and the pyramid (all buffers sized at construction).
#[derive(Debug, Clone)]
pub(crate) struct Field {
    /// Cell side (m).
    pub res: f64,
    /// Half-size of the grid (m).
    pub extent: f64,
    /// Cells per side of the fine grid.
    pub n: usize,
    /// Low-side padding of the pyramid grids (cells).
    pub pad: usize,
    /// Cells per side of a pyramid grid, `n + pad`.
    pub wp: usize,
    /// Zero border of the stored pyramid grids on every side (cells).
    pub border: usize,
    /// Stored cells per side of a pyramid grid, `wp + 2 border`: padded cell `(x, y)` is at
    /// `(y + border) wb + x + border`.
    pub wb: usize,
    /// Index of the reference point nearest to each fine cell's centre, or [`NONE`] (`n × n`,
    /// row-major in y).
    pub nearest: Vec<u32>,
    /// Squared distance (m²) from each fine cell's centre to its nearest point, valid where
    /// `nearest` is not [`NONE`]: the value the comparisons would recompute.
    nearest_d2: Vec<f64>,
    /// `levels` grids of `wb × wb` likelihoods 0..=255; level `k` holds the maximum of the fine
    /// likelihood over the block of `2^k × 2^k` cells starting at the cell (0 in the border).
    pub pyramid: Vec<Vec<u8>>,
    /// Fine-grid bounding box of the cells written by the last rasterisation (inclusive), so
    /// that clearing and pooling touch only that part.
    used: Option<(usize, usize, usize, usize)>,
}

impl Field {
    /// Allocates every grid, the pyramid's with a zero border of `border` cells.
    pub fn new(res: f64, extent: f64, levels: usize, border: usize) -> Field {
        let n = (2.0 * extent / res).ceil() as usize;
        let pad = (1usize << (levels - 1)) - 1;
        let wp = n + pad;
        let wb = wp + 2 * border;
        Field {
            res,
            extent,
            n,
            pad,
            wp,
            border,
            wb,
            nearest: vec![NONE; n * n],
            nearest_d2: vec![0.0; n * n],
            pyramid: (0..levels).map(|_| vec![0u8; wb * wb]).collect(),
            used: None,
        }
    }

    /// Index in a stored pyramid grid of padded cell `(x, y)` (`x, y < wp`).
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> usize {
        (y + self.border) * self.wb + x + self.border
    }

    /// Likelihood of padded cell `(x, y)` of pyramid level `level`: 0 outside `[0, wp)²`.
    #[cfg(test)]
    pub fn level_at(&self, level: usize, x: i64, y: i64) -> u8 {
        let wp = self.wp as i64;
        if x >= 0 && y >= 0 && x < wp && y < wp {
            self.pyramid[level][self.at(x as usize, y as usize)]
        } else {
            0
        }
    }

    /// Fine cell of a point (may be out of the grid).
    #[inline]
    pub fn cell(&self, p: &Vector2<f64>) -> (i64, i64) {
        (
            ((p.x + self.extent) / self.res).floor() as i64,
            ((p.y + self.extent) / self.res).floor() as i64,
        )
    }

    /// Centre of fine cell `(i, j)` (m).
    #[inline]
    fn centre(&self, i: usize, j: usize) -> Vector2<f64> {
        Vector2::new(
            -self.extent + (i as f64 + 0.5) * self.res,
            -self.extent + (j as f64 + 0.5) * self.res,
        )
    }

    /// True when `p` lies inside the fine grid.
    #[inline]
    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        let (i, j) = self.cell(p);
        i >= 0 && j >= 0 && (i as usize) < self.n && (j as usize) < self.n
    }

    /// The reference point nearest to the centre of the cell holding `p`, if any.
    #[inline]
    pub fn nearest_at(&self, p: &Vector2<f64>) -> Option<usize> {
        let (i, j) = self.cell(p);
        if i < 0 || j < 0 || i as usize >= self.n || j as usize >= self.n {
            return None;
        }
        let k = self.nearest[j as usize * self.n + i as usize];
        (k != NONE).then_some(k as usize)
    }

    /// Rasterises `points` (all inside the grid): the nearest point of every cell within
    /// `radius` (m), the likelihood `255 exp(−d²/2σ²)` of its distance `d` for `d ≤ 3σ`, and the
    /// pyramid above it.
    pub fn rasterise(&mut self, points: &[Vector2<f64>], radius: f64, sigma: f64) {
        self.clear();
        if points.is_empty() {
            return;
        }
        let Some(used) = self.nearest_points(points, radius) else {
            return;
        };
        self.used = Some(used);
        self.likelihood(used, sigma);
        self.pyramid_levels(used);
    }

    /// The nearest point of every cell within `radius` (m) of a point; returns the box of the
    /// cells written (`lo_i, lo_j, hi_i, hi_j`), `None` when no cell is.
    fn nearest_points(
        &mut self,
        points: &[Vector2<f64>],
        radius: f64,
    ) -> Option<(usize, usize, usize, usize)> {
        let r_cells = (radius / self.res).ceil() as i64;
        let r2 = radius * radius;
        let n = self.n as i64;
        let (mut lo_i, mut lo_j, mut hi_i, mut hi_j) = (usize::MAX, usize::MAX, 0usize, 0usize);
        for (k, p) in points.iter().enumerate() {
            let (ci, cj) = self.cell(p);
            let (i0, i1) = ((ci - r_cells).max(0), (ci + r_cells).min(n - 1));
            let (j0, j1) = ((cj - r_cells).max(0), (cj + r_cells).min(n - 1));
            if i0 > i1 || j0 > j1 {
                continue;
            }
            lo_i = lo_i.min(i0 as usize);
            hi_i = hi_i.max(i1 as usize);
            lo_j = lo_j.min(j0 as usize);
            hi_j = hi_j.max(j1 as usize);
            for j in j0 as usize..=j1 as usize {
                // The whole row is beyond the radius (d² ≥ dy² in floating point too).
                let dy = p.y - self.centre(0, j).y;
                if dy * dy > r2 {
                    continue;
                }
                for i in i0 as usize..=i1 as usize {
                    let c = self.centre(i, j);
                    let d2 = (p - c).norm_squared();
                    if d2 > r2 {
                        continue;
                    }
                    let at = j * self.n + i;
                    // Ties go to the lower index (points are visited in order): deterministic.
                    if self.nearest[at] == NONE || d2 < self.nearest_d2[at] {
                        self.nearest[at] = k as u32;
                        self.nearest_d2[at] = d2;
                    }
                }
            }
        }
        (lo_i <= hi_i).then_some((lo_i, lo_j, hi_i, hi_j))
    }

    /// Level 0 over the box `used`: the likelihood of each cell's nearest point.
    fn likelihood(&mut self, used: (usize, usize, usize, usize), sigma: f64) {
        let (lo_i, lo_j, hi_i, hi_j) = used;
        // Level 0: the likelihood of the nearest point (Olson's Gaussian-blurred rasterisation,
        // with the max over points instead of the sum so that dense walls do not outweigh sparse
        // ones).
        let cut2 = 9.0 * sigma * sigma;
        let inv = 1.0 / (2.0 * sigma * sigma);
        for j in lo_j..=hi_j {
            for i in lo_i..=hi_i {
                if self.nearest[j * self.n + i] == NONE {
                    continue;
                }
                let d2 = self.nearest_d2[j * self.n + i];
                if d2 <= cut2 {
                    let v = (255.0 * (-d2 * inv).exp()).round() as u8;
                    let at = self.at(i + self.pad, j + self.pad);
                    self.pyramid[0][at] = v;
                }
            }
        }
    }

    /// The levels above level 0 over the box `used`.
    fn pyramid_levels(&mut self, used: (usize, usize, usize, usize)) {
        let (lo_i, lo_j, hi_i, hi_j) = used;
        // Level k from level k−1: four blocks of side h = 2^(k−1) cover the block of side 2h.
        for k in 1..self.pyramid.len() {
            let h = 1usize << (k - 1);
            let d = 1usize << k;
            let (lo, hi) = self.pyramid.split_at_mut(k);
            let (prev, cur) = (&lo[k - 1], &mut hi[0]);
            // Padded rows/columns whose block may touch the used box.
            let (x0, y0) = (
                (lo_i + self.pad + 1).saturating_sub(d),
                (lo_j + self.pad + 1).saturating_sub(d),
            );
            let (x1, y1) = (hi_i + self.pad, hi_j + self.pad);
            let (wp, wb, b) = (self.wp, self.wb, self.border);
            // Padded cells beyond wp read as 0: columns x with x + h < wp take the four
            // blocks, the last ones only their own column (row by row, so that the maxima
            // of the slices vectorise).
            let xm = (x1 + 1).min(wp.saturating_sub(h)).max(x0);
            for y in y0..=y1 {
                let row = |yy: usize| &prev[(yy + b) * wb + b..(yy + b) * wb + b + wp];
                let out = &mut cur[(y + b) * wb + b + x0..=(y + b) * wb + b + x1];
                let (full, tail) = out.split_at_mut(xm - x0);
                let r0 = row(y);
                let r1 = (y + h < wp).then(|| row(y + h));
                // (Without a full column the shifted slices would start beyond the row.)
                if xm > x0 {
                    let (a, b) = (&r0[x0..xm], &r0[x0 + h..xm + h]);
                    match r1 {
                        Some(r1) => {
                            let (c, d) = (&r1[x0..xm], &r1[x0 + h..xm + h]);
                            for (o, ((a, b), (c, d))) in
                                full.iter_mut().zip(a.iter().zip(b).zip(c.iter().zip(d)))
                            {
                                *o = (*a).max(*b).max(*c).max(*d);
                            }
                        }
                        None => {
                            for (o, (a, b)) in full.iter_mut().zip(a.iter().zip(b)) {
                                *o = (*a).max(*b);
                            }
                        }
                    }
                }
                match r1 {
                    Some(r1) => {
                        for (o, (a, c)) in tail.iter_mut().zip(r0[xm..=x1].iter().zip(&r1[xm..=x1]))
                        {
                            *o = (*a).max(*c);
                        }
                    }
                    None => tail.copy_from_slice(&r0[xm..=x1]),
                }
            }
        }
    }

    /// Resets the cells written by the last rasterisation.
    fn clear(&mut self) {
        let Some((lo_i, lo_j, hi_i, hi_j)) = self.used.take() else {
            return;
        };
        for j in lo_j..=hi_j {
            self.nearest[j * self.n + lo_i..=j * self.n + hi_i].fill(NONE);
        }
        let levels = self.pyramid.len();
        let d = 1usize << (levels - 1);
        let (x0, y0) = (
            (lo_i + self.pad + 1).saturating_sub(d),
            (lo_j + self.pad + 1).saturating_sub(d),
        );
        let (x1, y1) = (hi_i + self.pad, hi_j + self.pad);
        let (wb, b) = (self.wb, self.border);
        for g in &mut self.pyramid {
            for y in y0..=y1 {
                g[(y + b) * wb + x0 + b..=(y + b) * wb + x1 + b].fill(0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_is_the_block_maximum_of_level_zero() {
        let mut f = Field::new(0.1, 2.0, 4, 3);
        let pts = [
            Vector2::new(0.33, -0.71),
            Vector2::new(-1.2, 1.05),
            Vector2::new(1.9, 1.9),
            Vector2::new(0.36, -0.69),
        ];
        f.rasterise(&pts, 0.3, 0.1);
        check(&f, &pts, 0.3);
        // The cell holding a point has (nearly) the peak likelihood, and its nearest point is it.
        assert_eq!(f.nearest_at(&pts[0]), Some(0));
        let (i, j) = f.cell(&pts[0]);
        assert!(f.level_at(0, i + f.pad as i64, j + f.pad as i64) > 150);
        // Re-rasterising elsewhere leaves nothing of the first cloud.
        f.rasterise(&[Vector2::new(-1.9, -1.9)], 0.3, 0.1);
        assert_eq!(f.nearest_at(&pts[0]), None);
        assert!(f
            .pyramid
            .iter()
            .all(|g| g.iter().filter(|&&v| v > 0).count() < 200));
        check(&f, &[Vector2::new(-1.9, -1.9)], 0.3);
        // A cloud in the far corner only: the pooled box starts within a block of the edge.
        let corner = [Vector2::new(1.97, 1.96), Vector2::new(1.92, 1.99)];
        f.rasterise(&corner, 0.3, 0.1);
        check(&f, &corner, 0.3);
    }

    /// Every cell's nearest point by brute force, and every pyramid level the block maximum of
    /// level 0.
    fn check(f: &Field, pts: &[Vector2<f64>], radius: f64) {
        for j in 0..f.n {
            for i in 0..f.n {
                let c = f.centre(i, j);
                let mut want = None;
                for (k, p) in pts.iter().enumerate() {
                    let d2 = (p - c).norm_squared();
                    if d2 <= radius * radius && want.is_none_or(|(_, b)| d2 < b) {
                        want = Some((k, d2));
                    }
                }
                assert_eq!(f.nearest_at(&c), want.map(|w| w.0), "cell {i},{j}");
            }
        }
        let wp = f.wp as i64;
        for k in 1..f.pyramid.len() {
            let d = 1i64 << k;
            for y in 0..wp {
                for x in 0..wp {
                    let mut m = 0u8;
                    for dy in 0..d {
                        for dx in 0..d {
                            m = m.max(f.level_at(0, x + dx, y + dy));
                        }
                    }
                    assert_eq!(f.level_at(k, x, y), m, "level {k} at {x},{y}");
                }
            }
        }
    }
}
