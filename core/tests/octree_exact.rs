//! The robust traversal returns exactly what testing every triangle returns: the same triangle at the same `t`,
//! on 10^5 random rays per shared model, and on primary rays.

use crate::support::exact::{assert_exact, default_octree};
use crate::support::models::{load_model, primary_rays, random_rays};
use farm_core::geometry::TriangleTest;
use farm_core::octree::{BruteForce, Octree, OctreeParams, RayScratch, SimdPath, Traversal};
use glam::Vec3;

fn exact_on_random_rays(name: &str) {
    let triangles = load_model(name);
    let rays = random_rays(&triangles, 100_000, 7);
    let hits = assert_exact(name, &triangles, &rays, default_octree(TriangleTest::Watertight)).0;
    assert!(hits > 10_000, "{name}: only {hits} of the random rays hit; the test would prove little");
}

#[test]
fn exact_on_stanford_bunny() {
    exact_on_random_rays("stanford-bunny");
}

#[test]
fn exact_on_nefertiti() {
    exact_on_random_rays("nefertiti");
}

#[test]
fn exact_on_fandisk() {
    exact_on_random_rays("fandisk");
}

#[test]
fn exact_on_teapot() {
    exact_on_random_rays("teapot");
}

#[test]
fn exact_on_spot() {
    exact_on_random_rays("spot");
}

#[test]
fn exact_on_cow() {
    exact_on_random_rays("cow");
}

#[test]
fn exact_on_suzanne() {
    exact_on_random_rays("suzanne");
}

#[test]
fn exact_on_primary_rays_with_both_triangle_tests() {
    for name in ["stanford-bunny", "fandisk"] {
        let triangles = load_model(name);
        let rays = primary_rays(&triangles, 256, 256);
        for test in [TriangleTest::Watertight, TriangleTest::Glassner] {
            let hits = assert_exact(name, &triangles, &rays, default_octree(test)).0;
            assert!(hits > 5_000, "{name}: only {hits} primary rays hit");
        }
    }
}

#[test]
fn exact_with_the_seed_triangle_test_on_random_rays() {
    let triangles = load_model("cow");
    let rays = random_rays(&triangles, 50_000, 11);
    assert_exact("cow", &triangles, &rays, default_octree(TriangleTest::Glassner));
}

#[test]
fn the_culled_reference_equals_testing_every_triangle() {
    let triangles = load_model("suzanne");
    let brute = BruteForce::new(&triangles, TriangleTest::Watertight);
    for ray in random_rays(&triangles, 20_000, 3) {
        let culled = brute.nearest(&ray, f32::INFINITY).map(|h| (h.triangle, h.t.to_bits()));
        let every = brute.nearest_unculled(&ray, f32::INFINITY).map(|h| (h.triangle, h.t.to_bits()));
        assert_eq!(culled, every, "{ray:?}");
    }
}

/// The benchmark form: `FARM_EXACT_RAYS=1000000 cargo test --release -p farm-core --test octree_exact --
/// --ignored --nocapture` prints, per model, how many of that many random rays the robust and the seed
/// traversal answer differently from brute force (BENCHMARKS.md). `FARM_EXACT_MODELS` picks the models, a
/// `@OFFSET` suffix translating one by (OFFSET, OFFSET, OFFSET).
#[test]
#[ignore]
fn exactness_table() {
    let n = std::env::var("FARM_EXACT_RAYS").ok().and_then(|v| v.parse().ok()).unwrap_or(1_000_000);
    let models = std::env::var("FARM_EXACT_MODELS").unwrap_or_else(|_| "suzanne,teapot,spot,cow,fandisk".into());
    println!("| model | rays | robust: differs from brute force | seed: wrong or missed nearest hit |");
    println!("|---|---|---|---|");
    for name in models.split(',') {
        // "fandisk@150000" is fandisk translated by (150000, 150000, 150000).
        let (model, offset) = name.split_once('@').unwrap_or((name, "0"));
        let offset = Vec3::splat(offset.parse().unwrap_or(0.0));
        let triangles: Vec<[Vec3; 3]> = load_model(model).into_iter().map(|t| t.map(|p| p + offset)).collect();
        let octree = Octree::build(&triangles, OctreeParams::default());
        let brute = BruteForce::new(&triangles, TriangleTest::Watertight);
        let mut scratch = RayScratch::new();
        let (mut robust_wrong, mut seed_wrong) = (0, 0);
        for ray in random_rays(&triangles, n, 1) {
            let expected = brute.nearest(&ray, f32::INFINITY).map(|h| (h.triangle, h.t.to_bits()));
            let robust = octree.nearest(&ray, f32::INFINITY, Traversal::Robust, &mut scratch);
            let seed = octree.nearest(&ray, f32::INFINITY, Traversal::Seed, &mut scratch);
            robust_wrong += (robust.map(|h| (h.triangle, h.t.to_bits())) != expected) as usize;
            seed_wrong += (seed.map(|h| (h.triangle, h.t.to_bits())) != expected) as usize;
        }
        println!("| {name} | {n} | {robust_wrong} | {seed_wrong} |");
    }
}

/// Packets of 8 consecutive primary rays with, mixed in, rays the packet cannot take (another octant, an axis
/// the ray does not move along, NaN, a zero direction) and a finite `t_max`: every ray gets what it gets alone,
/// to the bit, on every SIMD path.
#[test]
fn packets_with_odd_rays_mixed_in_give_each_ray_its_own_hit() {
    let triangles = load_model("cow");
    let mut rays = primary_rays(&triangles, 64, 64);
    for (i, ray) in rays.iter_mut().enumerate() {
        match i % 11 {
            3 => ray.direction = -ray.direction,
            5 => ray.direction.x = 0.0,
            7 if i % 2 == 0 => ray.origin.y = f32::NAN,
            9 if i % 3 == 0 => ray.direction = Vec3::ZERO,
            _ => {}
        }
    }
    let octree = Octree::build(&triangles, OctreeParams::default());
    let bits =
        |hit: Option<farm_core::geometry::Hit>| hit.map(|h| (h.triangle, h.t.to_bits(), h.u.to_bits(), h.v.to_bits()));
    // A `t_max` that cuts off about half of the hits.
    let mut distances: Vec<f32> = {
        let mut scratch = RayScratch::new();
        rays.iter().filter_map(|ray| octree.nearest_robust(ray, f32::INFINITY, &mut scratch)).map(|h| h.t).collect()
    };
    distances.sort_by(f32::total_cmp);
    let median = distances[distances.len() / 2];
    for path in SimdPath::available() {
        for t_max in [f32::INFINITY, median] {
            let mut scratch = RayScratch::with_simd(path).unwrap_or_else(|error| panic!("{error}"));
            let alone: Vec<_> = rays.iter().map(|ray| octree.nearest_robust(ray, t_max, &mut scratch)).collect();
            let mut packed = vec![None; rays.len()];
            octree.nearest_packet(&rays, t_max, &mut scratch, &mut packed);
            let hits = alone.iter().filter(|h| h.is_some()).count();
            assert!(hits > 300, "{} rays hit with t_max {t_max}: the test would prove little", hits);
            for (i, (a, p)) in alone.iter().zip(&packed).enumerate() {
                assert_eq!(bits(*a), bits(*p), "ray {i} ({:?}) on {}, t_max {t_max}", rays[i], path.name());
            }
        }
    }
}
