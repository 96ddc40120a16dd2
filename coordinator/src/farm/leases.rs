//! [`LeaseTable`]: which worker holds which tile, under which attempt, until when.
//!
//! A lease is one attempt at one tile, named by `(job, tile, attempt)`. At most one lease per tile is active:
//! a tile goes back to its job's queue only when its lease ends (expired, its worker disconnected, or its job
//! cancelled), and the next lease of it gets the next attempt number. Every heartbeat of a worker moves the
//! deadline of all its leases, but never past the lease's age limit (its grant plus `--max-lease-age-ms`): a
//! heartbeat says the worker is alive, not that the tile progresses. A lease whose deadline passes is taken back
//! by the coordinator's sweep.
//!
//! ```text
//!   pending ──lease──> leased(attempt n, worker w, deadline) ──result──> done
//!      ^                    │ deadline passed / w disconnected
//!      └────────────────────┘ (back to the front of the queue; the next lease is attempt n + 1)
//! ```
//! A result for a tile that is not done is accepted whichever attempt it comes from (all attempts compute the
//! same bytes); one for a tile already done is compared with the stored bytes (see [`dispatch`](super::dispatch)).

use std::collections::{HashMap, HashSet};
use std::time::Instant;

use crate::ids::{JobId, WorkerId};

/// A tile of a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TileKey {
    /// The job.
    pub job: JobId,
    /// The tile's index in the job's grid.
    pub tile: u32,
}

/// One attempt at one tile: how a worker names a lease it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeaseId {
    /// The job.
    pub job: JobId,
    /// The tile's index in the job's grid.
    pub tile: u32,
    /// The attempt.
    pub attempt: u32,
}

impl LeaseId {
    /// The tile it leases.
    pub fn key(&self) -> TileKey {
        TileKey { job: self.job, tile: self.tile }
    }
}

/// An active lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lease {
    /// Which attempt at the tile this is (1 for the first).
    pub attempt: u32,
    /// Who holds it.
    pub worker: WorkerId,
    /// When it expires unless a heartbeat renews it.
    pub deadline: Instant,
    /// The latest it may live, however often it is renewed: a hung render thread does not hold a tile for ever.
    pub expires_by: Instant,
}

impl Lease {
    /// Whether it ends for its age rather than for a missed heartbeat.
    pub fn aged_out(&self) -> bool {
        self.deadline >= self.expires_by
    }
}

/// Every active lease, by tile and by worker.
#[derive(Debug, Default)]
pub struct LeaseTable {
    /// The lease of each leased tile.
    active: HashMap<TileKey, Lease>,
    /// Each worker's leased tiles, so a heartbeat or a disconnect touches only that worker's leases.
    by_worker: HashMap<WorkerId, HashSet<TileKey>>,
}

impl LeaseTable {
    /// Records a new lease of `key`.
    pub fn grant(&mut self, key: TileKey, lease: Lease) {
        self.by_worker.entry(lease.worker).or_default().insert(key);
        if let Some(previous) = self.active.insert(key, lease) {
            self.forget_worker_key(previous.worker, key);
        }
    }

    /// The lease of `key`, if the tile is leased.
    #[cfg(test)]
    pub fn get(&self, key: &TileKey) -> Option<&Lease> {
        self.active.get(key)
    }

    /// Ends the lease of `key` (its result arrived, or its job ended).
    pub fn release(&mut self, key: &TileKey) -> Option<Lease> {
        let lease = self.active.remove(key)?;
        self.forget_worker_key(lease.worker, *key);
        Some(lease)
    }

    /// Removes `key` from `worker`'s set.
    fn forget_worker_key(&mut self, worker: WorkerId, key: TileKey) {
        if let Some(keys) = self.by_worker.get_mut(&worker) {
            keys.remove(&key);
            if keys.is_empty() {
                self.by_worker.remove(&worker);
            }
        }
    }

    /// Moves the deadline of every lease `worker` holds to `deadline`, or to its age limit if that is sooner.
    pub fn renew(&mut self, worker: WorkerId, deadline: Instant) {
        for key in self.by_worker.get(&worker).into_iter().flatten() {
            if let Some(lease) = self.active.get_mut(key) {
                lease.deadline = deadline.min(lease.expires_by);
            }
        }
    }

