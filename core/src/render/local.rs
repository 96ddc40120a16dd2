//! [`render_image`]: a whole image on this machine's cores, as `farm render` makes it.
//!
//! A fixed number of scoped threads each keep one [`RayScratch`] and take the next tile from a shared atomic
//! counter until none are left, so fast tiles do not wait for slow ones. Each tile goes through the same
//! [`render_tile_with`] a farm worker runs, so the image is the same bytes for any tile size and thread
//! count, and the same as the farm's.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

use crate::octree::RayScratch;
use crate::scene::{RenderSettings, Sampling};
use crate::shading::RayCounts;

use super::error::RenderError;
use super::image::Image;
use super::prepared::PreparedScene;
use super::sampling_map::SamplingMap;
use super::settings::check_settings;
use super::tile::{render_tile_with, Tile, TilePixels};

/// How a local render is split up. Neither setting changes the pixels, only the speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LocalOptions {
    /// Rendering threads, at least 1.
    pub threads: usize,
    /// The side of the square tiles in pixels, at least 1: small enough that the threads stay busy to the
    /// end, large enough that per-tile overhead does not show.
    pub tile_size: u32,
}

impl LocalOptions {
    /// The default tile side: 1200 tiles for a 640x480 image, plenty to balance a few cores.
    pub const DEFAULT_TILE_SIZE: u32 = 16;
}

/// A finished image and what it cost.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedImage {
    /// The linear RGB image.
    pub image: Image,
    /// The rays traced, by kind, summed over the tiles.
    pub rays: RayCounts,
    /// With adaptive sampling, the level every pixel reached; `None` with the grid.
    pub sampling_map: Option<SamplingMap>,
}

/// Renders the image `settings` describes with `options.threads` threads, calling `on_tile` (from the
/// rendering threads, in no particular order) after each tile, e.g. to show progress.
pub fn render_image(
    prepared: &PreparedScene,
    settings: &RenderSettings,
    options: LocalOptions,
    on_tile: &(dyn Fn(&TilePixels) + Sync),
) -> Result<RenderedImage, RenderError> {
    check_settings(settings)?;
    if options.threads == 0 {
        return Err(RenderError::invalid("threads", "must be at least 1"));
    }
    if options.tile_size == 0 {
        return Err(RenderError::invalid("tile size", "must be at least 1"));
    }
    let tiles: Vec<Tile> = Tile::grid(settings.width, settings.height, options.tile_size).collect();
    let next = AtomicUsize::new(0);
    let image = Mutex::new(Image::new(settings.width, settings.height));
    let adaptive = matches!(settings.sampling, Sampling::Adaptive(_));
    let sampling_map = Mutex::new(adaptive.then(|| SamplingMap::new(settings.width, settings.height)));
    let worker = || -> Result<RayCounts, RenderError> {
        let mut scratch = RayScratch::new();
        let mut rays = RayCounts::default();
        while let Some(&tile) = tiles.get(next.fetch_add(1, Ordering::Relaxed)) {
            let pixels = render_tile_with(prepared, settings, tile, &mut scratch)?;
            rays += pixels.rays;
            image.lock().unwrap_or_else(PoisonError::into_inner).insert(&pixels)?;
            if let Some(map) = sampling_map.lock().unwrap_or_else(PoisonError::into_inner).as_mut() {
                map.insert(&pixels)?;
            }
            on_tile(&pixels);
        }
        Ok(rays)
    };
    let threads = options.threads.min(tiles.len()).max(1);
    let results: Vec<Result<RayCounts, RenderError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads).map(|_| scope.spawn(worker)).collect();
        handles
            .into_iter()
            .map(|handle| {
                // A panic in a rendering thread is a bug; it goes on to the caller unchanged.
                handle.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    });
    let mut rays = RayCounts::default();
    for result in results {
        rays += result?;
    }
    let image = image.into_inner().unwrap_or_else(PoisonError::into_inner);
    let sampling_map = sampling_map.into_inner().unwrap_or_else(PoisonError::into_inner);
    Ok(RenderedImage { image, rays, sampling_map })
}
