//! The worker side of [`Farm`]: joining and leaving, handing out leases, taking results, heartbeats and the
//! expiry sweep. The lease life cycle is in [`leases`](super::leases), a job's tiles' in [`jobs`](crate::jobs).
//!
//! # Results
//! A `Complete` call carries a batch of results, each judged on its own:
//! - A result for a lease the worker holds (or held: an expired lease's late result counts too) is taken. It
//!   is committed to the store first, and only then marked done, so a tile done in memory is on disk and an
//!   acknowledged tile survives a crash.
//! - When the store cannot be written (its disk is full: see [`outage`](crate::store::outage)), none of the
//!   batch is taken and no lease is granted: the answer tells the worker to keep its results and send them
//!   again later, on the same connection ([`Completed::Held`]).
//! - One that names a job, tile or attempt this worker was never given, or has the wrong size, is refused and
//!   counted (`results_rejected`). The call then fails with FAILED_PRECONDITION naming the refused results,
//!   after the others in the batch were taken and committed, so nothing good is lost; it grants no new leases
//!   (the worker asks again).
//! - A failure report puts the tile back for another worker; see [`jobs`](crate::jobs) for the retry limits.
//! - A result for a tile already done is compared with the stored samples: in memory while the job runs, from
//!   the store while its image is encoded. A result for a finished job that cannot be compared any more, or
//!   for a cancelled or failed one, is acknowledged and counted (`late_results`); none of them changes
//!   anything.
//! - A result whose worker reports the job's scene bad (its chunks disagree with the declared size, or it does
//!   not decode) fails the job at once with the worker's reason: every worker downloads the same bytes, so
//!   retrying elsewhere cannot help.
//!
//! # Sessions and bounds
//! Every call names its worker id and carries the session the worker got at Welcome ([`Farm::check_session`]),
//! so no other connection can return results or take leases in its name; a reconnecting worker presents its
//! session and keeps its id ([`Farm::rejoin`]). A worker holds at most [`MAX_LEASES_PER_WORKER`] leases, however
//! many it asks for, and a lease ends at `--max-lease-age-ms` however often it is renewed.

use std::sync::Arc;
use std::time::Instant;

use bytes::Bytes;
use farm_core::render::{ImageFormat, Tile};
use farm_proto::blob::SceneHash;

use super::leases::{Lease, LeaseId, TileKey};
use super::workers::EventSender;
use super::{let_go, Farm, FarmState};
use crate::cost::Reported;
use crate::error::FarmError;
use crate::film::{Comparison, FilmSamples};
use crate::ids::{JobId, JobState, WorkerId};
use crate::jobs::{Delivery, MAX_WORKER_FAILURES};
use crate::stats::FarmCounters;
use crate::store::{Change, StoreError, TileRecord, Unwritable};

/// The most refused results a FAILED_PRECONDITION message names one by one.
const NAMED_REFUSALS: usize = 4;

/// The most leases one worker holds at once, however many it asks for: a worker asks for its threads plus
/// its prefetch (`farm-worker --prefetch` is at most 256), so 1024 serves a 768-thread machine, while a `want`
/// of 2^32 - 1 costs the lock a few microseconds instead of seconds and its answer stays a few tens of KB.
pub const MAX_LEASES_PER_WORKER: usize = 1024;

/// A worker's result for one lease.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TileReport {
    /// The lease it answers.
    pub lease: LeaseId,
    /// What the worker says it cost (rays, primary rays, levels), checked against the tile when it is taken.
    pub cost: Reported,
    /// The tile's samples, in the job's image format; or why the worker could not render the tile.
    pub samples: Result<Bytes, String>,
    /// With a failure: the worker found the job's prepared scene, as served, bad.
    pub bad_scene: bool,
}

/// New leases for a worker, with what it needs to know about their jobs.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Grant {
    /// The leases, each one attempt at one tile.
    pub leases: Vec<GrantedLease>,
    /// Each job the leases belong to, once.
    pub jobs: Vec<JobTicket>,
}

/// One new lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GrantedLease {
    /// The job.
    pub job: JobId,
    /// The tile's index in the job's grid.
    pub tile: u32,
    /// The attempt (1 for the first).
    pub attempt: u32,
    /// The tile's rectangle.
    pub rect: Tile,
}

