//! The `plan` field pushed back: status, metrics, a decimated path, and where the full plan is.

use serde_json::{json, Value};
use transhumus_lemon::output::PlanDocument;

/// At most this many path samples travel on the bus (the state is republished every period); the full
/// path, sampled every 5 cm, is in the plan file.
pub const MAX_BUS_SAMPLES: usize = 2_000;

/// The answer while the planner works.
pub fn planning(id: i64) -> Value {
    json!({"id": id, "status": "planning"})
}

/// The answer to a request that could not be planned.
pub fn failed(id: i64, error: &str) -> Value {
    json!({"id": id, "status": "error", "error": error})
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

/// The answer to a planned request: metrics, a path decimated to [`MAX_BUS_SAMPLES`], and the file.
pub fn done(id: i64, document: &PlanDocument, file: Option<&str>) -> Value {
    let (path, step) = decimate(&document.path, MAX_BUS_SAMPLES);
    let path: Vec<Value> = path
        .iter()
        .map(|(x, y, t, brush)| json!([x, y, t, brush]))
        .collect();
    json!({
        "id": id,
        "status": "done",
        "metrics": document.metrics,
        "path": path,
        "path_step": step,
        "file": file,
    })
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
    fn status_messages() {
        assert_eq!(planning(4)["status"], "planning");
        let f = failed(5, "no map");
        assert_eq!(
            (f["id"].as_i64(), f["error"].as_str()),
            (Some(5), Some("no map"))
        );
    }
}
