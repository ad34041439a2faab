//! Tests of the filter against dense reference formulas and constructed association cases.
#![allow(clippy::needless_range_loop)] // index loops mirror the hypothesis notation

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, SMatrix, SVector, Vector3};

use super::map::feature_index;
use super::*;
use crate::geometry::{rot3, spmodel_jacobian, wrap_angle};

fn obs(x: f64, y: f64, phi: f64, s0: f64, s1: f64, sy: f64, sphi: f64) -> Segment {
    Segment {
        location: Pose2::new(x, y, phi),
        covariance: Matrix2::new(sy * sy, 0.1 * sy * sphi, 0.1 * sy * sphi, sphi * sphi),
        s_min: s0,
        s_max: s1,
        points: 20,
        first_beam: 0,
        last_beam: 19,
    }
}

fn dense_p(map: &StochasticMap) -> DMatrix<f64> {
    let n = map.dim();
    let mut v = vec![0.0; n * n];
    map.copy_covariance_into(&mut v);
    DMatrix::from_row_slice(n, n, &v)
}

/// A map with three walls, a correlated covariance and a robot that has moved.
fn small_filter() -> EkfSlam {
    let cov = Matrix3::new(
        0.01, 0.002, 0.001, 0.002, 0.02, 0.0005, 0.001, 0.0005, 0.004,
    );
    let mut f =
        EkfSlam::with_initial_pose(EkfConfig::default(), Pose2::new(0.5, -0.2, 0.1), &cov).unwrap();
    let walls = [
        obs(2.0, 1.0, 1.4, -1.0, 1.5, 0.02, 0.01),
        obs(-1.0, 2.0, 0.2, -2.0, 2.0, 0.03, 0.02),
        obs(3.0, -2.0, 2.9, -0.5, 0.5, 0.01, 0.015),
    ];
    let r = f.update(&walls).unwrap();
    assert_eq!((r.added, r.matched), (3, 0));
    let q = Matrix3::new(0.002, 0.0, 0.0001, 0.0, 0.001, 0.0, 0.0001, 0.0, 0.0008);
    f.predict(&Pose2::new(0.3, 0.05, 0.08), &q).unwrap();
    f
}

#[test]
fn motion_jacobian_matches_finite_differences() {
    // §13 check 7: d_k(d_{k−1}, d_odo) = ⊖(x̂ ⊕ û) ⊕ (x̂ ⊕ d_{k−1}) ⊕ (û ⊕ d_odo) has Jacobian
    // [J(⊖û), I].
    let x = Pose2::new(1.0, -2.0, 2.2);
    let u = Pose2::new(0.4, -0.1, 0.3);
    let f = |d: &SVector<f64, 6>| {
        let dp = Pose2::new(d[0], d[1], d[2]);
        let du = Pose2::new(d[3], d[4], d[5]);
        x.compose(&u)
            .inverse()
            .compose(&x.compose(&dp))
            .compose(&u.compose(&du))
            .to_vector()
    };
    let h = 1e-7;
    let mut n = SMatrix::<f64, 3, 6>::zeros();
    for k in 0..6 {
        let mut p = SVector::<f64, 6>::zeros();
        p[k] = h;
        let mut d = f(&p) - f(&-p);
        d[2] = wrap_angle(d[2]);
        n.set_column(k, &(d / (2.0 * h)));
    }
    let mut expect = SMatrix::<f64, 3, 6>::zeros();
    expect
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&spmodel_jacobian(&u.inverse()));
    expect
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&Matrix3::identity());
    assert!((n - expect).abs().max() < 1e-6, "{n} vs {expect}");
}

