//! Building the octree: split a voxel into 8 while it holds more than `leaf_threshold` triangles and is less
//! than the depth limit deep; each triangle goes to every child its exact overlap test says it meets, after the
//! child is grown by that triangle's own error margin.
//!
//! # Margins of each triangle's own size
//! A triangle test can report a hit a little outside its triangle (rounding); the voxels holding the triangle
//! must hold that point too, so a voxel is grown, for each triangle tested against it, by
//! [`TriangleTest::margin`] of that triangle: for the watertight test a multiple of the triangle's own size
//! along its plane (and next to nothing across it), whatever its distance from the origin. The voxels' planes are computed in f32 exactly as the traversal
//! computes them (a child's center is its parent's plus or minus half its half-size), so the build and the
//! traversal agree on every wall to the bit and no margin is spent on that. What the traversal's own rounding
//! does (which side of a wall a ray is on) is its concern: [`super::robust`] visits every voxel it cannot
//! exclude.
//!
//! # The depth limit
//! Leaves should get down to the size of the triangles in them, or a small detailed object on a huge floor
//! sits whole in one leaf. Without an explicit `max_depth` the limit is the depth at which a voxel is as small
//! as the median triangle (its bounding box's largest side), at least [`DEFAULT_DEPTH`] and at most
//! [`DEPTH_LIMIT`]; splitting still stops at `leaf_threshold` triangles, so only crowded voxels go that deep.
//! Whatever the limit, a voxel is not split once it is only a few ulps of its own coordinates wide (far from the
//! origin, where f32 cannot place its children's planes apart).
//!
//! The build is sequential and visits children in a fixed order, so the same triangles give the same tree,
//! byte for byte, on any machine and thread count.

use std::time::Instant;

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::pack::{pack, Subdivision};
use super::wide::{InnerNode, Leaf};
use super::{LeafTriangle, Octree, CHILD_SIDE};
use crate::geometry::glassner::ProjectedTriangle;
use crate::geometry::overlap::triangle_overlaps_box;
use crate::geometry::triangle_packet::{TrianglePacket, LANES};
use crate::geometry::{is_degenerate, Aabb, Margin, TriangleTest};

/// The two knobs of the seed's octree, and the triangle test its leaves are prepared for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct OctreeParams {
    /// A voxel holding more triangles than this is split (unless it is at the depth limit).
    pub leaf_threshold: u32,
    /// The deepest level a voxel may have (the root is level 0); `None` adapts it to the scene's extent against
    /// its triangles' size (see the module's doc), which is the default.
    pub max_depth: Option<u32>,
    /// Which ray-triangle test queries run.
    pub test: TriangleTest,
}

impl Default for OctreeParams {
    /// Chosen by the leaf-threshold by depth table of BENCHMARKS.md.
    fn default() -> Self {
        OctreeParams { leaf_threshold: 8, max_depth: None, test: TriangleTest::default() }
    }
}

/// How a build went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BuildStats {
    /// Wall time of the build, in seconds. Not serialized, so the same scene prepared twice gives the same scene
    /// blob, byte for byte (and the same content hash); a decoded octree reads 0.
    #[serde(skip)]
    pub build_seconds: f64,
    /// Nodes, inner and leaves.
    pub nodes: u64,
    /// Leaves holding at least one triangle.
    pub nonempty_leaves: u64,
    /// Triangle references in the leaves: a triangle counts once per leaf it sits in.
    pub references: u64,
    /// Triangles left out because they have no area.
    pub degenerate_triangles: u64,
    /// The deepest level reached.
    pub depth: u32,
    /// The deepest level allowed: the parameter, or the adaptive limit.
    pub depth_limit: u32,
    /// Bytes held by the nodes and the leaves' triangle data.
    pub memory_bytes: u64,
}

/// The deepest tree any parameters can ask for; it bounds the traversal stack.
pub const DEPTH_LIMIT: u32 = 32;

/// The least depth limit the adaptive rule gives: the leaf-threshold by depth table of BENCHMARKS.md favours it
/// for single models, whose triangles are large against their extent.
pub const DEFAULT_DEPTH: u32 = 10;

/// The smallest half-size a voxel is split at, relative to its coordinates: 2^-22, at least 2 ulps of f32, so that its
/// children's planes stay distinct numbers.
const FINEST_RELATIVE: f32 = 1.0 / 4_194_304.0;

