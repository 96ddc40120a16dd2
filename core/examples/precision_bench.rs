//! How far the renderer's f32 hit points are from the exact ones, near and far from the origin, and what a
//! better point costs (BENCHMARKS.md, table 6).
//!
//! ```sh
//! cargo build --release -p farm-core --example precision_bench
//! target/release/examples/precision_bench MODEL.obj [--rays N] [--offset X] [--seed S]
//! ```
//! Loads the model moved by `(X, X, X)`, traces `N` random rays (raykit's kind) with the default octree, and for
//! every hit recomputes, in f64 from the same f32 triangle and ray, the plane's `t` and the point
//! `origin + t * direction`. f64 carries 29 more bits than f32, so that point is exact at f32's scale. Against
//! it, the errors of two f32 points, in ulps of the point's largest coordinate (the scale the ray offset of
//! shading/offset.rs works in):
//! - `barycentric`: the corners weighted by the hit's (u, v), what the shader uses;
//! - `along_ray`: `origin + t * direction` with the f32 `t`.
//!
//! For each: the error of the point, and its distance off the triangle's plane (what decides self-intersection),
//! with the median, the 99th percentile and the largest; also the largest plane distance as a fraction of the
//! shader's offset (256 ulps of the triangle's largest corner coordinate). Then the cost of doing better, per
//! hit against the traversal's time per ray: `f64 refinement` (the recomputation above, rounded to f32) and
//! `f32 re-projection` (one step back onto the plane along the ray, in f32). Prints one JSON line.

mod bench_rays;

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use farm_core::geometry::{Hit, Ray};
use farm_core::octree::{Octree, OctreeParams, RayScratch};
use glam::{DVec3, Vec3};

fn main() {
    if let Err(message) = run() {
        eprintln!("precision_bench: {message}");
        std::process::exit(1);
    }
}

/// The distance between adjacent f32 values at the magnitude of `value`'s largest coordinate.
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

/// One step from `point` back onto the triangle's plane along the ray, in f32.
fn reprojected(point: Vec3, direction: Vec3, corners: &[Vec3; 3]) -> Vec3 {
    let [a, b, c] = *corners;
    let n = (b - a).cross(c - a);
    point + direction * (n.dot(a - point) / n.dot(direction))
}

/// Median, 99th percentile and largest of a sample.
fn spread(mut values: Vec<f64>) -> [f64; 3] {
    values.sort_by(f64::total_cmp);
    let at = |q: f64| values.get(((values.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN);
    [at(0.5), at(0.99), at(1.0)]
}

/// The errors of one kind of f32 point, in ulps of the exact point's largest coordinate.
struct PointErrors {
    /// Distance to the exact point (largest coordinate difference).
    point: Vec<f64>,
    /// Distance off the triangle's plane.
    plane: Vec<f64>,
    /// The distance off the plane over the shader's offset.
    of_offset: Vec<f64>,
}

impl PointErrors {
    fn new() -> PointErrors {
        PointErrors { point: Vec::new(), plane: Vec::new(), of_offset: Vec::new() }
    }

    fn add(&mut self, point: Vec3, exact: DVec3, corners: &[Vec3; 3]) {
        let ulp = ulp_of(exact);
        let p = point.as_dvec3();
        let [a, b, c] = corners.map(|q| q.as_dvec3());
        let normal = (b - a).cross(c - a).normalize();
        let off_plane = normal.dot(p - a).abs();
        self.point.push((p - exact).abs().max_element() / ulp);
        self.plane.push(off_plane / ulp);
        self.of_offset.push(off_plane / shader_offset(corners));
    }

    fn json(&self, name: &str) -> String {
        let [pm, p99, pmax] = spread(self.point.clone());
        let [qm, q99, qmax] = spread(self.plane.clone());
        let [_, _, omax] = spread(self.of_offset.clone());
        format!(
            "\"{name}\": {{\"point_median_ulps\": {pm:.3}, \"point_p99_ulps\": {p99:.3}, \"point_max_ulps\": {pmax:.3}, \
             \"plane_median_ulps\": {qm:.3}, \"plane_p99_ulps\": {q99:.3}, \"plane_max_ulps\": {qmax:.3}, \
             \"plane_max_of_offset\": {omax:.5}}}"
        )
    }
}

/// The shader's offset for a point on this triangle (shading/offset.rs): 256 ulps of its largest corner
/// coordinate, at least 2^-16.
fn shader_offset(corners: &[Vec3; 3]) -> f64 {
    let magnitude = corners.iter().map(|p| p.abs().max_element()).fold(0.0, f32::max);
    let power = f32::from_bits(magnitude.to_bits() & 0x7f80_0000);
    f64::from((power / 32768.0).max(1.0 / 65536.0))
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
    let mut scratch = RayScratch::new(&octree);
    let started = Instant::now();
    let hits: Vec<(Ray, Hit)> =
        rays.iter().filter_map(|ray| Some((*ray, octree.nearest_robust(ray, f32::INFINITY, &mut scratch)?))).collect();
    let trace_ns = started.elapsed().as_secs_f64() / rays.len().max(1) as f64 * 1e9;
    let corners = |hit: &Hit| triangles[hit.triangle as usize];

    let (mut barycentric, mut along_ray) = (PointErrors::new(), PointErrors::new());
    let (mut refined, mut reprojection) = (PointErrors::new(), PointErrors::new());
    for (ray, hit) in &hits {
        let c = corners(hit);
        let exact = exact_point(ray, &c);
        let [a, b, cc] = c;
        let shader_point = a * (1.0 - hit.u - hit.v) + b * hit.u + cc * hit.v;
        barycentric.add(shader_point, exact, &c);
        along_ray.add(ray.at(hit.t), exact, &c);
        refined.add(exact.as_vec3(), exact, &c);
        reprojection.add(reprojected(shader_point, ray.direction, &c), exact, &c);
    }

    let shader_ns = nanoseconds_per(&hits, |(_, hit)| {
        let [a, b, c] = corners(hit);
        a * (1.0 - hit.u - hit.v) + b * hit.u + c * hit.v
    });
    let refine_ns = nanoseconds_per(&hits, |(ray, hit)| exact_point(ray, &corners(hit)).as_vec3());
    let reproject_ns = nanoseconds_per(&hits, |(ray, hit)| {
        let [a, b, c] = corners(hit);
        reprojected(a * (1.0 - hit.u - hit.v) + b * hit.u + c * hit.v, ray.direction, &corners(hit))
    });
    println!(
        "{{\"model\": {:?}, \"offset\": {offset}, \"triangles\": {}, \"rays\": {}, \"hits\": {}, \
         \"trace_ns_per_ray\": {trace_ns:.1}, \"barycentric_ns_per_hit\": {shader_ns:.2}, \
         \"f64_refinement_ns_per_hit\": {refine_ns:.2}, \"f32_reprojection_ns_per_hit\": {reproject_ns:.2}, \
         {}, {}, {}, {}}}",
        model.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        triangles.len(),
        rays.len(),
        hits.len(),
        barycentric.json("barycentric"),
        along_ray.json("along_ray"),
        refined.json("f64_refinement"),
        reprojection.json("f32_reprojection"),
    );
    Ok(())
}
