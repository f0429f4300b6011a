//! A path kept at a bounded size: points at least `step` metres apart, thinned when it grows too long.

use transhumus_proto::geometry::{pt, Point};

/// Most points a trace keeps; past this the step doubles and the trace is thinned, so a whole season
/// stays a few megabytes whatever its length.
pub const MAX_POINTS: usize = 50_000;

/// A polyline of one moving point (a trunk or a wheel).
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    step: f64,
    points: Vec<[f32; 2]>,
    last: Option<Point>,
}

impl Trace {
    /// An empty trace keeping points at least `step` metres apart.
    pub fn new(step: f64) -> Trace {
        Trace {
            step: step.max(1e-3),
            points: Vec::new(),
            last: None,
        }
    }

    /// Adds a position; kept when it is `step` from the last kept one (the first is always kept).
    pub fn push(&mut self, p: Point) {
        if self
            .last
            .is_some_and(|last| (p - last).norm_squared() < self.step * self.step)
        {
            return;
        }
        self.last = Some(p);
        self.points.push([p.x as f32, p.y as f32]);
        if self.points.len() > MAX_POINTS {
            self.thin();
        }
    }

    fn thin(&mut self) {
        self.step *= 2.0;
        let mut kept: Vec<[f32; 2]> = Vec::with_capacity(self.points.len() / 2 + 1);
        for p in self.points.drain(..) {
            let far = kept
                .last()
                .is_none_or(|q| f64::from(p[0] - q[0]).hypot(f64::from(p[1] - q[1])) >= self.step);
            if far {
                kept.push(p);
            }
        }
        self.points = kept;
    }

    /// The kept points, in order.
    pub fn points(&self) -> impl ExactSizeIterator<Item = Point> + '_ {
        self.points
            .iter()
            .map(|p| pt(f64::from(p[0]), f64::from(p[1])))
    }

    /// The current step, metres.
    pub fn step(&self) -> f64 {
        self.step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_points_a_step_apart() {
        let mut t = Trace::new(0.1);
        for i in 0..100 {
            t.push(pt(i as f64 * 0.01, 0.0));
        }
        assert_eq!(t.points().len(), 10);
    }

    #[test]
    fn thins_when_too_long() {
        let mut t = Trace::new(0.1);
        for i in 0..(MAX_POINTS + 10) {
            t.push(pt(i as f64 * 0.2, 0.0));
        }
        assert!(t.points().len() <= MAX_POINTS);
        assert!(t.step() > 0.1);
    }
}