/// The seed traversal's step past a voxel wall, relative to the root's largest extent.
const SEED_STEP_RELATIVE: f32 = 1e-5;

/// A cap on the references a build may create, counted over all levels, per triangle: past it, voxels stop
/// splitting. Pathological input
/// (many triangles through one point, a large triangle across a finely split region, a tiny threshold with a
/// large depth) would otherwise grow the tree as 8^depth; the shared models use 20 to 60 per triangle.
const REFERENCES_PER_TRIANGLE_CAP: usize = 256;

/// One voxel of the subdivision, 8 bytes; the 8 children of an inner node are stored together, in the order
/// `x_bit | y_bit << 1 | z_bit << 2` (bit set = the upper half on that axis). [`super::pack`] turns the tree
/// into the traversals' layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct BuildNode {
    /// Inner node: index of the first child. Leaf: index of its first triangle reference.
    pub(super) first: u32,
    /// Leaf: how many triangle references it holds (below [`BuildNode::INNER`]). Inner node:
    /// [`BuildNode::INNER`] plus a bit per child that holds any triangle.
    pub(super) count: u32,
}

impl BuildNode {
    const INNER: u32 = 1 << 31;

    pub(super) fn is_leaf(self) -> bool {
        self.count < BuildNode::INNER
    }

    /// Inner nodes: whether child `index` (0..8) holds any triangle.
    pub(super) fn child_occupied(self, index: u32) -> bool {
        self.count & (1 << index) != 0
    }
}

struct Builder<'a> {
    triangles: &'a [[Vec3; 3]],
    /// Per scene triangle, its error margin (0 for the degenerate ones, which are never inserted).
    margins: Vec<Margin>,
    leaf_threshold: u32,
    depth_limit: u32,
    nodes: Vec<BuildNode>,
    /// Each node's voxel, for its tight box.
    voxels: Vec<Aabb>,
    triangle_of_ref: Vec<u32>,
    depth: u32,
    /// References that may still be created before voxels stop splitting.
    reference_budget: usize,
}

/// A voxel as both the build and the traversal see it: its walls and its split planes, all f32.
#[derive(Debug, Clone, Copy)]
struct Voxel {
    /// The lower walls: the root's, or an ancestor's split plane.
    min: Vec3,
    /// The upper walls.
    max: Vec3,
    /// The split planes, computed as the traversal computes them.
    center: Vec3,
    /// Half the voxel's size, exact halvings of the root's.
    half: Vec3,
}

impl Voxel {
    /// Child `index` (`x | y << 1 | z << 2`, bit set = upper half), with the traversal's arithmetic.
    fn child(&self, index: usize) -> Voxel {
        let upper = glam::BVec3::new(index & 1 != 0, index & 2 != 0, index & 4 != 0);
        let half = self.half * 0.5;
        Voxel {
            min: Vec3::select(upper, self.center, self.min),
            max: Vec3::select(upper, self.max, self.center),
            center: self.center + Vec3::from(CHILD_SIDE[index]) * half,
            half,
        }
    }
}

