//! Dialling the coordinator (with the token and TLS of [`Dial`]), and gRPC failures as one line a user can
//! act on.

use farm_proto::dial::{AuthChannel, Dial};
use farm_proto::pb::farm_client::FarmClient;
use tonic::{Code, Status};

/// A client of the coordinator, as the farm commands hold it: every call carries the token.
pub type Client = FarmClient<AuthChannel>;

/// A client of the coordinator `dial` names, connected (so an unreachable coordinator is the first error).
pub async fn connect(dial: &Dial) -> anyhow::Result<Client> {
    Ok(FarmClient::new(dial.connect().await?))
}

/// A failed call as an error whose text is the coordinator's message and the status in words, e.g.
/// `no job 7 (not found)`.
pub fn status_error(status: Status) -> anyhow::Error {
    let message = status.message();
    let message = if message.is_empty() { "no message" } else { message };
    anyhow::anyhow!("{message} ({})", code_name(status.code()))
}

/// A status code as a user would say it.
fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "ok",
        Code::Cancelled => "cancelled",
        Code::Unknown => "unknown error",
        Code::InvalidArgument => "invalid argument",
        Code::DeadlineExceeded => "deadline exceeded",
        Code::NotFound => "not found",
        Code::AlreadyExists => "already exists",
        Code::PermissionDenied => "permission denied",
        Code::ResourceExhausted => "resource exhausted",
        Code::FailedPrecondition => "failed precondition",
        Code::Aborted => "aborted",
        Code::OutOfRange => "out of range",
        Code::Unimplemented => "unimplemented",
        Code::Internal => "internal error",
        Code::Unavailable => "coordinator unavailable",
        Code::DataLoss => "data loss",
        Code::Unauthenticated => "unauthenticated",
    }
}
