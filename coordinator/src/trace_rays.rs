//! `farm trace-rays`: nearest hits for a file of rays, in the raw formats of `../shared/peers/raykit.py`.
//!
//! Loading and building are timed apart from tracing, so `trace_s` and `mrays_per_s` measure the traversal and
//! the triangle test alone, as raykit's Embree figures do.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use farm_core::geometry::{Hit, TriangleTest};
use farm_core::octree::{Octree, OctreeParams, RayScratch, Traversal};
use farm_core::rays;
use serde::Serialize;

/// What to trace and how.
#[derive(Debug, Clone)]
pub struct TraceRaysArgs {
    /// The mesh: triangle i is the i-th triangle of the OBJ after fan-splitting.
    pub mesh: PathBuf,
    /// The rays, 6 f32 each.
    pub rays: PathBuf,
    /// Where the hits go, an i32 and an f32 each.
    pub hits: PathBuf,
    /// Tracing threads.
    pub threads: usize,
    /// The ray-triangle test.
    pub test: TriangleTest,
    /// The octree traversal.
    pub traversal: Traversal,
    /// The octree's build parameters (the test among them is overridden by `test`).
    pub octree: OctreeParams,
}

/// The JSON line printed last.
#[derive(Debug, Serialize)]
pub struct TraceRaysReport {
    pub triangles: u64,
    pub rays: u64,
    pub hits: u64,
    pub threads: usize,
    pub test: TriangleTest,
    pub traversal: &'static str,
    pub load_s: f64,
    pub build_s: f64,
    pub trace_s: f64,
    pub mrays_per_s: f64,
    pub octree_nodes: u64,
    pub octree_references: u64,
    pub octree_depth: u32,
    pub octree_memory_bytes: u64,
    pub voxels_per_ray: f64,
    pub tests_per_ray: f64,
}

pub fn run(args: &TraceRaysArgs) -> anyhow::Result<TraceRaysReport> {
    let loading = Instant::now();
    let mesh = farm_core::scene::load_obj_triangles(&args.mesh)?;
    let rays = rays::read_rays(&args.rays)?;
    let load_s = loading.elapsed().as_secs_f64();

    let octree = Octree::build(&mesh.positions, OctreeParams { test: args.test, ..args.octree });
    let threads = args.threads.max(1);
    let mut hits: Vec<Option<Hit>> = vec![None; rays.len()];
    let chunk = rays.len().div_ceil(threads * 64).max(1);
    let tracing = Instant::now();
    let work = std::sync::Mutex::new(rays.chunks(chunk).zip(hits.chunks_mut(chunk)));
    let stats = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut scratch = RayScratch::new(&octree);
                    loop {
                        let next = match work.lock() {
                            Ok(mut queue) => queue.next(),
                            Err(_) => None,
                        };
                        let Some((ray_chunk, hit_chunk)) = next else { break };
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
    rays::write_hits(&args.hits, &hits).with_context(|| "writing the hits")?;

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
