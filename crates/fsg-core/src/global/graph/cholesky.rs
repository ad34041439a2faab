//! Sparse Cholesky factor `P H Pᵀ = L Lᵀ` of the normal matrix of a pose graph, in 3×3 blocks
//! (one block row per free node), with the minimum-degree order `P` of [`super::ordering`].
//!
//! * Analysis ([`BlockCholesky::analyse`]): the node graph of the active edges, its
//!   minimum-degree order and the block structure of `L` (compressed columns, rows ascending).
//!   It depends on the edge set only and is redone when that changes.
//! * Numeric factorisation ([`BlockCholesky::factor`]): left-looking block Cholesky (George and
//!   Liu, *Computer Solution of Large Sparse Positive Definite Systems*, 1981, §5.5): column
//!   `k` is `A_{·k} − Σ_j L_{·j} L_{kj}ᵀ` over the columns `j < k` with `L_{kj} ≠ 0`, found
//!   with one linked list per row; then `L_{kk} = chol(W_{kk})` and `L_{ik} = W_{ik} L_{kk}⁻ᵀ`.
//!   Its cost is `Σ_k |col k|²` block products, against `Σ_i (envelope width of row i)²` for an
//!   envelope factor in node order.
//! * [`BlockCholesky::solve`]: `H x = r` by `L y = P r`, `Lᵀ z = y`, `x = Pᵀ z`.
//!
//! Every buffer is sized at construction for the worst fill (a full lower triangle of
//! `m (m − 1) / 2` blocks for `m` free nodes); zero-initialised pages the fill never reaches are
//! not touched.

use nalgebra::{Matrix3, Vector3};

use super::ordering::MinimumDegree;

/// End of a linked list.
const NONE: usize = usize::MAX;

/// A pivot not above this fraction of the diagonal element of `H` it comes from is taken as
/// zero: the normal matrix is singular.
pub(super) const PIVOT_EPS: f64 = 1e-12;

/// The normal matrix is singular (some node is not tied to the gauge).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct NotPositiveDefinite;

/// Block sparse Cholesky factor with a fixed capacity. See the [module documentation](self).
#[derive(Debug, Clone)]
pub(super) struct BlockCholesky {
    order: MinimumDegree,
    /// Block rows in use (free nodes).
    n: usize,
    /// Off-diagonal blocks in use.
    nnz: usize,
    /// `perm[k]`: the node block at position `k`; `iperm` its inverse.
    perm: Vec<usize>,
    iperm: Vec<usize>,
    /// Column `k`'s off-diagonal blocks are `col_start[k]..col_start[k + 1]`.
    col_start: Vec<usize>,
    /// Row position of each off-diagonal block.
    rows: Vec<u32>,
    /// Diagonal blocks (9 f64 each, column-major): `H_kk`, then `L_kk`.
    diag: Vec<f64>,
    /// Off-diagonal blocks: `H_ik` (`i > k`, positions), then `L_ik`.
    off: Vec<f64>,
    /// Dense block column being factored.
    work: Vec<f64>,
    /// Per factored column: its next block to apply to a later column.
    next: Vec<usize>,
    /// Per row: the first column of its list of columns to apply; `link` chains the lists.
    head: Vec<usize>,
    link: Vec<usize>,
    /// The solve's vector, in positions.
    y: Vec<f64>,
}

#[inline]
fn get(buf: &[f64], k: usize) -> Matrix3<f64> {
    Matrix3::from_column_slice(&buf[9 * k..9 * k + 9])
}

#[inline]
fn put(buf: &mut [f64], k: usize, m: &Matrix3<f64>) {
    buf[9 * k..9 * k + 9].copy_from_slice(m.as_slice());
}

#[inline]
fn get3(buf: &[f64], k: usize) -> Vector3<f64> {
    Vector3::new(buf[3 * k], buf[3 * k + 1], buf[3 * k + 2])
}

#[inline]
fn put3(buf: &mut [f64], k: usize, v: &Vector3<f64>) {
    buf[3 * k..3 * k + 3].copy_from_slice(v.as_slice());
}

