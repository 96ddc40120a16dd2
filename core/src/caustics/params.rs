//! [`CausticParams`]: how one caustic pass runs: the [`CausticQuality`] it computes to, its threads, and the
//! [`CausticBudget`] a coordinator holds it to.
//!
//! [`crate::render::PreparedScene::prepare`] takes the quality from the scene's render settings (its
//! `caustic_*` keys); tests and benchmarks pass their own to [`crate::render::PreparedScene::prepare_with`].

use std::time::Instant;

use crate::scene::CausticQuality;

/// How the caustic pass traces: what it computes, and the threads and budget it runs with. None of these change
/// the result with the thread count.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CausticParams {
    /// The knobs that decide the caustics' accuracy: the scene's `caustic_*` keys, or a test's own.
    pub quality: CausticQuality,
    /// Threads for the pass; 0 takes all cores.
    pub threads: usize,
    /// Where the pass gives up ([`super::PassOutcome::OverBudget`]); unlimited by default.
    pub budget: CausticBudget,
}

/// How much work a caustic pass may do before it gives up, for a coordinator that prepares scenes it did not
/// write: the cost of the pass grows with lights times specular triangles times splits, with no bound the scene
/// file states. Within the budget the pass is exactly the unlimited one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CausticBudget {
    /// The most beams traced ([`super::CausticStats::beams`]): the pass's time.
    pub max_beams: u64,
    /// The most caustic triangles stored (before the map is built): the map's memory and the scene blob's size.
    pub max_caustic_triangles: u64,
    /// When the pass gives up however far it got.
    pub deadline: Option<Instant>,
}

impl CausticBudget {
    /// No limit at all: what `farm render` uses on the user's own scene.
    pub const UNLIMITED: CausticBudget =
        CausticBudget { max_beams: u64::MAX, max_caustic_triangles: u64::MAX, deadline: None };
}

impl Default for CausticBudget {
    fn default() -> CausticBudget {
        CausticBudget::UNLIMITED
    }
}
