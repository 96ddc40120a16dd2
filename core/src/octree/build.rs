//! Building the octree: split a voxel into 8 while it holds more than `leaf_threshold` triangles and is less
//! than `max_depth` deep; each triangle goes to every child its exact overlap test says it meets.
//!
//! The build is sequential and visits children in a fixed order, so the same triangles give the same tree,
//! byte for byte, on any machine and thread count.

use std::time::Instant;

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::{LeafTriangle, Node, Octree};
use crate::geometry::glassner::ProjectedTriangle;
use crate::geometry::overlap::triangle_overlaps_box;
use crate::geometry::{is_degenerate, Aabb, TriangleTest};

/// The two knobs of the seed's octree, and the triangle test its leaves are prepared for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct OctreeParams {
    /// A voxel holding more triangles than this is split (unless it is at `max_depth`).
    pub leaf_threshold: u32,
    /// The deepest level a voxel may have; the root is level 0.
    pub max_depth: u32,
    /// Which ray-triangle test queries run.
    pub test: TriangleTest,
}

impl Default for OctreeParams {
    /// Chosen by the leaf-threshold by depth table of BENCHMARKS.md.
    fn default() -> Self {
        OctreeParams { leaf_threshold: 8, max_depth: 10, test: TriangleTest::default() }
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
    /// Bytes held by the nodes and the leaves' triangle data.
    pub memory_bytes: u64,
}

/// The deepest tree any parameters can ask for; it bounds the traversal stack.
pub const DEPTH_LIMIT: u32 = 32;

/// The margin's size relative to the scene's largest coordinate: 2^-17 is 64 ulps of f32, well above the
/// few ulps the triangle tests and plane crossings can be off by.
const MARGIN_RELATIVE: f32 = 1.0 / 131072.0;

/// The seed traversal's step past a voxel wall, relative to the root's largest extent.
const SEED_STEP_RELATIVE: f32 = 1e-5;

/// A cap on the references a build may create, counted over all levels, per triangle: past it, voxels stop
/// splitting. Pathological input
/// (many triangles through one point, a large triangle across a finely split region, a tiny threshold with a
/// large depth) would otherwise grow the tree as 8^depth; the shared models use 20 to 60 per triangle.
const REFERENCES_PER_TRIANGLE_CAP: usize = 256;

struct Builder<'a> {
    triangles: &'a [[Vec3; 3]],
    params: OctreeParams,
    margin: f64,
    nodes: Vec<Node>,
    triangle_of_ref: Vec<u32>,
    depth: u32,
    /// References that may still be created before voxels stop splitting.
    reference_budget: usize,
}

