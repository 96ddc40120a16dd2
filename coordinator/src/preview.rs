//! The web monitor's preview: a job's image reduced by a whole factor with a box filter, as 8-bit sRGB RGBA
//! (what a browser canvas takes as it is).
//!
//! The factor is the smallest that brings the image's longer side to at most [`MAX_SIDE`], so a preview holds
//! at most `MAX_SIDE`² pixels (1 MiB as RGBA) on the coordinator and in the page, however large the image. A
//! preview pixel is the mean of the 8-bit codes of the image pixels in its `factor` x `factor` block (fewer at
//! the right and bottom edges, where the block is cut by the image), rounded to nearest: the same filter as
//! Pillow's `Image.reduce(factor)`, which the browser test applies to the finished PNG to compare. A 16-bit
//! code is first rounded to 8 bits, a linear EXR float encoded to sRGB; so the preview of any format looks like
//! the 8-bit PNG of the same render.

use farm_core::render::encode::linear_to_srgb;
use farm_core::render::{ImageFormat, Tile};

/// The longest side of a preview, in pixels.
pub const MAX_SIDE: u32 = 512;

/// The reduction factor for a `width` x `height` image: the smallest whole number bringing its longer side to
/// at most [`MAX_SIDE`].
pub fn factor(width: u32, height: u32) -> u32 {
    width.max(height).div_ceil(MAX_SIDE).max(1)
}

/// The preview's size for a `width` x `height` image.
pub fn size(width: u32, height: u32) -> (u32, u32) {
    let factor = factor(width, height);
    (width.div_ceil(factor), height.div_ceil(factor))
}

/// A rectangle of preview pixels and the image pixels it is made from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// The preview pixels, within the preview.
    pub preview: Tile,
    /// The image pixels their blocks cover, within the image.
    pub image: Tile,
}

/// The region of preview pixels `x`, `y`, `width` x `height` of a `image_width` x `image_height` image, clipped
/// to the preview; `None` when nothing of it lies inside.
pub fn region(image_width: u32, image_height: u32, x: u32, y: u32, width: u32, height: u32) -> Option<Region> {
    let factor = factor(image_width, image_height);
    let (preview_width, preview_height) = size(image_width, image_height);
    let (x_end, y_end) = (x.saturating_add(width).min(preview_width), y.saturating_add(height).min(preview_height));
    if x >= x_end || y >= y_end {
        return None;
    }
    let preview = Tile { x, y, width: x_end - x, height: y_end - y };
    let (image_x, image_y) = (x * factor, y * factor);
    let image = Tile {
        x: image_x,
        y: image_y,
        width: (x_end * factor).min(image_width) - image_x,
        height: (y_end * factor).min(image_height) - image_y,
    };
    Some(Region { preview, image })
}

/// A reduced image: a finished job's whole preview, or a region of a running one's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PreviewImage {
    /// Its width in pixels.
    pub width: u32,
    /// Its height in pixels.
    pub height: u32,
    /// R, G, B, A (always 255) per pixel, row by row.
    pub rgba: Vec<u8>,
}

impl PreviewImage {
    /// The region `rect` of this (whole) preview, clipped by the caller to lie inside it.
    pub fn crop(&self, rect: &Tile) -> PreviewImage {
        let stride = self.width as usize * 4;
        let mut rgba = Vec::with_capacity(rect.pixel_count() * 4);
        for row in rect.y..rect.y + rect.height {
            let start = row as usize * stride + rect.x as usize * 4;
            rgba.extend_from_slice(self.rgba.get(start..start + rect.width as usize * 4).unwrap_or_default());
        }
        PreviewImage { width: rect.width, height: rect.height, rgba }
    }
}

