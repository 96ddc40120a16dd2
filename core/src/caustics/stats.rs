//! [`CausticStats`]: what the caustic pass did, for `farm render`'s summary and the benchmarks.
//!
//! Fluxes are the mean over the three colour channels, in the light's units (watts for a light whose
//! `color * intensity` is in watts per steradian under `inverse_square`). What left the lights towards specular
//! triangles is accounted for: `launched = deposited + lost + cut + shadowed + escaped + absorbed`, exactly (to
//! rounding) for mirrors; with glass the Fresnel weights are averaged over each beam's corners, and so differ a
//! little between a beam and its four children, and a split beam's child shadowed on the way to its parent's
//! surface counts its whole flux as shadowed.

use std::ops::AddAssign;

use serde::{Deserialize, Serialize};

/// Whether the pass ran, and if not why.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PassOutcome {
    /// The scene's `caustics = "off"`.
    #[default]
    Off,
    /// `caustics = "auto"`, but no light reaches the front of a mirror or either side of a glass triangle.
    NothingReachable,
    /// The beams were traced.
    Traced,
    /// The pass gave up at a limit of its [`CausticBudget`](super::CausticBudget), and the map is empty.
    OverBudget(BudgetLimit),
}

/// Which limit of a [`CausticBudget`](super::CausticBudget) a pass crossed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BudgetLimit {
    /// `max_beams`.
    Beams,
    /// `max_caustic_triangles`.
    CausticTriangles,
    /// `deadline`.
    Time,
}

/// Counts and flux sums of one caustic pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CausticStats {
    /// Whether the pass ran.
    pub outcome: PassOutcome,
    /// Wall time of the pass, in seconds: what it adds to preparing the scene. Not serialized, so the same scene
    /// prepared twice gives the same scene blob, byte for byte (and the same content hash); a decoded scene reads 0.
    #[serde(skip)]
    pub pass_seconds: f64,
    /// Pairs of a light and a specular triangle it can reach: the sources of beams.
    pub sources: u64,
    /// Beams traced: every time the three corners of a beam were followed one step (from the light to its
    /// source triangle, or from one surface to the next).
    pub beams: u64,
    /// Beams split 1 into 4, because their corners disagreed or they left the light too wide.
    pub subdivisions: u64,
    /// Beams still inconsistent at the subdivision limit, dropped.
    pub dropped_beams: u64,
    /// Caustic triangles stored on receivers, after clipping.
    pub caustic_triangles: u64,
    /// Triangles that hold at least one caustic triangle.
    pub receivers: u64,
    /// Flux that left the lights towards the specular triangles they reach.
    pub launched_flux: f64,
    /// Flux stored in caustic triangles: the sum of irradiance times area (of the constant irradiance, in
    /// interpolated mode too).
    pub deposited_flux: f64,
    /// Flux the method could not place: dropped at the subdivision limit, landing beyond every receiver of its
    /// plane, or spread over a focus smaller than the bound on concentration.
    pub lost_flux: f64,
    /// The part of `lost_flux` dropped at the subdivision limit.
    pub lost_at_limit_flux: f64,
    /// Flux in beams not followed by choice: weaker than the minimum weight, or past `max_depth` events.
    pub cut_flux: f64,
    /// Flux towards specular triangles that an occluder keeps from them.
    pub shadowed_flux: f64,
    /// Flux that leaves the scene.
    pub escaped_flux: f64,
    /// Flux that the specular surfaces do not pass on (weights below 1), or that lands on black receivers.
    pub absorbed_flux: f64,
}

impl CausticStats {
    /// The lost flux as a fraction of the launched flux (0 when nothing was launched).
    pub fn lost_fraction(&self) -> f64 {
        if self.launched_flux > 0.0 {
            self.lost_flux / self.launched_flux
        } else {
            0.0
        }
    }
}

impl AddAssign for CausticStats {
    /// Adds the counts and fluxes of `other`; the outcome and time stay this one's.
    fn add_assign(&mut self, other: CausticStats) {
        self.sources += other.sources;
        self.beams += other.beams;
        self.subdivisions += other.subdivisions;
        self.dropped_beams += other.dropped_beams;
        self.caustic_triangles += other.caustic_triangles;
        self.receivers += other.receivers;
        self.launched_flux += other.launched_flux;
        self.deposited_flux += other.deposited_flux;
        self.lost_flux += other.lost_flux;
        self.lost_at_limit_flux += other.lost_at_limit_flux;
        self.cut_flux += other.cut_flux;
        self.shadowed_flux += other.shadowed_flux;
        self.escaped_flux += other.escaped_flux;
        self.absorbed_flux += other.absorbed_flux;
    }
}