#[test]
fn predict_matches_dense_motion_model() {
    let mut f = small_filter();
    let before = dense_p(f.map());
    let robot = f.robot();
    let u = Pose2::new(0.5, 0.1, -0.2);
    let q = Matrix3::new(
        0.003, 0.0002, 0.0, 0.0002, 0.002, 0.0001, 0.0, 0.0001, 0.001,
    );
    f.predict(&u, &q).unwrap();
    let n = f.map().dim();
    let mut big_f = DMatrix::<f64>::identity(n, n);
    big_f
        .view_mut((0, 0), (3, 3))
        .copy_from(&spmodel_jacobian(&u.inverse()));
    let mut big_q = DMatrix::<f64>::zeros(n, n);
    big_q.view_mut((0, 0), (3, 3)).copy_from(&q);
    let expect = &big_f * before * big_f.transpose() + big_q;
    assert!((dense_p(f.map()) - expect).abs().max() < 1e-15);
    assert_eq!(f.robot(), robot.compose(&u));
    assert!(f.predict(&Pose2::new(f64::NAN, 0.0, 0.0), &q).is_err());
    assert!(f.predict(&u, &(-q)).is_err());
}

#[test]
fn augmentation_matches_dense_jacobian() {
    let mut f = small_filter();
    let before = dense_p(f.map());
    let robot = f.robot();
    let o = obs(1.0, 3.0, -0.7, -0.4, 0.9, 0.02, 0.01);
    // Far from every wall: a new feature.
    let r = f.update(&[o]).unwrap();
    assert_eq!((r.added, r.matched), (1, 0));
    let n = before.nrows();
    let a = pairing::new_feature_jacobian(&o.location);
    let mut j = DMatrix::<f64>::zeros(n + 2, n);
    j.view_mut((0, 0), (n, n)).fill_with_identity();
    j.view_mut((n, 0), (2, 3)).copy_from(&a);
    let mut ce = DMatrix::<f64>::zeros(n + 2, n + 2);
    ce.view_mut((n, n), (2, 2)).copy_from(&o.covariance);
    let expect = &j * before * j.transpose() + ce;
    assert!((dense_p(f.map()) - expect).abs().max() < 1e-15);
    let feat = f.map().feature(3);
    assert_eq!(feat.location, robot.compose(&o.location));
    assert_eq!((feat.s_min, feat.s_max), (o.s_min, o.s_max));
}

/// Observations of the three walls of `small_filter` from the current estimate, perturbed.
fn reobservations(f: &EkfSlam) -> [Segment; 3] {
    let robot = f.robot();
    let mut out = [obs(0.0, 0.0, 0.0, 0.0, 1.0, 0.02, 0.01); 3];
    let offs = [(0.02, -0.01), (-0.015, 0.012), (0.01, 0.005)];
    for (j, o) in out.iter_mut().enumerate() {
        let w = f.map().feature(j).location;
        let x_re = robot
            .inverse()
            .compose(&w)
            .compose(&Pose2::new(0.3, offs[j].0, offs[j].1));
        *o = obs(x_re.x, x_re.y, x_re.phi, -0.8, 0.8, 0.02, 0.01);
    }
    out
}

