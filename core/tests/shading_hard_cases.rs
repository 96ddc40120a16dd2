//! Inputs at the edges of the shading model: unusable vertex normals, grazing incidence on glass, a huge
//! Phong exponent, a camera inside a glass object. None may give a NaN, an infinity or a negative pixel, and
//! where the answer is defined it must be the defined one.

use crate::support::render::{all_finite, black, camera, cuboid, diffuse, light, quad, scene, settings};
use farm_core::scene::{Material, Scene, Triangle};
use farm_core::shading::directions::refract;
use farm_core::shading::fresnel::dielectric;
use glam::Vec3;

/// A glass material: kr = kt = 1, so with Fresnel it splits light without creating any.
fn glass(fresnel: bool) -> Material {
    Material { ks: Vec3::splat(0.5), ns: 50.0, kr: Vec3::ONE, kt: Vec3::ONE, ior: 1.5, fresnel, ..black() }
}

/// A shiny, slightly mirroring, slightly transparent floor quad (every shading term in play), seen from above
/// at an angle, lit from above, with the given vertex normals on all its corners.
fn floor_with_normals(normals: Option<[Vec3; 3]>) -> Scene {
    let material = Material {
        ks: Vec3::splat(0.4),
        ns: 30.0,
        kr: Vec3::splat(0.2),
        kt: Vec3::splat(0.2),
        ..diffuse(Vec3::new(0.6, 0.5, 0.4))
    };
    let mut triangles: Vec<Triangle> = quad(
        Vec3::new(-2.0, 0.0, -2.0),
        Vec3::new(-2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, -2.0),
        0,
    )
    .to_vec();
    for triangle in &mut triangles {
        triangle.normals = normals;
    }
    let mut render = settings(32, 24);
    render.ambient = Vec3::splat(0.1);
    render.background = Vec3::new(0.3, 0.3, 0.5);
    scene(
        camera(Vec3::new(0.5, 2.0, 3.0), Vec3::ZERO, 60.0),
        render,
        vec![light(Vec3::new(-1.0, 3.0, 1.0), 1.0)],
        vec![material],
        triangles,
    )
}

fn same(a: &farm_core::render::Image, b: &farm_core::render::Image, tolerance: f32) -> bool {
    a.pixels().iter().flatten().zip(b.pixels().iter().flatten()).all(|(x, y)| (x - y).abs() <= tolerance)
}

#[test]
fn unusable_vertex_normals_fall_back_to_the_geometric_normal() {
    let flat = crate::support::render::render(&floor_with_normals(None));
    assert!(all_finite(&flat));
    let nan = Vec3::new(f32::NAN, 0.0, 1.0);
    for (what, normals) in
        [("zero", [Vec3::ZERO; 3]), ("NaN", [nan; 3]), ("infinite", [Vec3::new(0.0, f32::INFINITY, 0.0); 3])]
    {
        let image = crate::support::render::render(&floor_with_normals(Some(normals)));
        assert!(all_finite(&image), "{what} normals");
        assert!(same(&image, &flat, 0.0), "{what} normals");
    }
}

#[test]
fn vertex_normals_on_the_other_side_are_flipped_to_the_viewer() {
    // Pointing down, away from the camera and the light: shading must still be that of the upward normal.
    let flat = crate::support::render::render(&floor_with_normals(None));
    let down = crate::support::render::render(&floor_with_normals(Some([-Vec3::Y; 3])));
    assert!(all_finite(&down));
    assert!(same(&down, &flat, 1e-6));
}

#[test]
fn vertex_normals_that_cancel_or_mix_give_finite_pixels() {
    for normals in [
        // Opposite corners cancel along an edge: the interpolated normal is zero there.
        [Vec3::Y, -Vec3::Y, Vec3::Y],
        // One good, one zero, one NaN.
        [Vec3::Y, Vec3::ZERO, Vec3::new(f32::NAN, 1.0, 0.0)],
        // Nearly tangent to the surface.
        [Vec3::new(1.0, 1e-6, 0.0).normalize(); 3],
    ] {
        let image = crate::support::render::render(&floor_with_normals(Some(normals)));
        assert!(all_finite(&image), "{normals:?}");
    }
}