/// What a worker needs to render a job's tiles.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobTicket {
    /// The job.
    pub job: JobId,
    /// Its prepared scene's hash, to download it by (or find it in the worker's cache).
    pub scene_hash: SceneHash,
    /// The prepared scene's size, which bounds the download.
    pub scene_size: u64,
    /// Its settings as the bytes a lease carries.
    pub settings: Bytes,
    /// The image format its results' samples are in.
    pub format: ImageFormat,
}

/// What a `Complete` call did with its results.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Completed {
    /// The results were judged (the good ones committed, then taken): the worker's new leases.
    Taken(Grant),
    /// The store cannot be written: none of the results were taken and no lease was granted. The worker keeps
    /// them and sends them again after
    /// [`RETRY_INTERVAL`](crate::store::outage::RETRY_INTERVAL); its leases stay its own while it heartbeats.
    Held(Unwritable),
}

/// What one call's results did, gathered under the lock and acted on once it is released.
#[derive(Debug, Default)]
struct Outcome {
    /// Jobs whose last tile came in, to encode.
    finished: Vec<JobId>,
    /// Jobs that failed, with the reason, for the store.
    failed: Vec<(JobId, String)>,
    /// Results for tiles of jobs being encoded or done, to compare with the store's copy.
    late: Vec<(TileKey, Bytes)>,
    /// Why each refused result was refused.
    refused: Vec<String>,
    /// Whether a job changed state, for the watchers.
    changed: bool,
    /// The tiles taken (job, tile, worker), for the web monitor, told once the farm's lock is let go; only
    /// while it listens.
    tiles: Vec<(JobId, u32, WorkerId)>,
}

/// The samples of the jobs whose last tile came in, by job, for the encoder.
type FinishedSamples = Vec<(JobId, FilmSamples)>;

impl Farm {
    /// Registers a worker whose renderer matched; returns its id.
    pub fn join(&self, name: String, address: String, threads: u32, events: EventSender) -> WorkerId {
        let mut state = self.lock();
        let id = state.workers.add(name.clone(), address, threads, events);
        tracing::info!(worker = id, %name, threads, workers = state.workers.len(), "worker joined");
        id
    }

    /// Registers a reconnecting worker under the id of the session it presents, if this process issued that
    /// session; `None` otherwise (the caller joins it afresh). A previous connection of the same session still
    /// counted as joined is replaced, and its leases go back (the worker dropped its queue when it lost the
    /// connection); its results stay the worker's, since its id is the same.
    pub fn rejoin(
        &self,
        id: WorkerId,
        presented: &[u8],
        name: String,
        address: String,
        threads: u32,
        events: EventSender,
    ) -> Option<WorkerId> {
        let mut state = self.lock();
        if !state.workers.is_session(id, presented) {
            return None;
        }
        let taken_back = release_worker(&mut state, id);
        let _ = state.workers.rejoin(id, name.clone(), address, threads, events);
        tracing::info!(worker = id, %name, threads, taken_back, workers = state.workers.len(), "worker rejoined its session");
        Some(id)
    }

    /// The session worker `id` must present with every call.
    pub fn session(&self, id: WorkerId) -> Bytes {
        Bytes::copy_from_slice(self.lock().workers.session(id).as_bytes())
    }

    /// Refuses a call naming worker `id` that does not carry its session: NOT_FOUND for a worker not joined,
    /// PERMISSION_DENIED for another connection speaking in its name.
    pub fn check_session(&self, id: WorkerId, presented: &[u8]) -> Result<(), FarmError> {
        let mut state = self.lock();
        if state.workers.get_mut(id).is_none() {
            return Err(FarmError::NoWorker(id));
        }
        if !state.workers.is_session(id, presented) {
            FarmCounters::bump(&self.counters.calls_wrong_session);
            tracing::warn!(worker = %state.workers.name(id), "worker call refused: it does not carry the worker's session");
            return Err(FarmError::WrongSession(id));
        }
        Ok(())
    }

    /// The connection whose events go to `events` closed: if it is still the worker's current one (not replaced
    /// by a reconnect), the worker is gone.
    pub fn disconnected(&self, worker: WorkerId, events: &EventSender) {
        let current = self.lock().workers.is_connection(worker, events);
        if current {
            self.leave(worker);
        }
    }

