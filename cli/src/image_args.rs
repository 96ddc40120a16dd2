//! [`ImageArgs`]: the arguments `farm render` and `farm submit` share: the scene, the image file, and the
//! settings that replace the scene file's. Both commands make the same image from them, byte for byte.

use std::path::PathBuf;

use anyhow::bail;
use farm_core::render::default_scene::DEFAULT_SCENE_NAME;
use farm_core::render::{ImageFormat, RenderOverrides};
use farm_core::scene::{CausticQuality, QualityPreset, SamplingKind, SamplingKnobs};

/// The scene, the image file, and the settings replacing the scene file's.
#[derive(Debug, Clone, clap::Args)]
pub struct ImageArgs {
    /// The scene file (TOML); without one, the built-in Cornell box with a mirror and a glass ball.
    pub scene: Option<PathBuf>,
    /// The image to write: .png (8-bit sRGB, or 16-bit with --png16) or .exr (linear float).
    #[arg(short, long, default_value = "render.png")]
    pub output: PathBuf,
    /// Image width in pixels (default: the scene file's).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (default: the scene file's).
    #[arg(long)]
    pub height: Option<u32>,
    /// Samples per pixel, a perfect square: n*n samples on a grid (default: the scene file's).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Reflection/refraction bounce limit (default: the scene file's).
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Where a pixel's rays go: "grid" (--spp of them on a regular grid) or "adaptive" (its corners, each
    /// square split in four where its corners differ) (default: the scene file's).
    #[arg(long, value_parser = parse_sampling)]
    pub sampling: Option<SamplingKind>,
    /// Adaptive sampling: split a square when its corners' linear radiances differ by more than this in some
    /// channel (default: the scene file's, else 0.1).
    #[arg(long)]
    pub threshold: Option<f32>,
    /// Adaptive sampling: the deepest level, 0 to 5; level k takes at most (2^k + 1)^2 samples a pixel
    /// (default: the scene file's, else 4).
    #[arg(long)]
    pub max_level: Option<u32>,
    /// The caustic pass's preset: low, medium, high or a level 1-6, replacing the scene file's caustic_quality
    /// and caustic_* keys (higher: finer beams, a longer pass, a smaller caustic error; on the farm, a quality
    /// its coordinator has not prepared the scene with prepares it again).
    #[arg(long, value_parser = parse_caustic_quality)]
    pub caustic_quality: Option<u32>,
    /// Write a 16-bit PNG instead of an 8-bit one.
    #[arg(long)]
    pub png16: bool,
}

impl ImageArgs {
    /// The image file's format: its extension's, 16-bit with `--png16`. Checked before any work, so a
    /// mistyped name fails at once rather than after the render.
    pub fn format(&self) -> anyhow::Result<ImageFormat> {
        Ok(match (ImageFormat::from_path(&self.output)?, self.png16) {
            (ImageFormat::Png8, true) => ImageFormat::Png16,
            (ImageFormat::Exr, true) => bail!("--png16 applies to PNG output only; an EXR always holds 32-bit floats"),
            (format, _) => format,
        })
    }

    /// The size, samples, sampling and depth that replace the scene file's.
    pub fn overrides(&self) -> RenderOverrides {
        RenderOverrides {
            width: self.width,
            height: self.height,
            spp: self.spp,
            max_depth: self.max_depth,
            sampling: SamplingKnobs {
                kind: self.sampling,
                threshold: self.threshold,
                max_level: self.max_level,
                object_edges: None,
            },
            caustic_quality: self.caustic_quality.map(CausticQuality::preset),
        }
    }

    /// How messages name the scene: its file, or the built-in scene's name.
    pub fn scene_name(&self) -> String {
        match &self.scene {
            Some(path) => path.display().to_string(),
            None => DEFAULT_SCENE_NAME.to_owned(),
        }
    }
}

/// `--sampling`'s value.
fn parse_sampling(value: &str) -> Result<SamplingKind, String> {
    match value {
        "grid" => Ok(SamplingKind::Grid),
        "adaptive" => Ok(SamplingKind::Adaptive),
        other => Err(format!("{other:?} is not a sampling: use grid or adaptive")),
    }
}

/// `--caustic-quality`: a preset's name or level, as the scene file's `caustic_quality` takes it; the level.
fn parse_caustic_quality(value: &str) -> Result<u32, String> {
    QualityPreset::Name(value.to_owned()).level()
}
