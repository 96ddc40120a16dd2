//! The robust traversal: front to back through the voxels the ray crosses, with no epsilon step.
//!
//! Each voxel is entered with the ray's parameter interval `[t_enter, t_exit]` inside it. An inner voxel's
//! three mid planes are crossed at `t_m = (mid - o) / d`; the child holding the ray at `t_enter` is found
//! from which side of each plane it is on (for a zero direction component, the side the origin is on, and
//! that plane is never crossed), and each crossing inside the interval flips one bit of the child index.
//! That visits at most 4 of the 8 children, in order, without ever forming a point. The nearest hit so far is
//! kept until the next voxel starts beyond it.

use glam::{Vec3, Vec3A};

use super::build::{REFERENCE_SHARED, REFERENCE_TRIANGLE};
use super::{LeafTriangle, Octree, RayScratch};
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

/// Deep enough for any tree this build makes: each level leaves at most 3 siblings waiting behind the child
/// being visited, and the build caps the depth at [`super::build::DEPTH_LIMIT`], so at most 97 wait at once.
pub(super) const STACK_SIZE: usize = 128;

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

/// How far past a voxel's computed entry a hit may lie and still not stop the traversal: the rounding of the
/// entry itself, from the size of the ray's origin and the margin, in the ray's units of `t`.
#[inline(always)]
pub(super) fn entry_slack(octree: &Octree, ray: &Ray) -> f32 {
    let world = 2.0 * octree.margin + ray.origin.abs().max_element() * (1.0 / 262144.0);
    world / ray.direction.abs().max_element()
}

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
        let inv_dir = ray.direction.recip();
        let (t_enter, t_exit) = clip_to_box(ray, inv_dir, self.bounds.min, self.bounds.max, t_max)?;
        scratch.mailbox.next_ray();
        let slack = entry_slack(self, ray);
        let origin = Vec3A::from(ray.origin);
        let inv_dir = Vec3A::from(inv_dir);
        let positive = Vec3A::from(ray.direction).cmpgt(Vec3A::ZERO);
        let zero = Vec3A::from(ray.direction).cmpeq(Vec3A::ZERO);
        let primitives = T::primitives(self);

        let mut best = Hit { t: t_max, triangle: u32::MAX, u: 0.0, v: 0.0 };
        // Tests accept `t < limit`; the limit sits one ulp above the best hit so that a tie at the same `t`
        // with a lower triangle index still reaches the tie-break.
        let mut limit = t_max;
        let mut found = false;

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
            if found && voxel.t_enter - slack > best.t {
                break;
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
                        }
                    }
                }
                continue;
            }

            // Which side of each mid plane the ray is on at t_enter, and the crossings inside the voxel.
            let plane_t = (voxel.center - origin) * inv_dir;
            let past = plane_t.cmple(Vec3A::splat(voxel.t_enter));
            let above_when_still = origin.cmpge(voxel.center);
            let first = ((zero & above_when_still) | (!zero & !(past ^ positive))).bitmask();
            let inside = !zero & plane_t.cmpgt(Vec3A::splat(voxel.t_enter)) & plane_t.cmplt(Vec3A::splat(voxel.t_exit));
            // Crossings outside the voxel move to infinity and sort last; `count` says how many are real.
            let crossing_t = Vec3A::select(inside, plane_t, Vec3A::INFINITY);
            let count = inside.bitmask().count_ones() as usize;
            let mut crossings = [(crossing_t.x, 1u32), (crossing_t.y, 2), (crossing_t.z, 4)];
            sort3(&mut crossings);

            // The children in the order the ray meets them: the first, then one more per crossing. The later
            // ones wait on the stack (pushed last to first), the first is visited next.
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

/// Which way each child's center lies from its parent's, by child index (`x | y << 1 | z << 2`).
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
