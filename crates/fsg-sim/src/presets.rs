//! The scenario presets (see the crate README for the table of sizes and scan counts).
//!
//! | preset | world | path | scans |
//! |---|---|---|---|
//! | `corridor-people` | corridor 26 × 2.5 m, 2 rooms, 6 recesses, 5 people | 23.5 m, 0.4 m/s, 37.5 Hz | 2 277 |
//! | `poor-odometry-loop` | office loop 15 × 10 m, corridors 2.5 m, E_d = 1.01, E_b = 1.04 | 45.75 m, CW, 18.8 Hz | 2 020 |
//! | `office-loops` | office 20 × 14 m, two loops (figure eight) | 92.5 m, 12.5 Hz | 2 693 |
//! | `featureless-corridor` | straight corridor 50 × 2 m, no features | 10 m, 37.5 Hz | 826 |

use fsg_core::odometry::wheel::{OdometryNoise, SystematicErrors};
use fsg_core::Pose2;
use nalgebra::Vector2;
use std::f64::consts::FRAC_PI_2;

use crate::people::Person;
use crate::scenario::{native_scan_rate_hz, OdometryErrorConfig, Scenario};
use crate::trajectory::Path;
use crate::world::{Notch, World};

/// Names of the presets.
pub const SCENARIOS: &[&str] = &[
    "corridor-people",
    "poor-odometry-loop",
    "office-loops",
    "featureless-corridor",
];

fn notch(edge: usize, along: f64, width: f64, depth: f64) -> Notch {
    Notch {
        edge,
        along,
        width,
        depth,
    }
}

fn waypoints(p: &[[f64; 2]]) -> Vec<Vector2<f64>> {
    p.iter().map(|q| Vector2::new(q[0], q[1])).collect()
}

/// Residual systematic errors of a calibrated robot (after UMBmark): E_d = 1.001, E_b = 1.003.
fn calibrated() -> OdometryErrorConfig {
    OdometryErrorConfig {
        systematic: SystematicErrors {
            e_d: 1.001,
            e_b: 1.003,
        },
        noise: OdometryNoise {
            k_r: 2.5e-5,
            k_l: 2.5e-5,
            wheelbase_m: 0.5,
        },
    }
}

impl Scenario {
    /// The preset called `name` (one of [`SCENARIOS`]), or `None`.
    pub fn preset(name: &str) -> Option<Scenario> {
        match name {
            "corridor-people" => Some(corridor_people()),
            "poor-odometry-loop" => Some(poor_odometry_loop()),
            "office-loops" => Some(office_loops()),
            "featureless-corridor" => Some(featureless_corridor()),
            _ => None,
        }
    }
}

/// `corridor-people`, the paper's Fig. 6 setting: a corridor 26 m long and 2.5 m wide with door
/// recesses, a pilaster, a cabinet, two rooms off open doorways and a dead-end door niche. The
/// robot drives 23.5 m down the middle at 0.4 m/s; five people walk by: one ahead of the robot in
/// its direction, one towards it and back, one crossing the corridor in front of it from room to
/// room, one coming out of a door niche, one coming from the far end. Every scan (37.5 Hz); mixed-pixel rate 0.5.
pub fn corridor_people() -> Scenario {
    let w = corridor_people_world();
    let path = Path {
        start: Pose2::new(1.0, 0.0, 0.0),
        waypoints: waypoints(&[[24.5, -0.1]]),
        max_speed_mps: 0.4,
        ..Path::default()
    };
    let mut s = Scenario::new("corridor-people", w, path);
    s.description =
        "Fig. 6: corridor 26 x 2.5 m with recesses and rooms, five people walking by".into();
    s.odometry = calibrated();
    s.people = corridor_people_walkers();
    s
}

