//! [`Farm`]: the coordinator's scheduling: which job's tiles go to which worker, and what happens to the
//! results. The gRPC services ([`rpc`](crate::rpc)) are thin layers over it, and it speaks the coordinator's own
//! types, never the wire's.
//!
//! - this file: the farm's state, its life (stop, close), and what clients ask about jobs: cancel, status,
//!   the listing, a finished job's file (or a cancelled one's partial image), a prepared scene;
//! - [`submit`]: admitting a submission and queueing its job;
//! - [`delete`]: forgetting finished jobs, one by `farm delete`, the oldest beyond `--keep-jobs`;
//! - [`dispatch`]: the worker side: joining and leaving, leases, results, heartbeats and the expiry sweep;
//! - [`encode`]: a finished job's image file, made off the lock, and how many are kept in memory;
//! - [`resume`]: a farm opened from its store, resuming the unfinished jobs;
//! - [`queue`], [`leases`], [`workers`]: the jobs in the order they get tiles, the lease table, the joined
//!   workers.
//!
//! One mutex guards jobs, leases and workers together, so every operation sees them agree; each holds it for
//! microseconds (a tile result is a copy of its rows). The slow steps, preparing a scene and encoding an image,
//! run on blocking threads with the lock released (and a preparation holds no lock at all, see
//! [`Scenes`](crate::scenes::Scenes)), and so do the store's commits (see [`store`](crate::store)):
//! a call waits for its commit after releasing the lock.

pub mod control;
pub mod delete;
pub mod dispatch;
pub mod encode;
pub mod events;
pub mod leases;
pub mod monitor;
pub mod queue;
pub mod resume;
pub mod submit;
pub mod workers;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use bytes::Bytes;
use farm_core::render::ImageFormat;
use farm_core::scene::{CausticQuality, SceneBundle};
use farm_proto::blob::{SceneBlob, SceneHash};
use tokio::sync::Notify;

use crate::config::CoordinatorConfig;
use crate::error::FarmError;
use crate::film_budget::FilmBudget;
use crate::ids::{BundleHash, InstanceId, JobId, JobState};
use crate::jobs::JobSummary;
use crate::scenes::{PreparedEntry, Scenes, Slot};
use crate::stats::FarmCounters;
use crate::store::committer::Pending;
use crate::store::{Change, Committer, JobStore, Unwritable};
use leases::LeaseTable;
use queue::JobQueue;
use workers::{WorkerRegistry, WorkerSummary};

/// Everything the lock guards.
#[derive(Debug, Default)]
struct FarmState {
    /// Every job, and the order they get tiles in.
    jobs: JobQueue,
    /// The active leases.
    leases: LeaseTable,
    /// The joined workers.
    workers: WorkerRegistry,
    /// The done jobs whose image file is in memory, and the cancelled ones whose finished tiles are, oldest
    /// first: at most `keep_results`.
    retained: VecDeque<JobId>,
}

/// The coordinator.
#[derive(Debug)]
pub struct Farm {
    /// Jobs, leases, workers.
    state: Mutex<FarmState>,
    /// The tunables.
    pub config: CoordinatorConfig,
    /// Counters for `farm jobs`, the metrics and the tests.
    pub counters: FarmCounters,
    /// Woken whenever a job changes state, for the watchers.
    changed: Notify,
    /// Tiles taken and changes, for the web monitor's event streams.
    pub events: Arc<events::FarmEvents>,
    /// The prepared scenes, each bundle prepared once.
    scenes: Arc<Scenes>,
    /// The memory every job's film and every encode is held within (`--max-film-bytes`).
    film_budget: Arc<FilmBudget>,
    /// Where jobs, scenes, tiles and results are kept across restarts, for reads.
    store: Arc<dyn JobStore>,
    /// The store's writer, with group commits; `None` when the store keeps nothing.
    committer: Option<Committer>,
    /// Set by [`Farm::stop`]: no more leases or submissions, and watchers are told to come back later.
    stopping: AtomicBool,
}

/// A page of jobs and every worker, for `farm jobs`.
#[derive(Debug, Clone)]
pub struct Listing {
    /// The page's jobs, by id.
    pub jobs: Vec<JobSummary>,
    /// Whether jobs with later ids follow the page.
    pub more: bool,
    /// The joined workers, by id.
    pub workers: Vec<WorkerSummary>,
    /// The coordinator instance the job ids belong to.
    pub instance: InstanceId,
    /// Whether the jobs survive a restart (the store keeps them).
    pub durable: bool,
    /// Outages of the store since the coordinator started.
    pub store_outages: u64,
    /// Why the store cannot be written now, during an outage: the operator's cue to free space.
    pub store_unwritable: Option<Unwritable>,
}

