//! The names everything else in the coordinator shares: [`JobId`], [`InstanceId`], [`WorkerId`], [`BundleHash`]
//! and [`JobState`]. They depend on nothing, so the job, its store and the farm can all use them without depending
//! on each other.

/// A job's id, given at submission, counting from 1; kept across restarts by the store.
pub type JobId = u64;

/// A coordinator instance's id: job ids are unique only within one instance (see
/// [`JobStore::instance`](crate::store::JobStore::instance)). Never 0, which on the wire names no instance.
pub type InstanceId = u64;

/// A worker's id, given at join and sent with every later call.
pub type WorkerId = u64;

/// A hash of a scene bundle's names and bytes: the key prepared scenes are cached and stored by.
pub type BundleHash = [u8; 32];

/// Where a job is in its life (drawn in [`jobs`](crate::jobs), which makes every change of it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobState {
    /// Submitted, no tile handed out yet.
    Queued,
    /// Tiles are being rendered.
    Running,
    /// Every tile is in; the image file is being encoded.
    Encoding,
    /// The image file is ready to fetch.
    Done,
    /// Stopped by an error, which the job keeps.
    Failed,
    /// Stopped by `farm cancel`.
    Cancelled,
}

impl JobState {
    /// Every state, in the order of a job's life.
    pub const ALL: [JobState; 6] = [
        JobState::Queued,
        JobState::Running,
        JobState::Encoding,
        JobState::Done,
        JobState::Failed,
        JobState::Cancelled,
    ];

    /// Whether the job still hands out tiles.
    pub fn is_active(self) -> bool {
        matches!(self, JobState::Queued | JobState::Running)
    }

    /// Whether the job will not change any more.
    pub fn is_finished(self) -> bool {
        matches!(self, JobState::Done | JobState::Failed | JobState::Cancelled)
    }

    /// The state in words, for messages, the metrics' labels and the store.
    pub fn name(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Encoding => "encoding",
            JobState::Done => "done",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// The state named by [`JobState::name`].
    pub fn from_name(name: &str) -> Option<JobState> {
        JobState::ALL.into_iter().find(|state| state.name() == name)
    }
}
