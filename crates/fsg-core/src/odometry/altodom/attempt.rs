//! One match of a scan with the keyframe, classified into an increment and its source.

use nalgebra::{Matrix3, Vector3};

use crate::geometry::{compound, Pose2};
use crate::matching::wlsm::{Match, MatchError};
use crate::sensor::scan::Scan;

use super::recovery::Recovery;
use super::*;

/// One match of a scan with the keyframe, classified.
#[derive(Debug, Clone, Copy)]
pub(super) struct Attempt {
    /// Pose of the scan in the keyframe's frame (m, m, rad).
    pub(super) pose: Pose2,
    /// Its additive covariance in the keyframe's frame (m², m·rad, rad²).
    pub(super) cov: Matrix3<f64>,
    pub(super) source: IncrementSource,
    /// Pairs per valid current point (dimensionless); 1 without a match.
    pub(super) overlap: f64,
    pub(super) degenerate: bool,
    pub(super) matched: Option<Match>,
    pub(super) error: Option<MatchError>,
    /// A recovery moved the match off the guess by more than the jump gate.
    pub(super) jumped: bool,
}

impl Attempt {
    /// No match yet: the prior, overlap 1.
    fn unmatched() -> Attempt {
        Attempt {
            pose: Pose2::IDENTITY,
            cov: Matrix3::zeros(),
            source: IncrementSource::Prior,
            overlap: 1.0,
            degenerate: false,
            matched: None,
            error: None,
            jumped: false,
        }
    }
}

impl AltOdometry {
    /// Matches `scan` with the keyframe, from the guess `rel ⊕ step_guess`, and classifies the
    /// result: its pose in the keyframe's frame, the additive covariance there, the source.
    pub(super) fn attempt(
        &mut self,
        scan: &Scan,
        total_wheel: &Wheel,
        step_guess: &Pose2,
        twist: &Vector3<f64>,
        dt: f64,
    ) -> Attempt {
        let guess = self.rel.compose(step_guess);
        match self.matcher.match_to_reference_moving(scan, &guess, twist) {
            Ok(m) => self.classify_match(scan, m, total_wheel, step_guess, twist, dt),
            Err(e) => self.classify_failure(scan, e, total_wheel, step_guess, twist, dt),
        }
    }

    /// The match `m` from the guess, checked by the recovery when it cannot be trusted from
    /// its guess alone, or replaced by the match from the lidar's own prediction.
    fn classify_match(
        &mut self,
        scan: &Scan,
        m: Match,
        total_wheel: &Wheel,
        step_guess: &Pose2,
        twist: &Vector3<f64>,
        dt: f64,
    ) -> Attempt {
        let guess = self.rel.compose(step_guess);
        let mut out = Attempt::unmatched();
        out.matched = Some(m);
        out.degenerate = m.degenerate;
        out.overlap = m.pairs as f64 / (m.current_points.max(1)) as f64;
        let fits = self.fits(&m);
        let usable = fits && self.plausible_jump(&m, total_wheel, step_guess);
        let verdict = if usable && self.predicted(total_wheel) {
            Recovery::Undecided
        } else {
            // The match cannot be trusted from its guess alone: lidar-only without a
            // prediction, or it leaves the gates around the wheels' guess (the wheels
            // may be the ones at fault: the search decides).
            self.recover(scan, &guess, twist, fits.then_some(&m))
        };
        let verdict = self.against_wheels(verdict, total_wheel, step_guess);
        // The wheels may have seeded the matcher into a wrong basin, or be at fault
        // themselves: the match from the lidar's own prediction competes.
        let verdict = match verdict {
            Recovery::Agree(_) => verdict,
            _ if usable => verdict,
            _ => match self.lidar_seeded(scan, total_wheel, step_guess, twist) {
                Some(r) if !fits || self.beats(&r, &m) => Recovery::Agree(r),
                _ => verdict,
            },
        };
        let (k, sk, src) = if let Recovery::Agree(r) = verdict {
            out.jumped = !total_wheel.present && self.jumps(&r, &guess);
            out.matched = Some(r);
            out.degenerate = r.degenerate;
            out.overlap = r.pairs as f64 / (r.current_points.max(1)) as f64;
            (r.displacement, r.covariance, IncrementSource::Wlsm)
        } else if matches!(verdict, Recovery::Reject) || !usable {
            self.fallback_relative(total_wheel, dt)
        } else {
            self.kept_match(&m, total_wheel, step_guess)
        };
        out.pose = k;
        out.cov = sk;
        out.source = src;
        out
    }