/// What the metrics show of the farm's state now.
#[derive(Debug, Clone)]
pub struct Gauges {
    /// How many jobs are in each state, in [`JobState::ALL`]'s order.
    pub jobs: Vec<(JobState, usize)>,
    /// Leases held by workers.
    pub leases: usize,
    /// Workers joined.
    pub workers: usize,
}

impl Farm {
    /// A coordinator with no jobs and no workers, keeping nothing across restarts.
    #[cfg(test)]
    pub fn new(config: CoordinatorConfig) -> Arc<Farm> {
        Farm::with_store(config, Arc::new(crate::store::NullStore::new()))
    }

    /// A coordinator with no jobs and no workers over `store`.
    fn with_store(config: CoordinatorConfig, store: Arc<dyn JobStore>) -> Arc<Farm> {
        let committer = store.durable().then(|| Committer::start(Arc::clone(&store)));
        let scenes = Arc::new(Scenes::new(config.scene_cache_entries, config.limits));
        let film_budget = FilmBudget::new(config.max_film_bytes, config.spill_dir());
        Arc::new(Farm {
            state: Mutex::new(FarmState::default()),
            config,
            counters: FarmCounters::default(),
            changed: Notify::new(),
            events: Arc::default(),
            scenes,
            film_budget,
            store,
            committer,
            stopping: AtomicBool::new(false),
        })
    }

    /// Whether the store keeps anything (`--data-dir`).
    pub fn durable(&self) -> bool {
        self.committer.is_some()
    }

    /// The instance this coordinator's job ids belong to (kept by the store with `--data-dir`, new otherwise).
    pub fn instance(&self) -> InstanceId {
        self.store.instance()
    }

    /// Refuses a request about job `job` that names another coordinator instance (0 names none).
    pub fn check_instance(&self, job: JobId, asked: InstanceId) -> Result<(), FarmError> {
        let ours = self.instance();
        if asked != 0 && asked != ours {
            return Err(FarmError::OtherInstance { job, asked, ours });
        }
        Ok(())
    }

    /// Queues changes for the store; the wait completes once they are committed.
    fn commit(&self, changes: Vec<Change>) -> Pending {
        match &self.committer {
            Some(committer) => committer.commit(changes),
            None => Pending::nothing(),
        }
    }

    /// Why the store cannot be written now, during an outage (see [`outage`](crate::store::outage)).
    pub fn store_outage(&self) -> Option<Unwritable> {
        self.committer.as_ref().and_then(|committer| committer.health.outage())
    }

    /// Outages of the store since the coordinator started.
    pub fn store_outages(&self) -> u64 {
        self.committer.as_ref().map_or(0, |committer| committer.health.outages.load(Ordering::Relaxed))
    }

    /// During an outage, why new work is refused now (`None` when the store can be written, or it is time to
    /// try it again).
    fn store_refusal(&self) -> Option<Unwritable> {
        self.committer.as_ref().and_then(|committer| committer.health.refusal())
    }

    /// Queues changes for the store without waiting for them.
    fn record(&self, changes: Vec<Change>) {
        if let Some(committer) = &self.committer {
            committer.record(changes);
        }
    }

    /// Whether [`Farm::stop`] was called.
    pub fn is_stopping(&self) -> bool {
        self.stopping.load(Ordering::Relaxed)
    }

    /// Begins a graceful stop: no more leases or submissions; workers are told to go (they reconnect to the
    /// restarted coordinator), and watchers are told to come back. Results still in flight are taken and
    /// committed; [`Farm::close`] then commits what is queued.
    pub fn stop(&self) {
        self.stopping.store(true, Ordering::Relaxed);
        self.lock().workers.tell_stopping();
        tracing::info!("stopping: no more leases; workers and watchers told to reconnect");
        self.notify_changed();
    }

    /// Commits everything queued for the store and closes it.
    pub fn close(&self) {
        if let Some(committer) = &self.committer {
            committer.close();
        }
    }

    /// The state, locked. A panic while it was held leaves it as consistent as any single step leaves it, so a
    /// poisoned lock is taken over rather than taking the coordinator down.
    fn lock(&self) -> MutexGuard<'_, FarmState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Tells the watchers that a job changed state.
    fn notify_changed(&self) {
        self.changed.notify_waiters();
        self.events.changed();
    }

