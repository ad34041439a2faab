//! The lidar-only recovery: a correlative search around the guess decides whether a match is
//! kept, replaced by the match from the search's optimum, or rejected; and the wheel-free seed
//! that competes with a wheel guess.

use nalgebra::Vector3;

use crate::geometry::{differential_to_additive, wrap_angle, Pose2};
use crate::matching::correlative::LoopMatch;
use crate::matching::wlsm::Match;
use crate::sensor::scan::Scan;

use super::*;

/// Half-size of the recovery's likelihood field around the keyframe (m): the LMS 200's 8 m mode
/// with room for the window; farther keyframe points are left out of the search (not of WLSM).
pub(super) const RECOVERY_EXTENT_M: f64 = 10.0;

/// Largest distance between a match and the recovery search's refined optimum for the two to
/// agree (m): two cells of the search's 5 cm grid. Two estimates of the same minimum agree to
/// about a centimetre; a distinct minimum of a scan is at least a wall spacing or a beam
/// spacing away.
pub(super) const RECOVERY_AGREEMENT_M: f64 = 0.1;

/// Largest rotation between a match and the recovery's optimum for the two to agree (rad):
/// about 3°, twice the search's rotation step at the field's 10 m (`0.05 m / 10 m` per step
/// at the farthest point, 0.3°) many times over, and well below a false rotational minimum.
pub(super) const RECOVERY_AGREEMENT_RAD: f64 = 0.05;

/// Largest distance between two WLSM matches of the same scan, from different starts, for them
/// to have converged to the same minimum (m): they stop within a few per cent of a standard
/// deviation (1–5 mm) of it, pair sets frozen apart can add a few millimetres.
pub(super) const RECOVERY_SAME_MINIMUM_M: f64 = 0.01;

/// Largest rotation between two WLSM matches in the same minimum (rad), about 0.3°.
pub(super) const RECOVERY_SAME_MINIMUM_RAD: f64 = 0.005;

/// Outcomes of the lidar-only recovery ([`AltOdomConfig::lidar_only_recovery`]) so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecoveryCounts {
    /// The match from the guess agreed with the correlative search and was kept (count).
    pub confirmed: u64,
    /// The match from the search's optimum replaced it (count).
    pub rematched: u64,
    /// Neither agreed: the increment fell back to the prior (count).
    pub rejected: u64,
    /// The search could not decide (too few points, no overlap, a degenerate scene, or a
    /// score below [`AltOdomConfig::min_overlap`]): the old rule applied (count).
    pub undecided: u64,
}

/// The verdict of a recovery (a short-lived value on the stack: the size of `Match` is fine).
#[allow(clippy::large_enum_variant)]
pub(super) enum Recovery {
    /// A match consistent with the correlative search's optimum.
    Agree(Match),
    /// No match agrees with the search's optimum.
    Reject,
    /// The search cannot decide.
    Undecided,
}
impl AltOdometry {
    /// The lidar-only recovery ([`AltOdomConfig::lidar_only_recovery`]): an exact correlative
    /// search of `scan` against the keyframe around `guess` (both in the keyframe's frame),
    /// refined; `first`, the match from the guess when it fits, is kept if it agrees with the
    /// search's optimum, else WLSM is run from that optimum and kept if it fits and agrees.
    pub(super) fn recover(
        &mut self,
        scan: &Scan,
        guess: &Pose2,
        twist: &Vector3<f64>,
        first: Option<&Match>,
    ) -> Recovery {
        let verdict = self.recover_inner(scan, guess, twist, first);
        let c = &mut self.recoveries;
        match &verdict {
            Recovery::Agree(m) if first.is_some_and(|f| f == m) => c.confirmed += 1,
            Recovery::Agree(_) => c.rematched += 1,
            Recovery::Reject => c.rejected += 1,
            Recovery::Undecided => c.undecided += 1,
        }
        verdict
    }

