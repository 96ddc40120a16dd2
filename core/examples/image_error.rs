//! The error of a linear image against a reference (BENCHMARKS.md, table 4: anti-aliasing against 256 spp).
//!
//! ```sh
//! cargo build --release -p farm-core --example image_error
//! target/release/examples/image_error REFERENCE.exr IMAGE.exr
//! ```
//! Both are the linear, unclamped float EXRs `farm render -o NAME.exr` writes. Prints one JSON line: the RMSE over
//! every channel of every pixel, the largest absolute difference of any channel of any pixel, the mean of the
//! reference (to put both in scale), and what the 8-bit PNG would show: the share of pixels whose sRGB code
//! (clamped to [0, 1] and encoded as `farm render` does) differs from the reference's at all, and by more than 1,
//! in some channel, and the largest code difference.

use std::path::Path;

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
    let [reference, candidate] = args.as_slice() else {
        return Err("usage: image_error REFERENCE.exr IMAGE.exr".into());
    };
    let (reference, candidate) = (load(reference)?, load(candidate)?);
    if reference.dimensions() != candidate.dimensions() {
        return Err(format!("sizes differ: {:?} against {:?}", reference.dimensions(), candidate.dimensions()));
    }
    let brightest = reference.pixels().flat_map(|p| p.0).fold(0.0f32, f32::max);
    let code = |linear: f32| (farm_core::render::linear_to_srgb(linear) * 255.0).round() as i32;
    let (mut squares, mut largest, mut sum) = (0.0f64, 0.0f64, 0.0f64);
    let (mut off, mut changed, mut largest_code) = (0usize, 0usize, 0i32);
    for (r, c) in reference.pixels().zip(candidate.pixels()) {
        let mut pixel_code = 0i32;
        for (a, b) in r.0.iter().zip(c.0) {
            let difference = f64::from(b) - f64::from(*a);
            squares += difference * difference;
            largest = largest.max(difference.abs());
            sum += f64::from(*a);
            pixel_code = pixel_code.max((code(b) - code(*a)).abs());
        }
        largest_code = largest_code.max(pixel_code);
        off += (pixel_code > 1) as usize;
        changed += (pixel_code > 0) as usize;
    }
    let pixels = (reference.width() as usize * reference.height() as usize).max(1);
    println!(
        "{{\"width\": {}, \"height\": {}, \"rmse\": {:.6e}, \"max_abs\": {:.6e}, \"reference_mean\": {:.6e}, \
         \"reference_max\": {:.6e}, \"png_pixels_off_by_more_than_1\": {:.6}, \"png_pixels_changed\": {}, \
         \"png_largest_code_difference\": {}}}",
        reference.width(),
        reference.height(),
        (squares / (3 * pixels) as f64).sqrt(),
        largest,
        sum / (3 * pixels) as f64,
        brightest,
        off as f64 / pixels as f64,
        changed,
        largest_code,
    );
    Ok(())
}
