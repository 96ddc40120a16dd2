//! [`CausticMap`]: the caustic triangles of every receiver, indexed for the shader.
//!
//! Each caustic triangle is stored in its receiver's barycentric coordinates `(u, v)` (the weights of the
//! receiver's second and third corner), which is what every ray hit already carries: a shading point needs no
//! projection, and the same numbers mean the same point wherever the receiver lies. Each receiver has a small
//! uniform grid over the unit square of `(u, v)` (about one cell per caustic triangle, at most
//! [`CausticMap::MAX_GRID`] per side), each cell listing the caustic triangles whose bounds touch it, so a
//! lookup tests only one cell's few triangles however many the receiver holds, and allocates nothing.

use glam::{DVec2, Vec3};
use serde::{Deserialize, Serialize};

use super::coverage::weights;
use super::stats::CausticStats;

/// One caustic triangle on a receiver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CausticTriangle {
    /// The corners in the receiver's barycentric coordinates `(u, v)`, counter-clockwise in them.
    pub corners: [[f32; 2]; 3],
    /// The irradiance at each corner, per channel: all three equal for constant caustic triangles.
    pub irradiance: [[f32; 3]; 3],
    /// The area in world units, computed before the corners were rounded to `f32`, so flux sums are exact.
    pub area: f32,
    /// Whether the light arrives on the side the receiver's winding faces; it shows only to viewers on that side.
    pub front: bool,
}

/// One receiver's part of the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
struct ReceiverEntry {
    /// Where its caustic triangles start in [`CausticMap::triangles`].
    first_triangle: u32,
    /// How many it has.
    triangle_count: u32,
    /// Where its grid's cells start in [`CausticMap::cell_starts`].
    first_cell: u32,
    /// Its grid's cells per side.
    side: u32,
}

/// Every receiver's caustic triangles, and what the pass that made them did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CausticMap {
    /// Per scene triangle, the index of its entry in `receivers`, or [`CausticMap::NONE`]; empty when there
    /// are no caustics at all.
    slots: Vec<u32>,
    /// The receivers that hold caustic triangles, by ascending scene index.
    receivers: Vec<ReceiverEntry>,
    /// Per grid cell (the receivers' grids one after another, row by row), where its list starts in
    /// `cell_items`; each receiver's cells are followed by one closing entry.
    cell_starts: Vec<u32>,
    /// The caustic triangles (indices into `triangles`) of each cell.
    cell_items: Vec<u32>,
    /// The caustic triangles, receiver after receiver.
    triangles: Vec<CausticTriangle>,
    /// What the pass did.
    stats: CausticStats,
}

impl CausticMap {
    /// A scene triangle with no caustic triangles.
    const NONE: u32 = u32::MAX;
    /// The most grid cells per side of one receiver.
    pub const MAX_GRID: u32 = 256;

    /// A map without caustic triangles, e.g. from a pass that did not run.
    pub fn empty(stats: CausticStats) -> CausticMap {
        CausticMap { stats, ..CausticMap::default() }
    }

    /// The map of `triangles` (each with its receiver's scene index) in a scene of `triangle_count` triangles.
    /// The order of caustic triangles on one receiver is kept, so the same input gives the same map.
    pub(crate) fn build(
        triangle_count: usize,
        mut triangles: Vec<(u32, CausticTriangle)>,
        mut stats: CausticStats,
    ) -> CausticMap {
        triangles.retain(|(receiver, _)| (*receiver as usize) < triangle_count);
        // Stable, so each receiver keeps the pass's order.
        triangles.sort_by_key(|(receiver, _)| *receiver);
        let mut map = CausticMap { slots: vec![CausticMap::NONE; triangle_count], stats, ..CausticMap::default() };
        let mut start = 0;
        while start < triangles.len() {
            let receiver = triangles[start].0;
            let end = start + triangles[start..].iter().take_while(|(r, _)| *r == receiver).count();
            let run: Vec<CausticTriangle> = triangles[start..end].iter().map(|(_, triangle)| *triangle).collect();
            if let Some(slot) = map.slots.get_mut(receiver as usize) {
                *slot = map.receivers.len() as u32;
            }
            map.add_receiver(&run);
            start = end;
        }
        stats.caustic_triangles = map.triangles.len() as u64;
        stats.receivers = map.receivers.len() as u64;
        map.stats = stats;
        if map.triangles.is_empty() {
            map.slots = Vec::new();
        }
        map
    }

    /// Appends one receiver's caustic triangles and its grid.
    fn add_receiver(&mut self, run: &[CausticTriangle]) {
        let side = ((run.len() as f64).sqrt().ceil() as u32).clamp(1, CausticMap::MAX_GRID);
        let cells = (side * side) as usize;
        let first_triangle = self.triangles.len() as u32;
        let first_cell = self.cell_starts.len() as u32;
        // Count each cell's triangles, make the counts into starts, then place the triangles.
        let mut counts = vec![0_u32; cells];
        for triangle in run {
            for cell in cells_of(triangle, side) {
                counts[cell] += 1;
            }
        }
        let mut next = Vec::with_capacity(cells);
        let mut at = self.cell_items.len() as u32;
        for count in &counts {
            next.push(at);
            at += count;
        }
        self.cell_starts.extend_from_slice(&next);
        self.cell_starts.push(at);
        self.cell_items.resize(at as usize, 0);
        for (index, triangle) in run.iter().enumerate() {
            for cell in cells_of(triangle, side) {
                if let Some(item) = self.cell_items.get_mut(next[cell] as usize) {
                    *item = first_triangle + index as u32;
                }
                next[cell] += 1;
            }
        }
        self.triangles.extend_from_slice(run);
        self.receivers.push(ReceiverEntry { first_triangle, triangle_count: run.len() as u32, first_cell, side });
    }