    /// Waits until some job changes state, or `timeout` passes.
    pub async fn wait_for_change(&self, timeout: Duration) {
        let _ = tokio::time::timeout(timeout, self.changed.notified()).await;
    }

    /// The prepared scene of `bundle` (whose hash is `key`) with its caustics made to `quality` (`None`: the
    /// scene file's), counted as prepared or as a cache hit; and whether it was cached (or prepared for another
    /// submission).
    async fn prepared_scene(
        &self,
        key: BundleHash,
        bundle: Arc<SceneBundle>,
        quality: Option<CausticQuality>,
        slot: Slot,
    ) -> Result<(Arc<PreparedEntry>, bool), FarmError> {
        let (scene, cached) = self.scenes.get_or_prepare(key, bundle, quality, slot).await?;
        FarmCounters::bump(if cached { &self.counters.scene_cache_hits } else { &self.counters.scenes_prepared });
        Ok((scene, cached))
    }

    /// Cancels a job that has not finished; returns the state it is in afterwards.
    pub fn cancel(&self, id: JobId) -> Result<JobState, FarmError> {
        let mut state = self.lock();
        let job = state.jobs.get(id).ok_or(FarmError::NoJob(id))?;
        if job.state().is_finished() {
            return Ok(job.state());
        }
        end_job(&mut state, id, JobState::Cancelled, None);
        // Its finished tiles stay for `farm fetch --partial`, counted among the results kept in memory.
        retain(&mut state, id, self.config.keep_results);
        drop(state);
        self.record(vec![Change::State { job: id, state: JobState::Cancelled, error: None }]);
        tracing::info!(job = id, "job cancelled");
        self.notify_changed();
        Ok(JobState::Cancelled)
    }

    /// A job's status now.
    pub fn status(&self, id: JobId) -> Result<JobSummary, FarmError> {
        if self.is_stopping() {
            // Ends every watch, so the coordinator can stop; the clients watch the restarted one.
            return Err(FarmError::Stopping);
        }
        let mut state = self.lock();
        self.summary_locked(&mut state, id)
    }

    /// Job `id`'s summary from the locked state (whose job predicts its time left again if that is due).
    fn summary_locked(&self, state: &mut FarmState, id: JobId) -> Result<JobSummary, FarmError> {
        let active = state.leases.workers_per_job().get(&id).copied().unwrap_or(0);
        state.jobs.update(id, |job| job.summary(active)).ok_or(FarmError::NoJob(id))
    }

    /// Up to `max_jobs` jobs with ids after `after`, and every worker.
    pub fn list(&self, after: JobId, max_jobs: usize) -> Listing {
        let mut state = self.lock();
        let active = state.leases.workers_per_job();
        let (page, more) = state.jobs.page(after, max_jobs);
        let jobs = page
            .into_iter()
            .filter_map(|id| state.jobs.update(id, |job| job.summary(active.get(&id).copied().unwrap_or(0))))
            .collect();
        let mut workers: Vec<WorkerSummary> = state
            .workers
            .iter()
            .map(|(id, worker)| WorkerSummary {
                id,
                name: worker.name.clone(),
                threads: worker.threads,
                leases: state.leases.count_of(id),
                tiles_done: worker.tiles_done,
            })
            .collect();
        workers.sort_by_key(|worker| worker.id);
        drop(state);
        Listing {
            jobs,
            more,
            workers,
            instance: self.instance(),
            durable: self.durable(),
            store_outages: self.store_outages(),
            store_unwritable: self.store_outage(),
        }
    }

    /// The jobs by state, the leases and the workers, for the metrics.
    pub fn gauges(&self) -> Gauges {
        let state = self.lock();
        let jobs = JobState::ALL.into_iter().map(|wanted| (wanted, state.jobs.count(wanted))).collect();
        let leases = state.workers.iter().map(|(id, _)| state.leases.count_of(id)).sum();
        Gauges { jobs, leases, workers: state.workers.len() }
    }

