//! The planner's orders as bus patches: `wheels`, `drive`, `orders_at`, `restraint`, `status`.

use transhumus_proto::diff_drive::BodyVelocity;

use transhumus_offroad::planner::{PianoOrder, Restraint};
use transhumus_proto::diff_drive::WheelSpeeds;
use transhumus_proto::{Patch, Timestamp};

/// Replaces the order of every piano whose operator `stop` is set by a zero order with restraint
/// `operator_stop` (the others keep theirs).
pub fn apply_stops(orders: &mut [PianoOrder], stops: &[bool]) {
    for (order, _) in orders.iter_mut().zip(stops).filter(|(_, stop)| **stop) {
        *order = PianoOrder {
            body: BodyVelocity::ZERO,
            wheels: WheelSpeeds::default(),
            restraint: Restraint::OperatorStop,
        };
    }
}

/// An operator-readable line for the dashboard's `status` column.
pub fn status_line(order: &PianoOrder) -> String {
    let motion = format!(
        "v {:.3} m/s, ω {:.3} rad/s",
        order.body.linear, order.body.angular
    );
    match order.restraint {
        Restraint::None if order.body == BodyVelocity::ZERO => {
            "offroad: at rest (the field is flat here)".to_owned()
        }
        Restraint::None => format!("offroad: rolling, {motion}"),
        Restraint::SpeedBound => format!("offroad: rolling, {motion} (speed bound)"),
        Restraint::Clearance => format!("offroad: {motion}, keeping clear of a contact"),
        Restraint::Blocked => "offroad: stopped, every command would break a clearance".to_owned(),
        Restraint::StalePose => "offroad: stopped, no fresh pose from the cameras".to_owned(),
        Restraint::OperatorStop => "offroad: stopped by the operator".to_owned(),
    }
}

/// The patch for one piano: its order, when it was computed (`at`, this service's clock), why it
/// is smaller than eq. B-3 asked, if it is, and (when `status`) the [`status_line`].
pub fn order_patch(order: &PianoOrder, at: Timestamp, status: bool) -> Patch {
    let mut patch = Patch::new()
        .wheels([order.wheels.left, order.wheels.right])
        .drive([order.body.linear, order.body.angular])
        .orders_at(at)
        .restraint(order.restraint.as_str().to_owned());
    if status {
        patch = patch.status(status_line(order));
    }
    patch
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use transhumus_proto::site::OffroadSite;

    #[test]
    fn stops_zero_only_the_stopped_pianos() {
        let drive = OffroadSite::abattoirs_2014().drive;
        let moving = |v: f64| {
            let body = BodyVelocity::new(v, 0.05);
            PianoOrder {
                body,
                wheels: drive.wheel_speeds(body),
                restraint: Restraint::SpeedBound,
            }
        };
        let mut orders = vec![moving(0.1), moving(0.2), moving(0.3)];
        apply_stops(&mut orders, &[false, true, false]);
        assert_eq!(orders[0], moving(0.1));
        assert_eq!(orders[1].restraint, Restraint::OperatorStop);
        assert_eq!(orders[1].wheels, WheelSpeeds::default());
        assert_eq!(orders[1].body, BodyVelocity::ZERO);
        assert_eq!(orders[2], moving(0.3));
    }

    #[test]
    fn the_patch_carries_the_wire_fields() {
        let drive = OffroadSite::abattoirs_2014().drive;
        let body = BodyVelocity::new(0.2, 0.1);
        let order = PianoOrder {
            body,
            wheels: drive.wheel_speeds(body),
            restraint: Restraint::None,
        };
        let at = Timestamp::parse("2014-06-01 10:00:00.500000").expect("literal");
        assert!(!order_patch(&order, at, false).0.contains_key("status"));
        let patch = order_patch(&order, at, true);
        // Eq. B-1 inverted with r = 0.1, l = 1.5: ω_l = (0.2 − 0.075)/0.1, ω_r = (0.2 + 0.075)/0.1.
        let wheels = patch.0["wheels"].as_array().expect("wheels");
        assert!((wheels[0].as_f64().expect("l") - 1.25).abs() < 1e-12);
        assert!((wheels[1].as_f64().expect("r") - 2.75).abs() < 1e-12);
        assert_eq!(patch.0["drive"], json!([0.2, 0.1]));
        assert_eq!(patch.0["orders_at"], json!("2014-06-01 10:00:00.500000"));
        assert_eq!(patch.0["restraint"], json!("none"));
        assert!(patch.0["status"]
            .as_str()
            .is_some_and(|s| s.contains("rolling")));
        // The trajectory accepts it.
        let mut state = transhumus_proto::AgvState::new(21);
        state.apply(&patch.0).expect("valid patch");
        assert_eq!(state.restraint.as_deref(), Some("none"));
    }
}
