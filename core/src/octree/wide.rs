//! The octree as the traversals read it: one 64-byte node per inner voxel, holding for each of its 8 children
//! the bounds of what that child really holds, quantised outwards to 8 bits a plane.
//!
//! # Tight child boxes
//! A voxel's walls are where the octree split, not where its triangles are: a leaf on the edge of a mesh is
//! mostly empty space, and a ray through that space costs a visit and a leaf's tests for nothing. So each
//! child's box is the union, over the triangles it holds, of the triangle's bounding box grown by its error
//! margin, clipped to the child's voxel. Every hit the triangle test can report on a triangle lies within its
//! margin of it (the build's argument, [`super::build`]) and in some leaf's voxel holding the triangle, so it
//! lies in that leaf's box and in every ancestor's: a ray that misses a box cannot have its nearest hit inside.
//!
//! # Quantised outwards, decoded the same everywhere
//! A child's planes are stored as 8-bit steps of 1/255 of its parent's own box, which is itself the parent's
//! decoded quantised box (the root's is stored in f32). [`dequantize`] is the one formula both the build and
//! the traversal use, in the same f32 operations (no fused multiply-add, no reciprocal approximation), so the
//! build can check each plane it stores: it keeps the largest lower step whose decoded plane is at or below the
//! true bound and the smallest upper step at or above it. The decoded box therefore contains the true one
//! exactly, whatever the rounding, on every SIMD path. Steps 0 and 255 decode to the parent's planes
//! themselves, so a child's box always fits.
//!
//! # Children
//! A node's children that are inner voxels are stored next to each other in [`super::Octree`]'s node array,
//! from `first_inner`, in child order; those that are leaves have their reference ranges next to each other
//! from `first_leaf`. A child's place is its rank among the children of its kind, a population count.

use serde::{Deserialize, Serialize};

/// In a [`NodeRef`]: set for a leaf, whose index is then into the leaves rather than the inner nodes.
pub(super) const LEAF: u32 = 1 << 31;

/// A child as the traversal pushes it: an inner node's index, or [`LEAF`] with a leaf's index.
pub(super) type NodeRef = u32;

/// One inner voxel: its children's quantised boxes and where its children are. One cache line.
#[repr(C, align(64))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct InnerNode {
    /// Per axis, the lower (`planes[2 * axis]`) and upper (`planes[2 * axis + 1]`) plane of each child's box,
    /// in steps of 1/255 of this node's own box, rounded outwards; all 8 children side by side so one 8-wide
    /// test reads one array per plane.
    planes: [[u8; 8]; 6],
    /// The index of this node's first inner child in the node array; the others follow in child order.
    first_inner: u32,
    /// The index of this node's first leaf child in the leaf array; the others follow in child order.
    first_leaf: u32,
    /// Children that hold any triangle: only those are visited.
    occupied: u8,
    /// Children (among the occupied) that are leaves.
    leaves: u8,
}

/// A leaf: its run of triangles in the leaf data, packets of four for the watertight test, single references for
/// the seed's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Leaf {
    /// The first packet (or reference) of the leaf.
    pub(super) first: u32,
    /// How many follow.
    pub(super) count: u32,
}

impl Leaf {
    pub(super) fn references(self) -> std::ops::Range<usize> {
        self.first as usize..self.first as usize + self.count as usize
    }
}

/// The plane that step `q` of a parent's `[lo, hi]` stands for: `lo + q * step`, and `hi` itself for step 255.
/// The step is computed from the halves (`hi / 2 - lo / 2` cannot overflow), so it is finite and step 0 is `lo`
/// exactly; between the ends the decoded planes rise with `q` (each operation is monotonic).
#[inline(always)]
pub(super) fn dequantize(lo: f32, hi: f32, q: u8) -> f32 {
    let value = lo + f32::from(q) * step(lo, hi);
    if q == 255 {
        hi
    } else {
        value
    }
}

/// The size of one step of `[lo, hi]`: 1/255 of it.
#[inline(always)]
pub(super) fn step(lo: f32, hi: f32) -> f32 {
    (hi * 0.5 - lo * 0.5) * (2.0 / 255.0)
}

