//! One scan, corrected by the sensor model: every beam with its bearing, corrected range,
//! σ_r, Cartesian point and covariance in the robot frame. The buffer is sized at construction
//! and refilled in place, so converting a scan allocates nothing.

use nalgebra::{Matrix2, Vector2};

use crate::geometry::{rot2, Pose2};
use crate::sensor::{InvalidReading, SensorModel};

/// One beam of a corrected scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam {
    /// Bearing in the sensor frame (rad, x forward, counter-clockwise).
    pub bearing: f64,
    /// Corrected range r of eq. (1) (m); 0 when the beam is invalid.
    pub range: f64,
    /// Range standard deviation σ_r of eq. (3) (m); 0 when invalid.
    pub sigma_r: f64,
    /// The point in the robot frame (m); zero when invalid.
    pub point: Vector2<f64>,
    /// The point covariance in the robot frame (m²), §2.4 rotated by the mounting.
    pub covariance: Matrix2<f64>,
    /// `Ok(())` for a range, or why there is none.
    pub status: Result<(), InvalidReading>,
}

impl Beam {
    /// True when the beam carries a range.
    #[inline]
    pub fn is_valid(&self) -> bool {
        self.status.is_ok()
    }
}

/// Why a scan could not be converted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanError {
    /// More beams than the buffer was built for.
    TooManyBeams {
        /// Beams in the input.
        got: usize,
        /// Capacity of the buffer.
        capacity: usize,
    },
    /// The angles of a log scan were not finite, or the increment was zero.
    BadAngles,
    /// The scan had no beams at all.
    Empty,
}

impl std::fmt::Display for ScanError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScanError::TooManyBeams { got, capacity } => {
                write!(
                    f,
                    "scan has {got} beams, the pipeline was built for at most {capacity}"
                )
            }
            ScanError::BadAngles => {
                write!(f, "scan angles are not finite or the increment is zero")
            }
            ScanError::Empty => write!(f, "scan has no beams"),
        }
    }
}

impl std::error::Error for ScanError {}

/// A corrected scan: the beams in their angular order, in the robot frame.
#[derive(Debug, Clone)]
pub struct Scan {
    /// Time stamp of the scan (s).
    pub stamp: f64,
    /// Angular step between consecutive beams (rad).
    pub angle_increment: f64,
    /// The sensor's location in the robot frame, `x_RS`, that the scan was filled with (m, rad).
    pub mount: Pose2,
    beams: Vec<Beam>,
    valid: usize,
}

impl Scan {
    /// An empty scan able to hold `capacity` beams.
    pub fn with_capacity(capacity: usize) -> Self {
        Scan {
            stamp: 0.0,
            angle_increment: 0.0,
            mount: Pose2::IDENTITY,
            beams: Vec::with_capacity(capacity),
            valid: 0,
        }
    }

    /// The beams, in angular order.
    #[inline]
    pub fn beams(&self) -> &[Beam] {
        &self.beams
    }

    /// Number of beams.
    #[inline]
    pub fn len(&self) -> usize {
        self.beams.len()
    }

