//! The emulator's scans from the simulator: a preset scenario's frames, looping forever.
//!
//! When the host changes the format (variant, units, measuring mode), the simulator is rebuilt
//! with the scenario's sensor set to that format, so the words are what a real LMS in that
//! format would send (bearings of the new variant, distance bits of the new range mode). A
//! format the sensor model does not describe (16 bits, energy) keeps the previous format's
//! words masked to the requested distance bits (documented fallback, never reached by
//! `fsg-cli run`, which asks for mm and the mode in force).

use crate::lmsformat::{core_variant, range_mode};
use fsg_sim::{Frame, Scenario, Simulator};
use lms200::emulator::{ScanFormat, ScanSource};

/// A looping simulator as an emulator scan source.
pub struct SimSource {
    scenario: Scenario,
    seed: u64,
    sim: Simulator,
    frame: Frame,
    /// Distance mask of the requested format, applied to every word.
    mask: u16,
    /// Completed loops of the scenario (each loop reseeds with `seed + loops`).
    loops: u64,
}

impl SimSource {
    /// A source for a scenario (its own sensor format until the host changes it).
    pub fn new(scenario: Scenario, seed: u64) -> anyhow::Result<Self> {
        let sim = Simulator::try_new(scenario.clone(), seed)?;
        let frame = Frame::with_capacity(scenario.sensor.variant.beam_count());
        let mask = scenario.sensor.range_mode.distance_mask();
        Ok(SimSource {
            scenario,
            seed,
            sim,
            frame,
            mask,
            loops: 0,
        })
    }

    fn rebuild(&mut self) {
        if let Ok(sim) = Simulator::try_new(self.scenario.clone(), self.seed + self.loops) {
            self.sim = sim;
        }
    }
}

impl ScanSource for SimSource {
    fn next_scan(&mut self, words: &mut [u16]) {
        if !self.sim.next_frame(&mut self.frame) {
            self.loops += 1;
            self.rebuild();
            if !self.sim.next_frame(&mut self.frame) {
                words.fill(self.mask); // an empty scenario: no echo everywhere
                return;
            }
        }
        // Partial scans (180/0.25) ask for fewer words than the frame has: first words.
        for (w, f) in words.iter_mut().zip(self.frame.words.iter()) {
            *w = *f & self.mask;
        }
        if words.len() > self.frame.words.len() {
            words[self.frame.words.len()..].fill(self.mask);
        }
    }

    fn format_changed(&mut self, format: ScanFormat) {
        self.mask = format.mode.distance_mask();
        let mut sensor = self.scenario.sensor;
        sensor.variant = core_variant(format.variant);
        if let Some(m) = range_mode(format.units, format.mode) {
            sensor.range_mode = m;
        }
        if sensor != self.scenario.sensor {
            self.scenario.sensor = sensor;
            self.frame = Frame::with_capacity(sensor.variant.beam_count());
            self.rebuild();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lms200::{MeasuringMode, Units};

    #[test]
    fn words_follow_the_simulator_and_its_format_changes() {
        let sc = Scenario::preset("corridor-people").unwrap();
        let mut src = SimSource::new(sc.clone(), 5).unwrap();
        let mut w = vec![0u16; 361];
        src.next_scan(&mut w);
        let mut sim = Simulator::try_new(sc.clone(), 5).unwrap();
        let mut f = Frame::with_capacity(361);
        assert!(sim.next_frame(&mut f));
        assert_eq!(w, f.words);

        // 100°/1° in cm: the simulator is rebuilt with that sensor.
        let variant: lms200::Variant = "100/1".parse().unwrap();
        src.format_changed(ScanFormat {
            units: Units::Centimetres,
            mode: MeasuringMode::Bits13FieldsAbDazzle,
            variant,
        });
        let mut w = vec![0u16; 101];
        src.next_scan(&mut w);
        let mut sc2 = sc;
        sc2.sensor.variant = core_variant(variant);
        sc2.sensor.range_mode = fsg_core::sensor::RangeMode::Cm80;
        let mut sim = Simulator::try_new(sc2, 5).unwrap();
        let mut f = Frame::with_capacity(101);
        assert!(sim.next_frame(&mut f));
        assert_eq!(f.words.len(), 101);
        assert_eq!(w, f.words);
        // Centimetres: the corridor's walls are 1…8 m away, i.e. 100…800 units for most beams.
        let valid = w.iter().filter(|&&x| x < 0x1FF7).count();
        assert!(valid > 50, "{valid} valid beams");
    }
}
