//! Writing an [`Image`] to a file: PNG for viewing, OpenEXR for the exact linear values.
//!
//! - PNG, 8 bits per channel by default, 16 with [`ImageFormat::Png16`]: each linear value is clamped to
//!   `[0, 1]` (NaN as 0), encoded with the standard sRGB transfer curve (IEC 61966-2-1: `12.92 c` up to
//!   `0.0031308`, `1.055 c^(1/2.4) - 0.055` above), scaled to the largest code and rounded to the nearest
//!   integer. No tone mapping here: values above 1 clip to white, which is what a Whitted render with unit
//!   lights expects; a scene's exposure and tone curve are applied to the pixels before, by
//!   [`ViewTransform`](super::ViewTransform). The power comes from `libm`, so the bytes are the same on every
//!   machine.
//! - EXR: the linear values as they are, unclamped 32-bit float R, G, B, for tone mapping elsewhere.
//!
//! The encoders are the `image` crate's.

use std::io::Cursor;
use std::path::Path;

use image::codecs::openexr::OpenExrEncoder;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};

use super::error::RenderError;
use super::image::Image;

/// The file formats an image can be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG, sRGB, 8 bits per channel: the default, viewable anywhere.
    Png8,
    /// PNG, sRGB, 16 bits per channel: no banding in dark gradients.
    Png16,
    /// OpenEXR, linear 32-bit float: the rendered values themselves.
    Exr,
}

impl ImageFormat {
    /// The format a file name asks for by its extension (any case): `.png` is [`ImageFormat::Png8`], `.exr`
    /// is [`ImageFormat::Exr`].
    pub fn from_path(path: &Path) -> Result<ImageFormat, RenderError> {
        let extension = path.extension().and_then(|extension| extension.to_str()).map(str::to_ascii_lowercase);
        match extension.as_deref() {
            Some("png") => Ok(ImageFormat::Png8),
            Some("exr") => Ok(ImageFormat::Exr),
            _ => Err(RenderError::UnknownFormat { path: path.to_path_buf() }),
        }
    }
}

/// The sRGB encoding of a linear value, in `[0, 1]`: clamped first, NaN taken as 0.
pub fn linear_to_srgb(linear: f32) -> f32 {
    let c = if linear.is_nan() { 0.0 } else { linear.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * libm::powf(c, 1.0 / 2.4) - 0.055
    }
}

/// An sRGB-encoded value in `[0, 1]` as an integer code in `0 ..= max`, rounded to nearest.
fn quantize(encoded: f32, max: f32) -> f32 {
    (encoded * max).round().clamp(0.0, max)
}

/// The image encoded as a file of `format`, in memory.
pub fn encode(image: &Image, format: ImageFormat) -> Result<Vec<u8>, RenderError> {
    let (width, height) = (image.width(), image.height());
    let channels = || image.pixels().iter().flatten().copied().map(linear_to_srgb);
    let mut bytes = Vec::new();
    match format {
        ImageFormat::Png8 => {
            let codes: Vec<u8> = channels().map(|c| quantize(c, 255.0) as u8).collect();
            PngEncoder::new(&mut bytes)
                .write_image(&codes, width, height, ExtendedColorType::Rgb8)
                .map_err(|error| encode_error("PNG", &error))?;
        }
        ImageFormat::Png16 => {
            // The encoder takes 16-bit samples in native byte order and writes PNG's big-endian itself.
            let codes: Vec<u8> = channels().flat_map(|c| (quantize(c, 65535.0) as u16).to_ne_bytes()).collect();
            PngEncoder::new(&mut bytes)
                .write_image(&codes, width, height, ExtendedColorType::Rgb16)
                .map_err(|error| encode_error("PNG", &error))?;
        }
        ImageFormat::Exr => {
            let values: Vec<u8> = image.pixels().iter().flatten().flat_map(|value| value.to_ne_bytes()).collect();
            let mut cursor = Cursor::new(&mut bytes);
            OpenExrEncoder::new(&mut cursor)
                .write_image(&values, width, height, ExtendedColorType::Rgb32F)
                .map_err(|error| encode_error("EXR", &error))?;
        }
    }
    Ok(bytes)
}

/// Encodes the image and writes it to `path`.
pub fn write_image(image: &Image, format: ImageFormat, path: &Path) -> Result<(), RenderError> {
    let bytes = encode(image, format)?;
    std::fs::write(path, bytes).map_err(|source| RenderError::Write { path: path.to_path_buf(), source })
}

/// A [`RenderError::Encode`] from the encoder's error.
fn encode_error(format: &'static str, error: &image::ImageError) -> RenderError {
    RenderError::Encode { format, message: error.to_string() }
}
