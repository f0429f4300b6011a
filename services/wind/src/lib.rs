//! transhumus-wind: the wind input of the offroad installation, pushed as the room field `wind`.
//!
//! Three sources ([`source`]): the weather station's serial line (`W <speed_m_s> <direction_deg>`
//! lines from the microcontroller reading the anemometer and the vane, parsed by
//! `transhumus_weather_protocol::SerialWindParser`), a replayed record (`timestamp;speed_m_s;direction_deg`,
//! `transhumus_weather_protocol::parse_replay`) and the seeded gusty wind (`GustyWind`). Every reading
//! is range-checked, given the acceleration since the previous one and pushed as
//! `["room", {"wind": {"speed_m_s", "direction_deg", "acceleration_m_s2", "at"}}]`; the latest one is
//! repeated while the source is quiet, so a late-joining trajectory gets it.
//!
//! # Layout
//! - [`feed`]: the pure core (range checks, acceleration, repetition).
//! - [`pacing`]: the pure schedule of a replay.
//! - [`source`]: the sources (serial port, replay clock, gusty clock).
//! - [`service`]: the loop tying a source to the bus.
//! - [`cli`]: the binary's flags.

pub mod cli;
pub mod feed;
pub mod pacing;
pub mod service;
pub mod source;

pub use feed::{check, room_patch, Acceleration, Feed, Refusal};
pub use pacing::{Due, Schedule};

/// A record of the gusty wind in the replay format (`GustyWind::new(seed, mean).record(seconds)`),
/// headed by a comment saying how to make it again.
pub fn record(seed: u64, mean: f64, seconds: f64) -> String {
    let readings = transhumus_weather_protocol::GustyWind::new(seed, mean).record(seconds);
    format!(
        "# Synthetic gusty wind, not a measurement: `wind record --seed {seed} --mean {mean} --seconds {seconds}`\n# (GustyWind of transhumus-offroad, ChaCha8 seeded; one reading per second)\n{}",
        transhumus_weather_protocol::format_replay(&readings)
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shipped_record_is_the_gusty_wind_of_seed_7() {
        let shipped = include_str!("../data/gusty-seed7-mean4-600s.txt");
        assert_eq!(shipped, super::record(7, 4.0, 600.0));
        let readings = transhumus_weather_protocol::parse_replay(shipped).expect("valid record");
        assert_eq!(readings.len(), 601);
        assert_eq!(readings.last().map(|r| r.at_s), Some(600.0));
    }
}
