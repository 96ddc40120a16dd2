//! [`Farm`]: the coordinator's shared state and the job side of it: submitting, watching, cancelling,
//! encoding the finished image, and fetching it. The worker side (leases, results, heartbeats) is
//! [`dispatch`](crate::dispatch).
//!
//! One mutex guards jobs, leases, workers and the scene cache together, so every operation sees them agree;
//! each holds it for microseconds (a tile result is a copy of its rows). The slow steps, preparing a scene and
//! encoding an image, run on blocking threads with the lock released, and so do the store's commits (see
//! [`store`](crate::store)): a call waits for its commit after releasing the lock.
//!
//! Finished results are bounded in memory: the image files of the last `keep_results` done jobs are kept;
//! older ones are read back from the store with `--data-dir`, and are reported expired without it.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use bytes::Bytes;
use farm_core::render::{ImageFormat, RenderOverrides};
use farm_core::scene::SceneBundle;
use farm_proto::blob::{short_hex, SceneBlob, SceneHash};
use farm_proto::pb::{JobSpec, ListJobsResponse, SubmitResponse, WorkerStatus};
use farm_proto::settings::encode_settings;
use tokio::sync::Notify;

use crate::config::CoordinatorConfig;
use crate::error::FarmError;
use crate::jobs::{Job, JobId, JobRequest, JobState};
use crate::leases::LeaseTable;
use crate::limits::unfinished_jobs;
use crate::prepare::{bundle_hash, prepare};
use crate::scene_cache::{BundleHash, PreparedEntry, SceneCache};
use crate::stats::FarmCounters;
use crate::status::job_status;
use crate::store::committer::Pending;
use crate::store::{Change, Committer, JobStore, NullStore};
use crate::workers::WorkerRegistry;

/// Everything the lock guards.
#[derive(Debug)]
pub struct FarmState {
    /// Every job since the coordinator started, by id.
    pub jobs: BTreeMap<JobId, Job>,
    /// The jobs that hand out tiles, in the order they get them: higher priority first, then first come.
    pub runnable: BTreeSet<(Reverse<i32>, JobId)>,
    /// The last job id given.
    pub last_job: JobId,
    /// The active leases.
    pub leases: LeaseTable,
    /// The joined workers.
    pub workers: WorkerRegistry,
    /// Recently prepared scenes.
    pub scenes: SceneCache,
    /// The done jobs whose image file is in memory, oldest first: at most `keep_results`.
    pub retained: VecDeque<JobId>,
}

/// The coordinator.
#[derive(Debug)]
pub struct Farm {
    /// Jobs, leases, workers, scenes.
    state: Mutex<FarmState>,
    /// The tunables.
    pub config: CoordinatorConfig,
    /// Counters for `farm jobs` and the tests.
    pub counters: FarmCounters,
    /// Woken whenever a job changes state, for the watchers.
    changed: Notify,
    /// Held while a scene is prepared, so two submissions of the same new scene prepare it once (the second
    /// finds it cached) rather than twice: preparing takes every core, and two preparations of one scene need
    /// not serialize to the same bytes (the octree records its build time), which would ship it twice.
    preparing: tokio::sync::Mutex<()>,
    /// Where jobs, scenes, tiles and results are kept across restarts, for reads.
    pub(crate) store: Arc<dyn JobStore>,
    /// The store's writer, with group commits; `None` when the store keeps nothing.
    pub(crate) committer: Option<Committer>,
    /// Set by [`Farm::stop`]: no more leases or submissions, and watchers are told to come back later.
    stopping: AtomicBool,
}

impl Farm {
    /// A coordinator with no jobs and no workers, keeping nothing across restarts.
    pub fn new(config: CoordinatorConfig) -> Arc<Farm> {
        Farm::with_store(config, Arc::new(NullStore))
    }

