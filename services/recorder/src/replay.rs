//! Reading the `state` channel back, and when each frame is due when replayed at a given rate.

use std::path::Path;
use std::time::Duration;

use crate::file::{read_all, FileError, PATCHES_TOPIC, STATE_TOPIC};

/// One recorded state frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// When it was received, ns since the Unix epoch.
    pub log_time: u64,
    /// The published bytes, unchanged.
    pub bytes: Vec<u8>,
}

/// The state frames of a recording, in receive order (a file cut short by a crash is read up to the
/// crash). The whole file is read in memory: replay hourly files (`record --split-every 1h`).
pub fn read_states(path: &Path) -> Result<(Vec<Frame>, bool), FileError> {
    read_recording(path).map(|r| (r.states, r.truncated))
}

/// Both channels of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recorded {
    /// The `state` frames, in receive order.
    pub states: Vec<Frame>,
    /// The `patches` (audit) messages, in receive order.
    pub patches: Vec<Frame>,
    /// Whether the file was cut short (read up to the cut).
    pub truncated: bool,
}

/// Reads both channels of a recording, each in receive order (whole file in memory).
pub fn read_recording(path: &Path) -> Result<Recorded, FileError> {
    let bytes = std::fs::read(path).map_err(|source| FileError::Io {
        path: path.to_owned(),
        source,
    })?;
    let (messages, truncated) = read_all(&bytes, path)?;
    let (mut states, mut patches) = (Vec::new(), Vec::new());
    for m in messages {
        let frame = Frame {
            log_time: m.log_time,
            bytes: m.data,
        };
        match m.topic.as_str() {
            STATE_TOPIC => states.push(frame),
            PATCHES_TOPIC => patches.push(frame),
            _ => {}
        }
    }
    // Chunks are written in receive order; a stable sort keeps equal times in file order.
    states.sort_by_key(|f| f.log_time);
    patches.sort_by_key(|f| f.log_time);
    Ok(Recorded {
        states,
        patches,
        truncated,
    })
}

/// How a recording is played.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pacing {
    /// Recorded seconds per replayed second (10: ten times faster).
    pub rate: f64,
    /// Skip this much of the recording from its first frame.
    pub start_offset: Duration,
}

/// The frames to play and when each is due after the replay started, at `pacing`: the recorded gaps
/// divided by the rate, the first played frame at once.
pub fn schedule(frames: &[Frame], pacing: Pacing) -> Vec<(Duration, usize)> {
    let Some(first) = frames.first() else {
        return Vec::new();
    };
    let offset = u64::try_from(pacing.start_offset.as_nanos()).unwrap_or(u64::MAX);
    let start = first.log_time.saturating_add(offset);
    let Some(from) = frames.iter().position(|f| f.log_time >= start) else {
        return Vec::new();
    };
    let base = frames[from].log_time;
    frames[from..]
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let gap = f.log_time.saturating_sub(base) as f64 / 1e9 / pacing.rate;
            (
                Duration::try_from_secs_f64(gap).unwrap_or(Duration::MAX),
                from + i,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(times_ms: &[u64]) -> Vec<Frame> {
        times_ms
            .iter()
            .map(|t| Frame {
                log_time: 5_000_000_000 + t * 1_000_000,
                bytes: t.to_string().into_bytes(),
            })
            .collect()
    }

    #[test]
    fn gaps_are_divided_by_the_rate() {
        let f = frames(&[0, 100, 200, 1200]);
        let s = schedule(
            &f,
            Pacing {
                rate: 10.0,
                start_offset: Duration::ZERO,
            },
        );
        let due: Vec<_> = s.iter().map(|(d, _)| d.as_millis()).collect();
        assert_eq!(due, [0, 10, 20, 120]);
        assert_eq!(s.iter().map(|(_, i)| *i).collect::<Vec<_>>(), [0, 1, 2, 3]);
    }

    #[test]
    fn start_offset_skips_the_beginning() {
        let f = frames(&[0, 100, 200, 1200]);
        let s = schedule(
            &f,
            Pacing {
                rate: 1.0,
                start_offset: Duration::from_millis(150),
            },
        );
        assert_eq!(s, [(Duration::ZERO, 2), (Duration::from_secs(1), 3)]);
        let past_end = schedule(
            &f,
            Pacing {
                rate: 1.0,
                start_offset: Duration::from_secs(2),
            },
        );
        assert!(past_end.is_empty());
        assert!(schedule(
            &[],
            Pacing {
                rate: 1.0,
                start_offset: Duration::ZERO
            }
        )
        .is_empty());
    }
}
