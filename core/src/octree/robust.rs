//! The robust traversal: front to back through the voxels the ray crosses, with no epsilon step.
//!
//! Each voxel is entered with the ray's parameter interval `[t_enter, t_exit]` inside it. An inner voxel's
//! three mid planes are crossed at `t_m = (mid - o) / d`; the child holding the ray at `t_enter` is found
//! from which side of each plane it is on (for a zero direction component, the side the origin is on, and
//! that plane is never crossed), and each crossing inside the interval flips one bit of the child index.
//! That visits at most 4 of the 8 children, in order, without ever forming a point. The nearest hit so far is
//! kept until the next voxel starts beyond it.
//!
//! # Rounding
//! A computed crossing is off by at most a few ulps of itself (one rounding each for `mid - o`, `1 / d` and the
//! product), whatever the coordinates. So before a plane is compared with a voxel's interval (whose ends are
//! earlier crossings), the interval is widened by a bound on both errors relative to `t` ([`WIDEN`]): a plane crossed within rounding of the voxel's entry or exit counts as crossed, and each child
//! the exact ray may pass through is visited. The root's box is clipped the same way ([`clip_widened`]). When two
//! crossings are closer than their errors, the order of the children between them is not known; such a voxel
//! (rare: the ray passes within a few ulps of `t` of an edge or corner of the split) has all its occupied
//! children visited over its whole interval, each then sorting out its own planes. Neighbouring intervals
//! overlap by the widening, so a voxel entered just beyond the nearest hit so far is skipped, and the traversal
//! ends only at one entered well beyond it.

use glam::{Vec3, Vec3A};

use super::build::{REFERENCE_SHARED, REFERENCE_TRIANGLE};
use super::{LeafTriangle, Octree, RayScratch, CHILD_SIDE};
use crate::geometry::glassner::{GlassnerRay, ProjectedTriangle};
use crate::geometry::watertight::WatertightRay;
use crate::geometry::{Hit, Ray, TriangleTest};

/// A voxel waiting on the traversal stack.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pending {
    /// The voxel's center, where its children meet.
    center: Vec3A,
    /// Half the voxel's size on each axis.
    half: Vec3A,
    /// The voxel's node.
    node: u32,
    /// Where the ray enters the voxel.
    t_enter: f32,
    /// Where it leaves.
    t_exit: f32,
}

/// Deep enough for any tree this build makes: each level leaves at most 7 siblings waiting behind the child
/// being visited (3 on the usual path), and the build caps the depth at [`super::build::DEPTH_LIMIT`], so at
/// most 225 wait at once.
pub(super) const STACK_SIZE: usize = 256;

/// The per-ray form of a triangle test, and the leaf data it reads.
pub(super) trait LeafTest {
    /// A triangle as this test stores it in the leaves.
    type Primitive;
    /// The leaves' primitives, in reference order.
    fn primitives(octree: &Octree) -> &[LeafTriangle<Self::Primitive>];
    fn test(&self, primitive: &Self::Primitive, t_max: f32) -> Option<(f32, f32, f32)>;
}

impl LeafTest for WatertightRay {
    type Primitive = [Vec3; 3];
    #[inline(always)]
    fn primitives(octree: &Octree) -> &[LeafTriangle<[Vec3; 3]>] {
        &octree.corners
    }
    #[inline(always)]
    fn test(&self, corners: &[Vec3; 3], t_max: f32) -> Option<(f32, f32, f32)> {
        self.intersect(corners, t_max)
    }
}