    /// A usable match from the guess, as it is or, when degenerate, fused with the wheels'
    /// prediction or the lidar-only guess (or replaced by the wheels').
    fn kept_match(
        &self,
        m: &Match,
        total_wheel: &Wheel,
        step_guess: &Pose2,
    ) -> (Pose2, Matrix3<f64>, IncrementSource) {
        if total_wheel.present && m.degenerate && self.config.fuse_degenerate {
            // The wheel's prediction of this scan in the keyframe's frame, treated as
            // independent of the match (it shares the previous match's error: the
            // fusion is then slightly over-confident, unless the previous scan is the
            // keyframe, as it is after any fused increment).
            let (wp, wc) = compound(
                &self.rel,
                &self.rel_cov,
                &total_wheel.pose,
                &total_wheel.cov,
            );
            match fuse(&wp, &wc, &m.displacement, &m.covariance) {
                Some((x, c)) => (x, c, IncrementSource::Fused),
                // Never the degenerate match alone: its covariance is the 1 m floor
                // along the weak direction, far above the wheels'.
                None if m.degenerate => (wp, wc, IncrementSource::Wheel),
                None => (m.displacement, m.covariance, IncrementSource::Wlsm),
            }
        } else if m.degenerate && total_wheel.present {
            let (p, c) = compound(
                &self.rel,
                &self.rel_cov,
                &total_wheel.pose,
                &total_wheel.cov,
            );
            (p, c, IncrementSource::Wheel)
        } else if m.degenerate && self.config.fuse_degenerate && self.predicted(total_wheel) {
            // Lidar-only, the constant-increment guess stands in for the wheels: along
            // the weak direction the match kept its start anyway, and the guess is good
            // to the jump gate, not to the match's 1 m floor.
            let (gp, gc) = compound(&self.rel, &self.rel_cov, step_guess, &self.motion_prior());
            match fuse(&gp, &gc, &m.displacement, &m.covariance) {
                Some((x, c)) => (x, c, IncrementSource::Fused),
                None => (m.displacement, m.covariance, IncrementSource::Wlsm),
            }
        } else {
            (m.displacement, m.covariance, IncrementSource::Wlsm)
        }
    }

    /// The match from the guess failed with `e`: the recovery search, or the match from the
    /// lidar's own prediction, may still find one; else the fallback.
    fn classify_failure(
        &mut self,
        scan: &Scan,
        e: MatchError,
        total_wheel: &Wheel,
        step_guess: &Pose2,
        twist: &Vector3<f64>,
        dt: f64,
    ) -> Attempt {
        let guess = self.rel.compose(step_guess);
        let mut out = Attempt::unmatched();
        out.error = Some(e);
        let verdict = self.recover(scan, &guess, twist, None);
        let verdict = match self.against_wheels(verdict, total_wheel, step_guess) {
            Recovery::Agree(r) => Recovery::Agree(r),
            v => match self.lidar_seeded(scan, total_wheel, step_guess, twist) {
                Some(r) => Recovery::Agree(r),
                None => v,
            },
        };
        let (k, sk, src) = match verdict {
            Recovery::Agree(r) => {
                out.jumped = !total_wheel.present && self.jumps(&r, &guess);
                out.matched = Some(r);
                out.error = None;
                out.degenerate = r.degenerate;
                out.overlap = r.pairs as f64 / (r.current_points.max(1)) as f64;
                (r.displacement, r.covariance, IncrementSource::Wlsm)
            }
            _ => self.fallback_relative(total_wheel, dt),
        };
        out.pose = k;
        out.cov = sk;
        out.source = src;
        out
    }
    /// Whether a match converged, overlaps enough and fits the noise model.
    pub(super) fn fits(&self, m: &Match) -> bool {
        m.converged
            && m.pairs as f64 / (m.current_points.max(1)) as f64 >= self.config.min_overlap
            && m.mean_chi2 <= self.config.max_mean_chi2
    }
}
