//! The uwb configuration: which tags each tree carries, where on the platform, and the filter's
//! tuning. A TOML file (every table `deny_unknown_fields`), or the defaults for the shipped sites.
//!
//! ```toml
//! [filter]                 # optional; every field optional (defaults below)
//! tag_sigma = 0.05         # metres, 1-σ noise of one tag position
//! lost_after = 5.0         # seconds without an accepted fix before "localisation lost"
//! bounds_margin = 2.0      # metres past the site's zones beyond which records and fixes are refused
//!
//! [[agv]]
//! host = 2
//! angle_correction = 0.0   # radians, subtracted from the `a` of every record of this AGV
//! lone_tags = false        # true: any other tag of this tree is a lone tag at the centre
//! tags = [
//!   { name = "tag1-1", position = [0.9, 0.0] },     # metres, platform frame
//!   { name = "tag2-1", position = [-0.45, 0.78] },
//!   { name = "tag3-1", position = [-0.45, -0.78] },
//! ]
//! ```
//!
//! A tag's name must end with the digit `host - 1`: that is how the feed says which tree it is on.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};
use transhumus_proto::HostId;

/// χ² with 3 degrees of freedom at 99.9 %: a correct fix is refused once in a thousand (the
/// default Mahalanobis gate of the filter).
pub const GATE_999: f64 = 16.27;

/// Radius of the circle the default tags sit on, metres (inside the 1.5 m tub).
pub const DEFAULT_TAG_RADIUS: f64 = 0.9;

/// Tags per tree in the default layout.
pub const DEFAULT_TAGS: usize = 3;

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UwbConfig {
    /// Filter tuning shared by every AGV.
    #[serde(default)]
    pub filter: FilterConfig,
    /// The trees and their tags.
    pub agv: Vec<AgvTags>,
}

/// The tags of one tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgvTags {
    /// Its id on the bus.
    pub host: HostId,
    /// Radians subtracted from the heading of every record of this AGV (mounting of the module).
    #[serde(default)]
    pub angle_correction: f64,
    /// The tags on the platform.
    pub tags: Vec<Tag>,
    /// Also accept a record of this tree from a tag not listed above, as a single tag at the
    /// platform centre whose heading is the record's own: the original installation's convention
    /// (one tag per tree, named so that it ends with the digit `host - 1`). On in the default
    /// layout; off unless asked for in a file.
    #[serde(default)]
    pub lone_tags: bool,
}

/// One tag on a platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tag {
    /// The name the feed gives it (ends with the digit `host - 1`).
    pub name: String,
    /// Where it is mounted, metres, platform frame (x forward, y left, origin at the trunk).
    pub position: [f64; 2],
}

/// Tuning of the fit, the filter and the "lost" decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// 1-σ noise of one tag position, metres.
    pub tag_sigma: f64,
    /// 1-σ heading noise of a record, radians (used when only one tag is seen).
    pub heading_sigma: f64,
    /// A fit whose tag residual (rms) exceeds this is refused, metres.
    pub max_rms: f64,
    /// Records of one tree within this many seconds form one fix.
    pub window: f64,
    /// Mahalanobis gate (χ², 3 degrees of freedom) above which a fix is refused as impossible motion.
    pub gate: f64,
    /// Process noise while odometry is fresh: (metres, radians) per √s.
    pub odometry_noise: [f64; 2],
    /// Process noise without odometry: (metres, radians) per √s; covers a tree moving unseen.
    pub blind_noise: [f64; 2],
    /// Odometry older than this (seconds) is not used.
    pub odometry_timeout: f64,
    /// Position 1-σ above which the localisation is lost, metres.
    pub lost_sigma: f64,
    /// Seconds without an accepted fix after which the localisation is lost.
    pub lost_after: f64,
    /// Refused fixes that agree with each other for this long (seconds) re-initialise the filter.
    pub reinit_after: f64,
    /// Refused fixes closer than this to each other count as agreeing, metres.
    pub reinit_spread: f64,
    /// Tag records and fixes farther than this outside the bounding box of the site's zones are
    /// refused (a forged or corrupted feed), metres.
    pub bounds_margin: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            tag_sigma: 0.05,
            heading_sigma: 0.1,
            max_rms: 0.3,
            window: 0.25,
            gate: GATE_999,
            odometry_noise: [0.01, 0.005],
            blind_noise: [0.03, 0.02],
            odometry_timeout: 2.0,
            lost_sigma: 0.5,
            lost_after: 5.0,
            reinit_after: 10.0,
            reinit_spread: 0.5,
            bounds_margin: 2.0,
        }
    }
}

/// Why a configuration cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read uwb config {path}: {source}")]
    Read {
        /// The path given.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed or has unknown fields.
    #[error("uwb config {path}: {source}")]
    Parse {
        /// The path given.
        path: String,
        /// What the parser said.
        source: Box<toml::de::Error>,
    },
    /// The configuration parses but cannot work.
    #[error("uwb config: {0}")]
    Invalid(String),
}

