//! What the Ubisense module would send for a set of true poses: pure, seeded, time passed in.
//!
//! Every tag of every tree is placed from the tree's pose and its layout (the same [`UwbConfig`] the
//! driver reads), then spoiled on request: Gaussian noise, outliers (one tag thrown metres away),
//! dropped records, a scheduled outage (nothing at all), a scheduled glitch (every tag of the trees
//! shifted by a fixed offset, the "geolocation lost" of thesis figure D-13), and garbage bytes.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use transhumus_proto::geometry::Pose;
use transhumus_proto::HostId;
use transhumus_ubisense_protocol::record::{encode_record, encode_utf16le};
use transhumus_ubisense_protocol::UwbConfig;

/// A window of time, seconds on the emulator's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Start, seconds.
    pub start: f64,
    /// Length, seconds.
    pub length: f64,
}

impl Window {
    /// Whether `t` lies in the window.
    pub fn contains(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.length
    }
}

/// How the records are spoiled.
#[derive(Debug, Clone, PartialEq)]
pub struct Faults {
    /// 1-σ Gaussian noise on each tag coordinate, metres.
    pub noise: f64,
    /// Probability that one tag record is an outlier.
    pub outlier_rate: f64,
    /// Distance an outlier is thrown, metres.
    pub outlier_size: f64,
    /// Probability that one tag record is not sent.
    pub dropout_rate: f64,
    /// Probability that a burst of garbage is sent with a round of records.
    pub garbage_rate: f64,
    /// Nothing is sent during this window.
    pub outage: Option<Window>,
    /// Every tag is shifted by `glitch_offset` during this window.
    pub glitch: Option<Window>,
    /// Shift of the glitch, metres (site frame).
    pub glitch_offset: (f64, f64),
}

impl Default for Faults {
    fn default() -> Self {
        Faults {
            noise: 0.0,
            outlier_rate: 0.0,
            outlier_size: 3.0,
            dropout_rate: 0.0,
            garbage_rate: 0.0,
            outage: None,
            glitch: None,
            glitch_offset: (5.0, 0.0),
        }
    }
}

/// Counters of what was sent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SceneStats {
    /// Records sent.
    pub records: u64,
    /// Of which outliers.
    pub outliers: u64,
    /// Of which shifted by the glitch.
    pub glitched: u64,
    /// Records dropped.
    pub dropped: u64,
    /// Garbage bursts sent.
    pub garbage: u64,
}

/// The emulated module.
#[derive(Debug, Clone)]
pub struct Scene {
    config: UwbConfig,
    faults: Faults,
    rng: ChaCha8Rng,
    stats: SceneStats,
}

impl Scene {
    /// A scene for the tags of `config`, spoiled by `faults`, its randomness seeded by `seed`.
    pub fn new(config: UwbConfig, faults: Faults, seed: u64) -> Scene {
        Scene {
            config,
            faults,
            rng: ChaCha8Rng::seed_from_u64(seed),
            stats: SceneStats::default(),
        }
    }

    /// What was sent so far.
    pub fn stats(&self) -> SceneStats {
        self.stats
    }

    /// The bytes of one round of records (every tag of every tree in `poses`) at time `t`, stamped
    /// with `day` and `hour`.
    pub fn round(
        &mut self,
        poses: &BTreeMap<HostId, Pose>,
        t: f64,
        day: &str,
        hour: &str,
    ) -> Vec<u8> {
        let mut out = Vec::new();
        if self.faults.outage.is_some_and(|w| w.contains(t)) {
            return out;
        }
        let glitch = self.faults.glitch.is_some_and(|w| w.contains(t));
        for (host, pose) in poses {
            let Some(agv) = self.config.agv(*host) else {
                continue;
            };
            let (s, c) = pose.heading.sin_cos();
            for tag in &agv.tags {
                if self.rng.gen_bool(self.faults.dropout_rate.clamp(0.0, 1.0)) {
                    self.stats.dropped += 1;
                    continue;
                }
                let [px, py] = tag.position;
                let mut x = pose.x + c * px - s * py + gauss(&mut self.rng) * self.faults.noise;
                let mut y = pose.y + s * px + c * py + gauss(&mut self.rng) * self.faults.noise;
                if glitch {
                    x += self.faults.glitch_offset.0;
                    y += self.faults.glitch_offset.1;
                    self.stats.glitched += 1;
                }
                if self.rng.gen_bool(self.faults.outlier_rate.clamp(0.0, 1.0)) {
                    let angle = self.rng.gen_range(0.0..std::f64::consts::TAU);
                    x += self.faults.outlier_size * angle.cos();
                    y += self.faults.outlier_size * angle.sin();
                    self.stats.outliers += 1;
                }
                let a = pose.heading + agv.angle_correction;
                out.extend(encode_record(&tag.name, x, y, a, day, hour));
                self.stats.records += 1;
            }
        }
        if self.rng.gen_bool(self.faults.garbage_rate.clamp(0.0, 1.0)) {
            out.extend(self.garbage());
            self.stats.garbage += 1;
        }
        out
    }

