//! The planner's pure core: from the wind, the poses, the visitors and the shocks to one safe
//! command per piano. No clock (time is passed in), no socket, no random number generator.

use transhumus_proto::diff_drive::BodyVelocity;

use transhumus_proto::geometry::Pose;

use crate::field::{slope_command, Polarity, Potential, SourceShape};
use transhumus_proto::diff_drive::WheelSpeeds;
use transhumus_proto::footprint::inside_clearance_near;
use transhumus_proto::footprint::outline_clearance_near;
use transhumus_proto::footprint::point_clearance_near;
use transhumus_proto::footprint::polygon_clearance_near;
use transhumus_proto::footprint::Footprint;
use transhumus_proto::footprint::Outline;
use transhumus_proto::footprint::Ring;
use transhumus_proto::geometry::{pt, Point};
use transhumus_proto::site::offroad::SafetyLimits;
use transhumus_proto::site::OffroadSite;
use transhumus_weather_protocol::WindSample;

/// What the planner knows of one piano.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PianoObservation {
    /// Last pose from the cameras.
    pub pose: Pose,
    /// When that pose was measured, seconds (same clock as `now_s`).
    pub pose_at_s: f64,
}

/// A visitor tracked by the ceiling cameras.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Visitor {
    /// Tracker id, stable while the visitor is tracked.
    pub id: u32,
    /// Metres, site frame.
    pub position: Point,
}

/// Why a command is smaller than eq. B-3 asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restraint {
    /// Eq. B-3 as computed.
    None,
    /// Scaled down to the tail-tip or wheel bound (possibly shrunk near walls and visitors).
    SpeedBound,
    /// Replaced by a smaller or partial command that keeps the clearances.
    Clearance,
    /// Stopped: every candidate command would break a clearance.
    Blocked,
    /// Stopped: the pose is older than the limit.
    StalePose,
    /// Stopped by the operator.
    OperatorStop,
}

impl Restraint {
    /// The name on the bus (the `restraint` field): `none`, `speed_bound`, `clearance`, `blocked`,
    /// `stale_pose`, `operator_stop`.
    pub fn as_str(self) -> &'static str {
        match self {
            Restraint::None => "none",
            Restraint::SpeedBound => "speed_bound",
            Restraint::Clearance => "clearance",
            Restraint::Blocked => "blocked",
            Restraint::StalePose => "stale_pose",
            Restraint::OperatorStop => "operator_stop",
        }
    }
}

/// What a potential stands for (the dashboard's legend; eq. B-2 does not care).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PotentialKind {
    /// The room's walls.
    Wall,
    /// A forbidden area (the staircase).
    Forbidden,
    /// The wind's target.
    Wind,
    /// Another piano.
    Piano,
    /// The designated visitor.
    Visitor,
}

impl PotentialKind {
    /// The name on the bus: `wall`, `forbidden`, `wind`, `piano`, `visitor`.
    pub fn as_str(self) -> &'static str {
        match self {
            PotentialKind::Wall => "wall",
            PotentialKind::Forbidden => "forbidden",
            PotentialKind::Wind => "wind",
            PotentialKind::Piano => "piano",
            PotentialKind::Visitor => "visitor",
        }
    }
}

/// A potential with what it stands for, for views.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledPotential {
    /// What it stands for.
    pub kind: PotentialKind,
    /// The forbidden area's or the other piano's name, the visitor's id; `None` for walls and wind.
    pub name: Option<String>,
    /// The potential itself.
    pub potential: Potential,
}

/// The planner's order for one piano.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PianoOrder {
    /// The commanded velocity of O after the safety layer.
    pub body: BodyVelocity,
    /// The same as wheel speeds (eq. B-1), what the piano's Arduino receives.
    pub wheels: WheelSpeeds,
    /// Why it differs from eq. B-3, if it does.
    pub restraint: Restraint,
}

/// A designated visitor.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Designation {
    visitor_id: u32,
    polarity: Polarity,
    until_s: f64,
}

