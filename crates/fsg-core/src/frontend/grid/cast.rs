//! The rays of one reading in the window: the empty cells along the beam (a column-wise bulk
//! walk, then Amanatides–Woo with the taper) and the occupied arc around its end.

use nalgebra::Vector2;

use super::*;

/// The window's geometry for one update, in cell units.
pub(super) struct Window<'a> {
    /// Cells per side.
    pub(super) n: usize,
    /// Ring slot of window column `i`, and of the start of window row `i` (`row slot × n`), at
    /// entry `i + 1` for `i < n`; entries 0 and `n + 1` repeat their neighbours (guards against
    /// a rounding at the border).
    pub(super) col_slot: &'a [u32],
    pub(super) row_slot: &'a [u32],
    /// Cell size (m) and its inverse (1/m).
    pub(super) cell: f64,
    pub(super) inv_cell: f64,
    /// The sensor, relative to the window's lower-left corner (cells).
    pub(super) o: Vector2<f64>,
    /// `radial_sample(j, radial)` at `radial × MAX_RADIAL + j`, for radial ≤ `MAX_RADIAL`.
    pub(super) profile: &'a [(f64, u8)],
}

impl Window<'_> {
    /// Distance along direction `u` from the sensor to the window's border (m).
    #[inline]
    pub(super) fn exit_distance(&self, u: &Vector2<f64>) -> f64 {
        let side = self.n as f64;
        let mut t = f64::INFINITY;
        for k in 0..2 {
            if u[k] > 0.0 {
                t = t.min((side - self.o[k]) * self.cell / u[k]);
            } else if u[k] < 0.0 {
                t = t.min(-self.o[k] * self.cell / u[k]);
            }
        }
        t
    }

    /// Ring slot of the window cell (`col`, `row`), both `≤ n`.
    #[inline(always)]
    pub(super) fn slot(&self, col: usize, row: usize) -> usize {
        (self.col_slot[col + 1] + self.row_slot[row + 1]) as usize
    }
}

/// The per-pose memberships `[E^k, O^k]` (quantised to 1/255) and the list of cells they touch.
pub(super) struct Marks<'a> {
    /// `E^k | O^k << 8` per cell.
    pub(super) pose: &'a mut [u16],
    pub(super) touched: &'a mut [u32],
    pub(super) len: usize,
}

impl Marks<'_> {
    /// `X^k ← max(X^k, q)` for set `set` (0 = E, 1 = O) of cell `slot`, `q > 0`. Branch-free:
    /// whether a cell is touched for the first time in this pose is unpredictable near the
    /// sensor, so the slot is always written at the end of the touched list, which only grows
    /// on a first touch (the list has one spare entry).
    #[inline(always)]
    pub(super) fn mark(&mut self, slot: usize, set: usize, q: u8) {
        let cell = &mut self.pose[slot];
        let v = *cell;
        let shift = 8 * set as u32;
        let old = ((v >> shift) & 0xff) as u8;
        *cell = (v & !(0xff << shift)) | (u16::from(old.max(q)) << shift);
        self.touched[self.len] = slot as u32;
        self.len += usize::from(v == 0);
    }
}

/// A membership quantised to 1/255 (at most 254/255, so that its generator is finite).
#[inline(always)]
pub(super) fn quantise(mu: f64) -> u8 {
    (mu * 255.0 + 0.5).clamp(0.0, 254.0) as u8
}

/// The bulk of an empty ray, column by column (see [`cast_empty`]).
struct Bulk<'a> {
    /// Ring slots along the minor axis, guarded (index = minor cell + 1).
    minor: &'a [u32],
    q_full: u8,
    /// Guarded minor index at the current column's entry.
    a: usize,
    /// Minor coordinate at the current column's exit, plus one, in 2⁻⁴⁰ cell.
    n_fix: i64,
    /// Its change per column.
    step: i64,
}

impl<'a> Bulk<'a> {
    /// The walk from minor coordinate `pn` (cells) at the first column's entry, whose exit is
    /// `lead` cells further along the major axis, stepping `dn` cells per column, over the
    /// ring slots `minor_slot` of an `n`-cell window.
    #[inline(always)]
    fn start(minor_slot: &'a [u32], n: usize, q_full: u8, pn: f64, dn: f64, lead: f64) -> Self {
        // The minor coordinate in fixed point (2⁻⁴⁰ cell; exact to 1e-9 cell over the longest
        // ray), plus one so that a rounding just below the window's border stays non-negative.
        const ONE: f64 = (1u64 << 40) as f64;
        let step = (dn * ONE) as i64;
        let mut n_fix = ((pn + 1.0) * ONE) as i64;
        let guard = n + 1;
        let a = ((n_fix >> 40) as usize).min(guard);
        n_fix += ((lead * dn) * ONE) as i64;
        Bulk {
            minor: &minor_slot[..=guard],
            q_full,
            a,
            n_fix,
            step,
        }
    }

