//! The worker side of [`Farm`]: joining and leaving, handing out leases, taking results, heartbeats and the
//! expiry sweep. The lease life cycle is in [`leases`](crate::leases).

use std::sync::Arc;
use std::time::Instant;

use farm_proto::pb::{JobInfo, LeaseRef, LeaseResponse, TileLease, TileResult};

use crate::error::FarmError;
use crate::farm::{stop_job, Farm, FarmState};
use crate::jobs::{JobId, JobState, TileState};
use crate::leases::{Lease, TileKey};
use crate::stats::FarmCounters;
use crate::tile_store::Comparison;
use crate::workers::{EventSender, WorkerId};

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

    /// Takes a worker's results and hands it up to `want` new leases.
    pub fn complete(
        self: &Arc<Self>,
        worker: WorkerId,
        results: Vec<TileResult>,
        want: u32,
    ) -> Result<LeaseResponse, FarmError> {
        let mut state = self.lock();
        self.heard_from(&mut state, worker)?;
        let mut finished = Vec::new();
        let mut changed = false;
        for result in results {
            changed |= self.accept(&mut state, worker, result, &mut finished);
        }
        let mut encode = Vec::new();
        for id in finished {
            if let Some(job) = state.jobs.get_mut(&id) {
                encode.push((id, job.store.take()));
            }
        }
        let next = self.grant(&mut state, worker, want);
        drop(state);
        for (id, samples) in encode {
            self.spawn_encode(id, samples);
        }
        if changed {
            self.notify_changed();
        }
        Ok(next)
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
        let order: Vec<JobId> = state.runnable.iter().map(|(_, id)| *id).collect();
        for id in order {
            if response.leases.len() >= want as usize {
                break;
            }
            let Some(job) = state.jobs.get_mut(&id) else { continue };
            let before = response.leases.len();
            while response.leases.len() < want as usize {
                let Some((tile, attempt)) = job.next_tile() else { break };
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
                    scene_hash: job.request.scene.blob.hash().to_vec().into(),
                    scene_size: job.request.scene.blob.bytes().len() as u64,
                    settings: job.request.settings_bytes.clone(),
                    format: job.request.format.to_wire().into(),
                });
            }
        }
        if let Some(entry) = state.workers.get_mut(worker) {
            entry.starved = response.leases.len() < want as usize;
        }
        response
    }

    /// Takes one result; returns whether a job changed state. Jobs whose last tile came in are added to
    /// `finished`, for encoding once the lock is released.
    fn accept(&self, state: &mut FarmState, worker: WorkerId, result: TileResult, finished: &mut Vec<JobId>) -> bool {
        let key = TileKey { job: result.job_id, tile: result.tile };
        let name = state.workers.name(worker);
        let reject = |reason: &str| {
            tracing::warn!(job = key.job, tile = key.tile, attempt = result.attempt, worker = %name, reason, "tile result rejected");
            FarmCounters::bump(&self.counters.results_rejected);
            false
        };
        let Some(job) = state.jobs.get_mut(&key.job) else { return reject("no such job") };
        if !job.state.is_active() {
            // A job that was cancelled, failed, or has all its tiles: a late result changes nothing.
            tracing::debug!(job = key.job, tile = key.tile, state = job.state.name(), "late result for a finished job");
            FarmCounters::bump(&self.counters.results_rejected);
            return false;
        }
        let (Some(slot), Some(&tile)) = (job.slots.get(key.tile as usize).copied(), job.tiles.get(key.tile as usize))
        else {
            return reject("no such tile");
        };
        if result.attempt == 0 || result.attempt > slot.attempts {
            return reject("that attempt was never handed out");
        }
        if !result.error.is_empty() {
            let message =
                format!("tile {} at ({}, {}) failed on worker {name}: {}", key.tile, tile.x, tile.y, result.error);
            tracing::error!(job = key.job, %message, "job failed");
            stop_job(state, key.job, JobState::Failed, Some(message));
            return true;
        }
        if result.samples.len() != job.store.tile_bytes(&tile) {
            return reject("the samples do not have the tile's size");
        }
        if slot.state == TileState::Done {
            match job.store.compare(&tile, &result.samples) {
                Comparison::Same => FarmCounters::bump(&self.counters.duplicate_results),
                Comparison::Differs(at) => {
                    tracing::error!(
                        job = key.job,
                        tile = key.tile,
                        x = tile.x,
                        y = tile.y,
                        attempt = result.attempt,
                        worker = %name,
                        first_differing_byte = at,
                        "DUPLICATE TILE RESULT DIFFERS from the stored one: a worker renders differently; \
                         the stored tile is kept"
                    );
                    FarmCounters::bump(&self.counters.duplicate_mismatches);
                }
            }
            return false;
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
        if job.done < job.tile_count() {
            return false;
        }
        job.state = JobState::Encoding;
        job.rendered = Some(Instant::now());
        let priority = job.request.priority;
        state.runnable.remove(&(std::cmp::Reverse(priority), key.job));
        finished.push(key.job);
        true
    }
}

#[cfg(test)]
#[path = "dispatch_tests.rs"]
mod tests;
