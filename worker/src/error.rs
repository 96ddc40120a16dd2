//! [`WorkerError`]: why a worker stopped or reconnects.

use farm_proto::dial::DialError;
use tonic::Code;

/// What went wrong with the coordinator.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The coordinator refused this worker (another renderer version): retrying cannot help.
    #[error("the coordinator refused this worker: {0}")]
    Refused(String),
    /// The coordinator could not be dialled: a malformed URL or TLS settings (permanent), or no answer.
    #[error("{0}")]
    Dial(#[from] DialError),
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
    /// Whether reconnecting cannot help: a refusal, a malformed URL or TLS setting, and the answers that say
    /// the worker itself is wrong (a refused token, a bad request, an exceeded limit). Those are reported at
    /// once, and the worker exits non-zero, instead of retrying for ever.
    pub fn is_permanent(&self) -> bool {
        match self {
            WorkerError::Refused(_) => true,
            WorkerError::Dial(error) => !matches!(error, DialError::Unreachable { .. }),
            WorkerError::Call { status, .. } => {
                matches!(status.code(), Code::Unauthenticated | Code::InvalidArgument | Code::ResourceExhausted)
            }
            WorkerError::Protocol(_) => false,
        }
    }

    /// A failed call's error.
    pub fn call(call: &'static str) -> impl FnOnce(tonic::Status) -> WorkerError {
        move |status| WorkerError::Call { call, status }
    }
}
