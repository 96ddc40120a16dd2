//! The worker side of [`Farm`]: joining and leaving, handing out leases, taking results, heartbeats and the
//! expiry sweep. The lease life cycle is in [`leases`](crate::leases).
//!
//! # Results
//! A `Complete` call carries a batch of results, each judged on its own:
//! - A result for a lease the worker holds (or held: an expired lease's late result counts too) is taken, and
//!   committed to the store before the call answers: an acknowledged tile survives a crash.
//! - One that names a job, tile or attempt this worker was never given, or has the wrong size, is refused and
//!   counted (`results_rejected`). The call then fails with FAILED_PRECONDITION naming the refused results,
//!   after the others in the batch were taken and committed, so nothing good is lost; it grants no new leases
//!   (the worker asks again).
//! - A failure report (`error` set) puts the tile back for another worker; see [`jobs`](crate::jobs) for the
//!   retry limits.
//! - A result for a tile already done is compared with the stored samples: in memory while the job runs, from
//!   the store while its image is encoded. A result for a finished job that cannot be compared any more, or
//!   for a cancelled or failed one, is acknowledged and counted (`late_results`); none of them changes
//!   anything.

use std::sync::Arc;
use std::time::Instant;

use bytes::Bytes;
use farm_proto::pb::{JobInfo, LeaseRef, LeaseResponse, TileLease, TileResult};

use crate::error::FarmError;
use crate::farm::{stop_job, Farm, FarmState};
use crate::jobs::{JobId, JobState, TileState, MAX_TILE_FAILURES, MAX_WORKER_FAILURES};
use crate::leases::{Lease, TileKey};
use crate::stats::FarmCounters;
use crate::store::{Change, TileRecord};
use crate::tile_store::Comparison;
use crate::workers::{EventSender, WorkerId};

/// The most refused results a FAILED_PRECONDITION message names one by one.
const NAMED_REFUSALS: usize = 4;

/// What one call's results did, gathered under the lock and acted on once it is released.
#[derive(Debug, Default)]
struct Outcome {
    /// Accepted tiles, for the store.
    changes: Vec<Change>,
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
}

/// The samples of the jobs whose last tile came in, by job, for the encoder.
type FinishedSamples = Vec<(JobId, Vec<u8>)>;

impl Farm {
    /// Registers a worker whose renderer matched; returns its id.
    pub fn join(&self, name: String, threads: u32, events: EventSender) -> WorkerId {
        let mut state = self.lock();
        let id = state.workers.add(name.clone(), threads, events);
        tracing::info!(worker = id, %name, threads, workers = state.workers.len(), "worker joined");
        id
    }

    /// A worker's event stream closed: it is gone, and its tiles go to the others at once.
    pub fn leave(&self, worker: WorkerId) {
        let mut state = self.lock();
        let name = state.workers.name(worker);
        let released = state.leases.take_worker(worker);
        for (key, _) in &released {
            if let Some(job) = state.jobs.get_mut(&key.job) {
                job.requeue(key.tile);
            }
        }
        state.workers.remove(worker);
        if !released.is_empty() {
            state.workers.announce_work();
        }
        tracing::info!(worker = %name, released = released.len(), workers = state.workers.len(), "worker left");
    }

