//! What the render and shading tests share: scenes built in code (no files), and rendering them whole.

use farm_core::render::{render_tile, Image, PreparedScene, Tile};
use farm_core::scene::{
    Camera, CausticsMode, Falloff, Material, PointLight, RenderSettings, Sampling, Scene, ToneMap, Triangle,
};
use glam::Vec3;

pub use super::{black, triangle};

/// Render settings with every term visible: no ambient or background unless a test sets them.
pub fn settings(width: u32, height: u32) -> RenderSettings {
    RenderSettings {
        camera: camera(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, 40.0),
        width,
        height,
        spp: 1,
        sampling: Sampling::Grid,
        max_depth: 5,
        ambient: Vec3::ZERO,
        background: Vec3::ZERO,
        falloff: Falloff::None,
        caustics: CausticsMode::Off,
        caustic_quality: Default::default(),
        exposure: 0.0,
        tone_map: ToneMap::None,
    }
}

/// A camera at `eye` looking at `look_at`, y up.
pub fn camera(eye: Vec3, look_at: Vec3, fov_y_degrees: f32) -> Camera {
    Camera { eye, look_at, up: Vec3::Y, fov_y_degrees }
}

/// A white point light of the given intensity.
pub fn light(position: Vec3, intensity: f32) -> PointLight {
    PointLight { position, color: Vec3::ONE, intensity }
}

/// A diffuse material of colour `kd`, with the same ambient reflectance.
pub fn diffuse(kd: Vec3) -> Material {
    Material { ka: kd, kd, ..black() }
}

/// The quad `a b c d` (in order around it) as two triangles sharing the diagonal `a c`.
pub fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3, material: u32) -> [Triangle; 2] {
    [triangle([a, b, c], material), triangle([a, c, d], material)]
}

/// An axis-aligned box between `min` and `max`, 12 triangles wound counter-clockwise seen from outside.
pub fn cuboid(min: Vec3, max: Vec3, material: u32) -> Vec<Triangle> {
    let corner = |x: bool, y: bool, z: bool| {
        Vec3::new(if x { max.x } else { min.x }, if y { max.y } else { min.y }, if z { max.z } else { min.z })
    };
    let (f, t) = (false, true);
    let faces = [
        // -x, +x, -y, +y, -z, +z, each counter-clockwise seen from outside.
        [corner(f, f, f), corner(f, f, t), corner(f, t, t), corner(f, t, f)],
        [corner(t, f, f), corner(t, t, f), corner(t, t, t), corner(t, f, t)],
        [corner(f, f, f), corner(t, f, f), corner(t, f, t), corner(f, f, t)],
        [corner(f, t, f), corner(f, t, t), corner(t, t, t), corner(t, t, f)],
        [corner(f, f, f), corner(f, t, f), corner(t, t, f), corner(t, f, f)],
        [corner(f, f, t), corner(t, f, t), corner(t, t, t), corner(f, t, t)],
    ];
    faces.iter().flat_map(|[a, b, c, d]| quad(*a, *b, *c, *d, material)).collect()
}

/// A scene from parts, with no warnings.
pub fn scene(
    camera: Camera,
    render: RenderSettings,
    lights: Vec<PointLight>,
    materials: Vec<Material>,
    triangles: Vec<Triangle>,
) -> Scene {
    let render = RenderSettings { camera, ..render };
    Scene { anchor: glam::DVec3::ZERO, render, lights, materials, triangles, warnings: Vec::new() }
}

/// The whole image of a scene with its own settings, as one tile.
pub fn render(scene: &Scene) -> Image {
    let settings = scene.render;
    let prepared = PreparedScene::prepare(scene.clone());
    let tile = Tile { x: 0, y: 0, width: settings.width, height: settings.height };
    match render_tile(&prepared, &settings, tile) {
        Ok(pixels) => match Image::from_tiles(settings.width, settings.height, [&pixels]) {
            Ok(image) => image,
            Err(error) => panic!("assembling: {error}"),
        },
        Err(error) => panic!("rendering: {error}"),
    }
}

/// Whether every channel of every pixel is finite and not negative.
pub fn all_finite(image: &Image) -> bool {
    image.pixels().iter().flatten().all(|value| value.is_finite() && *value >= 0.0)
}
