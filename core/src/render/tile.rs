//! Tiles: the unit of work. [`render_tile`] computes a rectangle of pixels from the prepared scene, the
//! settings and the rectangle alone, so any machine, thread or tiling gives the same pixels.
//!
//! # A pixel
//! With grid sampling and `spp = n * n`, pixel `(x, y)` is the mean (a box filter) of `n * n` primary rays
//! through the image positions `(x + (i + 0.5) / n, y + (j + 0.5) / n)`, `i, j = 0 .. n`: a regular grid, not
//! random jitter, so nothing depends on where a random sequence starts. Samples are summed in a fixed order,
//! and no value is shared between pixels, which is why the bytes do not depend on the tile size or the thread
//! count. Adaptive sampling ([`super::adaptive`]) keeps the same two rules.

use serde::{Deserialize, Serialize};

use glam::Vec3;

use crate::geometry::Ray;
use crate::octree::{RayScratch, PACKET_RAYS};
use crate::scene::{RenderSettings, Sampling};
use crate::shading::{RayCounts, Whitted};

use super::adaptive::render_adaptive;
use super::camera::PrimaryRays;
use super::error::RenderError;
use super::prepared::PreparedScene;
use super::settings::check_settings;

/// A rectangle of pixels: columns `x .. x + width`, rows `y .. y + height`, row 0 at the top.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Tile {
    /// The leftmost column.
    pub x: u32,
    /// The top row.
    pub y: u32,
    /// Columns in the tile.
    pub width: u32,
    /// Rows in the tile.
    pub height: u32,
}

/// The pixels of one tile, linear RGB, and what it cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TilePixels {
    /// Which pixels these are.
    pub tile: Tile,
    /// Linear RGB per pixel, row by row from the tile's top-left, unclamped (so an EXR keeps highlights
    /// above 1).
    pub pixels: Vec<[f32; 3]>,
    /// The rays traced for this tile, by kind.
    pub rays: RayCounts,
    /// With adaptive sampling, the deepest level each pixel was split to, row by row like `pixels`; empty
    /// with the grid. What `--sampling-map` draws and the level histograms count.
    pub levels: Vec<u8>,
}

impl Tile {
    /// The tiles covering a `width` x `height` image, `size` x `size` pixels each (smaller at the right and
    /// bottom edges), row by row from the top-left. A `size` of 0 is taken as 1.
    pub fn grid(width: u32, height: u32, size: u32) -> impl Iterator<Item = Tile> {
        let size = size.max(1);
        (0..height.div_ceil(size)).flat_map(move |row| {
            (0..width.div_ceil(size)).map(move |column| {
                let (x, y) = (column * size, row * size);
                Tile { x, y, width: size.min(width - x), height: size.min(height - y) }
            })
        })
    }

    /// The number of pixels in the tile.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Copies `values`, one per pixel of this tile row by row, into `image`, one per pixel of an image
    /// `image_width` wide: what assembling an image and a sampling map share. The caller checks that the tile
    /// fits and that `values` holds exactly its pixels, and gets an error to report where they do not.
    pub(super) fn place<T: Copy>(&self, values: &[T], image: &mut [T], image_width: u32) -> Result<(), RenderError> {
        if values.len() != self.pixel_count() {
            return Err(RenderError::TilePixelCount { tile: *self, pixels: values.len() });
        }
        let (stride, width) = (image_width as usize, self.width as usize);
        for (row, source) in values.chunks_exact(width).enumerate() {
            let start = (self.y as usize + row) * stride + self.x as usize;
            if let Some(target) = image.get_mut(start..start + width) {
                target.copy_from_slice(source);
            }
        }
        Ok(())
    }

    /// Whether the tile is not empty and lies inside a `width` x `height` image.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        let inside = |start: u32, length: u32, limit: u32| {
            length > 0 && start.checked_add(length).is_some_and(|end| end <= limit)
        };
        inside(self.x, self.width, width) && inside(self.y, self.height, height)
    }
}

/// Renders one tile of the image that `settings` describes, with a fresh [`RayScratch`]. A render of many
/// tiles on one thread should keep one scratch and call [`render_tile_with`] instead.
pub fn render_tile(prepared: &PreparedScene, settings: &RenderSettings, tile: Tile) -> Result<TilePixels, RenderError> {
    let mut scratch = RayScratch::new();
    render_tile_with(prepared, settings, tile, &mut scratch)
}