/// The planner's state: the wind run, the shock memories and the designated visitor.
#[derive(Debug, Clone)]
pub struct Planner {
    site: OffroadSite,
    room: Ring,
    forbidden: Vec<Ring>,
    footprint: Footprint,
    /// Metres of wind run since the start (∫ speed dt): the pianos' polarity schedule.
    wind_run_m: f64,
    last_now_s: Option<f64>,
    /// `shock_until_s[i][j]`: pianos i and j repel strongly until then.
    shock_until_s: Vec<Vec<f64>>,
    designation: Option<Designation>,
    in_gust: bool,
}

/// Everything the planner reads at one instant.
#[derive(Debug, Clone, Copy)]
pub struct PlannerInput<'a> {
    /// Seconds, virtual or real.
    pub now_s: f64,
    /// The wind now.
    pub wind: WindSample,
    /// One observation per piano, in the site's order.
    pub pianos: &'a [PianoObservation],
    /// Visitors tracked now.
    pub visitors: &'a [Visitor],
    /// Pairs of pianos that collided since the last step (accelerometer or sim contact).
    pub shocks: &'a [(usize, usize)],
    /// The operator's stop flag.
    pub operator_stop: bool,
    /// Seconds until the next step: the horizon the safety layer checks.
    pub period_s: f64,
}

impl Planner {
    /// A planner for `site`, with the outline the site gives its pianos.
    pub fn new(site: OffroadSite) -> Planner {
        let n = site.pianos.len();
        Planner {
            room: Ring::from(&site.room),
            forbidden: site.forbidden_rings(),
            footprint: site.footprint(),
            site,
            wind_run_m: 0.0,
            last_now_s: None,
            shock_until_s: vec![vec![f64::NEG_INFINITY; n]; n],
            designation: None,
            in_gust: false,
        }
    }

    /// The site.
    pub fn site(&self) -> &OffroadSite {
        &self.site
    }

    /// The pianos' outline.
    pub fn footprint(&self) -> &Footprint {
        &self.footprint
    }

    /// Metres of wind run so far.
    pub fn wind_run_m(&self) -> f64 {
        self.wind_run_m
    }

    /// The polarity of pianos `i` and `j` for each other in ordinary times: it flips every
    /// `piano_flip_wind_run_m` of wind run, each pair with its own phase.
    pub fn pair_polarity(&self, i: usize, j: usize) -> Polarity {
        let phase = 0.37 * (i + j) as f64;
        let period = self.site.behaviour.piano_flip_wind_run_m;
        if ((self.wind_run_m / period + phase).floor() as i64).rem_euclid(2) == 0 {
            Polarity::Attractive
        } else {
            Polarity::Repulsive
        }
    }

    /// The wind's target for piano `index`: downwind of the room's centre, turned by the piano's
    /// offset.
    pub fn wind_target(&self, index: usize, wind: &WindSample) -> Point {
        let behaviour = &self.site.behaviour;
        // The wind comes from `direction` (clockwise from north) and blows the other way.
        let blowing = (behaviour.north_deg - wind.direction
            + 180.0
            + self.site.pianos[index].wind_offset_deg)
            .to_radians();
        self.site.room.centroid()
            + pt(blowing.cos(), blowing.sin()) * behaviour.wind_target_radius_m
    }

    fn advance(&mut self, input: &PlannerInput<'_>) {
        if let Some(last) = self.last_now_s {
            if input.now_s > last {
                self.wind_run_m += input.wind.speed * (input.now_s - last);
            }
        }
        self.last_now_s = Some(input.now_s);
        let behaviour = self.site.behaviour;
        for &(a, b) in input.shocks {
            if a < self.shock_until_s.len() && b < self.shock_until_s.len() && a != b {
                let until = input.now_s + behaviour.shock_duration_s;
                self.shock_until_s[a][b] = until;
                self.shock_until_s[b][a] = until;
            }
        }
        if self.designation.is_some_and(|d| d.until_s <= input.now_s) {
            self.designation = None;
        }
        let gust = input.wind.acceleration > behaviour.gust_acceleration_m_s2;
        if gust && !self.in_gust {
            self.designation = self.designate(input);
        }
        self.in_gust = gust;
    }

