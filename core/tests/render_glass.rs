//! The weights of the reflected and refracted rays at one glass surface, seen by a single-pixel camera whose
//! one ray meets it at a chosen angle, against the background alone (no lights, no ambient), so the pixel is
//! `(weight_r + weight_t) * background` and the ray counts show which rays were traced.

use crate::support::render::{black, quad, scene, settings};
use farm_core::render::{render_tile, PreparedScene, Tile, TilePixels};
use farm_core::scene::{Camera, Material};
use glam::Vec3;

const KR: f32 = 0.25;
const KT: f32 = 0.5;
const BACKGROUND: Vec3 = Vec3::new(0.2, 0.4, 0.8);

/// The pixel and the ray counts for a ray hitting the plane y = 0 at `degrees` from its normal. `entering`
/// winds the plane so its geometric normal faces the ray (entering glass, eta = 1 / 1.5); otherwise the ray is
/// leaving the glass (eta = 1.5).
fn shoot(degrees: f32, entering: bool, fresnel: bool, max_depth: u32) -> TilePixels {
    let (a, b, c, d) = (
        Vec3::new(-100.0, 0.0, -100.0),
        Vec3::new(-100.0, 0.0, 100.0),
        Vec3::new(100.0, 0.0, 100.0),
        Vec3::new(100.0, 0.0, -100.0),
    );
    // Counter-clockwise seen from above (normal +y) when entering.
    let triangles = if entering { quad(a, b, c, d, 0) } else { quad(a, d, c, b, 0) }.to_vec();
    let glass = Material { kr: Vec3::splat(KR), kt: Vec3::splat(KT), fresnel, ..black() };
    let mut render = settings(1, 1);
    render.background = BACKGROUND;
    render.max_depth = max_depth;
    // With a 1x1 image the only ray goes through the image centre: straight along the view direction.
    let radians = degrees.to_radians();
    let camera = Camera {
        eye: Vec3::new(0.0, 1.0, 0.0),
        look_at: Vec3::new(radians.tan(), 0.0, 0.0),
        up: Vec3::Z,
        fov_y_degrees: 30.0,
    };
    let scene = scene(camera, render, Vec::new(), vec![glass], triangles);
    let render = scene.render;
    let prepared = PreparedScene::prepare(scene);
    let tile = Tile { x: 0, y: 0, width: 1, height: 1 };
    match render_tile(&prepared, &render, tile) {
        Ok(pixels) => pixels,
        Err(error) => panic!("{error}"),
    }
}

/// The unpolarised Fresnel reflectance, written out independently of the renderer, in f64.
fn reflectance(degrees: f32, eta: f64) -> f64 {
    let cos_i = f64::from(degrees).to_radians().cos();
    let sin_t2 = eta * eta * (1.0 - cos_i * cos_i);
    if sin_t2 >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin_t2).sqrt();
    let s = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let p = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    (s * s + p * p) / 2.0
}

fn assert_pixel(result: &TilePixels, weight: f64, what: &str) {
    let pixel = Vec3::from_array(result.pixels[0]);
    let expected = BACKGROUND * weight as f32;
    assert!((pixel - expected).abs().max_element() < 1e-5, "{what}: {pixel}, expected {expected}");
}

#[test]
fn without_fresnel_the_weights_are_kr_and_kt() {
    for (degrees, entering) in [(20.0, true), (60.0, true), (20.0, false)] {
        let result = shoot(degrees, entering, false, 1);
        assert_pixel(&result, f64::from(KR + KT), "kr + kt");
        assert_eq!((result.rays.reflected, result.rays.refracted), (1, 1), "{degrees}");
    }
}

#[test]
fn under_total_internal_reflection_kt_joins_the_reflection() {
    // Leaving glass at 60 degrees, past the critical angle of 41.8: no refracted ray.
    let result = shoot(60.0, false, false, 1);
    assert_pixel(&result, f64::from(KR + KT), "TIR without Fresnel");
    assert_eq!((result.rays.reflected, result.rays.refracted), (1, 0));
}

#[test]
fn with_fresnel_the_weights_are_kr_r_and_kt_one_minus_r() {
    for (degrees, entering) in [(0.0, true), (20.0, true), (60.0, true), (85.0, true), (20.0, false)] {
        let eta = if entering { 1.0 / 1.5 } else { 1.5 };
        let r = reflectance(degrees, eta);
        let result = shoot(degrees, entering, true, 1);
        let weight = f64::from(KR) * r + f64::from(KT) * (1.0 - r);
        assert_pixel(&result, weight, &format!("{degrees} degrees, entering {entering}"));
        assert_eq!((result.rays.reflected, result.rays.refracted), (1, 1));
    }
    // Total internal reflection: R = 1, so only kr R = kr remains.
    let result = shoot(60.0, false, true, 1);
    assert_pixel(&result, f64::from(KR), "TIR with Fresnel");
    assert_eq!((result.rays.reflected, result.rays.refracted), (1, 0));
}

#[test]
fn at_max_depth_no_secondary_ray_is_traced() {
    let result = shoot(20.0, true, true, 0);
    assert_pixel(&result, 0.0, "depth 0");
    assert_eq!(result.rays.total(), 1);
}
