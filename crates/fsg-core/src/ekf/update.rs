//! Joint EKF update with stacked implicit measurements (§10.5), Joseph form, fused with the exact
//! centering (§10.6). O(n² p) for n features and p pairings; every buffer is preallocated.
//!
//! With `U = P Hᵀ` (N × z), `S = H U + R` (z × z, `R = blockdiag(G_k C_Ek G_kᵀ)`) and
//! `K = U S⁻¹`, the Joseph form
//! `P' = (I − K H) P (I − K H)ᵀ + K R Kᵀ = P − K Uᵀ − U Kᵀ + K S Kᵀ`
//! holds for any gain K (it is not the simplified `(I − K H) P`). Writing `A = ½ K S − U`, it is
//! the symmetric rank-2z update `P' = P + A Kᵀ + K Aᵀ`, evaluated on the upper triangle and
//! mirrored, so `P'` is exactly symmetric. The estimated perturbation is `p̂ = −K h`.
//!
//! Centering: `P ← K_c P' K_cᵀ`, `K_c = blockdiag(R3(−d̂_φ), diag(cos p̂_φ, 1), …)`. The segment
//! part is a diagonal scaling, applied inside the same pass; the robot part mixes only the first
//! three rows and columns (O(n)).

use nalgebra::{Matrix3, Vector3};

use super::jcbb::Candidate;
use super::map::{feature_index, StochasticMap};
use crate::geometry::{rot3, Pose2};

/// Preallocated buffers of the joint update.
#[derive(Debug, Clone)]
pub struct UpdateBuffers {
    zmax: usize,
    /// `[A | K]` row-major, N × 2z (stride `2·zmax`).
    x: Vec<f64>,
    /// `[K | A]` row-major, N × 2z.
    yk: Vec<f64>,
    /// `U = P Hᵀ`, row-major N × z (stride `zmax`).
    u: Vec<f64>,
    /// `S`, then its Cholesky factor (lower), row-major z × z (stride `zmax`).
    s: Vec<f64>,
    /// Stacked innovation `h`.
    h: Vec<f64>,
    /// Scratch of length z.
    tmp: Vec<f64>,
    /// Second scratch of length z.
    v: Vec<f64>,
    /// Estimated perturbation `p̂ = −K h`, length N.
    p_hat: Vec<f64>,
    /// Centering scale per state index.
    kc: Vec<f64>,
}

impl UpdateBuffers {
    /// Buffers for a state of up to `nmax` components and up to `pmax` pairings.
    pub fn new(nmax: usize, pmax: usize) -> Self {
        let zmax = 2 * pmax.max(1);
        UpdateBuffers {
            zmax,
            x: vec![0.0; nmax * 2 * zmax],
            yk: vec![0.0; nmax * 2 * zmax],
            u: vec![0.0; nmax * zmax],
            s: vec![0.0; zmax * zmax],
            h: vec![0.0; zmax],
            tmp: vec![0.0; zmax],
            v: vec![0.0; zmax],
            p_hat: vec![0.0; nmax],
            kc: vec![1.0; nmax],
        }
    }
}

/// Why a joint update was refused (the state is left unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateFailure {
    /// `S` is not numerically positive definite.
    SingularInnovation,
    /// The update produced a non-finite value.
    NonFinite,
}

/// In-place Cholesky of the leading z × z block of `s` (row-major, stride `st`); lower factor.
fn cholesky(s: &mut [f64], st: usize, z: usize) -> bool {
    for j in 0..z {
        let mut d = s[j * st + j];
        for k in 0..j {
            d -= s[j * st + k] * s[j * st + k];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        s[j * st + j] = d;
        for i in j + 1..z {
            let mut v = s[i * st + j];
            for k in 0..j {
                v -= s[i * st + k] * s[j * st + k];
            }
            s[i * st + j] = v / d;
        }
    }
    true
}

/// Solves `L Lᵀ x = b` in place (`L` lower, row-major, stride `st`).
fn chol_solve(l: &[f64], st: usize, z: usize, b: &mut [f64]) {
    for i in 0..z {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * st + k] * b[k];
        }
        b[i] = v / l[i * st + i];
    }
    for i in (0..z).rev() {
        let mut v = b[i];
        for k in i + 1..z {
            v -= l[k * st + i] * b[k];
        }
        b[i] = v / l[i * st + i];
    }
}

/// Result of a successful joint update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointUpdate {
    /// Normalised innovation squared `hᵀ S⁻¹ h` (dimensionless).
    pub nis: f64,
    /// Its degrees of freedom `2p`.
    pub dof: usize,
    /// The robot perturbation folded into the estimate, `d̂_R` (robot frame, m, m, rad).
    pub robot_correction: Pose2,
}

