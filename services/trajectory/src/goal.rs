//! Goal selection of algorithm D-3: the grid maps of what a tree remembers, and the choice of the next
//! goal among the cells of its zone.

use serde::{Deserialize, Serialize};
use transhumus_proto::geometry::{pt, segment_segment_distance, Point, Polygon};
use transhumus_proto::site::Margins;
use transhumus_proto::GoalState;

/// The kind the state machine of algorithm D-3 uses for its machine state (1 → argmin, 2 → argmax,
/// else visits).
pub fn kind_for_machine_state(state: u8) -> GoalState {
    match state % 3 {
        1 => GoalState::Sun,
        2 => GoalState::Shade,
        _ => GoalState::Unexplored,
    }
}

/// The cells of a zone: a square grid over its bounding box, with the cells a goal may be placed in.
#[derive(Debug, Clone, PartialEq)]
pub struct ZoneGrid {
    /// Lower-left corner of cell (0, 0), metres.
    pub origin: Point,
    /// Side of a cell, metres.
    pub cell: f64,
    /// Number of columns.
    pub cols: usize,
    /// Number of rows.
    pub rows: usize,
    /// Whether each cell's centre is a valid goal (inside the zone, away from border and obstacles).
    pub candidate: Vec<bool>,
}

impl ZoneGrid {
    /// Lays a grid of `cell` metres over `zone`; candidates keep `margins.zone` from its border and
    /// `margins.obstacle` from every obstacle (trunk point to outline).
    pub fn new(zone: &Polygon, obstacles: &[&Polygon], cell: f64, margins: Margins) -> ZoneGrid {
        let (lo, hi) = zone.bounds();
        let cols = ((hi.x - lo.x) / cell).ceil().max(1.0) as usize;
        let rows = ((hi.y - lo.y) / cell).ceil().max(1.0) as usize;
        let mut grid = ZoneGrid {
            origin: lo,
            cell,
            cols,
            rows,
            candidate: vec![false; cols * rows],
        };
        for index in 0..cols * rows {
            let c = grid.centre(index);
            grid.candidate[index] = zone.contains_with_margin(c, margins.zone)
                && obstacles
                    .iter()
                    .all(|o| !o.contains(c) && o.boundary_distance(c) >= margins.obstacle);
        }
        grid
    }

    /// Centre of cell `index`.
    pub fn centre(&self, index: usize) -> Point {
        let (col, row) = (index % self.cols, index / self.cols);
        self.origin
            + pt(
                (col as f64 + 0.5) * self.cell,
                (row as f64 + 0.5) * self.cell,
            )
    }

    /// The cell containing `p`, if it is on the grid.
    pub fn cell_of(&self, p: Point) -> Option<usize> {
        let d = (p - self.origin) / self.cell;
        if d.x < 0.0 || d.y < 0.0 {
            return None;
        }
        let (col, row) = (d.x.floor() as usize, d.y.floor() as usize);
        (col < self.cols && row < self.rows).then_some(row * self.cols + col)
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    /// Whether the grid has no cell (never, by construction; for clippy's sake).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What one tree remembers of its zone: the last s3 and the last visit time of each cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Memory {
    /// Columns of the grid it was recorded on (checked when loading a state file).
    pub cols: usize,
    /// Rows of the grid it was recorded on.
    pub rows: usize,
    /// `map_sapflow`: last normalised s3 seen in each cell.
    pub sapflow: Vec<Option<f64>>,
    /// `map_timestamp`: mission time (simulated seconds) of the last visit of each cell.
    pub visited: Vec<Option<f64>>,
}

impl Memory {
    /// An empty memory for `grid`.
    pub fn new(grid: &ZoneGrid) -> Memory {
        Memory {
            cols: grid.cols,
            rows: grid.rows,
            sapflow: vec![None; grid.len()],
            visited: vec![None; grid.len()],
        }
    }

    /// Whether this memory was recorded on a grid of the same shape.
    pub fn fits(&self, grid: &ZoneGrid) -> bool {
        self.cols == grid.cols
            && self.rows == grid.rows
            && self.sapflow.len() == grid.len()
            && self.visited.len() == grid.len()
    }