    pub(super) fn recover_inner(
        &mut self,
        scan: &Scan,
        guess: &Pose2,
        twist: &Vector3<f64>,
        first: Option<&Match>,
    ) -> Recovery {
        if first.is_some_and(|m| m.degenerate) {
            // Along its weak direction a degenerate match keeps its start: neither it nor a
            // match from the optimum measures the motion there.
            return Recovery::Undecided;
        }
        let Some(found) = self.search_optimum(scan, guess) else {
            return Recovery::Undecided;
        };
        // A match agrees with the search's optimum when it is within two cells and 3° of it
        // and consistent with it under both covariances (the search's, differential in the
        // scan's frame, made additive in the keyframe's like the matches'), at the χ²₃ gate of
        // the re-keying cross-check.
        let found_cov = differential_to_additive(found.pose.phi, &found.covariance);
        let gate = if self.cross_gate.is_finite() {
            self.cross_gate
        } else {
            crate::chi2::chi2_quantile(0.9999, 3)
        };
        let agrees = |m: &Match| {
            let x = &m.displacement;
            let d = Vector3::new(
                x.x - found.pose.x,
                x.y - found.pose.y,
                wrap_angle(x.phi - found.pose.phi),
            );
            let consistent = match (found_cov + m.covariance).try_inverse() {
                Some(inv) => (d.transpose() * inv * d)[0] <= gate,
                None => false,
            };
            d.fixed_rows::<2>(0).norm() <= RECOVERY_AGREEMENT_M
                && d[2].abs() <= RECOVERY_AGREEMENT_RAD
                && consistent
        };
        // WLSM from the search's optimum: the minimum of the scan's cost in the optimum's basin.
        // It replaces the match from the guess unless both ended in the same minimum (two WLSM
        // runs that do agree to millimetres; the search alone only to its resolution).
        let same = |a: &Pose2, b: &Pose2| {
            (a.translation() - b.translation()).norm() <= RECOVERY_SAME_MINIMUM_M
                && wrap_angle(a.phi - b.phi).abs() <= RECOVERY_SAME_MINIMUM_RAD
        };
        let fresh = self
            .matcher
            .match_to_reference_moving(scan, &found.pose, twist)
            .ok()
            .filter(|r| !r.degenerate);
        match (fresh, first) {
            (Some(r), Some(m)) if self.fits(&r) && agrees(&r) => {
                if same(&r.displacement, &m.displacement) {
                    Recovery::Agree(*m)
                } else {
                    Recovery::Agree(r)
                }
            }
            (Some(r), None) if self.fits(&r) && agrees(&r) => Recovery::Agree(r),
            // WLSM failed from the optimum: the match from the guess stands if the search
            // confirms it.
            (_, Some(m)) if agrees(m) => Recovery::Agree(*m),
            _ => Recovery::Reject,
        }
    }

    /// The correlative search's optimum for `scan` around `guess` against the keyframe (made the
    /// search's reference at the first recovery against it); `None` when the search cannot
    /// decide (too few points, no overlap, a degenerate scene, a score below
    /// [`AltOdomConfig::min_overlap`]).
    pub(super) fn search_optimum(&mut self, scan: &Scan, guess: &Pose2) -> Option<LoopMatch> {
        let search = self.recovery.as_mut()?;
        if self.recovery_ref.is_none() {
            // Capacities: the keyframe and the scan hold at most `capacity` beams.
            self.ref_points.clear();
            self.ref_points.extend(
                self.kf_scan
                    .beams()
                    .iter()
                    .filter(|b| b.is_valid())
                    .map(|b| b.point),
            );
            self.recovery_ref = Some(search.set_reference(&self.ref_points).is_ok());
        }
        if self.recovery_ref != Some(true) {
            return None;
        }
        self.query_points.clear();
        self.query_points.extend(
            scan.beams()
                .iter()
                .filter(|b| b.is_valid())
                .map(|b| b.point),
        );
        match search.match_points(&self.query_points, guess) {
            Ok(f) if f.degenerate == 0 && f.score >= self.config.min_overlap => Some(f),
            _ => None,
        }
    }

    /// Whether match `m` is off `guess` (both in the keyframe's frame) by more than the jump gate.
    pub(super) fn jumps(&self, m: &Match, guess: &Pose2) -> bool {
        (m.displacement.translation() - guess.translation()).norm() > self.config.max_jump_m
    }

    /// The jump gate ([`AltOdomConfig::max_jump_m`]): the match's increment since the previous
    /// scan must lie within `max_jump_m` of the guessed increment, when the guess is a
    /// prediction (wheel odometry, or a constant velocity already estimated).
    pub(super) fn plausible_jump(&self, m: &Match, wheel: &Wheel, step_guess: &Pose2) -> bool {
        if !self.predicted(wheel) {
            return true;
        }
        let step = self.rel.between(&m.displacement);
        (step.translation() - step_guess.translation()).norm() <= self.config.max_jump_m
            && (!wheel.present || wrap_angle(step.phi - step_guess.phi).abs() <= MAX_JUMP_RAD)
    }

