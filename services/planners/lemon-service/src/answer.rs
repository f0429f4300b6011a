//! The `plan` field pushed back: status, metrics, a decimated path, and where the full plan is.
//!
//! The answer lives in the robot's state, which the trajectory republishes every period and caps
//! per host in bytes, so a `done` answer is at most [`MAX_ANSWER_BYTES`] of JSON: the path is
//! decimated (and rounded to the centimetre) for the dashboard's drawing; the full plan, sampled
//! every 5 cm, is in the plan file.

use serde_json::{json, Value};
use transhumus_lemon::output::PlanDocument;

/// At most this many path samples travel on the bus.
pub const MAX_BUS_SAMPLES: usize = 300;

/// Largest `plan` answer, in bytes of JSON.
pub const MAX_ANSWER_BYTES: usize = 16 * 1024;

/// Longest error message put on the bus, in characters.
pub const MAX_ERROR_CHARS: usize = 400;

/// The answer while the planner works.
pub fn planning(id: i64) -> Value {
    json!({"id": id, "status": "planning"})
}

/// The answer to a request waiting for the worker: `ahead` requests are before it.
pub fn queued(id: i64, ahead: usize) -> Value {
    json!({"id": id, "status": "queued", "ahead": ahead})
}

/// The answer to a request that could not be planned (the message is cut to
/// [`MAX_ERROR_CHARS`]).
pub fn failed(id: i64, error: &str) -> Value {
    let error: String = error.chars().take(MAX_ERROR_CHARS).collect();
    json!({"id": id, "status": "error", "error": error})
}

fn cm(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// Every `step`-th item, plus the last one, so that at most `max` (+1) remain; returns them and `step`.
pub fn decimate<T: Clone>(items: &[T], max: usize) -> (Vec<T>, usize) {
    let step = items.len().div_ceil(max.max(1)).max(1);
    let mut kept: Vec<T> = items.iter().step_by(step).cloned().collect();
    if items.len() > 1 && !(items.len() - 1).is_multiple_of(step) {
        kept.extend(items.last().cloned());
    }
    (kept, step)
}

/// The answer to a planned request: metrics, a path decimated to at most [`MAX_BUS_SAMPLES`]
/// samples and fewer if needed to stay within [`MAX_ANSWER_BYTES`], and the file.
pub fn done(id: i64, document: &PlanDocument, file: Option<&str>) -> Value {
    let mut max = MAX_BUS_SAMPLES;
    loop {
        let (path, step) = decimate(&document.path, max);
        let path: Vec<Value> = path
            .iter()
            .map(|(x, y, t, brush)| json!([cm(*x), cm(*y), cm(*t), brush]))
            .collect();
        let answer = json!({
            "id": id,
            "status": "done",
            "metrics": document.metrics,
            "path": path,
            "path_step": step,
            "file": file,
        });
        let bytes = serde_json::to_vec(&answer).map_or(usize::MAX, |b| b.len());
        if bytes <= MAX_ANSWER_BYTES || max <= 2 {
            return answer;
        }
        max /= 2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_ends_and_the_bound() {
        let items: Vec<usize> = (0..10).collect();
        assert_eq!(decimate(&items, 20), (items.clone(), 1));
        let (kept, step) = decimate(&items, 4);
        assert_eq!(step, 3);
        assert_eq!(kept, vec![0, 3, 6, 9]);
        let (kept, step) = decimate(&items, 3);
        assert_eq!(step, 4);
        assert_eq!(kept, vec![0, 4, 8, 9]);
        let long: Vec<usize> = (0..100_001).collect();
        let (kept, _) = decimate(&long, MAX_BUS_SAMPLES);
        assert!(kept.len() <= MAX_BUS_SAMPLES + 1);
        assert_eq!(kept.first(), Some(&0));
        assert_eq!(kept.last(), Some(&100_000));
        assert!(decimate::<usize>(&[], 5).0.is_empty());
    }

    #[test]
    fn a_long_plan_fits_the_answer_cap() {
        use transhumus_lemon::geom::Point;
        use transhumus_lemon::{build_bitmap, plan, MapSource, PlanRequest};
        let mut points = Vec::new();
        for k in 0..=600 {
            let x = k as f64 * 0.05;
            points.extend([Point::new(x, 0.0), Point::new(x, 20.0)]);
        }
        for k in 0..=400 {
            let y = k as f64 * 0.05;
            points.extend([Point::new(0.0, y), Point::new(30.0, y)]);
        }
        let source = MapSource::Points {
            points,
            resolution: 0.1,
        };
        let bm = build_bitmap(&source, &[]).expect("bitmap");
        let p = plan(
            bm,
            &PlanRequest::default(),
            &mut |_, _| {},
            &transhumus_lemon::budget::Unlimited,
        )
        .expect("plan");
        let document = PlanDocument::new(&p, Some(1.0));
        assert!(
            document.path.len() > 10 * MAX_BUS_SAMPLES,
            "{}",
            document.path.len()
        );
        let answer = done(
            1,
            &document,
            Some("/var/lib/transhumus/plans/plan-2-1.json"),
        );
        let bytes = serde_json::to_vec(&answer).expect("json").len();
        assert!(bytes <= MAX_ANSWER_BYTES, "{bytes} bytes");
        let path = answer["path"].as_array().expect("path");
        assert!(path.len() > 100, "{} samples", path.len());
        let last = document.path.last().expect("last");
        assert_eq!(path.last().and_then(|s| s[0].as_f64()), Some(cm(last.0)));
    }

    #[test]
    fn status_messages() {
        assert_eq!(queued(4, 2)["ahead"], 2);
        let long = "x".repeat(10_000);
        assert_eq!(
            failed(1, &long)["error"].as_str().map(str::len),
            Some(MAX_ERROR_CHARS)
        );
        assert_eq!(planning(4)["status"], "planning");
        let f = failed(5, "no map");
        assert_eq!(
            (f["id"].as_i64(), f["error"].as_str()),
            (Some(5), Some("no map"))
        );
    }
}
