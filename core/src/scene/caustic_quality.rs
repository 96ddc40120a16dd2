//! [`CausticQuality`]: what the caustic pass computes, as the scene file's `caustic_*` keys and `farm render
//! --caustic-quality` set it, and the presets that set its knobs together.
//!
//! A preset is a level: `"low"` is 1, `"medium"` (the default) 2, `"high"` 3, and the numbers
//! 1 ..= [`CausticQuality::MAX_LEVEL`] go on from there. Each level above medium quarters both beam solid angles
//! (beams half as wide, so four times as many where the light sweeps a big specular triangle or a smooth
//! curved one), allows one more split, and halves the weight below which a beam is dropped; each level below
//! does the opposite. Level 2 is the [`CausticQuality::default`] that BENCHMARKS.md's speed against error
//! tables chose. A `caustic_*` key given beside the preset replaces that one knob.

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

/// The knobs that decide the caustics' accuracy and the pass's cost. Part of a scene's render settings, since
/// they decide what preparing the scene makes; none of them depends on the thread count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CausticQuality {
    /// How many times a beam whose corners disagree may be split 1 into 4, counted from its starting size;
    /// what is still inconsistent past it is dropped and counted as lost flux. Capped at
    /// [`CausticQuality::MAX_SUBDIVISION_LIMIT`].
    pub subdivision_limit: u32,
    /// The largest solid angle, in steradians, a beam may have as it leaves the light: larger specular triangles
    /// start out split into 4, 16, ... beams (at most [`CausticQuality::MAX_START_LEVEL`] levels), so a big
    /// mirror made of two triangles still gives a caustic that follows the light's falloff. Zero: every beam
    /// starts as its whole triangle.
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
}

/// A `caustic_quality` value as the scene file or a flag gives it: a preset's name or its level.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum QualityPreset {
    /// `"low"`, `"medium"` or `"high"`, or a level written as a string (a flag's value).
    Name(String),
    /// A level, 1 ..= [`CausticQuality::MAX_LEVEL`].
    Level(i64),
}

impl QualityPreset {
    /// The level it names, or what is wrong with it.
    pub fn level(&self) -> Result<u32, String> {
        let level = match self {
            QualityPreset::Name(name) => match name.trim() {
                "low" => 1,
                "medium" => 2,
                "high" => 3,
                other => other.parse::<i64>().map_err(|_| {
                    format!(
                        "{other:?} is not a preset: use \"low\", \"medium\", \"high\" or a level 1..={}",
                        CausticQuality::MAX_LEVEL
                    )
                })?,
            },
            QualityPreset::Level(level) => *level,
        };
        match u32::try_from(level) {
            Ok(level) if (1..=CausticQuality::MAX_LEVEL).contains(&level) => Ok(level),
            _ => Err(format!("level {level} is not in 1..={}", CausticQuality::MAX_LEVEL)),
        }
    }
}

impl CausticQuality {
    /// Beyond this, 4^limit beams per inconsistent beam would run for hours.
    pub const MAX_SUBDIVISION_LIMIT: u32 = 16;
    /// At most 4^8 = 65536 starting beams per source triangle.
    pub const MAX_START_LEVEL: u32 = 8;
    /// The default preset's level, `"medium"`.
    pub const DEFAULT_LEVEL: u32 = 2;
    /// The finest preset: 4^4 = 256 times the default's beams on a big mirror, already minutes for the
    /// default scene; finer still is a matter for the single knobs.
    pub const MAX_LEVEL: u32 = 6;

    /// The preset of `level` (1 ..= [`CausticQuality::MAX_LEVEL`]; clamped into it).
    pub fn preset(level: u32) -> CausticQuality {
        let steps = level.clamp(1, Self::MAX_LEVEL) as i32 - Self::DEFAULT_LEVEL as i32;
        // Exact powers of two, so a preset is the same bits on every machine.
        let narrower = 4_f64.powi(steps);
        CausticQuality {
            subdivision_limit: (4 + steps) as u32,
            max_beam_solid_angle: 2e-3 / narrower,
            min_beam_solid_angle: 1e-5 / narrower,
            irradiance: IrradianceMode::Interpolated,
            min_weight: 1.0 / 32.0 / 2_f32.powi(steps),
        }
    }

