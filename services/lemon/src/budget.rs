//! Time budgets without a clock: the planner asks a [`Budget`] whether it must stop, the caller
//! decides (a deadline on its own clock, a cancellation flag, a step count in tests).
//!
//! When the budget is exhausted every stage stops its search and keeps what it has, so the planner
//! always returns a complete plan (every lane kept is linked) and says in [`crate::Plan::cut`] what
//! was cut short.

use std::cell::Cell;

/// Asked by the planner at its loops' heads; once it answers `true` it must keep answering `true`.
pub trait Budget {
    /// True when the planner must stop searching and return what it has.
    fn exhausted(&self) -> bool;
}

/// Never exhausted (the stages still have their own fixed bounds).
#[derive(Debug, Clone, Copy, Default)]
pub struct Unlimited;

impl Budget for Unlimited {
    fn exhausted(&self) -> bool {
        false
    }
}

/// Exhausted after a fixed number of questions: a deterministic budget for tests.
#[derive(Debug)]
pub struct Steps {
    left: Cell<u64>,
}

impl Steps {
    /// A budget that answers `false` to the first `n` questions.
    pub fn new(n: u64) -> Steps {
        Steps { left: Cell::new(n) }
    }
}

impl Budget for Steps {
    fn exhausted(&self) -> bool {
        let left = self.left.get();
        if left == 0 {
            return true;
        }
        self.left.set(left - 1);
        false
    }
}

impl<F: Fn() -> bool> Budget for F {
    fn exhausted(&self) -> bool {
        self()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_run_out_and_stay_out() {
        let b = Steps::new(2);
        assert!(!b.exhausted() && !b.exhausted());
        assert!(b.exhausted() && b.exhausted());
        assert!(!Unlimited.exhausted());
        let flag = std::sync::atomic::AtomicBool::new(true);
        let f = || flag.load(std::sync::atomic::Ordering::Relaxed);
        assert!(f.exhausted());
    }
}
