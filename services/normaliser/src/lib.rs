//! transhumus-normaliser: turns each AGV's raw Granier values into `gm`, three numbers in [0, 1].
//!
//! Each probe keeps a running minimum `gmi` and maximum `gma`; `gm = (granier − gmi) / (gma − gmi)`.
//! Differences from the original (code source 2-14):
//! - the first reading initialises min = max = value (the original started at gmi = −10, gma = 0, so
//!   with positive probes the minimum stayed at −10 for ever);
//! - while `gma − gmi` is below `min_range` (default 0.1) the probe's `gm` is the neutral
//!   [`FALLBACK`] 0.5, not 0: by eq. D-2 the tree's speed is v = s1 and its rotation ω = 2·s2 − 1,
//!   so 0.5 gives half speed and no rotation, whereas 0 would spin the tree at full angular speed;
//! - after a restart it resumes from the `gmi`/`gma` it reads back on the bus, when they describe a
//!   real range (`gma > gmi` for every probe).
//!
//! A `granier` of exactly `[0, 0, 0]` is the bus default of an AGV no probe has reported for (or of a
//! restarted trajectory): it is never taken as a reading.
//!
//! # Layout
//! - [`Normaliser`]: the pure per-AGV computation.
//! - [`Tracker`]: the pure per-mesh core (published states and `now` in, values to push out).
//! - [`cli`]: the flags of the `normaliser` binary.
//! - [`service`]: the loop on the bus (subscribe, observe, push), called by the binary.

pub mod cli;
pub mod service;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_proto::wire::N_PROBES;
use transhumus_proto::{HostId, Patch, Snapshot};

/// `gm` of a probe whose observed range is still too small to divide by (see the crate doc).
pub const FALLBACK: f64 = 0.5;
/// Smallest `gma − gmi` that is divided by (the original's 0.1).
pub const DEFAULT_MIN_RANGE: f64 = 0.1;
/// How often the values are pushed again without a new reading (so a restarted trajectory gets them).
pub const DEFAULT_PERIOD: Duration = Duration::from_secs(1);
/// The bus default of `granier`: no probe reported (yet).
pub const NO_READING: [f64; N_PROBES] = [0.0; N_PROBES];

/// What the normaliser pushes for one AGV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalised {
    /// Running minimum per probe.
    pub gmi: [f64; N_PROBES],
    /// Running maximum per probe.
    pub gma: [f64; N_PROBES],
    /// Normalised values in [0, 1] ([`FALLBACK`] for a probe without a usable range).
    pub gm: [f64; N_PROBES],
}

impl Normalised {
    /// The patch `{gmi, gma, gm}`.
    pub fn patch(&self) -> Patch {
        Patch::new().gmi(self.gmi).gma(self.gma).gm(self.gm)
    }
}

/// Running min/max normalisation of one AGV's probes.
#[derive(Debug, Clone, PartialEq)]
pub struct Normaliser {
    min_range: f64,
    range: Option<([f64; N_PROBES], [f64; N_PROBES])>,
    last: Option<[f64; N_PROBES]>,
}

impl Normaliser {
    /// A normaliser that has seen nothing; `min_range` is the smallest range divided by.
    pub fn new(min_range: f64) -> Normaliser {
        Normaliser {
            min_range,
            range: None,
            last: None,
        }
    }

    /// Continues from a range read back on the bus, if it is a real observed one (`gma > gmi` for
    /// every probe, all finite) and nothing was observed yet. Returns whether it was taken.
    pub fn resume(&mut self, gmi: [f64; N_PROBES], gma: [f64; N_PROBES]) -> bool {
        let real = gmi
            .iter()
            .zip(&gma)
            .all(|(lo, hi)| lo.is_finite() && hi.is_finite() && hi > lo);
        if self.range.is_some() || !real {
            return false;
        }
        self.range = Some((gmi, gma));
        true
    }

    /// Takes in a new reading and returns the updated values.
    pub fn update(&mut self, reading: [f64; N_PROBES]) -> Normalised {
        let (mut gmi, mut gma) = self.range.unwrap_or((reading, reading));
        for i in 0..N_PROBES {
            gmi[i] = gmi[i].min(reading[i]);
            gma[i] = gma[i].max(reading[i]);
        }
        self.range = Some((gmi, gma));
        self.last = Some(reading);
        self.normalised(reading, gmi, gma)
    }

    /// The values for the last reading; `None` before the first one.
    pub fn current(&self) -> Option<Normalised> {
        let (gmi, gma) = self.range?;
        Some(self.normalised(self.last?, gmi, gma))
    }

