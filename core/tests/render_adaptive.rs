//! Adaptive sampling: the same bytes for every tiling and thread count, the corners alone where the image is
//! flat, subdivision to the deepest level along edges, object edges refined even between equal colours, the
//! sampling map and its histogram, the rays a tile traces, and the knobs' errors.

use farm_core::render::{
    default_scene, encode, render_image, render_tile, Image, ImageFormat, LocalOptions, PreparedScene, RenderOverrides,
    Tile,
};
use farm_core::scene::{Adaptive, RenderSettings, Sampling, SamplingKind, SamplingKnobs, Scene};
use glam::Vec3;

use super::support::render::{camera, diffuse, light, quad, scene, settings};

/// `settings` sampled adaptively with these knobs.
fn adaptive(settings: RenderSettings, threshold: f32, max_level: u32, object_edges: bool) -> RenderSettings {
    RenderSettings { spp: 1, sampling: Sampling::Adaptive(Adaptive { threshold, max_level, object_edges }), ..settings }
}

/// The whole image of `prepared` with `settings`, on `threads` threads in tiles of `tile_size`.
fn whole(prepared: &PreparedScene, settings: &RenderSettings, threads: usize, tile_size: u32) -> (Image, u64, Vec<u8>) {
    match render_image(prepared, settings, LocalOptions { threads, tile_size }, &|_| {}) {
        Ok(rendered) => {
            let map = rendered.sampling_map.map_or(Vec::new(), |map| {
                (0..settings.height)
                    .flat_map(|y| (0..settings.width).map(move |x| (x, y)))
                    .filter_map(|(x, y)| map.level(x, y))
                    .collect()
            });
            (rendered.image, rendered.rays.primary, map)
        }
        Err(error) => panic!("{error}"),
    }
}

/// Two squares side by side, facing the camera: `left` and `right` name their materials, and the split between
/// them is the vertical line x = 0.04, seen inside column 16 of a 32-pixel-wide image (at image position 16.45,
/// off the corners of every level).
fn two_squares(left: u32, right: u32, materials: Vec<farm_core::scene::Material>) -> Scene {
    let v = |x: f32, y: f32| Vec3::new(x, y, 0.0);
    let split = 0.04;
    let mut triangles = quad(v(-2.0, -2.0), v(split, -2.0), v(split, 2.0), v(-2.0, 2.0), left).to_vec();
    let mut right_square = quad(v(split, -2.0), v(2.0, -2.0), v(2.0, 2.0), v(split, 2.0), right).to_vec();
    for triangle in &mut right_square {
        triangle.object = 1;
    }
    triangles.append(&mut right_square);
    let eye = Vec3::new(0.0, 0.0, 5.0);
    // The frustum at z = 0 spans x in [-1.46, 1.46]: the squares fill the image.
    let render = settings(32, 32);
    scene(camera(eye, Vec3::ZERO, 32.0), render, vec![light(eye, 1.0)], materials, triangles)
}

#[test]
fn every_tiling_and_thread_count_gives_the_same_bytes() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let knobs = SamplingKnobs { kind: Some(SamplingKind::Adaptive), max_level: Some(3), ..Default::default() };
    let overrides = RenderOverrides { width: Some(64), height: Some(48), sampling: knobs, ..Default::default() };
    let settings = match overrides.apply(&scene.render) {
        Ok(settings) => settings,
        Err(error) => panic!("{error}"),
    };
    let prepared = PreparedScene::prepare(scene);
    let Ok(reference) = render_tile(&prepared, &settings, Tile { x: 0, y: 0, width: 64, height: 48 }) else {
        panic!("rendering the whole image as one tile failed")
    };
    let Ok(reference_image) = Image::from_tiles(64, 48, [&reference]) else { panic!("assembling failed") };
    let encode_both = |image: &Image| match (encode(image, ImageFormat::Png8), encode(image, ImageFormat::Exr)) {
        (Ok(png), Ok(exr)) => (png, exr),
        _ => panic!("encoding failed"),
    };
    let (png, exr) = encode_both(&reference_image);
    // The glass, the mirror and the walls' corners are in view, so some pixels are split to the deepest level.
    assert!(reference.levels.contains(&3) && reference.levels.contains(&0), "levels {:?}", reference.levels);
    for tile_size in [1, 7, 32] {
        for threads in [1, 2] {
            let (image, rays, levels) = whole(&prepared, &settings, threads, tile_size);
            assert!(encode_both(&image) == (png.clone(), exr.clone()), "tile size {tile_size}, {threads} threads");
            assert_eq!(levels, reference.levels, "tile size {tile_size}, {threads} threads: the levels differ");
            // Smaller tiles trace their border corners again, and nothing else.
            let tiles = Tile::grid(64, 48, tile_size);
            let corners: u64 = tiles.map(|tile| u64::from(tile.width + 1) * u64::from(tile.height + 1)).sum();
            let whole_corners = 65 * 49;
            assert_eq!(
                rays - corners,
                reference.rays.primary - whole_corners,
                "tile size {tile_size}: the splits differ"
            );
        }
    }
}

