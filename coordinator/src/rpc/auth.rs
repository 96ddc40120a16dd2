//! [`Authenticator`]: the check of the shared token on every call of the `Farm` and `Worker` services (the
//! health service and reflection stay open, for container health checks and for listing the services).
//!
//! The token is kept only as its BLAKE3 digest, and a presented token is compared by digest: `blake3::Hash`'s
//! equality takes the same time whatever bytes differ, and comparing digests of fixed length does not reveal
//! the token's length either. A refused call is logged with the peer's address and why (no token, or a wrong
//! one), never with what was presented; at most one line per [`REFUSAL_LOG_INTERVAL`], which counts the
//! refusals it did not log, so a client hammering the port cannot flood the log. Every refusal is counted in the
//! metrics (`tilefarm_calls_unauthenticated_total`).

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use farm_proto::dial::Token;
use tonic::service::Interceptor;
use tonic::{Request, Status};

use crate::farm::Farm;
use crate::stats::FarmCounters;

/// The shortest time between two log lines about refused calls: a misconfigured worker shows in the log
/// within seconds, and 20,000 refused calls a second still make one line per 5 s.
pub const REFUSAL_LOG_INTERVAL: Duration = Duration::from_secs(5);

/// When the last refusal was logged, and how many were refused since without a line: shared by both services.
#[derive(Debug, Default)]
pub struct RefusalLog {
    /// The last line's time, and the refusals since.
    state: Mutex<(Option<Instant>, u64)>,
}

impl RefusalLog {
    /// Records one refusal at `now`; returns how many refusals went unlogged before it when it should be
    /// logged, `None` when it falls within [`REFUSAL_LOG_INTERVAL`] of the last line.
    fn admit(&self, now: Instant) -> Option<u64> {
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        let (last, suppressed) = &mut *state;
        if last.is_some_and(|last| now.saturating_duration_since(last) < REFUSAL_LOG_INTERVAL) {
            *suppressed += 1;
            return None;
        }
        *last = Some(now);
        Some(std::mem::take(suppressed))
    }
}

/// The token check of one service.
#[derive(Debug, Clone)]
pub struct Authenticator {
    /// The token's digest; `None` when the coordinator runs without a token (loopback, or `--insecure`).
    expected: Option<blake3::Hash>,
    /// The service's name, for the log line.
    service: &'static str,
    /// Where refused calls are counted.
    farm: Arc<Farm>,
    /// Which refusals are logged.
    log: Arc<RefusalLog>,
}

impl Authenticator {
    /// The check of `service`'s calls against `token`, logging refusals through `log`.
    pub fn new(token: Option<&Token>, service: &'static str, farm: Arc<Farm>, log: Arc<RefusalLog>) -> Authenticator {
        Authenticator { expected: token.map(|token| blake3::hash(token.secret().as_bytes())), service, farm, log }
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
        if let Some(suppressed) = self.log.admit(Instant::now()) {
            let peer = request.remote_addr().map_or_else(|| "unknown".to_owned(), |address| address.to_string());
            let interval_s = REFUSAL_LOG_INTERVAL.as_secs();
            tracing::warn!(service = self.service, %peer, reason, suppressed, interval_s, "call refused: unauthenticated (at most one line per interval; suppressed counts the refusals since the last line)");
        }
        Err(Status::unauthenticated(message))
    }
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use super::{RefusalLog, REFUSAL_LOG_INTERVAL};

    #[test]
    fn one_line_per_interval_counting_the_rest() {
        let log = RefusalLog::default();
        let start = Instant::now();
        assert_eq!(log.admit(start), Some(0), "the first refusal is logged at once");
        for _ in 0..999 {
            assert_eq!(log.admit(start + REFUSAL_LOG_INTERVAL / 2), None);
        }
        assert_eq!(log.admit(start + REFUSAL_LOG_INTERVAL), Some(999), "the next line counts the silent ones");
        assert_eq!(log.admit(start + REFUSAL_LOG_INTERVAL * 3), Some(0));
    }
}