    /// With wheel odometry, a match the recovery search accepted against the wheels' guess
    /// replaces the wheels only when a second, independent prediction backs it: it lies within
    /// the jump gate of the lidar's own last increment repeated (per scan period), or within the
    /// jump gate of the wheels' translation `step_guess`. The scan then has two confirmations
    /// (the search's optimum and one prediction) against the rest of the wheels' increment.
    /// A corridor's repeated doors give search optima a metre off that WLSM confirms (seen on
    /// ACES): they are off along the corridor, in translation, and both predictions refuse
    /// them. The wheels' translation counts on its own because encoders measure the distance
    /// driven well, while their heading increment is what they get wrong in a turn: on ACES,
    /// whose odometry is interpolated at the scan stamps, a robot wiggling at 40–100°/s gets
    /// per-scan wheel headings off by up to 10° that the lidar's last increment does not predict
    /// either (it turned the other way), and refusing the search's match there left 8–12°
    /// heading errors that kept the large loops open (`docs/tuning-frontend.md`).
    pub(super) fn against_wheels(
        &self,
        verdict: Recovery,
        wheel: &Wheel,
        step_guess: &Pose2,
    ) -> Recovery {
        let Recovery::Agree(r) = verdict else {
            return verdict;
        };
        if !wheel.present {
            return Recovery::Agree(r);
        }
        let step = self.rel.between(&r.displacement);
        let near_wheels =
            (step.translation() - step_guess.translation()).norm() <= self.config.max_jump_m;
        let near_lidar = self.last_step.is_some_and(|last| {
            let periods = if self.pending.is_some() { 2.0 } else { 1.0 };
            let predicted = interpolate(&last, periods);
            (step.translation() - predicted.translation()).norm() <= self.config.max_jump_m
                && wrap_angle(step.phi - predicted.phi).abs() <= MAX_JUMP_RAD
        });
        if near_wheels || near_lidar {
            Recovery::Agree(r)
        } else {
            Recovery::Reject
        }
    }

    /// With wheel odometry whose guess `step_guess` leaves the jump gates of the lidar's own
    /// prediction (the last matched increment repeated per scan period), the match from that
    /// prediction, when it fits, is well constrained and stays within the gates of it: a
    /// second, wheel-free seed of the matcher. A wheel fault (a heading step, reversed or stuck
    /// encoders) then cannot put the matcher into a wrong basin and make the wheels win.
    pub(super) fn lidar_seeded(
        &mut self,
        scan: &Scan,
        wheel: &Wheel,
        step_guess: &Pose2,
        twist: &Vector3<f64>,
    ) -> Option<Match> {
        if !wheel.present || !self.velocity_fresh {
            return None;
        }
        let last = self.last_step?;
        let periods = if self.pending.is_some() { 2.0 } else { 1.0 };
        let predicted = interpolate(&last, periods);
        let near = |a: &Pose2, b: &Pose2| {
            (a.translation() - b.translation()).norm() <= self.config.max_jump_m
                && wrap_angle(a.phi - b.phi).abs() <= MAX_JUMP_RAD
        };
        if near(&predicted, step_guess) {
            // The same seed as the wheels', up to the gates.
            return None;
        }
        let guess = self.rel.compose(&predicted);
        let r = self
            .matcher
            .match_to_reference_moving(scan, &guess, twist)
            .ok()?;
        let step = self.rel.between(&r.displacement);
        (self.fits(&r) && !r.degenerate && near(&step, &predicted)).then_some(r)
    }

    /// Whether match `r` (from the lidar's prediction) is to be preferred to `m` (from the
    /// wheels' guess): both ended in the same minimum, or `r` pairs more of the scan's points
    /// with a mean χ² no worse.
    pub(super) fn beats(&self, r: &Match, m: &Match) -> bool {
        let same = (r.displacement.translation() - m.displacement.translation()).norm()
            <= RECOVERY_SAME_MINIMUM_M
            && wrap_angle(r.displacement.phi - m.displacement.phi).abs()
                <= RECOVERY_SAME_MINIMUM_RAD;
        same || (m.degenerate || (r.pairs > m.pairs && r.mean_chi2 <= m.mean_chi2))
    }
}
