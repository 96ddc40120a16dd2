//! How a render's caustics differ from a reference's (BENCHMARKS.md, the far-from-the-origin renders).
//!
//! ```sh
//! cargo build --release -p farm-core --example caustic_error
//! target/release/examples/caustic_error REFERENCE.exr REFERENCE-OFF.exr IMAGE.exr IMAGE-OFF.exr
//! ```
//! Each pair is one scene rendered by `farm render -o NAME.exr` with caustics and with `caustics = "off"`; their
//! difference is the light the caustics bring into view (mean of the channels, per pixel). Prints one JSON line:
//! that flux summed over the image, for both, and its relative error; and over 8 x 8-pixel blocks, the median
//! of the blocks' relative errors, counting the blocks that hold at least 1% of the reference's brightest
//! block (where there is a caustic to compare), and the largest.

use std::path::Path;

fn main() {
    if let Err(message) = run() {
        eprintln!("caustic_error: {message}");
        std::process::exit(1);
    }
}

fn load(path: &str) -> Result<image::Rgb32FImage, String> {
    Ok(image::open(Path::new(path)).map_err(|error| format!("{path}: {error}"))?.into_rgb32f())
}

/// The caustics' light per 8 x 8 block: `with - without`, the channels' mean, summed over the block's pixels.
fn blocks(with: &image::Rgb32FImage, without: &image::Rgb32FImage) -> Vec<f64> {
    let (width, height) = with.dimensions();
    let (columns, rows) = (width.div_ceil(8), height.div_ceil(8));
    let mut sums = vec![0.0; (columns * rows) as usize];
    for (x, y, pixel) in with.enumerate_pixels() {
        let other = without.get_pixel(x, y);
        let caustic: f64 = (0..3).map(|c| f64::from(pixel.0[c] - other.0[c])).sum::<f64>() / 3.0;
        sums[((y / 8) * columns + x / 8) as usize] += caustic;
    }
    sums
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [reference, reference_off, image, image_off] = args.as_slice() else {
        return Err("usage: caustic_error REFERENCE.exr REFERENCE-OFF.exr IMAGE.exr IMAGE-OFF.exr".into());
    };
    let images = [load(reference)?, load(reference_off)?, load(image)?, load(image_off)?];
    if images.iter().any(|i| i.dimensions() != images[0].dimensions()) {
        return Err("the four images must have one size".into());
    }
    let expected = blocks(&images[0], &images[1]);
    let got = blocks(&images[2], &images[3]);
    let (flux, other_flux): (f64, f64) = (expected.iter().sum(), got.iter().sum());
    let brightest = expected.iter().copied().fold(0.0, f64::max);
    let mut errors: Vec<f64> = expected
        .iter()
        .zip(&got)
        .filter(|(e, _)| **e >= 0.01 * brightest && **e > 0.0)
        .map(|(e, g)| ((g - e) / e).abs())
        .collect();
    errors.sort_by(f64::total_cmp);
    let median = errors.get(errors.len() / 2).copied().unwrap_or(f64::NAN);
    let largest = errors.last().copied().unwrap_or(f64::NAN);
    println!(
        "{{\"reference_flux\": {flux:.6e}, \"flux\": {other_flux:.6e}, \"flux_error\": {:.6e}, \"blocks\": {}, \
         \"block_median_error\": {median:.6e}, \"block_largest_error\": {largest:.6e}}}",
        (other_flux - flux) / flux,
        errors.len(),
    );
    Ok(())
}
