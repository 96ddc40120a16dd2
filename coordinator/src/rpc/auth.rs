//! [`Authenticator`]: the check of the shared token on every call of the `Farm` and `Worker` services (the
//! health service and reflection stay open, for container health checks and for listing the services).
//!
//! The token is kept only as its BLAKE3 digest, and a presented token is compared by digest: `blake3::Hash`'s
//! equality takes the same time whatever bytes differ, and comparing digests of fixed length does not reveal
//! the token's length either. A refused call is logged with the peer's address and why (no token, or a wrong
//! one), never with what was presented.

use std::sync::Arc;

use farm_proto::dial::Token;
use tonic::service::Interceptor;
use tonic::{Request, Status};

use crate::farm::Farm;
use crate::stats::FarmCounters;

/// The token check of one service.
#[derive(Debug, Clone)]
pub struct Authenticator {
    /// The token's digest; `None` when the coordinator runs without a token (loopback, or `--insecure`).
    expected: Option<blake3::Hash>,
    /// The service's name, for the log line.
    service: &'static str,
    /// Where refused calls are counted.
    farm: Arc<Farm>,
}

impl Authenticator {
    /// The check of `service`'s calls against `token`.
    pub fn new(token: Option<&Token>, service: &'static str, farm: Arc<Farm>) -> Authenticator {
        Authenticator { expected: token.map(|token| blake3::hash(token.secret().as_bytes())), service, farm }
    }
}

impl Interceptor for Authenticator {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let Some(expected) = &self.expected else { return Ok(request) };
        let presented = request.metadata().get("authorization").map(|value| value.as_bytes());
        let bearer = presented.and_then(|value| {
            let scheme = value.get(..7)?;
            scheme.eq_ignore_ascii_case(b"bearer ").then(|| &value[7..])
        });
        let (reason, message) = match bearer {
            Some(token) if blake3::hash(token) == *expected => return Ok(request),
            Some(_) => ("wrong token", "the coordinator refused the token: it is not this farm's token"),
            None if presented.is_some() => ("not a bearer token", "the authorization header must be `Bearer <token>`"),
            None => {
                ("no token", "this coordinator requires the farm's token: pass --token, --token-file or set FARM_TOKEN")
            }
        };
        FarmCounters::bump(&self.farm.counters.calls_unauthenticated);
        let peer = request.remote_addr().map_or_else(|| "unknown".to_owned(), |address| address.to_string());
        tracing::warn!(service = self.service, %peer, reason, "call refused: unauthenticated");
        Err(Status::unauthenticated(message))
    }
}
