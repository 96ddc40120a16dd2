//! The error of a linear image against a reference (BENCHMARKS.md, table 4: anti-aliasing against 256 spp).
//!
//! ```sh
//! cargo build --release -p farm-core --example image_error
//! target/release/examples/image_error REFERENCE.exr IMAGE.exr [SAMPLING-MAP.png]
//! ```
//! Both are the linear, unclamped float EXRs `farm render -o NAME.exr` writes. Prints one JSON line: the RMSE over
//! every channel of every pixel, the largest absolute difference of any channel of any pixel, the mean of the
//! reference (to put both in scale), and what the 8-bit PNG would show: the share of pixels whose sRGB code
//! (clamped to [0, 1] and encoded as `farm render` does) differs from the reference's at all, and by more than 1,
//! in some channel, and the largest code difference. With a sampling map (`farm render --sampling-map`, of this
//! image or another of the same size), also `by_level`: for the pixels at each level of the map, how many there
//! are, their share of the squared error and their RMSE, to see where an image's error is.

use std::path::Path;

use farm_core::render::sampling_map::LEVEL_COLOURS;

fn main() {
    if let Err(message) = run() {
        eprintln!("image_error: {message}");
        std::process::exit(1);
    }
}

fn load(path: &str) -> Result<image::Rgb32FImage, String> {
    Ok(image::open(Path::new(path)).map_err(|error| format!("{path}: {error}"))?.into_rgb32f())
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (reference, candidate, map) = match args.as_slice() {
        [reference, candidate] => (reference, candidate, None),
        [reference, candidate, map] => (reference, candidate, Some(map)),
        _ => return Err("usage: image_error REFERENCE.exr IMAGE.exr [SAMPLING-MAP.png]".into()),
    };
    let (reference, candidate) = (load(reference)?, load(candidate)?);
    if reference.dimensions() != candidate.dimensions() {
        return Err(format!("sizes differ: {:?} against {:?}", reference.dimensions(), candidate.dimensions()));
    }
    let levels = match map {
        Some(map) => Some(levels(map, reference.dimensions())?),
        None => None,
    };
    let mut by_level = [(0usize, 0.0f64); LEVEL_COLOURS.len()];
    let brightest = reference.pixels().flat_map(|p| p.0).fold(0.0f32, f32::max);
    let code = |linear: f32| (farm_core::render::linear_to_srgb(linear) * 255.0).round() as i32;
    let (mut squares, mut largest, mut sum) = (0.0f64, 0.0f64, 0.0f64);
    let (mut off, mut changed, mut largest_code) = (0usize, 0usize, 0i32);
    for (index, (r, c)) in reference.pixels().zip(candidate.pixels()).enumerate() {
        let mut pixel_code = 0i32;
        let mut pixel_squares = 0.0;
        for (a, b) in r.0.iter().zip(c.0) {
            let difference = f64::from(b) - f64::from(*a);
            pixel_squares += difference * difference;
            largest = largest.max(difference.abs());
            sum += f64::from(*a);
            pixel_code = pixel_code.max((code(b) - code(*a)).abs());
        }
        squares += pixel_squares;
        if let Some(level) = levels.as_ref().and_then(|levels| levels.get(index)) {
            by_level[*level].0 += 1;
            by_level[*level].1 += pixel_squares;
        }
        largest_code = largest_code.max(pixel_code);
        off += (pixel_code > 1) as usize;
        changed += (pixel_code > 0) as usize;
    }
    let pixels = (reference.width() as usize * reference.height() as usize).max(1);
    let by_level: Vec<String> = by_level
        .iter()
        .enumerate()
        .filter(|(_, (count, _))| *count > 0)
        .map(|(level, (count, level_squares))| {
            format!(
                "{{\"level\": {level}, \"pixels\": {count}, \"squared_error_share\": {:.6}, \"rmse\": {:.6e}}}",
                level_squares / squares.max(f64::MIN_POSITIVE),
                (level_squares / (3 * count) as f64).sqrt()
            )
        })
        .collect();
    println!(
        "{{\"width\": {}, \"height\": {}, \"rmse\": {:.6e}, \"max_abs\": {:.6e}, \"reference_mean\": {:.6e}, \
         \"reference_max\": {:.6e}, \"png_pixels_off_by_more_than_1\": {:.6}, \"png_pixels_changed\": {}, \
         \"png_largest_code_difference\": {}, \"by_level\": [{}]}}",
        reference.width(),
        reference.height(),
        (squares / (3 * pixels) as f64).sqrt(),
        largest,
        sum / (3 * pixels) as f64,
        brightest,
        off as f64 / pixels as f64,
        changed,
        largest_code,
        by_level.join(", "),
    );
    Ok(())
}

/// The level of every pixel of a sampling map, row-major; a colour that is no level's is an error.
fn levels(path: &str, size: (u32, u32)) -> Result<Vec<usize>, String> {
    let map = image::open(Path::new(path)).map_err(|error| format!("{path}: {error}"))?.into_rgb8();
    if map.dimensions() != size {
        return Err(format!("{path}: the map is {:?}, the images {size:?}", map.dimensions()));
    }
    map.pixels()
        .map(|pixel| {
            LEVEL_COLOURS
                .iter()
                .position(|colour| *colour == pixel.0)
                .ok_or_else(|| format!("{path}: {:?} is not the colour of a level", pixel.0))
        })
        .collect()
}