    /// Whether `worker` holds `key` under `attempt`.
    pub fn holds(&self, worker: WorkerId, key: &TileKey, attempt: u32) -> bool {
        self.active.get(key).is_some_and(|lease| lease.worker == worker && lease.attempt == attempt)
    }

    /// Ends and returns every lease whose deadline is before `now`.
    pub fn take_expired(&mut self, now: Instant) -> Vec<(TileKey, Lease)> {
        let expired: Vec<TileKey> =
            self.active.iter().filter(|(_, lease)| lease.deadline < now).map(|(key, _)| *key).collect();
        expired.into_iter().filter_map(|key| self.release(&key).map(|lease| (key, lease))).collect()
    }

    /// Ends and returns every lease of `worker`.
    pub fn take_worker(&mut self, worker: WorkerId) -> Vec<(TileKey, Lease)> {
        let keys = self.by_worker.remove(&worker).unwrap_or_default();
        keys.into_iter().filter_map(|key| self.active.remove(&key).map(|lease| (key, lease))).collect()
    }

    /// Up to `max` of `job`'s leased tiles with their holders, for the monitor, by tile.
    pub fn of_job(&self, job: JobId, max: usize) -> Vec<(u32, WorkerId)> {
        let mut tiles: Vec<(u32, WorkerId)> =
            self.active.iter().filter(|(key, _)| key.job == job).map(|(key, lease)| (key.tile, lease.worker)).collect();
        tiles.sort_unstable();
        tiles.truncate(max);
        tiles
    }

    /// Ends every lease of `job`.
    pub fn take_job(&mut self, job: JobId) -> Vec<(TileKey, Lease)> {
        let keys: Vec<TileKey> = self.active.keys().filter(|key| key.job == job).copied().collect();
        keys.into_iter().filter_map(|key| self.release(&key).map(|lease| (key, lease))).collect()
    }

    /// How many leases `worker` holds.
    pub fn count_of(&self, worker: WorkerId) -> usize {
        self.by_worker.get(&worker).map_or(0, HashSet::len)
    }

    /// The distinct workers holding a lease of each job.
    pub fn workers_per_job(&self) -> HashMap<JobId, usize> {
        let mut pairs: HashSet<(JobId, WorkerId)> = HashSet::new();
        for (key, lease) in &self.active {
            pairs.insert((key.job, lease.worker));
        }
        let mut counts = HashMap::new();
        for (job, _) in pairs {
            *counts.entry(job).or_insert(0) += 1;
        }
        counts
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::{Lease, LeaseTable, TileKey};

    #[test]
    fn leases_expire_renew_and_follow_their_worker() {
        let now = Instant::now();
        let mut table = LeaseTable::default();
        let key = |tile| TileKey { job: 1, tile };
        let lease = |worker| {
            let deadline = now + Duration::from_secs(1);
            Lease { attempt: 1, worker, deadline, expires_by: now + Duration::from_secs(60) }
        };
        table.grant(key(0), lease(7));
        table.grant(key(1), lease(8));
        assert!(table.holds(7, &key(0), 1));
        assert!(!table.holds(7, &key(0), 2));
        table.renew(7, now + Duration::from_secs(5));
        let expired = table.take_expired(now + Duration::from_secs(2));
        assert_eq!(expired.len(), 1);
        assert_eq!(expired[0].0, key(1));
        assert_eq!(table.count_of(8), 0);
        assert_eq!(table.workers_per_job().get(&1), Some(&1));
        assert_eq!(table.take_worker(7).len(), 1);
        assert!(table.get(&key(0)).is_none());
    }

    #[test]
    fn heartbeats_never_renew_a_lease_past_its_age_limit() {
        let now = Instant::now();
        let mut table = LeaseTable::default();
        let key = TileKey { job: 1, tile: 0 };
        let expires_by = now + Duration::from_secs(3);
        table.grant(key, Lease { attempt: 1, worker: 7, deadline: now + Duration::from_secs(1), expires_by });
        table.renew(7, now + Duration::from_secs(2));
        assert!(table.take_expired(now + Duration::from_millis(1500)).is_empty(), "renewed within its age");
        table.renew(7, now + Duration::from_secs(10));
        let expired = table.take_expired(now + Duration::from_millis(3001));
        assert_eq!(expired.len(), 1, "the heartbeat could not carry it past its age limit");
        assert!(expired[0].1.aged_out());
    }
}
