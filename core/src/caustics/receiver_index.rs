//! [`CausticMap`]: the caustic triangles of every receiver, indexed for the shader.
//!
//! Each caustic triangle is stored in its receiver's barycentric coordinates `(u, v)` (the weights of the
//! receiver's second and third corner), so the same numbers mean the same point wherever the receiver lies,
//! kept in f64 relative to the lower corner of the receiver's caustics' bounds: in f32 a barycentric coordinate
//! is only good to 2^-24 of the receiver's size (6 thousandths on a floor 10^5 wide, a tenth of a caustic
//! there). A lookup takes the point's barycentrics in f64 for the same reason (the shader computes them from its
//! hit point, [`crate::geometry::SurfacePoint::barycentrics`]).
//!
//! Each receiver has a quadtree over those bounds: a cell holding more than [`LEAF_TRIANGLES`] caustic triangles
//! is split in four (down to [`MAX_DEPTH`] levels, and while a split separates them without more than doubling
//! their references), each caustic triangle listed in every leaf it overlaps. A lookup walks down to the leaf holding the point and tests its few
//! triangles, however many the receiver holds and however unevenly they are spread (a focused spot of tiny
//! triangles beside a few huge dim ones fanned out across a large floor), and allocates nothing.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::coverage::weights;
use super::stats::CausticStats;

/// One caustic triangle on a receiver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CausticTriangle {
    /// The corners in the receiver's barycentric coordinates `(u, v)`, counter-clockwise in them, relative to
    /// the lower corner of the receiver's caustic bounds ([`CausticMap::barycentrics`] adds it back).
    pub corners: [[f64; 2]; 3],
    /// The irradiance at each corner, per channel: all three equal for constant caustic triangles.
    pub irradiance: [[f32; 3]; 3],
    /// The area in world units, computed before the corners were rounded to `f32`, so flux sums are exact.
    pub area: f32,
    /// Whether the light arrives on the side the receiver's winding faces; it shows only to viewers on that side.
    pub front: bool,
}

/// One receiver's part of the map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct ReceiverEntry {
    /// Where its caustic triangles start in [`CausticMap::triangles`].
    first_triangle: u32,
    /// How many it has.
    triangle_count: u32,
    /// Its quadtree's root in [`CausticMap::nodes`].
    root: u32,
    /// The lower corner of its caustic triangles' bounds, in its barycentric coordinates.
    origin: [f64; 2],
    /// The bounds' size, the same on both axes (the quadtree's cells are squares of the barycentric plane).
    size: f64,
}

/// A node of a receiver's quadtree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
struct CellNode {
    /// Inner node: the index of its first child (the four are `x | y << 1`, bit set = upper half). Leaf: where
    /// its triangles start in [`CausticMap::cell_items`].
    first: u32,
    /// Leaf: how many triangles it lists. Inner node: [`CellNode::INNER`].
    count: u32,
}

impl CellNode {
    const INNER: u32 = u32::MAX;
}

/// A caustic triangle as the pass makes it, before the map stores it relative to its receiver's bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ReceivedCaustic {
    /// The corners in the receiver's barycentric coordinates, counter-clockwise in them.
    pub corners: [[f64; 2]; 3],
    /// The irradiance at each corner, per channel.
    pub irradiance: [[f32; 3]; 3],
    /// The area in world units.
    pub area: f32,
    /// Whether the light arrives on the side the receiver's winding faces.
    pub front: bool,
}

/// A quadtree cell holding more caustic triangles than this is split.
pub const LEAF_TRIANGLES: usize = 4;
/// The deepest a receiver's quadtree goes: cells of 2^-24 of the caustics' bounds.
pub const MAX_DEPTH: u32 = 24;
/// A cap on the references one receiver's quadtree may make, per caustic triangle, so that overlapping huge
/// triangles cannot make it grow as 4^depth (a split is also not made when it would more than double them).
const REFERENCES_PER_TRIANGLE: usize = 256;