    /// The visitor the wind points at: the one whose bearing from the room's centre is closest to
    /// the direction the wind blows to.
    fn designate(&self, input: &PlannerInput<'_>) -> Option<Designation> {
        let behaviour = &self.site.behaviour;
        let blowing = (behaviour.north_deg - input.wind.direction + 180.0).to_radians();
        let centre = self.site.room.centroid();
        let gap = |v: &Visitor| {
            let bearing = (v.position.y - centre.y).atan2(v.position.x - centre.x);
            transhumus_proto::geometry::wrap_pi(bearing - blowing).abs()
        };
        let chosen = input
            .visitors
            .iter()
            .min_by(|a, b| gap(a).total_cmp(&gap(b)).then(a.id.cmp(&b.id)))?;
        Some(Designation {
            visitor_id: chosen.id,
            polarity: if input.wind.speed >= behaviour.visitor_attract_above_m_s {
                Polarity::Attractive
            } else {
                Polarity::Repulsive
            },
            until_s: input.now_s + behaviour.visitor_hold_s,
        })
    }

    /// The id of the visitor a gust designated, while the designation lasts.
    pub fn designated_visitor(&self) -> Option<u32> {
        self.designation.map(|d| d.visitor_id)
    }

    /// The potentials piano `index` sees (eq. B-2's P_i), for eq. B-3 and for the dashboard.
    pub fn potentials_for(&self, index: usize, input: &PlannerInput<'_>) -> Vec<Potential> {
        self.labelled_potentials_for(index, input)
            .into_iter()
            .map(|labelled| labelled.potential)
            .collect()
    }

    /// [`Planner::potentials_for`] with what each potential stands for (same order).
    pub fn labelled_potentials_for(
        &self,
        index: usize,
        input: &PlannerInput<'_>,
    ) -> Vec<LabelledPotential> {
        let behaviour = &self.site.behaviour;
        let label = |kind, name: Option<String>, potential| LabelledPotential {
            kind,
            name,
            potential,
        };
        let mut potentials = vec![label(
            PotentialKind::Wall,
            None,
            Potential {
                shape: SourceShape::Boundary(self.room.clone()),
                strength: behaviour.wall_strength,
                polarity: Polarity::Repulsive,
            },
        )];
        for (area, site_area) in self.forbidden.iter().zip(&self.site.forbidden) {
            potentials.push(label(
                PotentialKind::Forbidden,
                Some(site_area.name.clone()),
                Potential {
                    shape: SourceShape::Area(area.clone()),
                    strength: behaviour.forbidden_strength,
                    polarity: Polarity::Repulsive,
                },
            ));
        }
        potentials.push(label(
            PotentialKind::Wind,
            None,
            Potential {
                shape: SourceShape::Point(self.wind_target(index, &input.wind)),
                strength: behaviour.wind_strength_per_m_s * input.wind.speed,
                polarity: Polarity::Attractive,
            },
        ));
        for (other, observation) in input.pianos.iter().enumerate() {
            if other == index {
                continue;
            }
            let shocked = self
                .shock_until_s
                .get(index)
                .and_then(|row| row.get(other))
                .is_some_and(|until| *until > input.now_s);
            let (strength, polarity) = if shocked {
                (behaviour.shock_strength, Polarity::Repulsive)
            } else {
                (behaviour.piano_strength, self.pair_polarity(index, other))
            };
            potentials.push(label(
                PotentialKind::Piano,
                self.site.pianos.get(other).map(|p| p.name.clone()),
                Potential {
                    shape: SourceShape::Area(self.footprint.outline(&observation.pose).ring),
                    strength,
                    polarity,
                },
            ));
        }
        if let Some(designation) = self.designation {
            if let Some(visitor) = input
                .visitors
                .iter()
                .find(|v| v.id == designation.visitor_id)
            {
                potentials.push(label(
                    PotentialKind::Visitor,
                    Some(visitor.id.to_string()),
                    Potential {
                        shape: SourceShape::Point(visitor.position),
                        strength: behaviour.visitor_strength,
                        polarity: designation.polarity,
                    },
                ));
            }
        }
        potentials
    }

