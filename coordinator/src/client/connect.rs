//! Dialling the coordinator, and gRPC failures as one line a user can act on.

use anyhow::Context;
use farm_proto::pb::farm_client::FarmClient;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Status};

/// Where `farm submit` and friends look for the coordinator unless told otherwise (`--coordinator` or the
/// `FARM_COORDINATOR` environment variable).
pub const DEFAULT_COORDINATOR: &str = "http://127.0.0.1:50051";

/// A client of the coordinator at `url`, connected (so an unreachable coordinator is the first error).
pub async fn connect(url: &str) -> anyhow::Result<FarmClient<Channel>> {
    let endpoint = Endpoint::from_shared(url.to_owned())
        .with_context(|| format!("{url:?} is not a coordinator URL (like {DEFAULT_COORDINATOR})"))?;
    let channel = endpoint.connect().await.with_context(|| format!("cannot reach the coordinator at {url}"))?;
    Ok(FarmClient::new(channel))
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