#[test]
fn joint_update_matches_dense_joseph_and_centering() {
    let mut f = small_filter();
    let o = reobservations(&f);
    f.associate(&o).unwrap();
    let pairs: Vec<Candidate> = (0..3)
        .map(|i| *f.association().paired_candidate(i).unwrap())
        .collect();
    assert_eq!(
        pairs.iter().map(|c| c.feature).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    let p = dense_p(f.map());
    let n = p.nrows();
    let z = 2 * pairs.len();
    let mut h = DMatrix::<f64>::zeros(z, n);
    let mut r = DMatrix::<f64>::zeros(z, z);
    let mut hv = DVector::<f64>::zeros(z);
    for (k, c) in pairs.iter().enumerate() {
        h.view_mut((2 * k, 0), (2, 3)).copy_from(&c.pairing.h_r);
        h.view_mut((2 * k, feature_index(c.feature)), (2, 2))
            .copy_from(&c.pairing.h_f);
        r.view_mut((2 * k, 2 * k), (2, 2)).copy_from(&c.r);
        hv.rows_mut(2 * k, 2).copy_from(&c.pairing.h);
    }
    let s = &h * &p * h.transpose() + &r;
    let s_inv = s.clone().try_inverse().unwrap();
    let k = &p * h.transpose() * &s_inv;
    let ikh = DMatrix::<f64>::identity(n, n) - &k * &h;
    let pj = &ikh * &p * ikh.transpose() + &k * &r * k.transpose();
    let p_hat = -(&k * &hv);
    let mut kc = DMatrix::<f64>::identity(n, n);
    kc.view_mut((0, 0), (3, 3)).copy_from(&rot3(-p_hat[2]));
    for j in 0..f.map().len() {
        let i = feature_index(j);
        kc[(i, i)] = p_hat[i + 1].cos();
    }
    let expect = &kc * pj * kc.transpose();
    let nis = (hv.transpose() * &s_inv * &hv)[0];
    let robot = f.robot().compose(&Pose2::new(p_hat[0], p_hat[1], p_hat[2]));
    let feats: Vec<Pose2> = (0..3)
        .map(|j| {
            let i = feature_index(j);
            f.map()
                .feature(j)
                .location
                .compose(&Pose2::new(0.0, p_hat[i], p_hat[i + 1]))
        })
        .collect();

    let rep = f.update(&o).unwrap();
    assert_eq!((rep.matched, rep.added, rep.nis_dof), (3, 0, 6));
    assert!(
        (rep.nis - nis).abs() < 1e-9 * nis.max(1.0),
        "{} vs {nis}",
        rep.nis
    );
    let got = dense_p(f.map());
    assert!(
        (&got - &expect).abs().max() < 1e-14,
        "{}",
        (&got - &expect).abs().max()
    );
    assert_eq!(got, got.transpose(), "P must be exactly symmetric");
    assert!((f.robot().to_vector() - robot.to_vector()).abs().max() < 1e-12);
    for (j, e) in feats.iter().enumerate() {
        assert!(
            (f.map().feature(j).location.to_vector() - e.to_vector())
                .abs()
                .max()
                < 1e-12
        );
        assert_eq!(f.map().feature(j).matches, 1);
    }
    // After the update the re-observations agree with the map better than before.
    let after = f.associate(&o).unwrap();
    for i in 0..3 {
        assert!(after.paired_candidate(i).unwrap().d2 < pairs[i].d2);
    }
}

#[test]
fn endpoints_extend_and_never_shrink() {
    let mut f = small_filter();
    let mut o = reobservations(&f);
    let before = *f.map().feature(1);
    o[1].s_max = 4.0; // the wall is seen further along its direction
    o[1].s_min = 0.0;
    f.update(&o).unwrap();
    let after = f.map().feature(1);
    assert!(
        after.s_min <= before.s_min + 1e-3,
        "{} {}",
        after.s_min,
        before.s_min
    );
    assert!(
        after.s_max > before.s_max + 1.5,
        "{} {}",
        after.s_max,
        before.s_max
    );
}

#[test]
fn remove_feature_is_marginalisation() {
    let mut f = small_filter();
    f.update(&[obs(1.0, 3.0, -0.7, -0.4, 0.9, 0.02, 0.01)])
        .unwrap();
    let mut m = f.map().clone();
    let p = dense_p(&m);
    let ids: Vec<u64> = m.features().iter().map(|x| x.id).collect();
    m.remove_feature(1);
    // Expected: feature 3 moved into slot 1, feature 1's rows/columns gone.
    let order = [0usize, 1, 2, 3, 4, 9, 10, 7, 8];
    let expect = DMatrix::from_fn(9, 9, |r, c| p[(order[r], order[c])]);
    assert_eq!(dense_p(&m), expect);
    assert_eq!(
        m.features().iter().map(|x| x.id).collect::<Vec<_>>(),
        vec![ids[0], ids[3], ids[2]]
    );
    m.remove_feature(2);
    assert_eq!(m.len(), 2);
    assert_eq!(dense_p(&m), expect.view((0, 0), (7, 7)).into_owned());
}

/// Robot at the origin with a large, uncorrelated lateral uncertainty; walls A (y = 1) and
/// B (y = 1.5) facing down, D (y = −1) facing up.
fn ambiguous_corridor() -> EkfSlam {
    let mut f = EkfSlam::new(EkfConfig::default()).unwrap();
    let a = obs(0.0, 1.0, std::f64::consts::PI, -3.0, 3.0, 0.01, 0.005);
    let b = obs(0.0, 1.5, std::f64::consts::PI, -3.0, 3.0, 0.01, 0.005);
    let d = obs(0.0, -1.0, 0.0, -3.0, 3.0, 0.01, 0.005);
    f.update(&[a, b, d]).unwrap();
    f.predict(
        &Pose2::IDENTITY,
        &Matrix3::from_diagonal(&Vector3::new(1e-4, 0.16, 1e-4)),
    )
    .unwrap();
    f
}

#[test]
fn jcbb_rejects_a_spurious_pairing_that_ic_accepts() {
    let mut f = ambiguous_corridor();
    // True robot at y = −0.5: wall A is seen at 1.5, wall D at −0.5 (robot frame).
    let o = [
        obs(0.0, 1.5, std::f64::consts::PI, -1.0, 1.0, 0.01, 0.005),
        obs(0.0, -0.5, 0.0, -1.0, 1.0, 0.01, 0.005),
    ];
    let a = f.associate(&o).unwrap();
    // IC accepts both A and B for the first observation, B being the nearest neighbour...
    assert_eq!(a.candidate_count(0), 2);
    assert_eq!(
        a.candidate(0, 0).feature,
        1,
        "nearest neighbour is the spurious B"
    );
    assert_eq!(a.candidate(0, 1).feature, 0);
    // ...and only D for the second (A and B are anti-parallel to it).
    assert_eq!(a.candidate_count(1), 1);
    assert_eq!(a.candidate(1, 0).feature, 2);
    // JCBB pairs the first with A: (B, D) is jointly incompatible.
    assert_eq!(a.paired_feature(0), Some(0));
    assert_eq!(a.paired_feature(1), Some(2));
    assert_eq!(a.pairings(), 2);
    // Check the rejected hypothesis directly.
    let (cb, cd) = (*a.candidate(0, 0), *a.candidate(1, 0));
    let x = jcbb::cross_cov(f.map(), &cb, &cd);
    let mut c = nalgebra::Matrix4::zeros();
    c.fixed_view_mut::<2, 2>(0, 0).copy_from(&cb.s);
    c.fixed_view_mut::<2, 2>(2, 2).copy_from(&cd.s);
    c.fixed_view_mut::<2, 2>(0, 2).copy_from(&x);
    c.fixed_view_mut::<2, 2>(2, 0).copy_from(&x.transpose());
    let hh = nalgebra::Vector4::new(
        cb.pairing.h[0],
        cb.pairing.h[1],
        cd.pairing.h[0],
        cd.pairing.h[1],
    );
    let d2 = hh.dot(&(c.try_inverse().unwrap() * hh));
    assert!(d2 > crate::chi2::chi2_quantile(0.99, 4), "{d2}");
    let rep = f.update(&o).unwrap();
    assert_eq!(rep.matched, 2);
    assert!((f.robot().y + 0.5).abs() < 0.02, "{}", f.robot().y);
}

/// Brute force over every hypothesis whose every prefix (in observation order) is jointly
/// compatible: the same optimum as JCBB (most pairings, then smallest D²).
fn brute_force(f: &EkfSlam, m: usize, chi2: &Chi2Table) -> (usize, f64, Vec<Option<usize>>) {
    let a = f.association();
    let mut best = (0usize, f64::INFINITY, vec![None; m]);
    let mut choice = vec![0usize; m];
    loop {
        // Evaluate: choice[i] = 0 is star, c + 1 candidate c.
        let mut ok = true;
        let mut chosen: Vec<Candidate> = Vec::new();
        let mut d2 = 0.0;
        for i in 0..m {
            if choice[i] == 0 {
                continue;
            }
            chosen.push(*a.candidate(i, choice[i] - 1));
            let z = 2 * chosen.len();
            let c = DMatrix::from_fn(z, z, |r, s| {
                let (ka, kb) = (r / 2, s / 2);
                let blk = if ka == kb {
                    chosen[ka].s
                } else {
                    jcbb::cross_cov(f.map(), &chosen[ka], &chosen[kb])
                };
                blk[(r % 2, s % 2)]
            });
            let h = DVector::from_fn(z, |r, _| chosen[r / 2].pairing.h[r % 2]);
            d2 = h.dot(&(c.try_inverse().unwrap() * &h));
            if d2 >= chi2.get(z) {
                ok = false;
                break;
            }
        }
        let np = chosen.len();
        if ok && (np > best.0 || (np == best.0 && d2 < best.1)) {
            let hyp = (0..m)
                .map(|i| (choice[i] > 0).then(|| a.candidate(i, choice[i] - 1).feature))
                .collect();
            best = (np, if np == 0 { f64::INFINITY } else { d2 }, hyp);
        }
        // Next combination.
        let mut i = 0;
        loop {
            if i == m {
                return best;
            }
            choice[i] += 1;
            if choice[i] <= a.candidate_count(i) {
                break;
            }
            choice[i] = 0;
            i += 1;
        }
    }
}

/// Parallel walls 0.3 m apart seen by a robot with a 0.25 m lateral uncertainty: many
/// individually compatible, few jointly compatible hypotheses.
fn venetian(nwalls: usize, robot_sigma_y: f64, config: EkfConfig) -> EkfSlam {
    let mut f = EkfSlam::new(config).unwrap();
    let walls: Vec<Segment> = (0..nwalls)
        .map(|k| {
            let y = 1.0 + 0.3 * k as f64;
            let phi = if k % 3 == 2 {
                0.0
            } else {
                std::f64::consts::PI
            };
            obs(0.0, y, phi, -3.0 + 0.05 * k as f64, 3.0, 0.01, 0.004)
        })
        .collect();
    f.update(&walls).unwrap();
    let q = Matrix3::from_diagonal(&Vector3::new(1e-4, robot_sigma_y * robot_sigma_y, 4e-4));
    f.predict(&Pose2::new(0.0, 0.0, 0.0), &q).unwrap();
    f
}

#[test]
fn jcbb_equals_brute_force_on_ambiguous_scenes() {
    let chi2 = Chi2Table::new(0.99, 16);
    for (shift, sel) in [
        (0.1, [0usize, 2, 3, 5]),
        (-0.2, [1, 2, 4, 6]),
        (0.35, [0, 1, 5, 7]),
    ] {
        let mut f = venetian(8, 0.4, EkfConfig::default());
        let robot = f.robot();
        let o: Vec<Segment> = sel
            .iter()
            .enumerate()
            .map(|(t, &j)| {
                let w = f.map().feature(j).location;
                let x = robot.inverse().compose(&w).compose(&Pose2::new(
                    0.5,
                    shift + 0.005 * t as f64,
                    0.002,
                ));
                obs(x.x, x.y, x.phi, -1.0, 1.0, 0.01, 0.004)
            })
            .collect();
        f.associate(&o).unwrap();
        let total: usize = (0..o.len())
            .map(|i| f.association().candidate_count(i))
            .sum();
        assert!(total > o.len() + 3, "scene not ambiguous enough: {total}");
        let (np, d2, hyp) = brute_force(&f, o.len(), &chi2);
        let a = f.association();
        assert_eq!(a.pairings(), np);
        let got: Vec<Option<usize>> = (0..o.len()).map(|i| a.paired_feature(i)).collect();
        assert_eq!(got, hyp, "shift {shift}");
        assert!((a.joint_d2() - d2).abs() < 1e-9 * d2.max(1.0));
        assert!(!a.budget_exhausted());
    }
}

#[test]
fn jcbb_node_budget_bounds_the_work() {
    let config = EkfConfig {
        jcbb_node_budget: 50,
        ..EkfConfig::default()
    };
    let mut f = venetian(40, 1.0, config);
    let robot = f.robot();
    let o: Vec<Segment> = (0..20)
        .map(|k| {
            let w = f.map().feature(2 * k).location;
            let x = robot
                .inverse()
                .compose(&w)
                .compose(&Pose2::new(0.2, 0.01, 0.0));
            obs(x.x, x.y, x.phi, -1.0, 1.0, 0.01, 0.004)
        })
        .collect();
    let rep = f.update(&o).unwrap();
    assert!(rep.jcbb_budget_exhausted);
    assert!(rep.jcbb_nodes <= 50);
    // Still a usable, jointly compatible hypothesis (the greedy first leaf or better).
    assert!(rep.matched > 0 && rep.nis < crate::chi2::chi2_quantile(0.99, 2 * rep.matched as u32));
}

#[test]
fn capacity_overflow_is_reported_not_fatal() {
    let config = EkfConfig {
        capacity: 3,
        ..EkfConfig::default()
    };
    let mut f = EkfSlam::new(config).unwrap();
    let walls: Vec<Segment> = (0..5)
        .map(|k| {
            obs(
                1.0 + k as f64,
                0.5 * k as f64,
                1.0 * k as f64,
                -0.5,
                0.5,
                0.01,
                0.01,
            )
        })
        .collect();
    let r = f.update(&walls).unwrap();
    assert_eq!((r.added, r.rejected_capacity, r.map_size), (3, 2, 3));
    // The full map still updates with re-observations and keeps rejecting new ones.
    f.predict(
        &Pose2::new(0.1, 0.0, 0.0),
        &Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-5)),
    )
    .unwrap();
    let robot = f.robot();
    let re: Vec<Segment> = (0..5)
        .map(|k| {
            let w = Pose2::new(1.0 + k as f64, 0.5 * k as f64, 1.0 * k as f64);
            let x = robot.inverse().compose(&w);
            obs(x.x, x.y, x.phi, -0.5, 0.5, 0.01, 0.01)
        })
        .collect();
    let r = f.update(&re).unwrap();
    assert_eq!(
        (r.matched, r.added, r.rejected_capacity, r.map_size),
        (3, 0, 2, 3)
    );
    let too_many = vec![walls[0]; 65];
    assert_eq!(
        f.update(&too_many),
        Err(EkfError::TooManyObservations { given: 65, max: 64 })
    );
}

