//! [`WorkerConfig`]: what `farm-worker`'s flags set.

use std::time::Duration;

use farm_proto::dial::Dial;

/// How a worker connects and works.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerConfig {
    /// The coordinator (e.g. `http://10.0.0.1:50051`), its token and CA.
    pub coordinator: Dial,
    /// Rendering threads.
    pub threads: usize,
    /// Leased tiles kept waiting beyond one per thread, so a thread that finishes a tile starts the next at
    /// once instead of waiting for a round trip, and results go back in batches of half this many; small,
    /// since they are the tiles a job's end waits on and a frozen worker holds until its leases expire.
    pub prefetch: usize,
    /// Prepared scenes kept in memory after their jobs, so a later job on the same scene downloads nothing.
    pub scene_cache: usize,
    /// How the coordinator's logs name this worker.
    pub name: String,
}

impl WorkerConfig {
    /// The default prefetch: finished tiles go back two at a time (half the prefetch), with two more queued
    /// to cover the round trip (BENCHMARKS.md measures 2, 4 and 8).
    pub const DEFAULT_PREFETCH: usize = 4;
    /// The largest `--prefetch`: 64 times the default, far past where BENCHMARKS.md measured any gain, and
    /// well within the coordinator's 1024 leases per worker. More would only hoard tiles that other workers
    /// could render, and that a frozen worker holds until its leases expire.
    pub const MAX_PREFETCH: usize = 256;
    /// The default scene cache size.
    pub const DEFAULT_SCENE_CACHE: usize = 4;
    /// How long a stopping worker (SIGTERM) waits for the tiles its threads are rendering: under the 10 s a
    /// container runtime gives before SIGKILL. Tiles still rendering then are left; closing the connection
    /// hands them to other workers at once.
    pub const STOP_GRACE: Duration = Duration::from_secs(8);

    /// The leases the worker tries to hold at once.
    pub fn target_leases(&self) -> usize {
        self.threads.max(1) + self.prefetch
    }
}
