//! [`WorkerError`]: why a worker stopped or reconnects.

/// What went wrong with the coordinator.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The coordinator refused this worker (another renderer version): retrying cannot help.
    #[error("the coordinator refused this worker: {0}")]
    Refused(String),
    /// The coordinator URL is malformed: retrying cannot help either.
    #[error("{url:?} is not a coordinator URL: {reason}")]
    BadUrl {
        /// The URL given.
        url: String,
        /// Why it is not one.
        reason: String,
    },
    /// The connection could not be made or broke.
    #[error("cannot reach the coordinator at {url}: {reason}")]
    Unreachable {
        /// The coordinator's URL.
        url: String,
        /// The transport's reason.
        reason: String,
    },
    /// A call failed.
    #[error("{call}: {} ({:?})", status.message(), status.code())]
    Call {
        /// Which call.
        call: &'static str,
        /// The coordinator's answer.
        status: tonic::Status,
    },
    /// The coordinator broke the protocol (no welcome, a download out of order).
    #[error("the coordinator broke the protocol: {0}")]
    Protocol(String),
}

impl WorkerError {
    /// Whether reconnecting may help.
    pub fn is_permanent(&self) -> bool {
        matches!(self, WorkerError::Refused(_) | WorkerError::BadUrl { .. })
    }

    /// A failed call's error.
    pub fn call(call: &'static str) -> impl FnOnce(tonic::Status) -> WorkerError {
        move |status| WorkerError::Call { call, status }
    }
}