/// The largest step whose plane is at or below `bound`, for a lower plane; `bound` lies in `[lo, hi]`.
pub(super) fn quantize_down(lo: f32, hi: f32, bound: f32) -> u8 {
    let mut q = estimate(lo, hi, bound).min(254);
    while q > 0 && dequantize(lo, hi, q) > bound {
        q -= 1;
    }
    while q < 254 && dequantize(lo, hi, q + 1) <= bound {
        q += 1;
    }
    q
}

/// The smallest step whose plane is at or above `bound`, for an upper plane; `bound` lies in `[lo, hi]`.
pub(super) fn quantize_up(lo: f32, hi: f32, bound: f32) -> u8 {
    let mut q = estimate(lo, hi, bound).max(1);
    while q < 255 && dequantize(lo, hi, q) < bound {
        q += 1;
    }
    while q > 1 && dequantize(lo, hi, q - 1) >= bound {
        q -= 1;
    }
    q
}

/// Where `bound` falls in `[lo, hi]`, in steps: a start for the exact searches above.
fn estimate(lo: f32, hi: f32, bound: f32) -> u8 {
    let fraction = f64::from(bound - lo) / f64::from(hi - lo);
    if fraction.is_finite() {
        (fraction * 255.0).clamp(0.0, 255.0) as u8
    } else {
        0
    }
}

impl InnerNode {
    pub(super) fn new(planes: [[u8; 8]; 6], first_inner: u32, first_leaf: u32, occupied: u8, leaves: u8) -> Self {
        InnerNode { planes, first_inner, first_leaf, occupied, leaves: leaves & occupied }
    }

    /// The quantised planes, for the traversal's 8-wide test.
    #[inline(always)]
    pub(super) fn planes(&self) -> &[[u8; 8]; 6] {
        &self.planes
    }

    #[inline(always)]
    pub(super) fn occupied(&self) -> u8 {
        self.occupied
    }

    /// Child `index`'s reference (for an occupied child).
    #[inline(always)]
    pub(super) fn child(&self, index: u32) -> NodeRef {
        let below = (1u32 << index) - 1;
        let leaves = u32::from(self.leaves);
        if leaves & (1 << index) != 0 {
            LEAF | (self.first_leaf + (leaves & below).count_ones())
        } else {
            let inner = u32::from(self.occupied) & !leaves;
            self.first_inner + (inner & below).count_ones()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantised_planes_contain_the_bound_and_are_the_tightest_that_do() {
        let frames = [(0.0f32, 1.0f32), (-3.5, 7.25), (1.0e5, 1.0e5 + 0.0625), (-1e-30, 2e-30), (12345.678, 12345.69)];
        for (lo, hi) in frames {
            for i in 0..=1000 {
                let bound = lo + (hi - lo) * (i as f32 / 1000.0);
                let bound = bound.clamp(lo, hi);
                let down = quantize_down(lo, hi, bound);
                assert!(dequantize(lo, hi, down) <= bound, "{lo} {hi} {bound}");
                assert!(down == 254 || dequantize(lo, hi, down + 1) > bound);
                let up = quantize_up(lo, hi, bound);
                assert!(dequantize(lo, hi, up) >= bound, "{lo} {hi} {bound}");
                assert!(up == 1 || dequantize(lo, hi, up - 1) < bound);
            }
        }
    }

    #[test]
    fn steps_zero_and_full_are_the_parent_planes() {
        assert_eq!(dequantize(0.1, 0.7, 0), 0.1);
        assert_eq!(dequantize(0.1, 0.7, 255), 0.7);
        assert_eq!(std::mem::size_of::<InnerNode>(), 64);
    }

    #[test]
    fn children_are_found_by_rank_among_their_kind() {
        let node = InnerNode::new([[0; 8]; 6], 10, 20, 0b1011_0110, 0b0010_0100);
        assert_eq!(node.child(1), 10);
        assert_eq!(node.child(2), LEAF | 20);
        assert_eq!(node.child(4), 11);
        assert_eq!(node.child(5), LEAF | 21);
        assert_eq!(node.child(7), 12);
    }
}
