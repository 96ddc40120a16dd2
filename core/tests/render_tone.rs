//! `[render] exposure` and `tone_map`: what they do to a PNG's values (and not to an EXR's), the ACES curve's
//! known values, the same bytes however the image is split, and their errors.

use std::borrow::Cow;

use farm_core::render::{
    check_settings, encode, render_image, render_tile, Image, ImageFormat, LocalOptions, PreparedScene, Tile,
    ViewTransform,
};
use farm_core::scene::{RenderSettings, Scene, SceneBundle, SceneError, ToneMap};

/// A small lit scene of shapes: a floor, a box and a glass ball, bright enough that some values pass 1.
const SCENE: &str = "[camera]\neye = [0, 2, 6]\nlook_at = [0, 0.5, 0]\nfov_y = 40\n\
                     [render]\nwidth = 40\nheight = 30\nspp = 4\ncaustics = \"off\"\nbackground = 0.3\n\
                     [[light]]\nposition = [2, 5, 4]\nintensity = 1.5\n\
                     [material.glass]\nkd = 0\nks = 0.8\nns = 100\nkr = 1\nkt = 1\nfresnel = true\n\
                     [[plane]]\nscale = 8\n[[box]]\ntranslate = [-1, 0.5, 0]\n\
                     [[sphere]]\nmaterial = \"glass\"\nsubdivisions = 2\nscale = 0.7\ntranslate = [1, 0.7, 0]\n";

fn load(extra_render: &str) -> Result<Scene, SceneError> {
    let toml = SCENE.replacen("[render]\n", &format!("[render]\n{extra_render}"), 1);
    Scene::load(&SceneBundle::from_memory("scene.toml", [("scene.toml".to_owned(), toml.into_bytes())])?)
}

fn scene(extra_render: &str) -> Scene {
    load(extra_render).unwrap_or_else(|error| panic!("{error}"))
}

/// The linear image of a scene, with `threads` and `tile_size`.
fn linear(scene: &Scene, threads: usize, tile_size: u32) -> Image {
    let prepared = PreparedScene::prepare(scene.clone());
    let options = LocalOptions { threads, tile_size };
    match render_image(&prepared, &scene.render, options, &|_| {}) {
        Ok(rendered) => rendered.image,
        Err(error) => panic!("{error}"),
    }
}

/// The file `farm render` writes: the view transform for the format, then the encoder.
fn file(image: &Image, settings: &RenderSettings, format: ImageFormat) -> Vec<u8> {
    encode(&ViewTransform::for_output(settings, format).image(image), format).unwrap_or_else(|error| panic!("{error}"))
}

#[test]
fn exposure_plus_one_doubles_every_linear_value_before_encoding() {
    let up = ViewTransform::new(1.0, ToneMap::None);
    assert_eq!(up.pixel([0.1, 0.25, 3.0]), [0.2, 0.5, 6.0]);
    assert_eq!(ViewTransform::new(-2.0, ToneMap::None).pixel([1.0, 0.3, 8.0]), [0.25, 0.075, 2.0]);
    let half_stop = ViewTransform::new(0.5, ToneMap::None).pixel([1.0, 0.0, 2.0]);
    assert!((half_stop[0] - std::f32::consts::SQRT_2).abs() < 1e-6 && half_stop[1] == 0.0, "{half_stop:?}");
    assert_eq!(up.pixel([f32::NAN, 1.0, 0.0]), [0.0, 2.0, 0.0], "NaN is 0, as the encoder takes it");

    let plain = scene("");
    let exposed = scene("exposure = 1\n");
    assert_eq!(exposed.render.exposure, 1.0);
    // Exposure is no part of rendering: the linear image is the same.
    let image = linear(&exposed, 2, 16);
    assert!(image == linear(&plain, 2, 16));
    let doubled = image.map_pixels(|pixel| pixel.map(|value| value * 2.0));
    for format in [ImageFormat::Png8, ImageFormat::Png16] {
        let png = file(&image, &exposed.render, format);
        assert!(png == file(&doubled, &plain.render, format), "{format:?}: not the doubled image's file");
        assert!(png != file(&image, &plain.render, format), "{format:?}: the exposure changed nothing");
    }
    // An EXR keeps the rendered values.
    assert!(ViewTransform::for_output(&exposed.render, ImageFormat::Exr).is_identity());
    assert!(file(&image, &exposed.render, ImageFormat::Exr) == file(&image, &plain.render, ImageFormat::Exr));
}

