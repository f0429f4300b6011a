//! The typed site file: where the trees may go and how they may move.
//!
//! A site is a TOML file (every table `deny_unknown_fields`, so a typo is an error, not a silent default).
//! Two sites ship inside the binaries: `venice-2015` and `mona-2017` (see `proto/sites/`). Anything else
//! is read from a path.

use std::collections::BTreeSet;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::geometry::{pt, Point, Polygon, Pose};
use crate::kinematics::{SpeedLimits, TurretLayout};

pub mod offroad;

use crate::turret::SlewLimits;
use crate::wire::HostId;
pub use offroad::OffroadSite;

/// The sites compiled into every binary, by name.
pub const BUILTIN_SITES: &[(&str, &str)] = &[
    ("venice-2015", include_str!("../sites/venice-2015.toml")),
    ("mona-2017", include_str!("../sites/mona-2017.toml")),
    ("lemon-demo", include_str!("../sites/lemon-demo.toml")),
    (
        "abattoirs-2014",
        include_str!("../sites/abattoirs-2014.toml"),
    ),
];

/// A whole installation: zones, platforms, and the constants of motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Site {
    /// Short identifier (`venice-2015`).
    pub name: String,
    /// One line for humans.
    #[serde(default)]
    pub description: String,
    /// Side of a cell of the sap-flow and visit maps, metres.
    #[serde(default = "default_grid")]
    pub grid: f64,
    /// Accepted range of raw probe values; anything outside is refused before reaching the bus.
    #[serde(default = "default_probe_range")]
    pub probe_range: [f64; 2],
    /// Constants of motion generation shared by every AGV of the site.
    #[serde(default)]
    pub motion: Motion,
    /// The areas the trees live in (none on an *offroad*-only site).
    #[serde(default)]
    pub zones: Vec<Zone>,
    /// The platforms the trajectory drives (none on an *offroad*-only site).
    #[serde(default)]
    pub agvs: Vec<AgvConfig>,
    /// Permanent obstacles (goals and straight paths keep `motion.border_margin` from them).
    #[serde(default)]
    pub obstacles: Vec<Region>,
    /// Regions where the platform may translate but not rotate (the MONA tennis court).
    #[serde(default)]
    pub translation_only: Vec<Region>,
    /// The *offroad* room (thesis chapter B): walls, forbidden areas, pianos, their outline and the
    /// planner's constants. The trajectory only routes the pianos' state; `offroad-service` drives
    /// them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offroad: Option<OffroadSite>,
}

fn default_grid() -> f64 {
    1.0
}

fn default_probe_range() -> [f64; 2] {
    [0.0, 50.0]
}

/// Constants of motion generation (algorithm D-3 and smoothing D.4.3). Times are in simulated seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Motion {
    /// A goal closer than this is reached, metres.
    pub goal_reached: f64,
    /// Goals and straight paths keep at least this from the zone border and obstacles, metres:
    /// measured from the platform's footprint for obstacles (and for the border when
    /// `zone_border` is `footprint`), from the trunk otherwise.
    pub border_margin: f64,
    /// What must stay inside the zone: `trunk` (the thesis's figure D-12: "the wheels may
    /// sometimes leave the borders, but not the trunk") or `footprint` (the whole platform).
    pub zone_border: ZoneBorder,
    /// Two trees of one zone never come closer than this (centre to centre), metres.
    pub separation: f64,
    /// How many goals algorithm D-3 tries before waiting.
    pub goal_tries: u32,
    /// How long a tree waits in place when no goal was reachable, seconds.
    pub wait: f64,
    /// Largest change of v per second while smoothing (fraction of full speed per second).
    pub ramp_v: f64,
    /// Largest change of ω per second while smoothing.
    pub ramp_w: f64,
    /// Largest change of θ per second while smoothing, rad/s.
    pub ramp_t: f64,
    /// Rotation stops this far before a translation-only region, metres.
    pub translation_margin: f64,
    /// Turret slew limits on the AGV side.
    pub slew: SlewLimits,
    /// Traction acceleration of a wheel, mm/s² (simulator).
    pub traction_accel: f64,
}

