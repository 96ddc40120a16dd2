//! [`JobQueue`]: every job since the coordinator started, and the order the ones handing out tiles get them:
//! higher priority first, then first come.
//!
//! A job changes only through [`JobQueue::update`], which files it again in the order afterwards, so the order
//! always holds exactly the jobs that hand out tiles (active, with their scene), whatever the change was. The
//! queue also counts the places taken by submissions still on their way ([`JobQueue::reserve`]), so
//! `--max-queued-jobs` is checked once, before an upload is read, and cannot be overrun by uploads that run at
//! the same time.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet};

use crate::error::FarmError;
use crate::ids::{JobId, JobState};
use crate::jobs::Job;
use crate::limits::Limits;

/// The jobs, and who gets tiles first.
#[derive(Debug, Default)]
pub struct JobQueue {
    /// Every job, by id.
    jobs: BTreeMap<JobId, Job>,
    /// The jobs that hand out tiles, in the order they get them.
    runnable: BTreeSet<(Reverse<i32>, JobId)>,
    /// The last job id given.
    last_id: JobId,
    /// Submissions admitted whose job does not exist yet: they count against `--max-queued-jobs`.
    reserved: usize,
}

impl JobQueue {
    /// The job with this id.
    pub fn get(&self, id: JobId) -> Option<&Job> {
        self.jobs.get(&id)
    }

    /// Every job, by id.
    pub fn iter(&self) -> impl Iterator<Item = &Job> {
        self.jobs.values()
    }

    /// The ids of the jobs that hand out tiles, in the order they get them.
    pub fn runnable(&self) -> Vec<JobId> {
        self.runnable.iter().map(|(_, id)| *id).collect()
    }

    /// The ids of every job.
    pub fn ids(&self) -> Vec<JobId> {
        self.jobs.keys().copied().collect()
    }

    /// How many jobs there are in `state`.
    pub fn count(&self, state: JobState) -> usize {
        self.jobs.values().filter(|job| job.state() == state).count()
    }

    /// An id for a new job.
    pub fn next_id(&mut self) -> JobId {
        self.last_id += 1;
        self.last_id
    }

    /// Adds a job (a new one, or one read back from the store, whose id later ids follow).
    pub fn add(&mut self, job: Job) {
        let id = job.id();
        self.last_id = self.last_id.max(id);
        self.jobs.insert(id, job);
        self.refile(id);
    }

    /// Takes job `id` out (a finished job being forgotten); its id is never given again.
    pub fn remove(&mut self, id: JobId) -> Option<Job> {
        let job = self.jobs.remove(&id)?;
        self.runnable.remove(&(Reverse(job.request().priority), id));
        Some(job)
    }

    /// The ids of the finished jobs, oldest first.
    pub fn finished_ids(&self) -> Vec<JobId> {
        self.jobs.values().filter(|job| job.state().is_finished()).map(Job::id).collect()
    }

    /// The ids of up to `max` jobs with ids after `after`, in order, and whether more follow.
    pub fn page(&self, after: JobId, max: usize) -> (Vec<JobId>, bool) {
        let mut jobs = self.jobs.range(after.saturating_add(1)..).map(|(id, _)| *id);
        let page: Vec<JobId> = jobs.by_ref().take(max).collect();
        let more = jobs.next().is_some();
        (page, more)
    }

    /// Changes job `id` by `change` (one of the job's own transitions), and files it again in the order.
    pub fn update<R>(&mut self, id: JobId, change: impl FnOnce(&mut Job) -> R) -> Option<R> {
        let job = self.jobs.get_mut(&id)?;
        let result = change(job);
        self.refile(id);
        Some(result)
    }

    /// Changes job `id`'s priority (false for a finished job), moving it to its new place in the order.
    pub fn set_priority(&mut self, id: JobId, priority: i32) -> Option<bool> {
        let job = self.jobs.get_mut(&id)?;
        // Its place is keyed by the old priority: taken out under it, filed again under the new one.
        self.runnable.remove(&(Reverse(job.request().priority), id));
        let changed = job.set_priority(priority);
        self.refile(id);
        Some(changed)
    }

    /// Puts job `id` in the order if it hands out tiles, and takes it out if not.
    fn refile(&mut self, id: JobId) {
        let Some(job) = self.jobs.get(&id) else { return };
        let place = (Reverse(job.request().priority), id);
        if job.hands_out_tiles() {
            self.runnable.insert(place);
        } else {
            self.runnable.remove(&place);
        }
    }

    /// Takes a place for a submission whose upload is about to be read, refused when unfinished jobs and
    /// places already taken fill `--max-queued-jobs`.
    pub fn reserve(&mut self, limits: &Limits) -> Result<(), FarmError> {
        let unfinished = self.jobs.values().filter(|job| !job.state().is_finished()).count() + self.reserved;
        limits.check_queue(unfinished)?;
        self.reserved += 1;
        Ok(())
    }

    /// Gives back a place taken by [`JobQueue::reserve`]: its job was added, or its submission failed.
    pub fn unreserve(&mut self) {
        self.reserved = self.reserved.saturating_sub(1);
    }
}
