//! The hard cases of the octree and the triangle tests, each against brute force (same triangle, same `t`).

use crate::support::exact;
use crate::support::models::{bounds, load_model, random_rays, Rng};
use farm_core::geometry::{Hit, Ray, TriangleTest};
use farm_core::octree::{BruteForce, Octree, OctreeParams, RayScratch, Traversal};
use glam::Vec3;

fn key(hit: Option<Hit>) -> Option<(u32, u32)> {
    hit.map(|h| (h.triangle, h.t.to_bits()))
}

fn assert_exact(triangles: &[[Vec3; 3]], rays: &[Ray]) -> usize {
    // A small leaf threshold makes a deep tree, so rays cross many voxel walls.
    let params = OctreeParams { leaf_threshold: 4, max_depth: Some(12), ..OctreeParams::default() };
    exact::assert_exact("a hard case", triangles, rays, params).0
}

/// A flat grid of `n` x `n` quads (two triangles each) in the plane z = `z`, spanning [0, size]^2.
fn grid(n: usize, size: f32, z: f32) -> Vec<[Vec3; 3]> {
    let mut t = Vec::new();
    let step = size / n as f32;
    for j in 0..n {
        for i in 0..n {
            let p = |a: usize, b: usize| Vec3::new(a as f32 * step, b as f32 * step, z);
            t.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
            t.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
        }
    }
    t
}

#[test]
fn axis_parallel_rays_with_exactly_zero_direction_components() {
    let triangles = load_model("fandisk");
    let b = bounds(&triangles);
    let mut rng = Rng::new(1);
    let mut rays = Vec::new();
    for _ in 0..3000 {
        let p = b.min + b.extent() * Vec3::new(rng.unit(), rng.unit(), rng.unit());
        for axis in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
            rays.push(Ray::new(p - axis * b.extent().length(), axis));
            rays.push(Ray::new(p, axis));
        }
        // Two zero components out of three, and one.
        rays.push(Ray::new(p, Vec3::new(0.0, rng.unit() - 0.5, rng.unit() - 0.5)));
        rays.push(Ray::new(p, Vec3::new(rng.unit() - 0.5, -0.0, rng.unit() - 0.5)));
    }
    assert!(assert_exact(&triangles, &rays) > 5000);
}

#[test]
fn rays_in_a_triangles_plane_and_grazing_rays() {
    let triangles = grid(16, 1.0, 0.5);
    let mut rng = Rng::new(2);
    let mut rays = Vec::new();
    for _ in 0..5000 {
        let start = Vec3::new(rng.unit() * 1.4 - 0.2, rng.unit() * 1.4 - 0.2, 0.5);
        let dir = Vec3::new(rng.unit() - 0.5, rng.unit() - 0.5, 0.0);
        rays.push(Ray::new(start, dir));
        for grazing in [1e-3f32, 1e-6, 1e-9] {
            rays.push(Ray::new(start + Vec3::Z * grazing * 0.5, dir + Vec3::new(0.0, 0.0, -grazing)));
        }
    }
    let hits = assert_exact(&triangles, &rays);
    assert!(hits > 1000, "grazing rays should hit the grid ({hits})");
}

#[test]
fn rays_along_split_planes_edges_and_corners_and_starting_on_voxel_faces() {
    let triangles = load_model("spot");
    let params = OctreeParams { leaf_threshold: 4, max_depth: Some(12), ..OctreeParams::default() };
    let octree = Octree::build(&triangles, params);
    let root = octree.bounds();
    let (c, e) = (root.center(), root.extent());
    let mut rng = Rng::new(3);
    let mut rays = Vec::new();
    // Planes, edges and corners of the first levels of subdivision, where voxels meet.
    let coordinate = |axis: usize, rng: &mut Rng| {
        let level = rng.below(4) as i32 + 1;
        let cells = 1 << level;
        let k = rng.below(cells + 1) as f32;
        root.min[axis] + e[axis] * k / cells as f32
    };
    for _ in 0..6000 {
        let mut origin = root.min + e * Vec3::new(rng.unit(), rng.unit(), rng.unit());
        let pinned = rng.below(4); // 0: a plane, 1: an edge, 2: a corner, 3: the root's center
        for axis in 0..=pinned.min(2) {
            origin[axis] = coordinate(axis, &mut rng);
        }
        if pinned == 3 {
            origin = c;
        }
        let mut dir = rng.direction();
        // Stay on the plane (or the edge) for some rays, cross it for others.
        if rng.below(2) == 0 {
            for axis in 0..=pinned.min(1) {
                dir[axis] = 0.0;
            }
        }
        if dir != Vec3::ZERO {
            rays.push(Ray::new(origin, dir));
        }
        // Starting outside the root box, aimed through the same point.
        rays.push(Ray::new(origin - rng.direction() * e.length() * 2.0, rng.direction()));
    }
    assert!(exact::assert_exact("a hard case", &triangles, &rays, params).0 > 2000);
}

