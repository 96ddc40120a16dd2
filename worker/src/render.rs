//! The render threads: each takes the next lease from the [`WorkQueue`], renders it with the core's
//! [`render_tile_with`] (keeping one [`RayScratch`] per thread while the scene stays the same), turns the
//! pixels into the image file's samples with the core's encoder
//! ([`ImageFormat::samples`](farm_core::render::ImageFormat::samples)), through the job's [`ViewTransform`] first
//! as `farm render` does, and hands the result to the connection with what the tile cost: its rays, its primary
//! rays and, with adaptive sampling, its pixels by level.

use std::sync::Arc;
use std::thread::JoinHandle;

use farm_core::octree::RayScratch;
use farm_core::render::{render_tile_with, LevelHistogram, Tile, ViewTransform};
use farm_proto::blob::SceneHash;
use farm_proto::pb::TileResult;
use tokio::sync::mpsc::UnboundedSender;

use crate::queue::{Assignment, Finished, WorkQueue};

/// Starts `threads` render threads.
pub fn spawn_threads(
    threads: usize,
    queue: &Arc<WorkQueue>,
    results: &UnboundedSender<Finished>,
) -> std::io::Result<Vec<JoinHandle<()>>> {
    (0..threads.max(1))
        .map(|index| {
            let (queue, results) = (Arc::clone(queue), results.clone());
            std::thread::Builder::new().name(format!("render-{index}")).spawn(move || render_loop(&queue, &results))
        })
        .collect()
}

/// One thread's life: until the queue closes.
fn render_loop(queue: &WorkQueue, results: &UnboundedSender<Finished>) {
    let mut scratch: Option<(SceneHash, RayScratch)> = None;
    while let Some(assignment) = queue.pop() {
        let lease = assignment.lease_ref();
        if queue.is_revoked(lease.job_id) {
            queue.finish(&lease);
            continue;
        }
        let result = render(&assignment, &mut scratch);
        let finished = Finished { instance: assignment.job.instance, session: assignment.job.session, result };
        if queue.finish(&lease) && results.send(finished).is_err() {
            return;
        }
    }
}

/// Renders one leased tile into its result.
fn render(assignment: &Assignment, scratch: &mut Option<(SceneHash, RayScratch)>) -> TileResult {
    let job = &assignment.job;
    let lease = &assignment.lease;
    let scratch = match scratch {
        Some((hash, scratch)) if *hash == job.scene_hash => scratch,
        _ => &mut scratch.insert((job.scene_hash, RayScratch::new())).1,
    };
    let tile = Tile { x: lease.x, y: lease.y, width: lease.width, height: lease.height };
    let mut result =
        TileResult { job_id: lease.job_id, tile: lease.tile, attempt: lease.attempt, ..TileResult::default() };
    match render_tile_with(&job.scene, &job.settings, tile, scratch) {
        Ok(pixels) => {
            let view = ViewTransform::for_output(&job.settings, job.format);
            result.samples = job.format.samples(&view.pixels(&pixels.pixels)).into();
            result.rays = pixels.rays.total();
            result.primary_rays = pixels.rays.primary;
            // Counts a level at most, rather than a byte a pixel: the coordinator only sums them.
            let mut levels = LevelHistogram::default();
            levels.add_levels(&pixels.levels);
            result.levels = levels.counts().to_vec();
        }
        Err(error) => result.error = error.to_string(),
    }
    result
}
