//! [`WorkerConfig`]: what `farm-worker`'s flags set.

/// How a worker connects and works.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerConfig {
    /// The coordinator's URL, e.g. `http://10.0.0.1:50051`.
    pub coordinator: String,
    /// Rendering threads.
    pub threads: usize,
    /// Leased tiles kept waiting beyond one per thread, so a thread that finishes a tile starts the next at
    /// once instead of waiting for a round trip; small, since a worker that dies holds them until they are
    /// taken back.
    pub prefetch: usize,
    /// Prepared scenes kept in memory after their jobs, so a later job on the same scene downloads nothing.
    pub scene_cache: usize,
    /// How the coordinator's logs name this worker.
    pub name: String,
}

impl WorkerConfig {
    /// The default prefetch.
    pub const DEFAULT_PREFETCH: usize = 2;
    /// The default scene cache size.
    pub const DEFAULT_SCENE_CACHE: usize = 4;

    /// The leases the worker tries to hold at once.
    pub fn target_leases(&self) -> usize {
        self.threads.max(1) + self.prefetch
    }
}