    /// Lines 3–4 of algorithm D-3: record s3 and the time at the current position. Returns whether
    /// the cell was visited for the first time (only then can [`Memory::explored`] change).
    pub fn record(&mut self, grid: &ZoneGrid, position: Point, s3: f64, time: f64) -> bool {
        let Some(cell) = grid.cell_of(position) else {
            return false;
        };
        self.sapflow[cell] = Some(s3);
        self.visited[cell].replace(time).is_none()
    }

    /// Fraction of the grid's candidate cells visited at least once.
    pub fn explored(&self, grid: &ZoneGrid) -> f64 {
        let candidates = grid.candidate.iter().filter(|c| **c).count();
        if candidates == 0 {
            return 0.0;
        }
        let visited = (0..grid.len())
            .filter(|&i| grid.candidate[i] && self.visited[i].is_some())
            .count();
        visited as f64 / candidates as f64
    }

    /// Candidate cells ordered best first for `kind` (ties broken by distance: farthest first, then
    /// index, so the choice is deterministic). `None` when the kind has no data yet.
    pub fn ranked(&self, grid: &ZoneGrid, kind: GoalState, from: Point) -> Option<Vec<usize>> {
        let cells = (0..grid.len()).filter(|&i| grid.candidate[i]);
        let mut keyed: Vec<(f64, f64, usize)> = match kind {
            GoalState::Sun | GoalState::Shade => {
                let sign = if kind == GoalState::Sun { 1.0 } else { -1.0 };
                cells
                    .filter_map(|i| self.sapflow[i].map(|s| (sign * s, i)))
                    .map(|(k, i)| (k, -(grid.centre(i) - from).norm(), i))
                    .collect()
            }
            GoalState::Unexplored => cells
                .map(|i| {
                    let time = self.visited[i].unwrap_or(f64::NEG_INFINITY);
                    (time, -(grid.centre(i) - from).norm(), i)
                })
                .collect(),
            GoalState::NoGoal | GoalState::Operator | GoalState::Random => return None,
        };
        if keyed.is_empty() {
            return None;
        }
        keyed.sort_by(|a, b| {
            a.0.total_cmp(&b.0)
                .then(a.1.total_cmp(&b.1))
                .then(a.2.cmp(&b.2))
        });
        Some(keyed.into_iter().map(|(_, _, i)| i).collect())
    }
}

/// Everything a straight path must avoid (line 15 of algorithm D-3).
pub struct Surroundings<'a> {
    /// The zone the tree lives in.
    pub zone: &'a Polygon,
    /// Permanent obstacles.
    pub obstacles: &'a [&'a Polygon],
    /// Paths (position → goal) of the other trees of the same zone.
    pub others: &'a [(Point, Point)],
    /// Clearances to keep from the border and obstacles (the footprint's, for obstacles), metres.
    pub margins: Margins,
    /// Distance to keep between trees, metres.
    pub separation: f64,
}

impl Surroundings<'_> {
    /// Whether the straight path `from → to` crosses no border, obstacle or other tree's path.
    ///
    /// A tree that already stands closer than the margin (or the separation) may still leave: the
    /// clearance required is never more than the one it has now.
    pub fn path_clear(&self, from: Point, to: Point) -> bool {
        let border = self
            .margins
            .zone
            .min(0.9 * self.zone.boundary_distance(from));
        if !self.zone.contains(to)
            || (self.zone.contains(from) && !self.zone.contains_segment(from, to, border))
        {
            return false;
        }
        for obstacle in self.obstacles {
            let clearance = self
                .margins
                .obstacle
                .min(0.9 * obstacle.boundary_distance(from));
            if obstacle.segment_near(from, to, clearance) {
                return false;
            }
        }
        for &(other_from, other_to) in self.others {
            let now = (other_from - from).norm();
            let needed = self.separation.min(now - 1e-3);
            if segment_segment_distance(from, to, other_from, other_to) < needed {
                return false;
            }
        }
        true
    }
}

/// Outcome of a goal search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chosen {
    /// The goal, metres.
    pub goal: Point,
    /// Why it was chosen.
    pub kind: GoalState,
    /// The state machine's value after the search (the next kind to try).
    pub next_state: u8,
}