    /// A worker's event stream closed: it is gone, and its tiles go to the others at once. The line logged
    /// counts as `released` the leases it gave back while stopping (the count its own log gives), and as
    /// `taken_back` those it still held, which go to the others now.
    pub fn leave(&self, worker: WorkerId) {
        let mut state = self.lock();
        let name = state.workers.name(worker);
        let taken_back = release_worker(&mut state, worker);
        let entry = state.workers.remove(worker);
        let released = entry.as_ref().map_or(0, |entry| entry.released);
        if let Some(entry) = entry {
            // Leaving with leases in hand is being lost: a stopping worker gives its leases back first.
            state.workers.depart(worker, &entry, taken_back > 0);
        }
        let workers = state.workers.len();
        drop(state);
        tracing::info!(worker = %name, released, taken_back, workers, "worker left");
        // The monitor shows the worker gone (or lost) at once.
        self.notify_changed();
    }

    /// Up to `want` new leases for `worker`.
    pub fn lease(&self, worker: WorkerId, want: u32) -> Result<Grant, FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        Ok(self.grant(&mut state, worker, want))
    }

    /// Takes a worker's results (committing them before they count as done) and hands it up to `want` new
    /// leases. See the module documentation for how a batch with refused results is answered, and one that
    /// the store cannot take.
    pub async fn complete(
        self: &Arc<Self>,
        worker: WorkerId,
        reports: Vec<TileReport>,
        want: u32,
    ) -> Result<Completed, FarmError> {
        let count = reports.len();
        let tiles = self.tiles_to_commit(worker, &reports)?;
        let committed: Vec<bool> = tiles.iter().map(Option::is_some).collect();
        // Committed before the encoders start too, so the tiles are on disk before any image file of theirs.
        match self.commit(tiles.into_iter().flatten().collect()).committed().await {
            Ok(()) => {}
            Err(StoreError::Unwritable(unwritable)) => {
                FarmCounters::add(&self.counters.results_held, count as u64);
                return Ok(Completed::Held(unwritable));
            }
            Err(error) => return Err(error.into()),
        }
        let mut outcome = Outcome::default();
        let (next, encode) = self.take_results(worker, reports, &committed, want, &mut outcome)?;
        // Before `notify_changed`, so a stream hears a job's last tile before the change it made.
        self.events.tiles(&outcome.tiles);
        for (id, reason) in outcome.failed.drain(..) {
            self.record(vec![Change::State { job: id, state: JobState::Failed, error: Some(reason) }]);
        }
        for (id, samples) in encode {
            self.spawn_encode(id, samples);
        }
        if outcome.changed {
            self.notify_changed();
        }
        self.compare_late(std::mem::take(&mut outcome.late));
        if outcome.refused.is_empty() {
            return Ok(Completed::Taken(next));
        }
        let refused = outcome.refused.len();
        let mut named: Vec<String> = outcome.refused.into_iter().take(NAMED_REFUSALS).collect();
        if refused > NAMED_REFUSALS {
            named.push(format!("and {} more", refused - NAMED_REFUSALS));
        }
        Err(FarmError::WrongState(format!(
            "{refused} of {count} tile results refused (the other {} were taken): {}",
            count - refused,
            named.join("; ")
        )))
    }

    /// The first locked part of [`Farm::complete`]: the store's rows for the results that will be taken, by
    /// report (`None` for the others, and for every report without a durable store). Nothing changes: the
    /// tiles are marked done once these rows are committed.
    fn tiles_to_commit(&self, worker: WorkerId, reports: &[TileReport]) -> Result<Vec<Option<Change>>, FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        if !self.durable() {
            return Ok(vec![None; reports.len()]);
        }
        let row = |report: &TileReport| {
            let LeaseId { job, tile, attempt } = report.lease;
            let samples = report.samples.as_ref().ok()?;
            let taken = state.jobs.get(job)?.would_take(tile, attempt, worker, samples.len(), &report.cost);
            // The store keeps the worker's bytes as they came (a second reference to them, not a copy).
            let record = TileRecord { tile, cost: report.cost.clone(), samples: samples.clone() };
            taken.then_some(Change::Tile { job, tile: record })
        };
        Ok(reports.iter().map(row).collect())
    }

    /// The second locked part of [`Farm::complete`]: judges every result (`committed` says, by report, whether
    /// its tile is in the store now), takes the samples of jobs whose last tile came in (to encode), and grants
    /// new leases unless a result was refused.
    fn take_results(
        &self,
        worker: WorkerId,
        reports: Vec<TileReport>,
        committed: &[bool],
        want: u32,
        outcome: &mut Outcome,
    ) -> Result<(Grant, FinishedSamples), FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        for (report, &committed) in reports.into_iter().zip(committed) {
            let LeaseId { job, tile, attempt } = report.lease;
            if let Err(reason) = self.accept(&mut state, worker, report, committed, outcome) {
                tracing::warn!(job, tile, attempt, worker = %state.workers.name(worker), %reason, "tile result refused");
                FarmCounters::bump(&self.counters.results_rejected);
                outcome.refused.push(format!("job {job} tile {tile} attempt {attempt}: {reason}"));
            }
        }
        let encode =
            outcome.finished.iter().filter_map(|&id| state.jobs.update(id, |job| (id, job.take_samples()))).collect();
        let next = if outcome.refused.is_empty() { self.grant(&mut state, worker, want) } else { Grant::default() };
        Ok((next, encode))
    }

    /// Renews a worker's leases; returns the ones among `held` it no longer holds.
    pub fn heartbeat(&self, worker: WorkerId, held: Vec<LeaseId>) -> Result<Vec<LeaseId>, FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        Ok(held.into_iter().filter(|lease| !state.leases.holds(worker, &lease.key(), lease.attempt)).collect())
    }

    /// A stopping worker gives back leases it will not render: their tiles go to the others at once. Leases it
    /// no longer holds (expired, done elsewhere) are skipped: `released` counts what the worker gave back (as
    /// its own log does), `requeued` the tiles that went back to the queue for it.
    pub fn release(&self, worker: WorkerId, leases: Vec<LeaseId>) -> Result<(), FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        let released = leases.len() as u64;
        let mut requeued = 0;
        for lease in leases {
            let key = lease.key();
            if !state.leases.holds(worker, &key, lease.attempt) {
                continue;
            }
            let _ = state.leases.release(&key);
            state.jobs.update(key.job, |job| job.give_back(key.tile));
            requeued += 1;
        }
        if let Some(entry) = state.workers.get_mut(worker) {
            entry.released += released;
        }
        if requeued > 0 {
            FarmCounters::add(&self.counters.leases_released, requeued);
            state.workers.announce_work();
        }
        if released > 0 {
            let name = state.workers.name(worker);
            tracing::info!(worker = %name, released, requeued, "leases given back by a stopping worker");
        }
        Ok(())
    }

    /// Takes back every lease whose deadline has passed, or which reached its age limit.
    pub fn expire(&self, now: Instant) {
        let mut state = self.lock();
        let expired = state.leases.take_expired(now);
        if expired.is_empty() {
            return;
        }
        for (key, lease) in &expired {
            let silent_s = state
                .workers
                .get_mut(lease.worker)
                .map_or(0.0, |entry| now.saturating_duration_since(entry.last_seen).as_secs_f64());
            let worker = state.workers.name(lease.worker);
            let (job, tile, attempt) = (key.job, key.tile, lease.attempt);
            if lease.aged_out() {
                let max_age_ms = self.config.max_lease_age.as_millis() as u64;
                tracing::warn!(job, tile, attempt, %worker, max_age_ms, "lease reached --max-lease-age-ms although its worker heartbeats (a hung render thread?); handing the tile out again");
                FarmCounters::bump(&self.counters.leases_aged_out);
            } else {
                tracing::warn!(job, tile, attempt, %worker, silent_s, "lease expired; handing the tile out again");
            }
            state.jobs.update(key.job, |job| job.lease_expired(key.tile, lease.attempt, lease.worker));
            FarmCounters::bump(&self.counters.leases_expired);
        }
        state.workers.announce_work();
    }

    /// Any call from a worker proves it alive: its leases are renewed.
    fn heard_from(&self, state: &mut FarmState, worker: WorkerId) -> Result<(), FarmError> {
        let now = Instant::now();
        let entry = state.workers.get_mut(worker).ok_or(FarmError::NoWorker(worker))?;
        entry.last_seen = now;
        state.leases.renew(worker, now + self.config.lease_timeout);
        Ok(())
    }

    /// Hands `worker` up to `want` tiles, from the runnable jobs in order, never more than
    /// [`MAX_LEASES_PER_WORKER`] held at once.
    fn grant(&self, state: &mut FarmState, worker: WorkerId, want: u32) -> Grant {
        let now = Instant::now();
        let expires_by = now + self.config.max_lease_age;
        let deadline = (now + self.config.lease_timeout).min(expires_by);
        let mut grant = Grant::default();
        if self.is_stopping() {
            return grant;
        }
        let want = (want as usize).min(MAX_LEASES_PER_WORKER.saturating_sub(state.leases.count_of(worker)));
        let FarmState { jobs, leases, .. } = state;
        for id in jobs.runnable() {
            if grant.leases.len() >= want {
                break;
            }
            let before = grant.leases.len();
            let ticket = jobs.update(id, |job| {
                while grant.leases.len() < want {
                    let Some((tile, attempt, rect)) = job.take_tile(worker) else { break };
                    leases.grant(TileKey { job: id, tile }, Lease { attempt, worker, deadline, expires_by });
                    FarmCounters::bump(&self.counters.tiles_leased);
                    grant.leases.push(GrantedLease { job: id, tile, attempt, rect });
                }
                let scene = job.scene()?;
                Some(JobTicket {
                    job: id,
                    scene_hash: *scene.blob.hash(),
                    scene_size: scene.blob.bytes().len() as u64,
                    settings: job.request().settings_bytes.clone(),
                    format: job.request().format,
                })
            });
            if grant.leases.len() > before {
                grant.jobs.extend(ticket.flatten());
            }
        }
        let FarmState { jobs, workers, .. } = state;
        if let Some(entry) = workers.get_mut(worker) {
            entry.starved = grant.leases.len() < want;
            for ticket in &grant.jobs {
                let name = jobs.get(ticket.job).map_or("", |job| job.facts().name.as_str());
                entry.note_scene(&ticket.scene_hash, name);
            }
        }
        grant
    }

    /// Takes one result into `outcome`, or says why it is refused. `committed` says whether its tile is in the
    /// store: with a durable store, no other is taken.
    fn accept(
        &self,
        state: &mut FarmState,
        worker: WorkerId,
        report: TileReport,
        committed: bool,
        outcome: &mut Outcome,
    ) -> Result<(), String> {
        let TileReport { lease, cost, samples, bad_scene } = report;
        let key = lease.key();
        let name = state.workers.name(worker);
        let lease_held = state.leases.holds(worker, &key, lease.attempt);
        if self.durable() && !committed {
            let job = state.jobs.get(key.job);
            let takes = |samples: &Bytes| {
                job.is_some_and(|job| job.would_take(key.tile, lease.attempt, worker, samples.len(), &cost))
            };
            if samples.as_ref().is_ok_and(takes) {
                // Only a worker sending a result for an attempt it was being given at that moment gets here.
                return Err(
                    "this worker was not given that attempt when its call began, so its tile is not stored".into()
                );
            }
        }
        let (samples, failure) = match samples {
            Ok(samples) => (Ok((samples, &cost)), None),
            // The job's reasons name the worker.
            Err(reason) => (Err(format!("worker {name}: {reason}")), Some(reason)),
        };
        let delivered =
            state.jobs.update(key.job, |job| job.deliver(key.tile, lease.attempt, worker, samples, lease_held));
        let Some(delivered) = delivered else { return Err(format!("there is no job {}", key.job)) };
        match delivered? {
            Delivery::Stopped => FarmCounters::bump(&self.counters.late_results),
            Delivery::Failed(failed) => {
                FarmCounters::bump(&self.counters.tile_failures);
                let reason = failure.unwrap_or_default();
                tracing::warn!(job = key.job, tile = key.tile, attempt = lease.attempt, worker = %name, %reason, "a worker failed a tile");
                if lease_held {
                    let _ = state.leases.release(&key);
                }
                if failed.worker_shut_out {
                    tracing::warn!(job = key.job, worker = %name, "the worker failed {MAX_WORKER_FAILURES} tiles of the job; it gets no more of them");
                }
                let job_failed = match (failed.job_failed, bad_scene) {
                    (Some(message), _) => Some(message),
                    (None, true) => {
                        FarmCounters::bump(&self.counters.bad_scenes);
                        let message = format!("the prepared scene is bad: worker {name}: {reason}");
                        state.jobs.update(key.job, |job| job.stop(JobState::Failed, Some(message.clone())));
                        Some(message)
                    }
                    (None, false) => None,
                };
                match job_failed {
                    None => state.workers.announce_work(),
                    Some(message) => {
                        tracing::error!(job = key.job, %message, "job failed");
                        // The job failed itself; its leases and workers are the farm's to let go.
                        let_go(state, key.job);
                        outcome.failed.push((key.job, message));
                        outcome.changed = true;
                    }
                }
            }
            Delivery::AfterEnd(samples) => outcome.late.push((key, samples)),
            Delivery::FilmFailed(message) => {
                tracing::error!(job = key.job, %message, "job failed");
                let_go(state, key.job);
                outcome.failed.push((key.job, message));
                outcome.changed = true;
            }
            Delivery::Duplicate(Comparison::Same) => FarmCounters::bump(&self.counters.duplicate_results),
            Delivery::Duplicate(Comparison::Differs(at)) => {
                self.mismatch(key, lease.attempt, &name, &format!("first differing byte {at}"));
            }
            Delivery::Taken { last } => {
                let _ = state.leases.release(&key);
                FarmCounters::bump(&self.counters.tiles_done);
                FarmCounters::add(&self.counters.rays, cost.rays);
                if let Some(entry) = state.workers.get_mut(worker) {
                    entry.tiles_done += 1;
                    entry.rays += cost.rays;
                }
                if self.events.tiles_wanted() {
                    outcome.tiles.push((key.job, key.tile, worker));
                }
                if last {
                    outcome.finished.push(key.job);
                    outcome.changed = true;
                }
            }
        }
        Ok(())
    }

    /// Compares results for tiles of finished jobs with the store's copy, where it still has one.
    fn compare_late(&self, late: Vec<(TileKey, Bytes)>) {
        for (key, samples) in late {
            let stored = if self.durable() { self.store.tile(key.job, key.tile) } else { Ok(None) };
            match stored {
                Ok(Some(stored)) if stored == samples => FarmCounters::bump(&self.counters.duplicate_results),
                Ok(Some(stored)) => {
                    let at = stored.iter().zip(&samples[..]).position(|(a, b)| a != b).unwrap_or(0);
                    self.mismatch(key, 0, "(late, after the job's end)", &format!("first differing byte {at}"));
                }
                Ok(None) => FarmCounters::bump(&self.counters.late_results),
                Err(error) => {
                    tracing::warn!(job = key.job, tile = key.tile, %error, "cannot read a stored tile to compare");
                    FarmCounters::bump(&self.counters.late_results);
                }
            }
        }
    }

    /// A duplicate result differs from the stored tile: a worker renders differently. Logged loudly and
    /// counted; the stored tile is kept.
    fn mismatch(&self, key: TileKey, attempt: u32, worker: &str, difference: &str) {
        tracing::error!(
            job = key.job,
            tile = key.tile,
            attempt,
            worker,
            difference,
            "DUPLICATE TILE RESULT DIFFERS from the stored one: a worker renders differently; the stored tile is kept"
        );
        FarmCounters::bump(&self.counters.duplicate_mismatches);
    }
}

/// Ends every lease of `worker` and puts their tiles back in their jobs' queues (announced to the others);
/// returns how many. The worker's results for them still count, should it come back with its session.
fn release_worker(state: &mut FarmState, worker: WorkerId) -> usize {
    let released = state.leases.take_worker(worker);
    for (key, lease) in &released {
        state.jobs.update(key.job, |job| job.lease_expired(key.tile, lease.attempt, worker));
    }
    if !released.is_empty() {
        state.workers.announce_work();
    }
    released.len()
}