#[test]
fn a_flat_image_takes_its_corners_alone_and_an_edge_the_deepest_level() {
    let white = diffuse(Vec3::splat(0.8));
    let red = diffuse(Vec3::new(0.8, 0.1, 0.1));
    let scene = two_squares(0, 1, vec![white, red]);
    let settings = adaptive(scene.render, 0.01, 3, true);
    let prepared = PreparedScene::prepare(scene);
    let (image, rays, levels) = whole(&prepared, &settings, 1, 32);
    // One tile: its 33 x 33 corners, and the split pixels' extra samples.
    assert!(rays > 33 * 33);
    for y in 0..32 {
        for x in 0..32 {
            let level = levels[y * 32 + x];
            // The light is at the eye, so each square's shading varies smoothly and slowly: only the column the
            // edge crosses has corners that differ by more than the threshold.
            let expected = if x == 16 { 3 } else { 0 };
            assert_eq!(level, expected, "pixel ({x}, {y})");
        }
    }
    // A level-0 pixel is the mean of its four corners: the left square's colour, up to its slow shading.
    let Some(left) = image.pixel(4, 16) else { panic!("no pixel") };
    assert!((left[0] - left[1]).abs() < 1e-6 && left[0] > 0.7, "{left:?}");
    let Some(edge) = image.pixel(16, 16) else { panic!("no pixel") };
    let Some(right) = image.pixel(20, 16) else { panic!("no pixel") };
    assert!(edge[1] < left[1] && edge[1] > right[1], "the edge pixel mixes both colours: {edge:?}");
}

#[test]
fn object_edges_refine_between_equal_colours_and_only_when_asked() {
    let white = diffuse(Vec3::splat(0.8));
    let scene = two_squares(0, 0, vec![white]);
    let prepared = PreparedScene::prepare(scene.clone());
    let edges = |object_edges| whole(&prepared, &adaptive(scene.render, 0.5, 2, object_edges), 1, 8).2;
    let with = edges(true);
    let split: Vec<usize> = (0..with.len()).filter(|&pixel| with[pixel] != 0).collect();
    assert_eq!(split, (0..32).map(|row| row * 32 + 16).collect::<Vec<_>>(), "column 16 alone");
    assert!(split.iter().all(|&pixel| with[pixel] == 2));
    let without = edges(false);
    assert!(without.iter().all(|&level| level == 0), "the same colour, not split");
}

#[test]
fn threshold_zero_and_max_level_zero_bound_the_work() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let base = RenderSettings { width: 24, height: 16, ..scene.render };
    let prepared = PreparedScene::prepare(scene);
    // Level 0: the corners alone, whatever the threshold.
    let (_, rays, levels) = whole(&prepared, &adaptive(base, 0.0, 0, true), 1, 8);
    assert_eq!(rays, 6 * 9 * 9);
    assert!(levels.iter().all(|&level| level == 0));
    // Never more than (2^k + 1)^2 samples a pixel, with every pixel split wherever its corners differ at all.
    let settings = adaptive(base, 0.0, 2, true);
    let (_, rays, _) = whole(&prepared, &settings, 1, 8);
    assert!(rays <= 24 * 16 * u64::from(settings.max_samples_per_pixel()));
    assert_eq!(settings.max_samples_per_pixel(), 25);
}