/// Cholesky factor of a symmetric 3×3 block (lower triangle read), with the pivot test against
/// `scale[a]`, the diagonal of `H` the pivot comes from.
#[inline]
fn chol3(a: &Matrix3<f64>, scale: &Vector3<f64>) -> Result<Matrix3<f64>, NotPositiveDefinite> {
    let mut l = Matrix3::zeros();
    for r in 0..3 {
        for c in 0..=r {
            let mut sum = a[(r, c)];
            for m in 0..c {
                sum -= l[(r, m)] * l[(c, m)];
            }
            if c == r {
                if sum.is_nan() || sum <= PIVOT_EPS * scale[r] || sum.is_infinite() {
                    return Err(NotPositiveDefinite);
                }
                l[(r, r)] = sum.sqrt();
            } else {
                l[(r, c)] = sum / l[(c, c)];
            }
        }
    }
    Ok(l)
}

/// `x` with `L x = v`, `L` lower triangular.
#[inline]
fn lower_solve(l: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let x0 = v[0] / l[(0, 0)];
    let x1 = (v[1] - l[(1, 0)] * x0) / l[(1, 1)];
    let x2 = (v[2] - l[(2, 0)] * x0 - l[(2, 1)] * x1) / l[(2, 2)];
    Vector3::new(x0, x1, x2)
}

/// `x` with `Lᵀ x = v`, `L` lower triangular.
#[inline]
fn lower_t_solve(l: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let x2 = v[2] / l[(2, 2)];
    let x1 = (v[1] - l[(2, 1)] * x2) / l[(1, 1)];
    let x0 = (v[0] - l[(1, 0)] * x1 - l[(2, 0)] * x2) / l[(0, 0)];
    Vector3::new(x0, x1, x2)
}

impl BlockCholesky {
    /// Room for `capacity` block rows.
    pub(super) fn new(capacity: usize) -> Self {
        let blocks = capacity * capacity.saturating_sub(1) / 2;
        BlockCholesky {
            order: MinimumDegree::new(capacity),
            n: 0,
            nnz: 0,
            perm: vec![0; capacity],
            iperm: vec![0; capacity],
            col_start: vec![0; capacity + 1],
            rows: vec![0; blocks],
            diag: vec![0.0; 9 * capacity],
            off: vec![0.0; 9 * blocks],
            work: vec![0.0; 9 * capacity],
            next: vec![0; capacity],
            head: vec![NONE; capacity],
            link: vec![NONE; capacity],
            y: vec![0.0; 3 * capacity],
        }
    }

    /// Orders `n` block rows with off-diagonal blocks at the pairs `edges` (`a ≠ b`, both `< n`;
    /// repeats allowed) and lays out the structure of the factor.
    pub(super) fn analyse(&mut self, n: usize, edges: impl Iterator<Item = (usize, usize)>) {
        self.order.reset(n);
        for (a, b) in edges {
            self.order.add_edge(a, b);
        }
        self.n = n;
        self.nnz = self.order.order(
            &mut self.perm,
            &mut self.iperm,
            &mut self.col_start,
            &mut self.rows,
        );
    }

    /// Off-diagonal blocks of the factor (count), the measure of its fill (for tests).
    #[cfg(test)]
    pub(super) fn blocks(&self) -> usize {
        self.nnz
    }

    /// Sets `H = 0` on the analysed structure.
    pub(super) fn clear(&mut self) {
        self.diag[..9 * self.n].fill(0.0);
        self.off[..9 * self.nnz].fill(0.0);
    }

    /// Adds `m` to block `(p, q)` of `H` (node blocks) and `mᵀ` to `(q, p)`; `m` symmetric when
    /// `p = q`. An off-diagonal pair must be one of the analysed edges.
    #[inline]
    pub(super) fn add(&mut self, p: usize, q: usize, m: &Matrix3<f64>) {
        let (pp, pq) = (self.iperm[p], self.iperm[q]);
        if pp == pq {
            let s = get(&self.diag, pp) + m;
            put(&mut self.diag, pp, &s);
            return;
        }
        // Lower triangle in positions: row max, column min.
        let (r, c, block) = if pp > pq {
            (pp, pq, *m)
        } else {
            (pq, pp, m.transpose())
        };
        let col = &self.rows[self.col_start[c]..self.col_start[c + 1]];
        if let Ok(i) = col.binary_search(&(r as u32)) {
            let e = self.col_start[c] + i;
            let s = get(&self.off, e) + block;
            put(&mut self.off, e, &s);
        } else {
            debug_assert!(false, "block ({p}, {q}) outside the analysed structure");
        }
    }

