//! Adaptive supersampling (Whitted, 1980): rays where the image needs them.
//!
//! # A pixel
//! Pixel `(x, y)` is the unit square with corners `(x, y)` and `(x + 1, y + 1)` in image positions. Its four
//! corners are sampled (level 0). A square whose corners differ is split into four, whose new corners (the
//! centre and the edges' midpoints) are sampled in turn, down to `max_level`; corners *differ* when, in some
//! channel, the largest of their linear radiances minus the smallest is more than `threshold`, or (with
//! `object_edges`) when they saw different objects or materials ([`FirstHit`]), so that a silhouette against
//! an equal colour is refined too. A square that is not split is worth the mean of its corners, one that is
//! split the mean of its quarters: the trapezoidal rule over the pixel, on a grid that is finer where it
//! needs to be. Level `k` has at most `(2^k + 1)^2` samples.
//!
//! # Why the bytes do not depend on the tiling
//! A sample is the primary ray through its image position, so its value is a pure function of that position,
//! and the positions `x + i / 2^max_level` are exact in `f32`. Whether a square splits depends on its own
//! corners only, and a pixel's value on the samples inside and on it, summed in a fixed order: nothing is
//! carried from one pixel to the next. Within a tile the level-0 corners are shared, so a tile of `w x h`
//! pixels traces `(w + 1)(h + 1)` of them, and its border corners are traced again by the neighbouring tile
//! (for the 16-pixel tiles of `farm render`, 1.13 corners a pixel instead of 1). Corners on an edge that two
//! split pixels share are traced by each: keeping them would make a pixel's cost, though not its value,
//! depend on its neighbour.
//!
//! The per-pixel grid of samples is the tile's buffer, reused from pixel to pixel (each entry carries the
//! number of the pixel that filled it, so nothing is cleared): the rays allocate nothing.

use glam::Vec3;

use crate::octree::RayScratch;
use crate::scene::Adaptive;
use crate::shading::{FirstHit, RayCounts, Whitted};

use super::camera::PrimaryRays;
use super::tile::Tile;

/// One sample: what the primary ray through an image position brought back.
#[derive(Debug, Clone, Copy)]
struct Sample {
    /// Its radiance.
    radiance: Vec3,
    /// What it met first.
    first_hit: FirstHit,
}

/// A tile's pixels sampled adaptively: each pixel's mean radiance and the deepest level it reached.
pub(super) struct AdaptiveTile {
    /// Linear RGB per pixel, row by row.
    pub(super) pixels: Vec<[f32; 3]>,
    /// The deepest level each pixel was split to, row by row.
    pub(super) levels: Vec<u8>,
}

/// What the sampling of one tile needs at hand: the rays, the shader, the knobs and the scratch space.
struct Sampler<'a, 'b> {
    /// The primary rays through image positions.
    camera: &'a PrimaryRays,
    /// The radiance along a ray.
    shader: &'a Whitted<'a>,
    /// The threshold, depth and criteria.
    adaptive: Adaptive,
    /// The calling thread's traversal scratch.
    scratch: &'b mut RayScratch,
    /// The rays traced, by kind.
    rays: &'b mut RayCounts,
    /// The current pixel's samples on the finest grid, `(2^max_level + 1)^2` of them; an entry is the
    /// current pixel's when its stamp is [`Sampler::stamp`].
    fine: Vec<(u32, Sample)>,
    /// The number of the current pixel (from 1), so that entries of earlier pixels read as empty.
    stamp: u32,
    /// The finest grid's side in squares: `2^max_level`.
    cells: u32,
}

