//! [`Sampling`]: where a pixel's primary rays go, the `[render]` keys `sampling`, `threshold` and `max_level`.
//!
//! - `"grid"` (the default): `spp = n * n` rays on a regular grid in every pixel
//!   ([`crate::render::tile`]).
//! - `"adaptive"`: Whitted's adaptive supersampling (1980). The pixel's four corners are sampled; where they
//!   differ, the square is split into four and the new corners sampled, down to `max_level`
//!   ([`crate::render::adaptive`] gives the exact rule and why it keeps the bytes independent of the tiling).
//!
//! | key | default | accepted |
//! |---|---|---|
//! | `sampling` | `"grid"` | `"grid"`, `"adaptive"` |
//! | `threshold` | [`Adaptive::DEFAULT_THRESHOLD`] | a finite number >= 0: the largest difference in linear radiance, in any one channel, between the corners of a square that is not split |
//! | `max_level` | [`Adaptive::DEFAULT_MAX_LEVEL`] | 0 ..= [`Adaptive::MAX_LEVEL`]; level k has (2^k + 1)^2 corner samples, counted as the pixel's samples against a farm's `--max-spp` |
//! | `object_edges` | `true` | whether corners that saw different objects (`[[mesh]]` or shape tables) or materials split a square whatever their radiance |
//!
//! `threshold` and `max_level` belong to adaptive sampling and `spp` to the grid: giving one with the other
//! sampling is an error rather than a setting silently unused.

use serde::{Deserialize, Serialize};

/// How a pixel's primary rays are placed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Sampling {
    /// `spp = n * n` rays on a regular `n x n` grid in every pixel.
    Grid,
    /// Corners first, squares split where their corners differ.
    Adaptive(Adaptive),
}

/// The knobs of adaptive sampling.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Adaptive {
    /// A square is split when, in some channel, its corners' linear radiances differ by more than this (largest
    /// minus smallest). 0 splits wherever the corners differ at all.
    pub threshold: f32,
    /// The deepest subdivision: a pixel is at most `2^max_level x 2^max_level` squares, so it bounds a pixel's
    /// samples at `(2^max_level + 1)^2`.
    pub max_level: u32,
    /// Whether corners that saw different objects or materials split the square whatever their radiance, so
    /// that a silhouette against an equal colour is refined too.
    pub object_edges: bool,
}

/// The `sampling` key's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplingKind {
    /// [`Sampling::Grid`].
    Grid,
    /// [`Sampling::Adaptive`].
    Adaptive,
}

impl Adaptive {
    /// The default threshold, chosen from BENCHMARKS.md's adaptive-sampling table.
    pub const DEFAULT_THRESHOLD: f32 = 0.1;
    /// The default depth, chosen from the same table.
    pub const DEFAULT_MAX_LEVEL: u32 = 4;
    /// The deepest level: 5 gives at most 33 x 33 = 1089 samples a pixel; level 6 (4225) would pass
    /// [`crate::scene::RenderSettings::MAX_SPP`].
    pub const MAX_LEVEL: u32 = 5;

    /// The most samples a pixel can take: the corners of a `2^max_level` grid.
    pub fn max_samples(&self) -> u32 {
        let side = (1u32 << self.max_level.min(Self::MAX_LEVEL)) + 1;
        side * side
    }

    /// What is wrong with these knobs, if anything, as `(key, problem)`: the scene file and a job's settings
    /// are checked alike.
    pub(crate) fn problem(&self) -> Option<(&'static str, String)> {
        if !(self.threshold.is_finite() && self.threshold >= 0.0) {
            return Some(("threshold", format!("{} is not a finite number >= 0", self.threshold)));
        }
        if self.max_level > Self::MAX_LEVEL {
            return Some(("max_level", format!("{} is more than {}", self.max_level, Self::MAX_LEVEL)));
        }
        None
    }
}

impl Default for Adaptive {
    fn default() -> Adaptive {
        Adaptive { threshold: Self::DEFAULT_THRESHOLD, max_level: Self::DEFAULT_MAX_LEVEL, object_edges: true }
    }
}

