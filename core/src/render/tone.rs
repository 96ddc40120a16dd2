//! [`ViewTransform`]: from the rendered linear values to the values a PNG encodes, a step of its own between
//! rendering and quantisation: first the exposure (`[render] exposure`, in stops), then the tone curve
//! (`[render] tone_map`). The sRGB curve and the rounding to codes come after, in the encoder.
//!
//! # PNG only
//! An EXR holds the rendered values unchanged, exposure included. It is the radiometric record of the render,
//! for compositing, comparing and tone mapping elsewhere, and whatever reads it applies its own exposure. With
//! the exposure baked in, an EXR value would no longer mean the radiance the scene's lights produce, and an
//! EXR later turned into a PNG with the job's settings would get the exposure twice. A PNG is a picture of
//! that record, so the picture's settings belong to it alone. [`ViewTransform::for_output`] is where this is
//! decided, for `farm render` and the farm's workers alike.
//!
//! # Exposure
//! Every value is multiplied by `2^exposure`. For whole stops the factor is an exact power of two, so `+1`
//! doubles every value exactly; other stops take it from `libm`, so the bytes are the same on every machine.
//!
//! # ACES
//! Stephen Hill's fit (BakingLab's `ACES.hlsl`) of the ACES reference rendering transform followed by the
//! sRGB output transform: linear sRGB into the space where the reference transform's saturation is applied
//! (one 3x3 matrix), the rational curve `(v (v + 0.0245786) - 0.000090537) / (v (0.983729 v + 0.432951) +
//! 0.238081)` per channel, back to linear sRGB (another 3x3 matrix), clamped to `[0, 1]`. Highlights roll off
//! towards white instead of clipping channel by channel, and bright colours desaturate as on film. Like the
//! reference transform it puts scene mid-gray 0.18 at 0.106 on the display and a white of 1 at 0.619, so an
//! ACES picture is darker than the plain one: about `exposure = 0.75` brings mid-gray back to where it was.
//!
//! Each pixel's result depends on that pixel alone, so tiles can be mapped on the workers one by one and the
//! image is the same as mapping it whole.

use std::borrow::Cow;

use crate::scene::{RenderSettings, ToneMap};

use super::encode::ImageFormat;
use super::image::Image;

/// The exposure and tone curve applied to linear values before the sRGB curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewTransform {
    /// `2^exposure`, the factor on every linear value, worked out once.
    scale: f32,
    /// The curve after the scale.
    tone_map: ToneMap,
}

impl ViewTransform {
    /// No change: what an EXR gets, and a PNG with the default settings.
    pub const IDENTITY: ViewTransform = ViewTransform { scale: 1.0, tone_map: ToneMap::None };

    /// Multiplies by `2^exposure`, then applies `tone_map`. The exposure should be one that
    /// [`check_settings`](super::check_settings) accepts; a NaN one makes every pixel black.
    pub fn new(exposure: f32, tone_map: ToneMap) -> ViewTransform {
        ViewTransform { scale: exposure_scale(exposure), tone_map }
    }

    /// What a file of `format` gets from `settings`: their exposure and tone curve for a PNG, nothing for an
    /// EXR (see the module's documentation).
    pub fn for_output(settings: &RenderSettings, format: ImageFormat) -> ViewTransform {
        match format {
            ImageFormat::Png8 | ImageFormat::Png16 => ViewTransform::new(settings.exposure, settings.tone_map),
            ImageFormat::Exr => ViewTransform::IDENTITY,
        }
    }

    /// Whether every value stays as it is, so the pixels need not be copied.
    pub fn is_identity(&self) -> bool {
        *self == ViewTransform::IDENTITY
    }

    /// One pixel's values, NaN taken as 0 (as the encoder takes it).
    pub fn pixel(&self, rgb: [f32; 3]) -> [f32; 3] {
        let exposed = rgb.map(|value| if value.is_nan() { 0.0 } else { value * self.scale });
        match self.tone_map {
            ToneMap::None => exposed,
            ToneMap::Aces => aces(exposed),
        }
    }

    /// Every pixel's values; borrowed unchanged for the identity.
    pub fn pixels<'a>(&self, pixels: &'a [[f32; 3]]) -> Cow<'a, [[f32; 3]]> {
        if self.is_identity() {
            Cow::Borrowed(pixels)
        } else {
            Cow::Owned(pixels.iter().map(|&pixel| self.pixel(pixel)).collect())
        }
    }

    /// The whole image's values; borrowed unchanged for the identity.
    pub fn image<'a>(&self, image: &'a Image) -> Cow<'a, Image> {
        if self.is_identity() {
            Cow::Borrowed(image)
        } else {
            Cow::Owned(image.map_pixels(|pixel| self.pixel(pixel)))
        }
    }
}

/// `2^stops`: exact for whole stops, from `libm` otherwise.
fn exposure_scale(stops: f32) -> f32 {
    if stops.fract() == 0.0 && stops.abs() <= 127.0 {
        libm::ldexpf(1.0, stops as i32)
    } else {
        libm::exp2(f64::from(stops)) as f32
    }
}

/// Linear sRGB into the space of the reference rendering transform's saturation (Hill's `ACESInputMat`).
const ACES_INPUT: [[f32; 3]; 3] =
    [[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]];

/// Back to linear sRGB after the curve (Hill's `ACESOutputMat`).
const ACES_OUTPUT: [[f32; 3]; 3] =
    [[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]];

/// The largest value the ACES curve is evaluated at: its square is still a finite `f32`, and the curve is
/// within 1e-12 of its limit there, so larger values (infinity included) map as if they were this.
const ACES_LARGEST: f32 = 1e18;

/// The ACES filmic curve of a linear sRGB pixel, in `[0, 1]` (see the module's documentation).
fn aces(rgb: [f32; 3]) -> [f32; 3] {
    let curve = |v: f32| {
        let v = v.min(ACES_LARGEST);
        (v * (v + 0.024_578_6) - 0.000_090_537) / (v * (0.983_729 * v + 0.432_951) + 0.238_081)
    };
    let fitted = multiply(&ACES_INPUT, rgb).map(curve);
    multiply(&ACES_OUTPUT, fitted).map(|value| value.clamp(0.0, 1.0))
}

/// `matrix * vector`, rows times the column, summed left to right.
fn multiply(matrix: &[[f32; 3]; 3], [r, g, b]: [f32; 3]) -> [f32; 3] {
    matrix.map(|[x, y, z]| x * r + y * g + z * b)
}
