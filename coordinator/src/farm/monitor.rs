//! What the web monitor reads of the farm beyond `farm jobs`' listing: a job's tiles (done, leased and by whom),
//! a region of its preview, and every worker with its state, including the ones that left. Each read holds the
//! lock for a copy bounded by its caller's limits; reducing a preview happens after the lock is released.

use std::time::{Duration, Instant};

use farm_core::render::Tile;

use super::Farm;
use crate::error::FarmError;
use crate::ids::{JobId, JobState, WorkerId};
use crate::preview::{self, PreviewImage};

/// A job's tiles as the monitor draws them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TileView {
    /// The image's size.
    pub width: u32,
    /// The image's height.
    pub height: u32,
    /// The tile side.
    pub tile_size: u32,
    /// Tiles in a row.
    pub columns: u32,
    /// Rows of tiles.
    pub rows: u32,
    /// One bit per tile, by index (bit `i % 8` of byte `i / 8`): done; `None` when the job has more tiles
    /// than the caller's bound (the page then draws no grid).
    pub done: Option<Vec<u8>>,
    /// Leased tiles and their holders, at most the caller's bound.
    pub leased: Vec<(u32, WorkerId)>,
}

/// How a worker is doing, as the monitor shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorkerState {
    /// It holds leases.
    Rendering,
    /// It holds none.
    Idle,
    /// Joined, but not heard from for longer than a lease lives: its leases are going back.
    Silent,
    /// Its connection ended while it held leases (killed, crashed, cut off).
    Lost,
    /// It left with nothing in hand.
    Gone,
}

impl WorkerState {
    /// The name the API and the page use.
    pub fn name(self) -> &'static str {
        match self {
            WorkerState::Rendering => "rendering",
            WorkerState::Idle => "idle",
            WorkerState::Silent => "silent",
            WorkerState::Lost => "lost",
            WorkerState::Gone => "gone",
        }
    }
}

/// A worker, joined or departed.
#[derive(Debug, Clone)]
pub struct WorkerView {
    /// Its id.
    pub id: WorkerId,
    /// What it calls itself.
    pub name: String,
    /// Where it connected from.
    pub address: String,
    /// Its rendering threads.
    pub threads: u32,
    /// How it is doing.
    pub state: WorkerState,
    /// Leases it holds.
    pub leases: usize,
    /// Tiles it returned that were accepted.
    pub tiles_done: u64,
    /// Rays traced for them.
    pub rays: u64,
    /// The jobs it gets no more tiles of, having failed too many.
    pub blocked_jobs: Vec<JobId>,
    /// The names (or short hashes) of the scenes it was given tiles of lately.
    pub scenes: Vec<String>,
    /// Seconds since it was last heard from (joined), or since it left (departed).
    pub seconds_ago: f64,
}

impl Farm {
    /// Job `id`'s tiles: which are done (when it has at most `max_grid` tiles), and up to `max_leased` leased
    /// ones with their holders.
    pub fn tile_view(&self, id: JobId, max_grid: u32, max_leased: usize) -> Result<TileView, FarmError> {
        let state = self.lock();
        let job = state.jobs.get(id).ok_or(FarmError::NoJob(id))?;
        let grid = job.grid();
        let (width, height) = grid.image();
        let count = job.tile_count();
        let done = (count <= max_grid).then(|| {
            let mut bits = vec![0_u8; count.div_ceil(8) as usize];
            for index in 0..count {
                if job.tile_done(index) {
                    if let Some(byte) = bits.get_mut((index / 8) as usize) {
                        *byte |= 1 << (index % 8);
                    }
                }
            }
            bits
        });
        let leased = state.leases.of_job(id, max_leased);
        Ok(TileView {
            width,
            height,
            tile_size: job.request().tile_size,
            columns: grid.columns(),
            rows: grid.rows(),
            done,
            leased,
        })
    }

