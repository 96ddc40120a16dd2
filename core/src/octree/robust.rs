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
//! product), whatever the coordinates: [`crossing_error`] bounds it relative to `t`. Every interval is widened
//! by that bound (the part before a plane ends at its crossing plus the bound, the part after starts at its
//! crossing minus it), so a voxel's interval always contains the exact one, and the root's box is clipped the
//! same way. When two crossings are so close that their widened intervals overlap, the order of the children
//! between them is not known; such a voxel (rare: the ray passes within a few ulps of `t` of an edge or
//! corner of the split) is expanded by testing all 8 children's widened intervals instead, and every child that
//! may hold part of the ray is visited, in order of its entry.

use glam::{BVec3A, Vec3, Vec3A};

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

/// The bound on a computed crossing's error, relative to the crossing: 2^-22, four unit roundoffs, where its
/// three roundings make at most 1.5 (the absolute floor only matters for results in the subnormal range).
const CROSSING_RELATIVE: f32 = 1.0 / 4_194_304.0;

/// The bound on the error of crossings `t`, each component on its own; never infinite, so that `t - error` and
/// `t + error` of an infinite `t` stay infinite instead of becoming NaN.
#[inline(always)]
fn crossing_error(t: Vec3A) -> Vec3A {
    (t.abs() * CROSSING_RELATIVE).min(Vec3A::splat(f32::MAX)) + Vec3A::splat(f32::MIN_POSITIVE)
}

