//! What `tap` shows of a published state: the selected hosts and fields, as JSON or as a table.

use serde_json::{Map, Value};
use transhumus_proto::{HostId, Snapshot};

/// Fields of the text table when none are selected (the JSON lines then carry every field).
pub const DEFAULT_TABLE_FIELDS: &[&str] =
    &["is_up", "x", "y", "a", "v", "w", "t", "state", "stop", "gm"];

/// Which hosts and fields to show; an empty list means all of them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Selection {
    /// Hosts to show (all hosts of the state when empty).
    pub hosts: Vec<HostId>,
    /// Fields to show, in this order (all fields when empty).
    pub fields: Vec<String>,
}

impl Selection {
    fn hosts<'a>(&'a self, snapshot: &'a Snapshot) -> impl Iterator<Item = HostId> + 'a {
        snapshot
            .agvs
            .keys()
            .copied()
            .filter(|h| self.hosts.is_empty() || self.hosts.contains(h))
    }

    /// The selected part of a state as the published JSON shape: `{"<host>": {fields}, "room": {...},
    /// "trajectory": name}`. A selected field that the state does not hold is left out; the room
    /// (wind, visitors, planner views) is shown when no host is selected and something is in it.
    pub fn filter(&self, snapshot: &Snapshot) -> Map<String, Value> {
        let mut out = Map::new();
        for host in self.hosts(snapshot) {
            let Some(state) = snapshot.agvs.get(&host) else {
                continue;
            };
            let mut full = state.to_json();
            let shown = if self.fields.is_empty() {
                full
            } else {
                let mut picked = Map::new();
                for field in &self.fields {
                    if let Some(value) = full.remove(field) {
                        picked.insert(field.clone(), value);
                    }
                }
                picked
            };
            out.insert(host.to_string(), Value::Object(shown));
        }
        if self.hosts.is_empty() && !snapshot.room.is_empty() {
            out.insert("room".into(), Value::Object(snapshot.room.to_json()));
        }
        out.insert(
            "trajectory".into(),
            Value::String(snapshot.trajectory.clone()),
        );
        out
    }

    /// One JSON line (without the newline).
    pub fn json_line(&self, snapshot: &Snapshot) -> String {
        Value::Object(self.filter(snapshot)).to_string()
    }

    /// A compact table: a title line, a header, one row per host.
    pub fn table(&self, snapshot: &Snapshot) -> String {
        let fields: Vec<&str> = if self.fields.is_empty() {
            DEFAULT_TABLE_FIELDS.to_vec()
        } else {
            self.fields.iter().map(String::as_str).collect()
        };
        let mut rows = vec![std::iter::once("host".to_owned())
            .chain(fields.iter().map(|f| (*f).to_owned()))
            .collect::<Vec<_>>()];
        for host in self.hosts(snapshot) {
            let Some(state) = snapshot.agvs.get(&host) else {
                continue;
            };
            let json = state.to_json();
            let mut row = vec![host.to_string()];
            row.extend(
                fields
                    .iter()
                    .map(|f| json.get(*f).map_or("-".to_owned(), cell)),
            );
            rows.push(row);
        }
        let widths: Vec<usize> = (0..=fields.len())
            .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
            .collect();
        let mut out = format!("trajectory: {}\n", snapshot.trajectory);
        if let Some(line) = self.room_line(snapshot) {
            out.push_str(&line);
            out.push('\n');
        }
        for row in rows {
            let line: Vec<String> = row
                .iter()
                .zip(&widths)
                .map(|(text, &w)| format!("{text:>w$}"))
                .collect();
            out.push_str(line.join("  ").trim_end());
            out.push('\n');
        }
        out
    }
}

