//! Views: large payloads that ride on the bus but are not state the 10 Hz frame must repeat.
//!
//! A planner's room view (offroad's potentials and heat maps, every unknown room field) and a
//! LEMON `plan` answer are written rarely (once a second, once per request) but can weigh kilobytes.
//! The trajectory keeps them in its state as before, but publishes each one only in the frame after
//! it changed and then once every [`REFRESH_SECONDS`] (for subscribers that join late or dropped that
//! frame): [`ViewThinner`], pure, time passed in. A subscriber that shows views keeps the last one it
//! saw and forgets it when it was not seen for [`EXPIRE_SECONDS`] (a view deleted from the state is
//! absent from every refresh): [`ViewCache`].
//!
//! The original modules never read these fields, and every other field of the frame is unchanged: a
//! frame is still `{"<host>": full state, ..., "trajectory": name}` with the views left out of the
//! frames where they did not change.

use std::collections::{BTreeMap, BTreeSet};

use serde_json::{Map, Value};

use crate::wire::{HostId, Snapshot, Target};

/// Seconds between two frames that carry every view.
pub const REFRESH_SECONDS: f64 = 5.0;

/// Seconds after which a subscriber forgets a view it no longer sees (more than two refreshes).
pub const EXPIRE_SECONDS: f64 = 12.0;

/// Host fields that are views (LEMON's plan answer: its path and metrics).
pub const HOST_VIEW_FIELDS: [&str; 1] = ["plan"];

/// Where a view lives in the state.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum ViewKey {
    /// A room field other than `wind` and `visitors` (e.g. `offroad`).
    Room(String),
    /// A host field of [`HOST_VIEW_FIELDS`].
    Host(HostId, String),
}

/// Whether a room field is a view: every field but the known, small ones.
pub fn is_room_view(field: &str) -> bool {
    field != "wind" && field != "visitors"
}

/// The publisher's side: which views changed since the last frame, and when every view was last sent.
#[derive(Debug, Clone, Default)]
pub struct ViewThinner {
    changed: BTreeSet<ViewKey>,
    last_refresh: Option<f64>,
}

impl ViewThinner {
    /// Notes the views a merged patch touched.
    pub fn touched(&mut self, target: Target, patch: &Map<String, Value>) {
        for field in patch.keys() {
            match target {
                Target::Room if is_room_view(field) => {
                    self.changed.insert(ViewKey::Room(field.clone()));
                }
                Target::Host(host) if HOST_VIEW_FIELDS.contains(&field.as_str()) => {
                    self.changed.insert(ViewKey::Host(host, field.clone()));
                }
                _ => {}
            }
        }
    }

    /// Removes from `snapshot` (about to be published at `now`, seconds on any monotonic clock) the
    /// views that did not change since the previous frame, unless a refresh is due; returns whether
    /// this frame carries every view.
    pub fn thin(&mut self, snapshot: &mut Snapshot, now: f64) -> bool {
        let refresh = self
            .last_refresh
            .is_none_or(|last| now - last >= REFRESH_SECONDS || now < last);
        if refresh {
            self.last_refresh = Some(now);
        } else {
            let changed = &self.changed;
            snapshot
                .room
                .extra
                .retain(|field, _| changed.contains(&ViewKey::Room(field.clone())));
            for (host, state) in &mut snapshot.agvs {
                for field in HOST_VIEW_FIELDS {
                    if !changed.contains(&ViewKey::Host(*host, field.to_owned())) {
                        state.extra.remove(field);
                    }
                }
            }
        }
        self.changed.clear();
        refresh
    }
}

/// The subscriber's side: the last views seen, put back into frames that left them out.
#[derive(Debug, Clone, Default)]
pub struct ViewCache {
    views: BTreeMap<ViewKey, (Value, f64)>,
}

