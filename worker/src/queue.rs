//! [`WorkQueue`]: the leased tiles waiting for a render thread, and those being rendered.
//!
//! The connection pushes leases in; render threads pop them (blocking while it is empty). Cancelling a job
//! removes its waiting tiles at once and marks it, so a thread rendering one of its tiles throws the result
//! away; the heartbeat's list of lost leases removes single tiles the same way.
//!
//! Leases belong to one worker session (resumed across reconnects) with one coordinator instance (its job ids are unique only within
//! it): a rendered tile travels as [`Finished`], tagged with the session and the instance that leased it, and a
//! worker that joins another instance ([`WorkQueue::serve_instance`]) forgets the revoked jobs and lost leases
//! it knew by id.

use std::collections::{HashSet, VecDeque};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};

use farm_core::render::{ImageFormat, PreparedScene};
use farm_core::scene::RenderSettings;
use farm_proto::blob::SceneHash;
use farm_proto::pb::{LeaseRef, TileLease, TileResult};

/// What every tile of one job needs.
#[derive(Debug)]
pub struct JobContext {
    /// The job's id.
    pub id: u64,
    /// The coordinator instance that leased the job's tiles: the job id means this job only there.
    pub instance: u64,
    /// The worker session that leased them (the worker's count of them): one the coordinator did not resume
    /// (it restarted) no longer knows their leases.
    pub session: u64,
    /// Its prepared scene.
    pub scene: Arc<PreparedScene>,
    /// The scene's hash, so a thread knows when its scratch space belongs to another scene.
    pub scene_hash: SceneHash,
    /// The job's settings.
    pub settings: RenderSettings,
    /// The image file's format, whose samples results carry.
    pub format: ImageFormat,
}

/// A rendered tile on its way back, with the session and the coordinator instance whose lease it answers: a
/// later session drops it, since the coordinator that did not resume the session does not know that lease
/// (and, on another instance, the same (job, tile, attempt) may name another job's tile).
#[derive(Debug)]
pub struct Finished {
    /// The instance that leased the tile.
    pub instance: u64,
    /// The session that leased the tile.
    pub session: u64,
    /// The tile's result.
    pub result: TileResult,
}

/// One leased tile with its job.
#[derive(Debug, Clone)]
pub struct Assignment {
    /// The lease as the coordinator gave it.
    pub lease: TileLease,
    /// Its job.
    pub job: Arc<JobContext>,
}

impl Assignment {
    /// The lease's name.
    pub fn lease_ref(&self) -> LeaseRef {
        LeaseRef { job_id: self.lease.job_id, tile: self.lease.tile, attempt: self.lease.attempt }
    }
}

/// What the lock guards.
#[derive(Debug, Default)]
struct QueueState {
    /// Leases waiting for a thread, in the order they came.
    waiting: VecDeque<Assignment>,
    /// Leases a thread is rendering.
    running: Vec<LeaseRef>,
    /// Jobs revoked by the coordinator: their tiles are not rendered, their results not sent.
    revoked: HashSet<u64>,
    /// Single leases the coordinator says this worker lost: their results are not sent.
    lost: HashSet<(u64, u32, u32)>,
    /// Set at shutdown: threads stop once the queue is empty.
    closed: bool,
    /// The coordinator instance `revoked` and `lost` speak of (0 before the first join).
    instance: u64,
}

/// The queue, shared by the connection and the render threads.
#[derive(Debug, Default)]
pub struct WorkQueue {
    /// The state.
    state: Mutex<QueueState>,
    /// Signalled when a lease arrives or the queue closes.
    ready: Condvar,
}

impl WorkQueue {
    /// An empty queue.
    pub fn new() -> Arc<WorkQueue> {
        Arc::new(WorkQueue::default())
    }

