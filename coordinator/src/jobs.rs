//! [`Job`]: one image being rendered: its settings, its tiles' states, its queue of tiles to hand out, its
//! finished samples, and every change of its state. Nothing else writes a job; the farm asks it.
//!
//! ```text
//!            take                  deliver (the last tile)          encoded
//! Queued ──────────> Running ─────────────────────────> Encoding ──────────> Done
//!    │                  │ ^ give back (a lease expired,         │ encoder error: Failed
//!    │                  │ │ released, its worker gone, failed)  │
//!    └──── stop ────────┴─┴──────────> Cancelled (farm cancel), Failed (a tile failed on 3 workers) <──┘
//!
//! restore, after a restart: a finished job as it was; an unfinished one with the tiles the store has
//! (Running if it has any), waiting for its scene (`restart`, then `attach_scene`) or its encoding.
//! ```
//!
//! A tile that fails is handed out again, but never to a worker it failed on; once it has failed on
//! [`MAX_TILE_FAILURES`] different workers the job fails with their reasons. A worker that failed
//! [`MAX_WORKER_FAILURES`] tiles of a job gets no more tiles of it.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;

use bytes::Bytes;
use farm_core::render::{ImageFormat, Tile};
use farm_core::scene::{RenderSettings, Sampling};

use crate::cost::{Cost, Reported};
use crate::film::{Comparison, Film, FilmSamples};
use crate::film_budget::FilmBudget;
use crate::film_spill::FilmError;
use crate::ids::{BundleHash, JobId, JobState, WorkerId};
use crate::scenes::PreparedEntry;
use crate::store::{JobRecord, TileRecord};
use crate::tile_grid::TileGrid;
use crate::tile_order::CenterOut;
use crate::time_left::TimeLeft;

/// The number of different workers a tile may fail on before its job fails.
pub const MAX_TILE_FAILURES: usize = 3;
/// The number of tiles of one job a worker may fail before it gets no more of that job.
pub const MAX_WORKER_FAILURES: u32 = 3;
/// The most bytes of a worker's reason for a failed tile that a job keeps: the reasons become the job's error,
/// which every listing carries.
const MAX_REASON_BYTES: usize = 512;

/// Where one tile is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TileState {
    /// Waiting in the job's queue.
    Pending,
    /// Held by a lease (the farm's lease table says whose, and until when).
    Leased,
    /// Its samples are in the film.
    Done,
}

/// One tile's bookkeeping, from when it is first handed out (a tile never handed out has none: pending, no
/// attempts).
#[derive(Debug, Clone, Copy)]
struct TileSlot {
    /// Where it is.
    state: TileState,
    /// How many times it was handed out: the last lease's attempt number.
    attempts: u32,
    /// Who got the last lease: its result, even a repeat after the tile is done, is its own to send.
    holder: WorkerId,
}

/// What a job is made from, as submitted (and as stored, for a restart).
#[derive(Debug, Clone)]
pub struct JobRequest {
    /// How `farm jobs` names it.
    pub label: String,
    /// Higher runs first.
    pub priority: i32,
    /// The settings it renders with, overrides applied and checked; `None` for a stored job whose settings no
    /// longer decode, which is restored failed, to be seen and deleted.
    pub settings: Option<RenderSettings>,
    /// The settings as the bytes a lease carries.
    pub settings_bytes: Bytes,
    /// The tile side.
    pub tile_size: u32,
    /// The image file's format, whose samples the tiles come back as.
    pub format: ImageFormat,
    /// The bundle the scene was prepared from, which the store keeps for a restart.
    pub bundle: BundleHash,
    /// Who submitted it, as the client declared it (empty: unknown), for the monitor and `farm jobs`.
    pub submitter: String,
    /// Whether it is held back (`farm pause`): no tile goes out while it is.
    pub paused: bool,
}

/// What the monitor shows of a job's scene: known once the scene is prepared (for a job restored after a
/// restart, once it is prepared again; never for one that finished before the restart).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SceneFacts {
    /// The scene file's name inside its bundle.
    pub name: String,
    /// The scene's triangles.
    pub triangles: usize,
    /// Its loading warnings.
    pub warnings: Vec<String>,
}