#[test]
fn aces_maps_known_values() {
    let aces = ViewTransform::new(0.0, ToneMap::Aces);
    // From Hill's fit evaluated in f64 (BakingLab's ACES.hlsl constants).
    let known: [([f32; 3], [f32; 3]); 6] = [
        ([0.18; 3], [0.105_591_25, 0.105_591_25, 0.105_590_19]),
        ([1.0; 3], [0.619_115_4, 0.619_115_4, 0.619_109_2]),
        ([0.5, 0.25, 0.125], [0.366_705_7, 0.172_955, 0.074_148_4]),
        ([4.0, 2.0, 1.0], [0.928_132_4, 0.811_037_3, 0.669_907_2]),
        ([1.0, 0.0, 0.0], [0.688_027_9, 0.0, 0.002_639_0]),
        ([0.0; 3], [0.0; 3]),
    ];
    for (input, expected) in known {
        let output = aces.pixel(input);
        for (got, want) in output.iter().zip(expected) {
            assert!((got - want).abs() < 2e-6, "aces({input:?}) = {output:?}, expected {expected:?}");
        }
    }
    // Highlights roll off to white instead of overflowing; NaN is black.
    assert_eq!(aces.pixel([1e6; 3]), [1.0; 3]);
    assert_eq!(aces.pixel([f32::INFINITY, 1e30, 0.0])[0], 1.0);
    assert_eq!(aces.pixel([f32::NAN; 3]), [0.0; 3]);
    // Exposure comes first: one stop up, then the curve.
    let exposed = ViewTransform::new(1.0, ToneMap::Aces);
    assert_eq!(exposed.pixel([0.09; 3]), aces.pixel([0.18; 3]));
    // Monotonic in between.
    let mut previous = 0.0;
    for step in 1..200 {
        let value = aces.pixel([step as f32 * 0.05; 3])[0];
        assert!(value > previous, "not increasing at {}", step as f32 * 0.05);
        previous = value;
    }
}

#[test]
fn the_defaults_leave_a_png_radiometric() {
    let plain = scene("");
    assert_eq!((plain.render.exposure, plain.render.tone_map), (0.0, ToneMap::None));
    let view = ViewTransform::for_output(&plain.render, ImageFormat::Png8);
    assert!(view.is_identity());
    let image = Image::new(2, 2);
    assert!(matches!(view.image(&image), Cow::Borrowed(_)), "the identity copies nothing");
    assert_eq!(scene("tone_map = \"none\"\nexposure = 0\n").render, plain.render);
}

#[test]
fn tone_mapped_pngs_are_the_same_bytes_for_every_tiling_and_thread_count() {
    let mapped = scene("exposure = 0.75\ntone_map = \"aces\"\n");
    assert_eq!(mapped.render.tone_map, ToneMap::Aces);
    let settings = mapped.render;
    let reference = file(&linear(&mapped, 1, 40), &settings, ImageFormat::Png8);
    for (threads, tile_size) in [(1, 1), (2, 7), (2, 16)] {
        let png = file(&linear(&mapped, threads, tile_size), &settings, ImageFormat::Png8);
        assert!(png == reference, "{threads} threads, {tile_size}-pixel tiles");
    }
    // A farm worker maps each tile's pixels on its own: the assembled tiles are the mapped image.
    let view = ViewTransform::for_output(&settings, ImageFormat::Png8);
    let prepared = PreparedScene::prepare(mapped.clone());
    let mut tiles = Vec::new();
    for tile in Tile::grid(settings.width, settings.height, 7) {
        let mut pixels = render_tile(&prepared, &settings, tile).unwrap_or_else(|error| panic!("{error}"));
        pixels.pixels = view.pixels(&pixels.pixels).into_owned();
        tiles.push(pixels);
    }
    let assembled =
        Image::from_tiles(settings.width, settings.height, &tiles).unwrap_or_else(|error| panic!("{error}"));
    let whole = view.image(&linear(&mapped, 1, 40)).into_owned();
    assert!(assembled == whole, "mapping tile by tile differs from mapping the image");
    assert!(reference != file(&linear(&mapped, 1, 40), &scene("").render, ImageFormat::Png8));
}

#[test]
fn bad_exposure_and_tone_map_values_get_one_clear_error() {
    let message = |extra: &str| match load(extra) {
        Ok(_) => panic!("expected an error for {extra:?}"),
        Err(error) => error.to_string(),
    };
    assert_eq!(message("exposure = 65\n"), "scene.toml: [render] exposure: 65 is not in -64..=64 stops");
    assert!(message("exposure = nan\n").contains("[render] exposure: NaN is not in"));
    let unknown = message("tone_map = \"filmic\"\n");
    assert!(
        unknown.starts_with("scene.toml: line 6, column 12: unknown variant `filmic`, expected")
            && unknown.contains("`aces`")
            && unknown.ends_with("(in [render])"),
        "{unknown}"
    );
    assert!(message("exposure = \"1\"\n").starts_with("scene.toml: line 6, column 12: invalid type"));
    // A job's settings need not come from a scene file, so rendering checks them again.
    let settings = RenderSettings { exposure: f32::NAN, ..scene("").render };
    let error = check_settings(&settings).err().map(|error| error.to_string()).unwrap_or_default();
    assert!(error.contains("exposure") && error.contains("NaN"), "{error}");
}
