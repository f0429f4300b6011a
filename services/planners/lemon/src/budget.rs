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

    /// Share of the budget used so far, 0 to 1 (1 = exhausted). The planner gives each stage a
    /// share, so that an early stage cannot leave nothing to the links. Budgets that cannot tell
    /// answer 0 until they are exhausted.
    fn used(&self) -> f64 {
        if self.exhausted() {
            1.0
        } else {
            0.0
        }
    }
}

/// A budget from a closure returning the share used (elapsed / limit, say); exhausted at 1.
pub struct Fraction<F: Fn() -> f64>(pub F);

impl<F: Fn() -> f64> Budget for Fraction<F> {
    fn exhausted(&self) -> bool {
        self.used() >= 1.0
    }
    fn used(&self) -> f64 {
        let u = (self.0)();
        if u.is_nan() {
            1.0
        } else {
            u.clamp(0.0, 1.0)
        }
    }
}

/// The part of `inner` up to `until` (a share, 0 to 1): exhausted once `inner` has used that much.
pub struct Share<'a> {
    /// The whole budget.
    pub inner: &'a dyn Budget,
    /// Share of `inner` after which this one is exhausted.
    pub until: f64,
}

impl Budget for Share<'_> {
    fn exhausted(&self) -> bool {
        self.inner.exhausted() || self.inner.used() >= self.until
    }
    fn used(&self) -> f64 {
        if self.until <= 0.0 {
            return 1.0;
        }
        (self.inner.used() / self.until).min(1.0)
    }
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

impl Steps {
    fn consume(&self) -> bool {
        let left = self.left.get();
        if left == 0 {
            return true;
        }
        self.left.set(left - 1);
        false
    }
}

impl Budget for Steps {
    fn exhausted(&self) -> bool {
        self.consume()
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
        let half = std::cell::Cell::new(0.5);
        let whole = Fraction(|| half.get());
        let first = Share {
            inner: &whole,
            until: 0.4,
        };
        let second = Share {
            inner: &whole,
            until: 0.8,
        };
        assert!(first.exhausted() && !second.exhausted() && !whole.exhausted());
        assert!((second.used() - 0.625).abs() < 1e-12);
        half.set(1.5);
        assert!(whole.exhausted() && second.exhausted() && whole.used() == 1.0);
        assert!(Fraction(|| f64::NAN).exhausted());
    }
}
