//! The one simulated *offroad* piano (thesis chapter B): two driven wheels, the site's outline,
//! solid walls and solid neighbours, a staircase that is a hole in the floor, and an accelerometer
//! that counts shocks. The live simulator (`transhumus-sim`, which adds the bus's orders and
//! watchdog) and the planner's virtual-time simulation (`transhumus-offroad`'s `simulate`) both
//! move their pianos with this model, so a motion seen offline is the motion seen on the bus.
//!
//! Pure: wheel speeds and a simulated time step go in; poses, shocks, falls and solid stops come
//! out. No clock, no socket, no randomness.
//!
//! # One step of one piano ([`PianoBodies::drive`])
//! 1. **Wheels.** With a [`PianoBodies::with_wheel_accel`] limit each wheel's speed moves towards
//!    its target at that many rad/s² (sub-steps of [`ACCEL_SUBSTEP_S`], mean wheel speeds per
//!    sub-step); without one (the default) the wheels follow their targets at once.
//! 2. **Motion.** Eq. B-1 ([`DriveGeometry::body_velocity`]) gives v and ω; the pose follows the
//!    exact arc ([`Pose::advanced`]). The motion is cut into equal sub-steps in which no point of
//!    the piano moves more than [`MAX_TRAVEL_M`], so a fast piano cannot tunnel through a wall.
//! 3. **Solids.** A sub-step that would bring the outline closer than [`SOLID_GAP_M`] to the
//!    room's walls or to another piano is cut to the largest fraction that keeps that gap
//!    (bisection): the piano stops at the wall, and the step counts as a *solid stop* (the planner's
//!    safety layer should never let that happen). Pianos move one after the other, each against the
//!    others' newest poses, so two outlines never overlap.
//! 4. **The staircase** (every `[[offroad.forbidden]]` area) is *not* solid: an outline that
//!    overlaps it has fallen; the piano stays there for good.
//! 5. **Shocks** (counted at the end of [`PianoBodies::step`]). A contact starts when the outline comes within
//!    [`CONTACT_GAP_M`] of a wall or of another piano (both pianos count it), and ends when it is
//!    [`CONTACT_RELEASE_M`] away again; each start adds one to the piano's shocks.

use transhumus_proto::diff_drive::{DriveGeometry, WheelSpeeds};
use transhumus_proto::footprint::{
    inside_clearance_near, outline_clearance_near, polygon_clearance_near, Footprint, Outline, Ring,
};
use transhumus_proto::geometry::{pt, Point, Pose};
use transhumus_proto::site::OffroadSite;
use transhumus_proto::HostId;

/// Two outlines (or an outline and a wall) closer than this are in contact (a shock), metres.
pub const CONTACT_GAP_M: f64 = 0.05;

/// The outline never comes closer than this to a wall or another piano, metres (the solids).
pub const SOLID_GAP_M: f64 = 0.005;

/// A contact ends when the outline is this far again, metres (hysteresis: a piano hovering at
/// [`CONTACT_GAP_M`] does not count a shock per period).
pub const CONTACT_RELEASE_M: f64 = CONTACT_GAP_M + 0.025;

/// No point of a piano moves more than this in one motion sub-step, metres.
pub const MAX_TRAVEL_M: f64 = 0.1;

/// Sub-step while a wheel accelerates, simulated seconds.
pub const ACCEL_SUBSTEP_S: f64 = 0.02;

/// Bisection rounds when a sub-step is cut at a wall (2⁻¹⁶ of the sub-step).
const BISECTION_ROUNDS: u32 = 16;

/// A cut sub-step moving no point more than this is not applied, metres: a piano pressed against a
/// wall stays exactly where it is instead of creeping by micrometres.
const MIN_CUT_MOVE_M: f64 = 1e-4;

/// Something that happened during a step.
#[derive(Debug, Clone, PartialEq)]
pub enum PianoEvent {
    /// A piano's outline came within [`CONTACT_GAP_M`] of a wall.
    WallShock {
        /// The piano.
        host: HostId,
    },
    /// Two pianos came within [`CONTACT_GAP_M`] of each other.
    PianoShock {
        /// One piano.
        a: HostId,
        /// The other.
        b: HostId,
    },
    /// A piano's outline entered a forbidden area (must never happen).
    Fell {
        /// The piano.
        host: HostId,
        /// The area's name.
        area: String,
    },
}