    /// `H_ii ← (1 + λ) H_ii` for every scalar diagonal element (Levenberg–Marquardt damping).
    pub(super) fn damp(&mut self, lambda: f64) {
        for k in 0..self.n {
            for a in 0..3 {
                self.diag[9 * k + 4 * a] *= 1.0 + lambda;
            }
        }
    }

    /// Factors `H` in place.
    pub(super) fn factor(&mut self) -> Result<(), NotPositiveDefinite> {
        let n = self.n;
        self.head[..n].fill(NONE);
        for k in 0..n {
            let (s, t) = (self.col_start[k], self.col_start[k + 1]);
            let akk = get(&self.diag, k);
            let mut wkk = akk;
            for e in s..t {
                let m = get(&self.off, e);
                put(&mut self.work, self.rows[e] as usize, &m);
            }
            // W_{·k} −= L_{·j} L_{kj}ᵀ for every earlier column j with a block in row k.
            let mut j = self.head[k];
            while j != NONE {
                let after = self.link[j];
                let e = self.next[j];
                let end = self.col_start[j + 1];
                let lkj_t = get(&self.off, e).transpose();
                wkk -= lkj_t.transpose() * lkj_t;
                for f in e + 1..end {
                    let i = self.rows[f] as usize;
                    let w = get(&self.work, i) - get(&self.off, f) * lkj_t;
                    put(&mut self.work, i, &w);
                }
                self.next[j] = e + 1;
                if e + 1 < end {
                    let r = self.rows[e + 1] as usize;
                    self.link[j] = self.head[r];
                    self.head[r] = j;
                }
                j = after;
            }
            let lkk = chol3(&wkk, &akk.diagonal())?;
            put(&mut self.diag, k, &lkk);
            // L_{ik} = W_{ik} L_{kk}⁻ᵀ, row by row: L_kk x = (row of W)ᵀ.
            for e in s..t {
                let w = get(&self.work, self.rows[e] as usize);
                let mut l = Matrix3::zeros();
                for r in 0..3 {
                    let x = lower_solve(&lkk, &w.row(r).transpose());
                    l.set_row(r, &x.transpose());
                }
                put(&mut self.off, e, &l);
            }
            if s < t {
                self.next[k] = s;
                let r = self.rows[s] as usize;
                self.link[k] = self.head[r];
                self.head[r] = k;
            }
        }
        Ok(())
    }

    /// `x` with `H x = rhs` (both in node blocks, `3 n` values) from the factor.
    pub(super) fn solve(&mut self, rhs: &[f64], x: &mut [f64]) {
        let n = self.n;
        for k in 0..n {
            let v = get3(rhs, self.perm[k]);
            put3(&mut self.y, k, &v);
        }
        for k in 0..n {
            let yk = lower_solve(&get(&self.diag, k), &get3(&self.y, k));
            put3(&mut self.y, k, &yk);
            for e in self.col_start[k]..self.col_start[k + 1] {
                let i = self.rows[e] as usize;
                let v = get3(&self.y, i) - get(&self.off, e) * yk;
                put3(&mut self.y, i, &v);
            }
        }
        for k in (0..n).rev() {
            let mut v = get3(&self.y, k);
            for e in self.col_start[k]..self.col_start[k + 1] {
                v -= get(&self.off, e).tr_mul(&get3(&self.y, self.rows[e] as usize));
            }
            let zk = lower_t_solve(&get(&self.diag, k), &v);
            put3(&mut self.y, k, &zk);
        }
        for k in 0..n {
            let v = get3(&self.y, k);
            put3(x, self.perm[k], &v);
        }
    }

