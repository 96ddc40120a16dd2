//! [`Job`]: one image being rendered: its settings, its tiles' states, its queue of tiles to hand out, and its
//! finished samples.
//!
//! ```text
//! Queued ──first lease──> Running ──last tile──> Encoding ──file made──> Done
//!    └───────────┴── cancel ──> Cancelled      (a tile error, or an encoder error: Failed)
//! ```
//!
//! A tile that fails is handed out again, but never to a worker it failed on; once it has failed on
//! [`MAX_TILE_FAILURES`] different workers the job fails with their reasons. A worker that failed
//! [`MAX_WORKER_FAILURES`] tiles of a job gets no more tiles of it.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;

use bytes::Bytes;
use farm_core::render::Tile;
use farm_core::scene::RenderSettings;
use farm_proto::samples::SampleFormat;

use crate::scene_cache::{BundleHash, PreparedEntry};
use crate::store::{JobRecord, TileRecord};
use crate::tile_order::center_out;
use crate::tile_store::TileStore;
use crate::workers::WorkerId;

/// The number of different workers a tile may fail on before its job fails.
pub const MAX_TILE_FAILURES: usize = 3;
/// The number of tiles of one job a worker may fail before it gets no more of that job.
pub const MAX_WORKER_FAILURES: u32 = 3;

/// A job's id, given at submission, counting from 1.
pub type JobId = u64;

/// Where a job is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobState {
    /// Submitted, no tile handed out yet.
    Queued,
    /// Tiles are being rendered.
    Running,
    /// Every tile is in; the image file is being encoded.
    Encoding,
    /// The image file is ready to fetch.
    Done,
    /// Stopped by an error, which the job keeps.
    Failed,
    /// Stopped by `farm cancel`.
    Cancelled,
}

impl JobState {
    /// Whether the job still hands out tiles.
    pub fn is_active(self) -> bool {
        matches!(self, JobState::Queued | JobState::Running)
    }

    /// Whether the job will not change any more.
    pub fn is_finished(self) -> bool {
        matches!(self, JobState::Done | JobState::Failed | JobState::Cancelled)
    }

    /// The state in words, for messages.
    pub fn name(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Encoding => "encoding",
            JobState::Done => "done",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// The state named by [`JobState::name`].
    pub fn from_name(name: &str) -> Option<JobState> {
        [JobState::Queued, JobState::Running, JobState::Encoding, JobState::Done, JobState::Failed, JobState::Cancelled]
            .into_iter()
            .find(|state| state.name() == name)
    }
}

/// Where one tile is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TileState {
    /// Waiting in the job's queue.
    Pending,
    /// Held by a lease (the lease table says whose).
    Leased,
    /// Its samples are in the store.
    Done,
}

/// One tile's bookkeeping.
#[derive(Debug, Clone, Copy)]
pub struct TileSlot {
    /// Where it is.
    pub state: TileState,
    /// How many times it was handed out: the last lease's attempt number.
    pub attempts: u32,
    /// Who got the last lease: its result, even a repeat after the tile is done, is its own to send.
    pub holder: WorkerId,
}

/// What a job is made from, as submitted.
#[derive(Debug)]
pub struct JobRequest {
    /// How `farm jobs` names it.
    pub label: String,
    /// Higher runs first.
    pub priority: i32,
    /// The settings it renders with, overrides applied and checked.
    pub settings: RenderSettings,
    /// The settings as the bytes a lease carries.
    pub settings_bytes: Bytes,
    /// The tile side.
    pub tile_size: u32,
    /// The samples tiles come back as, which fixes the output file's format.
    pub format: SampleFormat,
    /// The prepared scene: `None` once the job is finished, and while a resumed job's scene is prepared again.
    pub scene: Option<Arc<PreparedEntry>>,
    /// The bundle the scene was prepared from, which the store keeps for a restart.
    pub bundle: BundleHash,
}

/// A job.
#[derive(Debug)]
pub struct Job {
    /// Its id.
    pub id: JobId,
    /// What it was made from.
    pub request: JobRequest,
    /// Where it is.
    pub state: JobState,
    /// When it was submitted.
    pub submitted: Instant,
    /// When its first tile was handed out.
    pub started: Option<Instant>,
    /// When its last tile came in.
    pub rendered: Option<Instant>,
    /// When it finished.
    pub finished: Option<Instant>,
    /// The tiles, in grid order (a tile's index is its position here).
    pub tiles: Vec<Tile>,
    /// Each tile's state, by index.
    pub slots: Vec<TileSlot>,
    /// Tiles to hand out, centre first; may hold indices whose tile has since been done (skipped when reached).
    pub pending: VecDeque<u32>,
    /// Tiles done.
    pub done: u32,
    /// Rays traced for the tiles done.
    pub rays: u64,
    /// The finished tiles' samples.
    pub store: TileStore,
    /// The encoded image file, once done.
    pub result: Option<Bytes>,
    /// Why it failed.
    pub error: Option<String>,
    /// Leases of this job that expired, by (tile, attempt), with their holder: the tile's slot names only the
    /// last holder, and an expired lease's late result is still its holder's own, not a forgery.
    pub ended: HashMap<(u32, u32), WorkerId>,
    /// The workers each failing tile failed on, with their reasons.
    pub failures: HashMap<u32, Vec<(WorkerId, String)>>,
    /// Tiles of this job each worker failed.
    pub worker_failures: HashMap<WorkerId, u32>,
}

