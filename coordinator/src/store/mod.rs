//! [`JobStore`]: where the coordinator keeps what must survive it: jobs with their settings and state, the scene
//! bundles they were submitted with, every finished tile's samples, and finished jobs' image files.
//!
//! The coordinator writes through [`Committer`], which groups the changes of concurrent calls into one
//! transaction, and answers a call only once its changes are committed: a tile acknowledged to a worker is on
//! disk. On start the farm reads everything back ([`JobStore::jobs`]) and resumes the unfinished jobs
//! ([`farm::resume`](crate::farm::resume), which starts over the jobs another renderer version began).
//!
//! - [`sqlite`]: [`SqliteStore`], an embedded SQLite database (WAL mode) in `--data-dir`.
//! - [`NullStore`]: keeps nothing, for a coordinator without `--data-dir`.
//! - [`committer`]: the writer thread and its group commits.
//! - [`outage`]: whether the store can be written (a full disk, a read-only file system), and what the farm
//!   holds back while it cannot.
//!
//! The trait is small on purpose: a server database (several coordinators sharing one store) implements the
//! same seven methods.

pub mod committer;
pub mod outage;
pub mod sqlite;

use std::fmt::Debug;
use std::sync::Arc;

use bytes::Bytes;
use farm_core::render::ImageFormat;
use farm_core::scene::SceneBundle;

use crate::cost::Reported;
use crate::ids::{BundleHash, InstanceId, JobId, JobState};

pub use committer::Committer;
pub use outage::Unwritable;
pub use sqlite::SqliteStore;

/// Why the store failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database could not be opened or created.
    #[error("opening the job store{}", open_failure(path, reason))]
    Open {
        /// The database file.
        path: String,
        /// SQLite's reason. Not a `source`: its text is the whole reason (and SQLite's own cause repeats it).
        reason: rusqlite::Error,
    },
    /// A read or write failed.
    #[error("the job store: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// The database holds something this coordinator cannot use.
    #[error("the job store holds {0}")]
    Corrupt(String),
    /// The data directory cannot take a write now (its disk is full, its file system read-only or failing):
    /// the farm holds new work back until a retry commits (see [`outage`]).
    #[error("{0}")]
    Unwritable(#[from] Unwritable),
    /// A group commit failed; every call in the group gets its message (which names the store already).
    #[error("{0}")]
    Commit(String),
    /// The writer thread has stopped (the coordinator is shutting down).
    #[error("the job store is closed")]
    Closed,
}

/// Why the store at `path` did not open, naming the path once (SQLite's reason may name it already).
fn open_failure(path: &str, reason: &rusqlite::Error) -> String {
    let reason = reason.to_string();
    if reason.contains(path) {
        format!(": {reason}")
    } else {
        format!(" {path}: {reason}")
    }
}

/// What a job is, as stored: enough to lay its tiles out again and render the same image.
#[derive(Debug, Clone)]
pub struct JobRecord {
    /// Its id, kept across restarts so clients keep watching the same job.
    pub id: JobId,
    /// How `farm jobs` names it.
    pub label: String,
    /// Higher runs first.
    pub priority: i32,
    /// The render settings as the bytes a lease carries (`farm_proto::settings`).
    pub settings: Bytes,
    /// The tile side.
    pub tile_size: u32,
    /// The image file's format, whose samples the tiles come back as.
    pub format: ImageFormat,
    /// The bundle the scene is prepared from again after a restart.
    pub bundle: BundleHash,
    /// The renderer version that started it (empty for a job stored before versions were recorded): tiles of
    /// another renderer need not be the same bytes, so a job resumed by another renderer starts over.
    pub renderer: String,
    /// Where it is.
    pub state: JobState,
    /// Why it failed.
    pub error: Option<String>,
    /// Who submitted it, as the client declared it (empty: unknown, a job stored before this was recorded).
    pub submitter: String,
    /// Whether it is paused (`farm pause`): kept, so a restart does not set a job going that someone held back.
    pub paused: bool,
}

/// One finished tile, as stored.
#[derive(Debug, Clone)]
pub struct TileRecord {
    /// The tile's index in the job's grid.
    pub tile: u32,
    /// Its rays, primary rays and levels, as the worker reported them: a resumed job's statistics and time left
    /// count them as a job that never stopped would.
    pub cost: Reported,
    /// Its samples, exactly as the worker sent them.
    pub samples: Bytes,
}

/// A stored job and, while it is unfinished, its finished tiles.
#[derive(Debug)]
pub struct StoredJob {
    /// The job.
    pub record: JobRecord,
    /// Its finished tiles (empty for a finished job: its image file replaced them).
    pub tiles: Vec<TileRecord>,
    /// A done job's rays, primary rays and levels, kept with its image file when its tiles go (zero for other
    /// jobs, and for a job done before the store kept them).
    pub totals: Reported,
}

