//! The robust traversal: down the tree through the children whose tight boxes the ray meets, nearest octant
//! first, with no epsilon step.
//!
//! Each inner node's 8 child boxes are decoded and tested against the ray at once ([`super::child_boxes`], a slab
//! test over arrays of 8), giving the children the ray meets and where it enters each. They go on the stack in
//! the order of the octants along the ray's direction (`child ^ octant`), farthest first, so the nearest is
//! popped next; a popped box entered beyond the nearest hit so far is skipped. Boxes of different octants may
//! overlap along the ray by their margins, so the stack is only roughly in order and the traversal checks every
//! entry rather than stopping at the first one beyond the hit.
//!
//! # Rounding
//! A box's planes are exact f32 numbers ([`super::wide`]); a computed crossing `(plane - o) / d` is off by at
//! most a few ulps of itself (one rounding each for `plane - o`, `1 / d` and the product), whatever the
//! coordinates. So each box's interval along the ray is widened by a bound on that error relative to `t`
//! ([`WIDEN`]) before it is compared: a box the exact ray meets is always visited. A computed hit lies within
//! its triangle's margin of it, so inside the tight box of a leaf holding it and of every ancestor
//! ([`super::wide`]): the traversal reaches every hit brute force finds, and keeps the nearest (ties to the
//! lower triangle index), wherever the scene sits.

use glam::{Vec3, Vec3A};

use super::child_boxes::{permute_by_octant, ChildBoxes, SlabRay};
use super::simd::SimdPath;
use super::wide::{Leaf, NodeRef, LEAF};
use super::{LeafTriangle, Octree, RayScratch, TraversalStats};
use crate::geometry::glassner::GlassnerRay;
use crate::geometry::watertight::WatertightRay;
use crate::geometry::{Hit, Ray, TriangleTest};

/// A box waiting on the traversal stack.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pending {
    /// The box's lower corner as decoded: the frame its children's planes are decoded against.
    lo: Vec3A,
    /// Its upper corner.
    hi: Vec3A,
    /// The node (or leaf) the box bounds.
    node: NodeRef,
    /// Where the ray enters the box, widened.
    t_enter: f32,
}

/// Deep enough for any tree this build makes: each level leaves at most 7 siblings waiting behind the child
/// being visited, and the build caps the depth at [`super::build::DEPTH_LIMIT`].
pub(super) const STACK_SIZE: usize = 8 * (super::build::DEPTH_LIMIT as usize + 1);

/// The nearest hit a query has found so far, as its leaves' tests update it.
pub(super) struct Nearest {
    /// The best hit so far (meaningful once `found`).
    pub(super) best: Hit,
    /// Whether any hit was found.
    pub(super) found: bool,
    /// Tests accept `t < limit`: one ulp above the best hit, so that a tie at the same `t` with a lower triangle
    /// index still reaches the tie-break.
    pub(super) limit: f32,
}

impl Nearest {
    pub(super) fn new(t_max: f32) -> Nearest {
        Nearest { best: Hit { t: t_max, triangle: u32::MAX, u: 0.0, v: 0.0 }, found: false, limit: t_max }
    }

    /// Keeps a hit if it comes before the best so far (nearer, or as near with a lower index); whether it did.
    #[inline(always)]
    fn offer(&mut self, triangle: u32, (t, u, v): (f32, f32, f32)) -> bool {
        if self.found && !self.best.is_before(t, triangle) {
            return false;
        }
        self.best = Hit { t, triangle, u, v };
        self.found = true;
        self.limit = t.next_up();
        true
    }
}

/// The per-ray form of a triangle test, and how it tests a leaf's triangles.
pub(super) trait LeafTest {
    /// Tests the triangles of `leaf` against the ray, keeping the nearest hit in `nearest`; true when `any_hit`
    /// and a hit was found (the query can stop). `AVX2` says the caller runs with AVX2 enabled.
    fn test_leaf<const AVX2: bool>(
        &self,
        octree: &Octree,
        leaf: Leaf,
        nearest: &mut Nearest,
        any_hit: bool,
        stats: &mut TraversalStats,
    ) -> bool;
}

