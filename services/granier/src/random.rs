//! The simulated probe of code source 2-13: a bounded random walk.
//!
//! Each step moves every probe by a uniform amount in [-0.05, 0.05) and clamps it to the range; the walk
//! starts in the middle of the range. The original rounded the result to an integer (`round()` without
//! digits), which froze the walk; here it is rounded to 5 decimals, as the serial reader rounds.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use transhumus_proto::wire::N_PROBES;

use transhumus_granier_protocol::logger::ProbeRange;

/// Largest change of one probe per step (half-width of the uniform step, as the original's `/ 10`).
pub const STEP: f64 = 0.05;

/// A seeded, bounded random walk over the three probes.
#[derive(Debug, Clone)]
pub struct RandomWalk {
    range: ProbeRange,
    values: [f64; N_PROBES],
    rng: ChaCha8Rng,
}

impl RandomWalk {
    /// A walk starting at the centre of `range`; the same seed gives the same walk.
    pub fn new(range: ProbeRange, seed: u64) -> RandomWalk {
        RandomWalk {
            range,
            values: [range.centre(); N_PROBES],
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The current values (before the first step: the centre of the range).
    pub fn values(&self) -> [f64; N_PROBES] {
        self.values
    }

    /// Moves every probe one step and returns the new values, always within the range.
    pub fn step(&mut self) -> [f64; N_PROBES] {
        for value in &mut self.values {
            let moved = *value + self.rng.gen_range(-STEP..STEP);
            let rounded = (moved.clamp(self.range.min(), self.range.max()) * 1e5).round() / 1e5;
            // Rounding can step just past a bound that is not a multiple of 1e-5.
            *value = rounded.clamp(self.range.min(), self.range.max());
        }
        self.values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_walk() {
        let range = ProbeRange::new(0.0, 5.0).expect("valid");
        let mut a = RandomWalk::new(range, 7);
        let mut b = RandomWalk::new(range, 7);
        assert_eq!(a.values(), [2.5; 3]);
        for _ in 0..10 {
            assert_eq!(a.step(), b.step());
        }
        let mut c = RandomWalk::new(range, 8);
        assert_ne!(RandomWalk::new(range, 7).step(), c.step());
    }

    #[test]
    fn steps_are_small() {
        let range = ProbeRange::new(0.0, 5.0).expect("valid");
        let mut walk = RandomWalk::new(range, 1);
        let mut previous = walk.values();
        for _ in 0..1_000 {
            let next = walk.step();
            for (p, n) in previous.iter().zip(next) {
                assert!((n - p).abs() <= STEP + 1e-5);
            }
            previous = next;
        }
    }

    proptest::proptest! {
        #[test]
        fn stays_within_the_range(seed in proptest::num::u64::ANY, lo in -10.0f64..10.0, width in 0.001f64..0.2) {
            let range = ProbeRange::new(lo, lo + width).expect("valid");
            let mut walk = RandomWalk::new(range, seed);
            for _ in 0..200 {
                for v in walk.step() {
                    proptest::prop_assert!(range.contains(v), "{v} outside");
                }
            }
        }
    }
}
