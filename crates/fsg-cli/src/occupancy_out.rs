//! The global occupancy grid of a run (`docs/occupancy.md`): every scan cast from its final
//! pose into the hit/miss grid of the consistency score (`fsg_core::map_consistency`), only the
//! beams the support grid held as static adding hits, written as `map.pgm` + `map.yaml` in the
//! format of the ROS map_server / Nav2 (trinary) and as `/map` in `results.mcap`.

use anyhow::Context;
use std::path::Path;

use fsg_core::map_consistency::{
    ConsistencyConfig, ConsistencyGrid, OccupancyConfig, OccupancyGrid, FREE, OCCUPIED,
};
use fsg_core::{Pipeline, ScanEstimate};

use crate::run::RunResult;

/// PGM value of an occupied cell (black).
pub const PGM_OCCUPIED: u8 = 0;
/// PGM value of a free cell.
pub const PGM_FREE: u8 = 254;
/// PGM value of an unknown cell.
pub const PGM_UNKNOWN: u8 = 205;
/// `occupied_thresh` of map.yaml: the map_server reads a pixel `v` as occupancy
/// `(255 − v)/255` and marks it occupied above this; 0.65, the map_saver's value (0 → 1.0).
pub const YAML_OCCUPIED_THRESH: f64 = 0.65;
/// `free_thresh` of map.yaml: free below it; 0.196, the ROS map_saver's value, which puts 254
/// (0.004) below and 205 (0.19608) just above, so unknown stays unknown.
pub const YAML_FREE_THRESH: f64 = 0.196;

/// The static beams of the scan just stepped (index `scan`), see
/// `fsg_core::map_consistency::static_beams`; `None` when the scan has no estimate yet (`last`,
/// the last estimate that became final, is not this scan's): a feature scan waits in the
/// pipeline for its bridge, and the scan buffer is not its own.
pub fn static_beams(
    pipeline: &Pipeline,
    scan: u64,
    last: Option<&ScanEstimate>,
) -> Option<Vec<u64>> {
    if last.is_none_or(|e| e.index != scan) {
        return None;
    }
    let mut bits = Vec::new();
    fsg_core::map_consistency::static_beams(pipeline, &mut bits);
    Some(bits)
}

/// The hit/miss grid of a run: every scan with an estimate cast from its final pose (the
/// trajectory's) ⊕ the mount, offered for the map when its static beams are known. Should the
/// run's scans fail to read back from their temporary file, the grid holds those before the
/// failure, and stderr says so.
pub fn hit_miss_grid(r: &RunResult) -> ConsistencyGrid {
    let mut grid = ConsistencyGrid::new(ConsistencyConfig::default()).expect("valid defaults");
    // The estimates and the scans are both in scan order: read side by side.
    let mut poses = r.by_index.iter().peekable();
    let stop = |e: std::io::Error| {
        eprintln!("warning: the map and the consistency score stop at a scan that could not be read back: {e}");
    };
    for s in r.scans.iter() {
        let s = match s {
            Ok(s) => s,
            Err(e) => {
                stop(e);
                break;
            }
        };
        let mut pose = None;
        while let Some(p) = poses.next_if(|p| p.as_ref().map_or(true, |p| p.index <= s.index)) {
            match p {
                Ok(p) => pose = (p.index == s.index).then_some(p.pose),
                Err(e) => {
                    stop(e);
                    return grid;
                }
            }
        }
        if let Some(pose) = pose {
            let sensor = pose.compose(&r.mount);
            grid.add_scan_for_map(
                &sensor,
                s.angle_min,
                s.angle_increment,
                &s.ranges,
                s.static_beams.as_deref(),
            );
        }
    }
    grid
}

/// The global occupancy grid of a run, default parameters.
pub fn occupancy(r: &RunResult) -> OccupancyGrid {
    hit_miss_grid(r)
        .occupancy(&OccupancyConfig::default())
        .expect("valid defaults")
}

/// The binary PGM (P5) of a grid: rows top-down (the highest y first), 0 occupied, 254 free,
/// 205 unknown.
pub fn pgm_bytes(g: &OccupancyGrid) -> Vec<u8> {
    let (w, h) = (g.width as usize, g.height as usize);
    let mut out = format!(
        "P5\n# fsgslam occupancy grid, {} m/cell\n{w} {h}\n255\n",
        g.resolution
    )
    .into_bytes();
    out.reserve(w * h);
    for row in (0..h).rev() {
        out.extend(g.data[row * w..(row + 1) * w].iter().map(|&v| match v {
            OCCUPIED => PGM_OCCUPIED,
            FREE => PGM_FREE,
            _ => PGM_UNKNOWN,
        }));
    }
    out
}

