//! Forgetting finished jobs: [`Farm::delete`] (`farm delete`) for one job, and the `--keep-jobs` cap, which
//! forgets the oldest finished jobs once more are kept, so neither the job table nor the store grows forever.
//!
//! At the cap the oldest finished jobs go, not new submissions: an operator expects a farm to keep working
//! unattended, the way a log rotates, and a finished job's image was there to fetch for as long as
//! `--keep-jobs` later jobs took. Unfinished jobs are never forgotten; `--max-queued-jobs` bounds them.

use super::{Farm, FarmState};
use crate::error::FarmError;
use crate::ids::{JobId, JobState};
use crate::store::Change;

impl Farm {
    /// Forgets finished job `id`: its memory, its stored rows and its image file. Refused while it is
    /// unfinished, and while the store cannot be written. Returns the state it had finished in, once the store has forgotten it too.
    pub async fn delete(&self, id: JobId) -> Result<JobState, FarmError> {
        // While the store cannot be written the job stays, rather than leaving memory but not the store.
        if let Some(unwritable) = self.store_refusal() {
            return Err(FarmError::Store(unwritable.into()));
        }
        let finished = self.forget_finished(id)?;
        self.commit(vec![Change::Delete { job: id }]).committed().await?;
        tracing::info!(job = id, state = finished.name(), "job deleted");
        self.notify_changed();
        Ok(finished)
    }

    /// Takes finished job `id` out of the farm's state; returns the state it had finished in.
    fn forget_finished(&self, id: JobId) -> Result<JobState, FarmError> {
        let mut state = self.lock();
        let finished = state.jobs.get(id).ok_or(FarmError::NoJob(id))?.state();
        if !finished.is_finished() {
            return Err(FarmError::WrongState(format!(
                "job {id} is {}; cancel it first (`farm cancel {id}`), then delete it",
                finished.name()
            )));
        }
        forget(&mut state, id);
        Ok(finished)
    }

    /// Forgets the oldest finished jobs beyond `--keep-jobs`, from memory and from the store (without waiting
    /// for the commit: nothing is answered from it).
    pub(super) fn forget_beyond_cap(&self) {
        let mut state = self.lock();
        let finished = state.jobs.finished_ids();
        let excess = finished.len().saturating_sub(self.config.keep_jobs);
        if excess == 0 {
            return;
        }
        let oldest = &finished[..excess];
        for &id in oldest {
            forget(&mut state, id);
        }
        drop(state);
        tracing::info!(
            jobs = excess,
            first = oldest.first().copied().unwrap_or_default(),
            last = oldest.last().copied().unwrap_or_default(),
            keep_jobs = self.config.keep_jobs,
            "forgot the oldest finished jobs beyond --keep-jobs"
        );
        self.record(oldest.iter().map(|&job| Change::Delete { job }).collect());
    }
}

/// Takes a finished job out of the farm's state.
fn forget(state: &mut FarmState, id: JobId) {
    let _ = state.jobs.remove(id);
    state.retained.retain(|&kept| kept != id);
}