impl LeafTest for GlassnerRay {
    type Primitive = ProjectedTriangle;
    #[inline(always)]
    fn primitives(octree: &Octree) -> &[LeafTriangle<ProjectedTriangle>] {
        &octree.projected
    }
    #[inline(always)]
    fn test(&self, triangle: &ProjectedTriangle, t_max: f32) -> Option<(f32, f32, f32)> {
        triangle.intersect(self, t_max)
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

/// Beyond this relative distance past the nearest hit the traversal ends: the stack is in order of entry up to
/// one widening per level (32 at most), which this covers.
const END_RELATIVE: f32 = 1.0 / 4096.0;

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

    #[inline(always)]
    fn traverse<T: LeafTest>(
        &self,
        ray: &Ray,
        t_max: f32,
        scratch: &mut RayScratch,
        leaf_test: &T,
        any_hit: bool,
    ) -> Option<Hit> {
        let inv_dir = Vec3A::from(ray.direction.recip());
        let (t_enter, t_exit) = clip_widened(ray, inv_dir, self.bounds.min.into(), self.bounds.max.into(), t_max)?;
        scratch.mailbox.next_ray();
        let slack = hit_slack(self, ray);
        let origin = Vec3A::from(ray.origin);
        let positive = Vec3A::from(ray.direction).cmpgt(Vec3A::ZERO);
        let zero = Vec3A::from(ray.direction).cmpeq(Vec3A::ZERO);
        let primitives = T::primitives(self);

        let mut best = Hit { t: t_max, triangle: u32::MAX, u: 0.0, v: 0.0 };
        // Tests accept `t < limit`; the limit sits one ulp above the best hit so that a tie at the same `t`
        // with a lower triangle index still reaches the tie-break.
        let mut limit = t_max;
        let mut found = false;
        // Voxels entered beyond this cannot hold a hit before the best one; nor can anything left on the stack
        // once a voxel is entered beyond `done`, unless a voxel's children went on the stack out of order.
        let (mut beyond, mut done) = (f32::INFINITY, f32::INFINITY);
        let mut unordered = false;

        let stack = &mut scratch.stack;
        stack.clear();
        // The nearest child of an inner voxel is visited next without going through the stack.
        let mut next = Some(Pending {
            node: 0,
            t_enter,
            t_exit,
            center: self.bounds.center().into(),
            half: (self.bounds.extent() * 0.5).into(),
        });
        while let Some(voxel) = next.take().or_else(|| stack.pop()) {
            // Widened intervals of neighbouring voxels overlap, so the stack is in entry order only up to the
            // widening: a voxel just beyond the hit is skipped, one well beyond it ends the traversal (if no
            // voxel's children were pushed unordered).
            if voxel.t_enter > beyond {
                if voxel.t_enter > done && !unordered {
                    break;
                }
                continue;
            }
            scratch.stats.voxels_visited += 1;
            let Some(&node) = self.nodes.get(voxel.node as usize) else { continue };
            if node.is_leaf() {
                let references = node.first as usize..node.first as usize + node.count as usize;
                let Some(leaf) = primitives.get(references) else { continue };
                for &LeafTriangle { ref shape, reference } in leaf {
                    let triangle = reference & REFERENCE_TRIANGLE;
                    if reference & REFERENCE_SHARED != 0 && !scratch.mailbox.first_visit(triangle) {
                        continue;
                    }
                    scratch.stats.triangle_tests += 1;
                    if let Some((t, u, v)) = leaf_test.test(shape, limit) {
                        if !found || best.is_before(t, triangle) {
                            best = Hit { t, triangle, u, v };
                            found = true;
                            if any_hit {
                                return Some(best);
                            }
                            limit = t.next_up();
                            beyond = t + t * HIT_RELATIVE + slack;
                            done = t + t * END_RELATIVE + slack;
                        }
                    }
                }
                continue;
            }

            // Each mid plane's crossing. The voxel's interval (itself made of earlier crossings) is widened by
            // `WIDEN` before they are compared: a plane counts as crossed if it may be, and the widening, a
            // multiplication of the interval alone, runs while the crossings are being computed.
            let plane_t = (voxel.center - origin) * inv_dir;
            let lowest = Vec3A::splat(voxel.t_enter * (1.0 - WIDEN) - f32::MIN_POSITIVE);
            let highest = Vec3A::splat(voxel.t_exit * (1.0 + WIDEN) + f32::MIN_POSITIVE);
            let crossed = !zero & plane_t.cmple(highest) & plane_t.cmpge(lowest);
            let past = plane_t.cmplt(lowest);
            let above_when_still = origin.cmpge(voxel.center);
            let first = ((zero & above_when_still) | (!zero & !(past ^ positive))).bitmask();
            // Crossings outside the voxel move to infinity and sort last; `count` says how many are real.
            let crossing_t = Vec3A::select(crossed, plane_t, Vec3A::INFINITY);
            let count = crossed.bitmask().count_ones() as usize;
            let mut crossings = [(crossing_t.x, 1u32), (crossing_t.y, 2), (crossing_t.z, 4)];
            sort3(&mut crossings);
            // Two crossings closer than their errors: the order of the children between them is not known.
            let close = |a: f32, b: f32| b - a <= (a.abs() + b.abs()) * WIDEN;
            let overlapping = (count >= 2 && close(crossings[0].0, crossings[1].0))
                | (count >= 3 && close(crossings[1].0, crossings[2].0));
            if overlapping || (!zero & plane_t.is_nan_mask()).any() {
                // Rare: every occupied child, each over the whole interval. Each then sorts out its own
                // planes, and those the ray misses cost a few compares; but the stack is no longer in order
                // of entry, so from here on the traversal does not end early.
                unordered = true;
                let half = voxel.half * 0.5;
                for child in (0..8).rev().filter(|&child| node.child_occupied(child)) {
                    stack.push(Pending {
                        node: node.first + child,
                        center: voxel.center + CHILD_SIDE[child as usize] * half,
                        half,
                        ..voxel
                    });
                }
                continue;
            }

            // The children in the order the ray meets them: the first, then one more per crossing, each from the
            // widened crossing before it to the widened crossing after it. The later ones wait on the stack
            // (pushed last to first), the first is visited next.
            let mut children = [first; 4];
            for k in 0..count {
                children[k + 1] = children[k] ^ crossings[k].1;
            }
            let half = voxel.half * 0.5;
            let child_center = |child: u32| voxel.center + CHILD_SIDE[(child & 7) as usize] * half;
            for k in (1..=count).rev() {
                let child = children[k];
                if node.child_occupied(child) {
                    let t_exit = if k == count { voxel.t_exit } else { crossings[k].0 };
                    stack.push(Pending {
                        node: node.first + child,
                        t_enter: crossings[k - 1].0,
                        t_exit,
                        center: child_center(child),
                        half,
                    });
                }
            }
            if node.child_occupied(first) {
                let t_exit = if count == 0 { voxel.t_exit } else { crossings[0].0 };
                next = Some(Pending {
                    node: node.first + first,
                    t_enter: voxel.t_enter,
                    t_exit,
                    center: child_center(first),
                    half,
                });
            }
        }
        found.then_some(best)
    }
}

/// Sorts three crossings by `t` (missing ones are at infinity and stay last) with a sorting network of
/// conditional moves: the order is different for every ray and voxel, so branches would mispredict.
#[inline(always)]
fn sort3(c: &mut [(f32, u32); 3]) {
    #[inline(always)]
    fn order(c: &mut [(f32, u32); 3], i: usize, j: usize) {
        let (a, b) = (c[i], c[j]);
        let swap = b.0 < a.0;
        c[i] = if swap { b } else { a };
        c[j] = if swap { a } else { b };
    }
    order(c, 0, 1);
    order(c, 1, 2);
    order(c, 0, 1);
}