impl Default for Motion {
    fn default() -> Self {
        Motion {
            goal_reached: 1.0,
            border_margin: 1.0,
            zone_border: ZoneBorder::Trunk,
            separation: 5.0,
            goal_tries: 10,
            wait: 10.0,
            ramp_v: 0.02,
            ramp_w: 0.02,
            ramp_t: 0.02,
            translation_margin: 1.0,
            slew: SlewLimits::default(),
            traction_accel: 5.0,
        }
    }
}

/// Which part of the platform the zone border is kept from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZoneBorder {
    /// The trunk point keeps `border_margin` inside the zone; wheels may cross the border (figure
    /// D-12 of the thesis shows wheel traces outside the zones, never the trunk's).
    #[default]
    Trunk,
    /// The whole footprint keeps `border_margin` inside the zone.
    Footprint,
}

/// The clearances a tree's goals and straight paths keep, metres, measured from its trunk point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// From the zone's border.
    pub zone: f64,
    /// From every permanent obstacle (the footprint's radius plus `border_margin`).
    pub obstacle: f64,
    /// From a translation-only region before rotation stops (the footprint's radius plus
    /// `translation_margin`), so no wheel is on the court while the platform turns.
    pub translation: f64,
}

impl Margins {
    /// The same clearance from everything (tests, and a point-sized platform).
    pub fn uniform(margin: f64) -> Margins {
        Margins {
            zone: margin,
            obstacle: margin,
            translation: margin,
        }
    }
}

/// An area where trees may go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    /// Identifier used by `agvs.zone`.
    pub name: String,
    /// Outline, metres, site frame.
    pub polygon: Polygon,
}

/// A named polygonal region (obstacle, translation-only area).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// For operators and logs.
    pub name: String,
    /// Outline, metres, site frame.
    pub polygon: Polygon,
}

/// One platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgvConfig {
    /// Its id on the bus.
    pub host: HostId,
    /// For operators ("west esplanade tree").
    #[serde(default)]
    pub name: String,
    /// The zone it lives in.
    pub zone: String,
    /// Where the simulator puts it at start: [x, y, a] (metres, metres, radians).
    pub start: [f64; 3],
    /// Turret positions.
    #[serde(default)]
    pub turrets: TurretLayout,
    /// Speed limits.
    #[serde(default)]
    pub limits: SpeedLimits,
    /// Circumradius of the octagonal tub, metres: the platform's footprint, a disc that holds the
    /// tub and the turrets (checked at load: not smaller than the turrets' radius). Goals, paths,
    /// obstacles and the translation-only regions are kept from this disc, not from the trunk.
    #[serde(default = "default_outline_radius")]
    pub outline_radius: f64,
}

fn default_outline_radius() -> f64 {
    1.5
}

impl AgvConfig {
    /// Radius of the disc that holds the whole platform (tub and turrets), metres.
    pub fn footprint_radius(&self) -> f64 {
        self.outline_radius
    }

    /// The clearances this platform's goals and paths keep on a site with these constants.
    pub fn margins(&self, motion: &Motion) -> Margins {
        let footprint = self.footprint_radius();
        Margins {
            zone: motion.border_margin
                + match motion.zone_border {
                    ZoneBorder::Trunk => 0.0,
                    ZoneBorder::Footprint => footprint,
                },
            obstacle: motion.border_margin + footprint,
            translation: motion.translation_margin + footprint,
        }
    }

    /// The start pose.
    pub fn start_pose(&self) -> Pose {
        Pose {
            x: self.start[0],
            y: self.start[1],
            heading: self.start[2],
        }
    }

    /// The octagonal outline at `pose`, site frame (flat sides facing the platform axes).
    pub fn outline(&self, pose: &Pose) -> Vec<Point> {
        (0..8)
            .map(|k| {
                let angle = pose.heading + std::f64::consts::PI / 8.0 * (2 * k + 1) as f64;
                pt(
                    pose.x + self.outline_radius * angle.cos(),
                    pose.y + self.outline_radius * angle.sin(),
                )
            })
            .collect()
    }
}