    /// A coordinator with no jobs and no workers over `store`.
    pub(crate) fn with_store(config: CoordinatorConfig, store: Arc<dyn JobStore>) -> Arc<Farm> {
        let committer = store.durable().then(|| Committer::start(Arc::clone(&store)));
        let scenes = SceneCache::new(config.scene_cache_entries);
        let state = FarmState {
            jobs: BTreeMap::new(),
            runnable: BTreeSet::new(),
            last_job: 0,
            leases: LeaseTable::default(),
            workers: WorkerRegistry::default(),
            scenes,
            retained: VecDeque::new(),
        };
        Arc::new(Farm {
            state: Mutex::new(state),
            config,
            counters: FarmCounters::default(),
            changed: Notify::new(),
            preparing: tokio::sync::Mutex::new(()),
            store,
            committer,
            stopping: AtomicBool::new(false),
        })
    }

    /// Whether the store keeps anything (`--data-dir`).
    pub fn durable(&self) -> bool {
        self.committer.is_some()
    }

    /// Queues changes for the store; the wait completes once they are committed.
    pub(crate) fn commit(&self, changes: Vec<Change>) -> Pending {
        match &self.committer {
            Some(committer) => committer.commit(changes),
            None => Pending::nothing(),
        }
    }

    /// Queues changes for the store without waiting for them.
    pub(crate) fn record(&self, changes: Vec<Change>) {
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
        let state = self.lock();
        for (_, worker) in state.workers.iter() {
            // Ends the worker's event stream with UNAVAILABLE: the worker reconnects, to the restarted coordinator.
            let _ = worker.events.try_send(Err(tonic::Status::unavailable("the coordinator is stopping")));
        }
        drop(state);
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
    pub(crate) fn lock(&self) -> MutexGuard<'_, FarmState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Tells the watchers that a job changed state.
    pub(crate) fn notify_changed(&self) {
        self.changed.notify_waiters();
    }

    /// Waits until some job changes state, or `timeout` passes.
    pub async fn wait_for_change(&self, timeout: Duration) {
        let _ = tokio::time::timeout(timeout, self.changed.notified()).await;
    }

    /// Queues a job: prepares its scene unless a cached one was made from the same files, applies and checks
    /// the settings, and lays out its tiles.
    pub async fn submit(self: &Arc<Self>, spec: JobSpec, bundle: SceneBundle) -> Result<SubmitResponse, FarmError> {
        if self.is_stopping() {
            return Err(FarmError::Stopping);
        }
        let bundle = Arc::new(bundle);
        let hashing = Arc::clone(&bundle);
        let key = tokio::task::spawn_blocking(move || bundle_hash(&hashing))
            .await
            .map_err(|error| FarmError::Internal(format!("hashing the scene: {error}")))?;
        let (scene, scene_cached) = self.prepared_scene(key, Arc::clone(&bundle)).await?;
        let overrides =
            RenderOverrides { width: spec.width, height: spec.height, spp: spec.spp, max_depth: spec.max_depth };
        let settings = overrides.apply(&scene.base_settings)?;
        self.config.limits.check_settings(&settings)?;
        let tile_size = match spec.tile_size {
            0 => self.config.default_tile_size,
            size if size > CoordinatorConfig::MAX_TILE_SIZE => {
                return Err(FarmError::Upload(format!(
                    "tile size {size} is more than {} (a tile's result must fit in one message)",
                    CoordinatorConfig::MAX_TILE_SIZE
                )))
            }
            size => size,
        };
        let format = farm_proto::format::from_wire(spec.format)
            .ok_or_else(|| FarmError::Upload(format!("unknown output format {}", spec.format)))?;
        let request = JobRequest {
            label: if spec.label.is_empty() { bundle.scene_name.clone() } else { spec.label.clone() },
            priority: spec.priority,
            settings,
            settings_bytes: Bytes::from(encode_settings(&settings)?),
            tile_size,
            format,
            scene: Some(Arc::clone(&scene)),
            bundle: key,
        };
        let warnings = scene.warnings.clone();
        let id = {
            let mut state = self.lock();
            self.config.limits.check_queue(unfinished_jobs(&state))?;
            state.last_job += 1;
            state.last_job
        };
        let job = Job::new(id, request);
        // The job is on disk before the client hears of it, so a restart resumes what the client is watching.
        if self.durable() {
            let changes = vec![Change::Bundle { hash: key, bundle: Arc::clone(&bundle) }, Change::Job(job.record())];
            self.commit(changes).committed().await?;
        }
        let mut state = self.lock();
        tracing::info!(
            job = id,
            label = %job.request.label,
            width = settings.width,
            height = settings.height,
            spp = settings.spp,
            tiles = job.tile_count(),
            tile_size,
            scene = %short_hex(scene.blob.hash()),
            scene_cached,
            "job queued"
        );
        let status = job_status(&job, 0);
        state.runnable.insert((Reverse(spec.priority), id));
        state.jobs.insert(id, job);
        state.workers.announce_work();
        drop(state);
        self.notify_changed();
        Ok(SubmitResponse { job_id: id, status: Some(status), warnings, scene_cached })
    }

    /// The prepared scene of a bundle: the cached one made from the same files, or a new one; and whether it
    /// was cached.
    pub(crate) async fn prepared_scene(
        &self,
        key: BundleHash,
        bundle: Arc<SceneBundle>,
    ) -> Result<(Arc<PreparedEntry>, bool), FarmError> {
        let preparing = self.preparing.lock().await;
        if let Some(scene) = self.lock().scenes.get(&key) {
            FarmCounters::bump(&self.counters.scene_cache_hits);
            return Ok((scene, true));
        }
        let limits = self.config.limits;
        let scene = tokio::task::spawn_blocking(move || prepare(&bundle, &limits))
            .await
            .map_err(|error| FarmError::Internal(format!("preparing the scene: {error}")))??;
        FarmCounters::bump(&self.counters.scenes_prepared);
        let scene = Arc::new(scene);
        self.lock().scenes.insert(key, Arc::clone(&scene));
        drop(preparing);
        Ok((scene, false))
    }

    /// Cancels a job that has not finished; returns the state it is in afterwards.
    pub fn cancel(&self, id: JobId) -> Result<JobState, FarmError> {
        let mut state = self.lock();
        let job = state.jobs.get(&id).ok_or(FarmError::NoJob(id))?;
        if job.state.is_finished() {
            return Ok(job.state);
        }
        stop_job(&mut state, id, JobState::Cancelled, None);
        drop(state);
        self.record(vec![Change::State { job: id, state: JobState::Cancelled, error: None }]);
        tracing::info!(job = id, "job cancelled");
        self.notify_changed();
        Ok(JobState::Cancelled)
    }

    /// A job's status now.
    pub fn status(&self, id: JobId) -> Result<farm_proto::pb::JobStatus, FarmError> {
        if self.is_stopping() {
            // Ends every watch, so the coordinator can stop; the clients watch the restarted one.
            return Err(FarmError::Stopping);
        }
        let state = self.lock();
        let job = state.jobs.get(&id).ok_or(FarmError::NoJob(id))?;
        let active = state.leases.workers_per_job().get(&id).copied().unwrap_or(0);
        Ok(job_status(job, active))
    }

    /// Every job, and the counters.
    pub fn list(&self) -> ListJobsResponse {
        let state = self.lock();
        let active = state.leases.workers_per_job();
        let jobs = state.jobs.values().map(|job| job_status(job, active.get(&job.id).copied().unwrap_or(0))).collect();
        let mut workers: Vec<WorkerStatus> = state
            .workers
            .iter()
            .map(|(id, worker)| WorkerStatus {
                worker_id: id,
                name: worker.name.clone(),
                threads: worker.threads,
                leases: state.leases.count_of(id) as u32,
                tiles_done: worker.tiles_done,
            })
            .collect();
        workers.sort_by_key(|worker| worker.worker_id);
        ListJobsResponse { jobs, stats: Some(self.counters.snapshot(state.workers.len())), workers }
    }

    /// A finished job's image file and format: from memory for the last `keep_results` done jobs, else from
    /// the store.
    pub fn result(&self, id: JobId) -> Result<(Bytes, ImageFormat), FarmError> {
        let state = self.lock();
        let job = state.jobs.get(&id).ok_or(FarmError::NoJob(id))?;
        let format = job.request.format;
        match (&job.result, job.state) {
            (Some(file), JobState::Done) => return Ok((file.clone(), format)),
            (None, JobState::Done) => {}
            (_, JobState::Failed) => {
                return Err(FarmError::WrongState(format!(
                    "job {id} failed: {}",
                    job.error.as_deref().unwrap_or("no reason given")
                )))
            }
            (_, JobState::Cancelled) => return Err(FarmError::WrongState(format!("job {id} was cancelled"))),
            (_, state) => {
                return Err(FarmError::WrongState(format!(
                    "job {id} is {} ({} of {} tiles done); wait for it with `farm fetch` or `farm watch`",
                    state.name(),
                    job.done,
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

    /// The prepared scene with this hash, if a cached scene or a job has it.
    pub fn blob(&self, hash: &SceneHash) -> Option<SceneBlob> {
        let state = self.lock();
        if let Some(blob) = state.scenes.blob(hash) {
            return Some(blob.clone());
        }
        state
            .jobs
            .values()
            .filter_map(|job| job.request.scene.as_ref())
            .map(|scene| &scene.blob)
            .find(|blob| blob.hash() == hash)
            .cloned()
    }

    /// Encodes a job's image on a blocking thread and marks the job done (or failed).
    pub(crate) fn spawn_encode(self: &Arc<Self>, id: JobId, samples: Vec<u8>) {
        let farm = Arc::clone(self);
        let Some((format, width, height)) = self.lock().jobs.get(&id).map(|job| {
            let settings = &job.request.settings;
            (job.request.format, settings.width, settings.height)
        }) else {
            return;
        };
        tokio::task::spawn_blocking(move || {
            let encoded = format.encode_samples(width, height, samples);
            let mut state = farm.lock();
            let Some(job) = state.jobs.get_mut(&id) else { return };
            if job.state != JobState::Encoding {
                return;
            }
            match encoded {
                Ok(file) => {
                    let seconds = job.started.map_or(0.0, |started| started.elapsed().as_secs_f64());
                    tracing::info!(job = id, bytes = file.len(), running_s = seconds, "job done");
                    let file = Bytes::from(file);
                    job.result = Some(file.clone());
                    job.finish(JobState::Done);
                    farm.record(vec![Change::Result { job: id, file }]);
                    state.retained.push_back(id);
                    while state.retained.len() > farm.config.keep_results.max(1) {
                        let Some(oldest) = state.retained.pop_front() else { break };
                        if let Some(job) = state.jobs.get_mut(&oldest) {
                            job.result = None;
                        }
                    }
                }
                Err(error) => {
                    tracing::error!(job = id, %error, "encoding the image failed");
                    job.error = Some(error.to_string());
                    job.finish(JobState::Failed);
                    farm.record(vec![Change::State { job: id, state: JobState::Failed, error: job.error.clone() }]);
                }
            }
            drop(state);
            farm.notify_changed();
        });
    }
}

/// Ends an active job: its tiles are no longer handed out, its leases end, and its workers are told.
pub(crate) fn stop_job(state: &mut FarmState, id: JobId, end: JobState, error: Option<String>) {
    let _ = state.leases.take_job(id);
    if let Some(job) = state.jobs.get_mut(&id) {
        state.runnable.remove(&(Reverse(job.request.priority), id));
        job.error = error;
        job.finish(end);
    }
    state.workers.revoke(id);
}
