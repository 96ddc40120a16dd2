//! `farm render`: renders a scene (or the built-in Cornell box) on this machine's cores and writes a PNG or EXR.
//!
//! It runs the same load, prepare and tile steps a farm job runs ([`farm_core::render`]), so a local render and
//! a farm render of the same scene and settings are the same bytes. A progress bar (tiles done, ETA) goes to
//! stderr when it is a terminal; the caller prints [`RenderReport::summary_line`] at the end.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context};
use farm_core::caustics::{CausticParams, CausticStats};
use farm_core::render::{
    default_scene, render_image, write_image, LevelHistogram, LocalOptions, PreparedScene, RayCounts, Tile,
    ViewTransform,
};
use farm_core::scene::{Sampling, Scene};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::image_args::ImageArgs;

/// What to render and how: `farm render`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct RenderArgs {
    // The scene, the image file and the settings replacing the scene file's, as `farm submit` takes them.
    #[command(flatten)]
    pub image: ImageArgs,
    /// Rendering threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    /// Tile side in pixels; changes the speed, never the image.
    #[arg(long = "tile", default_value_t = LocalOptions::DEFAULT_TILE_SIZE)]
    #[arg(value_parser = clap::value_parser!(u32).range(1..))]
    pub tile_size: u32,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    pub stats_json: Option<PathBuf>,
    /// With adaptive sampling, also write the level every pixel reached as a PNG (dark blue: level 0, the
    /// corners alone; yellow: the deepest), to see where the rays went.
    #[arg(long)]
    pub sampling_map: Option<PathBuf>,
}

/// What a render did and cost: the summary line, and the `--stats-json` file.
#[derive(Debug, Clone, Serialize)]
pub struct RenderReport {
    /// The scene file, or the default scene's bundle name.
    pub scene: String,
    /// The image file written.
    pub output: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel of the grid (1 with adaptive sampling).
    pub spp: u32,
    /// The sampling, as the summary names it: `spp 16`, or adaptive with its knobs.
    pub sampling: String,
    /// Primary rays per pixel: `spp` on the grid; with adaptive sampling, the mean over the image (tile
    /// borders' corners, traced by both tiles, included).
    pub rays_per_pixel: f64,
    /// With adaptive sampling, how many pixels reached each level, from level 0; empty on the grid.
    pub levels: Vec<u64>,
    /// The bounce limit.
    pub max_depth: u32,
    /// Rendering threads.
    pub threads: usize,
    /// Tile side in pixels.
    pub tile_size: u32,
    /// Triangles in the scene, degenerate ones included.
    pub triangles: u64,
    /// Octree nodes, inner and leaves.
    pub octree_nodes: u64,
    /// Octree build time, seconds.
    pub octree_build_s: f64,
    /// The caustic pass's time, seconds (0 when it did not run): part of preparing the scene, like the octree.
    pub caustic_pass_s: f64,
    /// Beams the caustic pass traced (every step of every beam).
    pub caustic_beams: u64,
    /// Caustic triangles stored on the receivers.
    pub caustic_triangles: u64,
    /// The flux the caustic pass could not place, as a fraction of the flux it launched: the cost of its
    /// subdivision limit.
    pub caustic_lost_fraction: f64,
    /// Everything the caustic pass counted, fluxes included.
    pub caustics: CausticStats,
    /// Rays traced, by kind.
    pub rays: RayCounts,
    /// All rays traced.
    pub rays_total: u64,
    /// Time spent rendering tiles (not loading, building or writing), seconds.
    pub render_s: f64,
    /// Millions of rays of all kinds per second of `render_s`.
    pub mrays_per_s: f64,
    /// The whole command, from start to the image on disk, seconds.
    pub wall_s: f64,
}

impl RenderReport {
    /// The one line `farm render` ends with.
    pub fn summary_line(&self) -> String {
        let rays = &self.rays;
        format!(
            "{}: {} triangles, octree {} nodes built in {:.3} s; caustics {:.3} s: {} beams, {} subdivisions, \
             {} caustic triangles, {:.3}% of the flux lost; {}x{} at {}{}: rays {} primary, {} shadow, \
             {} reflected, {} refracted ({} total) in {:.3} s on {} threads = {:.2} Mrays/s; wall {:.3} s; \
             wrote {}",
            self.scene,
            self.triangles,
            self.octree_nodes,
            self.octree_build_s,
            self.caustic_pass_s,
            self.caustic_beams,
            self.caustics.subdivisions,
            self.caustic_triangles,
            100.0 * self.caustic_lost_fraction,
            self.width,
            self.height,
            self.sampling,
            self.adaptive_summary(),
            rays.primary,
            rays.shadow,
            rays.reflected,
            rays.refracted,
            self.rays_total,
            self.render_s,
            self.threads,
            self.mrays_per_s,
            self.wall_s,
            self.output,
        )
    }
}