/// Lines 6–18 of algorithm D-3: up to `tries` goals, cycling through the state machine. Each try takes
/// the best cell of its kind whose straight path is clear (the original took only the single best cell
/// and gave up on it, which left trees waiting whenever that one cell was behind the other tree).
/// Cells closer than `reach` (already reached) are skipped.
/// `None` when no kind tried had a reachable cell: the tree then waits (lines 19–23).
///
/// A kind without data yet (no s3 recorded) falls back to the least recently visited cell. Unlike the
/// original code, every goal is a candidate cell of the zone grid, so it always lies inside the zone.
pub fn choose_goal(
    memory: &Memory,
    grid: &ZoneGrid,
    around: &Surroundings<'_>,
    from: Point,
    state: u8,
    tries: u32,
    reach: f64,
) -> (Option<Chosen>, u8) {
    let mut state = state % 3;
    for _ in 0..tries {
        let kind = kind_for_machine_state(state);
        state = (state + 1) % 3;
        let (kind, ranked) = match memory.ranked(grid, kind, from) {
            Some(r) => (kind, r),
            None => match memory.ranked(grid, GoalState::Unexplored, from) {
                Some(r) => (GoalState::Unexplored, r),
                None => return (None, state),
            },
        };
        let reachable = ranked
            .into_iter()
            .map(|cell| grid.centre(cell))
            .find(|&goal| (goal - from).norm() >= reach && around.path_clear(from, goal));
        if let Some(goal) = reachable {
            return (
                Some(Chosen {
                    goal,
                    kind,
                    next_state: state,
                }),
                state,
            );
        }
    }
    (None, state)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(size: f64) -> Polygon {
        Polygon::new(vec![
            pt(0.0, 0.0),
            pt(size, 0.0),
            pt(size, size),
            pt(0.0, size),
        ])
        .expect("square")
    }

    #[test]
    fn grid_candidates_respect_margin_and_obstacles() {
        let zone = square(10.0);
        let obstacle =
            Polygon::new(vec![pt(4.0, 4.0), pt(6.0, 4.0), pt(6.0, 6.0), pt(4.0, 6.0)]).expect("o");
        let grid = ZoneGrid::new(&zone, &[&obstacle], 1.0, Margins::uniform(1.0));
        assert_eq!((grid.cols, grid.rows), (10, 10));
        // Border row is too close; the cell at (2.5, 2.5) is fine; (4.5, 4.5) is in the obstacle.
        assert!(!grid.candidate[grid.cell_of(pt(0.5, 5.5)).expect("cell")]);
        assert!(grid.candidate[grid.cell_of(pt(2.5, 2.5)).expect("cell")]);
        assert!(!grid.candidate[grid.cell_of(pt(4.5, 4.5)).expect("cell")]);
        assert!(!grid.candidate[grid.cell_of(pt(3.5, 5.0)).expect("cell")]);
        assert_eq!(grid.cell_of(pt(-0.1, 1.0)), None);
        assert_eq!(grid.cell_of(pt(10.5, 1.0)), None);
    }

    #[test]
    fn state_machine_cycles_sun_shade_unexplored() {
        let zone = square(10.0);
        let grid = ZoneGrid::new(&zone, &[], 1.0, Margins::uniform(1.0));
        let mut memory = Memory::new(&grid);
        memory.record(&grid, pt(2.5, 2.5), 0.1, 1.0);
        memory.record(&grid, pt(7.5, 7.5), 0.9, 2.0);
        memory.record(&grid, pt(5.5, 5.5), 0.5, 3.0);
        let around = Surroundings {
            zone: &zone,
            obstacles: &[],
            others: &[],
            margins: Margins::uniform(1.0),
            separation: 5.0,
        };
        let from = pt(5.5, 5.5);
        let (sun, state) = choose_goal(&memory, &grid, &around, from, 1, 10, 1.0);
        let sun = sun.expect("sun goal");
        assert_eq!(sun.kind, GoalState::Sun);
        assert_eq!(sun.goal, pt(2.5, 2.5));
        let (shade, state) = choose_goal(&memory, &grid, &around, from, state, 10, 1.0);
        let shade = shade.expect("shade goal");
        assert_eq!(shade.kind, GoalState::Shade);
        assert_eq!(shade.goal, pt(7.5, 7.5));
        let (unexplored, state) = choose_goal(&memory, &grid, &around, from, state, 10, 1.0);
        let unexplored = unexplored.expect("unexplored goal");
        assert_eq!(unexplored.kind, GoalState::Unexplored);
        assert!(memory.visited[grid.cell_of(unexplored.goal).expect("cell")].is_none());
        assert_eq!(state, 1);
    }

    #[test]
    fn every_goal_lies_inside_the_zone_even_for_a_concave_zone() {
        // An L-shaped zone, the case where the original "minimum" aimed outside.
        let zone = Polygon::new(vec![
            pt(0.0, 0.0),
            pt(20.0, 0.0),
            pt(20.0, 6.0),
            pt(6.0, 6.0),
            pt(6.0, 20.0),
            pt(0.0, 20.0),
        ])
        .expect("L");
        let grid = ZoneGrid::new(&zone, &[], 1.0, Margins::uniform(1.0));
        let mut memory = Memory::new(&grid);
        let around = Surroundings {
            zone: &zone,
            obstacles: &[],
            others: &[],
            margins: Margins::uniform(1.0),
            separation: 5.0,
        };
        let mut from = pt(3.0, 3.0);
        let mut state = 0;
        for step in 0..60 {
            memory.record(&grid, from, (step as f64 * 0.37).sin().abs(), step as f64);
            let (chosen, next) = choose_goal(&memory, &grid, &around, from, state, 10, 1.0);
            state = next;
            let chosen = chosen.expect("an L zone always has a reachable goal");
            assert!(
                zone.contains_with_margin(chosen.goal, 1.0),
                "{:?}",
                chosen.goal
            );
            assert!(zone.contains_segment(from, chosen.goal, 0.5));
            from = chosen.goal;
        }
    }

    #[test]
    fn blocked_paths_are_refused_and_other_trees_avoided() {
        let zone = square(20.0);
        let grid = ZoneGrid::new(&zone, &[], 1.0, Margins::uniform(1.0));
        let memory = Memory::new(&grid);
        // Another tree sits still in the middle: no goal whose path comes within 5 m of it.
        let other = [(pt(10.0, 10.0), pt(10.0, 10.0))];
        let around = Surroundings {
            zone: &zone,
            obstacles: &[],
            others: &other,
            margins: Margins::uniform(1.0),
            separation: 5.0,
        };
        let from = pt(2.5, 2.5);
        let best = memory
            .ranked(&grid, GoalState::Unexplored, from)
            .expect("cells")[0];
        assert!(
            !around.path_clear(from, grid.centre(best)),
            "the farthest cell is behind the other tree"
        );
        let (chosen, _) = choose_goal(&memory, &grid, &around, from, 0, 1, 1.0);
        let chosen = chosen.expect("some path avoids the other tree");
        assert!(segment_segment_distance(from, chosen.goal, other[0].0, other[0].1) >= 5.0);
    }

    #[test]
    fn a_boxed_in_tree_waits() {
        // A corridor one cell wide; the other tree blocks the only way out.
        let zone = Polygon::new(vec![
            pt(0.0, 0.0),
            pt(20.0, 0.0),
            pt(20.0, 3.0),
            pt(0.0, 3.0),
        ])
        .expect("corridor");
        let grid = ZoneGrid::new(&zone, &[], 1.0, Margins::uniform(1.0));
        let memory = Memory::new(&grid);
        let other = [(pt(6.0, 1.5), pt(6.0, 1.5))];
        let around = Surroundings {
            zone: &zone,
            obstacles: &[],
            others: &other,
            margins: Margins::uniform(1.0),
            separation: 5.0,
        };
        let (chosen, state) = choose_goal(&memory, &grid, &around, pt(1.5, 1.5), 0, 10, 1.0);
        assert_eq!(chosen, None);
        assert_eq!(state, 1, "ten tries advance the state machine ten times");
    }

    #[test]
    fn obstacles_block_paths() {
        let zone = square(20.0);
        let wall = Polygon::new(vec![
            pt(9.0, 0.0),
            pt(11.0, 0.0),
            pt(11.0, 15.0),
            pt(9.0, 15.0),
        ])
        .expect("wall");
        let obstacles = [&wall];
        let around = Surroundings {
            zone: &zone,
            obstacles: &obstacles,
            others: &[],
            margins: Margins::uniform(1.0),
            separation: 5.0,
        };
        assert!(!around.path_clear(pt(3.0, 5.0), pt(17.0, 5.0)));
        assert!(around.path_clear(pt(3.0, 17.5), pt(17.0, 17.5)));
    }
}
