//! `farm`: the tilefarm command-line client.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use farm_coordinator::client::connect::DEFAULT_COORDINATOR;
use farm_coordinator::client::fetch::{self, FetchArgs};
use farm_coordinator::client::jobs::{self, state_name};
use farm_coordinator::client::progress::require_done;
use farm_coordinator::client::submit::{self, SubmitArgs, SubmitOutcome};
use farm_coordinator::render_cmd::{self, RenderArgs};
use farm_coordinator::trace_rays::{self, TraceRaysArgs};
use farm_core::geometry::TriangleTest;
use farm_core::octree::{OctreeParams, Traversal};
use farm_core::render::{LocalOptions, RenderOverrides};
use farm_proto::dial::{Dial, Token};

#[derive(Parser)]
#[command(name = "farm", version, about = "tilefarm: a distributed Whitted-style tile-render farm")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Renders a scene on this machine's cores and writes a PNG (sRGB) or EXR (linear); prints one summary line.
    Render {
        /// The scene file (TOML); without one, the built-in Cornell box with a mirror and a glass ball.
        scene: Option<PathBuf>,
        /// The image to write: .png (8-bit sRGB, or 16-bit with --png16) or .exr (linear float).
        #[arg(short, long, default_value = "render.png")]
        output: PathBuf,
        /// Image width in pixels (default: the width in the scene file).
        #[arg(long)]
        width: Option<u32>,
        /// Image height in pixels (default: the scene's).
        #[arg(long)]
        height: Option<u32>,
        /// Samples per pixel, a perfect square: n*n samples on a grid (default: the scene's).
        #[arg(long)]
        spp: Option<u32>,
        /// Reflection/refraction bounce limit (default: the scene's).
        #[arg(long)]
        max_depth: Option<u32>,
        /// Rendering threads (default: all cores).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        threads: Option<u32>,
        /// Tile side in pixels; changes the speed, never the image.
        #[arg(long, default_value_t = LocalOptions::DEFAULT_TILE_SIZE)]
        #[arg(value_parser = clap::value_parser!(u32).range(1..))]
        tile: u32,
        /// Write a 16-bit PNG instead of an 8-bit one.
        #[arg(long)]
        png16: bool,
        /// Also write the summary as JSON to this file.
        #[arg(long)]
        stats_json: Option<PathBuf>,
    },
    /// Nearest hits for a file of rays (the raw formats of shared/peers/raykit.py); prints one JSON line last.
    TraceRays {
        /// The mesh (OBJ); triangle i is the i-th triangle of the file after fan-splitting polygons.
        mesh: PathBuf,
        /// Rays: 6 little-endian f32 each (origin, direction).
        rays: PathBuf,
        /// Where to write the hits: an i32 triangle index (-1 for a miss) and an f32 distance each.
        hits: PathBuf,
        /// Tracing threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Ray-triangle test: glassner (the seed's) or watertight.
        #[arg(long, default_value = "watertight")]
        test: TriangleTest,
        /// Octree traversal: seed (step and re-descend) or robust (front to back, exact).
        #[arg(long, default_value = "robust")]
        traversal: Traversal,
        /// A voxel holding more triangles than this is split.
        #[arg(long, default_value_t = OctreeParams::default().leaf_threshold)]
        leaf_threshold: u32,
        /// The deepest level of the octree (the root is 0; at most 32); default: adapted to the mesh's extent
        /// against its triangles' size, at least 10.
        #[arg(long)]
        max_depth: Option<u32>,
    },
    /// Renders a scene on a farm: uploads it and every file it references, shows progress, writes the image.
    Submit {
        /// The scene file (TOML); without one, the built-in Cornell box.
        scene: Option<PathBuf>,
        /// The image to write: .png (8-bit sRGB, or 16-bit with --png16) or .exr (linear float).
        #[arg(short, long, default_value = "render.png")]
        output: PathBuf,
        /// Image width in pixels (default: the scene's).
        #[arg(long)]
        width: Option<u32>,
        /// Image height in pixels (default: the scene's).
        #[arg(long)]
        height: Option<u32>,
        /// Samples per pixel, a perfect square (default: the scene's).
        #[arg(long)]
        spp: Option<u32>,
        /// Reflection/refraction bounce limit (default: the scene's).
        #[arg(long)]
        max_depth: Option<u32>,
        /// Tile side in pixels (default: the coordinator's); changes the speed, never the image.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        tile: Option<u32>,
        /// Write a 16-bit PNG instead of an 8-bit one.
        #[arg(long)]
        png16: bool,
        /// Jobs with a higher priority get tiles first; equal priorities run in submission order.
        #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
        priority: i32,
        /// Queue the job, print its id and return; collect it later with `farm fetch ID -o OUT`.
        #[arg(long)]
        detach: bool,
        #[command(flatten)]
        farm: FarmArgs,
    },
    /// Lists the coordinator's jobs and counters.
    Jobs {
        #[command(flatten)]
        farm: FarmArgs,
    },
    /// Follows a job with a progress bar until it finishes.
    Watch {
        /// The job's id.
        id: u64,
        #[command(flatten)]
        farm: FarmArgs,
    },
    /// Waits for a job to finish and writes its image.
    Fetch {
        /// The job's id.
        id: u64,
        /// The image to write; its extension must match the job's format (.png or .exr).
        #[arg(short, long, default_value = "render.png")]
        output: PathBuf,
        #[command(flatten)]
        farm: FarmArgs,
    },
    /// Cancels a job: its tiles are no longer handed out, and its workers drop them at once.
    Cancel {
        /// The job's id.
        id: u64,
        #[command(flatten)]
        farm: FarmArgs,
    },
}