/// The corridor of `corridor-people`: 26 × 2.5 m, door recesses, a pilaster, a cabinet, two
/// rooms off open doorways and a door niche.
fn corridor_people_world() -> World {
    let mut w = World::new();
    let h = 1.25;
    // South side, west to east.
    w.add_polyline(&[
        [0.0, -h],
        [4.0, -h],
        [4.0, -h - 0.2],
        [5.0, -h - 0.2],
        [5.0, -h],
        [9.0, -h],
    ]);
    w.add_polyline(&[
        [9.0, -h],
        [9.0, -4.25],
        [13.0, -4.25],
        [13.0, -h],
        [10.0, -h],
    ]);
    w.add_polyline(&[
        [13.0, -h],
        [16.0, -h],
        [16.0, -h - 0.2],
        [17.0, -h - 0.2],
        [17.0, -h],
        [20.0, -h],
        [20.0, -h + 0.3],
        [20.5, -h + 0.3],
        [20.5, -h],
        [26.0, -h],
    ]);
    // North side.
    w.add_polyline(&[
        [0.0, h],
        [2.5, h],
        [2.5, h + 0.25],
        [3.4, h + 0.25],
        [3.4, h],
        [7.0, h],
        [7.0, 4.0],
        [11.0, 4.0],
        [11.0, h],
        [7.9, h],
    ]);
    w.add_polyline(&[
        [11.0, h],
        [14.0, h],
        [14.0, h + 0.2],
        [15.0, h + 0.2],
        [15.0, h],
        [18.0, h],
        [18.0, 3.0],
        [18.9, 3.0],
        [18.9, h],
        [22.0, h],
        [22.0, h + 0.25],
        [23.0, h + 0.25],
        [23.0, h],
        [26.0, h],
    ]);
    // End walls, a cabinet against the north wall, a pillar in the south room.
    w.add_wall([0.0, -h], [0.0, h]);
    w.add_wall([26.0, -h], [26.0, h]);
    w.add_box([12.3, h - 0.2], [0.3, 0.2], 0.0);
    w.add_pillar([11.0, -2.8], 0.2, 8);
    w
}

/// The five people of `corridor-people`.
fn corridor_people_walkers() -> Vec<Person> {
    vec![
        // Ahead of the robot, in its direction, slightly faster: stays in view for ~40 s.
        Person::walking(&[[2.8, 0.25], [25.0, 0.25]], 0.55, 1.0, false),
        // Towards the robot along the north side, and back.
        Person::walking(&[[24.0, 0.75], [1.0, 0.75]], 1.2, 3.0, true),
        // From the north room across the corridor, 2.5 m in front of the robot, into the
        // south room.
        Person::walking(
            &[[7.45, 3.0], [7.45, 1.0], [9.5, -1.0], [9.5, -3.5]],
            1.0,
            10.0,
            false,
        ),
        // From the far end towards the robot along the south side.
        Person::walking(&[[25.5, -0.7], [2.0, -0.7]], 1.0, 25.0, false),
        // Out of the door niche and down the corridor.
        Person::walking(&[[18.45, 2.6], [18.45, 0.9], [13.5, 0.9]], 1.1, 20.0, true),
    ]
}

