//! A finished job's image file: its samples encoded by the core's encoder on a blocking thread, with the lock
//! released, then the job marked done (or failed). Finished results are bounded in memory: the image files of
//! the last `keep_results` done jobs are kept (with the finished tiles of cancelled jobs, for their partial
//! image); older ones are read back from the store with `--data-dir`, and are reported expired without it.
//! A cancelled job's partial image is encoded the same way, when it is asked for.
//!
//! The encoder takes the whole image: a film in memory hands over its buffer (and its share of
//! `--max-film-bytes` with it, until the file is made); a spilled film is read back once the budget has room
//! ([`FilmSamples::load`]), so encodes too stay within the budget, but for one image at a time beyond it.

use std::sync::Arc;

use bytes::Bytes;

use super::{retain, Farm};
use crate::film::FilmSamples;
use crate::ids::{JobId, JobState};
use crate::store::Change;

impl Farm {
    /// Encodes job `id`'s image from its `samples` on a blocking thread, and marks the job done (or failed).
    pub(super) fn spawn_encode(self: &Arc<Self>, id: JobId, samples: FilmSamples) {
        let farm = Arc::clone(self);
        let Some((format, width, height)) = self.lock().jobs.get(id).and_then(|job| {
            let request = job.request();
            request.settings.map(|settings| (request.format, settings.width, settings.height))
        }) else {
            return;
        };
        tokio::task::spawn_blocking(move || {
            let mut preview = None;
            let outcome: Result<Bytes, String> = samples.load().map_err(|error| error.to_string()).and_then(|loaded| {
                // The monitor's preview of the finished image, from the same samples (at most 1 MiB).
                preview = Some(Arc::new(crate::preview::whole(&loaded.samples, format, width, height)));
                let file = format.encode_samples(width, height, loaded.samples);
                drop(loaded.held);
                file.map(Bytes::from).map_err(|error| error.to_string())
            });
            let mut state = farm.lock();
            let Some(true) = state.jobs.update(id, |job| job.encoded(outcome.clone())) else { return };
            if let Some(preview) = preview {
                state.jobs.update(id, |job| job.set_preview(preview));
            }
            match outcome {
                Ok(file) => {
                    let (running_s, totals) = state
                        .jobs
                        .get(id)
                        .map_or((0.0, Default::default()), |job| (job.running_seconds(), job.cost().reported()));
                    tracing::info!(job = id, bytes = file.len(), running_s, "job done");
                    farm.record(vec![Change::Result { job: id, file, totals }]);
                    retain(&mut state, id, farm.config.keep_results);
                }
                Err(error) => {
                    tracing::error!(job = id, %error, "encoding the image failed");
                    farm.record(vec![Change::State { job: id, state: JobState::Failed, error: Some(error) }]);
                }
            }
            drop(state);
            farm.notify_changed();
        });
    }
}