    /// The preview pixels `rect` of job `id` (clipped to its preview), from the film while the job runs (or was
    /// cancelled), from the encoder's reduced image once it is done. A region whose blocks cover more than
    /// `max_image_pixels` image pixels is refused: that bounds the samples copied under the lock.
    pub fn preview(&self, id: JobId, rect: Tile, max_image_pixels: usize) -> Result<PreviewImage, FarmError> {
        let (region, format, factor, samples) = {
            let state = self.lock();
            let job = state.jobs.get(id).ok_or(FarmError::NoJob(id))?;
            let Some(settings) = job.request().settings else {
                return Err(FarmError::Expired(format!("job {id} has no image to preview (its settings are lost)")));
            };
            let (width, height) = (settings.width, settings.height);
            let region = preview::region(width, height, rect.x, rect.y, rect.width, rect.height)
                .ok_or_else(|| FarmError::Limit(format!("the region lies outside job {id}'s preview")))?;
            if let Some(whole) = job.preview() {
                return Ok(whole.crop(&region.preview));
            }
            if region.image.pixel_count() > max_image_pixels {
                return Err(FarmError::Limit(format!(
                    "the region covers {} of the image's pixels, more than {max_image_pixels} at once; ask for \
                     a smaller one",
                    region.image.pixel_count()
                )));
            }
            let samples = match job.film_region(&region.image) {
                Some(Ok(samples)) => samples,
                Some(Err(error)) => return Err(FarmError::WrongState(format!("reading job {id}'s film: {error}"))),
                // Nothing arrived yet: black, as the film would be.
                None if matches!(job.state(), JobState::Queued | JobState::Running) => Vec::new(),
                // The encoder has the samples; the reduced image comes with the file.
                None if job.state() == JobState::Encoding => {
                    return Err(FarmError::WrongState(format!("job {id} is being encoded; its preview comes with it")))
                }
                None => {
                    return Err(FarmError::Expired(format!(
                        "job {id}'s preview is no longer kept (it is {}; the coordinator keeps the last {} images \
                         in memory, --keep-results)",
                        job.state().name(),
                        self.config.keep_results
                    )))
                }
            };
            (region, job.request().format, preview::factor(width, height), samples)
        };
        let samples =
            if samples.is_empty() { vec![0; region.image.pixel_count() * format.pixel_bytes()] } else { samples };
        Ok(preview::reduce(&samples, format, &region, factor))
    }

    /// Every joined worker and the latest that left, by id.
    pub fn worker_views(&self) -> Vec<WorkerView> {
        let state = self.lock();
        let now = Instant::now();
        let silent_after = self.config.lease_timeout.max(Duration::from_millis(100));
        let mut blocked: std::collections::HashMap<WorkerId, Vec<JobId>> = std::collections::HashMap::new();
        for job in state.jobs.iter().filter(|job| !job.state().is_finished()) {
            for worker in job.shut_out() {
                blocked.entry(worker).or_default().push(job.id());
            }
        }
        let scene_name = |(hash, name): &([u8; 32], String)| {
            if name.is_empty() {
                farm_proto::blob::short_hex(hash)
            } else {
                format!("{name} ({})", farm_proto::blob::short_hex(hash))
            }
        };
        let mut views: Vec<WorkerView> = state
            .workers
            .iter()
            .map(|(id, worker)| {
                let leases = state.leases.count_of(id);
                let quiet = now.saturating_duration_since(worker.last_seen);
                let worker_state = match (leases, quiet > silent_after) {
                    (0, _) => WorkerState::Idle,
                    (_, true) => WorkerState::Silent,
                    (_, false) => WorkerState::Rendering,
                };
                WorkerView {
                    id,
                    name: worker.name.clone(),
                    address: worker.address.clone(),
                    threads: worker.threads,
                    state: worker_state,
                    leases,
                    tiles_done: worker.tiles_done,
                    rays: worker.rays,
                    blocked_jobs: blocked.remove(&id).unwrap_or_default(),
                    scenes: worker.scenes.iter().map(scene_name).collect(),
                    seconds_ago: quiet.as_secs_f64(),
                }
            })
            .collect();
        views.extend(state.workers.departed().map(|departed| WorkerView {
            id: departed.id,
            name: departed.name.clone(),
            address: departed.address.clone(),
            threads: departed.threads,
            state: if departed.lost { WorkerState::Lost } else { WorkerState::Gone },
            leases: 0,
            tiles_done: departed.tiles_done,
            rays: 0,
            blocked_jobs: Vec::new(),
            scenes: Vec::new(),
            seconds_ago: now.saturating_duration_since(departed.left).as_secs_f64(),
        }));
        views.sort_by_key(|view| view.id);
        views
    }

    /// Every job's progress (tiles done, rays) and whether it is finished, for the throughput history.
    pub fn progress(&self) -> Vec<(JobId, u32, u64, bool)> {
        let state = self.lock();
        state
            .jobs
            .iter()
            .map(|job| (job.id(), job.tiles_done(), job.summary_rays(), job.state().is_finished()))
            .collect()
    }

    /// Every joined worker's accepted tiles and rays, for the last-minute rates.
    pub fn worker_counts(&self) -> Vec<(WorkerId, u64, u64)> {
        let state = self.lock();
        state.workers.iter().map(|(id, worker)| (id, worker.tiles_done, worker.rays)).collect()
    }
}
