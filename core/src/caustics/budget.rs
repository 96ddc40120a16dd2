//! [`Meter`]: what the threads of one caustic pass have spent of its [`CausticBudget`], and whether it is
//! spent.
//!
//! Each thread counts its own beams and caustic triangles and reports them every [`REPORT_EVERY`] beams, when
//! the deadline is also looked at: a few atomic additions and one clock read per thousand beams, against the
//! octree queries of each beam. Once a limit is crossed every thread sees it at its next beam and unwinds, so a
//! pass over its budget stops within a report's worth of beams per thread.

use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::time::Instant;

use super::params::CausticBudget;
use super::stats::BudgetLimit;

/// How many beams a thread traces between two reports.
pub(crate) const REPORT_EVERY: u64 = 1024;

/// The budget of one pass and what its threads reported so far.
#[derive(Debug)]
pub(crate) struct Meter {
    /// The limits.
    budget: CausticBudget,
    /// Beams reported by every thread.
    beams: AtomicU64,
    /// Caustic triangles reported by every thread.
    caustic_triangles: AtomicU64,
    /// The limit crossed first: 0 for none, else [`code`]'s.
    crossed: AtomicU8,
}

/// The meter's code for a limit (0 means none).
fn code(limit: BudgetLimit) -> u8 {
    match limit {
        BudgetLimit::Beams => 1,
        BudgetLimit::CausticTriangles => 2,
        BudgetLimit::Time => 3,
    }
}

impl Meter {
    /// Nothing spent of `budget` yet.
    pub fn new(budget: CausticBudget) -> Meter {
        Meter { budget, beams: AtomicU64::new(0), caustic_triangles: AtomicU64::new(0), crossed: AtomicU8::new(0) }
    }

    /// Adds what a thread spent since its last report, and marks the first limit crossed.
    pub fn report(&self, beams: u64, caustic_triangles: u64) {
        let beams = self.beams.fetch_add(beams, Ordering::Relaxed).saturating_add(beams);
        let triangles =
            self.caustic_triangles.fetch_add(caustic_triangles, Ordering::Relaxed).saturating_add(caustic_triangles);
        let crossed = if beams > self.budget.max_beams {
            Some(BudgetLimit::Beams)
        } else if triangles > self.budget.max_caustic_triangles {
            Some(BudgetLimit::CausticTriangles)
        } else if self.budget.deadline.is_some_and(|deadline| Instant::now() >= deadline) {
            Some(BudgetLimit::Time)
        } else {
            None
        };
        if let Some(limit) = crossed {
            let _ = self.crossed.compare_exchange(0, code(limit), Ordering::Relaxed, Ordering::Relaxed);
        }
    }

    /// The limit crossed, if one was.
    pub fn crossed(&self) -> Option<BudgetLimit> {
        match self.crossed.load(Ordering::Relaxed) {
            1 => Some(BudgetLimit::Beams),
            2 => Some(BudgetLimit::CausticTriangles),
            3 => Some(BudgetLimit::Time),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use super::Meter;
    use crate::caustics::{BudgetLimit, CausticBudget};

    #[test]
    fn the_first_limit_crossed_is_kept() {
        let meter = Meter::new(CausticBudget { max_beams: 10, max_caustic_triangles: 5, deadline: None });
        meter.report(10, 5);
        assert_eq!(meter.crossed(), None, "the limits themselves are allowed");
        meter.report(0, 1);
        assert_eq!(meter.crossed(), Some(BudgetLimit::CausticTriangles));
        meter.report(1, 0);
        assert_eq!(meter.crossed(), Some(BudgetLimit::CausticTriangles));
        let late = Meter::new(CausticBudget { deadline: Some(Instant::now()), ..CausticBudget::UNLIMITED });
        late.report(1, 0);
        assert_eq!(late.crossed(), Some(BudgetLimit::Time));
    }
}
