//! Robot description: footprint, brushes, kinematics and speeds.

use crate::error::{LemonError, Result};
use serde::{Deserialize, Serialize};

/// How the robot changes direction of travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DriveMode {
    /// Class (1,1) car-like robot: bounded turning radius, forward and reverse, and it
    /// must stop at every cusp (gear change), which costs `cusp_time` seconds.
    #[default]
    CarLike,
    /// Differential drive following the same curves but reversing without stopping: a cusp
    /// costs no stop time, so links with reversals are not penalised.
    Differential,
}

/// Geometry and kinematics of the cleaning robot.
///
/// The pose of the robot is the centre of its rectangular footprint; the turning radius is
/// the one of that point. The main brush is centred under the body across `main_brush_width`;
/// the retractable side brush sits on the right-hand side and reaches `side_brush_reach`
/// beyond the body side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Body width across the direction of travel (m).
    pub width: f64,
    /// Body length along the direction of travel (m).
    pub length: f64,
    /// Minimum turning radius of the reference point (m).
    pub turning_radius: f64,
    /// Width of the strip cleaned by the main brush (m).
    pub main_brush_width: f64,
    /// Reach of the side brush beyond the right side of the body (m).
    pub side_brush_reach: f64,
    /// Cruise speed (m/s).
    pub speed: f64,
    /// Time lost at each cusp by a car-like robot (s).
    pub cusp_time: f64,
    /// Drive mode.
    pub drive: DriveMode,
    /// The main brush runs on the forward motions of the links between lanes (a scrubber's
    /// squeegee picks up forward only, so reversing motions clean nothing); `false`: links clean
    /// nothing but the corner turns driven with the side brush out (the behaviour before the
    /// ninth session).
    pub link_brush: bool,
}

impl Default for RobotConfig {
    /// Scrubber-class default. The thesis gives no dimensions of the BA Robotic Systems
    /// prototype, so these are assumed values for a robot replacing a ride-on scrubber.
    fn default() -> Self {
        Self {
            width: 0.7,
            length: 1.0,
            turning_radius: 0.5,
            main_brush_width: 0.6,
            side_brush_reach: 0.15,
            speed: 0.5,
            cusp_time: 2.0,
            drive: DriveMode::CarLike,
            link_brush: true,
        }
    }
}

/// Names of the built-in robots, for `--preset`.
pub const PRESETS: [&str; 2] = ["scrubber", "home"];

impl RobotConfig {
    /// A built-in robot: `scrubber` (the default, a robot replacing a ride-on scrubber) or `home`
    /// (a 0.35 m home robot, differential drive; its disc is approximated by the square around it,
    /// and turning on the spot by a 0.1 m turning radius without cusp stops).
    pub fn preset(name: &str) -> Option<RobotConfig> {
        match name {
            "scrubber" => Some(RobotConfig::default()),
            "home" => Some(RobotConfig {
                width: 0.35,
                length: 0.35,
                turning_radius: 0.1,
                main_brush_width: 0.3,
                side_brush_reach: 0.05,
                speed: 0.3,
                cusp_time: 0.0,
                drive: DriveMode::Differential,
                link_brush: true,
            }),
            _ => None,
        }
    }

    /// Parses a robot description from TOML (`.toml`) or JSON text, rejecting unknown fields.
    pub fn from_str_any(text: &str, json: bool) -> Result<Self> {
        let cfg: RobotConfig = if json {
            serde_json::from_str(text).map_err(|e| LemonError::RobotConfig(e.to_string()))?
        } else {
            toml::from_str(text).map_err(|e| LemonError::RobotConfig(e.to_string()))?
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks that every dimension is finite and in range.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &str, v: f64| -> Result<()> {
            if !v.is_finite() || v <= 0.0 {
                return Err(LemonError::InvalidParameter {
                    name: name.to_string(),
                    reason: format!("must be a positive finite number, got {v}"),
                });
            }
            Ok(())
        };
        pos("width", self.width)?;
        pos("length", self.length)?;
        pos("turning_radius", self.turning_radius)?;
        pos("main_brush_width", self.main_brush_width)?;
        pos("speed", self.speed)?;
        if !self.side_brush_reach.is_finite() || self.side_brush_reach < 0.0 {
            return Err(LemonError::InvalidParameter {
                name: "side_brush_reach".into(),
                reason: format!(
                    "must be a finite number >= 0, got {}",
                    self.side_brush_reach
                ),
            });
        }
        if !self.cusp_time.is_finite() || self.cusp_time < 0.0 {
            return Err(LemonError::InvalidParameter {
                name: "cusp_time".into(),
                reason: format!("must be a finite number >= 0, got {}", self.cusp_time),
            });
        }
        if self.main_brush_width > self.width + 1e-9 {
            return Err(LemonError::InvalidParameter {
                name: "main_brush_width".into(),
                reason: format!(
                    "main brush ({}) cannot be wider than the body ({})",
                    self.main_brush_width, self.width
                ),
            });
        }
        Ok(())
    }

    /// Lateral offset (to the right of the centre, positive) of the side brush tip.
    pub fn side_brush_offset(&self) -> f64 {
        self.width / 2.0 + self.side_brush_reach
    }

    /// Time charged for each cusp in the current drive mode.
    pub fn effective_cusp_time(&self) -> f64 {
        match self.drive {
            DriveMode::CarLike => self.cusp_time,
            DriveMode::Differential => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_and_presets_are_valid() {
        RobotConfig::default().validate().unwrap();
        for name in PRESETS {
            RobotConfig::preset(name).expect(name).validate().unwrap();
        }
        assert_eq!(
            RobotConfig::preset("scrubber"),
            Some(RobotConfig::default())
        );
        assert!(RobotConfig::preset("tank").is_none());
    }

    #[test]
    fn toml_partial_and_unknown_field() {
        let cfg = RobotConfig::from_str_any("width = 0.8\nturning_radius = 0.6\n", false).unwrap();
        assert_eq!(cfg.width, 0.8);
        assert_eq!(cfg.turning_radius, 0.6);
        assert_eq!(cfg.length, RobotConfig::default().length);
        let err = RobotConfig::from_str_any("widht = 0.8\n", false).unwrap_err();
        assert!(err.to_string().contains("widht"), "{err}");
        let err = RobotConfig::from_str_any("{\"speed\": -1}", true).unwrap_err();
        assert!(err.to_string().contains("speed"), "{err}");
        let cfg = RobotConfig::from_str_any("{\"drive\": \"differential\"}", true).unwrap();
        assert_eq!(cfg.drive, DriveMode::Differential);
        assert_eq!(cfg.effective_cusp_time(), 0.0);
        assert!(cfg.link_brush);
        let cfg = RobotConfig::from_str_any("link_brush = false\n", false).unwrap();
        assert!(!cfg.link_brush);
    }
}
