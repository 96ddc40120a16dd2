//! Every triangle against the ray: slow, obviously right, and the reference the octree's queries are held to.
//!
//! So that the tests can afford 10^5 rays per model (and the benchmark 10^6), each triangle's bounding box,
//! grown by the triangle test's own margin for that triangle ([`TriangleTest::margin`], for the watertight test
//! a multiple of the triangle's size, wherever it is), is tested first, in a loop the compiler vectorises;
//! only triangles whose grown box the ray meets run the triangle test. The grown box contains every point a
//! triangle test can report for its triangle, and the slab test is widened by the rounding of its own
//! crossings (relative to `t`, as the octree's), so the answer is that of testing every triangle, which a test
//! checks on rays where the two are compared directly.

use glam::Vec3;

use crate::geometry::glassner::{GlassnerRay, ProjectedTriangle};
use crate::geometry::watertight::WatertightRay;
use crate::geometry::{is_degenerate, Aabb, Hit, Ray, TriangleTest};

/// The slab test's widening relative to its crossings: 2^-20, well above their three roundings.
const WIDEN: f32 = 1.0 / 1_048_576.0;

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
        let reach = scene.magnitude();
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
            let margin = test.margin(corners, reach);
            let margin = margin.along_plane.max(margin.across_plane);
            for axis in 0..3 {
                let (lo, hi) = corners
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| (lo.min(p[axis]), hi.max(p[axis])));
                // Rounded outwards, so the f32 box contains the f64 one.
                brute.lower[axis].push((f64::from(lo) - margin) as f32 - (f64::from(lo).abs() as f32) * f32::EPSILON);
                brute.upper[axis].push((f64::from(hi) + margin) as f32 + (f64::from(hi).abs() as f32) * f32::EPSILON);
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
                    // Widened by the crossings' own rounding (a few ulps of each), as the octree's intervals are.
                    candidates |= ((near - near.abs() * WIDEN <= far + far.abs() * WIDEN) as u64) << (slot - base);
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
