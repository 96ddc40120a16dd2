//! No shadow acne far from the origin: a flat diffuse floor 1e5 away, under a light that sees all of it, has
//! no pixel in shadow. A fixed epsilon offset (1e-4, say) fails this, since at 1e5 one ulp is 0.0078.

use crate::support::render::{camera, diffuse, light, scene, settings, triangle};
use farm_core::scene::Scene;
use glam::Vec3;

const AMBIENT: f32 = 0.1;
const KD: f32 = 0.8;

/// A floor of `cells` x `cells` squares (two triangles each) 2000 units across, centred on `centre` with its
/// normal along +y, a light 500 above its centre and a camera looking down at it from the side.
fn floor_scene(centre: Vec3, cells: u32) -> Scene {
    let size = 2000.0;
    let step = size / cells as f32;
    let corner = |i: u32, j: u32| centre + Vec3::new(-size / 2.0 + i as f32 * step, 0.0, -size / 2.0 + j as f32 * step);
    let mut triangles = Vec::new();
    for i in 0..cells {
        for j in 0..cells {
            let (a, b, c, d) = (corner(i, j), corner(i + 1, j), corner(i + 1, j + 1), corner(i, j + 1));
            triangles.push(triangle([a, b, c], 0));
            triangles.push(triangle([a, c, d], 0));
        }
    }
    let mut render = settings(96, 72);
    render.ambient = Vec3::splat(AMBIENT);
    scene(
        camera(centre + Vec3::new(-700.0, 400.0, -900.0), centre + Vec3::new(100.0, 0.0, 100.0), 50.0),
        render,
        vec![light(centre + Vec3::new(0.0, 500.0, 0.0), 1.0)],
        vec![diffuse(Vec3::splat(KD))],
        triangles,
    )
}

/// Every pixel that shows the floor must be lit: above ambient by at least the weakest diffuse term on the
/// floor (the light is 500 above the centre, the floor's corners about 1414 away sideways).
fn assert_no_acne(centre: Vec3, cells: u32) {
    let scene = floor_scene(centre, cells);
    let image = crate::support::render::render(&scene);
    let ambient_only = KD * AMBIENT;
    let weakest = KD * 500.0 / (500.0f32 * 500.0 + 2.0 * 1000.0 * 1000.0).sqrt();
    let mut floor = 0;
    let mut shadowed = 0;
    for pixel in image.pixels() {
        if pixel[0] == 0.0 {
            continue; // background, beyond the floor
        }
        floor += 1;
        if pixel[0] < ambient_only + 0.9 * weakest {
            shadowed += 1;
        }
    }
    assert!(floor > 3000, "only {floor} floor pixels");
    assert_eq!(shadowed, 0, "{shadowed} of {floor} floor pixels in shadow at {centre}");
}

#[test]
fn no_acne_on_a_floor_1e5_from_the_origin() {
    assert_no_acne(Vec3::splat(1e5), 1);
    assert_no_acne(Vec3::splat(1e5), 16);
}

#[test]
fn no_acne_on_a_floor_through_y_0_far_along_x_and_z() {
    // The floor's own coordinate is 0, the others 1e5: offsetting by ulps of each coordinate alone would
    // move the origin by a hair while the triangle test errs by ulps of 1e5.
    assert_no_acne(Vec3::new(1e5, 0.0, -1e5), 1);
    assert_no_acne(Vec3::new(-1e5, 0.0, 1e5), 16);
}

#[test]
fn no_acne_near_the_origin() {
    assert_no_acne(Vec3::ZERO, 1);
    assert_no_acne(Vec3::new(0.0, 1e-3, 0.0), 16);
}
