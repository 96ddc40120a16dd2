//! The octree far from the origin (issue 12, point 2): meshes whose OBJ files put them 10^3, 10^5 and 10^7 away
//! (positions in full f64, traced where they are, as `farm trace-rays` does) are traced exactly as brute force
//! traces them, with no more triangle tests per ray than at the origin; so is a small mesh beside a huge
//! triangle, whose leaves the adaptive depth limit lets get down to the small mesh's triangles.

use crate::support::exact::{assert_exact, default_octree};
use crate::support::models::{load_model, model_path, primary_rays, random_rays};
use farm_core::geometry::{Ray, TriangleTest};
use farm_core::octree::{Octree, OctreeParams, RayScratch};
use farm_core::scene::{MeshTriangles, SceneBundle};
use glam::{DVec3, Vec3};

/// A shared model's OBJ with every `v` line moved by `offset` in f64 and written in full, loaded as
/// `farm trace-rays` loads a mesh: where the file puts it, rounded once to f32.
fn moved_model(name: &str, offset: DVec3) -> Vec<[Vec3; 3]> {
    let text = match std::fs::read_to_string(model_path(name)) {
        Ok(text) => text,
        Err(error) => panic!("{name}: {error}"),
    };
    let moved: String = text
        .lines()
        .map(|line| {
            let words: Vec<&str> = line.split_whitespace().collect();
            match words.as_slice() {
                ["v", x, y, z, ..] => {
                    let p = DVec3::new(x.parse().unwrap_or(0.0), y.parse().unwrap_or(0.0), z.parse().unwrap_or(0.0))
                        + offset;
                    format!("v {:?} {:?} {:?}\n", p.x, p.y, p.z)
                }
                _ => format!("{line}\n"),
            }
        })
        .collect();
    let bundle = SceneBundle::from_memory("mesh.obj", [("mesh.obj".to_owned(), moved.into_bytes())]);
    match bundle.and_then(|bundle| MeshTriangles::from_bundle(&bundle)) {
        Ok(mesh) => mesh.positions,
        Err(error) => panic!("{name} moved by {offset}: {error}"),
    }
}

/// The triangle tests per ray of the default octree over `triangles` on `rays`.
fn tests_per_ray(triangles: &[[Vec3; 3]], rays: &[Ray]) -> f64 {
    let octree = Octree::build(triangles, OctreeParams::default());
    let mut scratch = RayScratch::new();
    for ray in rays {
        octree.nearest_robust(ray, f32::INFINITY, &mut scratch);
    }
    scratch.stats.triangle_tests as f64 / rays.len() as f64
}

/// An offset of about `size` on each axis, with non-round digits.
fn offset(size: f64) -> DVec3 {
    DVec3::new(1.2345678, -0.9876543, 0.5432198) * size
}

#[test]
fn meshes_moved_by_1e3_1e5_and_1e7_are_traced_exactly() {
    for size in [1e3, 1e5, 1e7] {
        let triangles = moved_model("cow", offset(size));
        let rays = random_rays(&triangles, 20_000, 21);
        let (hits, _) =
            assert_exact(&format!("cow moved by {size}"), &triangles, &rays, default_octree(TriangleTest::Watertight));
        assert!(hits > 2_000, "cow moved by {size}: only {hits} hits");
        // The seed's test, whose precision follows the coordinates, rejects most hits at 1e7 as within its error
        // of the ray's origin; what it does report is still what brute force reports.
        assert_exact(
            &format!("cow moved by {size} (Glassner)"),
            &triangles,
            &rays,
            default_octree(TriangleTest::Glassner),
        );
        let rays = primary_rays(&triangles, 96, 96);
        assert_exact(
            &format!("cow moved by {size}, primary rays"),
            &triangles,
            &rays,
            default_octree(TriangleTest::Watertight),
        );
    }
}

#[test]
fn a_mesh_moved_by_1e5_takes_as_many_triangle_tests_per_ray_as_at_the_origin() {
    // The teapot scaled to 60 units: at 1e5 one f32 step is 0.008, a small fraction of its triangles.
    let at_origin: Vec<[Vec3; 3]> = load_model("teapot").into_iter().map(|t| t.map(|p| p * 10.0)).collect();
    let moved_by = offset(1e5);
    let moved: Vec<[Vec3; 3]> = at_origin.iter().map(|t| t.map(|p| (p.as_dvec3() + moved_by).as_vec3())).collect();
    let shift = |rays: &[Ray]| -> Vec<Ray> {
        rays.iter().map(|ray| Ray::new((ray.origin.as_dvec3() + moved_by).as_vec3(), ray.direction)).collect()
    };
    for (kind, rays) in [("random", random_rays(&at_origin, 20_000, 22)), ("primary", primary_rays(&at_origin, 96, 96))]
    {
        let near = tests_per_ray(&at_origin, &rays);
        let far = tests_per_ray(&moved, &shift(&rays));
        println!("{kind} rays: {near:.2} triangle tests per ray at the origin, {far:.2} moved by 1e5");
        assert!(far <= 1.5 * near, "{kind} rays: {far} tests per ray moved by 1e5 against {near} at the origin");
    }
    let rays = shift(&random_rays(&at_origin, 5_000, 23));
    assert_exact("the teapot moved by 1e5", &moved, &rays, default_octree(TriangleTest::Watertight));
}

#[test]
fn a_small_mesh_beside_a_huge_triangle_is_traced_exactly_and_as_cheaply_as_alone() {
    let spot = load_model("spot");
    // A floor 2e5 across under the cow-sized spot, with a corner far off.
    let huge = [Vec3::new(-1e5, -0.8, -1e5), Vec3::new(1e5, -0.8, -1e5), Vec3::new(0.0, -0.8, 1.5e5)];
    let mut triangles = spot.clone();
    triangles.push(huge);
    let octree = Octree::build(&triangles, OctreeParams::default());
    assert!(
        octree.stats().depth_limit > 20,
        "the depth limit adapts to 2e5 against spot's triangles: {:?}",
        octree.stats()
    );
    let mut rays = random_rays(&spot, 20_000, 24);
    rays.extend(primary_rays(&spot, 64, 64));
    let (hits, beside) =
        assert_exact("spot beside a huge triangle", &triangles, &rays, default_octree(TriangleTest::Watertight));
    assert!(hits > 10_000, "{hits}");
    let alone = tests_per_ray(&spot, &rays);
    println!("{beside:.2} triangle tests per ray beside the huge triangle, {alone:.2} alone");
    assert!(beside <= 1.5 * alone + 1.0, "{beside} tests per ray beside the huge triangle, {alone} alone");
    let (_, _) = assert_exact(
        "spot beside a huge triangle (Glassner)",
        &triangles,
        &rays[..5_000],
        default_octree(TriangleTest::Glassner),
    );
}