#[test]
fn invalid_input_is_rejected_without_change() {
    let mut f = small_filter();
    let before = f.clone();
    let mut bad = reobservations(&f);
    bad[2].covariance[(1, 1)] = f64::NAN;
    assert_eq!(
        f.update(&bad),
        Err(EkfError::InvalidObservation { index: 2 })
    );
    bad[2] = bad[1];
    bad[2].s_min = 2.0;
    bad[2].s_max = 1.0;
    assert_eq!(
        f.update(&bad),
        Err(EkfError::InvalidObservation { index: 2 })
    );
    bad[2] = bad[1];
    bad[2].covariance = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    assert_eq!(
        f.update(&bad),
        Err(EkfError::InvalidObservation { index: 2 })
    );
    assert_eq!(f.robot(), before.robot());
    assert_eq!(dense_p(f.map()), dense_p(before.map()));
    assert_eq!(f.steps(), before.steps());
}

#[test]
fn config_validation() {
    assert!(EkfConfig::default().validate().is_ok());
    let bad = [
        EkfConfig {
            capacity: 0,
            ..Default::default()
        },
        EkfConfig {
            max_observations: 0,
            ..Default::default()
        },
        EkfConfig {
            ic_probability: 1.0,
            ..Default::default()
        },
        EkfConfig {
            jc_probability: f64::NAN,
            ..Default::default()
        },
        EkfConfig {
            overlap_tolerance_m: -1.0,
            ..Default::default()
        },
        EkfConfig {
            max_relative_angle_rad: 2.0,
            ..Default::default()
        },
        EkfConfig {
            max_candidates: 0,
            ..Default::default()
        },
        EkfConfig {
            jcbb_node_budget: 0,
            ..Default::default()
        },
        EkfConfig {
            validation: FeatureValidation::Tentative {
                confirm_after: 0,
                max_age: 3,
            },
            ..Default::default()
        },
    ];
    for c in bad {
        assert!(c.validate().is_err(), "{c:?}");
        assert!(EkfSlam::new(c).is_err());
    }
}