    /// A finished job's image file and format: from memory for the last `keep_results` done jobs, else from
    /// the store.
    pub fn result(&self, id: JobId) -> Result<(Bytes, ImageFormat), FarmError> {
        let state = self.lock();
        let job = state.jobs.get(id).ok_or(FarmError::NoJob(id))?;
        let format = job.request().format;
        match (job.result(), job.state()) {
            (Some(file), JobState::Done) => return Ok((file.clone(), format)),
            (None, JobState::Done) => {}
            (_, JobState::Failed) => {
                return Err(FarmError::WrongState(format!(
                    "job {id} failed: {}",
                    job.error().unwrap_or("no reason given")
                )))
            }
            (_, JobState::Cancelled) => {
                return Err(FarmError::WrongState(format!(
                    "job {id} was cancelled; `farm fetch --partial` writes the tiles it finished"
                )))
            }
            (_, state) => {
                return Err(FarmError::WrongState(format!(
                    "job {id} is {} ({} of {} tiles done); wait for it with `farm fetch` or `farm watch`",
                    state.name(),
                    job.tiles_done(),
                    job.tile_count()
                )))
            }
        }
        drop(state);
        let expired = || {
            FarmError::Expired(format!(
                "job {id}'s image has expired: this coordinator keeps the last {} results in memory \
                 (--keep-results), and keeps older ones only with --data-dir",
                self.config.keep_results
            ))
        };
        if !self.durable() {
            return Err(expired());
        }
        match self.store.result(id)? {
            Some(file) => Ok((Bytes::from(file), format)),
            None => Err(expired()),
        }
    }

    /// A cancelled job's image as far as it got (its finished tiles, the others black), encoded on a blocking
    /// thread; for any other job, [`Farm::result`].
    pub async fn partial_result(&self, id: JobId) -> Result<(Bytes, ImageFormat), FarmError> {
        let partial = {
            let state = self.lock();
            let job = state.jobs.get(id).ok_or(FarmError::NoJob(id))?;
            let request = job.request();
            // A job restored without settings (they no longer decode) has no image shape, so nothing partial.
            let shape = request.settings.as_ref().map(|settings| (request.format, settings.width, settings.height));
            shape.filter(|_| job.state() == JobState::Cancelled).map(|shape| (job.partial_samples(), shape))
        };
        let Some((samples, (format, width, height))) = partial else { return self.result(id) };
        let Some(samples) = samples else {
            return Err(FarmError::Expired(format!(
                "job {id}'s finished tiles are no longer kept: this coordinator keeps the last {} results in \
                 memory (--keep-results), and a cancelled job's tiles not across a restart",
                self.config.keep_results
            )));
        };
        let failed = |error| FarmError::WrongState(format!("encoding job {id}'s partial image: {error}"));
        let samples = samples.map_err(|error| failed(error.to_string()))?;
        // A spilled film is read back, within the budget, on the blocking thread.
        let encoded = tokio::task::spawn_blocking(move || {
            let loaded = samples.load().map_err(|error| error.to_string())?;
            let file = format.encode_samples(width, height, loaded.samples).map_err(|error| error.to_string());
            drop(loaded.held);
            file
        })
        .await
        .map_err(|error| error.to_string())
        .and_then(|encoded| encoded);
        encoded.map(|file| (Bytes::from(file), format)).map_err(failed)
    }

    /// The prepared scene with this hash, if a cached scene or a job has it.
    pub fn blob(&self, hash: &SceneHash) -> Option<SceneBlob> {
        if let Some(blob) = self.scenes.blob(hash) {
            return Some(blob);
        }
        let state = self.lock();
        let blob =
            state.jobs.iter().filter_map(|job| job.scene()).map(|scene| &scene.blob).find(|blob| blob.hash() == hash);
        blob.cloned()
    }
}

/// Counts job `id`'s image file (or a cancelled job's finished tiles) among those kept in memory, forgetting
/// the oldest beyond `keep` (at least one is always kept).
fn retain(state: &mut FarmState, id: JobId, keep: usize) {
    state.retained.push_back(id);
    while state.retained.len() > keep.max(1) {
        let Some(oldest) = state.retained.pop_front() else { break };
        state.jobs.update(oldest, |job| job.forget_result());
    }
}

/// Ends an unfinished job: its tiles are no longer handed out, its leases end, and its workers are told.
fn end_job(state: &mut FarmState, id: JobId, end: JobState, error: Option<String>) {
    state.jobs.update(id, |job| job.stop(end, error));
    let_go(state, id);
}

/// Lets go of a job that ended: its leases end, and its workers are told to drop its tiles.
fn let_go(state: &mut FarmState, id: JobId) {
    let _ = state.leases.take_job(id);
    state.workers.revoke(id);
}

#[cfg(test)]
mod tests;
