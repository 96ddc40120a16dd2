//! Starting a coordinator from its store: [`Farm::open`] reads every job back before the coordinator serves,
//! and [`Farm::resume`] prepares the unfinished jobs' scenes again from their stored bundles, then hands out
//! only the tiles the store does not have.
//!
//! A resumed job keeps its id, settings and finished tiles; its prepared scene is built anew (the same image:
//! preparation is deterministic in what it renders), so workers download it once more. A done job's image file
//! stays in the store and is served from there.
//!
//! An unfinished job that another renderer version started never mixes that renderer's tiles with this one's:
//! it starts over (its stored tiles deleted, the whole image rendered again) when its settings still decode,
//! and fails with the reason otherwise (the settings are in the other renderer's format: submit it again).

use std::path::Path;
use std::sync::Arc;

use farm_core::scene::CausticQuality;
use farm_proto::settings::decode_settings;
use farm_proto::version::RENDERER_VERSION;

use super::{end_job, Farm};
use crate::config::CoordinatorConfig;
use crate::ids::{BundleHash, JobId, JobState};
use crate::jobs::{Job, JobRequest, Restart};
use crate::scenes::{hash_bundle, Slot};
use crate::store::{Change, JobStore, NullStore, SqliteStore, StoreError, StoredJob};

impl Farm {
    /// A coordinator over the store in `config.data_dir` (none: a store that keeps nothing), with every stored
    /// job read back. Call [`Farm::resume`] from the runtime to restart the unfinished ones.
    pub fn open(config: CoordinatorConfig) -> Result<Arc<Farm>, StoreError> {
        let store: Arc<dyn JobStore> = match &config.data_dir {
            Some(dir) => Arc::new(SqliteStore::open(Path::new(dir))?),
            None => Arc::new(NullStore::new()),
        };
        let stored = store.jobs()?;
        let farm = Farm::with_store(config, store);
        farm.restore(stored);
        farm.forget_beyond_cap();
        Ok(farm)
    }

    /// Puts the stored jobs back: finished ones as they were, unfinished ones with their tiles, waiting for
    /// their scene.
    fn restore(&self, stored: Vec<StoredJob>) {
        let mut state = self.lock();
        let mut failed = Vec::new();
        let mut restarted = Vec::new();
        for StoredJob { record, mut tiles, totals } in stored {
            let id = record.id;
            let other_renderer = !record.state.is_finished() && record.renderer != RENDERER_VERSION;
            let started_by =
                if record.renderer.is_empty() { "an earlier renderer".to_owned() } else { record.renderer.clone() };
            let (mut end, mut error) = (record.state, record.error);
            let settings = match decode_settings(&record.settings) {
                Ok(settings) => Some(settings),
                // A finished job needs its settings no more: it stays as it was (a done one can be fetched).
                Err(_) if end.is_finished() => None,
                Err(decode) => {
                    let reason = if other_renderer {
                        format!(
                            "it was started by renderer {started_by} and cannot be resumed by renderer \
                             {RENDERER_VERSION}: its stored settings are in the other renderer's format ({decode}); \
                             submit it again"
                        )
                    } else {
                        format!("its stored settings do not decode: {decode}")
                    };
                    tracing::error!(job = id, %reason, "a stored job's settings do not decode; it is marked failed");
                    failed.push((id, reason.clone()));
                    (end, error) = (JobState::Failed, Some(reason));
                    None
                }
            };
            // Started over only if it still runs: one whose settings no longer decode has just failed.
            let restart = other_renderer && !end.is_finished();
            if restart {
                tracing::warn!(
                    job = id,
                    discarded_tiles = tiles.len(),
                    started_by = %started_by,
                    renderer = RENDERER_VERSION,
                    "a job started by another renderer version starts over: tiles of two renderers are never mixed"
                );
                tiles.clear();
            }
            let request = JobRequest {
                label: record.label,
                priority: record.priority,
                settings,
                settings_bytes: record.settings,
                tile_size: record.tile_size,
                format: record.format,
                bundle: record.bundle,
                submitter: record.submitter,
                paused: record.paused,
            };
            let (job, ignored) = Job::restore(id, request, end, error, &tiles, &totals, Arc::clone(&self.film_budget));
            if restart {
                restarted.push(job.record());
            }
            if ignored > 0 {
                tracing::warn!(job = id, ignored, "stored tiles that do not fit the job");
            }
            if !job.state().is_finished() {
                let (done, tiles) = (job.tiles_done(), job.tile_count());
                tracing::info!(job = id, tiles_done = done, tiles, "job resumed from the store");
            }
            state.jobs.add(job);
        }
        drop(state);
        if !restarted.is_empty() {
            self.record(restarted.into_iter().map(Change::Restart).collect());
        }
        for (id, reason) in failed {
            self.record(vec![Change::State { job: id, state: JobState::Failed, error: Some(reason) }]);
        }
    }

