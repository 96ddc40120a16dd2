//! [`CoordinatorConfig`]: the coordinator's tunables, from `farm-coordinator`'s flags.

use std::path::PathBuf;
use std::time::Duration;

use crate::limits::Limits;

/// How the coordinator hands out work and keeps scenes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoordinatorConfig {
    /// How long a lease lives without a heartbeat before its tile goes to another worker: long enough that a
    /// busy worker on a slow network is not robbed, short enough that a frozen one does not hold up a job.
    pub lease_timeout: Duration,
    /// How often workers are asked to send a heartbeat; a quarter of the lease timeout, so three heartbeats
    /// can be lost before a lease expires.
    pub heartbeat_interval: Duration,
    /// The longest a lease lives however often its worker heartbeats: heartbeats say the worker is alive, not
    /// that it makes progress, so a worker whose render thread hangs would otherwise hold its tiles for ever.
    pub max_lease_age: Duration,
    /// The tile side a job gets when it does not name one (BENCHMARKS.md, the farm section, has the measurement).
    pub default_tile_size: u32,
    /// How many prepared scenes are kept for later jobs once no job uses them.
    pub scene_cache_entries: usize,
    /// Where the job store keeps jobs, scenes, tiles and results across restarts (`--data-dir`); `None` keeps
    /// nothing.
    pub data_dir: Option<PathBuf>,
    /// How many finished jobs' image files stay in memory; older ones are read from the store, or are gone
    /// without one.
    pub keep_results: usize,
    /// How many finished jobs are kept (in memory, and in the store with their image files); older ones are
    /// forgotten as new jobs come in (`farm/delete.rs` says why forgetting, not refusing).
    pub keep_jobs: usize,
    /// The most bytes the store's data may take before new submissions are refused (`--max-data-bytes`); the
    /// jobs already queued still finish, so it is a budget with headroom, not a hard cap.
    pub max_data_bytes: u64,
    /// The most bytes of image buffers all jobs together hold in memory (`--max-film-bytes`): a job whose film
    /// does not fit in what is left keeps its finished tiles on disk, and encodes wait for room
    /// ([`crate::film_budget`]).
    pub max_film_bytes: u64,
    /// Where films beyond `max_film_bytes` spill (`--film-spill-dir`); `None`: `films/` in the data directory,
    /// or the system's temporary directory without one.
    pub film_spill_dir: Option<PathBuf>,
    /// How much one request may make the coordinator hold or do.
    pub limits: Limits,
}

impl CoordinatorConfig {
    /// The default lease timeout.
    pub const DEFAULT_LEASE_TIMEOUT: Duration = Duration::from_secs(10);
    /// The default maximum lease age, 6 hours: above the longest a legitimate tile was measured to take, the
    /// largest tile (512 x 512) at the largest `--max-spp` (1024) of a glass scene with caustics on one thread,
    /// 18 CPU-minutes, even on a worker as overloaded as the one it was measured on (13 times slower, 3.9 h;
    /// README, "Limits and bad input"). A lease this old is a hung worker, whose tile another worker renders.
    pub const DEFAULT_MAX_LEASE_AGE: Duration = Duration::from_secs(6 * 3600);
    /// The default tile side: per-tile overhead is below 1% from 32 up, and smaller tiles balance the end of a
    /// job better (BENCHMARKS.md, the farm section).
    pub const DEFAULT_TILE_SIZE: u32 = 32;

    /// The default `--keep-jobs`: a week of a busy studio's jobs, at a few hundred bytes of memory each (its
    /// settings and label); what the store keeps of them is bounded by `--max-data-bytes`.
    pub const DEFAULT_KEEP_JOBS: usize = 1000;

    /// The default `--max-data-bytes`, 64 GiB: `--keep-jobs` image files of 64 MiB each on average; an operator
    /// sets it to what the data directory's disk can spare.
    pub const DEFAULT_MAX_DATA_BYTES: u64 = 64 << 30;

    /// The default `--max-film-bytes`, 4 GiB: the largest film `--max-pixels` allows (16384 x 16384 as EXR
    /// floats, 3 GiB) stays in memory, so a lone job never touches the disk, with room for smaller jobs beside
    /// it; a coordinator with less memory to spare sets it lower.
    pub const DEFAULT_MAX_FILM_BYTES: u64 = 4 << 30;

    /// Where films beyond the budget spill: `--film-spill-dir`, else `films/` in the data directory, else the
    /// system's temporary directory.
    pub fn spill_dir(&self) -> PathBuf {
        match (&self.film_spill_dir, &self.data_dir) {
            (Some(dir), _) => dir.clone(),
            (None, Some(data)) => data.join("films"),
            (None, None) => std::env::temp_dir(),
        }
    }

    /// The configuration for a lease timeout, everything else default.
    pub fn with_lease_timeout(lease_timeout: Duration) -> CoordinatorConfig {
        CoordinatorConfig {
            lease_timeout,
            heartbeat_interval: (lease_timeout / 4).max(Duration::from_millis(10)),
            ..CoordinatorConfig::default()
        }
    }
}

impl Default for CoordinatorConfig {
    fn default() -> CoordinatorConfig {
        CoordinatorConfig {
            lease_timeout: Self::DEFAULT_LEASE_TIMEOUT,
            heartbeat_interval: Self::DEFAULT_LEASE_TIMEOUT / 4,
            max_lease_age: Self::DEFAULT_MAX_LEASE_AGE,
            default_tile_size: Self::DEFAULT_TILE_SIZE,
            scene_cache_entries: 8,
            data_dir: None,
            keep_results: 16,
            keep_jobs: Self::DEFAULT_KEEP_JOBS,
            max_data_bytes: Self::DEFAULT_MAX_DATA_BYTES,
            max_film_bytes: Self::DEFAULT_MAX_FILM_BYTES,
            film_spill_dir: None,
            limits: Limits::default(),
        }
    }
}
