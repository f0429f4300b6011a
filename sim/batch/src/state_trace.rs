//! `sim-batch run --trace FILE.jsonl`: once per simulated second, one line
//! `{"t": <simulated seconds since the run's start>, "state": <the frame the live trajectory would
//! publish>}`, so any tool (a notebook, `jq`, the schema validator) can check a run. Pure: the
//! caller hands states in with their simulated time and writes the lines it gets back.

use chrono::NaiveDateTime;

/// Picks the states of a run to trace, one per `every` simulated seconds.
#[derive(Debug, Clone)]
pub struct StateTrace {
    every: f64,
    start: Option<NaiveDateTime>,
    next: f64,
}

impl StateTrace {
    /// A trace of one state every `every` simulated seconds (the CLI uses 1 s).
    pub fn new(every: f64) -> StateTrace {
        StateTrace {
            every,
            start: None,
            next: 0.0,
        }
    }

    /// The trace line for the published `state` (its JSON bytes, unchanged) at simulated time `at`,
    /// or `None` when it is not yet time for the next one. The first state seen is `t = 0`.
    pub fn line(&mut self, at: NaiveDateTime, state: &[u8]) -> Option<String> {
        let start = *self.start.get_or_insert(at);
        let t = (at - start).num_microseconds()? as f64 / 1e6;
        if t + 1e-9 < self.next {
            return None;
        }
        let state = std::str::from_utf8(state).ok()?;
        // The next line at the next multiple of `every` past this one (steps need not divide it).
        self.next = ((t / self.every).floor() + 1.0) * self.every;
        Some(format!("{{\"t\":{t},\"state\":{state}}}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(seconds: f64) -> NaiveDateTime {
        chrono::NaiveDate::from_ymd_opt(2015, 7, 4)
            .and_then(|d| d.and_hms_opt(10, 0, 0))
            .expect("date")
            + chrono::TimeDelta::microseconds((seconds * 1e6) as i64)
    }

    #[test]
    fn one_line_per_simulated_second_with_the_state_unchanged() {
        let mut trace = StateTrace::new(1.0);
        let state = br#"{"2": {"host": 2, "x": 1.5}, "trajectory": "sapflow"}"#;
        let lines: Vec<(f64, String)> = (0..25)
            .filter_map(|k| {
                let t = k as f64 * 0.4;
                trace.line(at(t), state).map(|l| (t, l))
            })
            .collect();
        let times: Vec<f64> = lines.iter().map(|(t, _)| *t).collect();
        // Steps of 0.4 s: the first step at or past each whole second.
        let expected = [0.0, 1.2, 2.0, 3.2, 4.0, 5.2, 6.0, 7.2, 8.0, 9.2];
        assert_eq!(times.len(), expected.len(), "{times:?}");
        for (t, e) in times.iter().zip(expected) {
            assert!((t - e).abs() < 1e-9, "{times:?}");
        }
        let parsed: serde_json::Value = serde_json::from_str(&lines[1].1).expect("JSON");
        assert!((parsed["t"].as_f64().expect("t") - 1.2).abs() < 1e-9);
        assert_eq!(parsed["state"]["2"]["x"], 1.5);
        assert_eq!(parsed["state"]["trajectory"], "sapflow");
    }

    #[test]
    fn steps_longer_than_the_period_trace_every_step() {
        let mut trace = StateTrace::new(1.0);
        let n = (0..5)
            .filter(|&k| trace.line(at(k as f64 * 2.5), b"{}").is_some())
            .count();
        assert_eq!(n, 5);
    }
}
