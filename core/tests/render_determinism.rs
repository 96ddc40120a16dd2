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