impl LeafTest for WatertightRay {
    /// Four triangles at a time: the edge tests of a packet at once, then the plane crossing for the lanes that
    /// pass, in lane (reference) order.
    #[inline(always)]
    fn test_leaf<const AVX2: bool>(
        &self,
        octree: &Octree,
        leaf: Leaf,
        nearest: &mut Nearest,
        any_hit: bool,
        stats: &mut TraversalStats,
    ) -> bool {
        let Some(packets) = octree.packets.get(leaf.references()) else { return false };
        for packet in packets {
            #[cfg(target_arch = "x86_64")]
            // Safety: `AVX2` is only set on the traversal's AVX2 path, which runs where the CPU has it.
            let edges = if AVX2 { unsafe { self.packet_edges_avx(packet) } } else { self.packet_edges(packet) };
            #[cfg(not(target_arch = "x86_64"))]
            let edges = self.packet_edges(packet);
            stats.triangle_tests += u64::from(packet.occupied().count_ones());
            let mut passed = edges.passed;
            while passed != 0 {
                let lane = passed.trailing_zeros() as usize;
                passed &= passed - 1;
                let Some(hit) = self.finish(&packet.corners(lane), edges.functions(lane), nearest.limit) else {
                    continue;
                };
                if nearest.offer(packet.reference(lane), hit) && any_hit {
                    return true;
                }
            }
        }
        false
    }
}

impl LeafTest for GlassnerRay {
    #[inline(always)]
    fn test_leaf<const AVX2: bool>(
        &self,
        octree: &Octree,
        leaf: Leaf,
        nearest: &mut Nearest,
        any_hit: bool,
        stats: &mut TraversalStats,
    ) -> bool {
        let Some(triangles) = octree.projected.get(leaf.references()) else { return false };
        for &LeafTriangle { ref shape, reference } in triangles {
            stats.triangle_tests += 1;
            if let Some(hit) = shape.intersect(self, nearest.limit) {
                if nearest.offer(reference, hit) && any_hit {
                    return true;
                }
            }
        }
        false
    }
}

/// The ray's interval inside a box, `[max(lo, 0), min(hi, t_max)]`, or None when it does not meet it.
pub(super) fn clip_to_box(ray: &Ray, inv_dir: Vec3, min: Vec3, max: Vec3, t_max: f32) -> Option<(f32, f32)> {
    let mut t_enter = 0.0f32;
    let mut t_exit = t_max;
    for axis in 0..3 {
        let (o, d) = (ray.origin[axis], ray.direction[axis]);
        if d == 0.0 {
            if o < min[axis] || o > max[axis] {
                return None;
            }
            continue;
        }
        let near = (min[axis] - o) * inv_dir[axis];
        let far = (max[axis] - o) * inv_dir[axis];
        t_enter = t_enter.max(near.min(far));
        t_exit = t_exit.min(near.max(far));
    }
    (t_enter <= t_exit).then_some((t_enter, t_exit))
}

/// The widening of an interval against a crossing, relative: 2^-20. A crossing's three roundings (`mid - o`,
/// `1 / d` and the product) make at most 1.5 ulps of itself, and an interval's ends are crossings too, so this
/// covers both with room.
pub(super) const WIDEN: f32 = 1.0 / 1_048_576.0;

/// The ray's interval inside a box as [`clip_to_box`] computes it, widened by its crossings' error bound (and
/// `t_max` by its own), so it contains the exact interval; `None` when even that is empty. The entry and exit
/// are each one of the crossings, so widening them by [`WIDEN`] covers their error.
pub(super) fn clip_widened(ray: &Ray, inv_dir: Vec3A, min: Vec3A, max: Vec3A, t_max: f32) -> Option<(f32, f32)> {
    let origin = Vec3A::from(ray.origin);
    let zero = Vec3A::from(ray.direction).cmpeq(Vec3A::ZERO);
    if (zero & (origin.cmplt(min) | origin.cmpgt(max))).any() {
        return None;
    }
    let near = (min - origin) * inv_dir;
    let far = (max - origin) * inv_dir;
    let first = Vec3A::select(zero, Vec3A::NEG_INFINITY, near.min(far));
    let last = Vec3A::select(zero, Vec3A::INFINITY, near.max(far));
    let t_enter = (first.max_element() * (1.0 - WIDEN) - f32::MIN_POSITIVE).max(0.0);
    let t_exit = (last.min_element().min(t_max) * (1.0 + WIDEN) + f32::MIN_POSITIVE).min(f32::MAX);
    (t_enter <= t_exit).then_some((t_enter, t_exit))
}

