//! The image files: PNG codes follow the sRGB curve with clamping and rounding to nearest, 16-bit PNGs keep
//! the finer codes, EXR keeps the linear values exactly, and tiles land where they belong (row 0 at the top).

use farm_core::render::{encode, linear_to_srgb, Image, ImageFormat, RayCounts, Tile, TilePixels};

/// A 3x2 image: the top row holds reference values, the bottom row out-of-range ones.
fn image() -> Image {
    let tile = |x, y, value: [f32; 3]| TilePixels {
        tile: Tile { x, y, width: 1, height: 1 },
        pixels: vec![value],
        rays: RayCounts::default(),
        levels: Vec::new(),
    };
    let tiles = [
        tile(0, 0, [0.0, 0.5, 1.0]),
        tile(1, 0, [0.003_130_8, 0.18, 0.214_041_14]),
        tile(2, 0, [0.25, 0.75, 0.9]),
        tile(0, 1, [2.0, -1.0, f32::NAN]),
        tile(1, 1, [1000.0, 1e-9, 0.999_999]),
        tile(2, 1, [f32::INFINITY, 0.0, 0.04]),
    ];
    match Image::from_tiles(3, 2, tiles.iter()) {
        Ok(image) => image,
        Err(error) => panic!("{error}"),
    }
}

/// The standard sRGB encoding, in f64, for reference.
fn srgb(linear: f64) -> f64 {
    let c = if linear.is_nan() { 0.0 } else { linear.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn decoded(format: ImageFormat) -> image::DynamicImage {
    let bytes = match encode(&image(), format) {
        Ok(bytes) => bytes,
        Err(error) => panic!("{error}"),
    };
    match image::load_from_memory(&bytes) {
        Ok(decoded) => decoded,
        Err(error) => panic!("decoding: {error}"),
    }
}

#[test]
fn the_srgb_curve_is_the_standard_one() {
    // Known points: linear 0.5 is sRGB 0.7354, 0.18 (middle grey) is 0.4614, 0.2140 is 0.5 exactly.
    assert!((linear_to_srgb(0.5) - 0.735_357).abs() < 1e-5);
    assert!((linear_to_srgb(0.18) - 0.461_356).abs() < 1e-5);
    assert!((linear_to_srgb(0.214_041_14) - 0.5).abs() < 1e-5);
    // The linear segment and its end, where both pieces meet.
    assert!((linear_to_srgb(0.001) - 0.012_92).abs() < 1e-7);
    assert!((linear_to_srgb(0.003_130_8) - 0.040_45).abs() < 1e-5);
    assert_eq!(linear_to_srgb(-3.0), 0.0);
    assert_eq!(linear_to_srgb(f32::NAN), 0.0);
    // 1.055 - 0.055 rounds to one ulp below 1 in f32, which still quantizes to the top code.
    assert!((linear_to_srgb(7.0) - 1.0).abs() < 1e-6);
    assert_eq!(linear_to_srgb(7.0), linear_to_srgb(1.0));
}

#[test]
fn png_codes_are_clamped_rounded_srgb() {
    for (format, max) in [(ImageFormat::Png8, 255.0), (ImageFormat::Png16, 65535.0)] {
        let png = decoded(format).into_rgb16();
        let scale = if max == 255.0 { 257 } else { 1 };
        let source = image();
        for y in 0..2 {
            for x in 0..3 {
                let Some(linear) = source.pixel(x, y) else { panic!("pixel ({x}, {y})") };
                for channel in 0..3 {
                    let want = (srgb(f64::from(linear[channel])) * max).round() as u16;
                    let got = png.get_pixel(x, y)[channel] / scale;
                    assert_eq!(got, want, "{format:?} pixel ({x}, {y}) channel {channel}: linear {linear:?}");
                }
            }
        }
    }
    // Spot checks written out: 0.5 is code 188 (187.5 rounds up), 0.2140 is 128 (127.5 rounds up).
    let png = decoded(ImageFormat::Png8).into_rgb8();
    assert_eq!(png.get_pixel(0, 0).0, [0, 188, 255]);
    assert_eq!(png.get_pixel(1, 0).0[2], 128);
    assert_eq!(png.get_pixel(0, 1).0, [255, 0, 0]);
}

#[test]
fn exr_keeps_the_linear_values_unclamped() {
    let exr = decoded(ImageFormat::Exr).into_rgb32f();
    let source = image();
    for y in 0..2 {
        for x in 0..3 {
            let Some(linear) = source.pixel(x, y) else { panic!("pixel ({x}, {y})") };
            let got = exr.get_pixel(x, y).0;
            for channel in 0..3 {
                let (a, b) = (got[channel], linear[channel]);
                assert!(a == b || (a.is_nan() && b.is_nan()), "pixel ({x}, {y}): {got:?} vs {linear:?}");
            }
        }
    }
}

#[test]
fn a_tile_outside_the_image_or_of_the_wrong_size_is_refused() {
    let mut image = Image::new(4, 4);
    let outside = TilePixels {
        tile: Tile { x: 3, y: 0, width: 2, height: 1 },
        pixels: vec![[0.0; 3]; 2],
        rays: RayCounts::default(),
        levels: Vec::new(),
    };
    assert!(image.insert(&outside).is_err());
    let short = TilePixels { tile: Tile { x: 0, y: 0, width: 2, height: 2 }, pixels: vec![[0.0; 3]; 3], ..outside };
    assert!(image.insert(&short).is_err());
    assert!(image.pixels().iter().all(|p| *p == [0.0; 3]));
}
