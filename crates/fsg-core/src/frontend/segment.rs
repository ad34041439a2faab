//! The SPmodel segment (`docs/algorithms.md` §7.3, §10.1): a supporting line given by a frame E
//! whose x-axis lies along the line, with the 2×2 covariance of its perturbation
//! `p_E = (d_y, d_φ)`, and a deterministic extent along the x-axis (no length uncertainty).

use nalgebra::{Matrix2, Vector2};

use crate::geometry::Pose2;

/// A segment in some reference frame (the robot frame for an observation, W for the map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Location of the segment frame E: origin on the line (the weighted centroid of the points
    /// for an observation), x-axis along the line, free space on the left (m, rad).
    pub location: Pose2,
    /// Covariance of the perturbation `(d_y, d_φ)` (m², m·rad, rad²).
    pub covariance: Matrix2<f64>,
    /// Abscissa of the first endpoint on E's x-axis (m), `s_min ≤ s_max`.
    pub s_min: f64,
    /// Abscissa of the second endpoint on E's x-axis (m).
    pub s_max: f64,
    /// Number of points the segment was fitted to.
    pub points: u32,
    /// Index of the first beam of the scan in the segment.
    pub first_beam: u32,
    /// Index of the last beam of the scan in the segment.
    pub last_beam: u32,
}

impl Segment {
    /// Length `l = s_max − s_min` (m).
    #[inline]
    pub fn length(&self) -> f64 {
        self.s_max - self.s_min
    }

    /// The two endpoints in the reference frame (m).
    #[inline]
    pub fn endpoints(&self) -> (Vector2<f64>, Vector2<f64>) {
        (
            self.location
                .transform_point(&Vector2::new(self.s_min, 0.0)),
            self.location
                .transform_point(&Vector2::new(self.s_max, 0.0)),
        )
    }

    /// The centre point in the reference frame (m).
    #[inline]
    pub fn center(&self) -> Vector2<f64> {
        self.location
            .transform_point(&Vector2::new(0.5 * (self.s_min + self.s_max), 0.0))
    }

    /// The same segment seen from a frame in which the current reference frame is at `frame`
    /// (the covariance is intrinsic to E and does not change).
    #[inline]
    pub fn transformed(&self, frame: &Pose2) -> Segment {
        Segment {
            location: frame.compose(&self.location),
            ..*self
        }
    }

    /// Signed distance (m) of point `p` (in the reference frame) from the supporting line;
    /// positive on the free (left) side.
    #[inline]
    pub fn signed_distance(&self, p: &Vector2<f64>) -> f64 {
        self.location.inverse_transform_point(p).y
    }
}
