//! [`WorkerRegistry`]: the workers joined now, and the event stream to each.

use std::collections::HashMap;
use std::time::Instant;

use farm_proto::pb::{worker_event, JobRevoked, WorkAvailable, WorkerEvent};
use tokio::sync::mpsc;
use tonic::Status;

/// A worker's id, given at join and sent with every later call.
pub type WorkerId = u64;

/// The sending end of a worker's event stream.
pub type EventSender = mpsc::Sender<Result<WorkerEvent, Status>>;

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
        self.workers
            .insert(id, WorkerEntry { name, threads, events, last_seen: Instant::now(), tiles_done: 0, starved: true });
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

    /// Whether no worker is joined.
    pub fn is_empty(&self) -> bool {
        self.workers.is_empty()
    }

    /// Tells every starved worker that tiles are waiting. A worker whose stream is full is busy reading
    /// events already; the notice is dropped for it.
    pub fn announce_work(&mut self) {
        for worker in self.workers.values_mut().filter(|worker| worker.starved) {
            let event = WorkerEvent { event: Some(worker_event::Event::WorkAvailable(WorkAvailable {})) };
            if worker.events.try_send(Ok(event)).is_ok() {
                worker.starved = false;
            }
        }
    }

    /// Tells every worker to drop the tiles of `job`.
    pub fn revoke(&self, job: u64) {
        for worker in self.workers.values() {
            let event = WorkerEvent { event: Some(worker_event::Event::Revoked(JobRevoked { job_id: job })) };
            // A full stream means a worker far behind; its heartbeat will report the leases lost anyway.
            let _ = worker.events.try_send(Ok(event));
        }
    }
}
