//! Honest line covariances: the NEES of the segments' `(d_y, d_φ)` against the true walls, over
//! Monte Carlo runs of the simulator, lies inside its two-sided 95 % χ² bounds.

mod frontend_common;

use frontend_common::{wall_error, SimScans};
use fsg_core::chi2::chi2_quantile;
use fsg_core::{Extractor, ExtractorConfig, SegmentBuffer};
use fsg_sim::{BeamLabel, Scenario};

#[test]
fn segment_nees_is_inside_the_95_percent_bounds() {
    let mut scenario = Scenario::preset("corridor-people").expect("preset");
    // Only what the covariance models: range and bearing noise of static walls, one viewpoint.
    scenario.people.clear();
    scenario.mixed_pixel_rate = 0.0;
    scenario.motion_during_scan = false;
    let runs = 50u64;
    let mut ex = Extractor::new(
        ExtractorConfig {
            use_support: false,
            ..ExtractorConfig::default()
        },
        361,
    )
    .unwrap();
    let mut out = SegmentBuffer::with_capacity(64);
    let (mut sum, mut count) = (0.0, 0usize);
    let mut per_dim = [0.0f64; 2];
    for seed in 0..runs {
        let mut scans = SimScans::new(scenario.clone(), 1000 + seed);
        // Three viewpoints along the corridor per run.
        let mut taken = 0;
        while taken < 3 && scans.next() {
            if scans.frame.index % 150 != 0 {
                continue;
            }
            taken += 1;
            let pose = scans.frame.true_pose;
            ex.extract(&scans.scan, None, &mut out).unwrap();
            for (i, seg) in out.as_slice().iter().enumerate() {
                let beams = ex.segment_beams(i);
                let BeamLabel::Static { wall } = scans.frame.labels[beams[0] as usize] else {
                    continue;
                };
                if beams
                    .iter()
                    .any(|&b| scans.frame.labels[b as usize] != BeamLabel::Static { wall })
                {
                    continue;
                }
                let Some((dy, dphi)) = wall_error(seg, &pose, &scenario, wall) else {
                    continue;
                };
                let c = seg.covariance;
                let nees = dy * dy / c[(0, 0)] + dphi * dphi / c[(1, 1)];
                per_dim[0] += dy * dy / c[(0, 0)];
                per_dim[1] += dphi * dphi / c[(1, 1)];
                sum += nees;
                count += 1;
            }
        }
    }
    let m = count as f64;
    let mean = sum / m;
    let lo = chi2_quantile(0.025, 2 * count as u32) / m;
    let hi = chi2_quantile(0.975, 2 * count as u32) / m;
    eprintln!(
        "{count} segments: mean NEES {mean:.3} in [{lo:.3}, {hi:.3}]; d_y {:.3}, d_phi {:.3}",
        per_dim[0] / m,
        per_dim[1] / m
    );
    assert!(count > 300, "{count} segments");
    assert!(
        mean > lo && mean < hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
}
