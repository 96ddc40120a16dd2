//! One triangle under one point light: every pixel against the shading formula evaluated independently, in
//! `f64`, from the camera model's definition (row 0 at the top, pixel centres at `x + 0.5`).

use crate::support::render::{camera, scene, settings, triangle};
use farm_core::render::Image;
use farm_core::scene::{Falloff, Material, PointLight, Scene};
use glam::{DVec3, Vec3};

const WIDTH: u32 = 48;
const HEIGHT: u32 = 36;
/// Pixels whose centre is this close (in barycentrics) to an edge are skipped: `f32` and `f64` may disagree on
/// which side of the edge they are.
const EDGE: f64 = 1e-3;

fn material() -> Material {
    Material {
        name: "plastic".into(),
        ka: Vec3::new(0.2, 0.3, 0.1),
        kd: Vec3::new(0.6, 0.5, 0.4),
        ks: Vec3::new(0.3, 0.35, 0.4),
        ns: 20.0,
        kr: Vec3::ZERO,
        kt: Vec3::ZERO,
        ior: 1.5,
        fresnel: false,
    }
}

/// The corners: not symmetric, tilted against the view, so a mirrored or flipped image cannot match.
fn corners() -> [Vec3; 3] {
    [Vec3::new(-1.4, -1.0, -0.3), Vec3::new(1.2, -0.8, 0.2), Vec3::new(-0.2, 1.3, 0.0)]
}

fn test_scene(falloff: Falloff, normals: Option<[Vec3; 3]>, lights: Vec<PointLight>) -> Scene {
    let mut render = settings(WIDTH, HEIGHT);
    render.ambient = Vec3::new(0.1, 0.2, 0.3);
    render.background = Vec3::new(0.05, 0.1, 0.15);
    render.falloff = falloff;
    let mut triangle = triangle(corners(), 0);
    triangle.normals = normals;
    scene(
        camera(Vec3::new(0.3, 0.2, 3.0), Vec3::new(0.0, 0.1, 0.0), 45.0),
        render,
        lights,
        vec![material()],
        vec![triangle],
    )
}

fn d(v: Vec3) -> DVec3 {
    v.as_dvec3()
}

/// The formula at pixel `(x, y)`, or `None` if the pixel centre is too close to an edge to be sure.
fn expected(scene: &Scene, x: u32, y: u32) -> Option<DVec3> {
    let cam = &scene.render.camera;
    let (w, h) = (f64::from(WIDTH), f64::from(HEIGHT));
    let forward = (d(cam.look_at) - d(cam.eye)).normalize();
    let right = forward.cross(d(cam.up)).normalize();
    let up = right.cross(forward);
    let tan_half = (f64::from(cam.fov_y_degrees).to_radians() / 2.0).tan();
    let (px, py) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
    let direction =
        (forward + right * ((2.0 * px / w - 1.0) * (w / h) * tan_half) + up * ((1.0 - 2.0 * py / h) * tan_half))
            .normalize();
    let eye = d(cam.eye);
    let render = &scene.render;
    let background = d(render.background);

    // Moeller-Trumbore in f64.
    let triangle = &scene.triangles[0];
    let [a, b, c] = triangle.positions.map(d);
    let (e1, e2) = (b - a, c - a);
    let p = direction.cross(e2);
    let det = e1.dot(p);
    let s = eye - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = direction.dot(q) / det;
    let t = e2.dot(q) / det;
    let w0 = 1.0 - u - v;
    let margin = u.min(v).min(w0);
    if margin.abs() < EDGE {
        return None;
    }
    if margin < 0.0 || t <= 0.0 {
        return Some(background);
    }
    let point = eye + direction * t;
    let view = -direction;
    let mut geometric = e1.cross(e2).normalize();
    if geometric.dot(view) < 0.0 {
        geometric = -geometric;
    }
    let n = match triangle.normals {
        Some([n0, n1, n2]) => {
            let n = (d(n0) * w0 + d(n1) * u + d(n2) * v).normalize();
            if n.dot(geometric) < 0.0 {
                -n
            } else {
                n
            }
        }
        None => geometric,
    };
    let m = &scene.materials[0];
    let mut colour = d(m.ka) * d(render.ambient);
    for light in &scene.lights {
        let to_light = d(light.position) - point;
        let distance = to_light.length();
        let l = to_light / distance;
        if geometric.dot(l) <= 0.0 {
            continue;
        }
        let mut intensity = d(light.color) * f64::from(light.intensity);
        if render.falloff == Falloff::InverseSquare {
            intensity /= distance * distance;
        }
        let r = n * (2.0 * n.dot(l)) - l;
        let diffuse = d(m.kd) * n.dot(l).max(0.0);
        let specular = d(m.ks) * r.dot(view).max(0.0).powf(f64::from(m.ns));
        colour += (diffuse + specular) * intensity;
    }
    Some(colour)
}

/// Checks every pixel; returns how many were on the triangle.
fn check(scene: &Scene, image: &Image) -> usize {
    let mut on_triangle = 0;
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let Some(want) = expected(scene, x, y) else {
                continue;
            };
            let got = image.pixel(x, y).map(|p| Vec3::from_array(p).as_dvec3());
            let Some(got) = got else { panic!("pixel ({x}, {y}) missing") };
            if want != d(scene.render.background) {
                on_triangle += 1;
            }
            for channel in 0..3 {
                let error = (got[channel] - want[channel]).abs();
                assert!(
                    error <= 1e-5 * want[channel].abs().max(1e-3),
                    "pixel ({x}, {y}) channel {channel}: rendered {got}, formula {want}"
                );
            }
        }
    }
    on_triangle
}

fn lights() -> Vec<PointLight> {
    vec![
        PointLight { position: Vec3::new(0.8, 1.5, 2.5), color: Vec3::new(1.0, 0.9, 0.8), intensity: 1.3 },
        // Behind the triangle as the camera sees it: must add nothing.
        PointLight { position: Vec3::new(-0.5, 0.0, -3.0), color: Vec3::ONE, intensity: 5.0 },
    ]
}

#[test]
fn every_pixel_matches_the_formula_without_falloff() {
    let scene = test_scene(Falloff::None, None, lights());
    let image = crate::support::render::render(&scene);
    let on_triangle = check(&scene, &image);
    assert!(on_triangle > 400, "only {on_triangle} pixels on the triangle");
}

#[test]
fn every_pixel_matches_the_formula_with_inverse_square_falloff() {
    let mut lights = lights();
    lights[0].intensity = 9.0;
    let scene = test_scene(Falloff::InverseSquare, None, lights);
    let image = crate::support::render::render(&scene);
    assert!(check(&scene, &image) > 400);
}

#[test]
fn smooth_normals_are_interpolated_with_u_for_the_second_corner() {
    // Three clearly different normals, so swapping the barycentric weights changes every pixel.
    let normals = [
        Vec3::new(0.5, 0.0, 1.0).normalize(),
        Vec3::new(-0.3, 0.6, 1.0).normalize(),
        Vec3::new(0.0, -0.7, 1.0).normalize(),
    ];
    let scene = test_scene(Falloff::None, Some(normals), lights());
    let image = crate::support::render::render(&scene);
    assert!(check(&scene, &image) > 400);
}
