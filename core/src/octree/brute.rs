//! Every triangle against the ray: slow, obviously right, and the reference the octree's queries are held to.
//!
//! So that the tests can afford 10^5 rays per model (and the benchmark 10^6), each triangle's bounding box,
//! grown by far more than any rounding error (2^-12 of the scene's largest coordinate), is tested first, in a
//! loop the compiler vectorises; only triangles whose grown box the ray meets run the triangle test. The grown
//! box contains every point a triangle test can report for its triangle, so the answer is that of testing
//! every triangle, which a test checks on rays where the two are compared directly.

use glam::Vec3;

use crate::geometry::glassner::{GlassnerRay, ProjectedTriangle};
use crate::geometry::watertight::WatertightRay;
use crate::geometry::{is_degenerate, Aabb, Hit, Ray, TriangleTest};

/// The scene's triangles with area, prepared for one test, in scene order.
pub struct BruteForce {
    /// Each kept triangle's index in the scene.
    indices: Vec<u32>,
    /// Their corners, for the watertight test.
    corners: Vec<[Vec3; 3]>,
    /// Their planes, for the projection test.
    projected: Vec<ProjectedTriangle>,
    /// Grown bounding boxes' lower corners, one array per axis so the culling loop vectorises.
    lower: [Vec<f32>; 3],
    /// Grown bounding boxes' upper corners.
    upper: [Vec<f32>; 3],
    /// The test, the same one the octree under test uses.
    test: TriangleTest,
}

impl BruteForce {
    pub fn new(triangles: &[[Vec3; 3]], test: TriangleTest) -> BruteForce {
        let mut scene = Aabb::EMPTY;
        triangles.iter().flatten().for_each(|&p| scene.grow(p));
        let margin = scene.magnitude() * (1.0 / 4096.0);
        let mut brute = BruteForce {
            indices: Vec::new(),
            corners: Vec::new(),
            projected: Vec::new(),
            lower: Default::default(),
            upper: Default::default(),
            test,
        };
        for (index, corners) in triangles.iter().enumerate() {
            if is_degenerate(corners) {
                continue;
            }
            brute.indices.push(index as u32);
            brute.corners.push(*corners);
            brute.projected.push(ProjectedTriangle::new(corners).unwrap_or(ProjectedTriangle::MISS));
            for axis in 0..3 {
                let (lo, hi) = corners
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| (lo.min(p[axis]), hi.max(p[axis])));
                brute.lower[axis].push(lo - margin);
                brute.upper[axis].push(hi + margin);
            }
        }
        brute
    }

    /// The nearest hit with `0 < t < t_max`; at equal `t` the lower triangle index.
    pub fn nearest(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        self.nearest_where(ray, t_max, true)
    }

    /// The same without the bounding-box culling: every triangle runs the triangle test.
    pub fn nearest_unculled(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        self.nearest_where(ray, t_max, false)
    }

    fn nearest_where(&self, ray: &Ray, t_max: f32, cull: bool) -> Option<Hit> {
        if !ray.is_traceable() {
            return None;
        }
        let watertight = WatertightRay::new(ray);
        let glassner = GlassnerRay::new(ray);
        let (o, inv) = (ray.origin, ray.direction.recip());
        let mut best: Option<Hit> = None;
        let count = self.indices.len();
        for base in (0..count).step_by(64) {
            let end = (base + 64).min(count);
            // Phase one, branch-free so it vectorises: which of these 64 grown boxes the ray meets. f32::max
            // and min ignore a NaN (0 * inf for a zero direction on a box's plane), which only keeps more.
            let mut candidates = if cull { 0u64 } else { u64::MAX >> (64 - (end - base)) };
            if cull {
                for slot in base..end {
                    let mut near = 0.0f32;
                    let mut far = f32::INFINITY;
                    for axis in 0..3 {
                        let a = (self.lower[axis][slot] - o[axis]) * inv[axis];
                        let b = (self.upper[axis][slot] - o[axis]) * inv[axis];
                        near = near.max(a.min(b));
                        far = far.min(a.max(b));
                    }
                    candidates |= ((near <= far) as u64) << (slot - base);
                }
            }
            // Phase two: the triangle test on the candidates.
            while candidates != 0 {
                let slot = base + candidates.trailing_zeros() as usize;
                candidates &= candidates - 1;
                let index = self.indices[slot];
                let hit = match self.test {
                    TriangleTest::Watertight => watertight.intersect(&self.corners[slot], t_max),
                    TriangleTest::Glassner => self.projected[slot].intersect(&glassner, t_max),
                };
                if let Some((t, u, v)) = hit {
                    if best.is_none_or(|b| b.is_before(t, index)) {
                        best = Some(Hit { t, triangle: index, u, v });
                    }
                }
            }
        }
        best
    }
}