#[test]
fn validation_policy_prunes_features_seen_once() {
    for (policy, expect_len) in [
        (FeatureValidation::Off, 4),
        (
            FeatureValidation::Tentative {
                confirm_after: 1,
                max_age: 2,
            },
            3,
        ),
    ] {
        // Without map hygiene, which would also drop the segment seen once.
        let config = EkfConfig {
            validation: policy,
            prune_missed_after: 0,
            ..EkfConfig::default()
        };
        let mut f = EkfSlam::new(config).unwrap();
        let walls = [
            obs(2.0, 1.0, 1.4, -1.0, 1.5, 0.02, 0.01),
            obs(-1.0, 2.0, 0.2, -2.0, 2.0, 0.03, 0.02),
            obs(3.0, -2.0, 2.9, -0.5, 0.5, 0.01, 0.015),
        ];
        // A fourth, "dynamic" segment is seen only in the first scan.
        let mut first = walls.to_vec();
        first.push(obs(1.0, -1.0, 0.7, -0.3, 0.3, 0.01, 0.01));
        f.update(&first).unwrap();
        let mut pruned = 0;
        for _ in 0..4 {
            f.predict(
                &Pose2::IDENTITY,
                &Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-7)),
            )
            .unwrap();
            let r = f.update(&walls).unwrap();
            assert_eq!(r.matched, 3);
            pruned += r.pruned;
        }
        assert_eq!(f.map().len(), expect_len, "{policy:?}");
        assert_eq!(pruned, 4 - expect_len);
        assert!(f
            .map()
            .features()
            .iter()
            .all(|x| x.status == FeatureStatus::Confirmed));
    }
}