impl RenderReport {
    /// With adaptive sampling, where its rays went: ` (2.41 rays a pixel; levels 0: 91.2%, 1: 3.0%, ...)`.
    fn adaptive_summary(&self) -> String {
        if self.levels.is_empty() {
            return String::new();
        }
        let histogram = LevelHistogram::from_counts(&self.levels);
        format!(" ({})", histogram.summary(self.rays_per_pixel))
    }
}

/// Renders the image and writes it (and the JSON report if asked for).
pub fn run(args: &RenderArgs) -> anyhow::Result<RenderReport> {
    let started = Instant::now();
    let format = args.image.format()?;
    let scene = match &args.image.scene {
        Some(path) => Scene::from_file(path)?,
        None => default_scene().context("loading the built-in default scene")?,
    };
    let threads = farm_startup::threads(args.threads);
    for warning in &scene.warnings {
        eprintln!("farm: warning: {warning}");
    }
    let settings = args.image.overrides().apply(&scene.render)?;
    if args.sampling_map.is_some() && settings.sampling == Sampling::Grid {
        bail!("--sampling-map draws the levels of adaptive sampling, and this render samples a grid (add --sampling adaptive)");
    }
    let triangles = scene.triangles.len() as u64;
    let caustic_params = CausticParams { quality: settings.caustic_quality, threads, ..CausticParams::default() };
    let prepared = PreparedScene::prepare_with(scene, &caustic_params);
    let build = *prepared.octree().stats();
    let caustics = *prepared.caustics().stats();

    let options = LocalOptions { threads, tile_size: args.tile_size };
    let tiles = Tile::grid(settings.width, settings.height, args.tile_size.max(1)).count();
    let progress = ProgressBar::new(tiles as u64);
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} tiles, {elapsed} elapsed, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let rendering = Instant::now();
    let rendered = render_image(&prepared, &settings, options, &|_| progress.inc(1));
    let render_s = rendering.elapsed().as_secs_f64();
    progress.finish_and_clear();
    let rendered = rendered?;

    write_image(&ViewTransform::for_output(&settings, format).image(&rendered.image), format, &args.image.output)?;
    let levels = rendered.sampling_map.as_ref().map(|map| map.histogram());
    if let (Some(path), Some(map)) = (&args.sampling_map, &rendered.sampling_map) {
        std::fs::write(path, map.png()?).with_context(|| format!("writing the sampling map to {}", path.display()))?;
    }
    let rays_total = rendered.rays.total();
    let pixels = f64::from(settings.width) * f64::from(settings.height);
    let report = RenderReport {
        scene: args.image.scene_name(),
        output: args.image.output.display().to_string(),
        width: settings.width,
        height: settings.height,
        spp: settings.spp,
        sampling: settings.sampling_label(),
        rays_per_pixel: rendered.rays.primary as f64 / pixels,
        levels: levels.map_or(Vec::new(), |levels| levels.counts().to_vec()),
        max_depth: settings.max_depth,
        threads,
        tile_size: args.tile_size,
        triangles,
        octree_nodes: build.nodes,
        octree_build_s: build.build_seconds,
        caustic_pass_s: caustics.pass_seconds,
        caustic_beams: caustics.beams,
        caustic_triangles: caustics.caustic_triangles,
        caustic_lost_fraction: caustics.lost_fraction(),
        caustics,
        rays: rendered.rays,
        rays_total,
        render_s,
        mrays_per_s: rays_total as f64 / render_s.max(1e-9) / 1e6,
        wall_s: started.elapsed().as_secs_f64(),
    };
    if let Some(path) = &args.stats_json {
        let json = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, json + "\n").with_context(|| format!("writing the statistics to {}", path.display()))?;
    }
    Ok(report)
}