impl Octree {
    /// Builds the octree over `triangles`, indexed as in the scene; triangles without area are left out.
    pub fn build(triangles: &[[Vec3; 3]], params: OctreeParams) -> Octree {
        let started = Instant::now();
        let params = OctreeParams { max_depth: params.max_depth.min(DEPTH_LIMIT), ..params };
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
        // A flat scene (a planar mesh) still needs a box with volume for the slab tests and the split.
        let largest = bounds.extent().max_element().max(f32::MIN_POSITIVE);
        let padding =
            Vec3::select(bounds.extent().cmplt(Vec3::splat(largest * 1e-3)), Vec3::splat(largest * 1e-3), Vec3::ZERO);
        let padded = Aabb { min: bounds.min - padding, max: bounds.max + padding };
        let margin = (padded.magnitude() * MARGIN_RELATIVE).max(f32::MIN_POSITIVE * 1e6);
        let root = padded.expanded(margin);

        let degenerate_triangles = triangles.len() - kept.len();
        let mut builder = Builder {
            triangles,
            params,
            margin: margin as f64,
            nodes: vec![Node { first: 0, count: 0 }],
            triangle_of_ref: Vec::new(),
            depth: 0,
            reference_budget: kept.len().max(1024) * REFERENCES_PER_TRIANGLE_CAP,
        };
        builder.subdivide(0, root.min.as_dvec3(), root.max.as_dvec3(), kept, 0);

        mark_shared_references(&mut builder.triangle_of_ref, triangles.len());
        let triangle_of = |reference: u32| triangles[(reference & REFERENCE_TRIANGLE) as usize];
        let (corners, projected) = match params.test {
            TriangleTest::Watertight => (
                builder
                    .triangle_of_ref
                    .iter()
                    .map(|&reference| LeafTriangle { shape: triangle_of(reference), reference })
                    .collect(),
                Vec::new(),
            ),
            TriangleTest::Glassner => (
                Vec::new(),
                builder
                    .triangle_of_ref
                    .iter()
                    .map(|&reference| LeafTriangle {
                        // Only triangles with area are stored, and those always have a plane.
                        shape: ProjectedTriangle::new(&triangle_of(reference)).unwrap_or(ProjectedTriangle::MISS),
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
            memory_bytes: (builder.nodes.len() * std::mem::size_of::<Node>()
                + corners.len() * std::mem::size_of::<LeafTriangle<[Vec3; 3]>>()
                + projected.len() * std::mem::size_of::<LeafTriangle<ProjectedTriangle>>())
                as u64,
        };
        let mut octree = Octree {
            bounds: root,
            nodes: builder.nodes,
            corners,
            projected,
            test: params.test,
            triangle_count: triangles.len() as u32,
            margin,
            seed_step: root.extent().max_element() * SEED_STEP_RELATIVE,
            stats,
        };
        octree.stats.build_seconds = started.elapsed().as_secs_f64();
        octree
    }
}

/// In a reference: the triangle's index in the scene.
pub(super) const REFERENCE_TRIANGLE: u32 = (1 << 31) - 1;
/// In a reference: set when the triangle sits in more than one leaf, so only those go through the mailbox.
pub(super) const REFERENCE_SHARED: u32 = 1 << 31;

/// Flags the references of triangles that sit in several leaves: a triangle in one leaf cannot be met twice by
/// one ray, so its test needs no mailbox look-up.
fn mark_shared_references(references: &mut [u32], triangle_count: usize) {
    let mut leaves = vec![0u8; triangle_count];
    for &triangle in references.iter() {
        if let Some(count) = leaves.get_mut(triangle as usize) {
            *count = count.saturating_add(1);
        }
    }
    for reference in references.iter_mut() {
        if leaves.get(*reference as usize).is_some_and(|&count| count > 1) {
            *reference |= REFERENCE_SHARED;
        }
    }
}

impl Builder<'_> {
    fn subdivide(&mut self, node: usize, min: DVec3, max: DVec3, triangles: Vec<u32>, depth: u32) {
        self.depth = self.depth.max(depth);
        if triangles.len() <= self.params.leaf_threshold as usize || depth >= self.params.max_depth {
            self.make_leaf(node, &triangles);
            return;
        }
        let center = (min + max) * 0.5;
        let children: Vec<(DVec3, DVec3, Vec<u32>)> = (0..8)
            .map(|child| {
                let upper = DVec3::new((child & 1) as f64, ((child >> 1) & 1) as f64, ((child >> 2) & 1) as f64);
                let child_min = min + (center - min) * upper;
                let child_max = center + (max - center) * upper;
                let grown_min = child_min - DVec3::splat(self.margin);
                let grown_max = child_max + DVec3::splat(self.margin);
                let inside = triangles
                    .iter()
                    .copied()
                    .filter(|&t| triangle_overlaps_box(&self.triangles[t as usize], grown_min, grown_max))
                    .collect();
                (child_min, child_max, inside)
            })
            .collect();
        // A split that leaves every triangle in every child separates nothing, and one past the budget
        // would grow the tree without bound: the voxel stays a leaf.
        let references: usize = children.iter().map(|c| c.2.len()).sum();
        let separates = children.iter().any(|c| c.2.len() < triangles.len());
        if !separates || references > self.reference_budget {
            self.make_leaf(node, &triangles);
            return;
        }
        self.reference_budget -= references;
        let first_child = self.nodes.len();
        self.nodes.extend(std::iter::repeat_n(Node { first: 0, count: 0 }, 8));
        let mut occupied = 0;
        for (child, (child_min, child_max, inside)) in children.into_iter().enumerate() {
            if !inside.is_empty() {
                occupied |= 1 << child;
            }
            self.subdivide(first_child + child, child_min, child_max, inside, depth + 1);
        }
        self.nodes[node] = Node { first: first_child as u32, count: Node::INNER | occupied };
    }

    fn make_leaf(&mut self, node: usize, triangles: &[u32]) {
        self.nodes[node] = Node { first: self.triangle_of_ref.len() as u32, count: triangles.len() as u32 };
        self.triangle_of_ref.extend_from_slice(triangles);
    }
}