#[test]
fn a_nearer_triangle_in_the_next_voxel_wins_over_a_hit_beyond_this_voxels_exit() {
    // Rays along +x at height z = 0.35. A large triangle, nearly parallel to them and just below them, sits
    // in every voxel they cross and is met at x = 0.9; a small upright triangle at x = 0.65 is nearer. The
    // traversal tests the large one in the very first voxel and finds a hit far beyond that voxel's exit: it
    // must keep going and let the small one win.
    let mut triangles = Vec::new();
    let slope = 0.001f32;
    let height = |x: f32| 0.35 + (x - 0.9) * slope;
    triangles.push([
        Vec3::new(-0.1, -1.0, height(-0.1)),
        Vec3::new(1.5, -1.0, height(1.5)),
        Vec3::new(0.5, 2.0, height(0.5)),
    ]);
    let small = [Vec3::new(0.65, 0.40, 0.30), Vec3::new(0.65, 0.50, 0.30), Vec3::new(0.65, 0.45, 0.40)];
    triangles.push(small);
    // Filler beside the rays' path, so the voxels along it split finely.
    for i in 0..400 {
        let x = i as f32 / 400.0;
        let p = Vec3::new(x, 0.47, 0.36);
        triangles.push([p, p + Vec3::new(0.002, 0.0, 0.0), p + Vec3::new(0.001, 0.002, 0.0)]);
    }
    let params = OctreeParams { leaf_threshold: 2, max_depth: Some(9), ..Default::default() };
    let octree = Octree::build(&triangles, params);
    let brute = BruteForce::new(&triangles, TriangleTest::Watertight);
    let mut scratch = RayScratch::new();
    let mut rng = Rng::new(4);
    for _ in 0..5000 {
        let origin = Vec3::new(-0.05, 0.43 + rng.unit() * 0.02, 0.35);
        let ray = Ray::new(origin, Vec3::X);
        let got = octree.nearest(&ray, f32::INFINITY, Traversal::Robust, &mut scratch);
        assert_eq!(key(got), key(brute.nearest(&ray, f32::INFINITY)), "{ray:?}");
        assert_eq!(got.map(|h| h.triangle), Some(1), "the small triangle is the nearest for {ray:?}");
        let far = octree.nearest(
            &Ray::new(Vec3::new(0.7, origin.y, 0.35), Vec3::X),
            f32::INFINITY,
            Traversal::Robust,
            &mut scratch,
        );
        assert_eq!(far.map(|h| h.triangle), Some(0), "past the small triangle the large one is hit");
    }
    assert!(octree.stats().depth >= 6, "the tree must be deep along the rays ({:?})", octree.stats());
}