    /// Restarts every unfinished restored job: those with every tile go straight to encoding; the others get
    /// their scene prepared again, in the background, and then tiles are handed out.
    pub fn resume(self: &Arc<Self>) {
        let mut encode = Vec::new();
        let mut prepare: Vec<(JobId, BundleHash, Option<CausticQuality>)> = Vec::new();
        {
            let mut state = self.lock();
            for id in state.jobs.ids() {
                match state.jobs.update(id, Job::restart) {
                    Some(Restart::Encode(samples)) => encode.push((id, samples)),
                    Some(Restart::Prepare(bundle)) => {
                        // Prepared to the quality the job was submitted with, its file's or its own.
                        let quality = state.jobs.update(id, |job| job.request().settings.map(|s| s.caustic_quality));
                        prepare.push((id, bundle, quality.flatten()));
                    }
                    Some(Restart::Nothing) | None => {}
                }
            }
        }
        for (id, samples) in encode {
            self.spawn_encode(id, samples);
        }
        if prepare.is_empty() {
            return;
        }
        let farm = Arc::clone(self);
        tokio::spawn(async move {
            for (id, bundle, quality) in prepare {
                if let Err(error) = farm.resume_job(id, bundle, quality).await {
                    tracing::error!(job = id, %error, "a stored job cannot be resumed; it is marked failed");
                    let reason = format!("resuming after a restart: {error}");
                    let mut state = farm.lock();
                    end_job(&mut state, id, JobState::Failed, Some(reason.clone()));
                    drop(state);
                    farm.record(vec![Change::State { job: id, state: JobState::Failed, error: Some(reason) }]);
                    farm.notify_changed();
                }
            }
        });
    }

    /// Prepares a resumed job's scene from its stored bundle, to the caustic quality of its stored settings, and
    /// makes the job runnable.
    async fn resume_job(&self, id: JobId, bundle: BundleHash, quality: Option<CausticQuality>) -> Result<(), String> {
        let store = Arc::clone(&self.store);
        let loaded = tokio::task::spawn_blocking(move || store.bundle(&bundle))
            .await
            .map_err(|error| format!("reading the scene bundle: {error}"))?
            .map_err(|error| error.to_string())?;
        let Some(files) = loaded else { return Err("its scene bundle is not in the store".into()) };
        let files = Arc::new(files);
        let name = files.scene_name.clone();
        self.lock().jobs.update(id, |job| job.set_scene_name(name));
        // A bundle changed in the store would render another image under the job's name.
        if hash_bundle(&files).await.map_err(|error| error.to_string())? != bundle {
            return Err("its stored scene bundle no longer matches its hash (the store was changed)".into());
        }
        let (scene, _) =
            self.prepared_scene(bundle, files, quality, Slot::WaitForOne).await.map_err(|error| error.to_string())?;
        let mut state = self.lock();
        if state.jobs.update(id, |job| job.attach_scene(scene)) != Some(true) {
            return Ok(());
        }
        state.workers.announce_work();
        drop(state);
        tracing::info!(job = id, "resumed job's scene prepared; handing out its missing tiles");
        self.notify_changed();
        Ok(())
    }
}
