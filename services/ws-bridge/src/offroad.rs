//! The *offroad* part of a site, as the page draws it.
//!
//! A site with an `[offroad]` table (abattoirs-2014) has no zones and no trees: a room, forbidden
//! areas and pianos. The table was typed and checked once when the site was read
//! ([`OffroadSite`]); [`site_view`] only reshapes it into the JSON of the site message (`offroad`
//! key): the room polygon, the forbidden areas, the pianos with their start poses in radians, the
//! direction of north and the pianos' outline in their own frame. Pure functions, no I/O.

use serde_json::{json, Value};
use transhumus_proto::site::{OffroadSite, Site};
use transhumus_proto::wire::HostId;

/// The site message's `offroad` object.
///
/// ```json
/// {"room": [[x, y], ...], "forbidden": [{"name", "polygon"}], "north_deg": 90,
///  "pianos": [{"host", "name", "start": [x, y, a_rad], "wind_offset_deg"}],
///  "outline": [[x, y], ...] (piano frame: O at the keyboard's middle, +x to the tail)}
/// ```
pub fn site_view(offroad: &OffroadSite) -> Value {
    let forbidden: Vec<Value> = offroad
        .forbidden
        .iter()
        .map(|area| json!({"name": area.name, "polygon": area.outline}))
        .collect();
    let pianos: Vec<Value> = offroad
        .pianos
        .iter()
        .map(|piano| {
            let start = piano.start_pose();
            json!({
                "host": piano.host,
                "name": piano.name,
                "start": [start.x, start.y, start.heading],
                "wind_offset_deg": piano.wind_offset_deg,
            })
        })
        .collect();
    json!({
        "room": offroad.room,
        "forbidden": forbidden,
        "north_deg": offroad.behaviour.north_deg,
        "pianos": pianos,
        "outline": offroad.outline,
    })
}

/// The name of piano `host` (`None` for a tree or an unknown host).
pub fn piano_name(site: &Site, host: HostId) -> Option<String> {
    site.offroad.as_ref()?.piano_name(host).map(str::to_owned)
}

/// Whether `host` is one of the site's pianos (driven by `offroad-service`, not by the trajectory).
pub fn is_piano(site: &Site, host: HostId) -> bool {
    site.piano_hosts().contains(&host)
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::footprint::GRAND_PIANO_OUTLINE;

    #[test]
    fn the_abattoirs_room_forbidden_area_pianos_and_outline() {
        let site = Site::load("abattoirs-2014").expect("built-in site");
        let view = site_view(site.offroad.as_ref().expect("offroad"));
        assert_eq!(view["room"].as_array().map(Vec::len), Some(6));
        assert_eq!(view["room"][1], json!([30.0, 0.0]));
        assert_eq!(view["forbidden"][0]["name"], "staircase");
        assert_eq!(
            view["forbidden"][0]["polygon"].as_array().map(Vec::len),
            Some(4)
        );
        assert_eq!(view["north_deg"], 90.0);
        let hosts: Vec<u64> = view["pianos"]
            .as_array()
            .expect("pianos")
            .iter()
            .filter_map(|p| p["host"].as_u64())
            .collect();
        assert_eq!(hosts, vec![21, 22, 23]);
        assert_eq!(view["pianos"][1]["name"], "erard");
        let start = &view["pianos"][1]["start"];
        assert_eq!(
            (start[0].as_f64(), start[1].as_f64()),
            (Some(15.0), Some(8.0))
        );
        assert!((start[2].as_f64().expect("a") - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // The outline the planner and the simulator use, not a copy.
        assert_eq!(view["outline"], json!(GRAND_PIANO_OUTLINE));
        assert_eq!(piano_name(&site, 23).as_deref(), Some("gaveau"));
        assert_eq!(piano_name(&site, 2), None);
        assert!(is_piano(&site, 21) && !is_piano(&site, 2));
        let venice = Site::load("venice-2015").expect("venice");
        assert!(venice.offroad.is_none());
        assert!(!is_piano(&venice, 2));
    }
}