/// Reduces `samples`, the image pixels of `region.image` in `format` (row by row), to `region.preview`'s pixels
/// by `factor`. Samples too short for the region (which a caller never passes) leave the rest black.
pub fn reduce(samples: &[u8], format: ImageFormat, region: &Region, factor: u32) -> PreviewImage {
    let (width, height) = (region.preview.width as usize, region.preview.height as usize);
    let (source_width, source_height) = (region.image.width as usize, region.image.height as usize);
    let (factor, pixel_bytes) = (factor as usize, format.pixel_bytes());
    let mut sums = vec![0_u32; width * height * 3];
    let mut counts = vec![0_u32; width * height];
    for row in 0..source_height {
        let block_row = row / factor;
        let line = samples.get(row * source_width * pixel_bytes..(row + 1) * source_width * pixel_bytes);
        let Some(line) = line else { break };
        for (column, pixel) in line.chunks_exact(pixel_bytes).enumerate() {
            let block = block_row * width + column / factor;
            for channel in 0..3 {
                if let Some(sum) = sums.get_mut(block * 3 + channel) {
                    *sum += u32::from(code8(pixel, channel, format));
                }
            }
            if let Some(count) = counts.get_mut(block) {
                *count += 1;
            }
        }
    }
    let mut rgba = Vec::with_capacity(width * height * 4);
    for (block, count) in counts.iter().enumerate() {
        for channel in 0..3 {
            let sum = sums.get(block * 3 + channel).copied().unwrap_or(0);
            rgba.push(if *count == 0 { 0 } else { ((sum + count / 2) / count) as u8 });
        }
        rgba.push(255);
    }
    PreviewImage { width: region.preview.width, height: region.preview.height, rgba }
}

/// The whole preview of a `width` x `height` image from all its `samples`.
pub fn whole(samples: &[u8], format: ImageFormat, width: u32, height: u32) -> PreviewImage {
    let (preview_width, preview_height) = size(width, height);
    let region = Region {
        preview: Tile { x: 0, y: 0, width: preview_width, height: preview_height },
        image: Tile { x: 0, y: 0, width, height },
    };
    reduce(samples, format, &region, factor(width, height))
}

/// Channel `channel` of one pixel's samples as an 8-bit sRGB code.
fn code8(pixel: &[u8], channel: usize, format: ImageFormat) -> u8 {
    let bytes = format.channel_bytes();
    let Some(sample) = pixel.get(channel * bytes..(channel + 1) * bytes) else { return 0 };
    match sample {
        [code] => *code,
        [low, high] => ((u32::from(u16::from_le_bytes([*low, *high])) * 255 + 32_767) / 65_535) as u8,
        [a, b, c, d] => {
            let linear = f32::from_le_bytes([*a, *b, *c, *d]);
            (linear_to_srgb(linear) * 255.0).round().clamp(0.0, 255.0) as u8
        }
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factor_keeps_the_longer_side_within_the_limit() {
        assert_eq!(factor(64, 48), 1);
        assert_eq!(factor(512, 10), 1);
        assert_eq!(factor(513, 10), 2);
        assert_eq!(size(16_384, 16_384), (512, 512));
        assert_eq!(size(1025, 3), (342, 1), "factor 3, the last block cut by the image");
    }

    #[test]
    fn a_block_is_the_rounded_mean_of_its_pixels_and_an_edge_block_of_fewer() {
        // A 3 x 1 image reduced by 2: one full block (10, 13 -> 11.5 -> 12) and one cut block (200 alone).
        let samples = [10, 10, 10, 13, 13, 13, 200, 200, 200];
        let region = Region {
            preview: Tile { x: 0, y: 0, width: 2, height: 1 },
            image: Tile { x: 0, y: 0, width: 3, height: 1 },
        };
        let reduced = reduce(&samples, ImageFormat::Png8, &region, 2);
        assert_eq!(reduced.rgba, [12, 12, 12, 255, 200, 200, 200, 255]);
    }

    #[test]
    fn sixteen_bit_and_float_samples_become_eight_bit_codes() {
        let white16 = [0xff_u8, 0xff].repeat(3);
        assert_eq!(code8(&white16, 0, ImageFormat::Png16), 255);
        let half = 0.5_f32.to_le_bytes().repeat(3);
        assert_eq!(code8(&half, 2, ImageFormat::Exr), 188, "linear 0.5 is sRGB code 188");
    }

    #[test]
    fn a_region_is_clipped_to_the_preview_and_its_blocks_to_the_image() {
        let region = region(1025, 3, 340, 0, 10, 10).unwrap_or_else(|| panic!("inside"));
        assert_eq!(region.preview, Tile { x: 340, y: 0, width: 2, height: 1 });
        assert_eq!(region.image, Tile { x: 1020, y: 0, width: 5, height: 3 });
        assert!(super::region(1025, 3, 342, 0, 1, 1).is_none());
    }
}