/// The joint update with the pairings `pairs` (candidates of the chosen hypothesis), followed by
/// the centering. On failure nothing is modified.
pub fn joint_update(
    map: &mut StochasticMap,
    buf: &mut UpdateBuffers,
    pairs: &[Candidate],
) -> Result<JointUpdate, UpdateFailure> {
    let p = pairs.len();
    if p == 0 {
        return Ok(JointUpdate {
            nis: 0.0,
            dof: 0,
            robot_correction: Pose2::IDENTITY,
        });
    }
    let z = 2 * p;
    innovation_covariance(map, buf, pairs);
    // S is factorised in place; K S is recomputed from the factor as L (Lᵀ K_r) below, which
    // keeps the Joseph form's own round-off (K S differs from U by the solve's error).
    if !cholesky(&mut buf.s, buf.zmax, z) {
        return Err(UpdateFailure::SingularInnovation);
    }
    // NIS = hᵀ S⁻¹ h.
    buf.tmp[..z].copy_from_slice(&buf.h[..z]);
    chol_solve(&buf.s, buf.zmax, z, &mut buf.tmp[..z]);
    let nis: f64 = (0..z).map(|i| buf.h[i] * buf.tmp[i]).sum();
    gain_rows(map.dim(), buf, z)?;
    centering_scales(map, buf);
    joseph_covariance(map, buf, z);
    let d_r = center_robot_and_fold(map, buf);
    Ok(JointUpdate {
        nis,
        dof: z,
        robot_correction: d_r,
    })
}

/// `U = P Hᵀ`, the innovations `h` and their covariance `S = H U + R` (symmetrised) of the
/// `z = 2p` rows of the pairings, into `buf`.
// Index loops mirror the block formulas (several buffers indexed by the same i).
#[allow(clippy::needless_range_loop)]
fn innovation_covariance(map: &StochasticMap, buf: &mut UpdateBuffers, pairs: &[Candidate]) {
    let z = 2 * pairs.len();
    let zs = buf.zmax;
    let n = map.dim();
    let (pm, st) = map.raw();
    // U = P Hᵀ: column block k is P[:,0..3] H_Rkᵀ + P[:,f..f+2] H_Fkᵀ.
    for r in 0..n {
        let row = &pm[r * st..r * st + n];
        for (k, c) in pairs.iter().enumerate() {
            let f = feature_index(c.feature);
            for t in 0..2 {
                let hr = c.pairing.h_r.row(t);
                let hf = c.pairing.h_f.row(t);
                buf.u[r * zs + 2 * k + t] = row[0] * hr[0]
                    + row[1] * hr[1]
                    + row[2] * hr[2]
                    + row[f] * hf[0]
                    + row[f + 1] * hf[1];
            }
        }
    }
    // S = H U + R.
    for (k, c) in pairs.iter().enumerate() {
        let f = feature_index(c.feature);
        for t in 0..2 {
            let hr = c.pairing.h_r.row(t);
            let hf = c.pairing.h_f.row(t);
            for col in 0..z {
                let v = hr[0] * buf.u[col]
                    + hr[1] * buf.u[zs + col]
                    + hr[2] * buf.u[2 * zs + col]
                    + hf[0] * buf.u[f * zs + col]
                    + hf[1] * buf.u[(f + 1) * zs + col];
                buf.s[(2 * k + t) * zs + col] = v;
            }
            buf.h[2 * k + t] = c.pairing.h[t];
        }
        for t in 0..2 {
            for v in 0..2 {
                buf.s[(2 * k + t) * zs + 2 * k + v] += c.r[(t, v)];
            }
        }
    }
    for a in 0..z {
        for b in a + 1..z {
            let v = 0.5 * (buf.s[a * zs + b] + buf.s[b * zs + a]);
            buf.s[a * zs + b] = v;
            buf.s[b * zs + a] = v;
        }
    }
}

/// Rows `K_r = S⁻¹ U_r` of the gain and `A_r = ½ (K S)_r − U_r`, packed for the covariance
/// pass, and the perturbation estimate `p̂ = −K h`, for the `n` rows of the state.
#[allow(clippy::needless_range_loop)]
fn gain_rows(n: usize, buf: &mut UpdateBuffers, z: usize) -> Result<(), UpdateFailure> {
    let zs = buf.zmax;
    // Rows K_r = S⁻¹ U_r and A_r = ½ (K S)_r − U_r, with (K S)_r = L (Lᵀ K_r) since S = L Lᵀ.
    // Rows of [A | K] and [K | A] packed with the stride 2z of this update (not 2·zmax): the
    // O(n²) pass below then reads contiguous memory instead of a power-of-two stride.
    let w = 2 * z;
    for r in 0..n {
        let kr = &mut buf.tmp[..z];
        kr.copy_from_slice(&buf.u[r * zs..r * zs + z]);
        chol_solve(&buf.s, zs, z, kr);
        // p̂_r = −K_r h.
        let mut ph = 0.0;
        for i in 0..z {
            ph -= kr[i] * buf.h[i];
        }
        buf.p_hat[r] = ph;
        // v = Lᵀ K_r, v_k = Σ_{i≥k} L_ik K_ri; then (K S)_r = L v.
        for i in 0..z {
            buf.x[r * w + z + i] = kr[i]; // K part of [A | K]
            buf.yk[i * n + r] = kr[i]; // K part of [K | A], stored by columns
        }
        for k in 0..z {
            let mut v = 0.0;
            for i in k..z {
                v += buf.s[i * zs + k] * kr[i];
            }
            buf.v[k] = v;
        }
        for i in 0..z {
            let mut ks = 0.0;
            for k in 0..=i {
                ks += buf.s[i * zs + k] * buf.v[k];
            }
            let a = 0.5 * ks - buf.u[r * zs + i];
            buf.x[r * w + i] = a;
            buf.yk[(z + i) * n + r] = a;
        }
        if !ph.is_finite() {
            return Err(UpdateFailure::NonFinite);
        }
    }
    Ok(())
}

