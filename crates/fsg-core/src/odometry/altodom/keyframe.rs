//! The keyframe: when a scan must become it, setting it as the matcher's reference, and the
//! cross-check of the two matches of a re-keyed scan.

use nalgebra::{Matrix3, Vector3};

use crate::geometry::{compound, inverse_covariance, wrap_angle, Pose2};
use crate::matching::wlsm::MatchError;
use crate::sensor::scan::Scan;

use super::*;

impl AltOdometry {
    /// Whether the scan of `attempt` must become the keyframe: after any increment that is not
    /// one plain, well-constrained match (a fallback, a fused or a degenerate match carry the
    /// wheel's or the guess's error along some direction, and the next matches would re-use it
    /// as if measured), or when it is too far from the keyframe or overlaps it too little.
    pub(super) fn needs_keyframe(&self, attempt: &Attempt) -> bool {
        attempt.source != IncrementSource::Wlsm
            || attempt.degenerate
            || attempt.pose.translation().norm() > self.config.keyframe_translation_m
            || attempt.pose.phi.abs() > self.config.keyframe_rotation_rad
            || attempt.overlap < self.config.keyframe_min_overlap
    }

    /// Makes `scan` the keyframe (the matcher's reference).
    pub(super) fn set_keyframe(
        &mut self,
        scan: &Scan,
        twist: &Vector3<f64>,
        link: Option<Pose2>,
    ) -> Result<(), AltOdomError> {
        // Local map: the keyframe being replaced stays in the reference, at its pose in the new
        // keyframe's frame, when the link to the new one is a good match.
        self.has_old_kf = false;
        if self.local_map {
            if let Some(l) = link {
                std::mem::swap(&mut self.old_kf, &mut self.kf_scan);
                self.old_kf_twist = self.kf_twist;
                self.old_kf_pose = l.inverse();
                self.has_old_kf = true;
            }
        }
        if self.local_map || self.recovery.is_some() {
            self.kf_scan.copy_from(scan);
            self.kf_twist = *twist;
        }
        self.recovery_ref = None;
        self.anchored_at_feature = false;
        self.wheel = Wheel::NONE;
        self.wheel.present = true;
        self.rel = Pose2::IDENTITY;
        self.rel_cov = Matrix3::zeros();
        self.has_keyframe = true;
        self.keyframes += 1;
        let set = self.matcher.set_reference_moving(scan, twist);
        if set.is_ok() && self.has_old_kf {
            // Room was reserved at construction; a failure leaves the single-scan reference.
            let _ = self.matcher.add_to_reference_moving(
                &self.old_kf,
                &self.old_kf_pose,
                &self.old_kf_twist,
            );
        }
        match set {
            Ok(()) => Ok(()),
            Err(MatchError::TooManyBeams { got, capacity }) => {
                Err(AltOdomError::TooManyBeams { got, capacity })
            }
            // Other errors cannot happen in set_reference; a bad keyframe then fails its
            // match, and the next scan replaces it.
            Err(_) => Ok(()),
        }
    }

    /// The match `first` to the keyframe is out of its criteria: the previous scan, which was
    /// still within them, becomes the keyframe (its pose relative to the old one is that good
    /// match), and this scan is matched to it afresh. Matching this scan would otherwise bake
    /// its own, worse match into the chain.
    pub(super) fn rekey(
        &mut self,
        scan: &Scan,
        total_wheel: &Wheel,
        first: Attempt,
        step_guess: &Pose2,
        twist: &Vector3<f64>,
        dt: f64,
    ) -> Result<Attempt, AltOdomError> {
        let wheel_since_prev = self.wheel;
        let (old_rel, old_cov) = (self.rel, self.rel_cov);
        self.chain.push(&self.rel, &self.rel_cov);
        self.keyframe_pose = self.keyframe_pose.compose(&self.rel);
        let prev_twist = self.prev_twist;
        let link = total_wheel.present.then_some(self.rel);
        let prev = std::mem::replace(&mut self.prev_scan, Scan::with_capacity(0));
        let set = self.set_keyframe(&prev, &prev_twist, link);
        self.prev_scan = prev;
        set?;
        // set_keyframe forgot the wheel since the previous scan; it is still needed.
        self.wheel = wheel_since_prev;
        self.rekeyed += 1;
        let mut attempt = self.attempt(scan, total_wheel, step_guess, twist, dt);
        self.cross_check(&first, &mut attempt, &old_rel, &old_cov, step_guess);
        Ok(attempt)
    }

    /// After a re-keying, the scan has two estimates: `first`, its match with the old keyframe
    /// (usable, but out of the keyframe criteria), and `second`, its match with the previous
    /// scan (the new keyframe, at `old_rel` with covariance `old_cov` in the old one's frame).
    /// Both are calibrated matches of the same scan, so they must agree within their
    /// covariances (χ²₃ at [`AltOdomConfig::cross_check_probability`]); when they do not, one is
    /// a false minimum (a repetitive room), and the one whose increment is nearer the guessed
    /// one is kept. A false minimum would otherwise become a keyframe and stay in the chain.
    pub(super) fn cross_check(
        &mut self,
        first: &Attempt,
        second: &mut Attempt,
        old_rel: &Pose2,
        old_cov: &Matrix3<f64>,
        step_guess: &Pose2,
    ) {
        let usable = |a: &Attempt| a.source == IncrementSource::Wlsm && !a.degenerate;
        if !(usable(first) && usable(second)) || self.cross_gate.is_infinite() {
            return;
        }
        let (via, via_cov) = compound(old_rel, old_cov, &second.pose, &second.cov);
        let d = Vector3::new(
            via.x - first.pose.x,
            via.y - first.pose.y,
            wrap_angle(via.phi - first.pose.phi),
        );
        let agree = match (via_cov + first.cov).try_inverse() {
            Some(inv) => (d.transpose() * inv * d)[0] <= self.cross_gate,
            None => true,
        };
        if agree {
            return;
        }
        self.disagreements += 1;
        let guess = old_rel.compose(step_guess);
        let miss = |p: &Pose2| (p.translation() - guess.translation()).norm();
        if miss(&first.pose) < miss(&via) {
            // The old keyframe's match, moved into the new keyframe's frame.
            let inv = old_rel.inverse();
            let (pose, cov) = compound(
                &inv,
                &inverse_covariance(old_rel, old_cov),
                &first.pose,
                &first.cov,
            );
            second.pose = pose;
            second.cov = cov;
            second.matched = first.matched;
            second.overlap = first.overlap;
        }
    }
}
