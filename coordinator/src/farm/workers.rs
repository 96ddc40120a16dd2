//! [`WorkerRegistry`]: the workers joined now, the stream of [`Notice`]s to each, and their sessions.
//!
//! A worker id is a small number anyone could guess, so each comes with a session: a secret the coordinator
//! gives the worker at Welcome and that every later call must carry. The secret of id `n` is a keyed BLAKE3
//! hash of `n` under a key this process drew at start, so nothing per session is stored and a session survives
//! its connection: a worker that reconnects after a network cut presents it and keeps its id (and with it the
//! results of the leases it was given), while a restarted coordinator, with another key, issues new ones.

use std::collections::{HashMap, VecDeque};
use std::time::Instant;

use farm_proto::blob::SceneHash;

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

/// The most scenes the monitor lists per worker: the latest it was given tiles of.
pub const MAX_SCENES_PER_WORKER: usize = 8;
/// The most workers that left (or were lost) the monitor remembers, the latest.
pub const MAX_DEPARTED: usize = 32;

/// A worker that is no longer joined, as the monitor shows it.
#[derive(Debug, Clone)]
pub struct Departed {
    /// Its id.
    pub id: WorkerId,
    /// What it called itself.
    pub name: String,
    /// Where it connected from.
    pub address: String,
    /// Its rendering threads.
    pub threads: u32,
    /// Tiles it returned that were accepted.
    pub tiles_done: u64,
    /// When it left.
    pub left: Instant,
    /// Whether it was lost: its connection ended while it held leases (killed, crashed, cut off), rather than
    /// it leaving with nothing in hand.
    pub lost: bool,
}

/// A joined worker.
#[derive(Debug)]
pub struct WorkerEntry {
    /// What the worker calls itself, for logs.
    pub name: String,
    /// The address its connection came from, for the monitor.
    pub address: String,
    /// Rays it traced for the tiles it returned that were accepted, for the monitor's rate.
    pub rays: u64,
    /// The scenes (hash, the scene's name) of the latest jobs it was given tiles of, at most
    /// [`MAX_SCENES_PER_WORKER`]: what it holds in its cache, as far as the coordinator can tell.
    pub scenes: VecDeque<(SceneHash, String)>,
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
#[derive(Debug)]
pub struct WorkerRegistry {
    /// By id.
    workers: HashMap<WorkerId, WorkerEntry>,
    /// The next id to give; ids are never reused, so a late call from a departed worker cannot be taken for
    /// a new one's.
    next_id: WorkerId,
    /// The key sessions are derived from: random, this process's alone.
    session_key: [u8; 32],
    /// The latest workers that left, at most [`MAX_DEPARTED`], oldest first: the monitor shows them lost or gone.
    departed: VecDeque<Departed>,
}

impl Default for WorkerRegistry {
    fn default() -> WorkerRegistry {
        WorkerRegistry { workers: HashMap::new(), next_id: 0, session_key: session_key(), departed: VecDeque::new() }
    }
}

impl WorkerEntry {
    /// A new connection's entry.
    fn new(name: String, address: String, threads: u32, events: EventSender) -> WorkerEntry {
        WorkerEntry {
            name,
            address,
            rays: 0,
            scenes: VecDeque::new(),
            threads,
            events,
            last_seen: Instant::now(),
            tiles_done: 0,
            released: 0,
            starved: true,
        }
    }

    /// Notes that it was given tiles of a scene, keeping the latest [`MAX_SCENES_PER_WORKER`].
    pub fn note_scene(&mut self, hash: &SceneHash, name: &str) {
        if let Some(position) = self.scenes.iter().position(|(held, _)| held == hash) {
            // Already listed: moved to the end, as the latest.
            if let Some(entry) = self.scenes.remove(position) {
                self.scenes.push_back(entry);
            }
            return;
        }
        if self.scenes.len() == MAX_SCENES_PER_WORKER {
            self.scenes.pop_front();
        }
        self.scenes.push_back((*hash, name.to_owned()));
    }
}

/// A new random key: 32 bytes of the operating system's randomness, hashed with the time and process id so a
/// system without `/dev/urandom` still gets a key nobody else can predict from outside.
fn session_key() -> [u8; 32] {
    use std::hash::{BuildHasher, Hasher};
    use std::io::Read;
    let mut hasher = blake3::Hasher::new();
    let mut random = [0_u8; 32];
    if let Err(error) = std::fs::File::open("/dev/urandom").and_then(|mut file| file.read_exact(&mut random)) {
        tracing::warn!(%error, "cannot read /dev/urandom; worker sessions are keyed from the hasher's seed");
    }
    hasher.update(&random);
    for _ in 0..4 {
        let mut seeded = std::collections::hash_map::RandomState::new().build_hasher();
        seeded.write_u32(std::process::id());
        hasher.update(&seeded.finish().to_le_bytes());
    }
    let since_epoch = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    hasher.update(&since_epoch.as_nanos().to_le_bytes());
    *hasher.finalize().as_bytes()
}

impl WorkerRegistry {
    /// Registers a worker and returns its id.
    pub fn add(&mut self, name: String, address: String, threads: u32, events: EventSender) -> WorkerId {
        self.next_id += 1;
        let id = self.next_id;
        self.workers.insert(id, WorkerEntry::new(name, address, threads, events));
        id
    }

    /// The session of worker `id`: what its calls must carry.
    pub fn session(&self, id: WorkerId) -> blake3::Hash {
        blake3::keyed_hash(&self.session_key, &id.to_le_bytes())
    }

    /// Whether `presented` is the session of worker `id` (compared in constant time).
    pub fn is_session(&self, id: WorkerId, presented: &[u8]) -> bool {
        let Ok(bytes) = <[u8; 32]>::try_from(presented) else { return false };
        id != 0 && id <= self.next_id && blake3::Hash::from_bytes(bytes) == self.session(id)
    }

    /// Registers a worker under the id of a session it presented (already checked), replacing the entry of its
    /// previous connection if the coordinator has not noticed that one break yet; returns that entry.
    pub fn rejoin(
        &mut self,
        id: WorkerId,
        name: String,
        address: String,
        threads: u32,
        events: EventSender,
    ) -> Option<WorkerEntry> {
        let mut entry = WorkerEntry::new(name, address, threads, events);
        if let Some(previous) = self.workers.get(&id) {
            (entry.tiles_done, entry.released, entry.rays) = (previous.tiles_done, previous.released, previous.rays);
            entry.scenes = previous.scenes.clone();
        }
        self.workers.insert(id, entry)
    }

    /// Remembers a worker that left (`lost`: with leases in hand), for the monitor; the oldest beyond
    /// [`MAX_DEPARTED`] is forgotten.
    pub fn depart(&mut self, id: WorkerId, entry: &WorkerEntry, lost: bool) {
        if self.departed.len() == MAX_DEPARTED {
            self.departed.pop_front();
        }
        self.departed.push_back(Departed {
            id,
            name: entry.name.clone(),
            address: entry.address.clone(),
            threads: entry.threads,
            tiles_done: entry.tiles_done,
            left: Instant::now(),
            lost,
        });
    }

    /// The latest workers that left, oldest first (one that rejoined since is not among them).
    pub fn departed(&self) -> impl Iterator<Item = &Departed> {
        self.departed.iter().filter(|departed| !self.workers.contains_key(&departed.id))
    }

    /// Whether the worker's current connection is the one whose events go to `events`.
    pub fn is_connection(&self, id: WorkerId, events: &EventSender) -> bool {
        self.workers.get(&id).is_some_and(|worker| worker.events.same_channel(events))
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
