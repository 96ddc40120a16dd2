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
//! One path for every image, local or farmed: [`ImageFormat::samples`] turns linear pixels into the file's
//! samples (the step a farm worker runs per tile; each sample depends on its own pixel alone, so a tile's
//! samples are exactly the whole image's at that tile), and [`ImageFormat::encode_samples`] writes a file from
//! the samples of a whole image (the step the coordinator runs once the tiles are in). [`encode`] is the two in a
//! row. The encoders are the `image` crate's.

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

    /// Bytes per channel in the file's samples.
    pub fn channel_bytes(self) -> usize {
        match self {
            ImageFormat::Png8 => 1,
            ImageFormat::Png16 => 2,
            ImageFormat::Exr => 4,
        }
    }

    /// Bytes per pixel in the file's samples (three channels).
    pub fn pixel_bytes(self) -> usize {
        3 * self.channel_bytes()
    }

    /// The file's samples of linear RGB `pixels`, channel after channel, pixel after pixel; multi-byte samples
    /// little-endian (the order they travel in from a worker): 8- or 16-bit sRGB codes for a PNG, the linear
    /// `f32` itself for an EXR.
    pub fn samples(self, pixels: &[[f32; 3]]) -> Vec<u8> {
        let channels = pixels.iter().flatten().copied();
        let mut bytes = Vec::with_capacity(pixels.len() * self.pixel_bytes());
        match self {
            ImageFormat::Png8 => bytes.extend(channels.map(|c| quantize(linear_to_srgb(c), 255.0) as u8)),
            ImageFormat::Png16 => {
                for c in channels {
                    bytes.extend_from_slice(&(quantize(linear_to_srgb(c), 65535.0) as u16).to_le_bytes());
                }
            }
            ImageFormat::Exr => {
                for c in channels {
                    bytes.extend_from_slice(&c.to_le_bytes());
                }
            }
        }
        bytes
    }

    /// The file of a `width` x `height` image whose [`samples`](ImageFormat::samples) (row-major) are `samples`.
    pub fn encode_samples(self, width: u32, height: u32, samples: Vec<u8>) -> Result<Vec<u8>, RenderError> {
        // The encoders take multi-byte samples in native byte order (and write PNG's big-endian themselves).
        let samples = self.native_endian(samples);
        let mut bytes = Vec::new();
        match self {
            ImageFormat::Png8 => PngEncoder::new(&mut bytes)
                .write_image(&samples, width, height, ExtendedColorType::Rgb8)
                .map_err(|error| encode_error("PNG", &error))?,
            ImageFormat::Png16 => PngEncoder::new(&mut bytes)
                .write_image(&samples, width, height, ExtendedColorType::Rgb16)
                .map_err(|error| encode_error("PNG", &error))?,
            ImageFormat::Exr => OpenExrEncoder::new(&mut Cursor::new(&mut bytes))
                .write_image(&samples, width, height, ExtendedColorType::Rgb32F)
                .map_err(|error| encode_error("EXR", &error))?,
        }
        Ok(bytes)
    }

    /// Little-endian samples in the machine's order (a no-op on little-endian machines).
    fn native_endian(self, mut samples: Vec<u8>) -> Vec<u8> {
        if cfg!(target_endian = "big") && self.channel_bytes() > 1 {
            for sample in samples.chunks_exact_mut(self.channel_bytes()) {
                sample.reverse();
            }
        }
        samples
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
    format.encode_samples(image.width(), image.height(), format.samples(image.pixels()))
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
