//! A tile's pixels on their way from a worker to the coordinator: already the image file's samples.
//!
//! A worker turns each linear value into what the output file stores (sRGB codes for a PNG, the float itself
//! for an EXR) with the same arithmetic as [`farm_core::render::encode`]: clamp to `[0, 1]` with NaN as 0, the
//! sRGB curve [`linear_to_srgb`], scale to the largest code and round. The coordinator then only copies rows
//! into place: a 16-bit PNG tile is half the bytes of its floats and an 8-bit one a quarter, and no coordinator
//! CPU goes into per-pixel arithmetic. Because each sample depends on its own pixel alone, coding per tile gives
//! exactly the samples coding the whole image gives (a coordinator test checks the file bytes against the
//! core's encoder).

use farm_core::render::{linear_to_srgb, ImageFormat};

use crate::pb::OutputFormat;

/// How a tile result's samples are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SampleFormat {
    /// One byte per channel: 8-bit sRGB codes.
    Srgb8,
    /// Two bytes per channel, little-endian: 16-bit sRGB codes.
    Srgb16,
    /// Four bytes per channel, little-endian: the linear `f32` itself.
    LinearF32,
}

impl SampleFormat {
    /// The samples for an output format.
    pub fn from_wire(format: OutputFormat) -> SampleFormat {
        match format {
            OutputFormat::Png8 => SampleFormat::Srgb8,
            OutputFormat::Png16 => SampleFormat::Srgb16,
            OutputFormat::Exr => SampleFormat::LinearF32,
        }
    }

    /// The output format these samples make.
    pub fn to_wire(self) -> OutputFormat {
        match self {
            SampleFormat::Srgb8 => OutputFormat::Png8,
            SampleFormat::Srgb16 => OutputFormat::Png16,
            SampleFormat::LinearF32 => OutputFormat::Exr,
        }
    }

    /// The samples an image file format stores.
    pub fn for_image(format: ImageFormat) -> SampleFormat {
        match format {
            ImageFormat::Png8 => SampleFormat::Srgb8,
            ImageFormat::Png16 => SampleFormat::Srgb16,
            ImageFormat::Exr => SampleFormat::LinearF32,
        }
    }

    /// The image file format these samples are written as.
    pub fn image_format(self) -> ImageFormat {
        match self {
            SampleFormat::Srgb8 => ImageFormat::Png8,
            SampleFormat::Srgb16 => ImageFormat::Png16,
            SampleFormat::LinearF32 => ImageFormat::Exr,
        }
    }

    /// Bytes per channel.
    pub fn channel_bytes(self) -> usize {
        match self {
            SampleFormat::Srgb8 => 1,
            SampleFormat::Srgb16 => 2,
            SampleFormat::LinearF32 => 4,
        }
    }

    /// Bytes per pixel (three channels).
    pub fn pixel_bytes(self) -> usize {
        3 * self.channel_bytes()
    }

    /// The samples of linear RGB `pixels`, channel after channel, pixel after pixel.
    pub fn encode(self, pixels: &[[f32; 3]]) -> Vec<u8> {
        let channels = pixels.iter().flatten().copied();
        let mut bytes = Vec::with_capacity(pixels.len() * self.pixel_bytes());
        match self {
            SampleFormat::Srgb8 => bytes.extend(channels.map(|c| quantize(linear_to_srgb(c), 255.0) as u8)),
            SampleFormat::Srgb16 => {
                for c in channels {
                    bytes.extend_from_slice(&(quantize(linear_to_srgb(c), 65535.0) as u16).to_le_bytes());
                }
            }
            SampleFormat::LinearF32 => {
                for c in channels {
                    bytes.extend_from_slice(&c.to_le_bytes());
                }
            }
        }
        bytes
    }
}

/// An sRGB-encoded value in `[0, 1]` as an integer code in `0 ..= max`, rounded to nearest: the core encoder's
/// step, which it keeps private (see the coordinator's `image_file` test, which holds the two together).
fn quantize(encoded: f32, max: f32) -> f32 {
    (encoded * max).round().clamp(0.0, max)
}
