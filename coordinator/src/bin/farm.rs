//! `farm`: the tilefarm command-line client.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use farm_coordinator::trace_rays::{self, TraceRaysArgs};
use farm_core::geometry::TriangleTest;
use farm_core::octree::{OctreeParams, Traversal};

#[derive(Parser)]
#[command(name = "farm", version, about = "tilefarm: a distributed Whitted-style tile-render farm")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
        /// The deepest level of the octree (the root is 0; at most 32).
        #[arg(long, default_value_t = OctreeParams::default().max_depth)]
        max_depth: u32,
    },
}

fn main() {
    if let Err(error) = run(Cli::parse()) {
        eprintln!("farm: {error:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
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
    }
    Ok(())
}