    /// Records the pass's wall time, once the map is built (building it is part of the pass).
    pub(crate) fn set_pass_seconds(&mut self, seconds: f64) {
        self.stats.pass_seconds = seconds;
    }

    /// Whether there are no caustic triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// What the pass did.
    pub fn stats(&self) -> &CausticStats {
        &self.stats
    }

    /// Every caustic triangle, receiver after receiver.
    pub fn triangles(&self) -> &[CausticTriangle] {
        &self.triangles
    }

    /// The caustic triangles on the scene triangle `receiver` (none for a triangle that holds none).
    pub fn on_receiver(&self, receiver: u32) -> &[CausticTriangle] {
        self.entry(receiver)
            .and_then(|entry| {
                let start = entry.first_triangle as usize;
                self.triangles.get(start..start + entry.triangle_count as usize)
            })
            .unwrap_or_default()
    }

    /// The caustic irradiance at the point `(u, v)` of the scene triangle `receiver` (barycentrics as a ray hit
    /// gives them), seen from the side `front` of its winding: the sum over the caustic triangles covering it.
    #[inline]
    pub fn irradiance(&self, receiver: u32, u: f32, v: f32, front: bool) -> Vec3 {
        let mut sum = Vec3::ZERO;
        for (triangle, w) in self.covering(receiver, u, v) {
            if triangle.front == front {
                let [a, b, c] = triangle.irradiance.map(Vec3::from_array);
                sum += a * w[0] + b * w[1] + c * w[2];
            }
        }
        sum
    }

    /// The caustic triangles covering the point `(u, v)` of `receiver`, from either side, with the point's
    /// barycentric weights in each; allocates nothing.
    pub fn covering(&self, receiver: u32, u: f32, v: f32) -> impl Iterator<Item = (&CausticTriangle, [f32; 3])> {
        self.cell(receiver, u, v).iter().filter_map(move |&index| {
            let triangle = self.triangles.get(index as usize)?;
            weights(&triangle.corners, [u, v]).map(|w| (triangle, w))
        })
    }

    /// The receiver's entry, if it holds caustic triangles.
    fn entry(&self, receiver: u32) -> Option<&ReceiverEntry> {
        let slot = *self.slots.get(receiver as usize)?;
        self.receivers.get(slot as usize)
    }

    /// The caustic triangles listed in the grid cell holding `(u, v)` on `receiver`.
    fn cell(&self, receiver: u32, u: f32, v: f32) -> &[u32] {
        let Some(entry) = self.entry(receiver) else {
            return &[];
        };
        let side = entry.side;
        let (x, y) = (grid_index(u, side), grid_index(v, side));
        let cell = (entry.first_cell + y * side + x) as usize;
        match (self.cell_starts.get(cell), self.cell_starts.get(cell + 1)) {
            (Some(&start), Some(&end)) => self.cell_items.get(start as usize..end as usize).unwrap_or_default(),
            _ => &[],
        }
    }
}

/// The grid row or column of a barycentric coordinate; points a rounding error outside `[0, 1]` (and NaN, which
/// `as` takes to 0) go to the nearest cell.
#[inline(always)]
fn grid_index(coordinate: f32, side: u32) -> u32 {
    ((coordinate * side as f32) as u32).min(side - 1)
}

/// The cells of a `side` x `side` grid that a (counter-clockwise) caustic triangle overlaps: those of its bounds
/// that no edge of it separates from the triangle (the separating-axis test, in `f64`, with each cell grown by
/// a rounding margin so a point the lookup puts in a cell is never outside what the cell was tested as). A
/// sliver across the receiver is listed only in the cells it crosses, not in all of its bounds'.
fn cells_of(triangle: &CausticTriangle, side: u32) -> impl Iterator<Item = usize> {
    let [a, b, c] = triangle.corners;
    let (lo_u, hi_u) = (a[0].min(b[0]).min(c[0]), a[0].max(b[0]).max(c[0]));
    let (lo_v, hi_v) = (a[1].min(b[1]).min(c[1]), a[1].max(b[1]).max(c[1]));
    let (x0, x1) = (grid_index(lo_u, side), grid_index(hi_u, side));
    let (y0, y1) = (grid_index(lo_v, side), grid_index(hi_v, side));
    let corners = triangle.corners.map(|[u, v]| DVec2::new(f64::from(u), f64::from(v)));
    let size = 1.0 / f64::from(side);
    let overlaps = move |x: u32, y: u32| {
        let margin = 1e-6;
        let lo = DVec2::new(f64::from(x) * size - margin, f64::from(y) * size - margin);
        let hi = DVec2::new(f64::from(x + 1) * size + margin, f64::from(y + 1) * size + margin);
        let cell = [lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)];
        (0..3).all(|i| {
            let (from, to) = (corners[i], corners[(i + 1) % 3]);
            cell.iter().any(|&p| (to - from).perp_dot(p - from) >= 0.0)
        })
    };
    (y0..=y1)
        .flat_map(move |y| (x0..=x1).map(move |x| (x, y)))
        .filter(move |&(x, y)| overlaps(x, y))
        .map(move |(x, y)| (y * side + x) as usize)
}
