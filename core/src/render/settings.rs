//! The per-job render settings: the scene file's `[render]` table with the image size, samples, bounce limit and
//! caustic quality optionally overridden (by `farm render --width ...`, or by a job), and checked again, since a
//! job need not come from a validated scene file.

use crate::scene::render::{exposure_problem, SPP_WITH_ADAPTIVE};
use crate::scene::{CausticQuality, RenderSettings, Sampling, SamplingKnobs};

use super::error::RenderError;

/// Values that replace the scene file's; `None` keeps the file's.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderOverrides {
    /// Image width in pixels.
    pub width: Option<u32>,
    /// Image height in pixels.
    pub height: Option<u32>,
    /// Samples per pixel, a perfect square (grid sampling).
    pub spp: Option<u32>,
    /// The bounce limit.
    pub max_depth: Option<u32>,
    /// Grid or adaptive sampling and adaptive sampling's knobs; switching to adaptive without knobs takes
    /// their defaults.
    pub sampling: SamplingKnobs,
    /// The caustic pass's knobs, all of them (a preset, `--caustic-quality`), replacing the file's preset and
    /// single `caustic_*` keys alike.
    pub caustic_quality: Option<CausticQuality>,
}

impl RenderOverrides {
    /// `base` with these values put in, checked with [`check_settings`].
    pub fn apply(&self, base: &RenderSettings) -> Result<RenderSettings, RenderError> {
        let sampling = Sampling::with(base.sampling, self.sampling)
            .map_err(|(setting, message)| RenderError::InvalidSetting { setting, message })?;
        if sampling != Sampling::Grid && self.spp.is_some() {
            return Err(RenderError::invalid("spp", SPP_WITH_ADAPTIVE));
        }
        // The grid's samples do not carry over into adaptive sampling (which takes one per corner), nor an
        // adaptive file's unused `spp = 1` into a grid asked for without one.
        let spp = match sampling {
            Sampling::Grid => self.spp.unwrap_or(if base.sampling == Sampling::Grid { base.spp } else { 1 }),
            Sampling::Adaptive(_) => 1,
        };
        let settings = RenderSettings {
            width: self.width.unwrap_or(base.width),
            height: self.height.unwrap_or(base.height),
            spp,
            sampling,
            max_depth: self.max_depth.unwrap_or(base.max_depth),
            caustic_quality: self.caustic_quality.unwrap_or(base.caustic_quality),
            ..*base
        };
        check_settings(&settings)?;
        Ok(settings)
    }
}

/// Checks the settings that rendering relies on, with the scene file's limits: the size and samples that
/// bound the memory and the work, a perfect square of samples for the sample grid, and the bounce limit that
/// bounds the recursion, and an exposure whose scale is a finite number.
pub fn check_settings(settings: &RenderSettings) -> Result<(), RenderError> {
    let max_size = RenderSettings::MAX_SIZE;
    for (setting, value) in [("width", settings.width), ("height", settings.height)] {
        if !(1..=max_size).contains(&value) {
            return Err(RenderError::invalid(setting, format!("{value} is not in 1..={max_size}")));
        }
    }
    let spp = settings.spp;
    if !(1..=RenderSettings::MAX_SPP).contains(&spp) {
        return Err(RenderError::invalid("spp", format!("{spp} is not in 1..={}", RenderSettings::MAX_SPP)));
    }
    let side = settings.samples_per_side();
    if side * side != spp {
        return Err(RenderError::invalid("spp", format!("{spp} is not a perfect square (use 1, 4, 9, 16, 25, ...)")));
    }
    if let Sampling::Adaptive(adaptive) = settings.sampling {
        if let Some((setting, message)) = adaptive.problem() {
            return Err(RenderError::InvalidSetting { setting, message });
        }
        if spp != 1 {
            return Err(RenderError::invalid("spp", SPP_WITH_ADAPTIVE));
        }
    }
    if settings.max_depth > RenderSettings::MAX_DEPTH {
        return Err(RenderError::invalid(
            "max_depth",
            format!("{} is more than {}", settings.max_depth, RenderSettings::MAX_DEPTH),
        ));
    }
    if let Some(problem) = exposure_problem(settings.exposure) {
        return Err(RenderError::invalid("exposure", problem));
    }
    if let Some((setting, message)) = settings.caustic_quality.problem() {
        return Err(RenderError::invalid(setting, message));
    }
    Ok(())
}
