//! The seed's octree: voxels split into 8 while they hold too many triangles, up to a maximum depth, and a
//! triangle sits in every voxel it overlaps.
//!
//! - [`build`]: the subdivision, with the exact triangle-box test of [`crate::geometry::overlap`].
//! - [`robust`]: the default query, a front-to-back parametric traversal (in the spirit of Revelles, Ureña and
//!   Lastra 2000) that is exact: it returns the same triangle at the same `t` as testing every triangle.
//! - [`seed`]: the seed's stepping traversal (descend from the root to the voxel holding a point, test it,
//!   step a tiny bit past its exit wall, descend again), kept so its errors can be measured.
//! - [`brute`]: every triangle against the ray, the reference both are checked against.
//!
//! # Why the robust traversal is exact
//! Floating point can report a hit a little outside its triangle, put a ray on the wrong side of a voxel wall
//! near where it crosses it, or order two nearly simultaneous wall crossings the wrong way. The first is bounded
//! by the triangle test's own error ([`crate::geometry::TriangleTest::margin`], for the watertight test a
//! multiple of the triangle's size), so the build stores each triangle in every voxel it overlaps once the voxel
//! is grown by that margin. The others are bounded relative to the ray's own parameter `t` (a crossing
//! `(wall - o) / d` is off by a few ulps of itself), so the traversal widens each voxel's interval along the
//! ray by that bound and visits every child it cannot rule out ([`robust`]). A computed hit then always lies in
//! a voxel the ray visits and that holds the triangle, wherever the scene sits. The traversal keeps the nearest
//! hit so far (ties go to the lower triangle index, as in brute force), tests a triangle stored in several
//! voxels once per ray (a mailbox), and skips every voxel whose widened entry lies beyond that hit by more than
//! the hit's own rounding.

pub mod brute;
pub mod build;
pub mod robust;
pub mod seed;

use glam::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

use crate::geometry::glassner::ProjectedTriangle;
use crate::geometry::{Aabb, Hit, Ray, TriangleTest};

pub use brute::BruteForce;
pub use build::{BuildStats, OctreeParams};

/// Which traversal a query uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Traversal {
    /// The seed's stepping method: locate, test, step past the exit wall, locate again.
    Seed,
    /// Front-to-back parametric traversal, exact against brute force.
    #[default]
    Robust,
}

impl std::str::FromStr for Traversal {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "seed" => Ok(Traversal::Seed),
            "robust" => Ok(Traversal::Robust),
            other => Err(format!("unknown traversal \"{other}\" (expected seed or robust)")),
        }
    }
}

/// One octree node, 8 bytes. The 8 children of an inner node are stored together, in the order
/// `x_bit | y_bit << 1 | z_bit << 2` (bit set = the upper half on that axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Node {
    /// Inner node: index of the first child. Leaf: index of its first triangle reference.
    first: u32,
    /// Leaf: how many triangle references it holds (below [`Node::INNER`]). Inner node: [`Node::INNER`] plus a
    /// bit per child that holds any triangle, so the traversal skips empty children without loading them.
    count: u32,
}

impl Node {
    const INNER: u32 = 1 << 31;

    #[inline(always)]
    fn is_leaf(self) -> bool {
        self.count < Node::INNER
    }

    /// Inner nodes: whether child `index` (0..8) holds any triangle.
    #[inline(always)]
    fn child_occupied(self, index: u32) -> bool {
        self.count & (1 << index) != 0
    }
}

/// The octree over a scene's triangles, with the triangle data copied into leaf order so a leaf's triangles
/// are read from consecutive memory.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Octree {
    /// The root voxel: the triangles' bounds grown by their margins, no side under a quarter of the longest.
    bounds: Aabb,
    /// Every node; the root is node 0.
    nodes: Vec<Node>,
    /// Per triangle reference (leaf order), the corners, when the octree answers with the watertight test.
    corners: Vec<LeafTriangle<[Vec3; 3]>>,
    /// Per reference, the precomputed plane and edges, when it answers with the seed's projection test.
    projected: Vec<LeafTriangle<ProjectedTriangle>>,
    /// The test this octree's leaves are prepared for.
    test: TriangleTest,
    /// How many triangles the scene has (including degenerate ones), the size of a query's mailbox.
    triangle_count: u32,
    /// The largest coordinate of the triangles: the Glassner test's error, and so its margin and slack, grow
    /// with it (the watertight test's do not).
    reach: f32,
    /// The seed traversal's step past a voxel's exit wall, in world units.
    seed_step: f32,
    /// How the build went, for reports.
    stats: BuildStats,
}