    /// True when there is no beam.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.beams.is_empty()
    }

    /// The corrected range of every beam as `f32` (m), NaN for an invalid one: the form of a
    /// `LaserScan` message and of the outputs.
    pub fn ranges_f32(&self) -> impl Iterator<Item = f32> + '_ {
        self.beams.iter().map(|b| {
            if b.is_valid() {
                b.range as f32
            } else {
                f32::NAN
            }
        })
    }

    /// Number of beams with a range.
    #[inline]
    pub fn valid_count(&self) -> usize {
        self.valid
    }

    /// Capacity in beams.
    #[inline]
    pub fn capacity(&self) -> usize {
        self.beams.capacity()
    }

    /// Fills the scan from LMS 200 value words, in the variant and range mode of the model.
    /// `mount` is the sensor's location in the robot frame, `x_RS`.
    pub fn fill_from_words(
        &mut self,
        model: &SensorModel,
        mount: &Pose2,
        words: &[u16],
        stamp: f64,
    ) -> Result<(), ScanError> {
        let variant = model.config().variant;
        self.begin(words.len(), stamp, variant.resolution.step_rad())?;
        self.mount = *mount;
        for (i, &w) in words.iter().enumerate() {
            let bearing = variant.bearing_rad(i);
            self.push(model, mount, bearing, model.range_from_word(w));
        }
        Ok(())
    }

    /// Fills the scan from ranges in metres (a CARMEN or LaserScan log). Non-finite values and
    /// values at or above the range mode's first error code are invalid.
    pub fn fill_from_ranges<T: Copy + Into<f64>>(
        &mut self,
        model: &SensorModel,
        mount: &Pose2,
        ranges: &[T],
        angle_min: f64,
        angle_increment: f64,
        stamp: f64,
    ) -> Result<(), ScanError> {
        if !(angle_min.is_finite() && angle_increment.is_finite()) || angle_increment == 0.0 {
            return Err(ScanError::BadAngles);
        }
        self.begin(ranges.len(), stamp, angle_increment)?;
        self.mount = *mount;
        for (i, &r) in ranges.iter().enumerate() {
            let bearing = angle_min + i as f64 * angle_increment;
            self.push(model, mount, bearing, model.range_from_metres(r.into()));
        }
        Ok(())
    }

    /// Makes this scan a copy of `other` without allocating when the capacity suffices (it
    /// grows otherwise, as `Vec::extend_from_slice` does).
    pub fn copy_from(&mut self, other: &Scan) {
        self.stamp = other.stamp;
        self.angle_increment = other.angle_increment;
        self.mount = other.mount;
        self.valid = other.valid;
        self.beams.clear();
        self.beams.extend_from_slice(&other.beams);
    }

    /// Marks beam `i` invalid for `reason` (no effect on an invalid beam or an index past the end).
    pub fn invalidate(&mut self, i: usize, reason: InvalidReading) {
        if let Some(b) = self.beams.get_mut(i) {
            if b.status.is_ok() {
                b.status = Err(reason);
                self.valid -= 1;
            }
        }
    }

    fn begin(&mut self, n: usize, stamp: f64, increment: f64) -> Result<(), ScanError> {
        if n == 0 {
            return Err(ScanError::Empty);
        }
        if n > self.beams.capacity() {
            return Err(ScanError::TooManyBeams {
                got: n,
                capacity: self.beams.capacity(),
            });
        }
        self.beams.clear();
        self.valid = 0;
        self.stamp = stamp;
        self.angle_increment = increment;
        Ok(())
    }

    #[inline]
    fn push(
        &mut self,
        model: &SensorModel,
        mount: &Pose2,
        bearing: f64,
        range: Result<crate::sensor::Range, InvalidReading>,
    ) {
        let beam = match range {
            Ok(r) => {
                self.valid += 1;
                let (s, c) = bearing.sin_cos();
                let p = Vector2::new(r.range_m * c, r.range_m * s);
                let cov_s = model.point_covariance(r.range_m, bearing, r.sigma_r_m);
                let rm = rot2(mount.phi);
                Beam {
                    bearing,
                    range: r.range_m,
                    sigma_r: r.sigma_r_m,
                    point: mount.transform_point(&p),
                    covariance: rm * cov_s * rm.transpose(),
                    status: Ok(()),
                }
            }
            Err(e) => Beam {
                bearing,
                range: 0.0,
                sigma_r: 0.0,
                point: Vector2::zeros(),
                covariance: Matrix2::zeros(),
                status: Err(e),
            },
        };
        self.beams.push(beam);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_become_points_in_the_robot_frame() {
        let model = SensorModel::default();
        let mut scan = Scan::with_capacity(361);
        let mut words = [3000u16; 361];
        words[10] = 0x1FFF;
        let mount = Pose2::new(0.1, 0.0, 0.0);
        scan.fill_from_words(&model, &mount, &words, 1.5).unwrap();
        assert_eq!(scan.len(), 361);
        assert_eq!(scan.valid_count(), 360);
        assert_eq!(scan.beams()[10].status, Err(InvalidReading::NoEcho));
        let ahead = scan.beams()[180];
        assert!((ahead.point.x - (0.1 + 3.0 - 0.00543)).abs() < 1e-5);
        assert!(ahead.point.y.abs() < 1e-9);
        // Looking ahead, the range noise is along x.
        assert!(ahead.covariance[(0, 0)] > 100.0 * ahead.covariance[(1, 1)]);
        assert!(matches!(
            scan.fill_from_words(&model, &mount, &[0u16; 400], 0.0),
            Err(ScanError::TooManyBeams { .. })
        ));
    }

    #[test]
    fn copies_and_invalidation_keep_the_count() {
        let model = SensorModel::default();
        let mut a = Scan::with_capacity(3);
        a.fill_from_ranges(
            &model,
            &Pose2::IDENTITY,
            &[1.0f64, 2.0, f64::NAN],
            0.0,
            0.1,
            4.0,
        )
        .unwrap();
        let mut b = Scan::with_capacity(3);
        b.copy_from(&a);
        assert_eq!(b.beams(), a.beams());
        assert_eq!((b.valid_count(), b.stamp), (2, 4.0));
        b.invalidate(0, InvalidReading::InFreeSpace);
        b.invalidate(0, InvalidReading::InFreeSpace);
        b.invalidate(2, InvalidReading::InFreeSpace);
        b.invalidate(9, InvalidReading::InFreeSpace);
        assert_eq!(b.valid_count(), 1);
        assert_eq!(b.beams()[0].status, Err(InvalidReading::InFreeSpace));
        assert_eq!(b.beams()[2].status, Err(InvalidReading::NotFinite));
    }

    #[test]
    fn log_ranges_mark_codes_and_nan_invalid() {
        let model = SensorModel::default();
        let mut scan = Scan::with_capacity(4);
        scan.fill_from_ranges(
            &model,
            &Pose2::IDENTITY,
            &[1.0f32, f32::NAN, 8.191, 2.0],
            -0.1,
            0.1,
            0.0,
        )
        .unwrap();
        assert_eq!(scan.valid_count(), 2);
        assert_eq!(
            scan.fill_from_ranges(&model, &Pose2::IDENTITY, &[1.0f64], 0.0, 0.0, 0.0),
            Err(ScanError::BadAngles)
        );
    }
}
