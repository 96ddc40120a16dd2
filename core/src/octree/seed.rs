//! The seed's traversal, as its design document describes it: find the voxel holding the ray's current
//! point by descending from the root, test that voxel's triangles, and if none is hit inside the voxel, find
//! where the ray leaves it, step a tiny bit further and descend again from the root.
//!
//! It is made as correct as the method allows: a hit counts only once the ray has reached it (a triangle in
//! this voxel hit beyond the voxel's exit waits, in case a nearer one sits in the next voxel), triangles are
//! tested once per ray, and the loop is bounded. What the method cannot fix is the step itself: a voxel thinner
//! along the ray than the step, such as the corner a ray clips, is jumped over with its triangles. BENCHMARKS.md
//! measures how often that loses the nearest hit.

use glam::Vec3;

use super::robust::{clip_to_box, LeafTest, Nearest};
use super::wide::{Leaf, LEAF};
use super::{Octree, RayScratch, CHILD_SIDE};
use crate::geometry::glassner::GlassnerRay;
use crate::geometry::watertight::WatertightRay;
use crate::geometry::{Hit, Ray, TriangleTest};

/// A bound on the steps of one ray, so a ray that cannot advance (its step lost in rounding) ends.
const MAX_STEPS: u32 = 1 << 16;

impl Octree {
    /// The nearest hit with `0 < t < t_max` by the seed's stepping traversal.
    pub fn nearest_seed(&self, ray: &Ray, t_max: f32, scratch: &mut RayScratch) -> Option<Hit> {
        if !ray.is_traceable() {
            return None;
        }
        match self.test {
            TriangleTest::Watertight => self.step_through(ray, t_max, scratch, &WatertightRay::new(ray)),
            TriangleTest::Glassner => self.step_through(ray, t_max, scratch, &GlassnerRay::new(ray)),
        }
    }

    fn step_through<T: LeafTest>(&self, ray: &Ray, t_max: f32, scratch: &mut RayScratch, leaf_test: &T) -> Option<Hit> {
        let inv_dir = ray.direction.recip();
        let (t_enter, t_exit) = clip_to_box(ray, inv_dir, self.bounds.min, self.bounds.max, t_max)?;
        let step = self.seed_step / ray.direction.length();
        let mut nearest = Nearest::new(t_max);
        let mut t = t_enter;
        for _ in 0..MAX_STEPS {
            if t > t_exit {
                break;
            }
            let point = ray.at(t);
            let (leaf, min, max) = self.locate(point);
            scratch.stats.voxels_visited += 1;
            if let Some(leaf) = leaf {
                leaf_test.test_leaf::<false>(self, leaf, &mut nearest, false, &mut scratch.stats);
            }
            let voxel_exit = exit_distance(ray, inv_dir, min, max);
            if nearest.found && nearest.best.t <= voxel_exit {
                break;
            }
            let next = voxel_exit.max(t) + step;
            if next <= t {
                break;
            }
            t = next;
        }
        nearest.found.then_some(nearest.best)
    }

    /// The leaf holding `point` (none for an empty voxel), with its voxel: descend from the root choosing the
    /// child by the point's side of each mid plane (placed as the build places them). Points outside the root
    /// end in a boundary voxel.
    fn locate(&self, point: Vec3) -> (Option<Leaf>, Vec3, Vec3) {
        let (mut min, mut max) = (self.bounds.min, self.bounds.max);
        let (mut center, mut half) = (self.bounds.center(), self.bounds.extent() * 0.5);
        let mut node = self.root;
        while node & LEAF == 0 {
            let Some(inner) = self.inner.get(node as usize) else { return (None, min, max) };
            let upper = point.cmpge(center);
            let child = upper.bitmask();
            min = Vec3::select(upper, center, min);
            max = Vec3::select(upper, max, center);
            half *= 0.5;
            center += Vec3::from(CHILD_SIDE[child as usize]) * half;
            if u32::from(inner.occupied()) & (1 << child) == 0 {
                return (None, min, max);
            }
            node = inner.child(child);
        }
        (self.leaves.get((node & !LEAF) as usize).copied(), min, max)
    }
}

/// Where the ray leaves the box: the nearest far wall.
fn exit_distance(ray: &Ray, inv_dir: Vec3, min: Vec3, max: Vec3) -> f32 {
    let mut exit = f32::INFINITY;
    for axis in 0..3 {
        let d = ray.direction[axis];
        if d != 0.0 {
            let wall = if d > 0.0 { max[axis] } else { min[axis] };
            exit = exit.min((wall - ray.origin[axis]) * inv_dir[axis]);
        }
    }
    exit
}
