//! [`WorkerRegistry`]: the workers joined now, and the stream of [`Notice`]s to each.

use std::collections::HashMap;
use std::time::Instant;

use tokio::sync::mpsc;

use crate::ids::{JobId, WorkerId};

/// What the coordinator tells a joined worker on its event stream (the worker service turns it into the wire's
/// event).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notice {
    /// Tiles are waiting: ask for leases.
    WorkAvailable,
    /// The job was cancelled or failed: drop its tiles.
    Revoked(JobId),
    /// The coordinator is stopping: reconnect, to the restarted one.
    Stopping,
}

/// The sending end of a worker's event stream.
pub type EventSender = mpsc::Sender<Notice>;

/// A joined worker as `farm jobs` lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerSummary {
    /// Its id.
    pub id: WorkerId,
    /// What it calls itself.
    pub name: String,
    /// Its rendering threads.
    pub threads: u32,
    /// Leases it holds now.
    pub leases: usize,
    /// Tiles it returned that were accepted.
    pub tiles_done: u64,
}

/// A joined worker.
#[derive(Debug)]
pub struct WorkerEntry {
    /// What the worker calls itself, for logs.
    pub name: String,
    /// Its rendering threads, for logs and for `farm jobs`.
    pub threads: u32,
    /// Its event stream: revocations and work notices go here.
    pub events: EventSender,
    /// When it was last heard from, for the log line when it goes silent.
    pub last_seen: Instant,
    /// Tiles it returned that were accepted, for `farm jobs` and the tests.
    pub tiles_done: u64,
    /// Leases it gave back unrendered while stopping, for the line logged when it leaves: the worker logs the
    /// same count as it stops, so the two logs agree.
    pub released: u64,
    /// Whether its last request for leases got fewer than it wanted: such a worker is told when work arrives,
    /// the others are busy anyway and need no message.
    pub starved: bool,
}

/// Every joined worker.
#[derive(Debug, Default)]
pub struct WorkerRegistry {
    /// By id.
    workers: HashMap<WorkerId, WorkerEntry>,
    /// The next id to give; ids are never reused, so a late call from a departed worker cannot be taken for
    /// a new one's.
    next_id: WorkerId,
}

impl WorkerRegistry {
    /// Registers a worker and returns its id.
    pub fn add(&mut self, name: String, threads: u32, events: EventSender) -> WorkerId {
        self.next_id += 1;
        let id = self.next_id;
        self.workers.insert(
            id,
            WorkerEntry { name, threads, events, last_seen: Instant::now(), tiles_done: 0, released: 0, starved: true },
        );
        id
    }

    /// Forgets a worker.
    pub fn remove(&mut self, id: WorkerId) -> Option<WorkerEntry> {
        self.workers.remove(&id)
    }

    /// The worker, if joined.
    pub fn get_mut(&mut self, id: WorkerId) -> Option<&mut WorkerEntry> {
        self.workers.get_mut(&id)
    }

    /// The worker's name for a log line.
    pub fn name(&self, id: WorkerId) -> String {
        self.workers.get(&id).map_or_else(|| format!("#{id} (gone)"), |worker| format!("#{id} ({})", worker.name))
    }

    /// Every worker, by id.
    pub fn iter(&self) -> impl Iterator<Item = (WorkerId, &WorkerEntry)> {
        self.workers.iter().map(|(id, worker)| (*id, worker))
    }

    /// How many workers are joined.
    pub fn len(&self) -> usize {
        self.workers.len()
    }

    /// Tells every starved worker that tiles are waiting. A worker whose stream is full is busy reading
    /// events already; the notice is dropped for it.
    pub fn announce_work(&mut self) {
        for worker in self.workers.values_mut().filter(|worker| worker.starved) {
            if worker.events.try_send(Notice::WorkAvailable).is_ok() {
                worker.starved = false;
            }
        }
    }

    /// Tells every worker to drop the tiles of `job`.
    pub fn revoke(&self, job: JobId) {
        for worker in self.workers.values() {
            // A full stream means a worker far behind; its heartbeat will report the leases lost anyway.
            let _ = worker.events.try_send(Notice::Revoked(job));
        }
    }

    /// Tells every worker that the coordinator is stopping: each reconnects, to the restarted coordinator.
    pub fn tell_stopping(&self) {
        for worker in self.workers.values() {
            let _ = worker.events.try_send(Notice::Stopping);
        }
    }
}
