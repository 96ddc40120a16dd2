//! A mirror seen from the camera shows the mirrored scene: a camera looking into a perfect mirror (kr = 1, no
//! other term) must see exactly what it sees looking through an empty frame at the world mirrored in the
//! mirror's plane.

use crate::support::render::{black, camera, diffuse, light, quad, scene, settings, triangle};
use farm_core::render::Image;
use farm_core::scene::{Scene, Triangle};
use glam::Vec3;

const WIDTH: u32 = 64;
const HEIGHT: u32 = 48;

/// Objects on the camera's side of the mirror plane z = 0, but behind the camera (which looks towards -z), so
/// they can only be seen in the mirror. `flip` mirrors them into z < 0.
fn objects(flip: bool) -> Vec<Triangle> {
    let m = |v: Vec3| if flip { v * Vec3::new(1.0, 1.0, -1.0) } else { v };
    let mut triangles = vec![
        triangle([m(Vec3::new(-3.0, -1.8, 4.2)), m(Vec3::new(1.5, -1.2, 4.6)), m(Vec3::new(-1.2, 2.8, 4.0))], 1),
        triangle([m(Vec3::new(0.3, -0.5, 3.5)), m(Vec3::new(3.5, 0.2, 4.3)), m(Vec3::new(1.8, 3.0, 3.8))], 2),
    ];
    // A floor under both and a wall behind them, which fill the view and catch their shadows.
    triangles.extend(quad(
        m(Vec3::new(-20.0, -2.0, 3.0)),
        m(Vec3::new(20.0, -2.0, 3.0)),
        m(Vec3::new(20.0, -2.0, 9.0)),
        m(Vec3::new(-20.0, -2.0, 9.0)),
        3,
    ));
    triangles.extend(quad(
        m(Vec3::new(-20.0, -2.0, 9.0)),
        m(Vec3::new(20.0, -2.0, 9.0)),
        m(Vec3::new(20.0, 20.0, 9.0)),
        m(Vec3::new(-20.0, 20.0, 9.0)),
        3,
    ));
    triangles
}

fn world(with_mirror: bool) -> Scene {
    let flip = !with_mirror;
    let mut triangles = objects(flip);
    if with_mirror {
        // Far larger than the view, so every primary ray meets it.
        triangles.extend(quad(
            Vec3::new(-50.0, -50.0, 0.0),
            Vec3::new(50.0, -50.0, 0.0),
            Vec3::new(50.0, 50.0, 0.0),
            Vec3::new(-50.0, 50.0, 0.0),
            0,
        ));
    }
    let mirror = farm_core::scene::Material { kr: Vec3::ONE, ..black() };
    let mut render = settings(WIDTH, HEIGHT);
    render.ambient = Vec3::splat(0.15);
    render.background = Vec3::new(0.1, 0.2, 0.4);
    let light_position = Vec3::new(1.0, 3.0, if flip { -2.0 } else { 2.0 });
    scene(
        camera(Vec3::new(0.0, 0.3, 2.0), Vec3::new(0.2, 0.3, 0.0), 70.0),
        render,
        vec![light(light_position, 1.0)],
        vec![mirror, diffuse(Vec3::new(0.9, 0.2, 0.1)), diffuse(Vec3::new(0.1, 0.8, 0.3)), diffuse(Vec3::splat(0.7))],
        triangles,
    )
}

fn differs(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter().zip(b).any(|(x, y)| (x - y).abs() > 1e-4 * y.abs().max(1e-2))
}

#[test]
fn a_mirror_shows_the_mirrored_scene() {
    let in_mirror = crate::support::render::render(&world(true));
    let mirrored = crate::support::render::render(&world(false));
    // Most of the view is the mirrored objects, floor and wall, in light and in shadow; the background shows
    // only below the floor's near edge.
    let background = world(false).render.background.to_array();
    let count = |image: &Image, what: &dyn Fn(&[f32; 3]) -> bool| image.pixels().iter().filter(|p| what(p)).count();
    let background_pixels = count(&mirrored, &|p| *p == background);
    assert!(background_pixels < (WIDTH * HEIGHT / 4) as usize, "{background_pixels}");
    let shadowed = count(&mirrored, &|p| (p[0] - 0.7 * 0.15).abs() < 1e-6);
    assert!(shadowed > 50, "{shadowed} pixels of the wall or floor in shadow");
    let red = |p: &[f32; 3]| p[0] > 2.0 * p[1] && p[0] > 0.2;
    let green = |p: &[f32; 3]| p[1] > 2.0 * p[0] && p[1] > 0.2;
    for (name, what) in [("red", &red as &dyn Fn(&[f32; 3]) -> bool), ("green", &green)] {
        let pixels = count(&mirrored, what);
        assert!(pixels > 100, "{pixels} {name} pixels");
    }
    let mismatched: Vec<(u32, u32)> = (0..HEIGHT)
        .flat_map(|y| (0..WIDTH).map(move |x| (x, y)))
        .filter(|&(x, y)| match (in_mirror.pixel(x, y), mirrored.pixel(x, y)) {
            (Some(a), Some(b)) => differs(a, b),
            _ => true,
        })
        .collect();
    // A ray that grazes an object's edge may round to the other side after the bounce: allow a handful.
    assert!(
        mismatched.len() <= 6,
        "{} pixels differ, e.g. {:?}",
        mismatched.len(),
        &mismatched[..mismatched.len().min(10)]
    );
}
