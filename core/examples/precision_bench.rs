//! The hit points' error bounds and the offsets of the rays leaving them, near and far from the origin, and what
//! carrying the bounds costs per hit (BENCHMARKS.md, table 6).
//!
//! ```sh
//! cargo build --release -p farm-core --example precision_bench
//! target/release/examples/precision_bench MODEL.obj [--rays N] [--offset X] [--seed S]
//! ```
//! Loads the model moved by `(X, X, X)`, traces `N` random rays (raykit's kind) with the default octree, and for
//! every hit compares two points with their error bounds (geometry/surface_point.rs) against the hit recomputed
//! in f64 (the ray against the triangle's plane, exact at f32's scale):
//! - `plane`: the renderer's, the plane crossing in f64 rounded to f32, bounded by half an ulp of each
//!   coordinate plus the f64 computation's error;
//! - `barycentric`: pbrt-v4's, `b0 p0 + b1 p1 + b2 p2` in f32 with the hit's weights, bounded by
//!   `gamma(7) (|b0 p0| + |b1 p1| + |b2 p2|)`.
//!
//! For each: the error of the point and its bound, in ulps of the point's largest coordinate (median, 99th
//! percentile, largest), how often the error exceeds the bound in some coordinate (it must not), and how far the
//! spawned origin sits off the triangle's plane (the bound projected on the normal, rounded away). Then the cost
//! per hit, against the traversal's time per ray: the renderer's point with its bound and the offset origin,
//! against what it replaced, the barycentric point and an offset of 256 ulps of the triangle's largest corner
//! coordinate. Prints one JSON line.

mod bench_rays;

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use farm_core::geometry::{Hit, Ray, SurfacePoint};
use farm_core::octree::{Octree, OctreeParams, RayScratch};
use glam::{DVec3, Vec3};

fn main() {
    if let Err(message) = run() {
        eprintln!("precision_bench: {message}");
        std::process::exit(1);
    }
}

/// The distance between adjacent f32 values at the magnitude of `point`'s largest coordinate.
fn ulp_of(point: DVec3) -> f64 {
    let magnitude = point.abs().max_element() as f32;
    let magnitude = if magnitude.is_normal() { magnitude } else { f32::MIN_POSITIVE };
    f64::from(f32::from_bits(magnitude.to_bits() + 1) - magnitude)
}

/// The exact point of a hit: the ray against the triangle's plane, in f64.
fn exact_point(ray: &Ray, corners: &[Vec3; 3]) -> DVec3 {
    let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3());
    let [a, b, c] = corners.map(|p| p.as_dvec3());
    let n = (b - a).cross(c - a);
    o + d * (n.dot(a - o) / n.dot(d))
}

/// The unit normal of the triangle's plane, in f64.
fn unit_normal(corners: &[Vec3; 3]) -> DVec3 {
    let [a, b, c] = corners.map(|p| p.as_dvec3());
    (b - a).cross(c - a).normalize()
}