impl Job {
    /// A queued job with every tile pending.
    pub fn new(id: JobId, request: JobRequest) -> Job {
        let (width, height) = (request.settings.width, request.settings.height);
        let tiles: Vec<Tile> = Tile::grid(width, height, request.tile_size).collect();
        let pending = center_out(&tiles, width, height).into();
        let slots = vec![TileSlot { state: TileState::Pending, attempts: 0, holder: 0 }; tiles.len()];
        let store = TileStore::new(width, height, request.format);
        Job {
            id,
            request,
            state: JobState::Queued,
            submitted: Instant::now(),
            started: None,
            rendered: None,
            finished: None,
            tiles,
            slots,
            pending,
            done: 0,
            rays: 0,
            store,
            result: None,
            error: None,
            ended: HashMap::new(),
            failures: HashMap::new(),
            worker_failures: HashMap::new(),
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
        }
    }

    /// Whether `worker` was given attempt `attempt` at tile `index`: its result for it is legitimate, however
    /// late.
    pub fn was_given(&self, index: u32, attempt: u32, worker: WorkerId) -> bool {
        let latest =
            self.slots.get(index as usize).is_some_and(|slot| slot.attempts == attempt && slot.holder == worker);
        latest || self.ended.get(&(index, attempt)) == Some(&worker)
    }

    /// Whether `worker` may get tiles of this job: it has not failed too many of them.
    pub fn accepts(&self, worker: WorkerId) -> bool {
        self.worker_failures.get(&worker).is_none_or(|&failed| failed < MAX_WORKER_FAILURES)
    }

    /// The number of tiles.
    pub fn tile_count(&self) -> u32 {
        self.tiles.len() as u32
    }

    /// The next tile to hand out to `worker`, marked leased with its attempt number. Tiles that failed on this
    /// worker are skipped and stay at the front of the queue for the others.
    pub fn next_tile_for(&mut self, worker: WorkerId) -> Option<(u32, u32)> {
        let mut skipped = Vec::new();
        let mut found = None;
        while let Some(index) = self.pending.pop_front() {
            if self.slots.get(index as usize).is_none_or(|slot| slot.state != TileState::Pending) {
                continue;
            }
            if self.failures.get(&index).is_some_and(|failed| failed.iter().any(|(by, _)| *by == worker)) {
                skipped.push(index);
                continue;
            }
            found = self.lease_slot(index, worker);
            break;
        }
        for index in skipped.into_iter().rev() {
            self.pending.push_front(index);
        }
        found
    }

    /// Marks a pending tile leased; returns it with its attempt number.
    fn lease_slot(&mut self, index: u32, worker: WorkerId) -> Option<(u32, u32)> {
        let slot = self.slots.get_mut(index as usize)?;
        slot.state = TileState::Leased;
        slot.attempts += 1;
        slot.holder = worker;
        if self.state == JobState::Queued {
            self.state = JobState::Running;
            self.started = Some(Instant::now());
        }
        Some((index, slot.attempts))
    }

    /// Puts back a tile finished before a restart; false (and nothing changed) if the record does not fit.
    pub fn restore_tile(&mut self, record: &TileRecord) -> bool {
        let index = record.tile as usize;
        let (Some(slot), Some(tile)) = (self.slots.get_mut(index), self.tiles.get(index)) else { return false };
        if slot.state == TileState::Done || record.samples.len() != self.store.tile_bytes(tile) {
            return false;
        }
        self.store.insert(tile, &record.samples);
        slot.state = TileState::Done;
        self.done += 1;
        self.rays += record.rays;
        true
    }

    /// Puts a leased tile back at the front of the queue, so it is redone before anything else.
    pub fn requeue(&mut self, index: u32) {
        if let Some(slot) = self.slots.get_mut(index as usize) {
            if slot.state == TileState::Leased {
                slot.state = TileState::Pending;
                self.pending.push_front(index);
            }
        }
    }

    /// Whether tiles are waiting to be handed out (ignoring stale queue entries, which are rare).
    pub fn has_pending(&self) -> bool {
        self.state.is_active() && !self.pending.is_empty()
    }

    /// Marks the job finished in `state`, dropping what it no longer needs.
    pub fn finish(&mut self, state: JobState) {
        self.state = state;
        self.finished = Some(Instant::now());
        self.pending.clear();
        // The scene cache keeps the scene for later jobs if it is worth keeping; a finished job needs none.
        self.request.scene = None;
        if state != JobState::Done {
            self.store.clear();
        }
    }
}