/// The 15 × 10 m office loop of `poor-odometry-loop` and its 2.5 m corridors around a 10 × 5 m
/// block of rooms, with recesses, an alcove, boxes and pillars on both sides.
fn office_loop_world() -> World {
    let mut w = World::new();
    // Outer wall, counter-clockwise: notches to the right go out of the corridor.
    w.add_notched_polygon(
        &[[0.0, 0.0], [15.0, 0.0], [15.0, 10.0], [0.0, 10.0]],
        &[
            notch(0, 3.0, 1.0, 0.3),
            notch(0, 9.0, 1.2, 0.3),
            notch(1, 4.0, 1.0, 0.3),
            notch(2, 3.0, 1.0, 0.3),
            notch(2, 9.0, 1.0, 1.5),
            notch(3, 3.0, 1.0, 0.3),
            notch(3, 6.5, 0.8, 0.25),
        ],
    );
    // Inner block, counter-clockwise: negative depth goes into the block (door recesses).
    w.add_notched_polygon(
        &[[2.5, 2.5], [12.5, 2.5], [12.5, 7.5], [2.5, 7.5]],
        &[
            notch(0, 3.5, 1.0, -0.4),
            notch(0, 7.0, 0.6, 0.2),
            notch(1, 2.0, 1.0, -0.4),
            notch(2, 3.2, 0.8, -0.4),
            notch(2, 6.5, 1.0, -0.3),
            notch(3, 1.0, 0.8, -0.4),
        ],
    );
    w.add_box([7.5, 0.35], [0.5, 0.25], 0.0);
    w.add_box([14.5, 6.5], [0.25, 0.4], 0.0);
    w.add_pillar([14.45, 9.45], 0.15, 8);
    w.add_pillar([0.55, 0.55], 0.15, 8);
    w.add_box([5.0, 9.65], [0.6, 0.2], 0.0);
    w
}

/// `poor-odometry-loop`, the paper's Figs. 7/8 setting: the office loop driven clockwise once
/// and then 5.75 m further (revisiting the start), with uncalibrated systematic odometry errors
/// E_d = 1.01, E_b = 1.04 on a 0.5 m wheelbase (odometry heading drift ≈ −1.15°/m on straights
/// and −3.6° per right-angle turn: ≈ −68° over the run) and random wheel noise k = 1e-4 m while
/// the nominal model the pipeline is given says 2.5e-5 m (four times too optimistic). Every
/// second scan (18.8 Hz).
pub fn poor_odometry_loop() -> Scenario {
    let path = Path {
        start: Pose2::new(1.25, 1.25, FRAC_PI_2),
        waypoints: waypoints(&[
            [1.25, 8.75],
            [13.75, 8.75],
            [13.75, 1.25],
            [1.25, 1.25],
            [1.25, 7.0],
        ]),
        ..Path::default()
    };
    let mut s = Scenario::new("poor-odometry-loop", office_loop_world(), path);
    s.description =
        "Figs. 7/8: office loop 15 x 10 m, uncalibrated odometry (E_d 1.01, E_b 1.04)".into();
    s.scan_rate_hz = native_scan_rate_hz(2) / 2.0;
    s.odometry = OdometryErrorConfig {
        systematic: SystematicErrors {
            e_d: 1.01,
            e_b: 1.04,
        },
        noise: OdometryNoise {
            k_r: 1e-4,
            k_l: 1e-4,
            wheelbase_m: 0.5,
        },
    };
    s.nominal_odometry = OdometryNoise {
        k_r: 2.5e-5,
        k_l: 2.5e-5,
        wheelbase_m: 0.5,
    };
    s.mixed_pixel_rate = 0.3;
    s.people = vec![Person::walking(
        &[[13.05, 3.0], [13.05, 8.0]],
        1.0,
        30.0,
        true,
    )];
    s
}