/// Median, 99th percentile and largest of a sample.
fn spread(mut values: Vec<f64>) -> [f64; 3] {
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values.get(((values.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN);
    [at(0.5), at(0.99), at(1.0)]
}

/// One kind of point's errors over the hits.
struct PointErrors {
    /// The point's distance from the exact one (largest coordinate difference), in ulps.
    error: Vec<f64>,
    /// The bound's largest coordinate, in ulps.
    bound: Vec<f64>,
    /// Hits whose error exceeds the bound in some coordinate.
    violations: usize,
    /// The spawned origin's distance off the plane, in ulps.
    offset: Vec<f64>,
}

impl PointErrors {
    fn new() -> PointErrors {
        PointErrors { error: Vec::new(), bound: Vec::new(), violations: 0, offset: Vec::new() }
    }

    fn add(&mut self, point: &SurfacePoint, exact: DVec3, corners: &[Vec3; 3], direction: Vec3) {
        let ulp = ulp_of(exact);
        let difference = (point.point.as_dvec3() - exact).abs();
        self.error.push(difference.max_element() / ulp);
        self.bound.push(f64::from(point.error.max_element()) / ulp);
        self.violations += usize::from(difference.cmpgt(point.error.as_dvec3()).any());
        let normal = unit_normal(corners);
        let leaving = -direction;
        let origin = point.spawn_origin(normal.as_vec3(), leaving);
        let [a, _, _] = corners.map(|p| p.as_dvec3());
        self.offset.push(normal.dot(origin.as_dvec3() - a).abs() / ulp);
    }

    fn json(&self, name: &str) -> String {
        let [em, e99, emax] = spread(self.error.clone());
        let [bm, b99, bmax] = spread(self.bound.clone());
        let [om, o99, omax] = spread(self.offset.clone());
        format!(
            "\"{name}\": {{\"error_median_ulps\": {em:.3}, \"error_p99_ulps\": {e99:.3}, \"error_max_ulps\": {emax:.3}, \
             \"bound_median_ulps\": {bm:.3}, \"bound_p99_ulps\": {b99:.3}, \"bound_max_ulps\": {bmax:.3}, \
             \"violations\": {}, \"offset_median_ulps\": {om:.3}, \"offset_p99_ulps\": {o99:.3}, \
             \"offset_max_ulps\": {omax:.3}}}",
            self.violations
        )
    }
}

/// The offset the renderer used before: 256 ulps of the triangle's largest corner coordinate along the normal,
/// at least 2^-16.
fn old_offset(point: Vec3, normal: Vec3, corners: &[Vec3; 3]) -> Vec3 {
    let magnitude = corners.iter().map(|p| p.abs().max_element()).fold(0.0, f32::max);
    let power = f32::from_bits(magnitude.to_bits() & 0x7f80_0000);
    point + normal * (power / 32768.0).max(1.0 / 65536.0)
}

/// Nanoseconds per item of `work` over `items`, the best of a few repetitions.
fn nanoseconds_per<T>(items: &[T], mut work: impl FnMut(&T) -> Vec3) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..7 {
        let started = Instant::now();
        let mut sum = Vec3::ZERO;
        for item in items {
            sum += work(item);
        }
        black_box(sum);
        best = best.min(started.elapsed().as_secs_f64());
    }
    best / items.len().max(1) as f64 * 1e9
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model = PathBuf::from(args.first().ok_or("usage: precision_bench MODEL.obj [OPTIONS]")?);
    let n: usize = bench_rays::option(&args, "--rays", 200_000)?;
    let offset: f32 = bench_rays::option(&args, "--offset", 0.0)?;
    let seed: u64 = bench_rays::option(&args, "--seed", 1)?;

    let triangles = bench_rays::load_moved(&model, Vec3::splat(offset))?;
    let rays = bench_rays::random_rays(&triangles, n, seed);
    let octree = Octree::build(&triangles, OctreeParams::default());
    let mut scratch = RayScratch::new();
    let started = Instant::now();
    let hits: Vec<(Ray, Hit)> =
        rays.iter().filter_map(|ray| Some((*ray, octree.nearest_robust(ray, f32::INFINITY, &mut scratch)?))).collect();
    let trace_ns = started.elapsed().as_secs_f64() / rays.len().max(1) as f64 * 1e9;
    let corners = |hit: &Hit| triangles[hit.triangle as usize];

    let (mut plane, mut barycentric) = (PointErrors::new(), PointErrors::new());
    for (ray, hit) in &hits {
        let c = corners(hit);
        let exact = exact_point(ray, &c);
        if let Some(point) = SurfacePoint::on_plane(ray.origin, ray.direction, &c) {
            plane.add(&point, exact, &c, ray.direction);
        }
        barycentric.add(&SurfacePoint::from_barycentrics(&c, hit.u, hit.v), exact, &c, ray.direction);
    }

    // Per hit, as the shader does it: the point and one ray's origin off it.
    let normals: Vec<Vec3> = hits.iter().map(|(_, hit)| unit_normal(&corners(hit)).as_vec3()).collect();
    let indexed: Vec<usize> = (0..hits.len()).collect();
    let new_ns = nanoseconds_per(&indexed, |&i| {
        let (ray, hit) = &hits[i];
        let at = SurfacePoint::at_hit(ray.origin, ray.direction, &corners(hit), hit.u, hit.v);
        at.spawn_origin(normals[i], -ray.direction)
    });
    let old_ns = nanoseconds_per(&indexed, |&i| {
        let (ray, hit) = &hits[i];
        let [a, b, c] = corners(hit);
        let point = a * (1.0 - hit.u - hit.v) + b * hit.u + c * hit.v;
        let side = if normals[i].dot(ray.direction) < 0.0 { normals[i] } else { -normals[i] };
        old_offset(point, side, &corners(hit))
    });
    println!(
        "{{\"model\": {:?}, \"offset\": {offset}, \"triangles\": {}, \"rays\": {}, \"hits\": {}, \
         \"trace_ns_per_ray\": {trace_ns:.1}, \"bounded_ns_per_hit\": {new_ns:.2}, \"old_ns_per_hit\": {old_ns:.2}, \
         {}, {}}}",
        model.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        triangles.len(),
        rays.len(),
        hits.len(),
        plane.json("plane"),
        barycentric.json("barycentric"),
    );
    Ok(())
}