/// The sampling keys as given, each `None` when not: a scene file's `[render]` or a job's overrides.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SamplingKnobs {
    /// `sampling`.
    pub kind: Option<SamplingKind>,
    /// `threshold`.
    pub threshold: Option<f32>,
    /// `max_level`.
    pub max_level: Option<u32>,
    /// `object_edges`.
    pub object_edges: Option<bool>,
}

impl Sampling {
    /// This sampling's kind, the value of the `sampling` key.
    pub fn kind(&self) -> SamplingKind {
        match self {
            Sampling::Grid => SamplingKind::Grid,
            Sampling::Adaptive(_) => SamplingKind::Adaptive,
        }
    }

    /// The sampling that `knobs` describe over `base` (the settings being overridden, or the grid for a scene
    /// file). Switching to adaptive without
    /// knobs takes the defaults; a knob given for the grid is an error naming it.
    pub fn with(base: Sampling, knobs: SamplingKnobs) -> Result<Sampling, (&'static str, String)> {
        let SamplingKnobs { kind, threshold, max_level, object_edges } = knobs;
        match kind.unwrap_or(base.kind()) {
            SamplingKind::Grid => {
                let stray = threshold
                    .map(|_| "threshold")
                    .or(max_level.map(|_| "max_level"))
                    .or(object_edges.map(|_| "object_edges"));
                match stray {
                    Some(key) => Err((key, "applies to adaptive sampling; this render samples a grid".into())),
                    None => Ok(Sampling::Grid),
                }
            }
            SamplingKind::Adaptive => {
                let base = match base {
                    Sampling::Adaptive(adaptive) => adaptive,
                    Sampling::Grid => Adaptive::default(),
                };
                let adaptive = Adaptive {
                    threshold: threshold.unwrap_or(base.threshold),
                    max_level: max_level.unwrap_or(base.max_level),
                    object_edges: object_edges.unwrap_or(base.object_edges),
                };
                match adaptive.problem() {
                    Some(problem) => Err(problem),
                    None => Ok(Sampling::Adaptive(adaptive)),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_level_has_the_corners_of_its_grid() {
        let samples = |max_level| Adaptive { threshold: 0.0, max_level, object_edges: true }.max_samples();
        assert_eq!([samples(0), samples(1), samples(3), samples(5)], [4, 9, 81, 1089]);
    }

    #[test]
    fn knobs_belong_to_their_sampling() {
        let adaptive_with =
            |knobs| Sampling::with(Sampling::Grid, SamplingKnobs { kind: Some(SamplingKind::Adaptive), ..knobs });
        let adaptive = adaptive_with(SamplingKnobs { max_level: Some(2), ..Default::default() });
        let two = Adaptive { max_level: 2, ..Adaptive::default() };
        assert_eq!(adaptive, Ok(Sampling::Adaptive(two)));
        let kept =
            Sampling::with(Sampling::Adaptive(two), SamplingKnobs { threshold: Some(0.5), ..Default::default() });
        assert_eq!(kept, Ok(Sampling::Adaptive(Adaptive { threshold: 0.5, ..two })));
        let stray = Sampling::with(Sampling::Grid, SamplingKnobs { threshold: Some(0.1), ..Default::default() });
        assert_eq!(stray.map_err(|(key, _)| key), Err("threshold"));
        let edges = Sampling::with(Sampling::Grid, SamplingKnobs { object_edges: Some(false), ..Default::default() });
        assert_eq!(edges.map_err(|(key, _)| key), Err("object_edges"));
        let deep = adaptive_with(SamplingKnobs { max_level: Some(6), ..Default::default() });
        assert_eq!(deep.map_err(|(key, _)| key), Err("max_level"));
        let negative = adaptive_with(SamplingKnobs { threshold: Some(-1.0), ..Default::default() });
        assert_eq!(negative.map_err(|(key, _)| key), Err("threshold"));
        let nan = adaptive_with(SamplingKnobs { threshold: Some(f32::NAN), ..Default::default() });
        assert_eq!(nan.map_err(|(key, _)| key), Err("threshold"));
        let back = Sampling::with(
            Sampling::Adaptive(two),
            SamplingKnobs { kind: Some(SamplingKind::Grid), ..Default::default() },
        );
        assert_eq!(back, Ok(Sampling::Grid));
    }
}
