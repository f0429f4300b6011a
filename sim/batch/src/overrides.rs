//! Overrides of the site's parameters, so an artist can compare two settings.
//!
//! The same overrides are the `run` flags (`--speed-limit 10`) and the `compare` parameter sets
//! (`-a speed-limit=10,separation=6`).

use std::fmt;
use std::str::FromStr;

use serde::Serialize;
use transhumus_bus::parse_positive;
use transhumus_proto::site::Site;

/// Why an override cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    /// Not `key=value`.
    #[error("`{0}` is not key=value")]
    Syntax(String),
    /// The key names no parameter.
    #[error("unknown parameter `{0}`: use speed-limit, wheel-limit, separation, border-margin, goal-reached, wait, slew, ramp-v, ramp-t or ramp-w")]
    Key(String),
    /// The value is not a positive finite number.
    #[error("{key}: `{value}` is not a positive number")]
    Value {
        /// The parameter.
        key: String,
        /// The text given.
        value: String,
    },
}

/// Parameters that replace the site file's, when given. All `None` changes nothing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, clap::Args)]
pub struct Overrides {
    /// Trunk speed limit of every tree, mm/s (site: 16.5, i.e. 1 m/min).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_limit: Option<f64>,
    /// Wheel speed limit of every tree, mm/s (site: 33.3).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wheel_limit: Option<f64>,
    /// Distance two trees of a zone keep, metres (site: 5).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub separation: Option<f64>,
    /// Clearance goals and paths keep from borders and obstacles, metres (site: 1).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub border_margin: Option<f64>,
    /// A goal closer than this is reached, metres (site: 1).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_reached: Option<f64>,
    /// How long a tree waits when no goal is reachable, seconds (site: 10).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wait: Option<f64>,
    /// Gentle turret slew rate used while smoothing, rad/s (site: 0.05).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slew: Option<f64>,
    /// Smoothing ramp of the speed v, fraction of full speed per second (site: 0.02).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ramp_v: Option<f64>,
    /// Smoothing ramp of the direction of motion θ, rad/s (site: 0.02).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ramp_t: Option<f64>,
    /// Smoothing ramp of the rotation ω, fraction of full rotation per second (site: 0.02).
    #[arg(long, value_parser = parse_positive)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ramp_w: Option<f64>,
}

impl Overrides {
    /// Applies the overrides to a site.
    pub fn apply(&self, site: &mut Site) {
        for agv in &mut site.agvs {
            if let Some(trunk) = self.speed_limit {
                agv.limits.trunk = trunk;
                // The wheels must at least carry the trunk (a site check); keep the site's ratio otherwise.
                agv.limits.wheel = agv.limits.wheel.max(trunk);
            }
            if let Some(wheel) = self.wheel_limit {
                agv.limits.wheel = wheel.max(agv.limits.trunk);
            }
        }
        let m = &mut site.motion;
        let set = |target: &mut f64, value: Option<f64>| {
            if let Some(v) = value {
                *target = v;
            }
        };
        set(&mut m.separation, self.separation);
        set(&mut m.border_margin, self.border_margin);
        set(&mut m.goal_reached, self.goal_reached);
        set(&mut m.wait, self.wait);
        set(&mut m.slew.smooth, self.slew);
        set(&mut m.ramp_v, self.ramp_v);
        set(&mut m.ramp_t, self.ramp_t);
        set(&mut m.ramp_w, self.ramp_w);
    }

    /// Whether nothing is overridden.
    pub fn is_empty(&self) -> bool {
        *self == Overrides::default()
    }
}

impl FromStr for Overrides {
    type Err = OverrideError;

    /// `key=value[,key=value...]`; an empty text overrides nothing.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let mut out = Overrides::default();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| OverrideError::Syntax(item.to_owned()))?;
            let (key, value) = (key.trim(), value.trim());
            let number = parse_positive(value).map_err(|_| OverrideError::Value {
                key: key.to_owned(),
                value: value.to_owned(),
            })?;
            let slot = match key {
                "speed-limit" => &mut out.speed_limit,
                "wheel-limit" => &mut out.wheel_limit,
                "separation" => &mut out.separation,
                "border-margin" => &mut out.border_margin,
                "goal-reached" => &mut out.goal_reached,
                "wait" => &mut out.wait,
                "slew" => &mut out.slew,
                "ramp-v" => &mut out.ramp_v,
                "ramp-t" => &mut out.ramp_t,
                "ramp-w" => &mut out.ramp_w,
                other => return Err(OverrideError::Key(other.to_owned())),
            };
            *slot = Some(number);
        }
        Ok(out)
    }
}

impl fmt::Display for Overrides {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let items: Vec<String> = [
            ("speed-limit", self.speed_limit),
            ("wheel-limit", self.wheel_limit),
            ("separation", self.separation),
            ("border-margin", self.border_margin),
            ("goal-reached", self.goal_reached),
            ("wait", self.wait),
            ("slew", self.slew),
            ("ramp-v", self.ramp_v),
            ("ramp-t", self.ramp_t),
            ("ramp-w", self.ramp_w),
        ]
        .iter()
        .filter_map(|(k, v)| v.map(|v| format!("{k}={v}")))
        .collect();
        if items.is_empty() {
            f.write_str("site defaults")
        } else {
            f.write_str(&items.join(","))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_apply_and_display() {
        let o: Overrides = "speed-limit=10, separation=6".parse().expect("valid");
        assert_eq!(o.speed_limit, Some(10.0));
        assert_eq!(o.separation, Some(6.0));
        assert_eq!(o.to_string(), "speed-limit=10,separation=6");
        let mut site = Site::load("venice-2015").expect("site");
        o.apply(&mut site);
        assert!(site.agvs.iter().all(|a| a.limits.trunk == 10.0));
        assert_eq!(site.motion.separation, 6.0);
        assert_eq!("".parse::<Overrides>(), Ok(Overrides::default()));
        let ramps: Overrides = "ramp-v=0.05,ramp-t=0.01,ramp-w=0.03"
            .parse()
            .expect("ramps");
        assert_eq!(ramps.to_string(), "ramp-v=0.05,ramp-t=0.01,ramp-w=0.03");
        ramps.apply(&mut site);
        assert_eq!(
            (site.motion.ramp_v, site.motion.ramp_t, site.motion.ramp_w),
            (0.05, 0.01, 0.03)
        );
        assert_eq!(Overrides::default().to_string(), "site defaults");
    }

    #[test]
    fn bad_overrides_are_refused() {
        assert!(matches!(
            "speed".parse::<Overrides>(),
            Err(OverrideError::Syntax(_))
        ));
        assert!(matches!(
            "speed=1".parse::<Overrides>(),
            Err(OverrideError::Key(_))
        ));
        assert!(matches!(
            "wait=-1".parse::<Overrides>(),
            Err(OverrideError::Value { .. })
        ));
        assert!(matches!(
            "wait=NaN".parse::<Overrides>(),
            Err(OverrideError::Value { .. })
        ));
    }

    #[test]
    fn a_fast_trunk_raises_the_wheel_limit() {
        let mut site = Site::load("venice-2015").expect("site");
        Overrides {
            speed_limit: Some(40.0),
            ..Overrides::default()
        }
        .apply(&mut site);
        assert!(site.agvs.iter().all(|a| a.limits.wheel >= 40.0));
    }
}