    fn normalised(
        &self,
        reading: [f64; N_PROBES],
        gmi: [f64; N_PROBES],
        gma: [f64; N_PROBES],
    ) -> Normalised {
        let mut gm = [FALLBACK; N_PROBES];
        for i in 0..N_PROBES {
            let width = gma[i] - gmi[i];
            if width >= self.min_range && width.is_finite() {
                // Clamped: the bus refuses gm outside [0, 1], and rounding may leave 1 + ε.
                gm[i] = ((reading[i] - gmi[i]) / width).clamp(0.0, 1.0);
            }
        }
        Normalised { gmi, gma, gm }
    }
}

/// One AGV as the tracker follows it.
#[derive(Debug, Clone)]
struct Followed {
    normaliser: Normaliser,
    /// Whether a state of this AGV was read (resume is tried on the first one only).
    seen: bool,
    /// The last `granier` taken as a reading.
    last_granier: Option<[f64; N_PROBES]>,
}

/// The pure core of the service: every AGV of the site, and when to push again.
#[derive(Debug, Clone)]
pub struct Tracker {
    period: Duration,
    last_periodic: Option<Instant>,
    hosts: BTreeMap<HostId, Followed>,
}

impl Tracker {
    /// Follows `hosts`, normalising with `min_range` and repeating the values every `period`.
    pub fn new(hosts: &[HostId], min_range: f64, period: Duration) -> Tracker {
        let followed = Followed {
            normaliser: Normaliser::new(min_range),
            seen: false,
            last_granier: None,
        };
        Tracker {
            period,
            last_periodic: None,
            hosts: hosts.iter().map(|&h| (h, followed.clone())).collect(),
        }
    }

    /// Takes in a published state; returns the values to push for the hosts with a new reading.
    pub fn observe(&mut self, snapshot: &Snapshot) -> Vec<(HostId, Normalised)> {
        let mut out = Vec::new();
        for (&host, followed) in &mut self.hosts {
            let Some(state) = snapshot.agvs.get(&host) else {
                continue;
            };
            if !followed.seen {
                followed.seen = true;
                if followed.normaliser.resume(state.gmi, state.gma) {
                    tracing::info!(host, gmi = ?state.gmi, gma = ?state.gma, "resumed from the bus");
                }
            }
            let granier = state.granier;
            if granier == NO_READING || followed.last_granier == Some(granier) {
                continue;
            }
            followed.last_granier = Some(granier);
            out.push((host, followed.normaliser.update(granier)));
        }
        out
    }

