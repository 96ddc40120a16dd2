//! The robust traversal: down the tree through the children whose tight boxes the ray meets, nearest octant
//! first, with no epsilon step.
//!
//! Each inner node's 8 child boxes are decoded and tested against the ray at once ([`children_hit`], a slab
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

use super::simd::SimdPath;
use super::wide::{step, InnerNode, Leaf, NodeRef, LEAF};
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
const WIDEN: f32 = 1.0 / 1_048_576.0;

/// The ray's interval inside a box as [`clip_to_box`] computes it, widened by its crossings' error bound (and
/// `t_max` by its own), so it contains the exact interval; `None` when even that is empty. The entry and exit
/// are each one of the crossings, so widening them by [`WIDEN`] covers their error.
fn clip_widened(ray: &Ray, inv_dir: Vec3A, min: Vec3A, max: Vec3A, t_max: f32) -> Option<(f32, f32)> {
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
const HIT_RELATIVE: f32 = 1.0 / 524_288.0;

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
        if !ray.is_traceable() {
            return false;
        }
        let hit = match self.test {
            TriangleTest::Watertight => self.traverse(ray, t_max, scratch, &WatertightRay::new(ray), true),
            TriangleTest::Glassner => self.traverse(ray, t_max, scratch, &GlassnerRay::new(ray), true),
        };
        hit.is_some()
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
            let hits = if parallel {
                children_hit::<true>(node, pending.lo, pending.hi, &slab, beyond, &mut boxes)
            } else if AVX2 {
                children_hit_avx2(node, pending.lo, pending.hi, &slab, beyond, &mut boxes)
            } else {
                children_hit::<false>(node, pending.lo, pending.hi, &slab, beyond, &mut boxes)
            };
            // The later children are pushed farthest first, the nearest is visited next.
            let order = permute_by_octant(hits, octant);
            if order == 0 {
                continue;
            }
            let pending_child = |rank: u32| {
                let child = rank ^ octant;
                let c = child as usize;
                Pending {
                    lo: Vec3A::new(boxes.lo[0][c], boxes.lo[1][c], boxes.lo[2][c]),
                    hi: Vec3A::new(boxes.hi[0][c], boxes.hi[1][c], boxes.hi[2][c]),
                    node: node.child(child),
                    t_enter: boxes.t_enter[c],
                }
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

/// The ray as the 8-wide box test reads it.
struct SlabRay {
    origin: [f32; 3],
    /// `1 / d` per axis (infinite for an axis the ray does not move along).
    inv_dir: [f32; 3],
    /// Per axis, whether the ray runs towards lower coordinates: the upper plane is then the near one.
    negative: [bool; 3],
    /// The ray's far end.
    t_max: f32,
}

/// The 8-wide box test's results for one node's children, kept between nodes so nothing is allocated.
#[derive(Default)]
struct ChildBoxes {
    /// Per axis, each child's decoded lower plane: the frame its own children are decoded against.
    lo: [[f32; 8]; 3],
    /// Per axis, each child's decoded upper plane.
    hi: [[f32; 8]; 3],
    /// Each child's widened entry distance.
    t_enter: [f32; 8],
}

/// Which of `node`'s children the ray meets within `[0, t_max]` and no later than `beyond` (a bit per child),
/// with their decoded boxes and widened entries in `out`. Written lane by lane over arrays of 8 with
/// compare-and-select only, so the compiler makes it 8-wide where the path allows, with the same IEEE operations
/// in every lane as the scalar code: every path computes the same bits.
///
/// `PARALLEL` is for rays with an infinite `1 / d` (a direction component zero or subnormal): there a plane
/// through the origin gives `0 * inf`, NaN, which excludes nothing. Other rays never make a NaN, and take the
/// near and far plane of each axis from the direction's sign alone.
#[inline(always)]
fn children_hit<const PARALLEL: bool>(
    node: &InnerNode,
    frame_lo: Vec3A,
    frame_hi: Vec3A,
    ray: &SlabRay,
    beyond: f32,
    out: &mut ChildBoxes,
) -> u32 {
    let planes = node.planes();
    let mut enter = [f32::NEG_INFINITY; 8];
    let mut exit = [ray.t_max; 8];
    for axis in 0..3 {
        let (lo, hi) = (frame_lo[axis], frame_hi[axis]);
        let step = step(lo, hi);
        let (o, inv) = (ray.origin[axis], ray.inv_dir[axis]);
        let (lows, highs) = (&planes[2 * axis], &planes[2 * axis + 1]);
        for c in 0..8 {
            // `dequantize`, spelled out so the step is computed once per axis.
            let low = lo + f32::from(lows[c]) * step;
            let high = if highs[c] == 255 { hi } else { lo + f32::from(highs[c]) * step };
            out.lo[axis][c] = low;
            out.hi[axis][c] = high;
            let t0 = (low - o) * inv;
            let t1 = (high - o) * inv;
            let (near, far) = if PARALLEL {
                let (near0, far0) = if t0.is_nan() { (f32::NEG_INFINITY, f32::INFINITY) } else { (t0, t0) };
                let (near1, far1) = if t1.is_nan() { (f32::NEG_INFINITY, f32::INFINITY) } else { (t1, t1) };
                (if near0 < near1 { near0 } else { near1 }, if far0 > far1 { far0 } else { far1 })
            } else if ray.negative[axis] {
                (t1, t0)
            } else {
                (t0, t1)
            };
            enter[c] = if near > enter[c] { near } else { enter[c] };
            exit[c] = if far < exit[c] { far } else { exit[c] };
        }
    }
    let mut hits = 0u32;
    for c in 0..8 {
        // Widened like `clip_widened`: each end is one crossing, off by at most 1.5 ulps of itself.
        let first = enter[c] * (1.0 - WIDEN) - f32::MIN_POSITIVE;
        let first = if first > 0.0 { first } else { 0.0 };
        let last = exit[c] * (1.0 + WIDEN) + f32::MIN_POSITIVE;
        let last = if last < beyond { last } else { beyond };
        out.t_enter[c] = first;
        hits |= u32::from(first <= last) << c;
    }
    hits & u32::from(node.occupied())
}

/// [`children_hit`] for rays without an infinite `1 / d`, in AVX2 instructions: the same operations in the same
/// order on each lane (`max_ps(a, b)` is `if a > b { a } else { b }`, `min_ps` likewise, so even the zeros'
/// signs agree), hence the same bits as the portable code. Only called where AVX2 is enabled; off x86-64 (which
/// has no AVX2 path) it is the portable code.
#[inline(always)]
fn children_hit_avx2(
    node: &InnerNode,
    frame_lo: Vec3A,
    frame_hi: Vec3A,
    ray: &SlabRay,
    beyond: f32,
    out: &mut ChildBoxes,
) -> u32 {
    #[cfg(not(target_arch = "x86_64"))]
    return children_hit::<false>(node, frame_lo, frame_hi, ray, beyond, out);
    #[cfg(target_arch = "x86_64")]
    // Safety: only reached from `traverse_avx2`, which runs where the CPU has AVX2; every load and store is of
    // an array of exactly the width it moves (8 bytes of planes, 8 floats).
    unsafe {
        use std::arch::x86_64::*;
        let planes = node.planes();
        let mut enter = _mm256_set1_ps(f32::NEG_INFINITY);
        let mut exit = _mm256_set1_ps(ray.t_max);
        let full = _mm256_set1_epi32(255);
        for axis in 0..3 {
            let (lo, hi) = (frame_lo[axis], frame_hi[axis]);
            let step = _mm256_set1_ps(step(lo, hi));
            let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
            let origin = _mm256_set1_ps(ray.origin[axis]);
            let inv = _mm256_set1_ps(ray.inv_dir[axis]);
            let lows = _mm256_cvtepu8_epi32(_mm_loadl_epi64(planes[2 * axis].as_ptr().cast()));
            let highs = _mm256_cvtepu8_epi32(_mm_loadl_epi64(planes[2 * axis + 1].as_ptr().cast()));
            let low = _mm256_add_ps(lo, _mm256_mul_ps(_mm256_cvtepi32_ps(lows), step));
            let high = _mm256_add_ps(lo, _mm256_mul_ps(_mm256_cvtepi32_ps(highs), step));
            let high = _mm256_blendv_ps(high, hi, _mm256_castsi256_ps(_mm256_cmpeq_epi32(highs, full)));
            _mm256_storeu_ps(out.lo[axis].as_mut_ptr(), low);
            _mm256_storeu_ps(out.hi[axis].as_mut_ptr(), high);
            let t0 = _mm256_mul_ps(_mm256_sub_ps(low, origin), inv);
            let t1 = _mm256_mul_ps(_mm256_sub_ps(high, origin), inv);
            let (near, far) = if ray.negative[axis] { (t1, t0) } else { (t0, t1) };
            enter = _mm256_max_ps(near, enter);
            exit = _mm256_min_ps(far, exit);
        }
        let first = _mm256_sub_ps(_mm256_mul_ps(enter, _mm256_set1_ps(1.0 - WIDEN)), _mm256_set1_ps(f32::MIN_POSITIVE));
        let first = _mm256_max_ps(first, _mm256_setzero_ps());
        let last = _mm256_add_ps(_mm256_mul_ps(exit, _mm256_set1_ps(1.0 + WIDEN)), _mm256_set1_ps(f32::MIN_POSITIVE));
        let last = _mm256_min_ps(last, _mm256_set1_ps(beyond));
        _mm256_storeu_ps(out.t_enter.as_mut_ptr(), first);
        let hits = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(first, last)) as u32;
        hits & u32::from(node.occupied())
    }
}

/// `mask` with bit `k` moved to bit `k ^ octant`: the children in the order this ray meets them.
#[inline(always)]
fn permute_by_octant(mut mask: u32, octant: u32) -> u32 {
    if octant & 1 != 0 {
        mask = ((mask & 0x55) << 1) | ((mask >> 1) & 0x55);
    }
    if octant & 2 != 0 {
        mask = ((mask & 0x33) << 2) | ((mask >> 2) & 0x33);
    }
    if octant & 4 != 0 {
        mask = ((mask & 0x0f) << 4) | (mask >> 4);
    }
    mask
}