    /// One planning step: updates the state with `input` and returns one order per piano.
    pub fn step(&mut self, input: &PlannerInput<'_>) -> Vec<PianoOrder> {
        self.advance(input);
        let outlines: Vec<Outline> = input
            .pianos
            .iter()
            .map(|o| self.footprint.outline(&o.pose))
            .collect();
        (0..input.pianos.len())
            .map(|index| {
                let desired = slope_command(
                    &self.potentials_for(index, input),
                    &input.pianos[index].pose,
                    &self.site.gains,
                );
                let others: Vec<&Outline> = outlines
                    .iter()
                    .enumerate()
                    .filter(|(other, _)| *other != index)
                    .map(|(_, outline)| outline)
                    .collect();
                let surroundings = Surroundings {
                    room: &self.room,
                    forbidden: self.forbidden.iter().collect(),
                    other_pianos: others,
                    visitors: input.visitors.iter().map(|v| v.position).collect(),
                };
                let (body, restraint) = safe_command(
                    desired,
                    &input.pianos[index],
                    input,
                    &self.footprint,
                    &surroundings,
                    &self.site,
                );
                PianoOrder {
                    body,
                    wheels: self.site.drive.wheel_speeds(body),
                    restraint,
                }
            })
            .collect()
    }
}

/// What a piano must keep clear of.
#[derive(Debug, Clone)]
pub struct Surroundings<'a> {
    /// The walls.
    pub room: &'a Ring,
    /// The forbidden areas.
    pub forbidden: Vec<&'a Ring>,
    /// The other pianos' outlines, site frame.
    pub other_pianos: Vec<&'a Outline>,
    /// The visitors.
    pub visitors: Vec<Point>,
}

/// Clearances of one outline, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearances {
    /// To the walls and the other pianos.
    pub solid: f64,
    /// To the forbidden areas.
    pub forbidden: f64,
    /// To the nearest visitor.
    pub visitor: f64,
}

/// The clearances of `outline` in `surroundings`; values at or above `limits`' slow-down
/// distances are only lower bounds (nothing depends on them beyond that).
pub fn clearances(
    outline: &Outline,
    surroundings: &Surroundings<'_>,
    limits: &SafetyLimits,
) -> Clearances {
    let exact_below = limits.slow_distance_m.max(limits.forbidden_margin_m);
    let walls = inside_clearance_near(surroundings.room, outline, exact_below);
    let pianos = surroundings
        .other_pianos
        .iter()
        .map(|other| outline_clearance_near(outline, other, exact_below))
        .fold(f64::INFINITY, f64::min);
    Clearances {
        solid: walls.min(pianos),
        forbidden: surroundings
            .forbidden
            .iter()
            .map(|area| polygon_clearance_near(outline, area, exact_below))
            .fold(f64::INFINITY, f64::min),
        visitor: surroundings
            .visitors
            .iter()
            .map(|v| point_clearance_near(outline, *v, limits.visitor_slow_distance_m))
            .fold(f64::INFINITY, f64::min),
    }
}

/// Scales `command` down so that no point goes faster than `point_bound` and no wheel faster than
/// the wheel limit.
pub fn bounded(
    command: BodyVelocity,
    tail_tip_distance: f64,
    point_bound: f64,
    site: &OffroadSite,
) -> BodyVelocity {
    let mut factor = 1.0f64;
    let tip = command.point_speed_bound(tail_tip_distance);
    if tip > point_bound {
        factor = factor.min(point_bound / tip);
    }
    let wheels = site.drive.wheel_speeds(command);
    let fastest_wheel = wheels.left.abs().max(wheels.right.abs());
    if fastest_wheel > site.limits.wheel_speed_rad_s {
        factor = factor.min(site.limits.wheel_speed_rad_s / fastest_wheel);
    }
    command.scaled(factor)
}

fn speed_fraction(now: &Clearances, limits: &SafetyLimits) -> f64 {
    let near = (now.solid / limits.slow_distance_m)
        .min(now.forbidden / limits.slow_distance_m)
        .min(now.visitor / limits.visitor_slow_distance_m);
    near.clamp(limits.min_speed_fraction, 1.0)
}

