//! [`RenderSettings`]: the `[render]` table, i.e. how the image is made rather than what is in it, and the
//! camera it is seen from. A job may change any of them; the caustic quality is the one that makes the scene be
//! prepared again (it decides what the caustic pass makes).
//!
//! | key | default | accepted |
//! |---|---|---|
//! | `width`, `height` | 640, 480 | 1 ..= 65536 |
//! | `spp` | 1 | 1 ..= 4096, a perfect square n*n (the samples form an n x n grid in each pixel); grid sampling only |
//! | `sampling`, `threshold`, `max_level` | `"grid"` | see [`crate::scene::sampling`] |
//! | `max_depth` | 5 | 0 ..= 64 |
//! | `ambient` | 0.1 gray | `[r, g, b]` or one number for gray, each >= 0 |
//! | `background` | black | `[r, g, b]` or one number for gray, each >= 0 |
//! | `falloff` | `"none"` | `"none"`, `"inverse_square"` |
//! | `caustics` | `"auto"` | `"auto"`, `"off"` |
//! | `caustic_quality` | `"medium"` | `"low"`, `"medium"`, `"high"`, or a level 1 ..= 6 ([`crate::scene::caustic_quality`]) |
//! | `caustic_subdivision_limit` | the preset's (4) | 0 ..= 16 |
//! | `caustic_max_beam_solid_angle`, `caustic_min_beam_solid_angle` | the preset's (2e-3, 1e-5) | steradians, 0 ..= 4 pi |
//! | `caustic_min_weight` | the preset's (1/32) | 0 ..= 1 |
//! | `caustic_irradiance` | the preset's (`"interpolated"`) | `"interpolated"`, `"constant"` |
//! | `exposure` | 0 | stops, -64 ..= 64: a PNG's linear values are multiplied by 2^exposure |
//! | `tone_map` | `"none"` | `"none"`, `"aces"` (a PNG's values go through the ACES curve after the exposure) |
//!
//! `exposure` and `tone_map` change PNG files only; an EXR keeps the rendered values
//! ([`crate::render::tone`] says why).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::camera::Camera;
use super::caustic_quality::CausticQuality;
use super::error::SceneError;
use super::file::{colour, RenderSection};
use super::sampling::{Adaptive, Sampling, SamplingKnobs};

/// How the image is rendered.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// Where the image is seen from, relative to the prepared scene's anchor: a per-job setting, so one
    /// prepared scene serves every framing (the scene file's `[camera]` is the default).
    pub camera: Camera,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel; always a perfect square so the samples fill a regular grid, which keeps the image
    /// identical however the pixels are split into tiles.
    pub spp: u32,
    /// Where a pixel's rays go: the grid of `spp`, or adaptive corners (then `spp` is 1 and unused).
    pub sampling: Sampling,
    /// How many reflection/refraction bounces a path may take before it is cut off.
    pub max_depth: u32,
    /// Ambient light, multiplied by each material's `ka`, so surfaces no light reaches are not black.
    pub ambient: Vec3,
    /// The colour of rays that leave the scene.
    pub background: Vec3,
    /// How point lights fade with distance.
    pub falloff: Falloff,
    /// Whether caustics are traced.
    pub caustics: CausticsMode,
    /// How finely the caustic pass traces: what preparing the scene makes of its caustics.
    pub caustic_quality: CausticQuality,
    /// A PNG's exposure in stops: its linear values are multiplied by 2^exposure before encoding, so a dim
    /// scene can be brightened without changing its lights.
    pub exposure: f32,
    /// The curve a PNG's values go through after the exposure; none by default, so a PNG stays radiometric.
    pub tone_map: ToneMap,
}

/// How a point light's contribution fades with distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Falloff {
    /// Not at all: the classic Whitted look, and what scenes with unit intensities expect.
    None,
    /// As 1 / distance², physically right, which needs intensities on the scale of the squared distances.
    InverseSquare,
}