/// `office-loops`: a 20 × 14 m office with two blocks of rooms and three north–south corridors
/// (a figure eight). The robot drives loop A, loop B, the middle corridor again and then the
/// west corridor again: 92.5 m with many revisits. Calibrated odometry. Every third scan
/// (12.5 Hz).
pub fn office_loops() -> Scenario {
    let mut w = World::new();
    w.add_notched_polygon(
        &[[0.0, 0.0], [20.0, 0.0], [20.0, 14.0], [0.0, 14.0]],
        &[
            notch(0, 4.0, 1.0, 0.3),
            notch(0, 14.0, 1.0, 0.3),
            notch(1, 3.0, 1.0, 0.3),
            notch(1, 9.0, 1.2, 1.0),
            notch(2, 3.0, 0.9, 0.3),
            notch(2, 9.5, 1.0, 0.3),
            notch(2, 15.0, 1.0, 1.2),
            notch(3, 2.5, 1.0, 0.3),
            notch(3, 8.0, 0.8, 0.3),
        ],
    );
    w.add_notched_polygon(
        &[[2.5, 2.5], [8.75, 2.5], [8.75, 11.5], [2.5, 11.5]],
        &[
            notch(0, 2.0, 1.0, -0.4),
            notch(1, 2.5, 0.9, -0.4),
            notch(1, 6.0, 0.6, 0.2),
            notch(2, 1.5, 1.0, -0.4),
            notch(3, 4.0, 1.0, -0.4),
        ],
    );
    w.add_notched_polygon(
        &[[11.25, 2.5], [17.5, 2.5], [17.5, 11.5], [11.25, 11.5]],
        &[
            notch(0, 3.5, 1.0, -0.4),
            notch(1, 4.0, 1.0, -0.4),
            notch(2, 2.0, 0.9, -0.4),
            notch(3, 3.0, 1.0, -0.4),
            notch(3, 6.5, 0.6, 0.2),
        ],
    );
    w.add_box([6.0, 0.3], [0.5, 0.2], 0.0);
    w.add_box([19.7, 5.0], [0.2, 0.6], 0.0);
    w.add_box([12.5, 13.7], [0.7, 0.2], 0.0);
    w.add_pillar([0.5, 13.5], 0.15, 8);
    w.add_pillar([19.5, 0.5], 0.15, 8);
    w.add_pillar([10.6, 7.0], 0.12, 8);
    let path = Path {
        start: Pose2::new(1.25, 1.25, FRAC_PI_2),
        waypoints: waypoints(&[
            [1.25, 12.75],
            [10.0, 12.75],
            [10.0, 1.25],
            [18.75, 1.25],
            [18.75, 12.75],
            [10.0, 12.75],
            [10.0, 1.25],
            [1.25, 1.25],
            [1.25, 12.75],
        ]),
        ..Path::default()
    };
    // The middle corridor has a thin pillar at its centre line: pass it on its west side.
    let mut path = path;
    for wp in path.waypoints.iter_mut() {
        if (wp.x - 10.0).abs() < 1e-9 {
            wp.x = 9.6;
        }
    }
    let mut s = Scenario::new("office-loops", w, path);
    s.description = "office 20 x 14 m, two loops (figure eight), 92.5 m with revisits".into();
    s.scan_rate_hz = native_scan_rate_hz(2) / 3.0;
    s.odometry = calibrated();
    s.mixed_pixel_rate = 0.3;
    s.people = vec![
        // Pacing along the north corridor beside the robot's lane.
        Person::walking(&[[2.0, 13.45], [8.3, 13.45]], 1.1, 5.0, true),
        Person::walking(&[[18.1, 2.0], [18.1, 12.0]], 0.9, 40.0, true),
    ];
    s
}

/// `featureless-corridor`: a straight corridor 50 m long and 2 m wide with nothing on its walls
/// and its ends far beyond the 8 m range, for WLSM degeneracy tests (the along-corridor
/// translation is unobservable). 10 m at 0.5 m/s, every scan; no people, no mixed pixels.
pub fn featureless_corridor() -> Scenario {
    let mut w = World::new();
    w.add_wall([-25.0, -1.0], [25.0, -1.0]);
    w.add_wall([-25.0, 1.0], [25.0, 1.0]);
    w.add_wall([-25.0, -1.0], [-25.0, 1.0]);
    w.add_wall([25.0, -1.0], [25.0, 1.0]);
    let path = Path {
        start: Pose2::new(-5.0, 0.0, 0.0),
        waypoints: waypoints(&[[5.0, 0.0]]),
        ..Path::default()
    };
    let mut s = Scenario::new("featureless-corridor", w, path);
    s.description = "straight featureless corridor 50 x 2 m (WLSM degeneracy)".into();
    s.odometry = calibrated();
    s.mixed_pixel_rate = 0.0;
    s
}
