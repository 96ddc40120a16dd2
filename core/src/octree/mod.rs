//! The seed's octree: voxels split into 8 while they hold too many triangles, up to a maximum depth, and a
//! triangle sits in every voxel it overlaps.
//!
//! - [`build`]: the subdivision, with the exact triangle-box test of [`crate::geometry::overlap`].
//! - [`wide`] and `pack`: how the tree is stored for the traversals, one 64-byte node per inner voxel with its 8
//!   children's tight boxes quantised outwards to 8 bits a plane, and the packing of the subdivision into it.
//! - [`robust`]: the default query, down through the children whose tight boxes the ray meets (8 boxes tested
//!   at once), nearest octant first; it is exact: it returns the same triangle at the same `t` as testing every
//!   triangle.
//! - `child_boxes`: that 8-wide test, decoding a node's child boxes apart from testing a ray against them.
//! - [`packet`]: up to 8 coherent rays down the tree together, a node's boxes decoded once for all of them, each
//!   ray getting exactly the hit the robust traversal gives it alone.
//! - [`simd`]: which instruction set that 8-wide test runs on (AVX2 where the CPU has it, the baseline
//!   otherwise, or what `TILEFARM_SIMD` forces); every path gives the same bits.
//! - [`seed`]: the seed's stepping traversal (descend from the root to the voxel holding a point, test it,
//!   step a tiny bit past its exit wall, descend again), kept so its errors can be measured.
//! - [`brute`]: every triangle against the ray, the reference both are checked against.
//!
//! # Why the robust traversal is exact
//! Floating point can report a hit a little outside its triangle, or put a ray on the wrong side of a box's
//! plane near where it crosses it. The first is bounded by the triangle test's own error
//! ([`crate::geometry::TriangleTest::margin`], for the watertight test a multiple of the triangle's size), so
//! the build stores each triangle in every voxel it overlaps once the voxel is grown by that margin, and each
//! child's tight box covers its triangles grown by their margins ([`wide`]). The second is bounded relative to
//! the ray's own parameter `t` (a crossing `(plane - o) / d` is off by a few ulps of itself), so the traversal
//! widens each box's interval along the ray by that bound ([`robust`]). A computed hit then always lies in a box
//! the ray visits and that holds the triangle, wherever the scene sits. The traversal keeps the nearest hit so
//! far (ties go to the lower triangle index, as in brute force) and skips every box whose widened entry lies
//! beyond that hit by more than the hit's own rounding. A triangle stored in several leaves may be tested once
//! in each: the test gives the same `t` for the same triangle each time, so the nearest hit does not change,
//! and testing a leaf's triangles four at a time ([`crate::geometry::triangle_packet`]) costs less than a
//! per-ray mailbox's look-up for each.

pub mod brute;
pub mod build;
mod child_boxes;
mod pack;
pub mod packet;
pub mod robust;
pub mod seed;
pub mod simd;
pub mod wide;

use glam::Vec3A;
use serde::{Deserialize, Serialize};

use crate::geometry::glassner::ProjectedTriangle;
use crate::geometry::triangle_packet::TrianglePacket;
use crate::geometry::{Aabb, Hit, Ray, TriangleTest};

pub use brute::BruteForce;
pub use build::{BuildStats, OctreeParams};
pub use packet::PACKET_RAYS;
pub use simd::{SimdError, SimdPath};
pub use wide::{InnerNode, Leaf};

use wide::NodeRef;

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

/// The octree over a scene's triangles, with the triangle data copied into leaf order so a leaf's triangles
/// are read from consecutive memory.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Octree {
    /// The root voxel: the triangles' bounds grown by their margins, no side under a quarter of the longest. The
    /// seed's traversal places its walls from it.
    bounds: Aabb,
    /// The root: inner node 0, or for a tree of one voxel, leaf 0.
    root: NodeRef,
    /// The root's tight box (what its triangles, grown by their margins, cover), the frame its children's boxes
    /// are quantised against.
    root_box: Aabb,
    /// The inner voxels, one cache line each ([`wide`]).
    inner: Vec<InnerNode>,
    /// The leaves' runs of triangle references.
    leaves: Vec<Leaf>,
    /// The leaves' triangles four at a time (each leaf's run padded to whole packets), when the octree answers
    /// with the watertight test; a leaf's range then counts packets.
    packets: Vec<TrianglePacket>,
    /// Per reference, the precomputed plane and edges, when it answers with the seed's projection test; a
    /// leaf's range then counts references.
    projected: Vec<LeafTriangle<ProjectedTriangle>>,
    /// The test this octree's leaves are prepared for.
    test: TriangleTest,
    /// How many triangles the scene has (including degenerate ones).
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
    /// The triangle's index in the scene.
    reference: u32,
}

/// Per-thread state of the queries: reused from ray to ray, so tracing allocates nothing once it is warm.
#[derive(Debug, Clone)]
pub struct RayScratch {
    /// The robust traversal's stack of voxels still to visit, kept between rays for its capacity.
    stack: Vec<robust::Pending>,
    /// The same for packets of rays ([`packet`]).
    packet_stack: Vec<packet::PacketPending>,
    /// The instruction-set path the traversal runs on: the process's unless a test or benchmark sets another.
    simd: SimdPath,
    /// Counters of the work the queries did.
    pub stats: TraversalStats,
}

/// Work done by queries, summed over rays: what the tests assert bounds on, and what benchmarks report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TraversalStats {
    /// Voxels entered (inner nodes and leaves).
    pub voxels_visited: u64,
    /// Ray-triangle tests run (a packet counts its triangles, not its padding).
    pub triangle_tests: u64,
}

impl Default for RayScratch {
    fn default() -> Self {
        RayScratch::new()
    }
}

impl RayScratch {
    /// A scratch for queries on any octree (its stack fits every tree the build makes).
    pub fn new() -> RayScratch {
        RayScratch {
            stack: Vec::with_capacity(robust::STACK_SIZE),
            packet_stack: Vec::with_capacity(robust::STACK_SIZE),
            simd: SimdPath::current(),
            stats: TraversalStats::default(),
        }
    }

    /// A scratch whose queries run on `path` (which must be available: [`SimdPath::is_available`]), whatever
    /// the process's path.
    pub fn with_simd(path: SimdPath) -> Result<RayScratch, SimdError> {
        if !path.is_available() {
            let names: Vec<&str> = SimdPath::available().into_iter().map(SimdPath::name).collect();
            return Err(SimdError::Unavailable(path.name(), names.join(", ")));
        }
        Ok(RayScratch { simd: path, ..RayScratch::new() })
    }

    /// The path this scratch's queries run on.
    pub fn simd(&self) -> SimdPath {
        self.simd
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
