//! A submission: [`Farm::admit`] takes its place in the queue before its upload is read, and [`Farm::submit`]
//! prepares its scene (unless the same files were prepared before), settles its settings, and queues its job.

use std::sync::Arc;

use bytes::Bytes;
use farm_core::render::{ImageFormat, RenderOverrides};
use farm_core::scene::SceneBundle;
use farm_proto::blob::short_hex;
use farm_proto::settings::encode_settings;

use super::Farm;
use crate::error::FarmError;
use crate::ids::{InstanceId, JobId};
use crate::jobs::{Job, JobRequest, JobSummary};
use crate::scenes::{hash_bundle, Slot};
use crate::store::Change;

/// What a client asks to render (its scene comes as the bundle beside it).
#[derive(Debug, Clone, PartialEq)]
pub struct JobOrder {
    /// How `farm jobs` names the job; empty for the scene's name.
    pub label: String,
    /// Higher runs first.
    pub priority: i32,
    /// Size, samples, depth and caustic quality replacing the scene file's (a caustic quality of its own
    /// prepares the scene for it).
    pub overrides: RenderOverrides,
    /// The tile side; `None` for the coordinator's `--tile-size`.
    pub tile_size: Option<u32>,
    /// The image file's format.
    pub format: ImageFormat,
    /// Who submits it, as the client declares it (empty: unknown).
    pub submitter: String,
}

/// What a submission made.
#[derive(Debug, Clone)]
pub struct Submitted {
    /// The job's id.
    pub id: JobId,
    /// The job as queued.
    pub summary: JobSummary,
    /// The scene's loading warnings.
    pub warnings: Vec<String>,
    /// Whether the scene was prepared already (nothing was built).
    pub scene_cached: bool,
    /// The coordinator instance the job id belongs to, for the client's job reference.
    pub instance: InstanceId,
}

/// A submission's place in the queue, from before its upload is read until its job is queued; dropped unused
/// (the upload or the scene was refused), it is given back.
#[derive(Debug)]
pub struct Admission {
    /// The farm whose queue the place is in.
    farm: Arc<Farm>,
    /// Whether the place is still taken (false once its job holds it).
    held: bool,
}

impl Drop for Admission {
    fn drop(&mut self) {
        if self.held {
            self.farm.lock().jobs.unreserve();
        }
    }
}

impl Farm {
    /// Takes a place in the queue for a submission, refused when `--max-queued-jobs` jobs are unfinished (or
    /// admitted), the store holds more than `--max-data-bytes`, or the store cannot be written (its disk is
    /// full): checked before the upload is read, so a full queue costs nothing.
    pub fn admit(self: &Arc<Self>) -> Result<Admission, FarmError> {
        if let Some(unwritable) = self.store_refusal() {
            return Err(FarmError::Store(unwritable.into()));
        }
        let stored = self.store.data_bytes()?;
        if stored > self.config.max_data_bytes {
            return Err(FarmError::Limit(format!(
                "the job store holds {stored} bytes, more than --max-data-bytes ({}); delete finished jobs \
                 with `farm delete JOB` (or ask the operator for a lower --keep-jobs)",
                self.config.max_data_bytes
            )));
        }
        self.lock().jobs.reserve(&self.config.limits)?;
        Ok(Admission { farm: Arc::clone(self), held: true })
    }

    /// Queues a job: prepares its scene unless a cached one was made from the same files, applies and checks
    /// the settings, lays out its tiles, and makes the client's reply with `reply` before queueing anything: a
    /// reply that cannot be made (it would not fit in a message, say) refuses the submission, so no job is
    /// queued that its client never hears of.
    pub async fn submit<R>(
        self: &Arc<Self>,
        mut admission: Admission,
        order: JobOrder,
        bundle: SceneBundle,
        reply: impl FnOnce(&Submitted) -> Result<R, FarmError>,
    ) -> Result<R, FarmError> {
        if self.is_stopping() {
            return Err(FarmError::Stopping);
        }
        let bundle = Arc::new(bundle);
        let key = hash_bundle(&bundle).await?;
        let quality = order.overrides.caustic_quality;
        let (scene, scene_cached) =
            self.prepared_scene(key, Arc::clone(&bundle), quality, Slot::RefuseWhenBusy).await?;
        let settings = self.config.limits.job_settings(&order.overrides, &scene.base_settings)?;
        let tile_size = order.tile_size.unwrap_or(self.config.default_tile_size);
        self.config.limits.check_tiles(&settings, tile_size)?;
        let request = JobRequest {
            label: if order.label.is_empty() { bundle.scene_name.clone() } else { order.label },
            priority: order.priority,
            settings: Some(settings),
            settings_bytes: Bytes::from(encode_settings(&settings)?),
            tile_size,
            format: order.format,
            bundle: key,
            submitter: order.submitter,
            paused: false,
        };
        let warnings = scene.warnings.clone();
        let id = self.lock().jobs.next_id();
        let mut job = Job::new(id, request, Arc::clone(&scene), Arc::clone(&self.film_budget));
        job.set_scene_name(bundle.scene_name.clone());
        let submitted = Submitted { id, summary: job.summary(0), warnings, scene_cached, instance: self.instance() };
        let reply = reply(&submitted)?;
        // The job is on disk before the client hears of it, so a restart resumes what the client is watching.
        if self.durable() {
            let changes = vec![Change::Bundle { hash: key, bundle: Arc::clone(&bundle) }, Change::Job(job.record())];
            self.commit(changes).committed().await?;
        }
        tracing::info!(
            job = id,
            label = %job.request().label,
            width = settings.width,
            height = settings.height,
            spp = settings.spp,
            tiles = job.tile_count(),
            tile_size,
            scene = %short_hex(scene.blob.hash()),
            scene_cached,
            "job queued"
        );
        let mut state = self.lock();
        state.jobs.add(job);
        // The job holds its place now.
        state.jobs.unreserve();
        admission.held = false;
        state.workers.announce_work();
        drop(state);
        self.forget_beyond_cap();
        self.notify_changed();
        Ok(reply)
    }
}