    /// One burst of what a bad link or a confused module sends: a record ending in `e`, an incomplete
    /// record, a tag of nobody, and raw bytes of odd length ending with a separator.
    fn garbage(&mut self) -> Vec<u8> {
        let mut out = encode_utf16le("tag1-1 1,0 2,0 0,0 day hourC");
        out.extend(encode_utf16le("tag2-1 1,0 2,0eC"));
        out.extend(encode_utf16le("nobody-9 1,0 2,0 0,0 d hC"));
        let n = self.rng.gen_range(1..16) * 2 + 1;
        out.extend((0..n).map(|_| self.rng.gen::<u8>()));
        // Re-align on a code unit and close whatever the raw bytes started.
        out.push(0);
        out.extend(encode_utf16le("C"));
        out
    }
}

/// A standard normal draw (Box-Muller: two uniforms in (0, 1] give one).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The scripted path of `--source script`: a circle of `radius` metres around `start`, run at
/// `speed` m/s, the tree turning with its direction of motion.
pub fn scripted_pose(start: Pose, radius: f64, speed: f64, t: f64) -> Pose {
    if radius <= 0.0 {
        return start;
    }
    let phi = speed * t / radius;
    Pose {
        x: start.x + radius * phi.sin(),
        y: start.y + radius * (1.0 - phi.cos()),
        heading: transhumus_proto::geometry::wrap_pi(start.heading + phi),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_ubisense_protocol::RecordParser;

    fn scene(faults: Faults) -> Scene {
        Scene::new(UwbConfig::default_for(&[2, 3]).expect("valid"), faults, 7)
    }

    fn poses() -> BTreeMap<HostId, Pose> {
        BTreeMap::from([
            (
                2,
                Pose {
                    x: 1.0,
                    y: 2.0,
                    heading: 0.5,
                },
            ),
            (
                3,
                Pose {
                    x: -4.0,
                    y: 0.0,
                    heading: 0.0,
                },
            ),
        ])
    }

    #[test]
    fn a_clean_round_parses_back_to_the_tags() {
        let mut s = scene(Faults::default());
        let bytes = s.round(&poses(), 0.0, "12/05/2015", "10:00:00");
        let records = RecordParser::new().push(&bytes);
        assert_eq!(records.len(), 6);
        assert_eq!(records.iter().filter(|r| r.host == 2).count(), 3);
        let r = &records[0];
        assert!((r.x - (1.0 + 0.9 * 0.5f64.cos())).abs() < 1e-3);
    }

    #[test]
    fn faults_happen_when_asked() {
        let faults = Faults {
            outage: Some(Window {
                start: 1.0,
                length: 1.0,
            }),
            glitch: Some(Window {
                start: 3.0,
                length: 2.0,
            }),
            garbage_rate: 1.0,
            ..Faults::default()
        };
        let mut s = scene(faults);
        assert!(s.round(&poses(), 1.5, "d", "h").is_empty());
        let bytes = s.round(&poses(), 3.5, "d", "h");
        let mut parser = RecordParser::new();
        let records = parser.push(&bytes);
        assert!((records[0].x - (1.0 + 0.9 * 0.5f64.cos() + 5.0)).abs() < 1e-3);
        assert_eq!(s.stats().glitched, 6);
        // The garbage is skipped by the driver's parser, the valid "nobody" record is a foreign host.
        assert!(parser.stats().skipped >= 2, "{:?}", parser.stats());
    }

    #[test]
    fn the_script_is_a_circle() {
        let start = Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        };
        let half = scripted_pose(start, 2.0, 0.1, std::f64::consts::PI * 2.0 / 0.1);
        assert!(half.x.abs() < 1e-9 && (half.y - 4.0).abs() < 1e-9);
    }
}