/// What a job says about itself: for `farm jobs`, the watchers and the logs.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSummary {
    /// Its id.
    pub id: JobId,
    /// Where it is.
    pub state: JobState,
    /// How `farm jobs` names it.
    pub label: String,
    /// Its settings (`None`: they no longer decode).
    pub settings: Option<RenderSettings>,
    /// The tile side.
    pub tile_size: u32,
    /// Higher runs first.
    pub priority: i32,
    /// The image file's format.
    pub format: ImageFormat,
    /// Tiles done.
    pub tiles_done: u32,
    /// Tiles in all.
    pub tiles_total: u32,
    /// Workers holding its leases now.
    pub workers_active: usize,
    /// What the tiles done cost: rays, primary rays, pixels, levels.
    pub cost: Cost,
    /// Seconds of rendering left, predicted from the work left ([`TimeLeft`]); `None` while unknown (no tile
    /// done since it started, paused) and once every tile is in.
    pub eta_s: Option<f64>,
    /// Seconds since it was submitted.
    pub queued_s: f64,
    /// Seconds from its first tile out to its end (or to now).
    pub running_s: f64,
    /// Seconds from its first tile out to its last tile in: the rendering alone.
    pub render_s: f64,
    /// Why it failed.
    pub error: Option<String>,
    /// The size of its image file, once done and kept in memory.
    pub result_bytes: u64,
    /// Who submitted it, as the client declared it.
    pub submitter: String,
    /// Whether it is paused.
    pub paused: bool,
    /// Its scene, as far as known.
    pub scene: SceneFacts,
}

/// What a result for a tile did to its job.
#[derive(Debug)]
pub enum Delivery {
    /// The job was cancelled or failed while the result was on its way: nothing to do, and nothing wrong.
    Stopped,
    /// A failure report, taken.
    Failed(TileFailure),
    /// The job is encoding or done: its samples left memory, so the result is compared with the store's copy.
    AfterEnd(Bytes),
    /// The tile was done already: how this copy compares with the first.
    Duplicate(Comparison),
    /// The film could not keep the samples (its spill file failed), which failed the job with this message.
    FilmFailed(String),
    /// The samples were taken: the job's last tile when `last` (the job is encoding now).
    Taken {
        /// Whether every tile is in now.
        last: bool,
    },
}

/// What a failure report did.
#[derive(Debug, Default)]
pub struct TileFailure {
    /// The worker has now failed [`MAX_WORKER_FAILURES`] tiles of the job: it gets no more of them.
    pub worker_shut_out: bool,
    /// The tile has failed on [`MAX_TILE_FAILURES`] workers, which failed the job with this message.
    pub job_failed: Option<String>,
}

/// What a restored job needs to go on after a restart.
#[derive(Debug)]
pub enum Restart {
    /// Nothing: it is finished, or has its scene.
    Nothing,
    /// Every tile is in: encode these samples.
    Encode(FilmSamples),
    /// Its scene, prepared again from this stored bundle.
    Prepare(BundleHash),
}

