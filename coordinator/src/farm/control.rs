//! What an operator changes about an unfinished job while it runs: its priority (`farm priority`), and whether
//! it hands out tiles (`farm pause`, `farm resume`), from the CLI or the web monitor.

use super::Farm;
use crate::error::FarmError;
use crate::ids::JobId;
use crate::jobs::JobSummary;
use crate::store::Change;

impl Farm {
    /// Sets an unfinished job's priority; its tiles go out in the new order from the next lease on.
    pub fn set_priority(&self, id: JobId, priority: i32) -> Result<JobSummary, FarmError> {
        let mut state = self.lock();
        match state.jobs.set_priority(id, priority) {
            None => return Err(FarmError::NoJob(id)),
            Some(false) => return Err(finished(id)),
            Some(true) => {}
        }
        let summary = self.summary_locked(&mut state, id)?;
        drop(state);
        self.record(vec![Change::Control { job: id, priority, paused: summary.paused }]);
        tracing::info!(job = id, priority, "job priority changed");
        self.notify_changed();
        Ok(summary)
    }

    /// Pauses (`paused`) or resumes an unfinished job. Pausing takes back the leases it has out, and tells
    /// their workers to drop them, so the farm turns to other jobs at once; the tiles go out again on resume.
    pub fn set_paused(&self, id: JobId, paused: bool) -> Result<JobSummary, FarmError> {
        let mut state = self.lock();
        match state.jobs.update(id, |job| job.set_paused(paused)) {
            None => return Err(FarmError::NoJob(id)),
            Some(false) => return Err(finished(id)),
            Some(true) => {}
        }
        let taken_back = if paused {
            let leases = state.leases.take_job(id);
            let taken_back = leases.len();
            state.jobs.update(id, |job| {
                for (key, _) in leases {
                    job.give_back(key.tile);
                }
            });
            state.workers.revoke(id);
            taken_back
        } else {
            state.workers.announce_work();
            0
        };
        let summary = self.summary_locked(&mut state, id)?;
        drop(state);
        self.record(vec![Change::Control { job: id, priority: summary.priority, paused }]);
        tracing::info!(job = id, paused, taken_back, "job {}", if paused { "paused" } else { "resumed" });
        self.notify_changed();
        Ok(summary)
    }
}

/// The refusal of a change to a finished job.
fn finished(id: JobId) -> FarmError {
    FarmError::WrongState(format!("job {id} is finished: only a queued or running job can be changed"))
}