/// How far beyond the nearest hit so far a voxel's (widened) entry must lie for the voxel to be skipped, in
/// the ray's units of `t`, beyond a relative 2^-20 of the hit: for the watertight test nothing more, since its
/// `t` is the plane crossing computed in f64 and rounded once; for the Glassner test the error of its
/// world-coordinate plane test, which grows with the coordinates of the triangles and the ray's origin.
#[inline(always)]
fn hit_slack(octree: &Octree, ray: &Ray) -> f32 {
    match octree.test {
        TriangleTest::Watertight => 0.0,
        TriangleTest::Glassner => {
            let world = octree.reach * (1.0 / 65536.0) + ray.origin.abs().max_element() * (1.0 / 262144.0);
            world / ray.direction.abs().max_element()
        }
    }
}

/// The relative part of the skip condition: a voxel's entry's own error, the rounding of a hit's `t` to f32 and
/// the f64 crossing's error, for rays not within about 2^-26 radians of the triangle's plane.
pub(super) const HIT_RELATIVE: f32 = 1.0 / 524_288.0;

impl Octree {
    /// The nearest hit with `0 < t < t_max`, exactly as brute force would find it.
    pub fn nearest_robust(&self, ray: &Ray, t_max: f32, scratch: &mut RayScratch) -> Option<Hit> {
        if !ray.is_traceable() {
            return None;
        }
        match self.test {
            TriangleTest::Watertight => self.traverse(ray, t_max, scratch, &WatertightRay::new(ray), false),
            TriangleTest::Glassner => self.traverse(ray, t_max, scratch, &GlassnerRay::new(ray), false),
        }
    }

    /// Whether anything lies on the ray with `0 < t < t_max` (a shadow ray).
    pub fn occluded(&self, ray: &Ray, t_max: f32, scratch: &mut RayScratch) -> bool {
        self.any_hit(ray, t_max, scratch).is_some()
    }

    /// The first hit with `0 < t < t_max` the traversal meets, not necessarily the nearest: what a shadow ray
    /// needs.
    pub(super) fn any_hit(&self, ray: &Ray, t_max: f32, scratch: &mut RayScratch) -> Option<Hit> {
        if !ray.is_traceable() {
            return None;
        }
        match self.test {
            TriangleTest::Watertight => self.traverse(ray, t_max, scratch, &WatertightRay::new(ray), true),
            TriangleTest::Glassner => self.traverse(ray, t_max, scratch, &GlassnerRay::new(ray), true),
        }
    }