/// Why an operator destination is refused. The one rule for destinations: the dashboard's bridge
/// applies it to pick the tree a tap is for and before it pushes, the trajectory again when it
/// merges (so a peer that bypasses the bridge is held to it too).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DestinationRefusal {
    /// The host is not a tree of the site (unknown, or a piano, which takes no destination).
    #[error("host {0} is not a tree of this site: only trees take a destination")]
    NotATree(HostId),
    /// The point is in no zone.
    #[error("({x}, {y}) is outside every zone")]
    OutsideEveryZone {
        /// Metres, site frame.
        x: f64,
        /// Metres, site frame.
        y: f64,
    },
    /// The point is outside the tree's own zone.
    #[error("destination [{x}, {y}] is outside zone `{zone}` of AGV {host}")]
    OutsideZone {
        /// The tree.
        host: HostId,
        /// Its zone.
        zone: String,
        /// Metres, site frame.
        x: f64,
        /// Metres, site frame.
        y: f64,
    },
    /// The zone has several trees and none of them was selected.
    #[error("zone `{zone}` has {count} trees: select the tree to move first")]
    WhichTree {
        /// The zone the point is in.
        zone: String,
        /// How many trees live there.
        count: usize,
    },
}

/// Why a site cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SiteError {
    /// The file could not be read.
    #[error("cannot read site file {path}: {source}")]
    Read {
        /// The path given.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed or has unknown/missing fields.
    #[error("site {name}: {source}")]
    Parse {
        /// Site name or path.
        name: String,
        /// What the TOML parser said (with line and column).
        source: Box<toml::de::Error>,
    },
    /// The site parses but is inconsistent.
    #[error("site {name}: {reason}")]
    Invalid {
        /// Site name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// The site has no `[offroad]` table where one is needed.
    #[error("site {0} has no [offroad] table: it is not an offroad site")]
    NotOffroad(String),
    /// Neither a built-in name nor an existing file.
    #[error(
        "unknown site `{0}`: not a built-in site (venice-2015, mona-2017, lemon-demo, abattoirs-2014) nor a readable file"
    )]
    Unknown(String),
}

impl Site {
    /// Parses and checks a site from TOML text; `origin` names it in error messages.
    pub fn from_toml(text: &str, origin: &str) -> Result<Site, SiteError> {
        let mut site: Site = toml::from_str(text).map_err(|source| SiteError::Parse {
            name: origin.to_owned(),
            source: Box::new(source),
        })?;
        if let Some(offroad) = &mut site.offroad {
            offroad.name = site.name.clone();
        }
        site.check()?;
        Ok(site)
    }

    /// A built-in site by name, or a site file by path.
    pub fn load(name_or_path: &str) -> Result<Site, SiteError> {
        if let Some((_, text)) = BUILTIN_SITES.iter().find(|(n, _)| *n == name_or_path) {
            return Site::from_toml(text, name_or_path);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(SiteError::Unknown(name_or_path.to_owned()));
        }
        let text = std::fs::read_to_string(path).map_err(|source| SiteError::Read {
            path: name_or_path.to_owned(),
            source,
        })?;
        Site::from_toml(&text, name_or_path)
    }

    fn invalid(&self, reason: String) -> SiteError {
        SiteError::Invalid {
            name: self.name.clone(),
            reason,
        }
    }

