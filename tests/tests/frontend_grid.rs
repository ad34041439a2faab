//! The fuzzy support grid on simulated data: static walls seen from several poses get high
//! support, walking people and mixed pixels low support, and a place a person left loses its
//! support and becomes empty again.

mod frontend_common;

use frontend_common::SimScans;
use fsg_core::frontend::grid::{FuzzyGrid, GridConfig};
use fsg_core::{ExtractorConfig, Pose2};
use fsg_sim::{BeamLabel, Path, Person, Scenario, World};
use nalgebra::Vector2;

fn moving(p: &Person, t: f64) -> bool {
    let len: f64 = p.path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    t > p.start_s && p.speed_mps > 0.0 && (p.ping_pong || (t - p.start_s) * p.speed_mps < len)
}

#[test]
fn walls_are_supported_and_people_and_mixed_pixels_are_not() {
    let scenario = Scenario::preset("corridor-people").expect("preset");
    let people = scenario.people.clone();
    let mut scans = SimScans::new(scenario, 5);
    let mut grid = FuzzyGrid::new(GridConfig::default()).unwrap();
    let tau = ExtractorConfig::default().support_threshold;
    // (points, supported) for static, walking-people and mixed-pixel beams.
    let mut tally = [(0usize, 0usize); 3];
    let mut per_person = vec![(0usize, 0usize); people.len()];
    while scans.next() {
        let pose = scans.frame.true_pose;
        grid.update(&scans.scan, &pose).unwrap();
        // After a second of evidence, every fifth scan.
        if scans.frame.index < 40 || scans.frame.index % 5 != 0 {
            continue;
        }
        let t = scans.frame.stamp;
        for (b, label) in scans.scan.beams().iter().zip(&scans.frame.labels) {
            if !b.is_valid() {
                continue;
            }
            let k = match *label {
                BeamLabel::Static { .. } => 0,
                BeamLabel::Dynamic { object } if moving(&people[object as usize], t) => 1,
                BeamLabel::MixedPixel => 2,
                _ => continue,
            };
            let s = grid.support_at(&pose.transform_point(&b.point));
            tally[k].0 += 1;
            tally[k].1 += usize::from(s >= tau);
            if let BeamLabel::Dynamic { object } = *label {
                per_person[object as usize].0 += 1;
                per_person[object as usize].1 += usize::from(s >= tau);
            }
        }
    }
    let frac = |k: usize| tally[k].1 as f64 / tally[k].0.max(1) as f64;
    eprintln!(
        "supported: static {:.3} of {}, walking people {:.4} of {}, mixed pixels {:.4} of {}",
        frac(0),
        tally[0].0,
        frac(1),
        tally[1].0,
        frac(2),
        tally[2].0
    );
    eprintln!("per walking person (points, supported): {per_person:?}");
    assert!(
        tally[1].0 > 1000 && tally[2].0 > 200,
        "enough cases: {tally:?}"
    );
    assert!(frac(0) > 0.9, "static walls supported: {}", frac(0));
    assert!(frac(1) < 0.03, "walking people not supported: {}", frac(1));
    assert!(frac(2) < 0.03, "mixed pixels not supported: {}", frac(2));
}

#[test]
fn a_place_a_person_left_loses_support_and_becomes_empty() {
    // A room with a doorway in its north wall; the robot stands facing east; a person stands
    // 2 m ahead for 3 s, then walks out through the doorway.
    let mut w = World::new();
    w.add_polyline(&[[-1.0, -3.0], [6.0, -3.0], [6.0, 3.0], [3.6, 3.0]]);
    w.add_polyline(&[[2.4, 3.0], [-1.0, 3.0], [-1.0, -3.0]]);
    let path = Path {
        start: Pose2::new(1.0, 0.0, 0.0),
        waypoints: vec![Vector2::new(1.3, 0.0)],
        max_speed_mps: 0.05,
        start_pause_s: 6.0,
        ..Path::default()
    };
    let mut scenario = Scenario::new("person-leaves", w, path);
    scenario.people = vec![Person::walking(&[[3.0, 0.0], [3.0, 6.0]], 1.0, 3.0, false)];
    let person = scenario.people[0].clone();
    let mut scans = SimScans::new(scenario, 3);
    let mut grid = FuzzyGrid::new(GridConfig::default()).unwrap();
    let tau = ExtractorConfig::default().support_threshold;
    // The cell on the robot's side of the person's right leg, where the beams hit it.
    let legs = person.legs_at(0.0);
    let leg = if legs[0].x < legs[1].x {
        legs[0]
    } else {
        legs[1]
    };
    let spot = leg - Vector2::new(person.leg_radius_m - 0.01, 0.0);
    let mut standing = None;
    let (mut lost_support, mut empty_again) = (None, None);
    let mut last = Default::default();
    while scans.next() {
        let pose = scans.frame.true_pose;
        grid.update(&scans.scan, &pose).unwrap();
        let t = scans.frame.stamp;
        let s = grid.sets_at(&spot);
        if t < 3.0 {
            standing = Some(s);
        } else {
            if lost_support.is_none() && s.support < tau {
                lost_support = Some(t - 3.0);
            }
            if empty_again.is_none() && s.empty > 0.5 && s.occupied < 0.5 {
                empty_again = Some(t - 3.0);
            }
        }
        last = s;
    }
    let standing = standing.expect("frames before the person leaves");
    eprintln!("standing {standing:?}; support lost after {lost_support:?} s, empty after {empty_again:?} s; end {last:?}");
    // A person standing still for seconds is, for the grid, a static object.
    assert!(standing.support > tau, "{standing:?}");
    // Gone: the support falls within half a second (the beams that now pass make the cell
    // ambiguous), and the place is empty again within about three time constants of the decay.
    assert!(lost_support.expect("support lost") < 0.5);
    assert!(empty_again.expect("empty again") < 4.0);
    assert!(
        last.occupied < 0.1 && last.empty > 0.9 && last.support < 0.01,
        "{last:?}"
    );
}