/// Why a set of pianos cannot be built as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PianoError {
    /// A requested host is not a piano of the site.
    #[error("host {host} is not a piano of site {site} (its pianos are {known:?})")]
    UnknownPiano {
        /// The host asked for.
        host: HostId,
        /// The site.
        site: String,
        /// Its pianos.
        known: Vec<HostId>,
    },
    /// The acceleration limit is not a finite number > 0.
    #[error("wheel acceleration must be a finite number of rad/s² > 0, got {0}")]
    BadAccel(f64),
}

/// One simulated piano.
#[derive(Debug, Clone, PartialEq)]
pub struct PianoBody {
    /// Its host id.
    pub host: HostId,
    /// Its site name.
    pub name: String,
    /// Pose of O, site frame.
    pub pose: Pose,
    /// The wheels' actual speeds, rad/s.
    pub wheels: WheelSpeeds,
    /// Shocks felt since start.
    pub shocks: u32,
    /// Steps in which a wall or another piano had to stop it ([`SOLID_GAP_M`]).
    pub solid_stops: u32,
    /// The forbidden area it fell into, if it did (it stays there).
    pub fell_into: Option<String>,
    wall_contact: bool,
}

/// Every simulated piano of an offroad site, in site order.
#[derive(Debug, Clone)]
pub struct PianoBodies {
    drive: DriveGeometry,
    footprint: Footprint,
    room: Ring,
    forbidden: Vec<(String, Ring)>,
    pianos: Vec<PianoBody>,
    /// `pair_contact[a][b]` for a < b: the two are in contact.
    pair_contact: Vec<Vec<bool>>,
    wheel_accel: Option<f64>,
}

fn approach(from: f64, to: f64, max_change: f64) -> f64 {
    from + (to - from).clamp(-max_change, max_change)
}

impl PianoBodies {
    /// The pianos `hosts` of `site` (all of them when empty) at their start poses, wheels still.
    pub fn new(site: &OffroadSite, hosts: &[HostId]) -> Result<PianoBodies, PianoError> {
        let known = site.hosts();
        if let Some(&host) = hosts.iter().find(|h| !known.contains(h)) {
            return Err(PianoError::UnknownPiano {
                host,
                site: site.name.clone(),
                known,
            });
        }
        let pianos: Vec<PianoBody> = site
            .pianos
            .iter()
            .filter(|p| hosts.is_empty() || hosts.contains(&p.host))
            .map(|p| PianoBody {
                host: p.host,
                name: p.name.clone(),
                pose: p.start_pose(),
                wheels: WheelSpeeds::default(),
                shocks: 0,
                solid_stops: 0,
                fell_into: None,
                wall_contact: false,
            })
            .collect();
        let n = pianos.len();
        Ok(PianoBodies {
            drive: site.drive,
            footprint: site.footprint(),
            room: Ring::from(&site.room),
            forbidden: site
                .forbidden
                .iter()
                .map(|a| (a.name.clone(), Ring::from(&a.outline)))
                .collect(),
            pianos,
            pair_contact: vec![vec![false; n]; n],
            wheel_accel: None,
        })
    }

    /// The same pianos with each wheel's speed changing by at most `rad_s2` rad/s per second.
    pub fn with_wheel_accel(mut self, rad_s2: f64) -> Result<PianoBodies, PianoError> {
        if !(rad_s2.is_finite() && rad_s2 > 0.0) {
            return Err(PianoError::BadAccel(rad_s2));
        }
        self.wheel_accel = Some(rad_s2);
        Ok(self)
    }

    /// The pianos, in site order.
    pub fn pianos(&self) -> &[PianoBody] {
        &self.pianos
    }