    /// Marks the one or two cells of each column whose major ring slot `majors` yields;
    /// returns the new touched count.
    #[inline(always)]
    fn run<'m>(self, majors: impl Iterator<Item = &'m u32>, marks: &mut Marks<'_>) -> usize {
        let Bulk {
            minor,
            q_full,
            a,
            mut n_fix,
            step,
        } = self;
        let guard = minor.len() - 1;
        // Local copies: the touched count stays in a register (a panic cannot observe it).
        let pose = &mut *marks.pose;
        let touched = &mut *marks.touched;
        let mut len = marks.len;
        let mut ma = minor[a];
        for &base in majors {
            let mb = minor[((n_fix >> 40) as usize).min(guard)];
            let mut mark = |m: u32| {
                // A bulk cell is left before the taper: its E^k is k_E, the largest any
                // reading gives, so the max is a store.
                let slot = (base + m) as usize;
                let v = pose[slot];
                pose[slot] = (v & 0xff00) | u16::from(q_full);
                touched[len] = slot as u32;
                len += usize::from(v == 0);
            };
            mark(ma);
            if mb != ma {
                mark(mb);
            }
            ma = mb;
            n_fix += step;
        }
        len
    }
}

/// The empty part of a beam along unit `u` from the sensor, between `start` and `end` (m):
/// the cells the centre line crosses (Amanatides–Woo); cells the line leaves at
/// `ρ_out ≤ end − taper` get k_E, then a quadratic taper to 0 at `end`.
///
/// The bulk of the ray (every cell left before `end − taper`) is walked one column (or row,
/// along the ray's major axis) at a time: the line crosses one or two cells of each, found from
/// the minor coordinate at the column's two sides, without a per-cell choice of the axis to
/// step (which is unpredictable, so a branch per cell). Both cells are marked (the same one
/// twice when the line stays in one row: the marking is idempotent). The rest of the ray, where
/// the taper needs each cell's exit distance, is walked cell by cell.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub(super) fn cast_empty(
    marks: &mut Marks<'_>,
    win: &Window<'_>,
    u: &Vector2<f64>,
    start: f64,
    end: f64,
    taper: f64,
    k_e: f64,
) {
    let limit = end.min(win.exit_distance(u) * (1.0 - 1e-12));
    if limit.is_nan() || limit <= start {
        return;
    }
    let c = win.cell;
    let last = (win.n - 1) as f64;
    // The start point, inside the window (cells).
    let p0 = win.o + u * (start * win.inv_cell);
    let p0 = Vector2::new(p0.x.clamp(0.0, last), p0.y.clamp(0.0, last));
    let q_full = quantise(k_e);
    let full = (end - taper).min(limit);
    // The major axis (k = 0 for x) and the minor one.
    let k = usize::from(u.y.abs() > u.x.abs());
    let (um, un) = (u[k], u[1 - k]);
    let (pm, pn) = (p0[k], p0[1 - k]);
    let (major_slot, minor_slot) = if k == 0 {
        (win.col_slot, win.row_slot)
    } else {
        (win.row_slot, win.col_slot)
    };
    let fwd = um > 0.0;
    // Current column (major index), the distance at which the line leaves it (m) and the minor
    // coordinate there (cells); the steps of both per column.
    let mut im = pm as i64 as usize;
    let side = if fwd { im as f64 + 1.0 } else { im as f64 };
    let dt = c / um.abs();
    let dn = un / um.abs();
    let t_exit0 = start + (side - pm).abs() * c / um.abs();
    // Columns left before `full`, within the window.
    let room = if fwd { win.n - im } else { im + 1 };
    let cols = if t_exit0 <= full {
        ((((full - t_exit0) / dt) as i64).max(0) as usize + 1).min(room)
    } else {
        0
    };
    let walk = Bulk::start(minor_slot, win.n, q_full, pn, dn, (side - pm).abs());
    marks.len = if fwd {
        walk.run(major_slot[im + 1..im + 1 + cols].iter(), marks)
    } else {
        walk.run(major_slot[im + 2 - cols..im + 2].iter().rev(), marks)
    };
    im = if fwd {
        im + cols
    } else {
        im.wrapping_sub(cols)
    };
    if cols == room {
        // The line left the window (only at a rounding: `full ≤ limit`).
        return;
    }
    let (t_in, n_in) = if cols == 0 {
        (start, pn)
    } else {
        let m = (cols - 1) as f64;
        (t_exit0 + m * dt, pn + ((side - pm).abs() + m) * dn)
    };
    // The tail: cell by cell from the current column's entry.
    let mut cell = [0usize; 2];
    cell[k] = im;
    cell[1 - k] = n_in.clamp(0.0, last) as i64 as usize;
    let p = if t_in == start {
        p0
    } else {
        win.o + u * (t_in * win.inv_cell)
    };
    walk_tail(marks, win, u, &p, cell, t_in, limit, end, taper, k_e);
}