    fn check(&self) -> Result<(), SiteError> {
        if !(self.grid.is_finite() && self.grid > 0.0) {
            return Err(self.invalid(format!(
                "grid must be a positive number of metres, got {}",
                self.grid
            )));
        }
        let [lo, hi] = self.probe_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(self.invalid(format!(
                "probe_range must be [low, high] with low < high, got [{lo}, {hi}]"
            )));
        }
        let pianos = self.read_piano_hosts()?;
        if self.zones.is_empty() && pianos.is_empty() {
            return Err(self.invalid("a site needs at least one zone".into()));
        }
        let mut zone_names = BTreeSet::new();
        for zone in &self.zones {
            if !zone_names.insert(zone.name.as_str()) {
                return Err(self.invalid(format!("zone `{}` is defined twice", zone.name)));
            }
        }
        if self.agvs.is_empty() && pianos.is_empty() {
            return Err(self.invalid("a site needs at least one AGV".into()));
        }
        let mut hosts: BTreeSet<HostId> = pianos.iter().copied().collect();
        for agv in &self.agvs {
            if !hosts.insert(agv.host) {
                return Err(self.invalid(format!("host {} is defined twice", agv.host)));
            }
            let zone = self.zone(&agv.zone).ok_or_else(|| {
                self.invalid(format!(
                    "AGV {} lives in zone `{}`, which is not defined",
                    agv.host, agv.zone
                ))
            })?;
            let start = agv.start_pose();
            if !zone.polygon.contains(pt(start.x, start.y)) {
                return Err(self.invalid(format!(
                    "AGV {} starts at ({}, {}), outside its zone `{}`",
                    agv.host, start.x, start.y, agv.zone
                )));
            }
            let turrets = agv.turrets.radius.iter().copied().fold(0.0, f64::max);
            if !(agv.outline_radius.is_finite() && agv.outline_radius >= turrets) {
                return Err(self.invalid(format!(
                    "AGV {}: outline_radius {} m must hold the turrets ({} m from the centre): it is the platform's footprint",
                    agv.host, agv.outline_radius, turrets
                )));
            }
            if !(agv.limits.trunk > 0.0 && agv.limits.wheel >= agv.limits.trunk) {
                return Err(self.invalid(format!(
                    "AGV {}: limits need 0 < trunk <= wheel, got trunk {} wheel {}",
                    agv.host, agv.limits.trunk, agv.limits.wheel
                )));
            }
        }
        let m = &self.motion;
        for (name, value) in [
            ("goal_reached", m.goal_reached),
            ("wait", m.wait),
            ("ramp_v", m.ramp_v),
            ("ramp_w", m.ramp_w),
            ("ramp_t", m.ramp_t),
            ("slew.smooth", m.slew.smooth),
            ("slew.max", m.slew.max),
            ("traction_accel", m.traction_accel),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(self.invalid(format!("motion.{name} must be positive, got {value}")));
            }
        }
        if m.goal_tries == 0 {
            return Err(self.invalid("motion.goal_tries must be at least 1".into()));
        }
        Ok(())
    }

    /// The zone with this name.
    pub fn zone(&self, name: &str) -> Option<&Zone> {
        self.zones.iter().find(|z| z.name == name)
    }

    /// The configuration of this host.
    pub fn agv(&self, host: HostId) -> Option<&AgvConfig> {
        self.agvs.iter().find(|a| a.host == host)
    }

    /// The zone of this AGV (checked to exist when the site was loaded).
    pub fn zone_of(&self, agv: &AgvConfig) -> &Zone {
        self.zone(&agv.zone)
            .unwrap_or_else(|| unreachable!("Site::check verified every AGV's zone"))
    }

    /// The hosts a module serves: `explicit` when given (`--hosts`), else every host of the site
    /// (trees and pianos).
    pub fn hosts_or(explicit: &[HostId], name_or_path: &str) -> Result<Vec<HostId>, SiteError> {
        if explicit.is_empty() {
            Ok(Site::load(name_or_path)?.all_hosts())
        } else {
            Ok(explicit.to_vec())
        }
    }

    /// The tree `host` if `point` is a destination it may take: finite and inside its zone.
    pub fn check_destination(
        &self,
        host: HostId,
        point: Point,
    ) -> Result<&AgvConfig, DestinationRefusal> {
        let agv = self.agv(host).ok_or(DestinationRefusal::NotATree(host))?;
        let zone = self.zone_of(agv);
        if point.x.is_finite() && point.y.is_finite() && zone.polygon.contains(point) {
            Ok(agv)
        } else {
            Err(DestinationRefusal::OutsideZone {
                host,
                zone: zone.name.clone(),
                x: point.x,
                y: point.y,
            })
        }
    }

    /// The tree a tap at `point` sends there: the `selected` tree if it lives in the zone the
    /// point is in, else the zone's only tree.
    pub fn tree_for_destination(
        &self,
        point: Point,
        selected: Option<HostId>,
    ) -> Result<&AgvConfig, DestinationRefusal> {
        let outside = DestinationRefusal::OutsideEveryZone {
            x: point.x,
            y: point.y,
        };
        if !(point.x.is_finite() && point.y.is_finite()) {
            return Err(outside);
        }
        let zone = self
            .zones
            .iter()
            .find(|z| z.polygon.contains(point))
            .ok_or(outside)?;
        let trees: Vec<&AgvConfig> = self.agvs.iter().filter(|a| a.zone == zone.name).collect();
        match (
            trees.iter().find(|a| Some(a.host) == selected),
            trees.as_slice(),
        ) {
            (Some(agv), _) | (None, [agv]) => Ok(agv),
            (None, _) => Err(DestinationRefusal::WhichTree {
                zone: zone.name.clone(),
                count: trees.len(),
            }),
        }
    }

    /// Every AGV the trajectory drives (the trees), in file order.
    pub fn hosts(&self) -> Vec<HostId> {
        self.agvs.iter().map(|a| a.host).collect()
    }

    /// The *offroad* pianos' host ids, in file order (checked when the site was loaded).
    pub fn piano_hosts(&self) -> Vec<HostId> {
        self.offroad
            .as_ref()
            .map(OffroadSite::hosts)
            .unwrap_or_default()
    }

    /// Every host on the bus: the trees, then the pianos.
    pub fn all_hosts(&self) -> Vec<HostId> {
        let mut hosts = self.hosts();
        hosts.extend(self.piano_hosts());
        hosts
    }

    /// Reads `offroad.pianos[].host`, checking each is a distinct host id.
    fn read_piano_hosts(&self) -> Result<Vec<HostId>, SiteError> {
        let Some(offroad) = &self.offroad else {
            return Ok(Vec::new());
        };
        if let Some(reason) = offroad.problem() {
            return Err(self.invalid(format!("offroad.{reason}")));
        }
        let mut hosts = Vec::with_capacity(offroad.pianos.len());
        for host in offroad.hosts() {
            if hosts.contains(&host) {
                return Err(self.invalid(format!("host {host} is defined twice")));
            }
            hosts.push(host);
        }
        Ok(hosts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn destinations_go_to_the_tree_of_the_zone_and_stay_inside_it() {
        let venice = Site::load("venice-2015").expect("venice");
        let pavilion = venice
            .zone("pavilion")
            .expect("pavilion")
            .polygon
            .centroid();
        let esplanade = venice
            .zone("esplanade")
            .expect("esplanade")
            .polygon
            .centroid();
        let pavilion_tree = venice
            .agvs
            .iter()
            .find(|a| a.zone == "pavilion")
            .expect("a pavilion tree")
            .host;
        let in_esplanade: Vec<HostId> = venice
            .agvs
            .iter()
            .filter(|a| a.zone == "esplanade")
            .map(|a| a.host)
            .collect();
        assert!(in_esplanade.len() >= 2, "two esplanade trees");
        // The zone's only tree, whoever is selected.
        let picked = venice.tree_for_destination(pavilion, Some(in_esplanade[0]));
        assert_eq!(picked.map(|a| a.host), Ok(pavilion_tree));
        // Several trees: the selected one, or a question.
        let picked = venice.tree_for_destination(esplanade, Some(in_esplanade[1]));
        assert_eq!(picked.map(|a| a.host), Ok(in_esplanade[1]));
        let which = venice
            .tree_for_destination(esplanade, None)
            .expect_err("which");
        assert!(
            matches!(which, DestinationRefusal::WhichTree { count, .. } if count == in_esplanade.len())
        );
        let far = venice
            .tree_for_destination(pt(-1e4, 0.0), None)
            .expect_err("far");
        assert_eq!(far.to_string(), "(-10000, 0) is outside every zone");
        let nan = venice.tree_for_destination(pt(f64::NAN, 0.0), None);
        assert!(matches!(
            nan,
            Err(DestinationRefusal::OutsideEveryZone { .. })
        ));
        // The tree's own zone only.
        assert!(venice.check_destination(pavilion_tree, pavilion).is_ok());
        let across = venice
            .check_destination(pavilion_tree, esplanade)
            .expect_err("other zone");
        assert!(
            across.to_string().contains("outside zone `pavilion`"),
            "{across}"
        );
        assert_eq!(
            venice.check_destination(99, pavilion).expect_err("unknown"),
            DestinationRefusal::NotATree(99)
        );
        let abattoirs = Site::load("abattoirs-2014").expect("abattoirs");
        assert_eq!(
            abattoirs
                .check_destination(21, pt(5.0, 5.0))
                .expect_err("piano"),
            DestinationRefusal::NotATree(21)
        );
    }

    #[test]
    fn builtin_sites_load_and_match_the_thesis() {
        let venice = Site::load("venice-2015").expect("venice");
        assert_eq!(venice.hosts(), vec![2, 3, 4]);
        let esplanade = venice.zone("esplanade").expect("esplanade");
        assert!((250.0..350.0).contains(&esplanade.polygon.area()));
        let pavilion = venice.zone("pavilion").expect("pavilion");
        assert!((40.0..60.0).contains(&pavilion.polygon.area()));
        let on_esplanade: Vec<_> = venice
            .agvs
            .iter()
            .filter(|a| a.zone == "esplanade")
            .collect();
        assert_eq!(on_esplanade.len(), 2);
        let d = (on_esplanade[0].start_pose().x - on_esplanade[1].start_pose().x)
            .hypot(on_esplanade[0].start_pose().y - on_esplanade[1].start_pose().y);
        assert!(d > venice.motion.separation);

        let abattoirs = Site::load("abattoirs-2014").expect("abattoirs");
        assert_eq!(abattoirs.hosts(), Vec::<HostId>::new());
        assert_eq!(abattoirs.piano_hosts(), vec![21, 22, 23]);
        assert_eq!(venice.all_hosts(), vec![2, 3, 4]);
        let lemon = Site::load("lemon-demo").expect("lemon");
        assert_eq!(lemon.hosts(), vec![10]);
        let mona = Site::load("mona-2017").expect("mona");
        assert_eq!(mona.hosts(), vec![3]);
        assert_eq!(mona.obstacles.len(), 2);
        assert_eq!(mona.translation_only.len(), 1);
        let zone = &mona.zones[0].polygon;
        assert_eq!(zone.vertices().len(), 23);
        for region in mona.obstacles.iter().chain(&mona.translation_only) {
            for v in region.polygon.vertices() {
                assert!(
                    zone.contains(*v),
                    "{} vertex {v:?} outside the zone",
                    region.name
                );
            }
        }
    }

    #[test]
    fn unknown_fields_and_inconsistencies_are_errors() {
        let base = include_str!("../sites/venice-2015.toml");
        let typo = base.replace("grid = 1.0", "gird = 1.0");
        let err = Site::from_toml(&typo, "typo").expect_err("typo");
        assert!(err.to_string().contains("gird"), "{err}");

        let bad_zone = base.replace("zone = \"pavilion\"", "zone = \"garden\"");
        let err = Site::from_toml(&bad_zone, "bad").expect_err("zone");
        assert!(err.to_string().contains("garden"), "{err}");

        let outside = base.replace("start = [-16.0, 5.0, 0.0]", "start = [100.0, 5.0, 0.0]");
        let err = Site::from_toml(&outside, "outside").expect_err("start");
        assert!(err.to_string().contains("outside its zone"), "{err}");

        assert!(matches!(
            Site::load("no-such-site"),
            Err(SiteError::Unknown(_))
        ));
    }
}