    /// `H` before factoring, dense, in node blocks (for tests).
    #[cfg(test)]
    pub(super) fn dense(&self) -> nalgebra::DMatrix<f64> {
        let mut h = nalgebra::DMatrix::zeros(3 * self.n, 3 * self.n);
        for k in 0..self.n {
            let p = self.perm[k];
            h.fixed_view_mut::<3, 3>(3 * p, 3 * p)
                .copy_from(&get(&self.diag, k));
            for e in self.col_start[k]..self.col_start[k + 1] {
                let q = self.perm[self.rows[e] as usize];
                let m = get(&self.off, e);
                h.fixed_view_mut::<3, 3>(3 * q, 3 * p).copy_from(&m);
                h.fixed_view_mut::<3, 3>(3 * p, 3 * q)
                    .copy_from(&m.transpose());
            }
        }
        h
    }

    /// `L`, dense, in positions (for tests).
    #[cfg(test)]
    pub(super) fn dense_factor(&self) -> nalgebra::DMatrix<f64> {
        let mut l = nalgebra::DMatrix::zeros(3 * self.n, 3 * self.n);
        for k in 0..self.n {
            l.fixed_view_mut::<3, 3>(3 * k, 3 * k)
                .copy_from(&get(&self.diag, k));
            for e in self.col_start[k]..self.col_start[k + 1] {
                let i = self.rows[e] as usize;
                l.fixed_view_mut::<3, 3>(3 * i, 3 * k)
                    .copy_from(&get(&self.off, e));
            }
        }
        l
    }

    /// The node block at each position (for tests).
    #[cfg(test)]
    pub(super) fn perm(&self) -> &[usize] {
        &self.perm[..self.n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A random SPD block matrix on a chain with loops; the factor reproduces `P H Pᵀ` and the
    /// solve matches nalgebra's dense Cholesky; a singular matrix is refused.
    #[test]
    fn factor_and_solve_match_dense() {
        let n = 40;
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut pairs: Vec<(usize, usize)> = (1..n).map(|k| (k - 1, k)).collect();
        for k in (6..n).step_by(4) {
            pairs.push((((rnd() + 0.5) * (k - 3) as f64) as usize, k));
            pairs.push((k, k / 3));
        }
        let mut f = BlockCholesky::new(n + 5);
        f.analyse(n, pairs.iter().copied());
        f.clear();
        for &(a, b) in &pairs {
            // J = [J_a J_b] random, H += Jᵀ J: SPD blocks, the structure of the pairs.
            let ja = Matrix3::from_fn(|_, _| rnd());
            let jb = Matrix3::from_fn(|_, _| rnd());
            f.add(a, a, &(ja.transpose() * ja));
            f.add(b, b, &(jb.transpose() * jb));
            f.add(a, b, &(ja.transpose() * jb));
        }
        f.add(0, 0, &Matrix3::identity());
        let h = f.dense();
        f.factor().unwrap();
        let l = f.dense_factor();
        let mut p = DMatrix::zeros(3 * n, 3 * n);
        for (k, &v) in f.perm().iter().enumerate() {
            for a in 0..3 {
                p[(3 * k + a, 3 * v + a)] = 1.0;
            }
        }
        let php = &p * &h * p.transpose();
        let err = (&l * l.transpose() - &php).amax();
        assert!(err < 1e-12 * php.amax(), "{err}");
        let rhs = DVector::from_fn(3 * n, |i, _| (i as f64 * 0.37).sin());
        let mut x = vec![0.0; 3 * n];
        f.solve(rhs.as_slice(), &mut x);
        let reference = h.clone().cholesky().unwrap().solve(&rhs);
        let err = (DVector::from_column_slice(&x) - &reference).amax();
        assert!(err < 1e-9 * reference.amax(), "{err}");
        // The gauge block removed: H is singular (its rows sum to a null vector only without
        // it), so a pivot vanishes.
        f.clear();
        for &(a, b) in &pairs {
            let j = Matrix3::identity();
            f.add(a, a, &j);
            f.add(b, b, &j);
            f.add(a, b, &(-j));
        }
        assert_eq!(f.factor(), Err(NotPositiveDefinite));
    }
}