/// A job.
#[derive(Debug)]
pub struct Job {
    /// Its id.
    id: JobId,
    /// What it was made from.
    request: JobRequest,
    /// The prepared scene: `None` once the job is finished, and while a resumed job's scene is prepared again.
    scene: Option<Arc<PreparedEntry>>,
    /// Where it is.
    state: JobState,
    /// When it was submitted.
    submitted: Instant,
    /// When its first tile was handed out.
    started: Option<Instant>,
    /// When its last tile came in.
    rendered: Option<Instant>,
    /// When it finished.
    finished: Option<Instant>,
    /// The tiles, each computed from its index.
    grid: TileGrid,
    /// The state of each tile handed out so far (or restored done), by index: a job's bookkeeping grows with
    /// the tiles handed out, never with the tiles it has.
    slots: HashMap<u32, TileSlot>,
    /// The tiles never handed out, centre first; skips tiles restored done from the store.
    order: CenterOut,
    /// Tiles given back, to hand out again before the order's next: may hold indices whose tile has since been
    /// done (a late result of an expired lease), dropped when reached.
    returned: VecDeque<u32>,
    /// Tiles done.
    done: u32,
    /// What the tiles done cost.
    cost: Cost,
    /// The rays of the tiles restored from the store, which this coordinator's running time did not trace: its
    /// rays per second leave them out.
    restored_rays: u64,
    /// The finished tiles' work by region, from which the work left is predicted.
    time_left: TimeLeft,
    /// The finished tiles' samples.
    film: Film,
    /// The encoded image file, once done (until the farm stops keeping it in memory).
    result: Option<Bytes>,
    /// Why it failed.
    error: Option<String>,
    /// Leases of this job that expired, by (tile, attempt), with their holder: the tile's slot names only the
    /// last holder, and an expired lease's late result is still its holder's own, not a forgery.
    ended: HashMap<(u32, u32), WorkerId>,
    /// The workers each failing tile failed on, with their reasons.
    failures: HashMap<u32, Vec<(WorkerId, String)>>,
    /// Tiles of this job each worker failed.
    worker_failures: HashMap<WorkerId, u32>,
    /// Its scene's name, triangles and warnings, for the monitor: kept after the scene itself is dropped.
    facts: SceneFacts,
    /// A finished job's image reduced for the monitor's preview, made by the encoder from the same samples;
    /// dropped with the image file ([`Job::forget_result`]).
    preview: Option<Arc<crate::preview::PreviewImage>>,
}

impl Job {
    /// A queued job with every tile pending, rendering `scene`, its film held within `budget`.
    pub fn new(id: JobId, request: JobRequest, scene: Arc<PreparedEntry>, budget: Arc<FilmBudget>) -> Job {
        let mut job = Job::laid_out(id, request, budget);
        job.facts.triangles = scene.triangles;
        job.facts.warnings = scene.warnings.clone();
        job.scene = Some(scene);
        job
    }

    /// A job read back from the store after a restart: a finished one as it was (a done one with the `totals`
    /// stored with its image file), an unfinished one with the stored `tiles` that fit it, waiting for its scene
    /// (see [`Job::restart`]). Also returns how many stored tiles did not fit.
    pub fn restore(
        id: JobId,
        request: JobRequest,
        state: JobState,
        error: Option<String>,
        tiles: &[TileRecord],
        totals: &Reported,
        budget: Arc<FilmBudget>,
    ) -> (Job, usize) {
        let mut job = Job::laid_out(id, request, budget);
        if state.is_finished() {
            job.error = error;
            if state == JobState::Done {
                job.done = job.tile_count();
                let (width, height) = job.grid.image();
                job.cost = Cost::of_done_job(totals, u64::from(width) * u64::from(height));
            }
            job.finish(state);
            // Nothing of a finished job's film survives a restart.
            job.film.clear();
            return (job, 0);
        }
        let restored = tiles.iter().filter(|tile| job.restore_tile(tile)).count();
        if job.done > 0 {
            job.state = JobState::Running;
            job.started = Some(Instant::now());
        }
        (job, tiles.len() - restored)
    }

    /// A queued job with its tiles laid out and every one pending, without a scene.
    fn laid_out(id: JobId, request: JobRequest, budget: Arc<FilmBudget>) -> Job {
        let (width, height) = request.settings.map_or((0, 0), |settings| (settings.width, settings.height));
        let grid = TileGrid::new(width, height, request.tile_size);
        let film = Film::new(width, height, request.format, budget);
        Job {
            id,
            request,
            scene: None,
            state: JobState::Queued,
            submitted: Instant::now(),
            started: None,
            rendered: None,
            finished: None,
            grid,
            slots: HashMap::new(),
            order: CenterOut::new(grid),
            returned: VecDeque::new(),
            done: 0,
            cost: Cost::default(),
            restored_rays: 0,
            time_left: TimeLeft::new(grid),
            film,
            result: None,
            error: None,
            ended: HashMap::new(),
            failures: HashMap::new(),
            worker_failures: HashMap::new(),
            facts: SceneFacts::default(),
            preview: None,
        }
    }

    /// Its id.
    pub fn id(&self) -> JobId {
        self.id
    }

