//! Simulated visitors: what the ceiling cameras of an *offroad* room would track.
//!
//! Pure: each visitor is a deterministic walker, a function of simulated time
//! ([`transhumus_piano_model::visitor_position`], the loops the offline simulator uses), so a run is
//! reproducible and the planner sees the same people in `offroad` and in the live mesh.

use transhumus_piano_model::visitor_position;
use transhumus_proto::footprint::Ring;
use transhumus_proto::geometry::Point;
use transhumus_proto::room::{VisitorPoint, Visitors};
use transhumus_proto::site::OffroadSite;
use transhumus_proto::{Patch, Timestamp};

/// Visitors simulated on an offroad site when `--visitors` is not given.
pub const DEFAULT_VISITORS: usize = 4;

/// `count` deterministic walkers in a room.
#[derive(Debug, Clone)]
pub struct VisitorWalk {
    count: usize,
    room: Ring,
    forbidden: Vec<Ring>,
}

impl VisitorWalk {
    /// `count` walkers in the room of `site`.
    pub fn new(site: &OffroadSite, count: usize) -> VisitorWalk {
        VisitorWalk {
            count,
            room: Ring::from(&site.room),
            forbidden: site.forbidden_rings(),
        }
    }

    /// How many walkers.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Whether a person may stand at `p`: in the room and out of every forbidden area.
    pub fn allowed(&self, p: Point) -> bool {
        self.room.contains(p) && !self.forbidden.iter().any(|area| area.contains(p))
    }

    /// Where the walkers are at `at_s` simulated seconds. A walker whose loop would leave the room or
    /// enter a forbidden area (a site the loops were not drawn for) is left out while it is there,
    /// as a camera would lose it.
    pub fn points(&self, at_s: f64) -> Vec<VisitorPoint> {
        (0..self.count)
            .map(|i| visitor_position(i, at_s))
            .filter(|(_, position)| self.allowed(*position))
            .map(|(id, position)| VisitorPoint {
                id,
                x: position.x,
                y: position.y,
            })
            .collect()
    }

    /// The room patch `{"visitors": {"at", "points"}}` for `at_s` simulated seconds, stamped `now`.
    pub fn patch(&self, at_s: f64, now: Timestamp) -> Patch {
        let visitors = Visitors {
            at: now,
            points: self.points(at_s),
        };
        Patch::new().with_json(
            "visitors",
            serde_json::to_value(visitors).unwrap_or_default(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::room::RoomState;
    use transhumus_proto::site::Site as ProtoSite;

    fn site() -> OffroadSite {
        OffroadSite::from_site(&ProtoSite::load("abattoirs-2014").expect("built in"))
            .expect("offroad site")
    }

    #[test]
    fn walkers_stay_in_the_room_and_out_of_the_staircase() {
        let walk = VisitorWalk::new(&site(), 12);
        for step in 0..20_000 {
            let t = step as f64 * 3.7;
            let points = walk.points(t);
            assert_eq!(
                points.len(),
                12,
                "nobody is ever dropped on abattoirs at {t} s"
            );
            for p in &points {
                assert!(walk.allowed(transhumus_proto::geometry::pt(p.x, p.y)));
                // The staircase is x ∈ [23, 30], y ∈ [12, 16]; the room's south part is y < 12.
                assert!(p.y < 12.0 && p.x > 0.0 && p.x < 30.0 && p.y > 0.0, "{p:?}");
            }
        }
        let ids: Vec<u32> = walk.points(0.0).iter().map(|p| p.id).collect();
        assert_eq!(ids, (1..=12).collect::<Vec<_>>());
    }

    #[test]
    fn walkers_move_deterministically_and_make_a_valid_room_patch() {
        let walk = VisitorWalk::new(&site(), DEFAULT_VISITORS);
        let (a, b) = (walk.points(100.0), walk.points(110.0));
        assert_eq!(a, walk.points(100.0));
        assert!(a
            .iter()
            .zip(&b)
            .all(|(p, q)| p.id == q.id && ((p.x - q.x).abs() + (p.y - q.y).abs()) > 0.01));
        let patch = walk.patch(100.0, Timestamp::EPOCH);
        let mut room = RoomState::default();
        room.apply(&patch.0).expect("a valid room patch");
        assert_eq!(room.visitors.expect("visitors").points, a);
        assert!(VisitorWalk::new(&site(), 0).points(5.0).is_empty());
    }
}