impl Octree {
    /// Builds the octree over `triangles`, indexed as in the scene; triangles without area are left out.
    pub fn build(triangles: &[[Vec3; 3]], params: OctreeParams) -> Octree {
        let started = Instant::now();
        let mut kept = Vec::with_capacity(triangles.len());
        let mut bounds = Aabb::EMPTY;
        for (index, corners) in triangles.iter().enumerate() {
            if is_degenerate(corners) {
                continue;
            }
            kept.push(index as u32);
            corners.iter().for_each(|&p| bounds.grow(p));
        }
        if kept.is_empty() {
            bounds = Aabb { min: Vec3::ZERO, max: Vec3::ZERO };
        }
        let reach = bounds.magnitude();
        let mut margins = vec![Margin { along_plane: 0.0, across_plane: 0.0 }; triangles.len()];
        let (mut lower, mut upper) = (bounds.min.as_dvec3(), bounds.max.as_dvec3());
        for &index in &kept {
            let corners = &triangles[index as usize];
            let margin = params.test.margin(corners, reach);
            margins[index as usize] = margin;
            let grow = DVec3::splat(margin.along_plane.max(margin.across_plane));
            for p in corners {
                lower = lower.min(p.as_dvec3() - grow);
                upper = upper.max(p.as_dvec3() + grow);
            }
        }
        let grown = Aabb { min: round_down(lower), max: round_up(upper) };
        // No side shorter than a quarter of the longest, so voxels stay within 4:1 at every depth: a flat scene
        // (a floor 10^5 wide under a small object) would otherwise split into ever thinner slabs, and a planar
        // mesh's box would have no volume for the slab tests.
        let largest = grown.extent().max_element().max(f32::MIN_POSITIVE);
        let padding = (Vec3::splat(largest * 0.25) - grown.extent()).max(Vec3::ZERO) * 0.5;
        let root = Aabb { min: grown.min - padding, max: grown.max + padding };
        let depth_limit = match params.max_depth {
            Some(depth) => depth.min(DEPTH_LIMIT),
            None => adaptive_depth(triangles, &kept, root.extent().max_element()),
        };

        let degenerate_triangles = triangles.len() - kept.len();
        let mut builder = Builder {
            triangles,
            margins,
            leaf_threshold: params.leaf_threshold,
            depth_limit,
            nodes: vec![BuildNode { first: 0, count: 0 }],
            voxels: vec![root],
            triangle_of_ref: Vec::new(),
            depth: 0,
            reference_budget: kept.len().max(1024) * REFERENCES_PER_TRIANGLE_CAP,
        };
        let voxel = Voxel { min: root.min, max: root.max, center: root.center(), half: root.extent() * 0.5 };
        builder.subdivide(0, voxel, kept, 0);
        let packed = pack(&Subdivision {
            nodes: &builder.nodes,
            voxels: &builder.voxels,
            references: &builder.triangle_of_ref,
            triangles,
            margins: &builder.margins,
        });

        let mut leaves = packed.leaves;
        let (packets, projected) = match params.test {
            TriangleTest::Watertight => (packets_by_leaf(&mut leaves, &builder.triangle_of_ref, triangles), Vec::new()),
            TriangleTest::Glassner => (
                Vec::new(),
                builder
                    .triangle_of_ref
                    .iter()
                    .map(|&reference| LeafTriangle {
                        // Only triangles with area are stored, and those always have a plane.
                        shape: ProjectedTriangle::new(&triangles[reference as usize])
                            .unwrap_or(ProjectedTriangle::MISS),
                        reference,
                    })
                    .collect(),
            ),
        };
        let stats = BuildStats {
            build_seconds: 0.0,
            nodes: builder.nodes.len() as u64,
            nonempty_leaves: builder.nodes.iter().filter(|n| n.is_leaf() && n.count > 0).count() as u64,
            references: builder.triangle_of_ref.len() as u64,
            degenerate_triangles: degenerate_triangles as u64,
            depth: builder.depth,
            depth_limit,
            memory_bytes: (packed.inner.len() * std::mem::size_of::<InnerNode>()
                + leaves.len() * std::mem::size_of::<Leaf>()
                + packets.len() * std::mem::size_of::<TrianglePacket>()
                + projected.len() * std::mem::size_of::<LeafTriangle<ProjectedTriangle>>())
                as u64,
        };
        let mut octree = Octree {
            bounds: root,
            root: packed.root,
            root_box: packed.root_box,
            inner: packed.inner,
            leaves,
            packets,
            projected,
            test: params.test,
            triangle_count: triangles.len() as u32,
            reach,
            seed_step: root.extent().max_element() * SEED_STEP_RELATIVE,
            stats,
        };
        octree.stats.build_seconds = started.elapsed().as_secs_f64();
        octree
    }
}

/// The adaptive depth limit: the depth at which a voxel of the root's side is no larger than the median
/// triangle's largest side, within [`DEFAULT_DEPTH`] ..= [`DEPTH_LIMIT`].
fn adaptive_depth(triangles: &[[Vec3; 3]], kept: &[u32], root_side: f32) -> u32 {
    let mut sizes: Vec<f32> = kept
        .iter()
        .map(|&index| {
            let [a, b, c] = triangles[index as usize];
            (a.max(b).max(c) - a.min(b).min(c)).max_element()
        })
        .collect();
    if sizes.is_empty() {
        return DEFAULT_DEPTH;
    }
    let middle = sizes.len() / 2;
    let (_, median, _) = sizes.select_nth_unstable_by(middle, f32::total_cmp);
    let ratio = f64::from(root_side) / f64::from(median.max(f32::MIN_POSITIVE));
    let depth = if ratio > 1.0 { ratio.log2().ceil() } else { 0.0 };
    (depth as u32).clamp(DEFAULT_DEPTH, DEPTH_LIMIT)
}

