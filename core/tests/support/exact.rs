//! The octree's exactness check, which every octree test makes: each ray traced by the robust traversal returns
//! what testing every triangle returns, the same triangle at the same `t` bits, on every SIMD path this machine
//! has, its shadow query agrees, and the same rays traced as packets of 8 consecutive rays get the single
//! rays' hits to the bit (`t`, `u` and `v`) and the same answers as shadow rays.

use farm_core::geometry::{Hit, Ray, TriangleTest};
use farm_core::octree::{BruteForce, Octree, OctreeParams, RayScratch, SimdPath, Traversal, PACKET_RAYS};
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
    let expected: Vec<Option<Hit>> = rays.iter().map(|ray| brute.nearest(ray, f32::INFINITY)).collect();
    let hits = expected.iter().filter(|hit| hit.is_some()).count();
    let key = |hit: Option<Hit>| hit.map(|h| (h.triangle, h.t.to_bits()));
    let mut tests_per_ray = 0.0;
    for path in SimdPath::available() {
        let mut scratch = RayScratch::with_simd(path).unwrap_or_else(|error| panic!("{error}"));
        let mut shadow_scratch = RayScratch::with_simd(path).unwrap_or_else(|error| panic!("{error}"));
        let mut wrong = Vec::new();
        for (ray, &expected) in rays.iter().zip(&expected) {
            let got = octree.nearest(ray, f32::INFINITY, Traversal::Robust, &mut scratch);
            let occluded = octree.occluded(ray, f32::INFINITY, &mut shadow_scratch);
            if key(expected) != key(got) || occluded != expected.is_some() {
                wrong.push((ray, expected, got, occluded));
            }
        }
        assert!(
            wrong.is_empty(),
            "{what} ({:?}, SIMD path {}): {} of {} rays differ from brute force (ray, brute force, octree, \
             occluded), first: {:?}",
            params.test,
            path.name(),
            wrong.len(),
            rays.len(),
            &wrong[..wrong.len().min(3)]
        );
        tests_per_ray = scratch.stats.triangle_tests as f64 / rays.len().max(1) as f64;
        let mut packet_scratch = RayScratch::with_simd(path).unwrap_or_else(|error| panic!("{error}"));
        // Shadow rays in packets: each stops at any hit, and must say what the single ray says.
        for (chunk, expected) in rays.chunks(PACKET_RAYS).zip(expected.chunks(PACKET_RAYS)) {
            let mut occluded = [false; PACKET_RAYS];
            octree.occluded_packet(chunk, &[f32::INFINITY; PACKET_RAYS], &mut packet_scratch, &mut occluded);
            for (k, (ray, expected)) in chunk.iter().zip(expected).enumerate() {
                assert_eq!(occluded[k], expected.is_some(), "{what} on {}: packet shadow ray {ray:?}", path.name());
            }
        }
        let mut packet_hits = vec![None; rays.len()];
        octree.nearest_packet(rays, f32::INFINITY, &mut packet_scratch, &mut packet_hits);
        let bits = |hit: Option<Hit>| hit.map(|h| (h.triangle, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()));
        let differing: Vec<_> = rays
            .iter()
            .zip(&packet_hits)
            .filter(|&(ray, &packet)| {
                bits(packet) != bits(octree.nearest(ray, f32::INFINITY, Traversal::Robust, &mut scratch))
            })
            .collect();
        assert!(
            differing.is_empty(),
            "{what} ({:?}, SIMD path {}): {} of {} rays traced in packets differ from the same rays alone, first: {:?}",
            params.test,
            path.name(),
            differing.len(),
            rays.len(),
            &differing[..differing.len().min(3)]
        );
    }
    (hits, tests_per_ray)
}
