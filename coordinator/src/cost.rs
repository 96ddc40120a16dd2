//! [`Cost`]: what a tile cost (its rays, its primary rays, its pixels and, with adaptive sampling, the level each
//! pixel reached) and a job's sum of them; and [`Reported`], the same figures as a worker sends them or the store
//! reads them back, checked against the tile and the job's sampling before they count.
//!
//! The figures are exact integers, so a job's sum is the same whatever the order its tiles came in, and the level
//! histogram the farm reports is `farm render`'s for the same settings (the levels do not depend on the tiling;
//! the primary rays do, a little, since a tile's border corners are traced by both tiles beside it).

use farm_core::render::{LevelHistogram, Tile};
use farm_core::scene::Sampling;

/// What one tile, or a job's finished tiles together, cost.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cost {
    /// Rays of every kind: the work, which the time left is predicted from.
    pub rays: u64,
    /// Primary rays (from the camera): what the sampling spent.
    pub primary_rays: u64,
    /// Pixels: with the primary rays, the rays a pixel.
    pub pixels: u64,
    /// With adaptive sampling, the pixels by the deepest level each reached; empty on the grid.
    pub levels: LevelHistogram,
}

/// A tile's figures as they came (from a worker's result, or the store), not yet checked.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Reported {
    /// Rays of every kind.
    pub rays: u64,
    /// Of those, the primary ones.
    pub primary_rays: u64,
    /// Pixels by level, from level 0; a peer's, so of any length until checked.
    pub levels: Vec<u64>,
}

impl Cost {
    /// Adds another tile's (or job's) cost.
    pub fn add(&mut self, other: &Cost) {
        self.rays = self.rays.saturating_add(other.rays);
        self.primary_rays = self.primary_rays.saturating_add(other.primary_rays);
        self.pixels = self.pixels.saturating_add(other.pixels);
        self.levels.add(&other.levels);
    }

    /// Primary rays a pixel; `None` before any pixel is done.
    pub fn rays_per_pixel(&self) -> Option<f64> {
        (self.pixels > 0).then(|| self.primary_rays as f64 / self.pixels as f64)
    }

    /// The figures as the store keeps them.
    pub fn reported(&self) -> Reported {
        Reported { rays: self.rays, primary_rays: self.primary_rays, levels: self.levels.counts().to_vec() }
    }

    /// A done job's cost read back from the store: `pixels` is the image's, and levels past the deepest one
    /// count as the deepest (the store's own bytes, which a damaged file could make anything). A job done before
    /// the store kept totals has none (no rays): it counts no pixels either, so it claims no rays a pixel.
    pub fn of_done_job(stored: &Reported, pixels: u64) -> Cost {
        Cost {
            rays: stored.rays,
            primary_rays: stored.primary_rays,
            pixels: if stored.rays == 0 { 0 } else { pixels },
            levels: LevelHistogram::from_counts(&stored.levels),
        }
    }
}

impl Reported {
    /// The cost of `tile` of a job sampled with `sampling`, or why these figures cannot be that tile's: levels
    /// with the grid, more levels than `max_level` allows, levels that do not add up to the tile's pixels, or more
    /// primary rays than rays. Checks the length before anything is summed, so a peer's long list costs nothing.
    pub fn check(&self, tile: &Tile, sampling: Sampling) -> Result<Cost, String> {
        let pixels = tile.pixel_count() as u64;
        if self.primary_rays > self.rays {
            return Err(format!("{} primary rays but {} rays in all", self.primary_rays, self.rays));
        }
        let levels = match sampling {
            Sampling::Grid if self.levels.is_empty() => LevelHistogram::default(),
            Sampling::Grid => return Err("a level histogram for a job that samples a grid".into()),
            Sampling::Adaptive(adaptive) => {
                let most = adaptive.max_level as usize + 1;
                if self.levels.len() > most {
                    return Err(format!(
                        "{} levels, but the job's max_level {} has {most}",
                        self.levels.len(),
                        adaptive.max_level
                    ));
                }
                let counted = self.levels.iter().try_fold(0_u64, |sum, &count| sum.checked_add(count));
                if counted != Some(pixels) {
                    let counted = counted.map_or_else(|| "more than 2^64".to_owned(), |counted| counted.to_string());
                    return Err(format!("{counted} pixels by level, but the tile has {pixels}"));
                }
                LevelHistogram::from_counts(&self.levels)
            }
        };
        Ok(Cost { rays: self.rays, primary_rays: self.primary_rays, pixels, levels })
    }
}

#[cfg(test)]
mod tests {
    use farm_core::render::Tile;
    use farm_core::scene::{Adaptive, Sampling};

    use super::{Cost, Reported};

    const TILE: Tile = Tile { x: 0, y: 0, width: 4, height: 2 };

    fn adaptive(max_level: u32) -> Sampling {
        Sampling::Adaptive(Adaptive { max_level, ..Adaptive::default() })
    }

    #[test]
    fn a_tiles_figures_are_taken_when_they_fit_its_pixels_and_sampling() {
        let grid = Reported { rays: 40, primary_rays: 32, levels: Vec::new() };
        let cost = grid.check(&TILE, Sampling::Grid).unwrap_or_else(|error| panic!("{error}"));
        assert_eq!((cost.rays, cost.primary_rays, cost.pixels, cost.levels.total()), (40, 32, 8, 0));
        let split = Reported { rays: 90, primary_rays: 60, levels: vec![5, 0, 3] };
        let cost = split.check(&TILE, adaptive(2)).unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(cost.levels.counts(), [5, 0, 3]);
        assert_eq!(cost.rays_per_pixel(), Some(7.5));
    }

    #[test]
    fn figures_that_cannot_be_the_tiles_are_refused() {
        let refused = |reported: Reported, sampling| reported.check(&TILE, sampling).err().unwrap_or_default();
        let levels = |levels: Vec<u64>| Reported { rays: 10, primary_rays: 9, levels };
        assert!(refused(levels(vec![8]), Sampling::Grid).contains("grid"));
        assert!(refused(levels(vec![4, 4, 0, 0]), adaptive(2)).contains("4 levels"));
        assert!(refused(levels(vec![4, 3]), adaptive(2)).contains("7 pixels by level, but the tile has 8"));
        assert!(refused(levels(vec![u64::MAX, 2]), adaptive(2)).contains("more than 2^64"));
        let many = levels(vec![1; 1_000_000]);
        assert!(refused(many, adaptive(5)).contains("1000000 levels"), "the length alone refuses a long list");
        let lying = Reported { rays: 1, primary_rays: 2, levels: Vec::new() };
        assert!(refused(lying, Sampling::Grid).contains("2 primary rays but 1"));
    }

    #[test]
    fn costs_add_up_and_come_back_from_the_store() {
        let mut job = Cost::default();
        assert_eq!(job.rays_per_pixel(), None);
        for levels in [vec![5, 0, 3], vec![8]] {
            let reported = Reported { rays: 100, primary_rays: 40, levels };
            job.add(&reported.check(&TILE, adaptive(3)).unwrap_or_else(|error| panic!("{error}")));
        }
        assert_eq!((job.rays, job.primary_rays, job.pixels), (200, 80, 16));
        assert_eq!(job.levels.counts(), [13, 0, 3]);
        assert_eq!(Cost::of_done_job(&job.reported(), 16), job);
        assert_eq!(Cost::of_done_job(&Cost::default().reported(), 16).rays_per_pixel(), None, "no totals kept");
    }
}