#[test]
fn a_huge_phong_exponent_gives_no_nan() {
    let mut scene = floor_with_normals(None);
    scene.materials[0].ks = Vec3::ONE;
    // Not above what all terms at their largest could give.
    let bound = 0.6 * 0.1 + 0.6 + 1.0 + 0.2 * 2.0 + 0.2 * 2.0;
    // 1e6, and exponents that are not integers, for which a negative R.V would give NaN if not clamped.
    for ns in [1e6, 999_999.5, 30.5] {
        scene.materials[0].ns = ns;
        let image = crate::support::render::render(&scene);
        assert!(all_finite(&image), "ns {ns}");
        assert!(image.pixels().iter().flatten().all(|v| *v <= bound), "ns {ns}");
    }
    // So sharp that the highlight covers (nearly) no pixel: the image is that without a highlight.
    scene.materials[0].ns = 999_999.5;
    let sharp = crate::support::render::render(&scene);
    scene.materials[0].ks = Vec3::ZERO;
    let dull = crate::support::render::render(&scene);
    let differing = sharp
        .pixels()
        .iter()
        .zip(dull.pixels())
        .filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| (x - y).abs() > 1e-3))
        .count();
    assert!(differing <= 2, "{differing} pixels differ");
    scene.materials[0].ks = Vec3::ONE;
    // An exponent of 0 is a constant highlight, not a NaN (0^0 = 1).
    scene.materials[0].ns = 0.0;
    assert!(all_finite(&crate::support::render::render(&scene)));
}

#[test]
fn grazing_incidence_on_glass_is_finite() {
    // The formulas themselves at and near 90 degrees.
    for cos_i in [0.0, 1e-12, 1e-7, 1e-4] {
        for eta in [1.0 / 1.5, 1.5] {
            let r = dielectric(cos_i, eta).unpolarized();
            assert!((0.0..=1.0).contains(&r), "cos {cos_i}, eta {eta}: R = {r}");
            let sin_i = (1.0 - cos_i * cos_i).sqrt();
            let incident = Vec3::new(sin_i, -cos_i, 0.0);
            if let Some(t) = refract(incident, Vec3::Y, eta) {
                assert!(t.is_finite() && (t.length() - 1.0).abs() < 1e-5);
            }
        }
    }
    // A glass box seen with its top face exactly edge-on, and a thin slab seen at a very low angle.
    for eye in [Vec3::new(0.3, 1.0, 4.0), Vec3::new(0.0, 1.001, 6.0)] {
        for fresnel in [false, true] {
            let mut render = settings(40, 30);
            render.background = Vec3::new(0.8, 0.9, 1.0);
            let triangles = cuboid(Vec3::new(-1.0, 0.95, -1.0), Vec3::new(1.0, 1.0, 1.0), 0)
                .into_iter()
                .chain(cuboid(Vec3::new(-1.5, -1.0, -3.0), Vec3::new(1.5, 1.0, -2.0), 0))
                .collect();
            let scene = scene(
                camera(eye, Vec3::new(0.0, 1.0, 0.0), 40.0),
                render,
                vec![light(Vec3::new(0.0, 5.0, 2.0), 1.0)],
                vec![glass(fresnel)],
                triangles,
            );
            assert!(all_finite(&crate::support::render::render(&scene)), "eye {eye}");
        }
    }
}

/// A closed glass box around the camera, inside a diffuse room with a light.
fn inside_glass(fresnel: bool, max_depth: u32) -> Scene {
    let mut render = settings(32, 24);
    render.max_depth = max_depth;
    render.ambient = Vec3::splat(0.1);
    render.background = Vec3::new(0.2, 0.3, 0.4);
    let mut triangles = cuboid(Vec3::splat(-1.0), Vec3::splat(1.0), 0);
    triangles.extend(cuboid(Vec3::new(-4.0, -4.0, -8.0), Vec3::new(4.0, -3.0, 4.0), 1));
    scene(
        camera(Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.5, -0.4, -2.0), 90.0),
        render,
        vec![light(Vec3::new(1.0, 0.5, 0.0), 1.0)],
        vec![glass(fresnel), diffuse(Vec3::splat(0.7))],
        triangles,
    )
}

#[test]
fn a_camera_inside_glass_sees_finite_pixels() {
    for fresnel in [false, true] {
        for max_depth in [0, 5, 12] {
            let image = crate::support::render::render(&inside_glass(fresnel, max_depth));
            assert!(all_finite(&image), "fresnel {fresnel}, depth {max_depth}");
        }
    }
}

#[test]
fn fresnel_glass_creates_no_energy() {
    // No lights, no ambient, a white background: every pixel is a weighted sum of background rays whose
    // weights, with Fresnel and kr = kt = 1, add up to at most 1 at every hit.
    let mut scene = inside_glass(true, 8);
    scene.lights.clear();
    scene.materials[0].ks = Vec3::ZERO;
    scene.render.ambient = Vec3::ZERO;
    scene.render.background = Vec3::ONE;
    scene.render.camera.eye = Vec3::new(0.3, 0.2, 6.0);
    scene.render.camera.look_at = Vec3::ZERO;
    scene.render.camera.fov_y_degrees = 30.0;
    let image = crate::support::render::render(&scene);
    let brightest = image.pixels().iter().flatten().fold(0.0f32, |a, &b| a.max(b));
    assert!(brightest <= 1.0 + 1e-5, "{brightest}");
    // And the glass is in view: some light is lost to the depth limit and to the diffuse floor.
    assert!(image.pixels().iter().flatten().any(|v| *v < 0.99));
}