#[test]
fn finer_levels_approach_the_fine_grid() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let base = RenderSettings { width: 40, height: 30, ..scene.render };
    let prepared = PreparedScene::prepare(scene);
    let reference = whole(&prepared, &RenderSettings { spp: 256, ..base }, 2, 8).0;
    let error = |settings: &RenderSettings| {
        let image = whole(&prepared, settings, 2, 8).0;
        let squares: f64 = image
            .pixels()
            .iter()
            .zip(reference.pixels())
            .flat_map(|(a, b)| (0..3).map(move |c| f64::from(a[c] - b[c]).powi(2)))
            .sum();
        (squares / (3.0 * image.pixels().len() as f64)).sqrt()
    };
    let errors: Vec<f64> = (0..=3).map(|level| error(&adaptive(base, 0.01, level, true))).collect();
    assert!(errors.windows(2).all(|pair| pair[1] < pair[0]), "RMSE by level {errors:?}");
    assert!(errors[3] < 0.5 * errors[0], "RMSE by level {errors:?}");
}

#[test]
fn the_knobs_are_checked_and_belong_to_their_sampling() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    let apply = |overrides: RenderOverrides| overrides.apply(&scene.render).map_err(|error| error.to_string());
    let adaptive_knobs = |knobs: SamplingKnobs| RenderOverrides {
        sampling: SamplingKnobs { kind: Some(SamplingKind::Adaptive), ..knobs },
        ..Default::default()
    };
    let deep = apply(adaptive_knobs(SamplingKnobs { max_level: Some(6), ..Default::default() }));
    assert_eq!(deep, Err("max_level: 6 is more than 5".into()));
    let negative = apply(adaptive_knobs(SamplingKnobs { threshold: Some(-0.5), ..Default::default() }));
    assert_eq!(negative, Err("threshold: -0.5 is not a finite number >= 0".into()));
    let with_spp = apply(RenderOverrides { spp: Some(16), ..adaptive_knobs(SamplingKnobs::default()) });
    assert!(with_spp.is_err_and(|error| error.starts_with("spp: applies to grid sampling")));
    let stray = apply(RenderOverrides {
        sampling: SamplingKnobs { threshold: Some(0.1), ..Default::default() },
        ..Default::default()
    });
    assert!(stray.is_err_and(|error| error.starts_with("threshold: applies to adaptive sampling")));
    // The default scene's spp 4 does not carry over: adaptive sampling takes one sample a corner.
    let Ok(settings) = apply(adaptive_knobs(SamplingKnobs::default())) else { panic!("the defaults are valid") };
    assert_eq!((settings.spp, settings.sampling), (1, Sampling::Adaptive(Adaptive::default())));
    // And back to the grid with the scene's own spp.
    let Ok(back) = RenderOverrides {
        sampling: SamplingKnobs { kind: Some(SamplingKind::Grid), ..Default::default() },
        ..Default::default()
    }
    .apply(&settings) else {
        panic!("back to the grid")
    };
    assert_eq!((back.spp, back.sampling), (1, Sampling::Grid));
}

#[test]
fn the_scene_file_takes_the_knobs() {
    let load = |render: &str| {
        let toml = format!(
            "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nup = [0, 1, 0]\nfov_y = 40\n[[box]]\n[render]\n{render}\n"
        );
        farm_core::scene::SceneBundle::from_memory("s.toml", [("s.toml".to_owned(), toml.into_bytes())])
            .and_then(|bundle| Scene::load(&bundle))
            .map(|scene| scene.render.sampling)
            .map_err(|error| error.to_string())
    };
    let adaptive = Adaptive { threshold: 0.1, max_level: 4, object_edges: false };
    assert_eq!(
        load("sampling = \"adaptive\"\nthreshold = 0.1\nmax_level = 4\nobject_edges = false"),
        Ok(Sampling::Adaptive(adaptive))
    );
    assert_eq!(load(""), Ok(Sampling::Grid));
    assert_eq!(
        load("sampling = \"grid\"\nmax_level = 2"),
        Err("s.toml: [render] max_level: applies to adaptive sampling; this render samples a grid".into())
    );
    let with_spp = load("sampling = \"adaptive\"\nspp = 4");
    assert!(with_spp.is_err_and(|error| error.contains("[render] spp: applies to grid sampling")));
}

#[test]
fn each_mesh_is_its_own_object() {
    let scene = match default_scene() {
        Ok(scene) => scene,
        Err(error) => panic!("{error}"),
    };
    // The default scene's four [[mesh]] tables (room, short block, tall block, ball), in file order.
    let objects: Vec<u32> = scene.triangles.iter().map(|triangle| triangle.object).collect();
    assert!(objects.windows(2).all(|pair| pair[0] <= pair[1]));
    let mut distinct = objects.clone();
    distinct.dedup();
    assert_eq!(distinct, [0, 1, 2, 3]);
}