    /// Puts a piano somewhere else (tests, and a batch run's own start); wheels still.
    pub fn place(&mut self, host: HostId, pose: Pose) {
        if let Some(piano) = self.pianos.iter_mut().find(|p| p.host == host) {
            piano.pose = pose;
            piano.wheels = WheelSpeeds::default();
        }
    }

    /// The outline of a piano at `pose`, site frame.
    pub fn outline(&self, pose: &Pose) -> Outline {
        self.footprint.outline(pose)
    }

    /// How far the outline at `pose` stays inside the room, metres (0 when it is not inside).
    pub fn wall_clearance(&self, pose: &Pose) -> f64 {
        inside_clearance_near(&self.room, &self.outline(pose), f64::INFINITY)
    }

    /// Whether pianos `a` and `b` (indices, site order) are in contact now.
    pub fn in_contact(&self, a: usize, b: usize) -> bool {
        let (a, b) = (a.min(b), a.max(b));
        self.pair_contact
            .get(a)
            .and_then(|row| row.get(b))
            .copied()
            .unwrap_or(false)
    }

    /// Drives every piano towards its `targets` (site order; a missing one is still) for `dt`
    /// simulated seconds, one after the other, then counts the contacts. Returns what happened.
    pub fn step(&mut self, targets: &[WheelSpeeds], dt: f64) -> Vec<PianoEvent> {
        let mut events = Vec::new();
        for index in 0..self.pianos.len() {
            let target = targets.get(index).copied().unwrap_or_default();
            if let Some(area) = self.drive(index, target, dt) {
                events.push(PianoEvent::Fell {
                    host: self.pianos[index].host,
                    area,
                });
            }
        }
        self.count_contacts(&mut events);
        events
    }

    /// Moves piano `index` towards `target` wheels for `dt` simulated seconds (a fallen piano's
    /// wheels stop); the forbidden area it fell into during this step, if any.
    pub fn drive(&mut self, index: usize, target: WheelSpeeds, dt: f64) -> Option<String> {
        let dt = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
        if self.pianos[index].fell_into.is_some() {
            self.pianos[index].wheels = WheelSpeeds::default();
            return None;
        }
        let mut stopped = false;
        let tip = self.footprint.tail_tip_distance();
        let mut remaining = dt;
        while remaining > 1e-12 {
            let wheels = self.pianos[index].wheels;
            let ramping = self.wheel_accel.is_some() && wheels != target;
            let fastest = self
                .drive
                .body_velocity(wheels)
                .point_speed_bound(tip)
                .max(self.drive.body_velocity(target).point_speed_bound(tip));
            let mut longest = if ramping {
                ACCEL_SUBSTEP_S
            } else {
                f64::INFINITY
            };
            if fastest > 0.0 {
                longest = longest.min(MAX_TRAVEL_M / fastest);
            }
            // Equal sub-steps: no sliver of a sub-step left at the end to creep into a wall's slack.
            let h = remaining / (remaining / longest).ceil().max(1.0);
            let (next, mean) = match self.wheel_accel {
                Some(accel) if ramping => {
                    let next = WheelSpeeds {
                        left: approach(wheels.left, target.left, accel * h),
                        right: approach(wheels.right, target.right, accel * h),
                    };
                    let mean = WheelSpeeds {
                        left: (wheels.left + next.left) / 2.0,
                        right: (wheels.right + next.right) / 2.0,
                    };
                    (next, mean)
                }
                _ => (target, target),
            };
            self.pianos[index].wheels = next;
            remaining -= h;
            let body = self.drive.body_velocity(mean);
            if body.linear == 0.0 && body.angular == 0.0 {
                continue;
            }
            let from = self.pianos[index].pose;
            let travel = body.point_speed_bound(tip) * h;
            let (to, cut) = self.solid_move(index, &from, travel, |f| from.advanced(body, f * h));
            stopped |= cut;
            self.pianos[index].pose = to;
            let outline = self.footprint.outline(&to);
            if let Some((name, _)) = self
                .forbidden
                .iter()
                .find(|(_, area)| polygon_clearance_near(&outline, area, SOLID_GAP_M) <= 0.0)
            {
                let piano = &mut self.pianos[index];
                piano.fell_into = Some(name.clone());
                piano.wheels = WheelSpeeds::default();
                piano.solid_stops += u32::from(stopped);
                return Some(name.clone());
            }
        }
        self.pianos[index].solid_stops += u32::from(stopped);
        None
    }