/// The centering scales of the covariance: cos p̂_φ on each feature's d_y index, 1 elsewhere
/// (the robot is handled by [`center_robot_and_fold`]).
fn centering_scales(map: &StochasticMap, buf: &mut UpdateBuffers) {
    let n = map.dim();
    buf.kc[..n].fill(1.0);
    for j in 0..map.len() {
        let k = feature_index(j);
        buf.kc[k] = buf.p_hat[k + 1].cos();
    }
}

/// The Joseph-form covariance with the centering, into the map.
fn joseph_covariance(map: &mut StochasticMap, buf: &UpdateBuffers, z: usize) {
    let n = map.dim();
    let w = 2 * z;
    // P' = K_c (P + A Kᵀ + K Aᵀ) K_cᵀ on the upper triangle, then mirrored. Row r of the upper
    // triangle gets Σ_t X_rt Y_t[r..n] with the columns Y_t of [K | A] stored contiguously:
    // four columns per pass over the row (zz = 4p), in a fixed order (deterministic), so the
    // inner loop is a vectorisable multiply-add over contiguous memory.
    let zz = 2 * z;
    {
        let (pm, st) = map.raw_mut();
        let yt = &buf.yk[..zz * n];
        for r in 0..n {
            let xr = &buf.x[r * w..r * w + zz];
            let row = &mut pm[r * st + r..r * st + n];
            for t in (0..zz).step_by(4) {
                let (x0, x1, x2, x3) = (xr[t], xr[t + 1], xr[t + 2], xr[t + 3]);
                let y0 = &yt[t * n + r..(t + 1) * n];
                let y1 = &yt[(t + 1) * n + r..(t + 2) * n];
                let y2 = &yt[(t + 2) * n + r..(t + 3) * n];
                let y3 = &yt[(t + 3) * n + r..(t + 4) * n];
                for ((((p, a), b), c), d) in row.iter_mut().zip(y0).zip(y1).zip(y2).zip(y3) {
                    *p += (x0 * a + x1 * b) + (x2 * c + x3 * d);
                }
            }
            let kr = buf.kc[r];
            for (p, kc) in row.iter_mut().zip(&buf.kc[r..n]) {
                *p *= kr * kc;
            }
        }
        mirror_upper(pm, st, n);
    }
}

/// The robot part of the centering (`R3(−d̂_φ)` on the first three rows and columns of `P`) and
/// the folding of the estimated perturbations `buf.p_hat` into the estimates (§10.6); F's
/// endpoints follow its new frame. Returns `d̂_R`.
fn center_robot_and_fold(map: &mut StochasticMap, buf: &UpdateBuffers) -> Pose2 {
    let n = map.dim();
    // Robot centering: R3(−d̂_φ) on the first three rows and columns.
    let d_r = Pose2 {
        x: buf.p_hat[0],
        y: buf.p_hat[1],
        phi: buf.p_hat[2],
    };
    let m = rot3(-d_r.phi);
    {
        let (pm, st) = map.raw_mut();
        let prr = Matrix3::from_fn(|i, j| pm[i * st + j]);
        let new_rr = m * prr * m.transpose();
        for c in 3..n {
            let v = m * Vector3::new(pm[c], pm[st + c], pm[2 * st + c]);
            for i in 0..3 {
                pm[i * st + c] = v[i];
                pm[c * st + i] = v[i];
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                pm[i * st + j] = 0.5 * (new_rr[(i, j)] + new_rr[(j, i)]);
            }
        }
    }
    // Fold the perturbations into the estimates (§10.6); endpoints follow F's new frame.
    let robot = map.robot().compose(&d_r);
    *map.robot_mut() = robot;
    for (j, f) in map.features_mut().iter_mut().enumerate() {
        let k = feature_index(j);
        let (py, pphi) = (buf.p_hat[k], buf.p_hat[k + 1]);
        f.location = f.location.compose(&Pose2::new(0.0, py, pphi));
        let (s, c) = pphi.sin_cos();
        let a = f.s_min * c - py * s;
        let b = f.s_max * c - py * s;
        f.s_min = a.min(b);
        f.s_max = a.max(b);
    }
    d_r
}

/// Copies the upper triangle of the leading n × n block onto the lower one, in cache tiles.
fn mirror_upper(pm: &mut [f64], st: usize, n: usize) {
    const T: usize = 32;
    for rb in (0..n).step_by(T) {
        for cb in (rb..n).step_by(T) {
            for r in rb..(rb + T).min(n) {
                for c in cb.max(r + 1)..(cb + T).min(n) {
                    pm[c * st + r] = pm[r * st + c];
                }
            }
        }
    }
}