#[test]
fn fault_test_fields_are_validated() {
    for c in [
        EkfConfig {
            fault_sigma_m: -0.1,
            ..Default::default()
        },
        EkfConfig {
            fault_sigma_rad: f64::NAN,
            ..Default::default()
        },
        EkfConfig {
            fault_min_gain: 0,
            ..Default::default()
        },
    ] {
        assert!(c.validate().is_err(), "{c:?}");
    }
}

/// Three walls around the origin, mapped, then a prediction `u` with a tiny covariance while the
/// robot really stayed put, and the walls seen again from the true pose.
fn faulty_prediction(config: EkfConfig, u: Pose2) -> (EkfSlam, UpdateReport) {
    let mut f = EkfSlam::new(config).unwrap();
    let walls = [
        obs(
            2.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            -2.0,
            2.0,
            0.002,
            0.001,
        ),
        obs(0.0, 2.0, std::f64::consts::PI, -2.0, 2.0, 0.002, 0.001),
        obs(
            -2.0,
            0.5,
            -std::f64::consts::FRAC_PI_2,
            -1.5,
            1.5,
            0.002,
            0.001,
        ),
    ];
    assert_eq!(f.update(&walls).unwrap().added, 3);
    let q = Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-7));
    f.predict(&u, &q).unwrap();
    let r = f.update(&walls).unwrap();
    (f, r)
}

