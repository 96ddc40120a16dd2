//! [`Job`]: one image being rendered: its settings, its tiles' states, its queue of tiles to hand out, and its
//! finished samples.
//!
//! ```text
//! Queued ──first lease──> Running ──last tile──> Encoding ──file made──> Done
//!    └───────────┴── cancel ──> Cancelled      (a tile error, or an encoder error: Failed)
//! ```

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

use bytes::Bytes;
use farm_core::render::Tile;
use farm_core::scene::RenderSettings;
use farm_proto::samples::SampleFormat;

use crate::scene_cache::PreparedEntry;
use crate::tile_order::center_out;
use crate::tile_store::TileStore;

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
    /// The prepared scene.
    pub scene: Arc<PreparedEntry>,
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
}

impl Job {
    /// A queued job with every tile pending.
    pub fn new(id: JobId, request: JobRequest) -> Job {
        let (width, height) = (request.settings.width, request.settings.height);
        let tiles: Vec<Tile> = Tile::grid(width, height, request.tile_size).collect();
        let pending = center_out(&tiles, width, height).into();
        let slots = vec![TileSlot { state: TileState::Pending, attempts: 0 }; tiles.len()];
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
        }
    }

    /// The number of tiles.
    pub fn tile_count(&self) -> u32 {
        self.tiles.len() as u32
    }

    /// The next tile to hand out, marked leased with its attempt number.
    pub fn next_tile(&mut self) -> Option<(u32, u32)> {
        while let Some(index) = self.pending.pop_front() {
            let Some(slot) = self.slots.get_mut(index as usize) else { continue };
            if slot.state == TileState::Pending {
                slot.state = TileState::Leased;
                slot.attempts += 1;
                if self.state == JobState::Queued {
                    self.state = JobState::Running;
                    self.started = Some(Instant::now());
                }
                return Some((index, slot.attempts));
            }
        }
        None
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
        if state != JobState::Done {
            self.store.clear();
        }
    }
}