    /// The state, locked; a panicking render thread does not take the others down with it.
    fn lock(&self) -> MutexGuard<'_, QueueState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Adds leases, skipping those of revoked jobs.
    pub fn push(&self, assignments: impl IntoIterator<Item = Assignment>) {
        let mut state = self.lock();
        for assignment in assignments {
            if !state.revoked.contains(&assignment.lease.job_id) {
                state.waiting.push_back(assignment);
            }
        }
        drop(state);
        self.ready.notify_all();
    }

    /// The next lease to render, waiting for one; `None` once the queue is closed.
    pub fn pop(&self) -> Option<Assignment> {
        let mut state = self.lock();
        loop {
            if let Some(assignment) = state.waiting.pop_front() {
                state.running.push(assignment.lease_ref());
                return Some(assignment);
            }
            if state.closed {
                return None;
            }
            state = self.ready.wait(state).unwrap_or_else(PoisonError::into_inner);
        }
    }

    /// A thread is done with a lease; returns whether its result is still wanted.
    pub fn finish(&self, lease: &LeaseRef) -> bool {
        let mut state = self.lock();
        if let Some(position) = state.running.iter().position(|running| running == lease) {
            state.running.swap_remove(position);
        }
        let lost = state.lost.remove(&(lease.job_id, lease.tile, lease.attempt));
        !lost && !state.revoked.contains(&lease.job_id)
    }

    /// Whether the job was revoked.
    pub fn is_revoked(&self, job: u64) -> bool {
        self.lock().revoked.contains(&job)
    }

    /// Drops a job's waiting tiles and marks it, so running ones are thrown away.
    pub fn revoke(&self, job: u64) -> usize {
        let mut state = self.lock();
        state.revoked.insert(job);
        let before = state.waiting.len();
        state.waiting.retain(|assignment| assignment.lease.job_id != job);
        before - state.waiting.len()
    }

    /// Drops leases the coordinator no longer counts as this worker's; returns how many were still here (a
    /// lease whose result crossed the heartbeat on the way is reported lost too, and is no longer here).
    pub fn drop_lost(&self, lost: &[LeaseRef]) -> usize {
        if lost.is_empty() {
            return 0;
        }
        let mut state = self.lock();
        let before = state.waiting.len();
        state.waiting.retain(|assignment| !lost.contains(&assignment.lease_ref()));
        let mut dropped = before - state.waiting.len();
        for lease in lost {
            if state.running.contains(lease) {
                state.lost.insert((lease.job_id, lease.tile, lease.attempt));
                dropped += 1;
            }
        }
        dropped
    }

    /// Records the coordinator instance a new session joined; another one than before makes the job ids known
    /// so far meaningless, so the revoked jobs and lost leases are forgotten. Returns whether it changed.
    pub fn serve_instance(&self, instance: u64) -> bool {
        let mut state = self.lock();
        if state.instance == instance {
            return false;
        }
        state.instance = instance;
        state.revoked.clear();
        state.lost.clear();
        true
    }

    /// Drops every waiting lease (the connection broke: the coordinator hands them to others).
    pub fn clear_waiting(&self) {
        self.lock().waiting.clear();
    }

    /// Removes every waiting lease and returns them, for a stopping worker to give back.
    pub fn take_waiting(&self) -> Vec<LeaseRef> {
        self.lock().waiting.drain(..).map(|assignment| assignment.lease_ref()).collect()
    }

    /// Every lease held: waiting and running, for the heartbeat.
    pub fn held(&self) -> Vec<LeaseRef> {
        let state = self.lock();
        state.waiting.iter().map(Assignment::lease_ref).chain(state.running.iter().cloned()).collect()
    }

    /// How many leases are waiting for a thread.
    pub fn waiting(&self) -> usize {
        self.lock().waiting.len()
    }

    /// How many leases are waiting or running.
    pub fn outstanding(&self) -> usize {
        let state = self.lock();
        state.waiting.len() + state.running.len()
    }

    /// Lets the threads finish what is waiting and stop.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }
}
