//! [`Farm`]: the coordinator's shared state and the job side of it: submitting, watching, cancelling,
//! encoding the finished image, and fetching it. The worker side (leases, results, heartbeats) is
//! [`dispatch`](crate::dispatch).
//!
//! One mutex guards jobs, leases, workers and the scene cache together, so every operation sees them agree;
//! each holds it for microseconds (a tile result is a copy of its rows). The slow steps, preparing a scene and
//! encoding an image, run on blocking threads with the lock released.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use bytes::Bytes;
use farm_core::render::RenderOverrides;
use farm_core::scene::SceneBundle;
use farm_proto::blob::{short_hex, SceneBlob, SceneHash};
use farm_proto::pb::{JobSpec, ListJobsResponse, OutputFormat, SubmitResponse, WorkerStatus};
use farm_proto::samples::SampleFormat;
use farm_proto::settings::encode_settings;
use tokio::sync::Notify;

use crate::config::CoordinatorConfig;
use crate::error::FarmError;
use crate::image_file::encode_samples;
use crate::jobs::{Job, JobId, JobRequest, JobState};
use crate::leases::LeaseTable;
use crate::limits::unfinished_jobs;
use crate::prepare::{bundle_hash, prepare};
use crate::scene_cache::SceneCache;
use crate::stats::FarmCounters;
use crate::status::job_status;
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
}

impl Farm {
    /// A coordinator with no jobs and no workers.
    pub fn new(config: CoordinatorConfig) -> Arc<Farm> {
        let scenes = SceneCache::new(config.scene_cache_entries);
        let state = FarmState {
            jobs: BTreeMap::new(),
            runnable: BTreeSet::new(),
            last_job: 0,
            leases: LeaseTable::default(),
            workers: WorkerRegistry::default(),
            scenes,
        };
        Arc::new(Farm {
            state: Mutex::new(state),
            config,
            counters: FarmCounters::default(),
            changed: Notify::new(),
            preparing: tokio::sync::Mutex::new(()),
        })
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
        let bundle = Arc::new(bundle);
        let hashing = Arc::clone(&bundle);
        let key = tokio::task::spawn_blocking(move || bundle_hash(&hashing))
            .await
            .map_err(|error| FarmError::Internal(format!("hashing the scene: {error}")))?;
        let preparing = self.preparing.lock().await;
        let cached = self.lock().scenes.get(&key);
        let scene_cached = cached.is_some();
        let scene = match cached {
            Some(scene) => {
                FarmCounters::bump(&self.counters.scene_cache_hits);
                scene
            }
            None => {
                let (preparing, limits) = (Arc::clone(&bundle), self.config.limits);
                let scene = tokio::task::spawn_blocking(move || prepare(&preparing, &limits))
                    .await
                    .map_err(|error| FarmError::Internal(format!("preparing the scene: {error}")))??;
                FarmCounters::bump(&self.counters.scenes_prepared);
                let scene = Arc::new(scene);
                self.lock().scenes.insert(key, Arc::clone(&scene));
                scene
            }
        };
        drop(preparing);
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
        let format = OutputFormat::try_from(spec.format)
            .map(SampleFormat::from_wire)
            .map_err(|_| FarmError::Upload(format!("unknown output format {}", spec.format)))?;
        let request = JobRequest {
            label: if spec.label.is_empty() { bundle.scene_name.clone() } else { spec.label.clone() },
            priority: spec.priority,
            settings,
            settings_bytes: Bytes::from(encode_settings(&settings)?),
            tile_size,
            format,
            scene: Arc::clone(&scene),
        };
        let warnings = scene.warnings.clone();
        let mut state = self.lock();
        self.config.limits.check_queue(unfinished_jobs(&state))?;
        state.last_job += 1;
        let id = state.last_job;
        let job = Job::new(id, request);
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

    /// Cancels a job that has not finished; returns the state it is in afterwards.
    pub fn cancel(&self, id: JobId) -> Result<JobState, FarmError> {
        let mut state = self.lock();
        let job = state.jobs.get(&id).ok_or(FarmError::NoJob(id))?;
        if job.state.is_finished() {
            return Ok(job.state);
        }
        stop_job(&mut state, id, JobState::Cancelled, None);
        drop(state);
        tracing::info!(job = id, "job cancelled");
        self.notify_changed();
        Ok(JobState::Cancelled)
    }

    /// A job's status now.
    pub fn status(&self, id: JobId) -> Result<farm_proto::pb::JobStatus, FarmError> {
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

    /// A finished job's image file and format.
    pub fn result(&self, id: JobId) -> Result<(Bytes, SampleFormat), FarmError> {
        let state = self.lock();
        let job = state.jobs.get(&id).ok_or(FarmError::NoJob(id))?;
        match (&job.result, job.state) {
            (Some(file), JobState::Done) => Ok((file.clone(), job.request.format)),
            (_, JobState::Failed) => Err(FarmError::WrongState(format!(
                "job {id} failed: {}",
                job.error.as_deref().unwrap_or("no reason given")
            ))),
            (_, JobState::Cancelled) => Err(FarmError::WrongState(format!("job {id} was cancelled"))),
            (_, state) => Err(FarmError::WrongState(format!(
                "job {id} is {} ({} of {} tiles done); wait for it with `farm fetch` or `farm watch`",
                state.name(),
                job.done,
                job.tile_count()
            ))),
        }
    }

    /// The prepared scene with this hash, if a cached scene or a job has it.
    pub fn blob(&self, hash: &SceneHash) -> Option<SceneBlob> {
        let state = self.lock();
        if let Some(blob) = state.scenes.blob(hash) {
            return Some(blob.clone());
        }
        state.jobs.values().map(|job| &job.request.scene.blob).find(|blob| blob.hash() == hash).cloned()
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
            let encoded = encode_samples(format, width, height, samples);
            let mut state = farm.lock();
            let Some(job) = state.jobs.get_mut(&id) else { return };
            if job.state != JobState::Encoding {
                return;
            }
            match encoded {
                Ok(file) => {
                    let seconds = job.started.map_or(0.0, |started| started.elapsed().as_secs_f64());
                    tracing::info!(job = id, bytes = file.len(), running_s = seconds, "job done");
                    job.result = Some(Bytes::from(file));
                    job.finish(JobState::Done);
                }
                Err(error) => {
                    tracing::error!(job = id, %error, "encoding the image failed");
                    job.error = Some(error.to_string());
                    job.finish(JobState::Failed);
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