/// Which way each child's center lies from its parent's, by child index (`x | y << 1 | z << 2`): the build and
/// the traversal both place a child's split planes with it, so they agree to the bit.
const CHILD_SIDE: [Vec3A; 8] = [
    Vec3A::new(-1.0, -1.0, -1.0),
    Vec3A::new(1.0, -1.0, -1.0),
    Vec3A::new(-1.0, 1.0, -1.0),
    Vec3A::new(1.0, 1.0, -1.0),
    Vec3A::new(-1.0, -1.0, 1.0),
    Vec3A::new(1.0, -1.0, 1.0),
    Vec3A::new(-1.0, 1.0, 1.0),
    Vec3A::new(1.0, 1.0, 1.0),
];

/// A triangle as a leaf stores it: the test's data and the triangle's reference side by side, so a leaf's
/// triangles are read in one pass over consecutive memory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LeafTriangle<T> {
    /// What the triangle test reads.
    shape: T,
    /// The triangle's index in the scene (the low 31 bits), and whether it sits in other leaves too.
    reference: u32,
}

/// Per-thread state of the queries: reused from ray to ray, so tracing allocates nothing once it is warm.
#[derive(Debug, Clone)]
pub struct RayScratch {
    /// Which triangles the current ray has tested.
    mailbox: Mailbox,
    /// The robust traversal's stack of voxels still to visit, kept between rays for its capacity.
    stack: Vec<robust::Pending>,
    /// Counters of the work the queries did.
    pub stats: TraversalStats,
}

/// Per triangle, the number of the last ray that tested it: a triangle stored in several voxels is tested once
/// per ray.
#[derive(Debug, Clone)]
struct Mailbox {
    /// The last ray number that tested each triangle.
    stamps: Vec<u32>,
    /// The current ray's number; 0 is never a ray's, so a fresh mailbox holds no triangle.
    ray_stamp: u32,
}

/// Work done by queries, summed over rays: what the tests assert bounds on, and what benchmarks report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TraversalStats {
    /// Voxels entered (inner nodes and leaves).
    pub voxels_visited: u64,
    /// Ray-triangle tests run.
    pub triangle_tests: u64,
}

impl RayScratch {
    pub fn new(octree: &Octree) -> RayScratch {
        RayScratch {
            mailbox: Mailbox { stamps: vec![0; octree.triangle_count as usize], ray_stamp: 0 },
            stack: Vec::with_capacity(robust::STACK_SIZE),
            stats: TraversalStats::default(),
        }
    }
}

impl Mailbox {
    /// Starts a new ray: every triangle is untested again.
    #[inline(always)]
    fn next_ray(&mut self) {
        self.ray_stamp = self.ray_stamp.wrapping_add(1);
        if self.ray_stamp == 0 {
            self.stamps.fill(0);
            self.ray_stamp = 1;
        }
    }

    /// Marks a triangle tested by this ray; false if it already was.
    #[inline(always)]
    fn first_visit(&mut self, triangle: u32) -> bool {
        match self.stamps.get_mut(triangle as usize) {
            Some(stamp) if *stamp != self.ray_stamp => {
                *stamp = self.ray_stamp;
                true
            }
            _ => false,
        }
    }
}

impl Octree {
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    pub fn stats(&self) -> &BuildStats {
        &self.stats
    }

    pub fn test(&self) -> TriangleTest {
        self.test
    }

    pub fn triangle_count(&self) -> u32 {
        self.triangle_count
    }

    /// The nearest hit with `0 < t < t_max`, by the chosen traversal.
    pub fn nearest(&self, ray: &Ray, t_max: f32, traversal: Traversal, scratch: &mut RayScratch) -> Option<Hit> {
        match traversal {
            Traversal::Robust => self.nearest_robust(ray, t_max, scratch),
            Traversal::Seed => self.nearest_seed(ray, t_max, scratch),
        }
    }
}
