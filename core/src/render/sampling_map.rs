//! Where adaptive sampling put its rays: [`LevelHistogram`], the pixels that reached each level, and
//! [`SamplingMap`], the level of every pixel as an image a person can open (`farm render --sampling-map`).

use serde::{Deserialize, Serialize};

use super::encode::ImageFormat;
use super::error::RenderError;
use super::tile::TilePixels;
use crate::scene::Adaptive;

/// How many pixels reached each level: entry `k` counts the pixels whose deepest square is at level `k`.
/// Counts are exact integers, so a sum over tiles is the same for any tiling.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LevelHistogram {
    /// Pixels by level, `0 ..= Adaptive::MAX_LEVEL`.
    pixels: [u64; LEVELS],
}

/// The number of levels a histogram counts.
const LEVELS: usize = Adaptive::MAX_LEVEL as usize + 1;

impl LevelHistogram {
    /// Counts a tile's `levels` (levels past the deepest one count as the deepest, so a peer's bad byte
    /// cannot index outside).
    pub fn add_levels(&mut self, levels: &[u8]) {
        for &level in levels {
            self.pixels[usize::from(level).min(LEVELS - 1)] += 1;
        }
    }

    /// Adds another histogram's counts.
    pub fn add(&mut self, other: &LevelHistogram) {
        for (mine, theirs) in self.pixels.iter_mut().zip(other.pixels) {
            *mine += theirs;
        }
    }

    /// A histogram from its counts by level; counts past [`Adaptive::MAX_LEVEL`] go to the deepest level.
    pub fn from_counts(counts: &[u64]) -> LevelHistogram {
        let mut histogram = LevelHistogram::default();
        for (level, &count) in counts.iter().enumerate() {
            histogram.pixels[level.min(LEVELS - 1)] += count;
        }
        histogram
    }

    /// Pixels by level, from level 0 to the deepest level any pixel reached (empty if none was counted).
    pub fn counts(&self) -> &[u64] {
        let used = self.pixels.iter().rposition(|&count| count > 0).map_or(0, |last| last + 1);
        &self.pixels[..used]
    }

    /// The pixels counted.
    pub fn total(&self) -> u64 {
        self.pixels.iter().sum()
    }

    /// Where an adaptive render's rays went, as every summary says it: `2.41 rays a pixel; levels 0: 91.2%, ...`.
    pub fn summary(&self, rays_per_pixel: f64) -> String {
        format!("{rays_per_pixel:.2} rays a pixel; levels {}", self.describe())
    }

    /// `level k: p%` for each level, for a summary line.
    pub fn describe(&self) -> String {
        let total = self.total().max(1) as f64;
        let levels: Vec<String> = self
            .counts()
            .iter()
            .enumerate()
            .map(|(level, &count)| format!("{level}: {:.1}%", 100.0 * count as f64 / total))
            .collect();
        levels.join(", ")
    }
}

/// The deepest level of every pixel of an image, assembled from tiles.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplingMap {
    /// Columns.
    width: u32,
    /// Rows.
    height: u32,
    /// The level of each pixel, row-major.
    levels: Vec<u8>,
}

/// The colour of each level in the map's PNG: dark blue for level 0 through to yellow for the deepest, so
/// that the few pixels that took many rays stand out against the many that took four. Public so that a tool
/// reading a map back (`examples/image_error.rs`) finds each pixel's level.
pub const LEVEL_COLOURS: [[u8; 3]; LEVELS] =
    [[20, 24, 82], [36, 104, 160], [32, 164, 134], [122, 206, 76], [222, 222, 40], [255, 255, 200]];

impl SamplingMap {
    /// A map with every pixel at level 0.
    pub fn new(width: u32, height: u32) -> SamplingMap {
        SamplingMap { width, height, levels: vec![0; width as usize * height as usize] }
    }

    /// Copies a tile's levels into place; a tile without levels (grid sampling) or outside the map is refused.
    pub fn insert(&mut self, tile: &TilePixels) -> Result<(), RenderError> {
        if !tile.tile.fits(self.width, self.height) {
            return Err(RenderError::TileOutside { tile: tile.tile, width: self.width, height: self.height });
        }
        tile.tile.place(&tile.levels, &mut self.levels, self.width)
    }

    /// The level of the pixel in column `x`, row `y`, if it is inside the map.
    pub fn level(&self, x: u32, y: u32) -> Option<u8> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.levels.get(y as usize * self.width as usize + x as usize).copied()
    }

    /// The pixels that reached each level.
    pub fn histogram(&self) -> LevelHistogram {
        let mut histogram = LevelHistogram::default();
        histogram.add_levels(&self.levels);
        histogram
    }

    /// The map as an 8-bit PNG, one colour per level ([`LEVEL_COLOURS`]), through the images' one encoder.
    pub fn png(&self) -> Result<Vec<u8>, RenderError> {
        let samples = self.levels.iter().flat_map(|&level| LEVEL_COLOURS[usize::from(level).min(LEVELS - 1)]).collect();
        ImageFormat::Png8.encode_samples(self.width, self.height, samples)
    }
}