    /// The smallest clearance of the outline at `pose` to the walls and the other pianos, where
    /// values at or above `exact_below` may be replaced by a lower bound still ≥ `exact_below`.
    fn margin(&self, index: usize, pose: &Pose, exact_below: f64) -> f64 {
        let outline = self.footprint.outline(pose);
        let mut margin = inside_clearance_near(&self.room, &outline, exact_below);
        for (other, piano) in self.pianos.iter().enumerate() {
            if other != index && margin > 0.0 {
                let theirs = self.footprint.outline(&piano.pose);
                margin = margin.min(outline_clearance_near(&outline, &theirs, exact_below));
            }
        }
        margin
    }

    /// The pose `at(f)` for the largest fraction f ∈ [0, 1] that keeps [`SOLID_GAP_M`] (all of the
    /// motion when it is clear; none when the cut motion would move no point more than
    /// [`MIN_CUT_MOVE_M`], `travel` being the most any point moves in all of it). A piano already
    /// closer than that (placed there) may move as long as it does not get closer still. The flag
    /// says whether the motion was cut.
    fn solid_move(
        &self,
        index: usize,
        from: &Pose,
        travel: f64,
        at: impl Fn(f64) -> Pose,
    ) -> (Pose, bool) {
        let full = at(1.0);
        let start = self.margin(index, from, SOLID_GAP_M);
        if start < SOLID_GAP_M {
            let exact = self.margin(index, from, f64::INFINITY);
            return if self.margin(index, &full, f64::INFINITY) >= exact {
                (full, false)
            } else {
                (*from, true)
            };
        }
        if self.margin(index, &full, SOLID_GAP_M) >= SOLID_GAP_M {
            return (full, false);
        }
        let (mut clear, mut blocked) = (0.0, 1.0);
        for _ in 0..BISECTION_ROUNDS {
            let middle = (clear + blocked) / 2.0;
            if self.margin(index, &at(middle), SOLID_GAP_M) >= SOLID_GAP_M {
                clear = middle;
            } else {
                blocked = middle;
            }
        }
        if clear * travel < MIN_CUT_MOVE_M {
            (*from, true)
        } else {
            (at(clear), true)
        }
    }

    /// Starts and ends of contacts after a step: each start is one shock.
    fn count_contacts(&mut self, events: &mut Vec<PianoEvent>) {
        let outlines: Vec<Outline> = self
            .pianos
            .iter()
            .map(|p| self.footprint.outline(&p.pose))
            .collect();
        for (piano, outline) in self.pianos.iter_mut().zip(&outlines) {
            let walls = inside_clearance_near(&self.room, outline, CONTACT_RELEASE_M);
            if !piano.wall_contact && walls < CONTACT_GAP_M {
                piano.wall_contact = true;
                piano.shocks += 1;
                events.push(PianoEvent::WallShock { host: piano.host });
            } else if piano.wall_contact && walls >= CONTACT_RELEASE_M {
                piano.wall_contact = false;
            }
        }
        for a in 0..outlines.len() {
            for b in (a + 1)..outlines.len() {
                let gap = outline_clearance_near(&outlines[a], &outlines[b], CONTACT_RELEASE_M);
                let touching = self.pair_contact[a][b];
                if !touching && gap < CONTACT_GAP_M {
                    self.pair_contact[a][b] = true;
                    self.pianos[a].shocks += 1;
                    self.pianos[b].shocks += 1;
                    events.push(PianoEvent::PianoShock {
                        a: self.pianos[a].host,
                        b: self.pianos[b].host,
                    });
                } else if touching && gap >= CONTACT_RELEASE_M {
                    self.pair_contact[a][b] = false;
                }
            }
        }
    }
}

