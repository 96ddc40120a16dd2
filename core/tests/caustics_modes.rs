//! What the caustic pass traces and when, and how the shader finds what it left:
//! - `caustics = "off"` traces nothing; `"auto"` traces nothing when no light reaches a mirror's front or either
//!   side of a glass triangle;
//! - the lookup on a receiver holding thousands of caustic triangles finds exactly the ones covering a point;
//! - a caustic shows only on the side of a receiver the light arrives on, and it shows in a mirror too.

use crate::support::caustics::{caustic_at, diffuse, floor, glass, mirror, params, scene, settings, wall_mirror};
use farm_core::caustics::{CausticParams, IrradianceMode, PassOutcome};
use farm_core::render::{render_tile, PreparedScene, Tile};
use farm_core::scene::{Camera, CausticsMode, Scene};
use glam::{DVec2, Vec3};

/// The flux check's mirror (facing +x) over the floor, with the light at `light`.
fn mirror_scene(light: Vec3) -> Scene {
    let mut triangles = wall_mirror(0.9, 40, 18, 0);
    triangles.extend(floor(-1.0, 8.0, -10.0, 10.0, 1));
    scene(light, vec![mirror(), diffuse()], triangles)
}

#[test]
fn off_traces_nothing() {
    let mut scene = mirror_scene(Vec3::new(0.0, 0.0, 1.0));
    scene.render.caustics = CausticsMode::Off;
    let prepared = PreparedScene::prepare(scene);
    assert!(prepared.caustics().is_empty());
    assert_eq!(prepared.caustics().stats().outcome, PassOutcome::Off);
}

#[test]
fn auto_traces_nothing_when_no_light_reaches_a_specular_side() {
    // Behind the mirror: a mirror reflects from its front only.
    let prepared = PreparedScene::prepare(mirror_scene(Vec3::new(-3.0, 0.0, 1.0)));
    assert!(prepared.caustics().is_empty());
    assert_eq!(prepared.caustics().stats().outcome, PassOutcome::NothingReachable);
    assert_eq!(prepared.caustics().stats().beams, 0);

    // The same triangles as glass are reached from behind too.
    let mut scene = mirror_scene(Vec3::new(-3.0, 0.0, 1.0));
    scene.materials[0] = glass(true);
    let prepared = PreparedScene::prepare(scene);
    assert_eq!(prepared.caustics().stats().outcome, PassOutcome::Traced);
    assert!(!prepared.caustics().is_empty());
}

#[test]
fn the_lookup_finds_exactly_the_caustic_triangles_covering_a_point() {
    let prepared =
        PreparedScene::prepare_with(mirror_scene(Vec3::new(0.0, 0.0, 1.0)), &params(IrradianceMode::Interpolated, 4));
    let caustics = prepared.caustics();
    // The floor's two triangles are the scene's last two.
    let receiver = prepared.scene().triangles.len() as u32 - 1;
    let held = caustics.on_receiver(receiver);
    assert!(held.len() > 500, "{} caustic triangles on the floor triangle", held.len());
    let mut covered = 0;
    for i in 0..4000_u32 {
        // A low-discrepancy spread of points over the triangle's (u, v).
        let (u, v) = ((f64::from(i) * 0.618_034) % 1.0, (f64::from(i) * 0.754_878) % 1.0);
        let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
        let p = DVec2::new(u, v);
        let mut expected = 0.0;
        for triangle in held {
            let [a, b, c] = triangle.corners.map(|corner| {
                let [x, y] = caustics.barycentrics(receiver, corner).unwrap_or_else(|| panic!("no entry"));
                DVec2::new(x, y)
            });
            let area = (b - a).perp_dot(c - a);
            let w = [(c - b).perp_dot(p - b) / area, (a - c).perp_dot(p - c) / area, (b - a).perp_dot(p - a) / area];
            if w.iter().all(|w| *w > 1e-6) {
                expected += (0..3).map(|k| w[k] * f64::from(triangle.irradiance[k][0])).sum::<f64>();
            }
        }
        let found = f64::from(caustics.irradiance(receiver, u, v, true).x);
        covered += usize::from(expected > 0.0);
        assert!((found - expected).abs() <= 1e-4 * expected.max(1.0), "({u}, {v}): {found}, expected {expected}");
    }
    assert!(covered > 1000);
}

#[test]
fn a_caustic_shows_on_the_lit_side_only_and_in_a_mirror() {
    let prepared = PreparedScene::prepare_with(mirror_scene(Vec3::new(0.0, 0.0, 1.0)), &CausticParams::default());
    let above = caustic_at(&prepared, Vec3::new(1.0, 0.0, 0.0), Vec3::Z);
    let below = caustic_at(&prepared, Vec3::new(1.0, 0.0, 0.0), Vec3::NEG_Z);
    assert!(above > 0.2 && below == 0.0, "{above} above, {below} below");

    // A camera that sees only a second mirror, which shows the floor around (2, 0): what it sees brightens with
    // the caustic, so caustics reach surfaces seen through reflected rays.
    let mut scene = mirror_scene(Vec3::new(0.0, 0.0, 1.0));
    let second = scene.materials.len() as u32;
    scene.materials.push(mirror());
    // The square [1, 3] x [-1, 1] at z = 3, facing down.
    let corner = Vec3::new(1.0, -1.0, 3.0);
    scene.triangles.extend(crate::support::caustics::grid(
        corner,
        Vec3::new(0.0, 2.0, 0.0),
        Vec3::new(2.0, 0.0, 0.0),
        1,
        1,
        second,
    ));
    scene.render = settings();
    scene.render.camera =
        Camera { eye: Vec3::new(2.0, 0.0, 1.5), look_at: Vec3::new(2.0, 0.0, 3.0), up: Vec3::X, fov_y_degrees: 20.0 };
    scene.render.width = 8;
    scene.render.height = 8;
    let with = PreparedScene::prepare(scene.clone());
    let tile = Tile { x: 0, y: 0, width: 8, height: 8 };
    let lit = |prepared: &PreparedScene, caustics: CausticsMode| {
        let settings = farm_core::scene::RenderSettings { caustics, ..prepared.scene().render };
        match render_tile(prepared, &settings, tile) {
            Ok(pixels) => pixels.pixels.iter().map(|p| p[0]).sum::<f32>(),
            Err(error) => panic!("{error}"),
        }
    };
    let (on, off) = (lit(&with, CausticsMode::Auto), lit(&with, CausticsMode::Off));
    println!("seen in the mirror: {on} with caustics, {off} without");
    assert!(on > off + 1.0, "{on}, {off}");
}