/// Every receiver's caustic triangles, and what the pass that made them did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CausticMap {
    /// Per scene triangle, the index of its entry in `receivers`, or [`CausticMap::NONE`]; empty when there
    /// are no caustics at all.
    slots: Vec<u32>,
    /// The receivers that hold caustic triangles, by ascending scene index.
    receivers: Vec<ReceiverEntry>,
    /// The receivers' quadtrees' nodes, one tree after another.
    nodes: Vec<CellNode>,
    /// The caustic triangles (indices into `triangles`) of each leaf.
    cell_items: Vec<u32>,
    /// The caustic triangles, receiver after receiver.
    triangles: Vec<CausticTriangle>,
    /// What the pass did.
    stats: CausticStats,
}

impl CausticMap {
    /// A scene triangle with no caustic triangles.
    const NONE: u32 = u32::MAX;

    /// A map without caustic triangles, e.g. from a pass that did not run.
    pub fn empty(stats: CausticStats) -> CausticMap {
        CausticMap { stats, ..CausticMap::default() }
    }

    /// The map of `triangles` (each with its receiver's scene index) in a scene of `triangle_count` triangles.
    /// The order of caustic triangles on one receiver is kept, so the same input gives the same map.
    pub(crate) fn build(
        triangle_count: usize,
        mut triangles: Vec<(u32, ReceivedCaustic)>,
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
            let run: Vec<ReceivedCaustic> = triangles[start..end].iter().map(|(_, triangle)| *triangle).collect();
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

    /// Appends one receiver's caustic triangles, relative to their bounds, and its quadtree.
    fn add_receiver(&mut self, received: &[ReceivedCaustic]) {
        let corners = || received.iter().flat_map(|triangle| triangle.corners);
        let lo = corners().fold([f64::INFINITY; 2], |lo, [u, v]| [lo[0].min(u), lo[1].min(v)]);
        let hi = corners().fold([f64::NEG_INFINITY; 2], |hi, [u, v]| [hi[0].max(u), hi[1].max(v)]);
        let size = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(f64::MIN_POSITIVE);
        let first_triangle = self.triangles.len() as u32;
        self.triangles.extend(received.iter().map(|triangle| CausticTriangle {
            corners: triangle.corners.map(|[u, v]| [u - lo[0], v - lo[1]]),
            irradiance: triangle.irradiance,
            area: triangle.area,
            front: triangle.front,
        }));
        let root = self.nodes.len() as u32;
        self.nodes.push(CellNode { first: 0, count: 0 });
        let all: Vec<u32> = (first_triangle..self.triangles.len() as u32).collect();
        let mut budget = received.len().max(64) * REFERENCES_PER_TRIANGLE;
        self.split(root as usize, [0.0; 2], size, all, 0, &mut budget);
        self.receivers.push(ReceiverEntry {
            first_triangle,
            triangle_count: received.len() as u32,
            root,
            origin: lo,
            size,
        });
    }

    /// Makes node `node`, the cell `[lo, lo + size]^2`, a leaf of `inside` or splits it.
    fn split(&mut self, node: usize, lo: [f64; 2], size: f64, inside: Vec<u32>, depth: u32, budget: &mut usize) {
        if inside.len() > LEAF_TRIANGLES && depth < MAX_DEPTH {
            let half = size * 0.5;
            let children: Vec<([f64; 2], Vec<u32>)> = (0..4)
                .map(|child| {
                    let corner = [lo[0] + half * (child & 1) as f64, lo[1] + half * (child >> 1) as f64];
                    let held = inside
                        .iter()
                        .copied()
                        .filter(|&index| overlaps(&self.triangles[index as usize], corner, half))
                        .collect::<Vec<u32>>();
                    (corner, held)
                })
                .collect();
            let references: usize = children.iter().map(|(_, held)| held.len()).sum();
            let separates = children.iter().any(|(_, held)| held.len() < inside.len());
            // A split that makes more than twice the references mostly copies triangles larger than its cells
            // (a fan around a shared corner, which no split below the fan's size separates).
            let separates = separates && references <= 2 * inside.len();
            if separates && references <= *budget {
                *budget -= references;
                let first = self.nodes.len();
                self.nodes.extend([CellNode { first: 0, count: 0 }; 4]);
                self.nodes[node] = CellNode { first: first as u32, count: CellNode::INNER };
                for (child, (corner, held)) in children.into_iter().enumerate() {
                    self.split(first + child, corner, half, held, depth + 1, budget);
                }
                return;
            }
        }
        self.nodes[node] = CellNode { first: self.cell_items.len() as u32, count: inside.len() as u32 };
        self.cell_items.extend_from_slice(&inside);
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

    /// The receiver's barycentric coordinates of a caustic triangle's corner stored on it (`corner` one of the
    /// triangle's [`CausticTriangle::corners`]).
    pub fn barycentrics(&self, receiver: u32, corner: [f64; 2]) -> Option<[f64; 2]> {
        let entry = self.entry(receiver)?;
        Some([entry.origin[0] + corner[0], entry.origin[1] + corner[1]])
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

    /// The caustic irradiance at the point `(u, v)` of the scene triangle `receiver` (its barycentric weights of
    /// the second and third corner, in f64), seen from the side `front` of its winding: the sum over the caustic
    /// triangles covering it.
    #[inline]
    pub fn irradiance(&self, receiver: u32, u: f64, v: f64, front: bool) -> Vec3 {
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
    pub fn covering(&self, receiver: u32, u: f64, v: f64) -> impl Iterator<Item = (&CausticTriangle, [f32; 3])> {
        let (leaf, local) = match self.entry(receiver) {
            Some(entry) => {
                let local = [u - entry.origin[0], v - entry.origin[1]];
                (self.leaf(entry, local), local)
            }
            None => (&[][..], [0.0; 2]),
        };
        leaf.iter().filter_map(move |&index| {
            let triangle = self.triangles.get(index as usize)?;
            weights(&triangle.corners, local).map(|w| (triangle, w))
        })
    }

    /// The receiver's entry, if it holds caustic triangles.
    fn entry(&self, receiver: u32) -> Option<&ReceiverEntry> {
        let slot = *self.slots.get(receiver as usize)?;
        self.receivers.get(slot as usize)
    }

    /// The caustic triangles listed in the quadtree leaf holding the point `local` (relative to the receiver's
    /// bounds); none outside them, where nothing covers it.
    fn leaf(&self, entry: &ReceiverEntry, local: [f64; 2]) -> &[u32] {
        let size = entry.size;
        // NaN fails too.
        if !(local[0] >= 0.0 && local[1] >= 0.0 && local[0] <= size && local[1] <= size) {
            return &[];
        }
        let (mut lo, mut size, mut index) = ([0.0; 2], size, entry.root as usize);
        loop {
            let Some(&node) = self.nodes.get(index) else { return &[] };
            if node.count != CellNode::INNER {
                let start = node.first as usize;
                return self.cell_items.get(start..start + node.count as usize).unwrap_or_default();
            }
            size *= 0.5;
            let (right, up) = (local[0] >= lo[0] + size, local[1] >= lo[1] + size);
            lo = [lo[0] + if right { size } else { 0.0 }, lo[1] + if up { size } else { 0.0 }];
            index = node.first as usize + usize::from(right) + 2 * usize::from(up);
        }
    }
}

/// Whether a (counter-clockwise) caustic triangle overlaps the square `[lo, lo + size]^2`, grown by a rounding
/// margin so that a point the lookup puts in a cell is never outside what the cell was tested as: the square's
/// bounds against the triangle's, then the separating-axis test on the triangle's edges. A sliver across the
/// receiver is listed only in the cells it crosses, not in all of its bounds'.
fn overlaps(triangle: &CausticTriangle, lo: [f64; 2], size: f64) -> bool {
    let margin = size * 1e-9;
    let (lo, hi) = ([lo[0] - margin, lo[1] - margin], [lo[0] + size + margin, lo[1] + size + margin]);
    let corners = triangle.corners;
    for axis in 0..2 {
        let (min, max) =
            corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[axis]), b.max(p[axis])));
        if max < lo[axis] || min > hi[axis] {
            return false;
        }
    }
    let cell = [lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]];
    (0..3).all(|i| {
        let (from, to) = (corners[i], corners[(i + 1) % 3]);
        cell.iter().any(|p| (to[0] - from[0]) * (p[1] - from[1]) - (to[1] - from[1]) * (p[0] - from[0]) >= 0.0)
    })
}