/// Where simulated visitor `index` (ids from 1) is at `at_s` simulated seconds: a Lissajous loop,
/// a pure function of time that stays in the southern part of `abattoirs-2014` (never in the
/// staircase). The planner's offline simulation and the live simulator walk the same people.
pub fn visitor_position(index: usize, at_s: f64) -> (u32, Point) {
    let k = index as f64;
    let (cx, cy) = (6.0 + 5.5 * k % 18.0, 5.0 + (k * 1.3) % 3.0);
    let phase = k * 1.7;
    (
        index as u32 + 1,
        pt(
            cx + 4.0 * (at_s / (90.0 + 13.0 * k) + phase).sin(),
            cy + 3.0 * (at_s / (70.0 + 7.0 * k) + 2.0 * phase).cos(),
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn bodies(hosts: &[HostId]) -> PianoBodies {
        PianoBodies::new(&OffroadSite::abattoirs_2014(), hosts).expect("pianos of the site")
    }

    /// Both wheels at `rad_s` for `seconds`, in steps of `dt`; the events.
    fn run(bodies: &mut PianoBodies, rad_s: f64, seconds: f64, dt: f64) -> Vec<PianoEvent> {
        let n = bodies.pianos().len();
        let wheels = WheelSpeeds {
            left: rad_s,
            right: rad_s,
        };
        let mut events = Vec::new();
        for _ in 0..(seconds / dt).round() as usize {
            events.extend(bodies.step(&vec![wheels; n], dt));
        }
        events
    }

    #[test]
    fn a_wall_stops_the_piano_counts_one_shock_and_solid_stops() {
        let mut world = bodies(&[21]);
        // Facing south 3 m from the south wall: the tail (2.08 m long) reaches it.
        world.place(21, Pose::new(5.0, 3.0, -FRAC_PI_2));
        let events = run(&mut world, 2.0, 20.0, 0.5);
        let piano = &world.pianos()[0];
        let clearance = world.wall_clearance(&piano.pose);
        assert!(
            (SOLID_GAP_M - 1e-6..SOLID_GAP_M + 0.001).contains(&clearance),
            "stopped at the wall: {clearance}"
        );
        assert_eq!(events, vec![PianoEvent::WallShock { host: 21 }]);
        assert_eq!(piano.shocks, 1);
        assert!(piano.solid_stops > 0, "the wall had to stop it");
        assert_eq!(piano.fell_into, None);
    }

    #[test]
    fn the_staircase_is_a_hole_the_piano_stays_in() {
        let mut world = bodies(&[21]);
        world.place(21, Pose::new(26.0, 9.0, FRAC_PI_2));
        let events = run(&mut world, 2.0, 20.0, 0.5);
        assert!(events.contains(&PianoEvent::Fell {
            host: 21,
            area: "staircase".into()
        }));
        let fallen = world.pianos()[0].clone();
        assert_eq!(fallen.fell_into.as_deref(), Some("staircase"));
        run(&mut world, 2.0, 5.0, 0.5);
        assert_eq!(
            world.pianos()[0].pose,
            fallen.pose,
            "it stays where it fell"
        );
        assert_eq!(world.pianos()[0].wheels, WheelSpeeds::default());
    }

    #[test]
    fn unknown_hosts_and_bad_accelerations_are_refused() {
        let site = OffroadSite::abattoirs_2014();
        assert!(matches!(
            PianoBodies::new(&site, &[2]),
            Err(PianoError::UnknownPiano { host: 2, .. })
        ));
        assert!(bodies(&[]).with_wheel_accel(f64::NAN).is_err());
        assert_eq!(bodies(&[]).pianos().len(), 3);
    }

    #[test]
    fn visitors_walk_the_room_away_from_the_staircase() {
        let site = OffroadSite::abattoirs_2014();
        let room = site.room.clone();
        let stairs = site.forbidden[0].outline.clone();
        for index in 0..4 {
            for step in 0..600 {
                let (id, p) = visitor_position(index, step as f64 * 10.0);
                assert_eq!(id, index as u32 + 1);
                assert!(room.contains(p) && !stairs.contains(p), "{index} at {p:?}");
            }
        }
    }
}
