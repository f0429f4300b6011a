//! The `[offroad]` table of a site (thesis chapter B): the room, its forbidden areas, the pianos,
//! their outline and every tuning constant of the planner, typed and checked once when the site is
//! read. The planner, its bus service, the simulator and the dashboard all read this one model.

use serde::{Deserialize, Serialize};

use super::{Site, SiteError};
use crate::diff_drive::DriveGeometry;
use crate::footprint::{Footprint, Ring, GRAND_PIANO_OUTLINE};
use crate::geometry::{pt, Polygon, Pose};
use crate::wire::HostId;

/// The name of the built-in site of the 2014 exhibition (plausible geometry, not a survey).
pub const ABATTOIRS_2014: &str = "abattoirs-2014";

/// A forbidden area (the staircase): a constant repulsive potential the pianos must never enter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForbiddenArea {
    /// Name in logs and the summary.
    pub name: String,
    /// Outline, metres, site frame.
    pub outline: Polygon,
}

/// A piano and where it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PianoSite {
    /// Its id on the bus.
    pub host: HostId,
    /// Name in logs and the summary.
    pub name: String,
    /// Start position of O, metres.
    pub x_m: f64,
    /// Start position of O, metres.
    pub y_m: f64,
    /// Start heading of the piano's x axis (keyboard → tail), degrees counter-clockwise from +x.
    pub heading_deg: f64,
    /// This piano's wind target is the common one turned by this angle around the room's centre,
    /// degrees (so that the three pianos do not all chase the same point).
    pub wind_offset_deg: f64,
}

impl PianoSite {
    /// The start pose.
    pub fn start_pose(&self) -> Pose {
        Pose::new(self.x_m, self.y_m, self.heading_deg.to_radians())
    }
}

/// The gains and step of eq. B-3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlopeGains {
    /// K_v, (m/s) per field unit per metre.
    pub k_v: f64,
    /// K_ω, (rad/s) per field unit per metre.
    pub k_omega: f64,
    /// ε, metres: half the finite-difference step.
    pub epsilon_m: f64,
}

/// The norms ‖P_i‖ and the rules that make potentials out of the wind, the pianos and visitors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BehaviourTuning {
    /// ‖P‖ of the walls (repulsive, constant): lower means more (gentle) wall contacts.
    pub wall_strength: f64,
    /// ‖P‖ of each forbidden area (repulsive, constant).
    pub forbidden_strength: f64,
    /// ‖P‖ of another piano in ordinary times (attractive or repulsive on the wind's schedule).
    pub piano_strength: f64,
    /// ‖P‖ of another piano just after a shock between the two (repulsive).
    pub shock_strength: f64,
    /// Seconds the strong mutual repulsion lasts after a shock.
    pub shock_duration_s: f64,
    /// Metres of wind run (∫ wind speed dt) between two flips of a pair of pianos' polarity.
    pub piano_flip_wind_run_m: f64,
    /// ‖P‖ of the wind target per m/s of wind speed (attractive).
    pub wind_strength_per_m_s: f64,
    /// Metres from the room's centre to the wind target, downwind.
    pub wind_target_radius_m: f64,
    /// A gust is a wind acceleration above this, m/s²: it designates a visitor.
    pub gust_acceleration_m_s2: f64,
    /// A designated visitor attracts when the wind is at least this fast, m/s, else repels.
    pub visitor_attract_above_m_s: f64,
    /// ‖P‖ of a designated visitor.
    pub visitor_strength: f64,
    /// Seconds a designation lasts.
    pub visitor_hold_s: f64,
    /// Direction of north in the site frame, degrees counter-clockwise from +x.
    pub north_deg: f64,
}

