//! `farm trace-rays`: nearest hits for a file of rays, in the raw formats of `../shared/peers/raykit.py`.
//!
//! Loading and building are timed apart from tracing, so `trace_s` and `mrays_per_s` measure the traversal and
//! the triangle test alone, as raykit's Embree figures do.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use farm_core::geometry::{Hit, TriangleTest};
use farm_core::octree::{Octree, OctreeParams, RayScratch, SimdPath, Traversal};
use serde::Serialize;

use farm_core::rays::{read_rays, write_hits};

/// What to trace and how: `farm trace-rays`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TraceRaysArgs {
    /// The mesh (OBJ); triangle i is the i-th triangle of the file after fan-splitting polygons.
    pub mesh: PathBuf,
    /// Rays: 6 little-endian f32 each (origin, direction).
    pub rays: PathBuf,
    /// Where to write the hits: an i32 triangle index (-1 for a miss) and an f32 distance each.
    pub hits: PathBuf,
    /// Tracing threads (default: all cores).
    #[arg(long)]
    pub threads: Option<u32>,
    /// Ray-triangle test: glassner (the seed's) or watertight.
    #[arg(long, default_value = "watertight")]
    pub test: TriangleTest,
    /// Octree traversal: seed (step and re-descend) or robust (front to back, exact).
    #[arg(long, default_value = "robust")]
    pub traversal: Traversal,
    /// A voxel holding more triangles than this is split.
    #[arg(long, default_value_t = OctreeParams::default().leaf_threshold)]
    pub leaf_threshold: u32,
    /// The deepest level of the octree (the root is 0; at most 32); default: adapted to the mesh's extent
    /// against its triangles' size, at least 10.
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Trace consecutive rays of the file as packets of 8 (robust traversal only): the same hits, to the bit.
    #[arg(long)]
    pub packets: bool,
}

/// The JSON line printed last.
#[derive(Debug, Serialize)]
pub struct TraceRaysReport {
    /// Triangles in the mesh, degenerate ones included.
    pub triangles: u64,
    /// Rays read.
    pub rays: u64,
    /// Rays that hit a triangle.
    pub hits: u64,
    /// Tracing threads.
    pub threads: usize,
    /// The ray-triangle test used.
    pub test: TriangleTest,
    /// The octree traversal used.
    pub traversal: &'static str,
    /// The traversal's SIMD path (`TILEFARM_SIMD`; every path gives the same hits).
    pub simd: &'static str,
    /// Whether consecutive rays were traced as packets of 8.
    pub packets: bool,
    /// Reading the mesh and the rays, seconds.
    pub load_s: f64,
    /// Building the octree, seconds.
    pub build_s: f64,
    /// Tracing alone, seconds: what raykit's Embree figures measure.
    pub trace_s: f64,
    /// Millions of rays per second of `trace_s`.
    pub mrays_per_s: f64,
    /// Octree nodes, inner and leaves.
    pub octree_nodes: u64,
    /// Triangle references in the leaves (a triangle may sit in several).
    pub octree_references: u64,
    /// The deepest level reached.
    pub octree_depth: u32,
    /// The octree's memory.
    pub octree_memory_bytes: u64,
    /// Voxels visited per ray, on average.
    pub voxels_per_ray: f64,
    /// Ray-triangle tests per ray, on average.
    pub tests_per_ray: f64,
}

/// Loads the mesh and the rays, builds the octree, traces every ray and writes the hits.
pub fn run(args: &TraceRaysArgs) -> anyhow::Result<TraceRaysReport> {
    let loading = Instant::now();
    let mesh = farm_core::scene::load_obj_triangles(&args.mesh)?;
    let rays = read_rays(&args.rays)?;
    if args.packets && args.traversal != Traversal::Robust {
        anyhow::bail!("--packets needs the robust traversal (the seed's steps one ray at a time)");
    }
    let load_s = loading.elapsed().as_secs_f64();

    let params = OctreeParams { leaf_threshold: args.leaf_threshold, max_depth: args.max_depth, test: args.test };
    let octree = Octree::build(&mesh.positions, params);
    let threads = farm_startup::threads(args.threads).max(1);
    let mut hits: Vec<Option<Hit>> = vec![None; rays.len()];
    let chunk = rays.len().div_ceil(threads * 64).max(1);
    let tracing = Instant::now();
    let work = std::sync::Mutex::new(rays.chunks(chunk).zip(hits.chunks_mut(chunk)));
    let stats = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut scratch = RayScratch::new();
                    loop {
                        let next = match work.lock() {
                            Ok(mut queue) => queue.next(),
                            Err(_) => None,
                        };
                        let Some((ray_chunk, hit_chunk)) = next else { break };
                        if args.packets {
                            octree.nearest_packet(ray_chunk, f32::INFINITY, &mut scratch, hit_chunk);
                            continue;
                        }
                        for (ray, hit) in ray_chunk.iter().zip(hit_chunk.iter_mut()) {
                            *hit = octree.nearest(ray, f32::INFINITY, args.traversal, &mut scratch);
                        }
                    }
                    scratch.stats
                })
            })
            .collect();
        workers
            .into_iter()
            .filter_map(|w| w.join().ok())
            .fold((0u64, 0u64), |acc, s| (acc.0 + s.voxels_visited, acc.1 + s.triangle_tests))
    });
    let trace_s = tracing.elapsed().as_secs_f64();
    write_hits(&args.hits, &hits).with_context(|| "writing the hits")?;

    let build = octree.stats();
    let n = rays.len().max(1) as f64;
    Ok(TraceRaysReport {
        triangles: mesh.positions.len() as u64,
        rays: rays.len() as u64,
        hits: hits.iter().filter(|h| h.is_some()).count() as u64,
        threads,
        test: args.test,
        traversal: match args.traversal {
            Traversal::Robust => "robust",
            Traversal::Seed => "seed",
        },
        simd: SimdPath::current().name(),
        packets: args.packets,
        load_s,
        build_s: build.build_seconds,
        trace_s,
        mrays_per_s: rays.len() as f64 / trace_s.max(1e-9) / 1e6,
        octree_nodes: build.nodes,
        octree_references: build.references,
        octree_depth: build.depth,
        octree_memory_bytes: build.memory_bytes,
        voxels_per_ray: stats.0 as f64 / n,
        tests_per_ray: stats.1 as f64 / n,
    })
}
