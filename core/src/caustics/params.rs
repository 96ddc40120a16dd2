//! [`CausticParams`]: the knobs of the caustic pass, which trade its time against the caustics' accuracy.
//!
//! They are not scene-file keys (yet): [`crate::render::PreparedScene::prepare`] uses the defaults, which the
//! speed against error tables of BENCHMARKS.md chose, and tests and benchmarks pass their own to
//! [`crate::render::PreparedScene::prepare_with`].

use std::time::Instant;

use serde::{Deserialize, Serialize};

/// How the irradiance varies over one caustic triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IrradianceMode {
    /// The seed's: the beam's flux over its area, the same everywhere on the triangle; converges linearly with
    /// the beam size, and shows the beams as facets.
    Constant,
    /// Each corner gets the irradiance of all beams sharing it, linearly interpolated in between: smooth, and
    /// converging as the square of the beam size.
    Interpolated,
}

/// How the caustic pass traces. None of these change the result with the thread count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CausticParams {
    /// How many times a beam whose corners disagree may be split 1 into 4, counted from its starting size;
    /// what is still inconsistent past it is dropped and counted as lost flux. Capped at
    /// [`CausticParams::MAX_SUBDIVISION_LIMIT`].
    pub subdivision_limit: u32,
    /// The largest solid angle, in steradians, a beam may have as it leaves the light: larger specular triangles
    /// start out split into 4, 16, ... beams (at most [`CausticParams::MAX_START_LEVEL`] levels), so a big
    /// mirror made of two triangles still gives a caustic that follows the light's falloff. Not positive or not
    /// finite: every beam starts as its whole triangle.
    pub max_beam_solid_angle: f64,
    /// The smallest solid angle, in steradians, a beam may be split down to: a narrower beam whose corners
    /// disagree is handled as at the subdivision limit. On a finely tessellated glass (nefertiti's 100,000
    /// facets) every facet edge makes a beam's corners disagree; splitting below this costs much and changes
    /// nothing visible.
    pub min_beam_solid_angle: f64,
    /// Constant or interpolated irradiance per caustic triangle.
    pub irradiance: IrradianceMode,
    /// A beam carrying less than this fraction of what left the light (the product of the reflection and
    /// refraction weights along its path, per channel) is not followed further: below it a caustic cannot
    /// show next to the direct light, and glass would otherwise spawn beams for every weak internal reflection.
    pub min_weight: f32,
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

impl CausticParams {
    /// Beyond this, 4^limit beams per inconsistent beam would run for hours.
    pub const MAX_SUBDIVISION_LIMIT: u32 = 16;
    /// At most 4^8 = 65536 starting beams per source triangle.
    pub const MAX_START_LEVEL: u32 = 8;

    /// The number of subdivision levels actually used.
    pub fn effective_subdivision_limit(&self) -> u32 {
        self.subdivision_limit.min(Self::MAX_SUBDIVISION_LIMIT)
    }
}

impl Default for CausticParams {
    /// The defaults BENCHMARKS.md chose from its speed against error tables.
    fn default() -> Self {
        CausticParams {
            subdivision_limit: 4,
            max_beam_solid_angle: 2e-3,
            min_beam_solid_angle: 1e-5,
            irradiance: IrradianceMode::Interpolated,
            min_weight: 1.0 / 32.0,
            threads: 0,
            budget: CausticBudget::UNLIMITED,
        }
    }
}
