//! No cracks: rays from inside a closed mesh aimed exactly at its edges and vertices must all hit (the default
//! watertight test, through the octree), as raykit's `--kind watertight` rays do for the benchmark.

use crate::support::models::{bounds, load_model, Rng};
use farm_core::geometry::{Ray, TriangleTest};
use farm_core::octree::{Octree, OctreeParams, RayScratch, SimdPath, Traversal};
use glam::{DVec3, Vec3};

/// The generalized winding number of `p` (about 1 inside a closed mesh, 0 outside), in f64.
fn winding_number(p: DVec3, triangles: &[[Vec3; 3]]) -> f64 {
    let mut solid_angle = 0.0;
    for t in triangles {
        let [a, b, c] = t.map(|v| v.as_dvec3() - p);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let det = a.dot(b.cross(c));
        let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        solid_angle += 2.0 * libm::atan2(det, den);
    }
    solid_angle / (4.0 * std::f64::consts::PI)
}

/// Rays from points inside the mesh to points exactly on its edges (a quarter exactly at vertices).
fn rays_at_edges(triangles: &[[Vec3; 3]], n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Rng::new(seed);
    let diag = bounds(triangles).extent().length();
    let mut inside = Vec::new();
    while inside.len() < 8 {
        let t = triangles[rng.below(triangles.len())];
        let normal = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        let side = if rng.below(2) == 0 { -1.0 } else { 1.0 };
        let p = (t[0] + t[1] + t[2]) / 3.0 + normal * side * 1e-3 * diag;
        if winding_number(p.as_dvec3(), triangles).abs() > 0.5 {
            inside.push(p);
        }
    }
    (0..n)
        .map(|_| {
            let t = triangles[rng.below(triangles.len())];
            let corner = rng.below(3);
            let (a, b) = (t[corner], t[(corner + 1) % 3]);
            let s = if rng.below(4) == 0 { 0.0 } else { rng.unit() };
            let target = a + (b - a) * s;
            let origin = inside[rng.below(inside.len())];
            Ray::new(origin, (target - origin).normalize())
        })
        .collect()
}

/// The rays that miss, the most on any SIMD path this machine has.
fn cracks(name: &str, test: TriangleTest, n: usize) -> usize {
    let triangles = load_model(name);
    let octree = Octree::build(&triangles, OctreeParams { test, ..OctreeParams::default() });
    let rays = rays_at_edges(&triangles, n, 21);
    let misses = |path: SimdPath| {
        let mut scratch = RayScratch::with_simd(path).unwrap_or_else(|error| panic!("{error}"));
        rays.iter().filter(|ray| octree.nearest(ray, f32::INFINITY, Traversal::Robust, &mut scratch).is_none()).count()
    };
    SimdPath::available().into_iter().map(misses).max().unwrap_or(0)
}

#[test]
fn no_cracks_on_fandisk_spot_cow_and_nefertiti() {
    for name in ["fandisk", "spot", "cow", "nefertiti"] {
        assert_eq!(cracks(name, TriangleTest::Watertight, 100_000), 0, "{name}: rays slipped through");
    }
}

#[test]
fn the_seed_triangle_test_does_crack_so_the_rays_are_hard() {
    // Without this the test above could pass on rays that never come near an edge.
    let misses = cracks("fandisk", TriangleTest::Glassner, 100_000);
    assert!(misses > 100, "the projection test should miss some edge rays ({misses})");
}
