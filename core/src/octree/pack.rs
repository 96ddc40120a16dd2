//! From the subdivision's tree to the layout the traversals read ([`super::wide`]): each voxel's tight box,
//! bottom up, then each inner voxel's children quantised against its own decoded box, top down.

use glam::{DVec3, Vec3};

use super::build::{round_down, round_up, BuildNode};
use super::wide::{dequantize, quantize_down, quantize_up, InnerNode, Leaf, NodeRef, LEAF};
use crate::geometry::{Aabb, Margin};

/// The packed tree.
pub(super) struct Packed {
    /// The root: an inner node (0) or, for a tree of one voxel, its leaf.
    pub root: NodeRef,
    /// The root's tight box, in f32: the frame its children are quantised against.
    pub root_box: Aabb,
    /// The inner nodes, each one's inner children next to each other.
    pub inner: Vec<InnerNode>,
    /// The leaves, each node's leaf children next to each other.
    pub leaves: Vec<Leaf>,
}

/// What the packing reads of the subdivision.
pub(super) struct Subdivision<'a> {
    /// The tree, children after their parent (each inner node's 8 children together, in child order).
    pub nodes: &'a [BuildNode],
    /// Each node's voxel, as the subdivision placed its walls.
    pub voxels: &'a [Aabb],
    /// The leaves' triangle references, scene indices (no flags).
    pub references: &'a [u32],
    pub triangles: &'a [[Vec3; 3]],
    /// Per scene triangle, its error margin.
    pub margins: &'a [Margin],
}

pub(super) fn pack(tree: &Subdivision) -> Packed {
    let boxes = tight_boxes(tree);
    let mut packer = Packer { tree, boxes: &boxes, inner: Vec::new(), leaves: Vec::new() };
    let root_box = boxes.first().copied().unwrap_or(Aabb::EMPTY);
    let root = match tree.nodes.first() {
        Some(node) if !node.is_leaf() => {
            packer.inner.push(InnerNode::new([[0; 8]; 6], 0, 0, 0, 0));
            packer.emit(0, root_box, 0);
            0
        }
        Some(node) => {
            packer.leaves.push(Leaf { first: node.first, count: node.count });
            LEAF
        }
        None => LEAF,
    };
    Packed { root, root_box, inner: packer.inner, leaves: packer.leaves }
}

/// Each node's tight box: for a leaf, the union of its triangles' bounds grown by their margins and clipped to
/// its voxel, rounded outwards to f32; for an inner node, the union of its children's. Children come after
/// their parent, so one pass from the end sees every child before its parent.
fn tight_boxes(tree: &Subdivision) -> Vec<Aabb> {
    let mut boxes = vec![Aabb::EMPTY; tree.nodes.len()];
    for index in (0..tree.nodes.len()).rev() {
        let node = tree.nodes[index];
        let mut bounds = Aabb::EMPTY;
        if node.is_leaf() {
            let voxel = tree.voxels[index];
            let (wall_min, wall_max) = (voxel.min.as_dvec3(), voxel.max.as_dvec3());
            let range = node.first as usize..node.first as usize + node.count as usize;
            for &triangle in tree.references.get(range).unwrap_or_default() {
                let [a, b, c] = tree.triangles[triangle as usize].map(|p| p.as_dvec3());
                let margin = tree.margins[triangle as usize];
                let grow = DVec3::splat(margin.along_plane.max(margin.across_plane));
                let lo = (a.min(b).min(c) - grow).max(wall_min);
                let hi = (a.max(b).max(c) + grow).min(wall_max);
                if lo.cmple(hi).all() {
                    bounds.grow(round_down(lo));
                    bounds.grow(round_up(hi));
                }
            }
        } else {
            for child in 0..8 {
                let child_box = boxes[node.first as usize + child];
                if !child_box.is_empty() {
                    bounds.grow(child_box.min);
                    bounds.grow(child_box.max);
                }
            }
        }
        boxes[index] = bounds;
    }
    boxes
}

struct Packer<'a> {
    tree: &'a Subdivision<'a>,
    boxes: &'a [Aabb],
    inner: Vec<InnerNode>,
    leaves: Vec<Leaf>,
}

impl Packer<'_> {
    /// Writes inner node `node` of the subdivision into `slot`, its children quantised against `frame` (its own
    /// decoded box), then its inner children after it.
    fn emit(&mut self, node: usize, frame: Aabb, slot: usize) {
        let parent = self.tree.nodes[node];
        let mut planes = [[0u8; 8]; 6];
        let (mut occupied, mut leaves) = (0u8, 0u8);
        let first_inner = self.inner.len() as u32;
        let first_leaf = self.leaves.len() as u32;
        let mut inner_children = Vec::with_capacity(8);
        let first = parent.first as usize;
        for (child, &bounds) in self.boxes[first..first + 8].iter().enumerate() {
            let index = first + child;
            if !parent.child_occupied(child as u32) || bounds.is_empty() {
                continue;
            }
            occupied |= 1 << child;
            let mut decoded = bounds;
            for axis in 0..3 {
                let (lo, hi) = (frame.min[axis], frame.max[axis]);
                debug_assert!(lo <= bounds.min[axis] && bounds.max[axis] <= hi);
                let low = quantize_down(lo, hi, bounds.min[axis]);
                let high = quantize_up(lo, hi, bounds.max[axis]);
                planes[2 * axis][child] = low;
                planes[2 * axis + 1][child] = high;
                decoded.min[axis] = dequantize(lo, hi, low);
                decoded.max[axis] = dequantize(lo, hi, high);
            }
            let built = self.tree.nodes[index];
            if built.is_leaf() {
                leaves |= 1 << child;
                self.leaves.push(Leaf { first: built.first, count: built.count });
            } else {
                inner_children.push((index, decoded));
            }
        }
        self.inner.extend(std::iter::repeat_n(InnerNode::new([[0; 8]; 6], 0, 0, 0, 0), inner_children.len()));
        self.inner[slot] = InnerNode::new(planes, first_inner, first_leaf, occupied, leaves);
        for (rank, (index, decoded)) in inner_children.into_iter().enumerate() {
            self.emit(index, decoded, first_inner as usize + rank);
        }
    }
}