/// Where the farm commands find the coordinator.
#[derive(Args)]
struct FarmArgs {
    /// The coordinator's URL (https:// for TLS).
    #[arg(long, env = "FARM_COORDINATOR", default_value = DEFAULT_COORDINATOR)]
    coordinator: String,
    /// The farm's shared token (visible to `ps`: prefer --token-file or FARM_TOKEN).
    #[arg(long, value_name = "TOKEN")]
    token: Option<String>,
    /// A file holding the token (trailing whitespace trimmed). Without --token or this, FARM_TOKEN is read.
    #[arg(long, value_name = "PATH")]
    token_file: Option<PathBuf>,
    /// The CA certificate (PEM) that signed an https coordinator's certificate.
    #[arg(long, value_name = "PEM")]
    tls_ca: Option<PathBuf>,
}

impl FarmArgs {
    /// The coordinator and how to reach it.
    fn dial(&self) -> anyhow::Result<Dial> {
        let token = Token::resolve(self.token.as_deref(), self.token_file.as_deref())?;
        let tls_ca = match &self.tls_ca {
            Some(path) => Some(std::fs::read(path).with_context(|| format!("reading --tls-ca {}", path.display()))?),
            None => None,
        };
        Ok(Dial { url: self.coordinator.clone(), token, tls_ca })
    }
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // Help and version are not errors; clap prints them as they are.
        Err(error) if !error.use_stderr() => error.exit(),
        Err(error) => {
            // clap's own message spans several lines (usage, a hint); its first line says what is wrong.
            let rendered = error.render().to_string();
            let first = rendered.lines().next().unwrap_or("bad arguments");
            eprintln!("farm: {} (see farm --help)", first.trim_start_matches("error: "));
            std::process::exit(2);
        }
    };
    if let Err(error) = run(cli) {
        eprintln!("farm: {}", one_line(&error));
        std::process::exit(1);
    }
}

/// The error and its causes on one line, like `{:#}`, but leaving out a cause whose text the line already
/// holds: the core's errors put their source's text in their own message, and it should show once.
fn one_line(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line.replace('\n', "; ")
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render { scene, output, width, height, spp, max_depth, threads, tile, png16, stats_json } => {
            let threads = match threads {
                Some(threads) => threads as usize,
                None => std::thread::available_parallelism().map_or(1, |n| n.get()),
            };
            let args = RenderArgs {
                scene,
                output,
                overrides: RenderOverrides { width, height, spp, max_depth },
                threads,
                tile_size: tile,
                png16,
                stats_json,
            };
            println!("{}", render_cmd::run(&args)?.summary_line());
        }
        Command::TraceRays { mesh, rays, hits, threads, test, traversal, leaf_threshold, max_depth } => {
            let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let args = TraceRaysArgs {
                mesh,
                rays,
                hits,
                threads,
                test,
                traversal,
                octree: OctreeParams { leaf_threshold, max_depth, test },
            };
            let report = trace_rays::run(&args)?;
            println!("{}", serde_json::to_string(&report)?);
        }
        Command::Submit { scene, output, width, height, spp, max_depth, tile, png16, priority, detach, farm } => {
            let args = SubmitArgs {
                coordinator: farm.dial()?,
                scene,
                output,
                overrides: RenderOverrides { width, height, spp, max_depth },
                tile_size: tile,
                png16,
                priority,
                detach,
            };
            match block_on(submit::run(&args))? {
                SubmitOutcome::Queued(id) => println!("{id}"),
                SubmitOutcome::Written { summary, .. } => println!("{summary}"),
            }
        }
        Command::Jobs { farm } => print!("{}", jobs::format_listing(&block_on(jobs::list(&farm.dial()?))?)),
        Command::Watch { id, farm } => {
            let status = block_on(jobs::watch(&farm.dial()?, id))?;
            println!("job {id}: {}, {}/{} tiles", state_name(status.state()), status.tiles_done, status.tiles_total);
            require_done(&status)?;
        }
        Command::Fetch { id, output, farm } => {
            let args = FetchArgs { coordinator: farm.dial()?, job: id, output };
            let bytes = block_on(fetch::run(&args))?;
            println!("job {id}: wrote {} ({bytes} bytes)", args.output.display());
        }
        Command::Cancel { id, farm } => {
            let state = block_on(jobs::cancel(&farm.dial()?, id))?;
            match state {
                farm_proto::pb::JobState::Cancelled => println!("job {id} cancelled"),
                other => println!("job {id} had finished already: {}", state_name(other)),
            }
        }
    }
    Ok(())
}

/// Runs a farm command on a single-threaded runtime: the client only waits on the network.
fn block_on<T>(future: impl std::future::Future<Output = anyhow::Result<T>>) -> anyhow::Result<T> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(future)
}