impl UwbConfig {
    /// Reads and checks a TOML file.
    pub fn load(path: &std::path::Path) -> Result<UwbConfig, ConfigError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: shown.clone(),
            source,
        })?;
        UwbConfig::from_toml(&text, &shown)
    }

    /// Parses and checks TOML text (`origin` names it in errors).
    pub fn from_toml(text: &str, origin: &str) -> Result<UwbConfig, ConfigError> {
        let config: UwbConfig = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: origin.to_owned(),
            source: Box::new(source),
        })?;
        config.check()?;
        Ok(config)
    }

    /// The default layout for `hosts`: three tags per tree on a 0.9 m circle at 0°, 120°, 240°,
    /// named `tag<k>-<host-1>`, no angle correction (the real offsets must be measured on site),
    /// and, as the original installation had, any other tag ending with the tree's digit taken as a
    /// lone tag at the centre ([`AgvTags::lone_tags`]).
    pub fn default_for(hosts: &[HostId]) -> Result<UwbConfig, ConfigError> {
        let agv = hosts
            .iter()
            .map(|&host| AgvTags {
                host,
                angle_correction: 0.0,
                tags: (0..DEFAULT_TAGS)
                    .map(|k| {
                        let angle = std::f64::consts::TAU * k as f64 / DEFAULT_TAGS as f64;
                        Tag {
                            name: format!("tag{}-{}", k + 1, host.saturating_sub(1)),
                            position: [
                                DEFAULT_TAG_RADIUS * angle.cos(),
                                DEFAULT_TAG_RADIUS * angle.sin(),
                            ],
                        }
                    })
                    .collect(),
                lone_tags: true,
            })
            .collect();
        let config = UwbConfig {
            filter: FilterConfig::default(),
            agv,
        };
        config.check()?;
        Ok(config)
    }

    /// The tags of `host`.
    pub fn agv(&self, host: HostId) -> Option<&AgvTags> {
        self.agv.iter().find(|a| a.host == host)
    }

    fn check(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        let f = &self.filter;
        for (name, value) in [
            ("tag_sigma", f.tag_sigma),
            ("heading_sigma", f.heading_sigma),
            ("max_rms", f.max_rms),
            ("window", f.window),
            ("gate", f.gate),
            ("odometry_timeout", f.odometry_timeout),
            ("lost_sigma", f.lost_sigma),
            ("lost_after", f.lost_after),
            ("reinit_after", f.reinit_after),
            ("reinit_spread", f.reinit_spread),
            ("bounds_margin", f.bounds_margin),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return bad(format!("filter.{name} must be positive, got {value}"));
            }
        }
        for v in f.odometry_noise.iter().chain(&f.blind_noise) {
            if !(v.is_finite() && *v >= 0.0) {
                return bad(format!("filter noise must be >= 0, got {v}"));
            }
        }
        if self.agv.is_empty() {
            return bad("no [[agv]] configured".into());
        }
        let mut hosts = BTreeSet::new();
        for agv in &self.agv {
            if !hosts.insert(agv.host) {
                return bad(format!("host {} is configured twice", agv.host));
            }
            if !(1..=10).contains(&agv.host) {
                return bad(format!(
                    "host {}: the feed can only name hosts 1 to 10 (tag digit + 1)",
                    agv.host
                ));
            }
            if !agv.angle_correction.is_finite() {
                return bad(format!(
                    "host {}: angle_correction must be finite",
                    agv.host
                ));
            }
            if agv.tags.is_empty() {
                return bad(format!("host {} has no tag", agv.host));
            }
            let digit = char::from_digit(agv.host - 1, 10).unwrap_or('?');
            let mut names = BTreeSet::new();
            for tag in &agv.tags {
                if !tag.name.ends_with(digit) {
                    return bad(format!(
                        "host {}: tag `{}` must end with the digit {digit} (host - 1)",
                        agv.host, tag.name
                    ));
                }
                if tag.name.contains(crate::record::SEPARATOR)
                    || tag.name.contains(char::is_whitespace)
                {
                    return bad(format!(
                        "tag `{}`: a name cannot hold a space or the record separator `C`",
                        tag.name
                    ));
                }
                if !tag.position.iter().all(|v| v.is_finite()) {
                    return bad(format!("tag `{}`: position must be finite", tag.name));
                }
                if !names.insert(tag.name.as_str()) {
                    return bad(format!("tag `{}` is listed twice", tag.name));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_name_tags_after_the_host() {
        let config = UwbConfig::default_for(&[2, 3, 4]).expect("valid");
        let agv = config.agv(3).expect("host 3");
        assert_eq!(agv.tags.len(), 3);
        assert_eq!(agv.tags[0].name, "tag1-2");
        assert!((agv.tags[1].position[0] + 0.45).abs() < 1e-9);
        assert!(UwbConfig::default_for(&[11]).is_err());
    }

    #[test]
    fn the_documented_file_parses_and_typos_fail() {
        let text = r#"
            [filter]
            tag_sigma = 0.05
            lost_after = 5.0
            [[agv]]
            host = 2
            angle_correction = 0.1
            tags = [ { name = "tag1-1", position = [0.9, 0.0] }, { name = "tag2-1", position = [-0.45, 0.78] } ]
        "#;
        let config = UwbConfig::from_toml(text, "doc").expect("valid");
        assert_eq!(config.agv(2).map(|a| a.tags.len()), Some(2));
        assert_eq!(config.filter.window, FilterConfig::default().window);
        let typo = text.replace("tag_sigma", "tag_sgima");
        assert!(UwbConfig::from_toml(&typo, "typo")
            .unwrap_err()
            .to_string()
            .contains("tag_sgima"));
        let wrong_digit = text.replace("tag2-1", "tag2-5");
        assert!(UwbConfig::from_toml(&wrong_digit, "digit").is_err());
        let bad_name = text.replace("tag2-1", "Cam-1");
        assert!(UwbConfig::from_toml(&bad_name, "name").is_err());
        let no_noise = text.replace("tag_sigma = 0.05", "tag_sigma = 0");
        assert!(UwbConfig::from_toml(&no_noise, "zero").is_err());
    }
}