/// The largest f32 at or below each component.
pub(super) fn round_down(value: DVec3) -> Vec3 {
    let rounded = value.as_vec3();
    Vec3::select(rounded.as_dvec3().cmpgt(value), rounded.map(f32::next_down), rounded)
}

/// The smallest f32 at or above each component.
pub(super) fn round_up(value: DVec3) -> Vec3 {
    let rounded = value.as_vec3();
    Vec3::select(rounded.as_dvec3().cmplt(value), rounded.map(f32::next_up), rounded)
}

/// Each leaf's triangles as packets of four, the last one padded ([`TrianglePacket::new`]), with the leaves'
/// ranges changed from references to packets.
fn packets_by_leaf(leaves: &mut [Leaf], references: &[u32], triangles: &[[Vec3; 3]]) -> Vec<TrianglePacket> {
    let mut packets = Vec::with_capacity(references.len().div_ceil(LANES));
    let mut lanes = Vec::with_capacity(LANES);
    for leaf in leaves.iter_mut() {
        let first = packets.len() as u32;
        for chunk in references.get(leaf.references()).unwrap_or_default().chunks(LANES) {
            lanes.clear();
            lanes.extend(chunk.iter().map(|&reference| (triangles[reference as usize], reference)));
            packets.push(TrianglePacket::new(&lanes));
        }
        *leaf = Leaf { first, count: packets.len() as u32 - first };
    }
    packets
}

impl Builder<'_> {
    fn subdivide(&mut self, node: usize, voxel: Voxel, triangles: Vec<u32>, depth: u32) {
        self.depth = self.depth.max(depth);
        // A voxel only a few ulps of its own coordinates wide cannot be split: its children's planes would
        // round onto each other.
        let too_fine = voxel.half.min_element() <= voxel.center.abs().max_element() * FINEST_RELATIVE;
        if triangles.len() <= self.leaf_threshold as usize || depth >= self.depth_limit || too_fine {
            self.make_leaf(node, &triangles);
            return;
        }
        let children: Vec<(Voxel, Vec<u32>)> = (0..8)
            .map(|index| {
                let child = voxel.child(index);
                let (min, max) = (child.min.as_dvec3(), child.max.as_dvec3());
                let inside = triangles
                    .iter()
                    .copied()
                    .filter(|&t| triangle_overlaps_box(&self.triangles[t as usize], min, max, self.margins[t as usize]))
                    .collect();
                (child, inside)
            })
            .collect();
        // A split that leaves every triangle in every child separates nothing, and one past the budget
        // would grow the tree without bound: the voxel stays a leaf.
        let references: usize = children.iter().map(|c| c.1.len()).sum();
        let separates = children.iter().any(|c| c.1.len() < triangles.len());
        if !separates || references > self.reference_budget {
            self.make_leaf(node, &triangles);
            return;
        }
        self.reference_budget -= references;
        let first_child = self.nodes.len();
        self.nodes.extend(std::iter::repeat_n(BuildNode { first: 0, count: 0 }, 8));
        self.voxels.extend(children.iter().map(|(child, _)| Aabb { min: child.min, max: child.max }));
        let mut occupied = 0;
        for (child, (child_voxel, inside)) in children.into_iter().enumerate() {
            if !inside.is_empty() {
                occupied |= 1 << child;
            }
            self.subdivide(first_child + child, child_voxel, inside, depth + 1);
        }
        self.nodes[node] = BuildNode { first: first_child as u32, count: BuildNode::INNER | occupied };
    }

    fn make_leaf(&mut self, node: usize, triangles: &[u32]) {
        self.nodes[node] = BuildNode { first: self.triangle_of_ref.len() as u32, count: triangles.len() as u32 };
        self.triangle_of_ref.extend_from_slice(triangles);
    }
}
