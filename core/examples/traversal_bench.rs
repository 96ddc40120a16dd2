//! The seed's stepping traversal against the robust one, both held to brute force (BENCHMARKS.md, table 2).
//!
//! ```sh
//! cargo build --release -p farm-core --example traversal_bench
//! target/release/examples/traversal_bench MODEL.obj [--kind random|primary] [--rays N] [--offset X] [--seed S]
//! target/release/examples/traversal_bench MODEL.obj --rays-file FILE.rays [--leaf-threshold N] [--max-depth D]
//! ```
//! Loads the model moved by `(X, X, X)`, builds the default octree (watertight test), makes `N` random rays as
//! raykit does (or `sqrt(N)` x `sqrt(N)` primary rays, or reads them from a raykit ray file, such as the hard
//! cases `hard_rays` writes; `--max-depth 0` is the adaptive default), and traces them on one thread three
//! ways: the robust
//! traversal, the seed's, and brute force (every triangle whose grown bounding box the ray meets). Prints one
//! JSON line: each way's Mrays/s, and per traversal how many rays answer differently from brute force: another
//! triangle or another `t` bit pattern ("wrong"), or no hit where brute force has one ("missed").

mod bench_rays;

use std::path::PathBuf;
use std::time::Instant;

use farm_core::geometry::{Hit, Ray, TriangleTest};
use farm_core::octree::{BruteForce, Octree, OctreeParams, RayScratch, Traversal};
use glam::Vec3;

fn main() {
    if let Err(message) = run() {
        eprintln!("traversal_bench: {message}");
        std::process::exit(1);
    }
}

/// How one traversal's answers compare with brute force's.
#[derive(Default)]
struct Errors {
    /// Rays whose hit has another triangle or another `t` than brute force's, both hitting.
    wrong: usize,
    /// Rays with no hit where brute force has one.
    missed: usize,
    /// Rays with a hit where brute force has none.
    extra: usize,
}

impl Errors {
    fn count(&mut self, got: Option<Hit>, expected: Option<Hit>) {
        match (got, expected) {
            (Some(g), Some(e)) if (g.triangle, g.t.to_bits()) != (e.triangle, e.t.to_bits()) => self.wrong += 1,
            (None, Some(_)) => self.missed += 1,
            (Some(_), None) => self.extra += 1,
            _ => {}
        }
    }
}

/// Traces every ray one way, timing the loop alone: repeated (the best pass counts) until about a third of a
/// second has been measured, so that a few thousand rays, all that brute force affords, still give a steady time.
fn trace(rays: &[Ray], mut nearest: impl FnMut(&Ray) -> Option<Hit>) -> (Vec<Option<Hit>>, f64) {
    let mut hits = Vec::with_capacity(rays.len());
    let (mut best, mut spent) = (f64::INFINITY, 0.0);
    while spent < 0.3 {
        hits.clear();
        let started = Instant::now();
        hits.extend(rays.iter().map(&mut nearest));
        let seconds = started.elapsed().as_secs_f64();
        best = best.min(seconds);
        spent += seconds;
    }
    (hits, best)
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model = PathBuf::from(args.first().ok_or("usage: traversal_bench MODEL.obj [OPTIONS]")?);
    let kind: String = bench_rays::option(&args, "--kind", "random".to_owned())?;
    let n: usize = bench_rays::option(&args, "--rays", 100_000)?;
    let offset: f32 = bench_rays::option(&args, "--offset", 0.0)?;
    let seed: u64 = bench_rays::option(&args, "--seed", 1)?;

    let file: String = bench_rays::option(&args, "--rays-file", String::new())?;
    let defaults = OctreeParams::default();
    let leaf_threshold: u32 = bench_rays::option(&args, "--leaf-threshold", defaults.leaf_threshold)?;
    let max_depth: u32 = bench_rays::option(&args, "--max-depth", 0)?;
    let params = OctreeParams { leaf_threshold, max_depth: (max_depth > 0).then_some(max_depth), ..defaults };

    let triangles = bench_rays::load_moved(&model, Vec3::splat(offset))?;
    let rays = match kind.as_str() {
        _ if !file.is_empty() => farm_core::rays::read_rays(std::path::Path::new(&file)).map_err(|e| e.to_string())?,
        "random" => bench_rays::random_rays(&triangles, n, seed),
        "primary" => bench_rays::primary_rays(&triangles, (n as f64).sqrt() as usize),
        other => return Err(format!("--kind {other}: expected random or primary")),
    };
    let octree = Octree::build(&triangles, params);
    let brute = BruteForce::new(&triangles, TriangleTest::Watertight);
    let mut scratch = RayScratch::new();

    let (robust, robust_s) = trace(&rays, |ray| octree.nearest(ray, f32::INFINITY, Traversal::Robust, &mut scratch));
    let (seed_hits, seed_s) = trace(&rays, |ray| octree.nearest(ray, f32::INFINITY, Traversal::Seed, &mut scratch));
    let (expected, brute_s) = trace(&rays, |ray| brute.nearest(ray, f32::INFINITY));

    let (mut robust_errors, mut seed_errors) = (Errors::default(), Errors::default());
    for ((r, s), e) in robust.iter().zip(&seed_hits).zip(&expected) {
        robust_errors.count(*r, *e);
        seed_errors.count(*s, *e);
    }
    let mrays = |seconds: f64| rays.len() as f64 / seconds.max(1e-9) / 1e6;
    println!(
        "{{\"model\": {:?}, \"kind\": {kind:?}, \"offset\": {offset}, \"triangles\": {}, \"rays\": {}, \
         \"brute_hits\": {}, \"robust_mrays_per_s\": {:.4}, \"seed_mrays_per_s\": {:.4}, \
         \"brute_mrays_per_s\": {:.5}, \"robust_wrong\": {}, \"robust_missed\": {}, \"robust_extra\": {}, \
         \"seed_wrong\": {}, \"seed_missed\": {}, \"seed_extra\": {}}}",
        model.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        triangles.len(),
        rays.len(),
        expected.iter().filter(|hit| hit.is_some()).count(),
        mrays(robust_s),
        mrays(seed_s),
        mrays(brute_s),
        robust_errors.wrong,
        robust_errors.missed,
        robust_errors.extra,
        seed_errors.wrong,
        seed_errors.missed,
        seed_errors.extra,
    );
    Ok(())
}