#[test]
fn a_triangle_stored_in_many_voxels_is_tested_at_most_once_per_leaf_and_found_as_brute_force_finds_it() {
    // One large slanted triangle and a threshold of 0: every voxel it touches splits to the deepest level, so
    // it sits in hundreds of leaves. Rays skimming just above it, parallel to it, cross many of those leaves;
    // the traversal has no mailbox, so it may test the triangle in each, but no more than once in each, and
    // rays coming down onto it at a shallow angle across many of its leaves find brute force's hit to the bit.
    let big = [Vec3::new(-0.1, -0.5, 0.2 - 0.06), Vec3::new(1.1, -0.5, 0.2 + 0.66), Vec3::new(0.5, 1.5, 0.5)];
    let normal = (big[1] - big[0]).cross(big[2] - big[0]).normalize();
    // A speck far off makes the root box lopsided, so the big triangle does not pass through its center (a
    // split that leaves a triangle in all 8 children is not made).
    let speck = [Vec3::splat(2.0), Vec3::new(2.01, 2.0, 2.0), Vec3::new(2.0, 2.01, 2.0)];
    let triangles = [big, speck];
    let octree =
        Octree::build(&triangles, OctreeParams { leaf_threshold: 0, max_depth: Some(5), ..Default::default() });
    assert!(octree.stats().references > 100, "the triangle must sit in many voxels: {:?}", octree.stats());
    let brute = BruteForce::new(&triangles, TriangleTest::Watertight);
    let mut scratch = RayScratch::new();
    let along = (big[1] - big[0]).normalize();
    for i in 0..50 {
        let start = big[0] + (big[2] - big[0]) * (0.1 + 0.01 * i as f32) + normal * 1e-3;
        let ray = Ray::new(start - along * 0.05, along);
        let before = scratch.stats;
        let hit = octree.nearest(&ray, f32::INFINITY, Traversal::Robust, &mut scratch);
        assert!(hit.is_none(), "the ray runs parallel to the triangle");
        let tests = scratch.stats.triangle_tests - before.triangle_tests;
        let voxels = scratch.stats.voxels_visited - before.voxels_visited;
        assert!(voxels > 10, "the ray should cross many voxels ({voxels})");
        assert!(tests > 0 && tests < voxels, "{tests} tests in {voxels} voxels: at most one a leaf");
        let descending = Ray::new(start - along * 0.05, along - normal * 2e-3);
        let got = octree.nearest(&descending, f32::INFINITY, Traversal::Robust, &mut scratch);
        assert_eq!(got.map(|h| h.triangle), Some(0), "{descending:?} comes down onto the triangle");
        assert_eq!(key(got), key(brute.nearest(&descending, f32::INFINITY)), "{descending:?}");
    }
}

#[test]
fn triangles_lying_exactly_on_voxel_faces() {
    // Triangles in the planes x = 0.5 and y = 0.25 of a unit cube's subdivision, plus the cube's own faces.
    let mut triangles = grid(8, 1.0, 0.0);
    triangles.extend(grid(8, 1.0, 1.0));
    for &(axis_x, value) in &[(true, 0.5f32), (false, 0.25)] {
        for quad in grid(4, 1.0, value) {
            triangles.push(quad.map(|p| if axis_x { Vec3::new(p.z, p.x, p.y) } else { Vec3::new(p.x, p.z, p.y) }));
        }
    }
    let mut rng = Rng::new(5);
    let rays: Vec<Ray> =
        (0..30000).map(|_| Ray::new(Vec3::new(rng.unit(), rng.unit(), rng.unit()), rng.direction())).collect();
    assert!(assert_exact(&triangles, &rays) > 10000);
}

#[test]
fn needle_and_zero_area_triangles() {
    let mut triangles = grid(8, 1.0, 0.0);
    let mut rng = Rng::new(6);
    for _ in 0..200 {
        let a = Vec3::new(rng.unit(), rng.unit(), rng.unit());
        let along = rng.direction();
        // A needle: a long triangle 1e-6 wide.
        triangles.push([a, a + along, a + along * 0.5 + along.any_orthogonal_vector() * 1e-6]);
        // Zero area: collinear corners (on a line parallel to x, so exactly collinear) and a repeated corner.
        triangles.push([a, a + Vec3::X * 0.5, a + Vec3::X]);
        triangles.push([a, a, a + along]);
    }
    let octree = Octree::build(&triangles, OctreeParams::default());
    assert_eq!(octree.stats().degenerate_triangles, 400, "both kinds of zero-area triangles are left out");
    let rays = random_rays(&triangles, 20000, 6);
    assert_exact(&triangles, &rays);
}

#[test]
fn a_planar_mesh_has_a_flat_root_box_and_still_works() {
    let triangles = grid(32, 1.0, 0.25);
    let octree = Octree::build(&triangles, OctreeParams::default());
    assert!(octree.bounds().extent().z > 0.0, "the root box gets a thickness");
    let mut rng = Rng::new(7);
    let mut rays = random_rays(&triangles, 20000, 7);
    for _ in 0..5000 {
        let p = Vec3::new(rng.unit(), rng.unit(), 0.25);
        rays.push(Ray::new(p + Vec3::Z, -Vec3::Z));
        rays.push(Ray::new(p - Vec3::Z, Vec3::Z));
    }
    assert!(assert_exact(&triangles, &rays) > 10000);
}

fn transformed_model(name: &str, scale: f32, offset: Vec3) -> Vec<[Vec3; 3]> {
    load_model(name).into_iter().map(|t| t.map(|p| p * scale + offset)).collect()
}

