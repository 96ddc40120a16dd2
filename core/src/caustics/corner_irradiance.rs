//! The irradiance at the corners of caustic triangles, for [`super::IrradianceMode::Interpolated`]: at each
//! corner, the flux of all beams sharing it over their total area, `sum(E_b A_b) / sum(A_b)`.
//!
//! That is the mean irradiance over the fan of beams around the corner, which differs from the irradiance at the
//! corner only in second order where the fan surrounds it, and a beam that focuses to a sliver (small area, huge
//! `E`) weighs in by its flux, not by its `E`. Beams share a corner when their corners land on the same point of
//! one plane, to the bit, from the same light: the beams' sub-triangles share corners exactly (see
//! [`super::beam`]), and the same corner ray lands on the same point.
//!
//! The sums are added in the order of the beams, which the pass fixes, so the result does not depend on the
//! hash map's order (it is only looked up).

use std::collections::HashMap;

use glam::{DVec2, DVec3};

/// A corner's identity: its plane and light, and its two coordinates in the plane's frame, as bits.
pub(crate) type CornerKey = [u64; 3];

/// The sums of the beams around each corner.
#[derive(Debug, Default)]
pub(crate) struct CornerSums {
    /// Per corner, `sum(E_b A_b)` per channel and `sum(A_b)`.
    sums: HashMap<CornerKey, (DVec3, f64)>,
}

/// The key of a corner at `point` in plane `group`, lit by light `light`.
pub(crate) fn corner_key(group: u32, light: u32, point: DVec2) -> CornerKey {
    // `+ 0.0` turns a negative zero into the positive one, which is the same point.
    [u64::from(group) << 32 | u64::from(light), (point.x + 0.0).to_bits(), (point.y + 0.0).to_bits()]
}

impl CornerSums {
    /// Adds a beam of irradiance `irradiance` and area `area` that has a corner at `key`.
    pub fn add(&mut self, key: CornerKey, irradiance: DVec3, area: f64) {
        let entry = self.sums.entry(key).or_insert((DVec3::ZERO, 0.0));
        entry.0 += irradiance * area;
        entry.1 += area;
    }

    /// The irradiance at a corner, if some beam with area has it.
    pub fn irradiance(&self, key: &CornerKey) -> Option<DVec3> {
        let (flux, area) = self.sums.get(key)?;
        (*area > 0.0).then(|| *flux / *area)
    }
}