    /// Up to `want` new leases for `worker`.
    pub fn lease(&self, worker: WorkerId, want: u32) -> Result<LeaseResponse, FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        Ok(self.grant(&mut state, worker, want))
    }

    /// Takes a worker's results (committing them before answering) and hands it up to `want` new leases. See
    /// the module documentation for how a batch with refused results is answered.
    pub async fn complete(
        self: &Arc<Self>,
        worker: WorkerId,
        results: Vec<TileResult>,
        want: u32,
    ) -> Result<LeaseResponse, FarmError> {
        let count = results.len();
        let mut outcome = Outcome::default();
        let (next, encode) = self.take_results(worker, results, want, &mut outcome)?;
        // Queued before the encoders start, so the tiles are committed before any image file of theirs.
        let committed = self.commit(std::mem::take(&mut outcome.changes));
        for (id, reason) in outcome.failed.drain(..) {
            self.record(vec![Change::State { job: id, state: JobState::Failed, error: Some(reason) }]);
        }
        for (id, samples) in encode {
            self.spawn_encode(id, samples);
        }
        if outcome.changed {
            self.notify_changed();
        }
        committed.committed().await?;
        self.compare_late(std::mem::take(&mut outcome.late));
        if outcome.refused.is_empty() {
            return Ok(next);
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

    /// The locked part of [`Farm::complete`]: judges every result, takes the samples of jobs whose last tile
    /// came in (to encode), and grants new leases unless a result was refused.
    fn take_results(
        &self,
        worker: WorkerId,
        results: Vec<TileResult>,
        want: u32,
        outcome: &mut Outcome,
    ) -> Result<(LeaseResponse, FinishedSamples), FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        for result in results {
            let (job, tile, attempt) = (result.job_id, result.tile, result.attempt);
            if let Err(reason) = self.accept(&mut state, worker, result, outcome) {
                tracing::warn!(job, tile, attempt, worker = %state.workers.name(worker), %reason, "tile result refused");
                FarmCounters::bump(&self.counters.results_rejected);
                outcome.refused.push(format!("job {job} tile {tile} attempt {attempt}: {reason}"));
            }
        }
        let mut encode = Vec::new();
        for &id in &outcome.finished {
            if let Some(job) = state.jobs.get_mut(&id) {
                encode.push((id, job.store.take()));
            }
        }
        let next =
            if outcome.refused.is_empty() { self.grant(&mut state, worker, want) } else { LeaseResponse::default() };
        Ok((next, encode))
    }

    /// Renews a worker's leases; returns the ones among `held` it no longer holds.
    pub fn heartbeat(&self, worker: WorkerId, held: Vec<LeaseRef>) -> Result<Vec<LeaseRef>, FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        let lost = held
            .into_iter()
            .filter(|lease| {
                let key = TileKey { job: lease.job_id, tile: lease.tile };
                !state.leases.holds(worker, &key, lease.attempt)
            })
            .collect();
        Ok(lost)
    }

    /// A stopping worker gives back leases it will not render: their tiles go to the others at once. Leases it
    /// no longer holds (expired, done elsewhere) are skipped.
    pub fn release(&self, worker: WorkerId, leases: Vec<LeaseRef>) -> Result<(), FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        let mut released = 0;
        for lease in leases {
            let key = TileKey { job: lease.job_id, tile: lease.tile };
            if !state.leases.holds(worker, &key, lease.attempt) {
                continue;
            }
            let _ = state.leases.release(&key);
            if let Some(job) = state.jobs.get_mut(&key.job) {
                job.requeue(key.tile);
            }
            released += 1;
        }
        if released > 0 {
            FarmCounters::add(&self.counters.leases_released, released);
            state.workers.announce_work();
            tracing::info!(worker = %state.workers.name(worker), released, "leases given back by a stopping worker");
        }
        Ok(())
    }

    /// Takes back every lease whose deadline has passed.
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
            tracing::warn!(
                job = key.job,
                tile = key.tile,
                attempt = lease.attempt,
                worker = %state.workers.name(lease.worker),
                silent_s,
                "lease expired; handing the tile out again"
            );
            if let Some(job) = state.jobs.get_mut(&key.job) {
                job.ended.insert((key.tile, lease.attempt), lease.worker);
                job.requeue(key.tile);
            }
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

    /// Hands `worker` up to `want` tiles, from the runnable jobs in order.
    fn grant(&self, state: &mut FarmState, worker: WorkerId, want: u32) -> LeaseResponse {
        let deadline = Instant::now() + self.config.lease_timeout;
        let mut response = LeaseResponse::default();
        if self.is_stopping() {
            return response;
        }
        let order: Vec<JobId> = state.runnable.iter().map(|(_, id)| *id).collect();
        for id in order {
            if response.leases.len() >= want as usize {
                break;
            }
            let Some(job) = state.jobs.get_mut(&id) else { continue };
            let Some(scene) = job.request.scene.clone() else { continue };
            if !job.accepts(worker) {
                continue;
            }
            let before = response.leases.len();
            while response.leases.len() < want as usize {
                let Some((tile, attempt)) = job.next_tile_for(worker) else { break };
                let Some(rect) = job.tiles.get(tile as usize) else { continue };
                state.leases.grant(TileKey { job: id, tile }, Lease { attempt, worker, deadline });
                FarmCounters::bump(&self.counters.tiles_leased);
                response.leases.push(TileLease {
                    job_id: id,
                    tile,
                    attempt,
                    x: rect.x,
                    y: rect.y,
                    width: rect.width,
                    height: rect.height,
                });
            }
            if response.leases.len() > before {
                response.jobs.push(JobInfo {
                    job_id: id,
                    scene_hash: scene.blob.hash().to_vec().into(),
                    scene_size: scene.blob.bytes().len() as u64,
                    settings: job.request.settings_bytes.clone(),
                    format: farm_proto::format::to_wire(job.request.format),
                });
            }
        }
        if let Some(entry) = state.workers.get_mut(worker) {
            entry.starved = response.leases.len() < want as usize;
        }
        response
    }

    /// Takes one result into `outcome`, or says why it is refused.
    fn accept(
        &self,
        state: &mut FarmState,
        worker: WorkerId,
        result: TileResult,
        outcome: &mut Outcome,
    ) -> Result<(), String> {
        let key = TileKey { job: result.job_id, tile: result.tile };
        let Some(job) = state.jobs.get_mut(&key.job) else { return Err(format!("there is no job {}", key.job)) };
        let (Some(slot), Some(&tile)) = (job.slots.get(key.tile as usize).copied(), job.tiles.get(key.tile as usize))
        else {
            return Err(format!("job {} has no tile {}", key.job, key.tile));
        };
        if result.attempt == 0 || result.attempt > slot.attempts {
            return Err("that attempt was never handed out".into());
        }
        if matches!(job.state, JobState::Cancelled | JobState::Failed) {
            // Stopped while the tile was on its way: nothing to do, and nothing wrong.
            FarmCounters::bump(&self.counters.late_results);
            return Ok(());
        }
        if !job.was_given(key.tile, result.attempt, worker) {
            return Err("this worker does not hold that attempt".into());
        }
        if !result.error.is_empty() {
            self.tile_failed(state, worker, key, result.attempt, result.error, outcome);
            return Ok(());
        }
        if result.samples.len() != job.store.tile_bytes(&tile) {
            return Err(format!(
                "{} bytes of samples, but the tile's are {}",
                result.samples.len(),
                job.store.tile_bytes(&tile)
            ));
        }
        if !job.state.is_active() {
            // Encoding or done: the samples left memory for the encoder; the store may still have them.
            outcome.late.push((key, result.samples));
            return Ok(());
        }
        if slot.state == TileState::Done {
            match job.store.compare(&tile, &result.samples) {
                Comparison::Same => FarmCounters::bump(&self.counters.duplicate_results),
                Comparison::Differs(at) => self.mismatch(
                    key,
                    result.attempt,
                    &state.workers.name(worker),
                    &format!("first differing byte {at}"),
                ),
            }
            return Ok(());
        }
        job.store.insert(&tile, &result.samples);
        if let Some(slot) = job.slots.get_mut(key.tile as usize) {
            slot.state = TileState::Done;
        }
        job.done += 1;
        job.rays += result.rays;
        let _ = state.leases.release(&key);
        FarmCounters::bump(&self.counters.tiles_done);
        FarmCounters::add(&self.counters.rays, result.rays);
        if let Some(entry) = state.workers.get_mut(worker) {
            entry.tiles_done += 1;
        }
        if self.durable() {
            let tile = TileRecord { tile: key.tile, rays: result.rays, samples: result.samples };
            outcome.changes.push(Change::Tile { job: key.job, tile });
        }
        if job.done < job.tile_count() {
            return Ok(());
        }
        job.state = JobState::Encoding;
        job.rendered = Some(Instant::now());
        let priority = job.request.priority;
        state.runnable.remove(&(std::cmp::Reverse(priority), key.job));
        outcome.finished.push(key.job);
        outcome.changed = true;
        Ok(())
    }

    /// A worker could not render a tile: the tile goes to another worker, unless it has now failed on
    /// [`MAX_TILE_FAILURES`] workers, which fails the job with their reasons.
    fn tile_failed(
        &self,
        state: &mut FarmState,
        worker: WorkerId,
        key: TileKey,
        attempt: u32,
        reason: String,
        outcome: &mut Outcome,
    ) {
        FarmCounters::bump(&self.counters.tile_failures);
        let name = state.workers.name(worker);
        let Some(job) = state.jobs.get_mut(&key.job) else { return };
        let Some(&tile) = job.tiles.get(key.tile as usize) else { return };
        tracing::warn!(job = key.job, tile = key.tile, attempt, worker = %name, %reason, "a worker failed a tile");
        if state.leases.holds(worker, &key, attempt) {
            let _ = state.leases.release(&key);
            job.requeue(key.tile);
        }
        let failed = job.failures.entry(key.tile).or_default();
        if !failed.iter().any(|(by, _)| *by == worker) {
            failed.push((worker, format!("worker {name}: {reason}")));
        }
        let workers_failed = failed.len();
        let reasons: Vec<String> = failed.iter().map(|(_, reason)| reason.clone()).collect();
        let failed_here = job.worker_failures.entry(worker).or_insert(0);
        *failed_here += 1;
        if *failed_here == MAX_WORKER_FAILURES {
            tracing::warn!(job = key.job, worker = %name, "the worker failed {MAX_WORKER_FAILURES} tiles of the job; it gets no more of them");
        }
        let done = job.slots.get(key.tile as usize).is_some_and(|slot| slot.state == TileState::Done);
        if workers_failed < MAX_TILE_FAILURES || done {
            state.workers.announce_work();
            return;
        }
        let message = format!(
            "tile {} at ({}, {}) failed on {workers_failed} workers: {}",
            key.tile,
            tile.x,
            tile.y,
            reasons.join("; ")
        );
        tracing::error!(job = key.job, %message, "job failed");
        stop_job(state, key.job, JobState::Failed, Some(message.clone()));
        outcome.failed.push((key.job, message));
        outcome.changed = true;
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

#[cfg(test)]
#[path = "dispatch_tests.rs"]
mod tests;
