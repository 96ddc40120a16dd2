//! The caustic pass gives the same caustic triangles on any number of threads, and the default scene with
//! caustics renders to the same bytes for any tile size and thread count.

use farm_core::caustics::CausticParams;
use farm_core::render::{
    default_scene, encode, render_image, ImageFormat, LocalOptions, PreparedScene, RenderOverrides,
};

#[test]
fn the_pass_and_the_render_do_not_depend_on_threads_or_tiles() {
    let prepare = |threads: usize| match default_scene() {
        Ok(scene) => PreparedScene::prepare_with(scene, &CausticParams { threads, ..CausticParams::default() }),
        Err(error) => panic!("{error}"),
    };
    let reference = prepare(1);
    assert!(!reference.caustics().is_empty());
    let stats = |prepared: &PreparedScene| {
        let mut stats = *prepared.caustics().stats();
        stats.pass_seconds = 0.0;
        stats
    };
    for threads in [2, 3, 8] {
        let other = prepare(threads);
        assert!(reference.caustics().triangles() == other.caustics().triangles(), "{threads} pass threads");
        assert_eq!(stats(&reference), stats(&other), "{threads} pass threads");
    }

    let overrides =
        RenderOverrides { width: Some(64), height: Some(48), spp: Some(4), max_depth: None, ..Default::default() };
    let settings = match overrides.apply(&reference.scene().render) {
        Ok(settings) => settings,
        Err(error) => panic!("{error}"),
    };
    let png = |prepared: &PreparedScene, threads: usize, tile_size: u32| {
        let options = LocalOptions { threads, tile_size };
        match render_image(prepared, &settings, options, &|_| {})
            .map(|rendered| encode(&rendered.image, ImageFormat::Png8))
        {
            Ok(Ok(bytes)) => bytes,
            _ => panic!("rendering failed"),
        }
    };
    let expected = png(&reference, 1, 64);
    let parallel = prepare(2);
    for tile_size in [1, 7, 32, 64] {
        for threads in [1, 2] {
            assert!(png(&parallel, threads, tile_size) == expected, "tile size {tile_size}, {threads} threads");
        }
    }
}
