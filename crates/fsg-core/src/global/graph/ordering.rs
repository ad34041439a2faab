//! Minimum-degree ordering of the free nodes of a pose graph, and the block structure of the
//! Cholesky factor it gives.
//!
//! The elimination graph (Rose, "A graph-theoretic study of the numerical solution of sparse
//! positive definite systems of linear equations", 1972) starts as the node graph of the normal
//! matrix `H`: vertex `v` for the 3×3 block row of node `v`, an edge for each non-zero
//! off-diagonal block. Eliminating `v` (one block step of Cholesky) joins all its remaining
//! neighbours into a clique and removes `v`; those neighbours are exactly the non-zero blocks
//! of column `v` of the factor `L`. The minimum-degree rule (Tinney and Walker's scheme 2,
//! Proc. IEEE 55(11), 1967; George and Liu, "The evolution of the minimum degree ordering
//! algorithm", SIAM Review 31(1), 1989, §2) eliminates a vertex of smallest current degree at
//! each step, which keeps the cliques, hence the fill, small: a chain fills nothing, and a loop
//! edge to a distant node fills along the shorter side of its cycle only, where an envelope
//! factor in node order fills the whole band between the two nodes.
//!
//! The graph is held as one bit set per vertex, so an elimination costs `O(deg · n / 64)` word
//! operations and the whole ordering `O(n² + Σ deg · n / 64)`; with at most 2047 free nodes that
//! is well below one numeric factorisation. Ties go to the lowest node index, so the order is a
//! function of the edge set alone. Nothing is allocated after [`MinimumDegree::new`].

/// Bit-set elimination graph with room for a fixed number of vertices.
#[derive(Debug, Clone)]
pub(super) struct MinimumDegree {
    /// Words per bit-set row at full capacity (the row stride of `adj`).
    stride: usize,
    /// Vertices in use (`≤ capacity`).
    n: usize,
    /// Row `v` (`adj[v·stride..]`): the current neighbours of `v`.
    adj: Vec<u64>,
    /// The eliminated vertex's row, copied before its neighbours are updated.
    pivot: Vec<u64>,
    /// Current degree of each vertex.
    degree: Vec<u32>,
    /// Whether each vertex is eliminated.
    done: Vec<bool>,
}

impl MinimumDegree {
    /// Room for `capacity` vertices (allocates `capacity² / 8` bytes).
    pub(super) fn new(capacity: usize) -> Self {
        let stride = capacity.div_ceil(64);
        MinimumDegree {
            stride,
            n: 0,
            adj: vec![0; capacity * stride],
            pivot: vec![0; stride],
            degree: vec![0; capacity],
            done: vec![false; capacity],
        }
    }

    /// Starts a graph of `n ≤ capacity` vertices and no edges.
    pub(super) fn reset(&mut self, n: usize) {
        debug_assert!(n <= self.degree.len());
        self.n = n;
        let words = n.div_ceil(64);
        for v in 0..n {
            self.adj[v * self.stride..v * self.stride + words].fill(0);
        }
    }

    /// Joins vertices `a ≠ b` (both `< n`); repeated edges are one edge.
    pub(super) fn add_edge(&mut self, a: usize, b: usize) {
        debug_assert!(a != b && a < self.n && b < self.n);
        self.adj[a * self.stride + b / 64] |= 1 << (b % 64);
        self.adj[b * self.stride + a / 64] |= 1 << (a % 64);
    }

    /// Eliminates every vertex in minimum-degree order. Writes the order (`perm[k]` is the
    /// vertex eliminated at step `k`, `iperm` its inverse) and the structure of the factor in
    /// compressed columns: the rows of column `k` are `rows[col_start[k]..col_start[k + 1]]`, the
    /// steps of the vertices adjacent to `perm[k]` when it was eliminated, ascending (all `> k`).
    /// Returns the number of off-diagonal blocks, at most `n (n − 1) / 2`. `rows` must hold that
    /// many; the other slices `n` (`col_start`: `n + 1`). The graph is consumed.
    pub(super) fn order(
        &mut self,
        perm: &mut [usize],
        iperm: &mut [usize],
        col_start: &mut [usize],
        rows: &mut [u32],
    ) -> usize {
        let (n, stride) = (self.n, self.stride);
        let words = n.div_ceil(64);
        for v in 0..n {
            self.degree[v] = popcount(&self.adj[v * stride..v * stride + words]);
            self.done[v] = false;
        }
        let mut nnz = 0;
        for step in 0..n {
            let mut v = 0;
            let mut best = u32::MAX;
            for (u, (&d, &done)) in self.degree[..n].iter().zip(&self.done[..n]).enumerate() {
                if !done && d < best {
                    best = d;
                    v = u;
                }
            }
            self.done[v] = true;
            perm[step] = v;
            iperm[v] = step;
            col_start[step] = nnz;
            self.pivot[..words].copy_from_slice(&self.adj[v * stride..v * stride + words]);
            for w in 0..words {
                let mut bits = self.pivot[w];
                while bits != 0 {
                    let u = 64 * w + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    rows[nnz] = u as u32;
                    nnz += 1;
                    // The clique of v's neighbours, without v and without a self-edge.
                    let ru = &mut self.adj[u * stride..u * stride + words];
                    for (a, p) in ru.iter_mut().zip(&self.pivot[..words]) {
                        *a |= p;
                    }
                    ru[u / 64] &= !(1 << (u % 64));
                    ru[v / 64] &= !(1 << (v % 64));
                    self.degree[u] = popcount(ru);
                }
            }
        }
        col_start[n] = nnz;
        for r in &mut rows[..nnz] {
            *r = iperm[*r as usize] as u32;
        }
        for k in 0..n {
            rows[col_start[k]..col_start[k + 1]].sort_unstable();
        }
        nnz
    }
}