/// The map_server YAML of a grid whose image is `image` (a path relative to the YAML).
pub fn yaml_text(g: &OccupancyGrid, image: &str) -> String {
    format!(
        "image: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {YAML_OCCUPIED_THRESH}\nfree_thresh: {YAML_FREE_THRESH}\n",
        g.resolution, g.origin[0], g.origin[1]
    )
}

/// Writes `<stem>.pgm` and `<stem>.yaml` into `dir`. A grid without cells is written as one
/// unknown pixel at the origin, so that the pair always loads.
pub fn write_map(dir: &Path, stem: &str, g: &OccupancyGrid) -> anyhow::Result<()> {
    let one;
    let g = if g.data.is_empty() {
        one = OccupancyGrid {
            width: 1,
            height: 1,
            data: vec![fsg_core::map_consistency::UNKNOWN],
            ..g.clone()
        };
        &one
    } else {
        g
    };
    let pgm = format!("{stem}.pgm");
    std::fs::write(dir.join(&pgm), pgm_bytes(g)).context(pgm.clone())?;
    let yaml = format!("{stem}.yaml");
    std::fs::write(dir.join(&yaml), yaml_text(g, &pgm)).context(yaml)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fsg_core::map_consistency::UNKNOWN;

    /// Reads a P5 PGM back: width, height, pixels (rows top-down).
    fn read_pgm(b: &[u8]) -> (usize, usize, Vec<u8>) {
        let mut fields = Vec::new();
        let mut i = 0;
        while fields.len() < 4 {
            if b[i] == b'#' {
                while b[i] != b'\n' {
                    i += 1;
                }
            } else if b[i].is_ascii_whitespace() {
                i += 1;
            } else {
                let s = i;
                while !b[i].is_ascii_whitespace() {
                    i += 1;
                }
                fields.push(String::from_utf8(b[s..i].to_vec()).unwrap());
            }
        }
        assert_eq!(fields[0], "P5");
        assert_eq!(fields[3], "255");
        let (w, h) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
        let px = b[i + 1..].to_vec();
        assert_eq!(px.len(), w * h);
        (w, h, px)
    }

    #[test]
    fn pgm_and_yaml_round_trip() {
        let g = OccupancyGrid {
            origin: [-1.25, 2.5],
            resolution: 0.05,
            width: 3,
            height: 2,
            // Row 0 (lowest y) first.
            data: vec![OCCUPIED, FREE, UNKNOWN, FREE, FREE, OCCUPIED],
        };
        let dir = std::env::temp_dir().join(format!("fsg-occ-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_map(&dir, "map", &g).unwrap();
        let (w, h, px) = read_pgm(&std::fs::read(dir.join("map.pgm")).unwrap());
        assert_eq!((w, h), (3, 2));
        // Top row of the image is the highest row of the grid.
        assert_eq!(px, vec![254, 254, 0, 0, 254, 205]);
        // map_server's reading of each pixel gives back the grid.
        let yaml = std::fs::read_to_string(dir.join("map.yaml")).unwrap();
        let field = |k: &str| {
            yaml.lines()
                .find_map(|l| l.strip_prefix(&format!("{k}: ")))
                .unwrap()
                .to_owned()
        };
        assert_eq!(field("image"), "map.pgm");
        assert_eq!(field("mode"), "trinary");
        assert_eq!(field("resolution").parse::<f64>().unwrap(), 0.05);
        assert_eq!(field("origin"), "[-1.25, 2.5, 0.0]");
        let occ_t: f64 = field("occupied_thresh").parse().unwrap();
        let free_t: f64 = field("free_thresh").parse().unwrap();
        assert_eq!(field("negate"), "0");
        for row in 0..h {
            for col in 0..w {
                let p = f64::from(255 - px[(h - 1 - row) * w + col]) / 255.0;
                let v = if p > occ_t {
                    OCCUPIED
                } else if p < free_t {
                    FREE
                } else {
                    UNKNOWN
                };
                assert_eq!(v, g.get(col as u32, row as u32).unwrap(), "{col} {row}");
            }
        }
        // No cell at all: one unknown pixel.
        write_map(&dir, "empty", &OccupancyGrid::default()).unwrap();
        let (w, h, px) = read_pgm(&std::fs::read(dir.join("empty.pgm")).unwrap());
        assert_eq!((w, h, px), (1, 1, vec![205]));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[cfg(test)]
mod sim_tests {
    use super::*;
    use fsg_core::map_consistency::{FREE, OCCUPIED, UNKNOWN};
    use fsg_core::{PipelineConfig, Pose2};
    use nalgebra::Vector2;

    fn distance_to_segment(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
        let d = b - a;
        let t = ((p - a).dot(&d) / d.norm_squared().max(1e-12)).clamp(0.0, 1.0);
        (p - (a + d * t)).norm()
    }

    /// The simulator's map against its world: occupied cells on the true walls, the robot's
    /// path free, and nothing occupied where the people walked.
    #[test]
    fn corridor_people_grid_matches_the_true_world() {
        let scenario = fsg_sim::Scenario::preset("corridor-people").unwrap();
        let sim = fsg_sim::Simulator::try_new(scenario.clone(), 1).unwrap();
        let r = crate::run::run_simulation(sim, PipelineConfig::hierarchical(), true).unwrap();
        let truth = r.truth.as_ref().unwrap();
        let g = occupancy(&r);
        assert!(g.width > 100 && g.height > 10, "{}x{}", g.width, g.height);
        // W is the first true pose: the world → W transform from the first wall.
        let w0 = &scenario.world.walls[0];
        let [a, b] = truth.walls[0].map(|p| Vector2::new(p[0], p[1]));
        let phi = (b - a).y.atan2((b - a).x) - (w0.b - w0.a).y.atan2((w0.b - w0.a).x);
        let rot = Pose2::new(0.0, 0.0, phi);
        let t = a - rot.transform_point(&w0.a);
        let to_w = Pose2::new(t.x, t.y, phi);
        let walls: Vec<(Vector2<f64>, Vector2<f64>)> = truth
            .walls
            .iter()
            .map(|w| {
                (
                    Vector2::new(w[0][0], w[0][1]),
                    Vector2::new(w[1][0], w[1][1]),
                )
            })
            .collect();
        let wall_distance = |p: &Vector2<f64>| {
            walls
                .iter()
                .map(|(a, b)| distance_to_segment(p, a, b))
                .fold(f64::INFINITY, f64::min)
        };
        let centre = |col: u32, row: u32| {
            Vector2::new(
                g.origin[0] + (f64::from(col) + 0.5) * g.resolution,
                g.origin[1] + (f64::from(row) + 0.5) * g.resolution,
            )
        };
        // Occupied cells lie on a wall: within a cell (the half diagonal, 3.5 cm, plus one
        // cell for the estimate's error).
        let (mut occupied, mut on_wall) = (0usize, 0usize);
        for row in 0..g.height {
            for col in 0..g.width {
                if g.get(col, row) == Some(OCCUPIED) {
                    occupied += 1;
                    if wall_distance(&centre(col, row)) <= 1.5 * g.resolution {
                        on_wall += 1;
                    }
                }
            }
        }
        let share = on_wall as f64 / occupied as f64;
        eprintln!("occupied cells {occupied}, on a wall {share:.4}");
        assert!(occupied > 500, "{occupied}");
        assert!(share >= 0.97, "{share}");
        // The robot's own path was seen through from the scans before: free.
        let (mut path, mut free) = (0usize, 0usize);
        for p in truth.poses.iter().skip(50) {
            path += 1;
            free += usize::from(g.at(p.pose.x, p.pose.y) == FREE);
        }
        eprintln!("path cells free {free}/{path}");
        // (the map is built at the estimated poses; the few cells left are where the robot
        // turns and its own footprint, behind the scanner, is not seen through again)
        assert!(free as f64 >= 0.95 * path as f64, "{free}/{path}");
        // The people's paths, away from the walls: never occupied (legs at ±0.16 m of the
        // path with the swing: the band of ±0.25 m is checked every 2 cm). Where a person
        // stands (the first point until they start, the last one for good when they do not
        // walk back) they are an obstacle like any other, and those places are left out.
        let mut standing: Vec<Vector2<f64>> = Vec::new();
        for person in &scenario.people {
            standing.push(to_w.transform_point(&person.path[0]));
            if !person.ping_pong {
                standing.push(to_w.transform_point(&person.path[person.path.len() - 1]));
            }
        }
        let (mut checked, mut hits) = (0usize, 0usize);
        for person in &scenario.people {
            for pair in person.path.windows(2) {
                let (a, b) = (
                    to_w.transform_point(&pair[0]),
                    to_w.transform_point(&pair[1]),
                );
                let d = b - a;
                let n = Vector2::new(-d.y, d.x) / d.norm().max(1e-12);
                let steps = (d.norm() / 0.02).ceil() as usize;
                for i in 0..=steps {
                    for j in -12..=12 {
                        let p = a + d * (i as f64 / steps as f64) + n * (0.02 * j as f64);
                        if wall_distance(&p) < 0.15 || standing.iter().any(|s| (p - s).norm() < 0.5)
                        {
                            continue;
                        }
                        let v = g.at(p.x, p.y);
                        if v != UNKNOWN {
                            checked += 1;
                            hits += usize::from(v == OCCUPIED);
                        }
                    }
                }
            }
        }
        eprintln!("people band cells checked {checked}, occupied {hits}");
        assert!(checked > 1000, "{checked}");
        assert_eq!(hits, 0);
    }
}