/// One change to the store; a commit applies a group of them in one transaction, in order.
#[derive(Debug, Clone)]
pub enum Change {
    /// A scene bundle, stored once per hash.
    Bundle {
        /// Its hash (the scene cache's key).
        hash: BundleHash,
        /// Its files.
        bundle: Arc<SceneBundle>,
    },
    /// A new job.
    Job(JobRecord),
    /// A job started over (by another renderer than the one that began it): its record replaced, its finished
    /// tiles deleted.
    Restart(JobRecord),
    /// A finished tile (a second copy of the same tile is ignored).
    Tile {
        /// Its job.
        job: JobId,
        /// The tile.
        tile: TileRecord,
    },
    /// A job's new state (cancelled, failed).
    State {
        /// The job.
        job: JobId,
        /// Its state now.
        state: JobState,
        /// Why it failed.
        error: Option<String>,
    },
    /// A job's image file: the job is done, and its tiles are no longer needed.
    Result {
        /// The job.
        job: JobId,
        /// The encoded file.
        file: Bytes,
        /// What its tiles cost together, which the job reports after a restart once its tiles are gone.
        totals: Reported,
    },
    /// An unfinished job's priority or pause changed (`farm priority`, `farm pause`, `farm resume`).
    Control {
        /// The job.
        job: JobId,
        /// Its priority now.
        priority: i32,
        /// Whether it is paused now.
        paused: bool,
    },
    /// A finished job forgotten (`farm delete`, `--keep-jobs`): its row, tiles and image file, and its bundle
    /// once no other job was submitted with it.
    Delete {
        /// The job.
        job: JobId,
    },
}

/// Where the coordinator's state survives it.
pub trait JobStore: Send + Sync + Debug {
    /// Whether anything is kept: false for [`NullStore`], so callers can skip building changes.
    fn durable(&self) -> bool;
    /// The coordinator instance whose job ids this store holds: job ids are unique only within an instance, and
    /// clients name the instance with every call about a job (proto/farm.proto, `coordinator_instance`). A
    /// durable store keeps it, so the ids it holds stay valid across restarts; [`NullStore`] draws a new one.
    fn instance(&self) -> InstanceId;
    /// Applies `changes` in one transaction: all of them or none.
    fn apply(&self, changes: &[&Change]) -> Result<(), StoreError>;
    /// Every job, by id, with the finished tiles of the unfinished ones.
    fn jobs(&self) -> Result<Vec<StoredJob>, StoreError>;
    /// The bundle with this hash.
    fn bundle(&self, hash: &BundleHash) -> Result<Option<SceneBundle>, StoreError>;
    /// A done job's image file.
    fn result(&self, job: JobId) -> Result<Option<Vec<u8>>, StoreError>;
    /// A finished tile's samples, while its job has no image file yet.
    fn tile(&self, job: JobId, tile: u32) -> Result<Option<Vec<u8>>, StoreError>;
    /// The bytes the store's data takes on disk, against `--max-data-bytes`.
    fn data_bytes(&self) -> Result<u64, StoreError>;
}

/// A new instance id, from the standard library's per-process random hash keys (seeded by the operating system)
/// mixed with the time: unique across restarts and machines for all practical purposes.
pub fn new_instance_id() -> InstanceId {
    use std::hash::{BuildHasher, Hasher};
    let mut hasher = std::collections::hash_map::RandomState::new().build_hasher();
    let since_epoch = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    hasher.write_u128(since_epoch.as_nanos());
    hasher.write_u32(std::process::id());
    hasher.finish().max(1)
}

/// The store of a coordinator without `--data-dir`: nothing is kept, nothing is found.
#[derive(Debug)]
pub struct NullStore {
    /// This process's instance id: jobs die with the process, so their ids must not be taken for the next one's.
    instance: InstanceId,
}

impl NullStore {
    /// A store for one run of the coordinator, with a new instance id.
    pub fn new() -> NullStore {
        NullStore { instance: new_instance_id() }
    }
}

impl Default for NullStore {
    fn default() -> NullStore {
        NullStore::new()
    }
}

impl JobStore for NullStore {
    fn durable(&self) -> bool {
        false
    }

    fn instance(&self) -> InstanceId {
        self.instance
    }

    fn apply(&self, _changes: &[&Change]) -> Result<(), StoreError> {
        Ok(())
    }

    fn jobs(&self) -> Result<Vec<StoredJob>, StoreError> {
        Ok(Vec::new())
    }

    fn bundle(&self, _hash: &BundleHash) -> Result<Option<SceneBundle>, StoreError> {
        Ok(None)
    }

    fn result(&self, _job: JobId) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(None)
    }

    fn tile(&self, _job: JobId, _tile: u32) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(None)
    }

    fn data_bytes(&self) -> Result<u64, StoreError> {
        Ok(0)
    }
}
