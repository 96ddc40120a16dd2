//! The finished image file from a job's samples: the same bytes `farm render` writes.
//!
//! [`farm_core::render::encode`] takes an [`Image`](farm_core::render::Image) of linear floats (12 bytes a
//! pixel) and turns it into samples before calling the `image` crate's encoder. The farm's samples arrive
//! already turned (see [`farm_proto::samples`]), so this module makes the very same encoder call on them,
//! without ever holding the image as floats. The test below holds the two paths to the same bytes for every
//! format; if the core's encoder changes, it fails.

use std::io::Cursor;

use farm_core::render::RenderError;
use farm_proto::samples::SampleFormat;
use image::codecs::openexr::OpenExrEncoder;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};

/// The image file of a `width` x `height` image whose samples (row-major, little-endian for 16-bit and float
/// samples) are `samples`.
pub fn encode_samples(format: SampleFormat, width: u32, height: u32, samples: Vec<u8>) -> Result<Vec<u8>, RenderError> {
    // The encoders take multi-byte samples in native byte order; the wire's are little-endian.
    let samples = native_endian(format, samples);
    let mut bytes = Vec::new();
    match format {
        SampleFormat::Srgb8 => PngEncoder::new(&mut bytes)
            .write_image(&samples, width, height, ExtendedColorType::Rgb8)
            .map_err(|error| encode_error("PNG", &error))?,
        SampleFormat::Srgb16 => PngEncoder::new(&mut bytes)
            .write_image(&samples, width, height, ExtendedColorType::Rgb16)
            .map_err(|error| encode_error("PNG", &error))?,
        SampleFormat::LinearF32 => OpenExrEncoder::new(&mut Cursor::new(&mut bytes))
            .write_image(&samples, width, height, ExtendedColorType::Rgb32F)
            .map_err(|error| encode_error("EXR", &error))?,
    }
    Ok(bytes)
}

/// Little-endian samples in the machine's order (a no-op on little-endian machines).
fn native_endian(format: SampleFormat, mut samples: Vec<u8>) -> Vec<u8> {
    if cfg!(target_endian = "big") && format.channel_bytes() > 1 {
        for sample in samples.chunks_exact_mut(format.channel_bytes()) {
            sample.reverse();
        }
    }
    samples
}

/// A [`RenderError::Encode`] from the encoder's error, worded as the core words it.
fn encode_error(format: &'static str, error: &image::ImageError) -> RenderError {
    RenderError::Encode { format, message: error.to_string() }
}

#[cfg(test)]
mod tests {
    use farm_core::render::{encode, Image, Tile, TilePixels};
    use farm_proto::samples::SampleFormat;

    use super::encode_samples;
    use crate::tile_store::TileStore;

    /// Linear values that exercise every branch of the conversion: negatives, NaN, the sRGB knee, above 1.
    fn value(index: usize) -> f32 {
        const SPECIAL: [f32; 8] = [-1.0, f32::NAN, 0.0, 0.003_130_8, 0.5, 1.0, 7.5, f32::INFINITY];
        if index.is_multiple_of(5) {
            SPECIAL[(index / 5) % SPECIAL.len()]
        } else {
            (index as f32 * 0.618_034).fract() * 1.1
        }
    }

    #[test]
    fn tiles_through_the_store_encode_to_the_cores_bytes() {
        let (width, height) = (37, 23);
        let tiles: Vec<TilePixels> = Tile::grid(width, height, 8)
            .enumerate()
            .map(|(n, tile)| {
                let pixels = (0..tile.pixel_count())
                    .map(|i| {
                        let base = (n * 1000 + i) * 3;
                        [value(base), value(base + 1), value(base + 2)]
                    })
                    .collect();
                TilePixels { tile, pixels, rays: Default::default() }
            })
            .collect();
        let image = Image::from_tiles(width, height, &tiles).unwrap_or_else(|error| panic!("{error}"));
        for format in [SampleFormat::Srgb8, SampleFormat::Srgb16, SampleFormat::LinearF32] {
            let mut store = TileStore::new(width, height, format);
            for tile in tiles.iter().rev() {
                store.insert(&tile.tile, &format.encode(&tile.pixels));
            }
            let ours = encode_samples(format, width, height, store.take()).unwrap_or_else(|error| panic!("{error}"));
            let core = encode(&image, format.image_format()).unwrap_or_else(|error| panic!("{error}"));
            assert!(ours == core, "{format:?}: the farm's file differs from the core's");
        }
    }
}