#[test]
fn prediction_fault_test_recovers_a_jump_of_the_prediction() {
    let jump = Pose2::new(0.04, -0.03, 0.01);
    let paper = EkfConfig {
        fault_sigma_m: 0.0,
        fault_sigma_rad: 0.0,
        ..EkfConfig::default()
    };
    // The paper's EKF: 4 cm against a σ of 1 mm, every wall fails its gate and is duplicated.
    let (f, r) = faulty_prediction(paper, jump);
    assert_eq!((r.matched, r.added, r.prediction_fault), (0, 3, false));
    assert!(f.robot().translation().norm() > 0.04);
    // With the fault test the widened prior pairs all three; the update puts the robot back.
    let (f, r) = faulty_prediction(EkfConfig::default(), jump);
    assert_eq!((r.matched, r.added, r.prediction_fault), (3, 0, true));
    let p = f.robot();
    assert!(
        p.translation().norm() < 0.005 && p.phi.abs() < 0.002,
        "{p:?}"
    );
    // The reported correction undoes the jump, and the widened prior finds it plausible.
    let back = jump.compose(&r.robot_correction);
    assert!(
        back.translation().norm() < 0.005 && back.phi.abs() < 0.002,
        "{back:?}"
    );
    assert!(
        r.correction_d2 > 0.0 && r.correction_d2 < 11.345,
        "{}",
        r.correction_d2
    );
    // The accepted fault noise stays in P: the pose covariance is the widened one, updated.
    let c = f.map().robot_covariance();
    assert!(c.iter().all(|v| v.is_finite()) && c[(0, 0)] > 0.0);
    // A good prediction is left alone: the nominal association already pairs everything.
    let (_, r) = faulty_prediction(EkfConfig::default(), Pose2::IDENTITY);
    assert_eq!((r.matched, r.prediction_fault), (3, false));
    // A jump far beyond the fault model stays a failure (new features), not a wild pairing.
    let (_, r) = faulty_prediction(EkfConfig::default(), Pose2::new(0.6, 0.6, 0.0));
    assert_eq!((r.matched, r.prediction_fault), (0, false));
}