impl ViewCache {
    /// Records the views `snapshot` (received at `now`) carries, puts back the ones it left out, and
    /// forgets those not seen for [`EXPIRE_SECONDS`].
    pub fn fill(&mut self, snapshot: &mut Snapshot, now: f64) {
        for (field, value) in &snapshot.room.extra {
            self.views
                .insert(ViewKey::Room(field.clone()), (value.clone(), now));
        }
        for (host, state) in &snapshot.agvs {
            for field in HOST_VIEW_FIELDS {
                if let Some(value) = state.extra.get(field) {
                    self.views
                        .insert(ViewKey::Host(*host, field.to_owned()), (value.clone(), now));
                }
            }
        }
        self.views
            .retain(|_, (_, seen)| now - *seen <= EXPIRE_SECONDS && *seen <= now);
        for (key, (value, _)) in &self.views {
            match key {
                ViewKey::Room(field) => {
                    if !snapshot.room.extra.contains_key(field) {
                        snapshot.room.extra.insert(field.clone(), value.clone());
                    }
                }
                ViewKey::Host(host, field) => {
                    if let Some(state) = snapshot.agvs.get_mut(host) {
                        if !state.extra.contains_key(field) {
                            state.extra.insert(field.clone(), value.clone());
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::AgvState;
    use serde_json::json;

    fn state_with_views() -> Snapshot {
        let mut snapshot = Snapshot::default();
        let mut lemon = AgvState::new(10);
        lemon
            .extra
            .insert("plan".into(), json!({"id": 1, "status": "done"}));
        lemon.extra.insert("my_field".into(), json!(3));
        snapshot.agvs.insert(10, lemon);
        snapshot
            .room
            .extra
            .insert("offroad".into(), json!({"fields": [1, 2, 3]}));
        snapshot.room.wind = None;
        snapshot
    }

    #[test]
    fn a_view_is_published_after_it_changed_and_at_each_refresh_only() {
        let mut thinner = ViewThinner::default();
        let mut first = state_with_views();
        assert!(
            thinner.thin(&mut first, 0.0),
            "the first frame carries every view"
        );
        assert_eq!(first, state_with_views());
        let mut quiet = state_with_views();
        assert!(!thinner.thin(&mut quiet, 0.1));
        assert!(quiet.room.extra.is_empty(), "unchanged room view left out");
        assert!(
            !quiet.agvs[&10].extra.contains_key("plan"),
            "unchanged plan left out"
        );
        assert_eq!(
            quiet.agvs[&10].extra["my_field"],
            json!(3),
            "other fields stay"
        );
        thinner.touched(
            Target::Room,
            json!({"offroad": {}, "wind": null}).as_object().unwrap(),
        );
        let mut changed = state_with_views();
        thinner.thin(&mut changed, 0.2);
        assert!(
            changed.room.extra.contains_key("offroad"),
            "changed view sent"
        );
        assert!(!changed.agvs[&10].extra.contains_key("plan"));
        thinner.touched(
            Target::Host(10),
            json!({"plan": {"id": 2}}).as_object().unwrap(),
        );
        let mut answered = state_with_views();
        thinner.thin(&mut answered, 0.3);
        assert!(answered.agvs[&10].extra.contains_key("plan"));
        assert!(answered.room.extra.is_empty(), "sent once, not again");
        let mut refresh = state_with_views();
        assert!(thinner.thin(&mut refresh, 5.0));
        assert_eq!(
            refresh,
            state_with_views(),
            "the refresh carries every view"
        );
        let mut after = state_with_views();
        assert!(!thinner.thin(&mut after, 5.1));
    }

    #[test]
    fn a_subscriber_keeps_the_last_view_and_forgets_a_deleted_one() {
        let mut cache = ViewCache::default();
        let mut full = state_with_views();
        cache.fill(&mut full, 0.0);
        assert_eq!(full, state_with_views());
        let mut thin = state_with_views();
        thin.room.extra.clear();
        thin.agvs.get_mut(&10).unwrap().extra.remove("plan");
        cache.fill(&mut thin, 1.0);
        assert_eq!(thin, state_with_views(), "views put back");
        // A newer view replaces the kept one.
        let mut newer = state_with_views();
        newer
            .room
            .extra
            .insert("offroad".into(), json!({"fields": [9]}));
        cache.fill(&mut newer, 2.0);
        let mut later = state_with_views();
        later.room.extra.clear();
        cache.fill(&mut later, 3.0);
        assert_eq!(later.room.extra["offroad"], json!({"fields": [9]}));
        // Deleted: absent from every refresh, forgotten after EXPIRE_SECONDS.
        let mut gone = state_with_views();
        gone.room.extra.clear();
        cache.fill(&mut gone, 2.0 + EXPIRE_SECONDS + 0.1);
        assert!(gone.room.extra.is_empty(), "{:?}", gone.room.extra);
        assert_eq!(
            gone.agvs[&10].extra["plan"],
            json!({"id": 1, "status": "done"})
        );
        let mut no_plan = state_with_views();
        no_plan.agvs.get_mut(&10).unwrap().extra.remove("plan");
        cache.fill(&mut no_plan, 2.0 + 2.0 * EXPIRE_SECONDS + 1.0);
        assert!(
            !no_plan.agvs[&10].extra.contains_key("plan"),
            "expired plan kept"
        );
        assert_eq!(no_plan.agvs[&10].extra["my_field"], json!(3));
    }
}