/// Whether light focused through refractive or reflective surfaces is traced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CausticsMode {
    /// When the scene has materials that make caustics (reflection or refraction), and not otherwise.
    Auto,
    /// Never, e.g. for a quick preview.
    Off,
}

/// How a PNG's linear values, after the exposure, become the values the sRGB curve encodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ToneMap {
    /// Unchanged: values above 1 clip to white, and a PNG code means a radiance.
    None,
    /// The ACES filmic curve (Stephen Hill's fit of the reference rendering and sRGB output transforms):
    /// highlights roll off to white instead of clipping, for a picture meant for people.
    Aces,
}

impl RenderSettings {
    /// The default image width.
    pub const DEFAULT_WIDTH: u32 = 640;
    /// The default image height.
    pub const DEFAULT_HEIGHT: u32 = 480;
    /// The largest width or height: a 65536 x 65536 image is already 16 GiB of RGBA floats.
    pub const MAX_SIZE: u32 = 65536;
    /// The most samples per pixel (64 x 64).
    pub const MAX_SPP: u32 = 4096;
    /// The default bounce limit.
    pub const DEFAULT_MAX_DEPTH: u32 = 5;
    /// The largest bounce limit; deeper recursion contributes nothing visible and only risks the stack.
    pub const MAX_DEPTH: u32 = 64;
    /// The default ambient light, a dim gray.
    pub const DEFAULT_AMBIENT: Vec3 = Vec3::splat(0.1);
    /// The largest exposure either way, in stops: far beyond any real one, and 2^64 is still a finite `f32`.
    pub const MAX_EXPOSURE: f32 = 64.0;

    /// Applies the defaults to `[render]` and checks every value; `file` names the scene file in errors. The
    /// image is seen from `camera`.
    pub(crate) fn from_section(
        file: &str,
        section: &RenderSection,
        camera: Camera,
    ) -> Result<RenderSettings, SceneError> {
        let width = section.width.unwrap_or(Self::DEFAULT_WIDTH);
        let height = section.height.unwrap_or(Self::DEFAULT_HEIGHT);
        for (key, value) in [("width", width), ("height", height)] {
            if !(1..=Self::MAX_SIZE).contains(&value) {
                return Err(SceneError::invalid(
                    file,
                    format!("[render] {key}"),
                    format!("{value} is not in 1..={}", Self::MAX_SIZE),
                ));
            }
        }
        let spp = section.spp.unwrap_or(1);
        if !(1..=Self::MAX_SPP).contains(&spp) {
            return Err(SceneError::invalid(file, "[render] spp", format!("{spp} is not in 1..={}", Self::MAX_SPP)));
        }
        if !is_perfect_square(spp) {
            return Err(SceneError::invalid(
                file,
                "[render] spp",
                format!("{spp} is not a perfect square (use 1, 4, 9, 16, 25, ...)"),
            ));
        }
        let knobs = SamplingKnobs {
            kind: section.sampling,
            threshold: section.threshold,
            max_level: section.max_level,
            object_edges: section.object_edges,
        };
        let sampling = Sampling::with(Sampling::Grid, knobs)
            .map_err(|(key, problem)| SceneError::invalid(file, format!("[render] {key}"), problem))?;
        if sampling != Sampling::Grid && section.spp.is_some() {
            return Err(SceneError::invalid(file, "[render] spp", SPP_WITH_ADAPTIVE));
        }
        let max_depth = section.max_depth.unwrap_or(Self::DEFAULT_MAX_DEPTH);
        if max_depth > Self::MAX_DEPTH {
            return Err(SceneError::invalid(
                file,
                "[render] max_depth",
                format!("{max_depth} is more than {}", Self::MAX_DEPTH),
            ));
        }
        let ambient = section.ambient.map_or(Self::DEFAULT_AMBIENT, |value| value.vec3());
        let background = section.background.map_or(Vec3::ZERO, |value| value.vec3());
        let exposure = section.exposure.unwrap_or(0.0);
        if let Some(problem) = exposure_problem(exposure) {
            return Err(SceneError::invalid(file, "[render] exposure", problem));
        }
        Ok(RenderSettings {
            camera,
            width,
            height,
            spp,
            sampling,
            max_depth,
            ambient: colour(file, "[render] ambient", ambient)?,
            background: colour(file, "[render] background", background)?,
            falloff: section.falloff.unwrap_or(Falloff::None),
            caustics: section.caustics.unwrap_or(CausticsMode::Auto),
            caustic_quality: caustic_quality(file, section)?,
            exposure,
            tone_map: section.tone_map.unwrap_or(ToneMap::None),
        })
    }