#[test]
fn hygiene_prunes_features_missed_in_view_only() {
    // A: a wall 2 m ahead facing the robot (in view); B: a wall 2 m behind (out of view).
    let a = obs(
        2.0,
        0.0,
        std::f64::consts::FRAC_PI_2,
        -1.0,
        1.0,
        0.01,
        0.005,
    );
    let b = obs(
        -2.0,
        0.0,
        -std::f64::consts::FRAC_PI_2,
        -1.0,
        1.0,
        0.01,
        0.005,
    );
    let config = EkfConfig {
        prune_missed_after: 3,
        ..Default::default()
    };
    let mut f = EkfSlam::new(config.clone()).unwrap();
    assert!(f.update(&[a, b]).unwrap().added == 2);
    let ida = f.map().feature(0).id;
    assert!(f.in_view(&f.robot(), f.map().feature(0)));
    assert!(!f.in_view(&f.robot(), f.map().feature(1)));
    // The far side of a wall is not in view either.
    let mut back = *f.map().feature(0);
    back.location = back
        .location
        .compose(&Pose2::new(0.0, 0.0, std::f64::consts::PI));
    assert!(!f.in_view(&f.robot(), &back));
    let q = Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-8));
    let mut pruned = 0;
    for k in 0..3 {
        f.predict(&Pose2::IDENTITY, &q).unwrap();
        let r = f.update(&[]).unwrap();
        pruned += r.pruned;
        assert_eq!(f.map().len(), if k < 2 { 2 } else { 1 }, "update {k}");
    }
    assert_eq!(pruned, 1);
    assert!(
        f.map().features().iter().all(|x| x.id != ida),
        "A was missed 3 times in view"
    );
    // Re-observed features are kept however often they are missed later.
    let mut g = EkfSlam::new(config).unwrap();
    g.update(&[a, b]).unwrap();
    g.predict(&Pose2::IDENTITY, &q).unwrap();
    assert_eq!(g.update(&[a]).unwrap().matched, 1);
    for _ in 0..5 {
        g.predict(&Pose2::IDENTITY, &q).unwrap();
        g.update(&[]).unwrap();
    }
    assert_eq!(g.map().len(), 2);
    // Off: nothing is pruned.
    let mut h = EkfSlam::new(EkfConfig {
        prune_missed_after: 0,
        ..Default::default()
    })
    .unwrap();
    h.update(&[a]).unwrap();
    for _ in 0..5 {
        h.update(&[]).unwrap();
    }
    assert_eq!(h.map().len(), 1);
    for v in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        let c = EkfConfig {
            visibility_range_m: v,
            ..Default::default()
        };
        assert!(c.validate().is_err(), "{v}");
    }
}
