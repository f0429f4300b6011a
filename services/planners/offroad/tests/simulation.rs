//! Ten simulated hours of gusty wind on `abattoirs-2014`: the safety properties of issue 7, and
//! the artist's rule that the same wind record gives the same motion.

use transhumus_offroad::sim::{simulate, SimOptions};
use transhumus_proto::site::OffroadSite;
use transhumus_weather_protocol::{format_replay, parse_replay, GustyWind, WindReplay};

/// Two pianos may touch, but never stay locked together longer than this, seconds.
const LONGEST_CONTACT_ALLOWED_S: f64 = 120.0;

#[test]
fn ten_gusty_hours_keep_the_pianos_safe() {
    let site = OffroadSite::abattoirs_2014();
    let options = SimOptions {
        duration_s: 10.0 * 3600.0,
        step_s: 0.5,
        trace_every_s: 60.0,
        visitors: 3,
    };
    let summary = simulate(&site, &mut GustyWind::new(3, 6.0), &options);
    for piano in &summary.pianos {
        assert_eq!(piano.fell_into, None, "{summary}");
        assert_eq!(
            piano.solid_stops, 0,
            "no wall or piano had to stop it: {summary}"
        );
        assert!(
            piano.max_tail_tip_speed_m_s <= summary.tail_tip_bound_m_s + 1e-9,
            "{summary}"
        );
        assert!(piano.distance_m > 500.0, "the pianos wander: {summary}");
    }
    assert!(
        summary.longest_contact_s <= LONGEST_CONTACT_ALLOWED_S,
        "{summary}"
    );
}

#[test]
fn the_same_wind_replay_gives_the_same_trajectories() {
    let site = OffroadSite::abattoirs_2014();
    let record = format_replay(&GustyWind::new(11, 5.0).record(3600.0));
    let options = SimOptions {
        duration_s: 3600.0,
        step_s: 0.5,
        trace_every_s: 1.0,
        visitors: 3,
    };
    let run = || {
        let readings = parse_replay(&record).expect("a valid record");
        simulate(
            &site,
            &mut WindReplay::new(readings).expect("non-empty"),
            &options,
        )
    };
    let (first, second) = (run(), run());
    assert_eq!(first.trace.len(), 3601);
    assert_eq!(first, second, "bit-for-bit identical summaries and traces");
}