/// The safety layer: operator stop, stale pose, tail-tip and wheel bounds (shrunk near walls,
/// forbidden areas, pianos and visitors), then the first candidate command whose predicted outline
/// after `period_s` keeps the clearances (or improves those already too small); else stop.
pub fn safe_command(
    desired: BodyVelocity,
    observation: &PianoObservation,
    input: &PlannerInput<'_>,
    footprint: &Footprint,
    surroundings: &Surroundings<'_>,
    site: &OffroadSite,
) -> (BodyVelocity, Restraint) {
    let limits = &site.limits;
    if input.operator_stop {
        return (BodyVelocity::ZERO, Restraint::OperatorStop);
    }
    let age = input.now_s - observation.pose_at_s;
    if !(age.is_finite() && age <= limits.pose_max_age_s) {
        return (BodyVelocity::ZERO, Restraint::StalePose);
    }
    let now = clearances(&footprint.outline(&observation.pose), surroundings, limits);
    let point_bound = limits.tail_tip_speed_m_s * speed_fraction(&now, limits);
    let capped = bounded(desired, footprint.tail_tip_distance(), point_bound, site);
    let first_restraint = if capped == desired {
        Restraint::None
    } else {
        Restraint::SpeedBound
    };
    let keeps_clear = |command: &BodyVelocity| {
        let next = observation.pose.advanced(*command, input.period_s);
        let after = clearances(&footprint.outline(&next), surroundings, limits);
        (after.solid >= limits.min_clearance_m || after.solid > now.solid)
            && (after.forbidden >= limits.forbidden_margin_m || after.forbidden > now.forbidden)
    };
    let candidates = [
        capped,
        capped.scaled(0.5),
        capped.scaled(0.2),
        BodyVelocity::new(capped.linear, 0.0),
        BodyVelocity::new(0.0, capped.angular),
        BodyVelocity::new(-capped.linear, 0.0).scaled(0.5),
        BodyVelocity::new(0.0, -capped.angular),
    ];
    for (rank, candidate) in candidates.iter().enumerate() {
        if keeps_clear(candidate) {
            let restraint = if rank == 0 {
                first_restraint
            } else {
                Restraint::Clearance
            };
            return (*candidate, restraint);
        }
    }
    (BodyVelocity::ZERO, Restraint::Blocked)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input<'a>(pianos: &'a [PianoObservation], now_s: f64, stop: bool) -> PlannerInput<'a> {
        PlannerInput {
            now_s,
            wind: WindSample {
                speed: 5.0,
                direction: 0.0,
                acceleration: 0.0,
            },
            pianos,
            visitors: &[],
            shocks: &[],
            operator_stop: stop,
            period_s: 0.5,
        }
    }

    fn start(site: &OffroadSite) -> Vec<PianoObservation> {
        site.pianos
            .iter()
            .map(|p| PianoObservation {
                pose: p.start_pose(),
                pose_at_s: 0.0,
            })
            .collect()
    }

    #[test]
    fn the_tail_tip_bound_holds_and_wheels_match_eq_b1() {
        let mut planner = Planner::new(OffroadSite::abattoirs_2014());
        let pianos = start(planner.site());
        let orders = planner.step(&input(&pianos, 0.0, false));
        let tip = planner.footprint().tail_tip_distance();
        let bound = planner.site().limits.tail_tip_speed_m_s;
        assert!(
            orders.iter().any(|o| o.body != BodyVelocity::ZERO),
            "the wind moves them"
        );
        for order in &orders {
            assert!(order.body.point_speed_bound(tip) <= bound + 1e-12);
            let back = planner.site().drive.body_velocity(order.wheels);
            assert!((back.linear - order.body.linear).abs() < 1e-12);
        }
    }

    #[test]
    fn operator_stop_and_stale_poses_stop_the_pianos() {
        let mut planner = Planner::new(OffroadSite::abattoirs_2014());
        let pianos = start(planner.site());
        for order in planner.step(&input(&pianos, 0.0, true)) {
            assert_eq!(order.body, BodyVelocity::ZERO);
            assert_eq!(order.restraint, Restraint::OperatorStop);
        }
        for order in planner.step(&input(&pianos, 5.0, false)) {
            assert_eq!(order.restraint, Restraint::StalePose);
            assert_eq!(order.wheels, WheelSpeeds::default());
        }
    }

    #[test]
    fn the_speed_bound_shrinks_near_a_visitor() {
        let site = OffroadSite::abattoirs_2014();
        let footprint = Footprint::grand_piano();
        let observation = PianoObservation {
            pose: Pose::new(10.0, 6.0, 0.0),
            pose_at_s: 0.0,
        };
        let outlines = [];
        let room = Ring::from(&site.room);
        let far = Surroundings {
            room: &room,
            forbidden: vec![],
            other_pianos: outlines.to_vec(),
            visitors: vec![],
        };
        let near = Surroundings {
            visitors: vec![pt(10.0, 4.85)],
            ..far.clone()
        };
        let pianos = [observation];
        let input = input(&pianos, 0.0, false);
        let desired = BodyVelocity::new(1.0, 0.0);
        let (free, _) = safe_command(desired, &observation, &input, &footprint, &far, &site);
        let (slow, _) = safe_command(desired, &observation, &input, &footprint, &near, &site);
        assert!((free.linear - site.limits.tail_tip_speed_m_s).abs() < 1e-12);
        // The visitor is 0.4 m from the treble side: fraction 0.4/1.5.
        assert!((slow.linear - site.limits.tail_tip_speed_m_s * 0.4 / 1.5).abs() < 1e-9);
    }

    #[test]
    fn a_command_into_the_staircase_is_refused() {
        let site = OffroadSite::abattoirs_2014();
        let footprint = Footprint::grand_piano();
        // Tail (x = 2.08 in the piano frame) 0.305 m from the staircase (x = 23), heading east.
        let observation = PianoObservation {
            pose: Pose::new(20.615, 13.0, 0.0),
            pose_at_s: 0.0,
        };
        let room = Ring::from(&site.room);
        let stairs: Vec<Ring> = site.forbidden_rings();
        let surroundings = Surroundings {
            room: &room,
            forbidden: stairs.iter().collect(),
            other_pianos: vec![],
            visitors: vec![],
        };
        let pianos = [observation];
        let input = input(&pianos, 0.0, false);
        let (body, restraint) = safe_command(
            BodyVelocity::new(1.0, 0.0),
            &observation,
            &input,
            &footprint,
            &surroundings,
            &site,
        );
        assert_eq!(restraint, Restraint::Clearance);
        assert!(body.linear <= 0.0, "{body:?}");
    }

    #[test]
    fn a_shock_makes_two_pianos_strong_repulsors_for_a_while() {
        let mut planner = Planner::new(OffroadSite::abattoirs_2014());
        let pianos = start(planner.site());
        let mut shocked = input(&pianos, 0.0, false);
        shocked.shocks = &[(0, 1)];
        planner.step(&shocked);
        let during = planner.potentials_for(0, &input(&pianos, 10.0, false));
        assert!(during
            .iter()
            .any(|p| p.strength == 40.0 && p.polarity == Polarity::Repulsive));
        let after = planner.potentials_for(0, &input(&pianos, 100.0, false));
        assert!(!after.iter().any(|p| p.strength == 40.0));
    }

    #[test]
    fn a_gust_designates_the_visitor_downwind() {
        let mut planner = Planner::new(OffroadSite::abattoirs_2014());
        let pianos = start(planner.site());
        let centre = planner.site().room.centroid();
        // Wind from the north (0°) blows south (−y with north = +y).
        let visitors = [
            Visitor {
                id: 1,
                position: centre + pt(0.0, 3.0),
            },
            Visitor {
                id: 2,
                position: centre + pt(0.5, -3.0),
            },
        ];
        let mut gust = input(&pianos, 0.0, false);
        gust.visitors = &visitors;
        gust.wind.acceleration = 2.0;
        planner.step(&gust);
        let potentials = planner.potentials_for(0, &gust);
        let designated = potentials.last().expect("some potentials");
        assert_eq!(planner.designated_visitor(), Some(2));
        let labelled = planner.labelled_potentials_for(0, &gust);
        assert_eq!(
            labelled
                .iter()
                .map(|l| l.potential.clone())
                .collect::<Vec<_>>(),
            potentials
        );
        let kinds: Vec<&str> = labelled.iter().map(|l| l.kind.as_str()).collect();
        assert_eq!(
            kinds,
            ["wall", "forbidden", "wind", "piano", "piano", "visitor"]
        );
        assert_eq!(labelled[1].name.as_deref(), Some("staircase"));
        assert_eq!(labelled[3].name.as_deref(), Some("erard"));
        assert_eq!(labelled[5].name.as_deref(), Some("2"));
        assert_eq!(Restraint::StalePose.as_str(), "stale_pose");
        assert_eq!(designated.shape, SourceShape::Point(visitors[1].position));
        assert_eq!(
            designated.polarity,
            Polarity::Attractive,
            "5 m/s ≥ 4 m/s attracts"
        );
    }
}