/// Safety limits applied after eq. B-3, beyond the original installation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyLimits {
    /// Bound on |v| + |ω|·‖O tail tip‖, m/s: no point of the piano goes faster.
    pub tail_tip_speed_m_s: f64,
    /// Bound on each wheel's angular speed, rad/s.
    pub wheel_speed_rad_s: f64,
    /// Below this clearance to a wall, forbidden area or piano the speed bound shrinks, metres.
    pub slow_distance_m: f64,
    /// Below this distance to a visitor the speed bound shrinks, metres.
    pub visitor_slow_distance_m: f64,
    /// The speed bound never shrinks below this fraction (so gentle contacts stay possible).
    pub min_speed_fraction: f64,
    /// A command is refused if it would bring the outline closer than this to a wall or piano,
    /// metres (unless it increases a clearance already below it).
    pub min_clearance_m: f64,
    /// A command is refused if it would bring the outline closer than this to a forbidden area.
    pub forbidden_margin_m: f64,
    /// A pose older than this stops the piano, seconds.
    pub pose_max_age_s: f64,
}

fn grand_piano_outline() -> Polygon {
    Polygon::new(
        GRAND_PIANO_OUTLINE
            .iter()
            .map(|[x, y]| pt(*x, *y))
            .collect(),
    )
    .expect("the grand piano outline is a valid polygon")
}

/// The `[offroad]` table: the room and everything the pianos need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OffroadSite {
    /// Site name (the enclosing site file's, filled in when the site is read).
    #[serde(skip)]
    pub name: String,
    /// The room's walls, metres, site frame.
    pub room: Polygon,
    /// Areas the pianos must never enter.
    #[serde(default)]
    pub forbidden: Vec<ForbiddenArea>,
    /// Every piano's outline in its own frame, metres: O = (0, 0) at the middle of the keyboard on
    /// the wheel axle, +x towards the tail (default: the grand piano of
    /// [`GRAND_PIANO_OUTLINE`]).
    #[serde(default = "grand_piano_outline")]
    pub outline: Polygon,
    /// r and l of eq. B-1 (the same for every piano).
    pub drive: DriveGeometry,
    /// K_v, K_ω, ε of eq. B-3.
    pub gains: SlopeGains,
    /// Safety limits.
    pub limits: SafetyLimits,
    /// Potential norms and wind rules.
    pub behaviour: BehaviourTuning,
    /// The pianos.
    pub pianos: Vec<PianoSite>,
}

impl OffroadSite {
    /// The `[offroad]` table of a site (checked when the site was read).
    pub fn from_site(site: &Site) -> Result<OffroadSite, SiteError> {
        site.offroad
            .clone()
            .ok_or_else(|| SiteError::NotOffroad(site.name.clone()))
    }

    /// A built-in site by name or a site file by path, which must have an `[offroad]` table.
    pub fn load(name_or_path: &str) -> Result<OffroadSite, SiteError> {
        OffroadSite::from_site(&Site::load(name_or_path)?)
    }

    /// Parses a whole site file's text (`origin` names it in errors).
    pub fn from_toml(text: &str, origin: &str) -> Result<OffroadSite, SiteError> {
        OffroadSite::from_site(&Site::from_toml(text, origin)?)
    }

    /// The built-in `abattoirs-2014` site.
    pub fn abattoirs_2014() -> OffroadSite {
        OffroadSite::load(ABATTOIRS_2014).expect("the built-in site is valid (tested)")
    }

    /// The pianos' footprint (every piano has the same outline).
    pub fn footprint(&self) -> Footprint {
        Footprint::new(self.outline.vertices().to_vec())
    }

    /// The forbidden areas' outlines, in the site's order.
    pub fn forbidden_rings(&self) -> Vec<Ring> {
        self.forbidden
            .iter()
            .map(|a| Ring::from(&a.outline))
            .collect()
    }

    /// The index of the piano with this host id.
    pub fn piano_index(&self, host: HostId) -> Option<usize> {
        self.pianos.iter().position(|p| p.host == host)
    }

    /// The name of the piano with this host id.
    pub fn piano_name(&self, host: HostId) -> Option<&str> {
        self.pianos
            .iter()
            .find(|p| p.host == host)
            .map(|p| p.name.as_str())
    }

    /// The pianos' host ids, in file order.
    pub fn hosts(&self) -> Vec<HostId> {
        self.pianos.iter().map(|p| p.host).collect()
    }

