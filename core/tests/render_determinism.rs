//! The image does not depend on how it is split: the default scene rendered with tile sizes 1, 7, 32 and 64
//! on 1 and 2 threads gives byte-identical PNGs and EXRs, and the same ray counts, as one whole-image tile.

use farm_core::render::{
    default_scene, encode, render_image, render_tile, ImageFormat, LocalOptions, PreparedScene, RenderOverrides, Tile,
};

#[test]
fn every_tiling_and_thread_count_gives_the_same_bytes() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    // Small, with 4 samples per pixel so sub-pixel positions are exercised too.
    let overrides =
        RenderOverrides { width: Some(64), height: Some(48), spp: Some(4), max_depth: None, ..Default::default() };
    let settings = match overrides.apply(&scene.render) {
        Ok(settings) => settings,
        Err(error) => panic!("{error}"),
    };
    let prepared = PreparedScene::prepare(scene);
    let whole = Tile { x: 0, y: 0, width: 64, height: 48 };
    let Ok(reference) = render_tile(&prepared, &settings, whole) else {
        panic!("rendering the whole image as one tile failed")
    };
    let Ok(reference_image) = farm_core::render::Image::from_tiles(64, 48, [&reference]) else {
        panic!("assembling failed")
    };
    let encode_both =
        |image: &farm_core::render::Image| match (encode(image, ImageFormat::Png8), encode(image, ImageFormat::Exr)) {
            (Ok(png), Ok(exr)) => (png, exr),
            _ => panic!("encoding failed"),
        };
    let (png, exr) = encode_both(&reference_image);
    // The scene's mirror and glass are in view: the test covers secondary rays, not only diffuse walls.
    assert!(reference.rays.reflected > 0 && reference.rays.refracted > 0);

    for tile_size in [1, 7, 32, 64] {
        for threads in [1, 2] {
            let options = LocalOptions { threads, tile_size };
            let rendered = match render_image(&prepared, &settings, options, &|_| {}) {
                Ok(rendered) => rendered,
                Err(error) => panic!("{error}"),
            };
            let (tiled_png, tiled_exr) = encode_both(&rendered.image);
            assert!(
                tiled_png == png && tiled_exr == exr,
                "tile size {tile_size}, {threads} threads: the image differs"
            );
            assert_eq!(rendered.rays, reference.rays, "tile size {tile_size}, {threads} threads");
        }
    }
}

/// `render_tile` traces a grid's primary rays and their shadow rays as packets of 8; every pixel must be what
/// tracing each sample alone with [`Whitted::radiance`] gives, to the bit, with the same ray counts: the
/// default scene (mirror, glass, caustics) with a second and a third light added so packets of shadow rays
/// are made per light, on every SIMD path.
#[test]
fn packets_give_the_pixels_of_samples_traced_one_at_a_time() {
    use farm_core::octree::{RayScratch, SimdPath};
    use farm_core::render::{render_tile_with, PrimaryRays, RayCounts};
    use farm_core::shading::Whitted;

    let mut scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let first = scene.lights[0];
    for offset in [glam::Vec3::new(0.6, -0.2, 0.3), glam::Vec3::new(-0.5, -0.1, 0.4)] {
        let mut light = first;
        light.position += offset;
        light.intensity *= 0.5;
        scene.lights.push(light);
    }
    let overrides =
        RenderOverrides { width: Some(40), height: Some(30), spp: Some(4), max_depth: None, ..Default::default() };
    let settings = match overrides.apply(&scene.render) {
        Ok(settings) => settings,
        Err(error) => panic!("{error}"),
    };
    let prepared = PreparedScene::prepare(scene);
    let camera = PrimaryRays::new(&settings.camera, settings.width, settings.height);
    let shader = Whitted::new(prepared.scene(), prepared.octree(), &settings).with_caustics(prepared.caustics());
    let side = settings.samples_per_side();
    for path in SimdPath::available() {
        let mut scratch = RayScratch::with_simd(path).unwrap_or_else(|error| panic!("{error}"));
        // A tile whose width is no multiple of 8 samples, so packets straddle pixels and rows.
        let tile = Tile { x: 3, y: 2, width: 29, height: 23 };
        let Ok(packed) = render_tile_with(&prepared, &settings, tile, &mut scratch) else { panic!("render failed") };
        let mut rays = RayCounts::default();
        let mut alone = Vec::new();
        for y in tile.y..tile.y + tile.height {
            for x in tile.x..tile.x + tile.width {
                let mut sum = glam::Vec3::ZERO;
                for j in 0..side {
                    for i in 0..side {
                        let px = x as f32 + (i as f32 + 0.5) / side as f32;
                        let py = y as f32 + (j as f32 + 0.5) / side as f32;
                        rays.primary += 1;
                        sum += shader.radiance(&camera.ray(px, py), 0, &mut scratch, &mut rays);
                    }
                }
                alone.push((sum / settings.spp as f32).to_array());
            }
        }
        let bits = |pixels: &[[f32; 3]]| pixels.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert!(bits(&packed.pixels) == bits(&alone), "{}: the pixels differ", path.name());
        assert_eq!(packed.rays, rays, "{}", path.name());
        assert!(rays.shadow > 3 * 29 * 23, "{}: the shadow rays of three lights: {rays:?}", path.name());
    }
}