impl Selection {
    /// One line about the room for the table (`room: wind 3.6 m/s from 240°, 4 visitors`), when no
    /// host is selected and the room holds a wind or visitors.
    fn room_line(&self, snapshot: &Snapshot) -> Option<String> {
        let room = &snapshot.room;
        if !self.hosts.is_empty() || (room.wind.is_none() && room.visitors.is_none()) {
            return None;
        }
        let mut parts = Vec::new();
        if let Some(wind) = &room.wind {
            parts.push(format!(
                "wind {:.1} m/s from {:.0}° (at {})",
                wind.speed_m_s, wind.direction_deg, wind.at
            ));
        }
        if let Some(visitors) = &room.visitors {
            parts.push(format!("{} visitors", visitors.points.len()));
        }
        Some(format!("room: {}", parts.join(", ")))
    }
}

/// A value as a table cell: numbers with 3 decimals, arrays in brackets, strings bare.
pub fn cell(value: &Value) -> String {
    match value {
        Value::Number(n) if n.is_f64() => format!("{:.3}", n.as_f64().unwrap_or(f64::NAN)),
        Value::String(s) => s.clone(),
        Value::Array(items) => {
            let inner: Vec<String> = items.iter().map(cell).collect();
            format!("[{}]", inner.join(","))
        }
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use transhumus_proto::AgvState;

    fn snapshot() -> Snapshot {
        let mut s = Snapshot {
            trajectory: "sapflow".into(),
            ..Snapshot::default()
        };
        for host in [2, 3] {
            let mut state = AgvState::new(host);
            state.x = f64::from(host) * 1.5;
            state.is_up = host == 3;
            s.agvs.insert(host, state);
        }
        s
    }

    #[test]
    fn json_keeps_only_the_selection() {
        let sel = Selection {
            hosts: vec![3],
            fields: vec!["x".into(), "is_up".into(), "no_such".into()],
        };
        let line: Value = serde_json::from_str(&sel.json_line(&snapshot())).expect("json");
        assert_eq!(
            line,
            json!({"3": {"x": 4.5, "is_up": true}, "trajectory": "sapflow"})
        );
    }

    #[test]
    fn empty_selection_is_everything() {
        let all = Selection::default().filter(&snapshot());
        assert_eq!(all.len(), 3);
        assert_eq!(all["2"]["host"], json!(2));
        assert!(all["2"].as_object().expect("object").len() > 30);
    }

    #[test]
    fn the_room_is_shown_unless_hosts_are_selected() {
        let mut s = snapshot();
        s.room
            .apply(
                json!({"wind": {"speed_m_s": 3.64, "direction_deg": 240.2, "acceleration_m_s2": 0.0,
                                "at": "2014-06-01 10:00:00.000000"},
                       "visitors": {"at": "2014-06-01 10:00:00", "points": [{"id": 1, "x": 1.0, "y": 2.0}]}})
                .as_object()
                .expect("object"),
            )
            .expect("room");
        let all = Selection::default();
        assert_eq!(all.filter(&s)["room"]["wind"]["speed_m_s"], json!(3.64));
        let table = all.table(&s);
        assert_eq!(
            table.lines().nth(1),
            Some("room: wind 3.6 m/s from 240° (at 2014-06-01 10:00:00.000000), 1 visitors")
        );
        let one = Selection {
            hosts: vec![2],
            fields: vec![],
        };
        assert!(!one.filter(&s).contains_key("room"));
        assert!(!one.table(&s).contains("room:"));
        assert!(!Selection::default()
            .filter(&snapshot())
            .contains_key("room"));
    }

    #[test]
    fn table_is_aligned() {
        let sel = Selection {
            hosts: vec![],
            fields: vec!["x".into(), "is_up".into(), "gm".into(), "missing".into()],
        };
        let table = sel.table(&snapshot());
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines[0], "trajectory: sapflow");
        assert_eq!(lines[1], "host      x  is_up                   gm  missing");
        assert_eq!(lines[2], "   2  3.000  false  [0.500,0.500,0.500]        -");
        assert_eq!(lines[3], "   3  4.500   true  [0.500,0.500,0.500]        -");
    }
}