    /// The number of subdivision levels actually used.
    pub fn effective_subdivision_limit(&self) -> u32 {
        self.subdivision_limit.min(Self::MAX_SUBDIVISION_LIMIT)
    }

    /// What is wrong with these knobs, if anything, as the key that is wrong and the problem: the scene file's
    /// keys and a job's settings are checked alike.
    pub fn problem(&self) -> Option<(&'static str, String)> {
        if self.subdivision_limit > Self::MAX_SUBDIVISION_LIMIT {
            return Some((
                "caustic_subdivision_limit",
                format!("{} is more than {}", self.subdivision_limit, Self::MAX_SUBDIVISION_LIMIT),
            ));
        }
        let angles = [
            ("caustic_max_beam_solid_angle", self.max_beam_solid_angle),
            ("caustic_min_beam_solid_angle", self.min_beam_solid_angle),
        ];
        for (key, steradians) in angles {
            // A beam leaving a point light spans at most the whole sphere.
            if !(0.0..=4.0 * std::f64::consts::PI).contains(&steradians) {
                return Some((key, format!("{steradians} is not a solid angle in 0..=4 pi steradians")));
            }
        }
        if !(0.0..=1.0).contains(&self.min_weight) {
            return Some(("caustic_min_weight", format!("{} is not a fraction in 0..=1", self.min_weight)));
        }
        None
    }
}

impl Default for CausticQuality {
    /// The `"medium"` preset.
    fn default() -> Self {
        CausticQuality::preset(Self::DEFAULT_LEVEL)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_preset_is_the_knobs_the_tables_chose() {
        let medium = CausticQuality::default();
        assert_eq!(medium.subdivision_limit, 4);
        assert_eq!(medium.max_beam_solid_angle, 2e-3);
        assert_eq!(medium.min_beam_solid_angle, 1e-5);
        assert_eq!(medium.min_weight, 1.0 / 32.0);
        assert_eq!(medium.irradiance, IrradianceMode::Interpolated);
    }

    #[test]
    fn each_level_quarters_the_beams_and_allows_one_more_split() {
        for level in 1..CausticQuality::MAX_LEVEL {
            let (coarse, fine) = (CausticQuality::preset(level), CausticQuality::preset(level + 1));
            assert_eq!(fine.max_beam_solid_angle * 4.0, coarse.max_beam_solid_angle);
            assert_eq!(fine.min_beam_solid_angle * 4.0, coarse.min_beam_solid_angle);
            assert_eq!(fine.subdivision_limit, coarse.subdivision_limit + 1);
            assert_eq!(fine.min_weight * 2.0, coarse.min_weight);
            assert_eq!(fine.problem(), None);
        }
    }

    #[test]
    fn presets_parse_by_name_and_level_and_refuse_the_rest() {
        let name = |text: &str| QualityPreset::Name(text.into()).level();
        assert_eq!(name("low"), Ok(1));
        assert_eq!(name("medium"), Ok(2));
        assert_eq!(name("high"), Ok(3));
        assert_eq!(name("5"), Ok(5));
        assert_eq!(QualityPreset::Level(6).level(), Ok(6));
        for wrong in [QualityPreset::Level(0), QualityPreset::Level(7), QualityPreset::Level(-1)] {
            assert!(wrong.level().is_err_and(|problem| problem.contains("1..=6")), "{wrong:?}");
        }
        assert!(name("ultra").is_err_and(|problem| problem.contains("\"low\", \"medium\", \"high\"")));
    }

    #[test]
    fn out_of_range_knobs_name_their_key() {
        let wrong = [
            CausticQuality { subdivision_limit: 17, ..CausticQuality::default() },
            CausticQuality { max_beam_solid_angle: f64::NAN, ..CausticQuality::default() },
            CausticQuality { min_beam_solid_angle: -1.0, ..CausticQuality::default() },
            CausticQuality { min_weight: 2.0, ..CausticQuality::default() },
        ];
        let keys: Vec<_> = wrong.iter().map(|quality| quality.problem().map(|(key, _)| key)).collect();
        assert_eq!(
            keys,
            [
                Some("caustic_subdivision_limit"),
                Some("caustic_max_beam_solid_angle"),
                Some("caustic_min_beam_solid_angle"),
                Some("caustic_min_weight")
            ]
        );
    }
}