#[inline]
fn popcount(words: &[u64]) -> u32 {
    words.iter().map(|w| w.count_ones()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(n: usize, edges: &[(usize, usize)]) -> (Vec<usize>, Vec<usize>, Vec<usize>, Vec<u32>) {
        let mut md = MinimumDegree::new(n + 3);
        md.reset(n);
        for &(a, b) in edges {
            md.add_edge(a, b);
        }
        let (mut perm, mut iperm, mut cs) = (vec![0; n], vec![0; n], vec![0; n + 1]);
        let mut rows = vec![0; n * n.saturating_sub(1) / 2];
        let nnz = md.order(&mut perm, &mut iperm, &mut cs, &mut rows);
        rows.truncate(nnz);
        (perm, iperm, cs, rows)
    }

    /// Structure of the factor by dense symbolic elimination in the given order: the reference.
    fn dense_fill(n: usize, edges: &[(usize, usize)], perm: &[usize]) -> Vec<Vec<u32>> {
        let mut iperm = vec![0; n];
        for (k, &v) in perm.iter().enumerate() {
            iperm[v] = k;
        }
        let mut a = vec![vec![false; n]; n];
        for &(x, y) in edges {
            let (p, q) = (iperm[x], iperm[y]);
            a[p][q] = true;
            a[q][p] = true;
        }
        let mut cols = Vec::new();
        for k in 0..n {
            let nb: Vec<usize> = (k + 1..n).filter(|&i| a[i][k]).collect();
            for &i in &nb {
                for &j in &nb {
                    if i != j {
                        a[i][j] = true;
                    }
                }
            }
            cols.push(nb.iter().map(|&i| i as u32).collect());
        }
        cols
    }

    #[test]
    fn a_chain_fills_nothing() {
        let n = 50;
        let edges: Vec<_> = (1..n).map(|k| (k - 1, k)).collect();
        let (perm, iperm, cs, rows) = run(n, &edges);
        assert_eq!(rows.len(), n - 1);
        for k in 0..n {
            assert_eq!(iperm[perm[k]], k);
        }
        assert_eq!(cs[n], n - 1);
    }

    /// The structure equals dense symbolic elimination in the same order, the order is a
    /// permutation, and on a chain with loop edges to distant nodes the fill is a small part of
    /// what elimination in node order (the envelope) gives (measured: 512 blocks against 2,011).
    #[test]
    fn structure_matches_dense_elimination_and_beats_node_order() {
        let n = 200;
        let mut edges: Vec<_> = (1..n).map(|k| (k - 1, k)).collect();
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        for k in (20..n).step_by(7) {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            edges.push(((s % (k as u64 - 10)) as usize, k));
        }
        edges.push((5, 5 + 1)); // a repeated edge
        let (perm, iperm, cs, rows) = run(n, &edges);
        let mut seen = vec![false; n];
        for &v in &perm {
            assert!(!seen[v]);
            seen[v] = true;
        }
        for v in 0..n {
            assert_eq!(perm[iperm[v]], v);
        }
        let reference = dense_fill(n, &edges, &perm);
        for k in 0..n {
            assert_eq!(&rows[cs[k]..cs[k + 1]], &reference[k][..], "column {k}");
        }
        let identity: Vec<usize> = (0..n).collect();
        let natural: usize = dense_fill(n, &edges, &identity).iter().map(Vec::len).sum();
        assert!(
            3 * rows.len() < natural,
            "{} blocks against {natural} in node order",
            rows.len()
        );
    }

    #[test]
    fn reset_forgets_the_previous_graph() {
        let mut md = MinimumDegree::new(70);
        let (mut perm, mut iperm, mut cs) = (vec![0; 70], vec![0; 70], vec![0; 71]);
        let mut rows = vec![0; 70 * 69 / 2];
        md.reset(70);
        for k in 0..69 {
            md.add_edge(k, 69);
            md.add_edge(k, (k + 1) % 69);
        }
        md.order(&mut perm, &mut iperm, &mut cs, &mut rows);
        md.reset(66);
        for k in 1..66 {
            md.add_edge(k - 1, k);
        }
        assert_eq!(md.order(&mut perm, &mut iperm, &mut cs, &mut rows), 65);
    }
}
