//! [`RayCounts`]: the rays traced, by kind, for the statistics `farm render` reports.

use std::ops::AddAssign;

use serde::{Deserialize, Serialize};

/// How many rays of each kind were traced. Counts are exact integers, so summing them over tiles gives the same
/// total whatever the tiling and thread count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RayCounts {
    /// Rays from the camera, `spp` per pixel: the part of the work that the image size fixes.
    pub primary: u64,
    /// Rays from a surface point towards a light: usually the most numerous, one per light per hit.
    pub shadow: u64,
    /// Mirror-reflected rays, spawned where `kr` (or light that total internal reflection turns back) is
    /// not zero.
    pub reflected: u64,
    /// Refracted rays, spawned where `kt` is not zero and the ray is not totally reflected.
    pub refracted: u64,
}

impl RayCounts {
    /// Every ray of every kind.
    pub fn total(&self) -> u64 {
        self.primary + self.shadow + self.reflected + self.refracted
    }
}

impl AddAssign for RayCounts {
    fn add_assign(&mut self, other: RayCounts) {
        self.primary += other.primary;
        self.shadow += other.shadow;
        self.reflected += other.reflected;
        self.refracted += other.refracted;
    }
}
