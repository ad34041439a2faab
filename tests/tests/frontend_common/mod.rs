//! Functions shared by the front-end integration tests: simulated runs turned into corrected scans,
//! and the ground truth of the extracted segments.

#![allow(dead_code)]

use fsg_core::frontend::grid::FuzzyGrid;
use fsg_core::{Extractor, Pose2, Scan, Segment, SegmentBuffer, SensorModel};
use fsg_sim::{BeamLabel, Frame, Scenario, Simulator};

/// A simulated run feeding corrected scans.
pub struct SimScans {
    pub sim: Simulator,
    pub model: SensorModel,
    pub mount: Pose2,
    pub frame: Frame,
    pub scan: Scan,
}

impl SimScans {
    pub fn new(scenario: Scenario, seed: u64) -> Self {
        let model = SensorModel::new(scenario.sensor).expect("scenario sensor is valid");
        let mount = scenario.mount;
        let n = scenario.sensor.variant.beam_count();
        SimScans {
            sim: Simulator::new(scenario, seed),
            model,
            mount,
            frame: Frame::with_capacity(n),
            scan: Scan::with_capacity(n),
        }
    }

    /// Advances to the next frame and converts it; false at the end of the path.
    pub fn next(&mut self) -> bool {
        if !self.sim.next_frame(&mut self.frame) {
            return false;
        }
        self.scan
            .fill_from_words(
                &self.model,
                &self.mount,
                &self.frame.words,
                self.frame.stamp,
            )
            .expect("simulated scans fit");
        true
    }
}

/// What the points of a segment are, by the simulator's labels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Composition {
    pub total: usize,
    pub spurious: usize,
    /// The wall most points are on, and how many.
    pub wall: Option<(u32, usize)>,
}

impl Composition {
    pub fn of(beams: &[u32], labels: &[BeamLabel]) -> Self {
        let mut spurious = 0;
        let mut walls: Vec<(u32, usize)> = Vec::new();
        for &b in beams {
            match labels[b as usize] {
                BeamLabel::Static { wall } => match walls.iter_mut().find(|(w, _)| *w == wall) {
                    Some(e) => e.1 += 1,
                    None => walls.push((wall, 1)),
                },
                BeamLabel::Dynamic { .. } | BeamLabel::MixedPixel => spurious += 1,
                BeamLabel::NoReturn => {}
            }
        }
        walls.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        Composition {
            total: beams.len(),
            spurious,
            wall: walls.first().copied(),
        }
    }

    /// More than half the points are people or mixed pixels.
    pub fn mostly_spurious(&self) -> bool {
        2 * self.spurious > self.total
    }
}

/// Offset (m) and angle (rad) of a segment (robot frame, robot at `pose`) against wall `w`.
pub fn wall_error(seg: &Segment, pose: &Pose2, scenario: &Scenario, w: u32) -> Option<(f64, f64)> {
    let wall = &scenario.world.walls[w as usize];
    let loc = pose.compose(&seg.location);
    fsg_core::frontend::linefit::spmodel_line_error(&loc, &wall.a, &wall.b).map(|e| (e.x, e.y))
}

/// Runs the extractor on the current scan, with or without the grid.
pub fn extract(
    ex: &mut Extractor,
    scans: &SimScans,
    grid: Option<&FuzzyGrid>,
    pose: &Pose2,
    out: &mut SegmentBuffer,
) {
    ex.extract(&scans.scan, grid.map(|g| (g, pose)), out)
        .expect("extraction of a simulated scan");
}