    /// Where it is.
    pub fn state(&self) -> JobState {
        self.state
    }

    /// What it was made from.
    pub fn request(&self) -> &JobRequest {
        &self.request
    }

    /// Its prepared scene, while it has one.
    pub fn scene(&self) -> Option<&Arc<PreparedEntry>> {
        self.scene.as_ref()
    }

    /// Whether it hands out tiles: active, with its scene, and not paused.
    pub fn hands_out_tiles(&self) -> bool {
        self.state.is_active() && self.scene.is_some() && !self.request.paused
    }

    /// Sets the priority of an unfinished job; the caller files it again (see
    /// [`JobQueue::set_priority`](crate::farm::queue::JobQueue::set_priority)). False for a finished job.
    pub fn set_priority(&mut self, priority: i32) -> bool {
        if self.state.is_finished() {
            return false;
        }
        self.request.priority = priority;
        true
    }

    /// Pauses or resumes an unfinished job; false (nothing changed) for a finished one. A paused job keeps its
    /// state (queued or running): pausing only stops tiles going out.
    pub fn set_paused(&mut self, paused: bool) -> bool {
        if self.state.is_finished() {
            return false;
        }
        self.request.paused = paused;
        true
    }

    /// The workers that failed [`MAX_WORKER_FAILURES`] tiles of this job and get no more of it.
    pub fn shut_out(&self) -> impl Iterator<Item = WorkerId> + '_ {
        self.worker_failures.iter().filter(|(_, failed)| **failed >= MAX_WORKER_FAILURES).map(|(worker, _)| *worker)
    }

    /// Its tile grid: columns, rows and the side of a tile.
    pub fn grid(&self) -> TileGrid {
        self.grid
    }

    /// Whether tile `index` is done (false for an index outside the grid). A finished job keeps no per-tile
    /// states: a done job's tiles are all done, a cancelled or failed one's are not known any more.
    pub fn tile_done(&self, index: u32) -> bool {
        match self.state {
            JobState::Done | JobState::Encoding => index < self.tile_count(),
            _ => self.tile_state(index) == TileState::Done,
        }
    }

    /// The scene's facts, as far as known.
    pub fn facts(&self) -> &SceneFacts {
        &self.facts
    }

    /// Names the scene file (known from the bundle, at submission or when a restored job's is read back).
    pub fn set_scene_name(&mut self, name: String) {
        self.facts.name = name;
    }

    /// The samples of the rectangle `rect` of the film, copied, while the film holds them (a running job's, a
    /// cancelled one's); `None` when it holds none.
    pub fn film_region(&self, rect: &Tile) -> Option<Result<Vec<u8>, FilmError>> {
        self.film.region(rect)
    }

    /// The finished image reduced for the preview, while kept.
    pub fn preview(&self) -> Option<&Arc<crate::preview::PreviewImage>> {
        self.preview.as_ref()
    }

    /// Keeps the encoder's reduced image of a done job (dropped with the image file).
    pub fn set_preview(&mut self, preview: Arc<crate::preview::PreviewImage>) {
        if self.state == JobState::Done && self.result.is_some() {
            self.preview = Some(preview);
        }
    }

    /// Its image file, while it is kept in memory.
    pub fn result(&self) -> Option<&Bytes> {
        self.result.as_ref()
    }

    /// Why it failed.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Tiles done.
    pub fn tiles_done(&self) -> u32 {
        self.done
    }

    /// Rays traced for the tiles done.
    pub fn summary_rays(&self) -> u64 {
        self.cost.rays
    }

    /// What the tiles done cost, for the store to keep with a done job's image file.
    pub fn cost(&self) -> &Cost {
        &self.cost
    }

    /// How its pixels are sampled (the grid for a job whose settings no longer decode: it renders nothing).
    fn sampling(&self) -> Sampling {
        self.request.settings.map_or(Sampling::Grid, |settings| settings.sampling)
    }

    /// Seconds of rendering left: the rays predicted for the tiles not done, at the rays per second this
    /// coordinator has traced for the job so far. `None` while unknown (no tile done since it started, paused),
    /// and once every tile is in.
    fn eta_s(&mut self, now: Instant) -> Option<f64> {
        if !matches!(self.state, JobState::Queued | JobState::Running) || self.request.paused {
            return None;
        }
        let rays_left = self.time_left.rays_left(now)?;
        let traced = self.cost.rays.saturating_sub(self.restored_rays);
        let running_s = self.running_seconds();
        if traced == 0 || running_s <= 0.0 {
            return None;
        }
        Some(rays_left / (traced as f64 / running_s))
    }

    /// The number of tiles (a job has at most `u32::MAX`: [`Limits`](crate::limits::Limits) refuses more).
    pub fn tile_count(&self) -> u32 {
        u32::try_from(self.grid.count()).unwrap_or(u32::MAX)
    }

    /// Tile `index`'s state: a tile never handed out is pending.
    fn tile_state(&self, index: u32) -> TileState {
        self.slots.get(&index).map_or(TileState::Pending, |slot| slot.state)
    }

    /// Seconds from its first tile out to its end, or to now.
    pub fn running_seconds(&self) -> f64 {
        match (self.started, self.finished) {
            (Some(started), Some(finished)) => finished.saturating_duration_since(started).as_secs_f64(),
            (Some(started), None) => started.elapsed().as_secs_f64(),
            _ => 0.0,
        }
    }

    /// What it says about itself, with `workers_active` workers holding its leases. Mutable because the time left
    /// is predicted again here when that is due ([`TimeLeft::rays_left`]): every watcher and listing of the job
    /// shares one prediction, made at most every [`REFRESH`](crate::time_left::REFRESH).
    pub fn summary(&mut self, workers_active: usize) -> JobSummary {
        let eta_s = self.eta_s(Instant::now());
        let running_s = self.running_seconds();
        let render_s = match (self.started, self.rendered) {
            (Some(started), Some(rendered)) => rendered.saturating_duration_since(started).as_secs_f64(),
            _ => running_s,
        };
        JobSummary {
            id: self.id,
            state: self.state,
            label: self.request.label.clone(),
            settings: self.request.settings,
            tile_size: self.request.tile_size,
            priority: self.request.priority,
            format: self.request.format,
            tiles_done: self.done,
            tiles_total: self.tile_count(),
            workers_active,
            cost: self.cost,
            eta_s,
            queued_s: self.submitted.elapsed().as_secs_f64(),
            running_s,
            render_s,
            error: self.error.clone(),
            result_bytes: self.result.as_ref().map_or(0, |file| file.len() as u64),
            submitter: self.request.submitter.clone(),
            paused: self.request.paused,
            scene: self.facts.clone(),
        }
    }

    /// The job as the store keeps it.
    pub fn record(&self) -> JobRecord {
        JobRecord {
            id: self.id,
            label: self.request.label.clone(),
            priority: self.request.priority,
            settings: self.request.settings_bytes.clone(),
            tile_size: self.request.tile_size,
            format: self.request.format,
            bundle: self.request.bundle,
            state: self.state,
            error: self.error.clone(),
            renderer: farm_proto::version::RENDERER_VERSION.to_owned(),
            submitter: self.request.submitter.clone(),
            paused: self.request.paused,
        }
    }

    /// Take: the next tile to hand out to `worker` (its index, attempt number and rectangle), marked leased.
    /// Tiles that failed on this worker are skipped and stay at the front of the queue for the others; a
    /// worker that failed [`MAX_WORKER_FAILURES`] tiles of the job gets none.
    pub fn take_tile(&mut self, worker: WorkerId) -> Option<(u32, u32, Tile)> {
        if !self.hands_out_tiles() || !self.accepts(worker) {
            return None;
        }
        // Given-back tiles first, in the order they came back; those that failed on this worker stay for others.
        self.returned.retain(|&index| self.slots.get(&index).is_some_and(|slot| slot.state == TileState::Pending));
        let failed_here =
            |index: &u32| self.failures.get(index).is_some_and(|failed| failed.iter().any(|(by, _)| *by == worker));
        if let Some(position) = self.returned.iter().position(|index| !failed_here(index)) {
            let index = self.returned.remove(position)?;
            return self.lease_slot(index, worker);
        }
        // A tile never handed out cannot have failed; one restored done is skipped.
        while let Some(index) = self.order.next() {
            if self.tile_state(index) == TileState::Pending {
                return self.lease_slot(index, worker);
            }
        }
        None
    }

    /// Whether `worker` may get tiles of this job: it has not failed too many of them.
    fn accepts(&self, worker: WorkerId) -> bool {
        self.worker_failures.get(&worker).is_none_or(|&failed| failed < MAX_WORKER_FAILURES)
    }

    /// Marks a pending tile leased; returns it with its attempt number.
    fn lease_slot(&mut self, index: u32, worker: WorkerId) -> Option<(u32, u32, Tile)> {
        let tile = self.grid.tile(index)?;
        let slot = self.slots.entry(index).or_insert(TileSlot { state: TileState::Pending, attempts: 0, holder: 0 });
        slot.state = TileState::Leased;
        slot.attempts += 1;
        slot.holder = worker;
        if self.state == JobState::Queued {
            self.state = JobState::Running;
            self.started = Some(Instant::now());
        }
        Some((index, slot.attempts, tile))
    }

    /// Give back: a leased tile goes back to the front of the queue, so it is redone before anything else.
    pub fn give_back(&mut self, index: u32) {
        if let Some(slot) = self.slots.get_mut(&index) {
            if slot.state == TileState::Leased {
                slot.state = TileState::Pending;
                self.returned.push_front(index);
            }
        }
    }

    /// A lease of this job expired: its tile is given back, and the holder's late result still counts.
    pub fn lease_expired(&mut self, index: u32, attempt: u32, worker: WorkerId) {
        self.ended.insert((index, attempt), worker);
        self.give_back(index);
    }

    /// Deliver: `worker`'s result for attempt `attempt` at tile `index`: its samples and what it reports the
    /// tile cost, or why it could not render the tile (`Err`, which names the worker). `lease_held` says whether
    /// the worker still holds that lease, so a failed tile goes back to the queue. The `Err` of the return is why
    /// the result is refused; then nothing changed.
    pub fn deliver(
        &mut self,
        index: u32,
        attempt: u32,
        worker: WorkerId,
        outcome: Result<(Bytes, &Reported), String>,
        lease_held: bool,
    ) -> Result<Delivery, String> {
        let Some(tile) = self.grid.tile(index) else {
            return Err(format!("job {} has no tile {index}", self.id));
        };
        if attempt == 0 {
            return Err("that attempt was never handed out".into());
        }
        if matches!(self.state, JobState::Cancelled | JobState::Failed) {
            return Ok(Delivery::Stopped);
        }
        if self.state == JobState::Done {
            // Its per-tile bookkeeping is gone (see `finish`): a late copy is only compared with the store's.
            return match outcome {
                Ok((samples, _)) if samples.len() == self.film.tile_bytes(&tile) => Ok(Delivery::AfterEnd(samples)),
                Ok(_) | Err(_) => Ok(Delivery::Stopped),
            };
        }
        let Some(slot) = self.slots.get(&index).copied().filter(|slot| attempt <= slot.attempts) else {
            return Err("that attempt was never handed out".into());
        };
        if !self.was_given(index, attempt, worker) {
            return Err("this worker does not hold that attempt".into());
        }
        let (samples, reported) = match outcome {
            Ok(taken) => taken,
            Err(reason) => return Ok(Delivery::Failed(self.tile_failed(index, tile, worker, reason, lease_held))),
        };
        if samples.len() != self.film.tile_bytes(&tile) {
            return Err(format!(
                "{} bytes of samples, but the tile's are {}",
                samples.len(),
                self.film.tile_bytes(&tile)
            ));
        }
        let cost = reported.check(&tile, self.sampling())?;
        if !self.state.is_active() {
            return Ok(Delivery::AfterEnd(samples));
        }
        if slot.state == TileState::Done {
            return Ok(match self.film.compare(&tile, &samples) {
                Ok(comparison) => Delivery::Duplicate(comparison),
                Err(error) => self.film_failed(error),
            });
        }
        if let Err(error) = self.film.insert(&tile, &samples) {
            return Ok(self.film_failed(error));
        }
        if let Some(slot) = self.slots.get_mut(&index) {
            slot.state = TileState::Done;
        }
        self.done += 1;
        self.cost.add(&cost);
        self.time_left.finished(index, cost.pixels, cost.rays);
        let last = self.done == self.tile_count();
        if last {
            self.state = JobState::Encoding;
            self.rendered = Some(Instant::now());
        }
        Ok(Delivery::Taken { last })
    }

    /// The film's spill file failed: the job fails with why (its other tiles cannot be kept either).
    fn film_failed(&mut self, error: FilmError) -> Delivery {
        let message = error.to_string();
        self.stop(JobState::Failed, Some(message.clone()));
        Delivery::FilmFailed(message)
    }

    /// Whether [`Job::deliver`] would take `worker`'s samples, `bytes` long, and `reported` figures for attempt
    /// `attempt` at tile `index`, changing nothing: the farm commits those to the store first, so no tile is done
    /// here that the store does not have.
    pub fn would_take(&self, index: u32, attempt: u32, worker: WorkerId, bytes: usize, reported: &Reported) -> bool {
        let Some(tile) = self.grid.tile(index) else { return false };
        let open = self.slots.get(&index).is_some_and(|slot| attempt <= slot.attempts && slot.state != TileState::Done);
        self.state.is_active()
            && attempt != 0
            && open
            && self.was_given(index, attempt, worker)
            && bytes == self.film.tile_bytes(&tile)
            && reported.check(&tile, self.sampling()).is_ok()
    }

    /// Whether `worker` was given attempt `attempt` at tile `index`: its result for it is legitimate, however
    /// late.
    fn was_given(&self, index: u32, attempt: u32, worker: WorkerId) -> bool {
        let latest = self.slots.get(&index).is_some_and(|slot| slot.attempts == attempt && slot.holder == worker);
        latest || self.ended.get(&(index, attempt)) == Some(&worker)
    }

    /// A worker could not render a tile: the tile goes back for another worker, unless it has now failed on
    /// [`MAX_TILE_FAILURES`] workers, which fails the job with their reasons.
    fn tile_failed(
        &mut self,
        index: u32,
        tile: Tile,
        worker: WorkerId,
        reason: String,
        lease_held: bool,
    ) -> TileFailure {
        if lease_held {
            self.give_back(index);
        }
        let reason = shortened(reason, MAX_REASON_BYTES);
        let failed = self.failures.entry(index).or_default();
        if !failed.iter().any(|(by, _)| *by == worker) {
            failed.push((worker, reason));
        }
        let workers_failed = failed.len();
        let reasons: Vec<String> = failed.iter().map(|(_, reason)| reason.clone()).collect();
        let failed_here = self.worker_failures.entry(worker).or_insert(0);
        *failed_here += 1;
        let worker_shut_out = *failed_here == MAX_WORKER_FAILURES;
        let done = self.tile_state(index) == TileState::Done;
        if workers_failed < MAX_TILE_FAILURES || done {
            return TileFailure { worker_shut_out, job_failed: None };
        }
        let message = format!(
            "tile {index} at ({}, {}) failed on {workers_failed} workers: {}",
            tile.x,
            tile.y,
            reasons.join("; ")
        );
        self.stop(JobState::Failed, Some(message.clone()));
        TileFailure { worker_shut_out, job_failed: Some(message) }
    }

    /// The samples of a job whose last tile is in, for the encoder; the film is empty afterwards.
    pub fn take_samples(&mut self) -> FilmSamples {
        self.film.take()
    }

    /// Encoded: the encoder's outcome for an encoding job (the file, or why it failed); false, and nothing
    /// changed, if the job stopped meanwhile.
    pub fn encoded(&mut self, outcome: Result<Bytes, String>) -> bool {
        if self.state != JobState::Encoding {
            return false;
        }
        match outcome {
            Ok(file) => {
                self.result = Some(file);
                self.finish(JobState::Done);
            }
            Err(error) => {
                self.error = Some(error);
                self.finish(JobState::Failed);
            }
        }
        true
    }

    /// Stop: ends an unfinished job as cancelled or failed (with why).
    pub fn stop(&mut self, end: JobState, error: Option<String>) {
        self.error = error;
        self.finish(end);
    }

    /// Marks the job finished in `state`, dropping what it no longer needs.
    fn finish(&mut self, state: JobState) {
        self.state = state;
        self.finished = Some(Instant::now());
        self.returned.clear();
        // Nothing is handed out any more: the per-tile bookkeeping goes too (late results find no slot and are
        // told so, as for a cancelled job), and so does the order.
        self.slots = HashMap::new();
        self.order = CenterOut::new(TileGrid::new(0, 0, 1));
        // The scene cache keeps the scene for later jobs if it is worth keeping; a finished job needs none.
        self.scene = None;
        self.time_left.clear();
        // A cancelled job keeps its finished tiles for `farm fetch --partial`, as long as the farm keeps
        // results ([`Job::forget_result`]).
        if state != JobState::Done && state != JobState::Cancelled {
            self.film.clear();
        }
    }

    /// The image file, or a cancelled job's finished tiles, are no longer kept in memory (the store, if any,
    /// still has a done job's file).
    pub fn forget_result(&mut self) {
        self.result = None;
        self.preview = None;
        self.film.clear();
    }

    /// A cancelled job's image as far as it got: the samples of its finished tiles, the others black; `None`
    /// once they are no longer kept.
    pub fn partial_samples(&self) -> Option<Result<FilmSamples, FilmError>> {
        if self.state != JobState::Cancelled {
            return None;
        }
        self.film.snapshot()
    }

    /// Puts back a tile finished before a restart; false (and nothing changed) if the record does not fit.
    fn restore_tile(&mut self, record: &TileRecord) -> bool {
        let index = record.tile;
        let Some(tile) = self.grid.tile(index) else { return false };
        if self.tile_state(index) == TileState::Done || record.samples.len() != self.film.tile_bytes(&tile) {
            return false;
        }
        let cost = match record.cost.check(&tile, self.sampling()) {
            Ok(cost) => cost,
            Err(reason) => {
                tracing::warn!(job = self.id, tile = index, %reason, "a stored tile's figures do not fit it; it is rendered again");
                return false;
            }
        };
        if let Err(error) = self.film.insert(&tile, &record.samples) {
            tracing::warn!(job = self.id, tile = index, %error, "a stored tile cannot be put back; it is rendered again");
            return false;
        }
        self.slots.insert(index, TileSlot { state: TileState::Done, attempts: 0, holder: 0 });
        self.done += 1;
        self.cost.add(&cost);
        self.restored_rays += cost.rays;
        self.time_left.finished(index, cost.pixels, cost.rays);
        true
    }

    /// What a restored job needs to go on: an unfinished one without its scene has every tile (encode it) or
    /// needs its scene prepared again.
    pub fn restart(&mut self) -> Restart {
        if !self.state.is_active() || self.scene.is_some() {
            return Restart::Nothing;
        }
        if self.done == self.tile_count() {
            self.state = JobState::Encoding;
            return Restart::Encode(self.film.take());
        }
        Restart::Prepare(self.request.bundle)
    }

    /// A resumed job's scene, prepared again: it hands out its missing tiles from now on. False, and nothing
    /// changed, if it stopped meanwhile.
    pub fn attach_scene(&mut self, scene: Arc<PreparedEntry>) -> bool {
        if !self.state.is_active() {
            return false;
        }
        self.facts.triangles = scene.triangles;
        self.facts.warnings = scene.warnings.clone();
        self.scene = Some(scene);
        true
    }

    /// The film, for tests that look at the stored samples.
    #[cfg(test)]
    pub fn film(&self) -> &Film {
        &self.film
    }

    /// A tile's rectangle, for tests.
    #[cfg(test)]
    pub fn tile(&self, index: u32) -> Option<Tile> {
        self.grid.tile(index)
    }
}

/// `text` cut to at most `limit` bytes at a character boundary, marked as cut.
fn shortened(mut text: String, limit: usize) -> String {
    if text.len() <= limit {
        return text;
    }
    let mut end = limit;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    text.truncate(end);
    text.push_str("...");
    text
}
