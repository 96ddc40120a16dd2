//! The octree's exactness check, which every octree test makes: each ray traced by the robust traversal returns
//! what testing every triangle returns, the same triangle at the same `t` bits.

use farm_core::geometry::{Hit, Ray, TriangleTest};
use farm_core::octree::{BruteForce, Octree, OctreeParams, RayScratch, Traversal};
use glam::Vec3;

/// The default octree with triangle test `test`.
pub fn default_octree(test: TriangleTest) -> OctreeParams {
    OctreeParams { test, ..OctreeParams::default() }
}

/// Traces every ray through the octree built with `params` and by brute force; panics, naming `what` and the
/// first rays that differ, unless every answer is the same. Returns how many rays hit (so callers can check the
/// rays were not all misses) and the octree's triangle tests per ray.
pub fn assert_exact(what: &str, triangles: &[[Vec3; 3]], rays: &[Ray], params: OctreeParams) -> (usize, f64) {
    let octree = Octree::build(triangles, params);
    let brute = BruteForce::new(triangles, params.test);
    let mut scratch = RayScratch::new(&octree);
    let key = |hit: Option<Hit>| hit.map(|h| (h.triangle, h.t.to_bits()));
    let mut wrong = Vec::new();
    let mut hits = 0;
    for ray in rays {
        let expected = brute.nearest(ray, f32::INFINITY);
        let got = octree.nearest(ray, f32::INFINITY, Traversal::Robust, &mut scratch);
        hits += expected.is_some() as usize;
        if key(expected) != key(got) {
            wrong.push((ray, expected, got));
        }
    }
    assert!(
        wrong.is_empty(),
        "{what} ({:?}): {} of {} rays differ from brute force (ray, brute force, octree), first: {:?}",
        params.test,
        wrong.len(),
        rays.len(),
        &wrong[..wrong.len().min(3)]
    );
    (hits, scratch.stats.triangle_tests as f64 / rays.len().max(1) as f64)
}