/// Renders one tile, reusing the calling thread's `scratch` (made for this prepared scene's octree), so the
/// rays allocate nothing; only the tile's pixel buffer is allocated.
pub fn render_tile_with(
    prepared: &PreparedScene,
    settings: &RenderSettings,
    tile: Tile,
    scratch: &mut RayScratch,
) -> Result<TilePixels, RenderError> {
    check_settings(settings)?;
    if !tile.fits(settings.width, settings.height) {
        return Err(RenderError::TileOutside { tile, width: settings.width, height: settings.height });
    }
    let scene = prepared.scene();
    let camera = PrimaryRays::new(&settings.camera, settings.width, settings.height);
    let shader = Whitted::new(scene, prepared.octree(), settings).with_caustics(prepared.caustics());
    let mut rays = RayCounts::default();
    if let Sampling::Adaptive(adaptive) = settings.sampling {
        let sampled = render_adaptive(&camera, &shader, adaptive, tile, scratch, &mut rays);
        return Ok(TilePixels { tile, pixels: sampled.pixels, rays, levels: sampled.levels });
    }
    let side = settings.samples_per_side();
    let (n, spp) = (side as f32, settings.spp as f32);
    // Per pixel the sum of its samples, in sample order, then its mean.
    let mut pixels = vec![[0.0f32; 3]; tile.pixel_count()];
    let mut batch = PrimaryBatch::default();
    let mut index = 0;
    for y in tile.y..tile.y + tile.height {
        for x in tile.x..tile.x + tile.width {
            for j in 0..side {
                let py = y as f32 + (j as f32 + 0.5) / n;
                for i in 0..side {
                    let px = x as f32 + (i as f32 + 0.5) / n;
                    rays.primary += 1;
                    if batch.push(camera.ray(px, py), index) {
                        batch.shade(prepared, &shader, scratch, &mut rays, &mut pixels);
                    }
                }
            }
            index += 1;
        }
    }
    batch.shade(prepared, &shader, scratch, &mut rays, &mut pixels);
    for pixel in &mut pixels {
        *pixel = (Vec3::from_array(*pixel) / spp).to_array();
    }
    Ok(TilePixels { tile, pixels, rays, levels: Vec::new() })
}

/// Consecutive primary rays (in sample order, across pixels) waiting to be traced as one packet, and the pixel
/// each belongs to. A packet's hits and shadow rays are the single rays' to the bit, and each pixel still sums
/// its own samples in their order, so the image is the same bytes as when every ray is traced alone.
#[derive(Default)]
struct PrimaryBatch {
    /// The rays, `len` of them.
    rays: [Ray; PACKET_RAYS],
    /// The index in the tile of the pixel each ray samples.
    pixels: [usize; PACKET_RAYS],
    /// How many are waiting.
    len: usize,
}

impl PrimaryBatch {
    /// Adds a ray for pixel `pixel`; true when the batch is full and must be shaded.
    fn push(&mut self, ray: Ray, pixel: usize) -> bool {
        self.rays[self.len] = ray;
        self.pixels[self.len] = pixel;
        self.len += 1;
        self.len == PACKET_RAYS
    }

    /// Traces the waiting rays as one packet, shades them (their shadow rays as packets too) and adds each colour
    /// to its pixel's sum.
    fn shade(
        &mut self,
        prepared: &PreparedScene,
        shader: &Whitted,
        scratch: &mut RayScratch,
        rays: &mut RayCounts,
        sums: &mut [[f32; 3]],
    ) {
        let mut hits = [None; PACKET_RAYS];
        let waiting = &self.rays[..self.len];
        prepared.octree().nearest_packet(waiting, f32::INFINITY, scratch, &mut hits[..self.len]);
        let mut colours = [Vec3::ZERO; PACKET_RAYS];
        shader.radiance_of_packet(waiting, &hits[..self.len], scratch, rays, &mut colours);
        for (&colour, &pixel) in colours[..self.len].iter().zip(&self.pixels) {
            if let Some(sum) = sums.get_mut(pixel) {
                *sum = (Vec3::from_array(*sum) + colour).to_array();
            }
        }
        self.len = 0;
    }
}