#[test]
fn fandisk_far_from_the_origin() {
    let triangles = transformed_model("fandisk", 1.0, Vec3::splat(1.5e5));
    let rays = random_rays(&triangles, 30000, 8);
    assert!(assert_exact(&triangles, &rays) > 3000);
}

#[test]
fn tiny_and_huge_scenes() {
    for scale in [1e-4f32, 1e4] {
        let triangles = transformed_model("cow", scale, Vec3::ZERO);
        let rays = random_rays(&triangles, 30000, 9);
        assert!(assert_exact(&triangles, &rays) > 3000, "scale {scale}");
    }
}

#[test]
fn nan_and_infinite_rays_miss_at_once() {
    let triangles = load_model("suzanne");
    let octree = Octree::build(&triangles, OctreeParams::default());
    let mut scratch = RayScratch::new();
    let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
    for value in bad {
        for axis in 0..6 {
            let mut origin = Vec3::new(0.1, 0.2, 3.0);
            let mut dir = Vec3::new(0.0, 0.0, -1.0);
            if axis < 3 {
                origin[axis] = value;
            } else {
                dir[axis - 3] = value;
            }
            let ray = Ray::new(origin, dir);
            for traversal in [Traversal::Robust, Traversal::Seed] {
                let before = scratch.stats;
                assert_eq!(octree.nearest(&ray, f32::INFINITY, traversal, &mut scratch), None);
                assert!(!octree.occluded(&ray, f32::INFINITY, &mut scratch));
                assert_eq!(scratch.stats, before, "no voxel visited for {ray:?}");
            }
        }
    }
    let zero = Ray::new(Vec3::ZERO, Vec3::ZERO);
    assert_eq!(octree.nearest(&zero, f32::INFINITY, Traversal::Robust, &mut scratch), None);
}

#[test]
fn the_seed_traversal_mostly_agrees_and_its_misses_are_counted_not_hidden() {
    let triangles = load_model("cow");
    let octree = Octree::build(&triangles, OctreeParams::default());
    let brute = BruteForce::new(&triangles, TriangleTest::Watertight);
    let mut scratch = RayScratch::new();
    let rays = random_rays(&triangles, 20000, 10);
    let wrong = rays
        .iter()
        .filter(|ray| {
            key(octree.nearest(ray, f32::INFINITY, Traversal::Seed, &mut scratch))
                != key(brute.nearest(ray, f32::INFINITY))
        })
        .count();
    // Not exact by design; BENCHMARKS.md reports the rate. Here: it works at all, and it is not the robust one.
    assert!(wrong < rays.len() / 100, "{wrong} wrong of {}", rays.len());
}

#[test]
fn shadow_queries_agree_with_nearest_hits() {
    let triangles = load_model("teapot");
    let octree = Octree::build(&triangles, OctreeParams::default());
    let mut scratch = RayScratch::new();
    for ray in random_rays(&triangles, 20000, 12) {
        let nearest = octree.nearest(&ray, f32::INFINITY, Traversal::Robust, &mut scratch);
        for t_max in [0.5f32, 2.0, f32::INFINITY] {
            let blocked = octree.occluded(&ray, t_max, &mut scratch);
            assert_eq!(blocked, nearest.is_some_and(|h| h.t < t_max), "{ray:?} t_max {t_max}");
        }
    }
}

#[test]
fn pathological_builds_stay_bounded() {
    // A thousand triangles through one point cannot be separated by any split, and a large triangle across a
    // finely split grid would make every voxel along it split to the deepest level.
    let fan: Vec<[Vec3; 3]> = (0..1000)
        .map(|i| {
            let a = i as f32 * 0.00628;
            let b = a + 0.003;
            [Vec3::ZERO, Vec3::new(libm::cosf(a), libm::sinf(a), 0.1), Vec3::new(libm::cosf(b), libm::sinf(b), -0.1)]
        })
        .collect();
    let mut grid_and_big = grid(16, 1.0, 0.0);
    grid_and_big.push([Vec3::new(-0.1, -0.1, 0.5), Vec3::new(1.1, -0.1, 0.5), Vec3::new(0.5, 1.1, 0.5)]);
    for triangles in [fan, grid_and_big] {
        let params = OctreeParams { leaf_threshold: 1, max_depth: Some(32), ..OctreeParams::default() };
        let octree = Octree::build(&triangles, params);
        assert!(octree.stats().references <= 256 * 1024, "{:?}", octree.stats());
        let rays = random_rays(&triangles, 2000, 13);
        exact::assert_exact("a hard case", &triangles, &rays, params);
    }
}