    /// What is wrong with the table, if anything (a reason naming the key, `offroad.` omitted).
    pub(super) fn problem(&self) -> Option<String> {
        let positive = [
            ("drive.wheel_radius_m", self.drive.wheel_radius_m),
            ("drive.axle_length_m", self.drive.axle_length_m),
            ("gains.epsilon_m", self.gains.epsilon_m),
            ("limits.tail_tip_speed_m_s", self.limits.tail_tip_speed_m_s),
            ("limits.wheel_speed_rad_s", self.limits.wheel_speed_rad_s),
            ("limits.slow_distance_m", self.limits.slow_distance_m),
            (
                "limits.visitor_slow_distance_m",
                self.limits.visitor_slow_distance_m,
            ),
            ("limits.pose_max_age_s", self.limits.pose_max_age_s),
            (
                "behaviour.piano_flip_wind_run_m",
                self.behaviour.piano_flip_wind_run_m,
            ),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Some(format!("{name} must be > 0, got {value}"));
            }
        }
        if !(0.0..=1.0).contains(&self.limits.min_speed_fraction) {
            return Some("limits.min_speed_fraction must be in [0, 1]".into());
        }
        if self.pianos.is_empty() {
            return Some("pianos must list at least one piano".into());
        }
        for (index, piano) in self.pianos.iter().enumerate() {
            let start = [
                piano.x_m,
                piano.y_m,
                piano.heading_deg,
                piano.wind_offset_deg,
            ];
            if start.iter().any(|v| !v.is_finite()) {
                return Some(format!(
                    "pianos[{index}] (host {}) needs finite x_m, y_m, heading_deg and wind_offset_deg",
                    piano.host
                ));
            }
        }
        if !self.outline.contains(pt(0.0, 0.0)) {
            return Some(
                "outline must hold the piano's reference point O = (0, 0) (its own frame)".into(),
            );
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::BUILTIN_SITES;

    fn abattoirs_text() -> &'static str {
        BUILTIN_SITES
            .iter()
            .find(|(name, _)| *name == ABATTOIRS_2014)
            .map(|(_, text)| *text)
            .expect("built in")
    }

    #[test]
    fn the_abattoirs_site_parses_with_the_grand_piano() {
        let site = OffroadSite::abattoirs_2014();
        assert_eq!(site.name, "abattoirs-2014");
        assert_eq!(site.hosts(), vec![21, 22, 23]);
        assert_eq!(site.forbidden.len(), 1);
        assert_eq!(site.piano_index(22), Some(1));
        assert_eq!(site.piano_name(22), Some("erard"));
        assert_eq!(site.footprint(), Footprint::grand_piano());
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused_naming_the_key() {
        let text = abattoirs_text();
        let extra = text.replace("[offroad.gains]", "[offroad.gains]\nsurprise = 1");
        let error = OffroadSite::from_toml(&extra, "extra").expect_err("unknown field");
        assert!(matches!(error, SiteError::Parse { .. }), "{error}");
        assert!(error.to_string().contains("surprise"), "{error}");
        let bad = text.replace("wheel_radius_m = 0.1", "wheel_radius_m = 0.0");
        let error = OffroadSite::from_toml(&bad, "bad").expect_err("zero radius");
        assert!(
            error.to_string().contains("offroad.drive.wheel_radius_m"),
            "{error}"
        );
        let twice = text.replace("host = 22", "host = 21");
        let error = OffroadSite::from_toml(&twice, "twice").expect_err("same host");
        assert!(error.to_string().contains("host 21"), "{error}");
        let far = text.replace(
            "[[offroad.forbidden]]",
            "outline = [[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]\n\n[[offroad.forbidden]]",
        );
        let error = OffroadSite::from_toml(&far, "far").expect_err("O outside the outline");
        assert!(error.to_string().contains("outline"), "{error}");
        assert!(matches!(
            OffroadSite::load("venice-2015"),
            Err(SiteError::NotOffroad(_))
        ));
    }
}