/// The Amanatides–Woo walk of the empty ray from cell `cell`, entered at `p` (cells) at
/// distance `t_in` (m), up to `limit`, with the taper over the last `taper` before `end`.
#[allow(clippy::too_many_arguments)]
pub(super) fn walk_tail(
    marks: &mut Marks<'_>,
    win: &Window<'_>,
    u: &Vector2<f64>,
    p: &Vector2<f64>,
    cell: [usize; 2],
    t_in: f64,
    limit: f64,
    end: f64,
    taper: f64,
    k_e: f64,
) {
    let c = win.cell;
    let axis = |u: f64, p: f64, i: usize| -> (f64, f64) {
        if u > 0.0 {
            (c / u, t_in + ((i + 1) as f64 - p) * c / u)
        } else if u < 0.0 {
            (-c / u, t_in + (i as f64 - p) * c / u)
        } else {
            (f64::INFINITY, f64::INFINITY)
        }
    };
    let (tdx, mut tmx) = axis(u.x, p.x, cell[0]);
    let (tdy, mut tmy) = axis(u.y, p.y, cell[1]);
    let (mut ix, mut iy) = (cell[0], cell[1]);
    let q_full = quantise(k_e);
    let full = end - taper;
    let mut t = t_in;
    while t < limit && ix < win.n && iy < win.n {
        let t_out = tmx.min(tmy);
        let q = if t_out <= full {
            q_full
        } else if t_out < end {
            let x = (end - t_out) / taper;
            quantise(k_e * x * x)
        } else {
            0
        };
        if q > 0 {
            marks.mark(win.slot(ix, iy), 0, q);
        }
        if tmx < tmy {
            ix = if u.x > 0.0 {
                ix + 1
            } else {
                ix.wrapping_sub(1)
            };
            tmx += tdx;
        } else {
            iy = if u.y > 0.0 {
                iy + 1
            } else {
                iy.wrapping_sub(1)
            };
            tmy += tdy;
        }
        t = t_out;
    }
}

/// The occupied footprint of a hit at range `r` (m) along unit `u` from the sensor: the arc of
/// angular width `width` (rad), `|ρ − r| < half_width` (m), sampled at half a cell.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub(super) fn cast_occupied(
    marks: &mut Marks<'_>,
    win: &Window<'_>,
    u: &Vector2<f64>,
    r: f64,
    half_width: f64,
    width: f64,
    k_o: f64,
) {
    let h = 0.5 * win.cell;
    let radial = ceil_usize(2.0 * half_width / h).max(1) + 1;
    let lateral = ceil_usize(r * width / h).clamp(1, 64);
    let normal = Vector2::new(-u.y, u.x);
    let side = win.n as f64;
    let (rc, hc) = (r * win.inv_cell, half_width * win.inv_cell);
    // A local copy: the touched count stays in a register (a panic cannot observe it).
    let mut local = Marks {
        pose: &mut *marks.pose,
        touched: &mut *marks.touched,
        len: marks.len,
    };
    let profile = if radial <= MAX_RADIAL {
        &win.profile[radial * MAX_RADIAL + 1..radial * MAX_RADIAL + radial]
    } else {
        &[]
    };
    for l in 0..lateral {
        // The footprint's directions, by a rotation of u through the small angle δ
        // (|δ| ≤ w/2; the series is exact to 1e-15 for w below a degree).
        let d = if lateral == 1 {
            0.0
        } else {
            width * ((l as f64 + 0.5) / lateral as f64 - 0.5)
        };
        let (s, cs) = (
            d - d * d * d / 6.0,
            1.0 - 0.5 * d * d + d * d * d * d / 24.0,
        );
        let dir = u * cs + normal * s;
        let mut sample = |x: f64, q: u8| {
            // Window cell units; NaN fails the test.
            let p = win.o + dir * (rc + hc * x);
            if q > 0 && p.x >= 0.0 && p.y >= 0.0 && p.x < side && p.y < side {
                // Through i64: a cheaper conversion than to usize on x86-64, and exact here.
                local.mark(win.slot(p.x as i64 as usize, p.y as i64 as usize), 1, q);
            }
        };
        if radial <= MAX_RADIAL {
            profile.iter().for_each(|&(x, q)| sample(x, q));
        } else {
            for j in 1..radial {
                let (x, q) = radial_sample(j, radial, k_o);
                sample(x, q);
            }
        }
    }
    marks.len = local.len;
}

/// Radial sample `j` of `radial` of a footprint: `x = (ρ − r)/Δ_O` and the quantised
/// `k_O g_O = k_O (1 − x²)`.
#[inline(always)]
pub(super) fn radial_sample(j: usize, radial: usize, k_o: f64) -> (f64, u8) {
    let x = 2.0 * j as f64 * (1.0 / radial as f64) - 1.0;
    (x, quantise(k_o * (1.0 - x * x)))
}

/// Largest footprint sampling with a precomputed radial profile (samples per footprint depth).
pub(super) const MAX_RADIAL: usize = 32;