/// Samples every pixel of `tile` adaptively.
pub(super) fn render_adaptive(
    camera: &PrimaryRays,
    shader: &Whitted<'_>,
    adaptive: Adaptive,
    tile: Tile,
    scratch: &mut RayScratch,
    rays: &mut RayCounts,
) -> AdaptiveTile {
    let max_level = adaptive.max_level.min(Adaptive::MAX_LEVEL);
    let adaptive = Adaptive { max_level, ..adaptive };
    let cells = 1u32 << max_level;
    let side = cells as usize + 1;
    let empty = Sample { radiance: Vec3::ZERO, first_hit: FirstHit::Background };
    let mut sampler =
        Sampler { camera, shader, adaptive, scratch, rays, fine: vec![(0, empty); side * side], stamp: 0, cells };
    let columns = tile.width as usize + 1;
    let mut corners = Vec::with_capacity(columns * (tile.height as usize + 1));
    for y in tile.y..=tile.y + tile.height {
        for x in tile.x..=tile.x + tile.width {
            corners.push(sampler.trace(x as f32, y as f32));
        }
    }
    let mut out = AdaptiveTile { pixels: Vec::with_capacity(tile.pixel_count()), levels: Vec::new() };
    out.levels.reserve(tile.pixel_count());
    for row in 0..tile.height as usize {
        for column in 0..tile.width as usize {
            let at = |dx: usize, dy: usize| corners[(row + dy) * columns + column + dx];
            let pixel = (tile.x + column as u32, tile.y + row as u32);
            let (radiance, level) = sampler.pixel(pixel, [at(0, 0), at(1, 0), at(0, 1), at(1, 1)]);
            out.pixels.push(radiance.to_array());
            out.levels.push(level as u8);
        }
    }
    out
}

impl Sampler<'_, '_> {
    /// The primary ray through image position `(px, py)`.
    fn trace(&mut self, px: f32, py: f32) -> Sample {
        let ray = self.camera.ray(px, py);
        self.rays.primary += 1;
        let (radiance, first_hit) = self.shader.radiance_and_first_hit(&ray, 0, self.scratch, self.rays);
        Sample { radiance, first_hit }
    }

    /// Pixel `(x, y)`'s mean radiance and deepest level, from its level-0 corners (top-left, top-right,
    /// bottom-left, bottom-right).
    fn pixel(&mut self, (x, y): (u32, u32), corners: [Sample; 4]) -> (Vec3, u32) {
        self.stamp += 1;
        let last = self.cells;
        for ((i, j), sample) in [(0, 0), (last, 0), (0, last), (last, last)].into_iter().zip(corners) {
            let index = self.index(i, j);
            self.fine[index] = (self.stamp, sample);
        }
        self.square((x, y), (0, 0), last, 0)
    }

    /// The square of `size` finest cells with its top-left corner at `(i, j)` on pixel `origin`'s finest grid,
    /// at `level`: its mean radiance and the deepest level below it.
    fn square(&mut self, origin: (u32, u32), (i, j): (u32, u32), size: u32, level: u32) -> (Vec3, u32) {
        let corners = [(i, j), (i + size, j), (i, j + size), (i + size, j + size)].map(|at| self.sample(origin, at));
        if level >= self.adaptive.max_level || !self.differ(&corners) {
            let sum = corners[0].radiance + corners[1].radiance + corners[2].radiance + corners[3].radiance;
            return (sum * 0.25, level);
        }
        let half = size / 2;
        let mut sum = Vec3::ZERO;
        let mut deepest = level;
        for (di, dj) in [(0, 0), (half, 0), (0, half), (half, half)] {
            let (radiance, reached) = self.square(origin, (i + di, j + dj), half, level + 1);
            sum += radiance;
            deepest = deepest.max(reached);
        }
        (sum * 0.25, deepest)
    }

    /// The sample at `(i, j)` on pixel `origin`'s finest grid, traced unless this pixel has it already.
    fn sample(&mut self, (x, y): (u32, u32), (i, j): (u32, u32)) -> Sample {
        let index = self.index(i, j);
        let (stamp, sample) = self.fine[index];
        if stamp == self.stamp {
            return sample;
        }
        // Exact: x < 2^16 and i <= 2^5, so x + i / 2^k has at most 22 significant bits.
        let cells = self.cells as f32;
        let sample = self.trace(x as f32 + i as f32 / cells, y as f32 + j as f32 / cells);
        self.fine[index] = (self.stamp, sample);
        sample
    }

    /// Whether a square with these corners is split.
    fn differ(&self, corners: &[Sample; 4]) -> bool {
        let [a, b, c, d] = corners.map(|corner| corner.radiance);
        let contrast = a.max(b).max(c.max(d)) - a.min(b).min(c.min(d));
        if contrast.max_element() > self.adaptive.threshold {
            return true;
        }
        self.adaptive.object_edges && corners[1..].iter().any(|corner| corner.first_hit != corners[0].first_hit)
    }

    /// The index of `(i, j)` in [`Sampler::fine`].
    fn index(&self, i: u32, j: u32) -> usize {
        j as usize * (self.cells as usize + 1) + i as usize
    }
}
