//! [`FarmError`]: why a request to the coordinator failed, and the gRPC status each reason travels as.
//!
//! Every message is one line a user can act on; the client prints it after `farm: `. The status code tells
//! programs what kind of failure it is: the user's input (INVALID_ARGUMENT), a limit (RESOURCE_EXHAUSTED), an
//! unknown id (NOT_FOUND), the wrong moment (FAILED_PRECONDITION), or the coordinator's own fault (INTERNAL).
//! A job store that cannot be written (its disk full) is a limit too (RESOURCE_EXHAUSTED).

use std::sync::Arc;

use farm_core::render::RenderError;
use farm_core::scene::SceneError;
use farm_proto::blob::BlobError;
use tonic::{Code, Status};

use crate::ids::{JobId, WorkerId};
use crate::store::StoreError;

/// Why the coordinator refused or failed a request.
#[derive(Debug, thiserror::Error)]
pub enum FarmError {
    /// The uploaded scene does not load: the core's message names the file and line.
    #[error("{0}")]
    Scene(#[from] SceneError),
    /// A render setting (size, samples, depth, tile) is out of range.
    #[error("{0}")]
    Settings(#[from] RenderError),
    /// The upload stream is malformed: no job spec first, a chunk for a file not declared, a short file.
    #[error("scene upload: {0}")]
    Upload(String),
    /// The upload exceeds a limit, which the message names.
    #[error("scene upload: {0}")]
    TooLarge(String),
    /// A limit of the coordinator's (`--max-...`) is crossed; the message names the flag and its value.
    #[error("{0}")]
    Limit(String),
    /// A peer went silent for longer than the limit the message names.
    #[error("{0}")]
    Idle(String),
    /// A worker call named a worker id without that worker's session: another connection speaking in its name.
    #[error(
        "this call names worker {0} but does not carry worker {0}'s session (Welcome.session): only the \
         connection that joined as worker {0} may take its leases and return its results"
    )]
    WrongSession(WorkerId),
    /// No job has this id.
    #[error("no job {0}")]
    NoJob(JobId),
    /// The request names a job of another coordinator instance: this coordinator restarted without a job store
    /// since the job was submitted, so the job is gone and its id may now name someone else's job.
    #[error(
        "job {job} is gone: it was submitted to coordinator instance {asked:016x}, which has since restarted \
         as instance {ours:016x} without --data-dir and lost its jobs (a job {job} here now is another one); \
         submit the scene again"
    )]
    OtherInstance {
        /// The job id asked for.
        job: JobId,
        /// The instance the client's job reference names.
        asked: u64,
        /// This coordinator's instance.
        ours: u64,
    },
    /// A worker id the coordinator does not know (it restarted, or the worker was never joined).
    #[error("unknown worker {0}: join again")]
    NoWorker(WorkerId),
    /// The request does not fit the job's state, e.g. fetching a job that is still running.
    #[error("{0}")]
    WrongState(String),
    /// A worker that may not join (another renderer version).
    #[error("{0}")]
    Refused(String),
    /// The prepared scene could not be serialized: a bug, not the user's doing.
    #[error("preparing the scene: {0}")]
    Blob(#[from] BlobError),
    /// The job store (`--data-dir`) failed.
    #[error("{0}")]
    Store(#[from] StoreError),
    /// A finished job's image file is no longer kept; the message says why.
    #[error("{0}")]
    Expired(String),
    /// The coordinator is shutting down; once restarted it answers again.
    #[error("the coordinator is stopping; try again once it is back")]
    Stopping,
    /// Something the coordinator should not have let happen.
    #[error("internal error: {0}")]
    Internal(String),
    /// Why the preparation of a scene failed, shared by every submission that waited for that one preparation.
    #[error("{0}")]
    Prepared(Arc<FarmError>),
}

impl FarmError {
    /// The status code the error travels as.
    fn code(&self) -> Code {
        match self {
            FarmError::Scene(_) | FarmError::Settings(_) | FarmError::Upload(_) => Code::InvalidArgument,
            FarmError::TooLarge(_) | FarmError::Limit(_) | FarmError::Store(StoreError::Unwritable(_)) => {
                Code::ResourceExhausted
            }
            FarmError::NoJob(_) | FarmError::OtherInstance { .. } | FarmError::NoWorker(_) | FarmError::Expired(_) => {
                Code::NotFound
            }
            FarmError::Stopping => Code::Unavailable,
            FarmError::Idle(_) => Code::DeadlineExceeded,
            FarmError::WrongSession(_) => Code::PermissionDenied,
            FarmError::WrongState(_) | FarmError::Refused(_) => Code::FailedPrecondition,
            FarmError::Blob(_) | FarmError::Store(_) | FarmError::Internal(_) => Code::Internal,
            FarmError::Prepared(error) => error.code(),
        }
    }
}

impl From<FarmError> for Status {
    fn from(error: FarmError) -> Status {
        Status::new(error.code(), error.to_string())
    }
}
