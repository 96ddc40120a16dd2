//! The default scene's caustics: the pass finds them (the glass ball's, the mirror's), and a render with them
//! differs from one with `caustics = "off"` where the glass ball focuses the light, on the floor just in front
//! of it, and on the ceiling where the mirror block's top reflects the light.

use farm_core::caustics::PassOutcome;
use farm_core::geometry::Ray;
use farm_core::octree::RayScratch;
use farm_core::render::{default_scene, render_tile, Image, PreparedScene, PrimaryRays, Tile};
use farm_core::scene::{CausticsMode, RenderSettings};
use farm_core::shading::normal::SurfaceNormals;
use glam::Vec3;

/// Where the light through the ball's centre meets the floor: the middle of its caustic (world coordinates).
const BALL_CAUSTIC: Vec3 = Vec3::new(448.3, 0.0, 108.0);

/// A world point in the prepared scene's coordinates, which are relative to its anchor (the eye).
fn local(prepared: &PreparedScene, world: Vec3) -> Vec3 {
    (world.as_dvec3() - prepared.anchor()).as_vec3()
}

/// The caustic irradiance (red channel) at a point of a surface, seen from the side `towards` points to.
fn caustic_at(prepared: &PreparedScene, point: Vec3, towards: Vec3) -> f32 {
    let mut scratch = RayScratch::new();
    let ray = Ray::new(point + towards, -towards.normalize());
    let Some(hit) = prepared.octree().nearest_robust(&ray, f32::INFINITY, &mut scratch) else { panic!("no hit") };
    let Some(triangle) = prepared.scene().triangles.get(hit.triangle as usize) else { panic!("no triangle") };
    let front = SurfaceNormals::at(triangle, hit.u, hit.v, ray.direction).front;
    prepared.caustics().irradiance(hit.triangle, hit.u.into(), hit.v.into(), front).x
}

/// The whole image as one tile.
fn render(prepared: &PreparedScene, settings: &RenderSettings) -> Image {
    let tile = Tile { x: 0, y: 0, width: settings.width, height: settings.height };
    match render_tile(prepared, settings, tile).map(|pixels| Image::from_tiles(tile.width, tile.height, [&pixels])) {
        Ok(Ok(image)) => image,
        _ => panic!("rendering failed"),
    }
}

#[test]
fn the_default_scene_has_caustics_and_they_show_under_the_glass_ball() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    assert_eq!(scene.render.caustics, CausticsMode::Auto);
    let prepared = PreparedScene::prepare(scene);
    let stats = *prepared.caustics().stats();
    println!("{stats:#?}");
    assert_eq!(stats.outcome, PassOutcome::Traced);
    assert!(!prepared.caustics().is_empty() && stats.caustic_triangles > 1000);
    assert!(stats.lost_fraction() < 0.02, "lost {}", stats.lost_fraction());

    // The ball focuses the light behind it into a spot many times brighter than the direct light (at most
    // `intensity` = 1 with no falloff); the mirror's top lights the ceiling above it, which the light itself
    // barely reaches (it hangs just under it): 0.9 of the light mirrored at y = 120, (210 / 428)^2 of its
    // intensity there, against a direct term of a few hundredths.
    let focused = caustic_at(&prepared, local(&prepared, BALL_CAUSTIC), Vec3::Y);
    let ceiling = caustic_at(&prepared, local(&prepared, Vec3::new(420.0, 548.8, 380.0)), Vec3::NEG_Y);
    println!("ball's caustic {focused}, mirror's on the ceiling {ceiling}");
    assert!(focused > 2.0, "{focused}");
    assert!(ceiling > 0.15, "{ceiling}");

    // Rendered with and without caustics: the pixels that see the floor near the ball's caustic differ.
    let mut settings = prepared.scene().render;
    (settings.width, settings.height, settings.spp) = (160, 120, 1);
    let with = render(&prepared, &settings);
    let without = render(&prepared, &RenderSettings { caustics: CausticsMode::Off, ..settings });
    let camera = PrimaryRays::new(&settings.camera, settings.width, settings.height);
    let mut scratch = RayScratch::new();
    let mut near = 0;
    let mut brighter = 0;
    for y in 0..settings.height {
        for x in 0..settings.width {
            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
            let Some(hit) = prepared.octree().nearest_robust(&ray, f32::INFINITY, &mut scratch) else { continue };
            if (ray.at(hit.t) - local(&prepared, BALL_CAUSTIC)).length() > 20.0 {
                continue;
            }
            near += 1;
            if let (Some(a), Some(b)) = (with.pixel(x, y), without.pixel(x, y)) {
                brighter += usize::from(a[0] > b[0] + 0.5);
            }
        }
    }
    println!("{near} pixels see the floor near the ball's caustic, {brighter} of them much brighter with caustics");
    assert!(near > 0 && brighter > 0);
    assert_ne!(with, without);
}
