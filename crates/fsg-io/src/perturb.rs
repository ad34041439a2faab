//! Deterministic perturbations of a log for stability checks (`fsg-cli replay --drop-every`,
//! `--stamp-jitter-ms`).
//!
//! * [`DropEvery`]: every N-th scan of a stream (the N-th, 2N-th, …, counted from 1 over the
//!   scans read) is left out, as a logger losing messages would.
//! * [`StampJitter`]: a seeded offset, uniform in `±J`, for the stamp of scan `k`. The estimator
//!   is fed the jittered stamps; the outputs keep the logged ones. The relations of Kümmerle et
//!   al. are matched to the scan stamps within 1 ms (`RelationsConfig::tolerance_s`), so a
//!   trajectory written with jittered stamps would lose (or swap) relations at ±1 ms jitter and
//!   measure the matching, not the estimator; with the logged stamps every relation finds the
//!   same scan as without jitter. Odometry stays synchronised to the logged stamps (the clock
//!   of the laser is what jitters).

/// Scans of a stream of results without every N-th scan (errors pass and are not counted).
pub struct DropEvery<I> {
    inner: I,
    every: u64,
    seen: u64,
    dropped: u64,
}

impl<I> DropEvery<I> {
    /// Drops every `every`-th item; `every` = 0 or 1 is refused by [`DropEvery::checked`], and
    /// here means "drop none".
    pub fn new(inner: I, every: u64) -> Self {
        DropEvery {
            inner,
            every,
            seen: 0,
            dropped: 0,
        }
    }

    /// [`DropEvery::new`], refusing `every < 2` (which would drop none or all).
    pub fn checked(inner: I, every: u64) -> Result<Self, String> {
        if every < 2 {
            return Err(format!("drop every {every}-th scan: must be at least 2"));
        }
        Ok(DropEvery::new(inner, every))
    }

    /// Items dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The stream thinned.
    pub fn get_ref(&self) -> &I {
        &self.inner
    }
}

impl<T, E, I: Iterator<Item = Result<T, E>>> Iterator for DropEvery<I> {
    type Item = Result<T, E>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let item = self.inner.next()?;
            if item.is_ok() {
                self.seen += 1;
                if self.every >= 2 && self.seen % self.every == 0 {
                    self.dropped += 1;
                    continue;
                }
            }
            return Some(item);
        }
    }
}

/// A seeded, uniform stamp offset in `±max_s` for each scan index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StampJitter {
    /// Largest offset (s).
    pub max_s: f64,
    /// Seed: the same seed gives the same offsets.
    pub seed: u64,
}

/// Seed of the stamp jitter when none is given: any fixed value does; this one is `fsgslam`
/// in ASCII.
pub const DEFAULT_JITTER_SEED: u64 = 0x66_73_67_73_6c_61_6d;

impl StampJitter {
    /// Jitter of at most `max_ms` milliseconds.
    pub fn from_ms(max_ms: f64, seed: u64) -> Result<Self, String> {
        if !(max_ms.is_finite() && max_ms >= 0.0) {
            return Err(format!("stamp jitter {max_ms} ms: must be finite and ≥ 0"));
        }
        Ok(StampJitter {
            max_s: max_ms * 1e-3,
            seed,
        })
    }

    /// The offset (s) of scan `k` (0-based, in the order the estimator gets the scans).
    pub fn offset_s(&self, k: u64) -> f64 {
        // SplitMix64 of seed and index: a fixed, well-mixed function of both.
        let mut z = self.seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        let u = (z >> 11) as f64 / (1u64 << 53) as f64;
        self.max_s * (2.0 * u - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_every_nth_scan_and_passes_errors() {
        let items: Vec<Result<u32, &str>> = vec![Ok(1), Ok(2), Err("bad"), Ok(3), Ok(4), Ok(5)];
        let mut d = DropEvery::checked(items.into_iter(), 2).unwrap();
        let out: Vec<_> = d.by_ref().collect();
        assert_eq!(out, vec![Ok(1), Err("bad"), Ok(3), Ok(5)]);
        assert_eq!(d.dropped(), 2);
        assert!(DropEvery::checked(std::iter::empty::<Result<u8, ()>>(), 1).is_err());
    }

    #[test]
    fn jitter_is_seeded_bounded_and_spread() {
        let j = StampJitter::from_ms(1.0, 7).unwrap();
        let o: Vec<f64> = (0..10_000).map(|k| j.offset_s(k)).collect();
        assert!(o.iter().all(|x| x.abs() <= 1e-3));
        assert_eq!(o[123], j.offset_s(123));
        let mean = o.iter().sum::<f64>() / o.len() as f64;
        let rms = (o.iter().map(|x| x * x).sum::<f64>() / o.len() as f64).sqrt();
        // Uniform in ±1 ms: mean 0, RMS 1/√3 ms.
        assert!(mean.abs() < 2e-5, "{mean}");
        assert!((rms - 1e-3 / 3f64.sqrt()).abs() < 2e-5, "{rms}");
        let other = StampJitter::from_ms(1.0, 8).unwrap();
        assert_ne!(other.offset_s(123), o[123]);
        assert!(StampJitter::from_ms(-1.0, 0).is_err());
    }
}