/// The ray's interval inside a box as [`clip_to_box`] computes it, widened by the crossings' error bound (and
/// `t_max` by its own), so it contains the exact interval; `None` when even that is empty.
fn clip_widened(ray: &Ray, inv_dir: Vec3A, min: Vec3A, max: Vec3A, t_max: f32) -> Option<(f32, f32)> {
    let origin = Vec3A::from(ray.origin);
    let direction = Vec3A::from(ray.direction);
    let zero = direction.cmpeq(Vec3A::ZERO);
    if (zero & (origin.cmplt(min) | origin.cmpgt(max))).any() {
        return None;
    }
    let near = (min - origin) * inv_dir;
    let far = (max - origin) * inv_dir;
    let (first, last) = (near.min(far), near.max(far));
    let first = Vec3A::select(zero, Vec3A::NEG_INFINITY, first - crossing_error(first));
    let last = Vec3A::select(zero, Vec3A::INFINITY, last + crossing_error(last));
    let widened_max = t_max + (t_max * CROSSING_RELATIVE).min(f32::MAX);
    let t_enter = first.max_element().max(0.0);
    let t_exit = last.min_element().min(widened_max);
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

/// The relative part of the skip condition: the rounding of a hit's `t` to f32 and the f64 crossing's own
/// error, for rays not within about 2^-26 radians of the triangle's plane.
const HIT_RELATIVE: f32 = 1.0 / 1_048_576.0;

/// The most children a voxel expanded child by child can push.
const CHILDREN: usize = 8;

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
        // Voxels entered beyond this cannot hold a hit before the best one.
        let mut beyond = f32::INFINITY;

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
            // Not a `break`: widened intervals of neighbouring voxels overlap, so the stack is in entry order
            // only up to the widening.
            if voxel.t_enter > beyond {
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
                        }
                    }
                }
                continue;
            }

            // Each mid plane's crossing, with its error bound; a plane counts as crossed when its crossing,
            // widened by the bound, meets the voxel's interval.
            let plane_t = (voxel.center - origin) * inv_dir;
            let error = crossing_error(plane_t);
            let (enter, exit) = (Vec3A::splat(voxel.t_enter), Vec3A::splat(voxel.t_exit));
            let crossed = !zero & (plane_t - error).cmple(exit) & (plane_t + error).cmpge(enter);
            let past = (plane_t + error).cmplt(enter);
            let above_when_still = origin.cmpge(voxel.center);
            let first = ((zero & above_when_still) | (!zero & !(past ^ positive))).bitmask();
            // Crossings outside the voxel move to infinity and sort last; `count` says how many are real.
            let crossing_t = Vec3A::select(crossed, plane_t, Vec3A::INFINITY);
            let count = crossed.bitmask().count_ones() as usize;
            let mut crossings = [(crossing_t.x, 1u32), (crossing_t.y, 2), (crossing_t.z, 4)];
            sort3(&mut crossings);
            let sorted = Vec3A::new(crossings[0].0, crossings[1].0, crossings[2].0);
            let sorted_error = crossing_error(sorted);
            let (lower, upper) = (sorted - sorted_error, sorted + sorted_error);
            let overlapping = (count >= 2 && upper.x >= lower.y) | (count >= 3 && upper.y >= lower.z);
            if overlapping || (!zero & plane_t.is_nan_mask()).any() {
                next = self.expand_every_child(&voxel, node, plane_t, error, positive, zero, above_when_still, stack);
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
                    let t_exit = if k == count { voxel.t_exit } else { upper[k].min(voxel.t_exit) };
                    stack.push(Pending {
                        node: node.first + child,
                        t_enter: lower[k - 1].max(voxel.t_enter),
                        t_exit,
                        center: child_center(child),
                        half,
                    });
                }
            }
            if node.child_occupied(first) {
                let t_exit = if count == 0 { voxel.t_exit } else { upper[0].min(voxel.t_exit) };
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

    /// The slow path for a voxel whose crossings are too close to order: each occupied child's widened
    /// interval from the half-spaces it lies in (before a plane: up to its crossing plus the error; after it:
    /// from its crossing minus the error), and every child whose interval is not empty, in order of entry. The
    /// first is returned to be visited next, the others are pushed.
    #[allow(clippy::too_many_arguments)]
    #[cold]
    fn expand_every_child(
        &self,
        voxel: &Pending,
        node: super::Node,
        plane_t: Vec3A,
        error: Vec3A,
        positive: BVec3A,
        zero: BVec3A,
        above_when_still: BVec3A,
        stack: &mut Vec<Pending>,
    ) -> Option<Pending> {
        let mut found = [(0.0f32, 0.0f32, 0u32); CHILDREN];
        let mut count = 0;
        let (positive, zero, above) = (positive.bitmask(), zero.bitmask(), above_when_still.bitmask());
        for child in 0..CHILDREN as u32 {
            if !node.child_occupied(child) {
                continue;
            }
            let (mut enter, mut exit) = (voxel.t_enter, voxel.t_exit);
            let mut possible = true;
            for axis in 0..3 {
                let bit = 1 << axis;
                let upper_half = child & bit != 0;
                if zero & bit != 0 {
                    possible &= upper_half == (above & bit != 0);
                    continue;
                }
                let (t, e) = (plane_t[axis], error[axis]);
                if t.is_nan() {
                    continue;
                }
                // The half before the plane is the lower one for a positive direction.
                if upper_half == (positive & bit == 0) {
                    exit = exit.min(t + e);
                } else {
                    enter = enter.max(t - e);
                }
            }
            if possible && enter <= exit {
                found[count] = (enter, exit, child);
                count += 1;
            }
        }
        let found = &mut found[..count];
        // Insertion sort by entry: at most 8, and this path is rare.
        for i in 1..found.len() {
            let mut j = i;
            while j > 0 && found[j].0 < found[j - 1].0 {
                found.swap(j, j - 1);
                j -= 1;
            }
        }
        let half = voxel.half * 0.5;
        let pending = |&(t_enter, t_exit, child): &(f32, f32, u32)| Pending {
            node: node.first + child,
            t_enter,
            t_exit,
            center: voxel.center + CHILD_SIDE[(child & 7) as usize] * half,
            half,
        };
        for entry in found.iter().skip(1).rev() {
            stack.push(pending(entry));
        }
        found.first().map(pending)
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