    /// The values to push again at `now`: every host with a reading, once per period.
    pub fn periodic(&mut self, now: Instant) -> Vec<(HostId, Normalised)> {
        if self
            .last_periodic
            .is_some_and(|t| now.saturating_duration_since(t) < self.period)
        {
            return Vec::new();
        }
        self.last_periodic = Some(now);
        self.hosts
            .iter()
            .filter_map(|(&host, f)| f.normaliser.current().map(|n| (host, n)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::AgvState;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn first_reading_sets_min_and_max_and_falls_back() {
        let mut n = Normaliser::new(DEFAULT_MIN_RANGE);
        assert_eq!(n.current(), None);
        let out = n.update([6.9, 5.6, 5.3]);
        assert_eq!(out.gmi, [6.9, 5.6, 5.3]);
        assert_eq!(out.gma, [6.9, 5.6, 5.3]);
        assert_eq!(out.gm, [FALLBACK; 3]);
    }

    #[test]
    fn normalises_within_the_observed_range() {
        let mut n = Normaliser::new(DEFAULT_MIN_RANGE);
        n.update([4.0, 5.0, 6.0]);
        n.update([6.0, 5.05, 5.0]);
        let out = n.update([5.0, 5.0, 5.5]);
        assert_eq!(out.gmi, [4.0, 5.0, 5.0]);
        assert_eq!(out.gma, [6.0, 5.05, 6.0]);
        // Probe 2 has only seen 0.05 of range: fallback, not a division by a tiny number.
        assert!(close(out.gm, [0.5, FALLBACK, 0.5]));
        assert!(close(n.update([4.0, 5.2, 6.0]).gm, [0.0, 1.0, 1.0]));
    }

    #[test]
    fn fallback_is_neutral_not_zero() {
        // With gm = 0.5, eq. D-2 gives ω = 2·0.5 − 1 = 0: the tree does not spin.
        let mut n = Normaliser::new(1.0);
        let out = n.update([3.0, 3.0, 3.0]);
        assert_eq!(2.0 * out.gm[1] - 1.0, 0.0);
        assert_eq!(n.update([3.5, 3.5, 3.5]).gm, [FALLBACK; 3]);
        assert!(close(n.update([4.0, 4.0, 4.0]).gm, [1.0; 3]));
    }

    #[test]
    fn resumes_only_from_a_real_range() {
        let mut n = Normaliser::new(DEFAULT_MIN_RANGE);
        assert!(!n.resume([0.0; 3], [0.0; 3]), "the bus default is no range");
        assert!(
            !n.resume([1.0, 2.0, 3.0], [2.0, 2.0, 4.0]),
            "probe 2 is empty"
        );
        assert!(n.resume([3.0, 3.0, 3.0], [7.0, 7.0, 7.0]));
        let out = n.update([5.0, 3.0, 8.0]);
        assert_eq!(out.gmi, [3.0, 3.0, 3.0]);
        assert_eq!(out.gma, [7.0, 7.0, 8.0]);
        assert!(close(out.gm, [0.5, 0.0, 1.0]));
        assert!(
            !n.resume([0.0; 3], [100.0; 3]),
            "resume only before any observation"
        );
    }

    fn snapshot(host: HostId, granier: [f64; 3], gmi: [f64; 3], gma: [f64; 3]) -> Snapshot {
        let mut state = AgvState::new(host);
        state.granier = granier;
        state.gmi = gmi;
        state.gma = gma;
        let mut s = Snapshot::default();
        s.agvs.insert(host, state);
        s
    }

    #[test]
    fn tracker_pushes_on_new_readings_only() {
        let mut t = Tracker::new(&[2, 3], DEFAULT_MIN_RANGE, DEFAULT_PERIOD);
        assert!(t
            .observe(&snapshot(3, NO_READING, [0.0; 3], [0.0; 3]))
            .is_empty());
        let out = t.observe(&snapshot(3, [5.0; 3], [0.0; 3], [0.0; 3]));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].0, 3);
        assert!(
            t.observe(&snapshot(3, [5.0; 3], [5.0; 3], [5.0; 3]))
                .is_empty(),
            "same reading"
        );
        assert_eq!(
            t.observe(&snapshot(3, [6.0; 3], [5.0; 3], [5.0; 3]))[0]
                .1
                .gm,
            [1.0; 3]
        );
        // A restarted trajectory publishes the defaults: not a reading, the range is kept.
        assert!(t
            .observe(&snapshot(3, NO_READING, [0.0; 3], [0.0; 3]))
            .is_empty());
        let out = t.observe(&snapshot(3, [5.5; 3], [0.0; 3], [0.0; 3]));
        assert_eq!(out[0].1.gmi, [5.0; 3]);
        assert!(close(out[0].1.gm, [0.5; 3]));
        assert!(
            t.observe(&snapshot(9, [5.5; 3], [0.0; 3], [0.0; 3]))
                .is_empty(),
            "not followed"
        );
    }

    #[test]
    fn tracker_resumes_from_the_bus_after_a_restart() {
        let mut t = Tracker::new(&[3], DEFAULT_MIN_RANGE, DEFAULT_PERIOD);
        let out = t.observe(&snapshot(3, [5.0; 3], [3.0, 4.0, 5.0], [7.0, 6.0, 5.5]));
        assert_eq!(out[0].1.gmi, [3.0, 4.0, 5.0]);
        assert_eq!(out[0].1.gma, [7.0, 6.0, 5.5]);
        assert!(close(out[0].1.gm, [0.5, 0.5, 0.0]));
    }

    #[test]
    fn tracker_repeats_every_period() {
        let t0 = Instant::now();
        let mut t = Tracker::new(&[2, 3], DEFAULT_MIN_RANGE, DEFAULT_PERIOD);
        assert!(t.periodic(t0).is_empty(), "nothing read yet");
        t.observe(&snapshot(2, [5.0; 3], [0.0; 3], [0.0; 3]));
        assert!(t.periodic(t0 + Duration::from_millis(500)).is_empty());
        let again = t.periodic(t0 + Duration::from_millis(1_000));
        assert_eq!(again.len(), 1);
        assert_eq!(again[0].0, 2);
        assert!(t.periodic(t0 + Duration::from_millis(1_100)).is_empty());
    }

    proptest::proptest! {
        #[test]
        fn gm_always_in_the_unit_interval(readings in proptest::collection::vec(proptest::array::uniform3(-1e6f64..1e6), 1..50),
                                          min_range in 0.0f64..10.0) {
            let mut n = Normaliser::new(min_range);
            for r in readings {
                let out = n.update(r);
                for (i, value) in r.iter().enumerate() {
                    proptest::prop_assert!((0.0..=1.0).contains(&out.gm[i]));
                    proptest::prop_assert!(out.gmi[i] <= *value && *value <= out.gma[i]);
                }
                // The bus accepts what we push.
                proptest::prop_assert!(AgvState::new(3).apply(&out.patch().0).is_ok());
            }
        }
    }
}