    /// The side of the square grid of samples in each pixel: `sqrt(spp)`.
    pub fn samples_per_side(&self) -> u32 {
        self.spp.isqrt()
    }

    /// The most primary rays a pixel can take: `spp` on the grid, the deepest level's corners when adaptive;
    /// what a farm's `--max-spp` bounds.
    pub fn max_samples_per_pixel(&self) -> u32 {
        match self.sampling {
            Sampling::Grid => self.spp,
            Sampling::Adaptive(adaptive) => adaptive.max_samples(),
        }
    }
}

/// Why `spp` cannot go with adaptive sampling, for the scene file and a job's overrides alike.
pub(crate) const SPP_WITH_ADAPTIVE: &str =
    "applies to grid sampling; adaptive sampling takes threshold and max_level (or use sampling = \"grid\")";

impl RenderSettings {
    /// A one-line description of the sampling, for summaries and job lists: `spp 16` or
    /// `adaptive (threshold 0.1, max level 4)`.
    pub fn sampling_label(&self) -> String {
        match self.sampling {
            Sampling::Grid => format!("spp {}", self.spp),
            Sampling::Adaptive(Adaptive { threshold, max_level, object_edges }) => {
                let edges = if object_edges { "" } else { ", no object edges" };
                format!("adaptive (threshold {threshold}, max level {max_level}{edges})")
            }
        }
    }
}

/// What is wrong with an exposure, if anything: the scene file and a job's settings are checked alike.
pub(crate) fn exposure_problem(exposure: f32) -> Option<String> {
    let limit = RenderSettings::MAX_EXPOSURE;
    (!(-limit..=limit).contains(&exposure)).then(|| format!("{exposure} is not in -{limit}..={limit} stops"))
}

/// `caustic_quality`'s preset with the single `caustic_*` keys put in, checked.
fn caustic_quality(file: &str, section: &RenderSection) -> Result<CausticQuality, SceneError> {
    let level = match &section.caustic_quality {
        Some(preset) => {
            preset.level().map_err(|problem| SceneError::invalid(file, "[render] caustic_quality", problem))?
        }
        None => CausticQuality::DEFAULT_LEVEL,
    };
    let preset = CausticQuality::preset(level);
    let quality = CausticQuality {
        subdivision_limit: section.caustic_subdivision_limit.unwrap_or(preset.subdivision_limit),
        max_beam_solid_angle: section.caustic_max_beam_solid_angle.unwrap_or(preset.max_beam_solid_angle),
        min_beam_solid_angle: section.caustic_min_beam_solid_angle.unwrap_or(preset.min_beam_solid_angle),
        irradiance: section.caustic_irradiance.unwrap_or(preset.irradiance),
        min_weight: section.caustic_min_weight.unwrap_or(preset.min_weight),
    };
    match quality.problem() {
        Some((key, problem)) => Err(SceneError::invalid(file, format!("[render] {key}"), problem)),
        None => Ok(quality),
    }
}

/// Whether `n` is `k * k` for some integer `k`.
fn is_perfect_square(n: u32) -> bool {
    let root = n.isqrt();
    root.checked_mul(root) == Some(n)
}