    /// The traversal on the scratch's SIMD path: the same operations on every path, compiled for each.
    #[inline(always)]
    fn traverse<T: LeafTest>(
        &self,
        ray: &Ray,
        t_max: f32,
        scratch: &mut RayScratch,
        leaf_test: &T,
        any_hit: bool,
    ) -> Option<Hit> {
        match scratch.simd {
            #[cfg(target_arch = "x86_64")]
            // Safety: a scratch is only given the AVX2 path where the CPU has it (`SimdPath::is_available`).
            SimdPath::Avx2 => unsafe { self.traverse_avx2(ray, t_max, scratch, leaf_test, any_hit) },
            _ => self.traverse_on_path::<false, T>(ray, t_max, scratch, leaf_test, any_hit),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn traverse_avx2<T: LeafTest>(
        &self,
        ray: &Ray,
        t_max: f32,
        scratch: &mut RayScratch,
        leaf_test: &T,
        any_hit: bool,
    ) -> Option<Hit> {
        self.traverse_on_path::<true, T>(ray, t_max, scratch, leaf_test, any_hit)
    }

    /// The traversal itself; `AVX2` says the caller runs with AVX2 enabled, so the box test may use it.
    #[inline(always)]
    fn traverse_on_path<const AVX2: bool, T: LeafTest>(
        &self,
        ray: &Ray,
        t_max: f32,
        scratch: &mut RayScratch,
        leaf_test: &T,
        any_hit: bool,
    ) -> Option<Hit> {
        if self.root_box.is_empty() {
            return None;
        }
        let inv_dir = Vec3A::from(ray.direction.recip());
        let (t_enter, _) = clip_widened(ray, inv_dir, self.root_box.min.into(), self.root_box.max.into(), t_max)?;
        let slack = hit_slack(self, ray);
        let negative = ray.direction.cmplt(Vec3::ZERO);
        let slab =
            SlabRay { origin: ray.origin.to_array(), inv_dir: inv_dir.to_array(), negative: negative.into(), t_max };
        let parallel = !inv_dir.is_finite();
        // Children are visited in increasing `child ^ octant`: for boxes inside the octants of a split, front to
        // back along this ray's direction.
        let octant = negative.bitmask();

        let mut nearest = Nearest::new(t_max);
        // A box entered beyond this cannot hold a hit before the best one.
        let mut beyond = f32::INFINITY;

        let stack = &mut scratch.stack;
        stack.clear();
        // The nearest child of an inner node is visited next without going through the stack.
        let mut next =
            Some(Pending { lo: self.root_box.min.into(), hi: self.root_box.max.into(), node: self.root, t_enter });
        let mut boxes = ChildBoxes::default();
        let mut t_enters = [0.0f32; 8];
        while let Some(pending) = next.take().or_else(|| stack.pop()) {
            // The stack is in order along the ray only roughly (boxes overlap the octants' order), so every
            // popped entry is checked, none ends the traversal.
            if pending.t_enter > beyond {
                continue;
            }
            scratch.stats.voxels_visited += 1;
            if pending.node & LEAF != 0 {
                let Some(&leaf) = self.leaves.get((pending.node & !LEAF) as usize) else { continue };
                if leaf_test.test_leaf::<AVX2>(self, leaf, &mut nearest, any_hit, &mut scratch.stats) {
                    return Some(nearest.best);
                }
                if nearest.found {
                    let t = nearest.best.t;
                    beyond = t + t * HIT_RELATIVE + slack;
                }
                continue;
            }
            let Some(node) = self.inner.get(pending.node as usize) else { continue };
            if AVX2 {
                boxes.decode_avx2(node, pending.lo, pending.hi);
            } else {
                boxes.decode(node, pending.lo, pending.hi);
            }
            let occupied = node.occupied();
            let hits = match (AVX2, parallel) {
                (true, false) => boxes.entered_avx2::<false>(&slab, beyond, occupied, &mut t_enters),
                (true, true) => boxes.entered_avx2::<true>(&slab, beyond, occupied, &mut t_enters),
                (false, false) => boxes.entered::<false>(&slab, beyond, occupied, &mut t_enters),
                (false, true) => boxes.entered::<true>(&slab, beyond, occupied, &mut t_enters),
            };
            // The later children are pushed farthest first, the nearest is visited next.
            let order = permute_by_octant(hits, octant);
            if order == 0 {
                continue;
            }
            let pending_child = |rank: u32| {
                let child = rank ^ octant;
                let (lo, hi) = boxes.child(child as usize);
                Pending { lo, hi, node: node.child(child), t_enter: t_enters[child as usize] }
            };
            let nearest = order.trailing_zeros();
            let mut later = order ^ (1 << nearest);
            while later != 0 {
                let rank = 31 - later.leading_zeros();
                later ^= 1 << rank;
                stack.push(pending_child(rank));
            }
            next = Some(pending_child(nearest));
        }
        nearest.found.then_some(nearest.best)
    }
}
