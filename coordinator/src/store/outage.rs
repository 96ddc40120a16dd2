//! [`StoreHealth`]: whether the job store can be written, as the [`Committer`](super::Committer) last found it.
//!
//! A write that fails because the data directory's disk is full, or its file system went read-only or failed
//! ([`Unwritable`]), starts an outage: logged once, counted, and shown in `farm jobs` and the metrics. Nothing
//! is marked done that the store does not have, so during an outage the farm holds new work back instead:
//! submissions are refused (RESOURCE_EXHAUSTED, with this message), workers are told to keep their finished
//! tiles and send them again later, and the state changes nobody waits for are kept to be written later. Reads
//! go on. The store is tried again at most once every [`RETRY_INTERVAL`], with real changes (a worker's tiles
//! sent again, a submission, the kept changes); the first that commits ends the outage, logged once.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

/// How often the store is tried during an outage: a failed write on a full disk costs little, and space freed
/// by an operator is taken up within a second or two.
pub const RETRY_INTERVAL: Duration = Duration::from_secs(1);

/// Why the store cannot be written now: what every refused submission and held result is told.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "the job store in {dir} cannot be written: {cause} ({reason}); new submissions are refused and finished \
     tiles are held back until it can be written again (the coordinator retries every second and resumes by \
     itself once space is freed)"
)]
pub struct Unwritable {
    /// The data directory, which the operator has to free space in (or make writable).
    pub dir: String,
    /// What is wrong with it, in words: "its disk is full", "it is read-only".
    pub cause: &'static str,
    /// SQLite's own reason.
    pub reason: String,
}

/// The store's state of health, shared by the committer (which finds it out) and the farm (which acts on it).
#[derive(Debug, Default)]
pub struct StoreHealth {
    /// The outage the store is in, if its last write found it unwritable.
    outage: Mutex<Option<Outage>>,
    /// Outages since the coordinator started, for `farm jobs` and the metrics.
    pub outages: AtomicU64,
}

/// One outage.
#[derive(Debug)]
struct Outage {
    /// Why, as the write that started it (or the latest that failed) found.
    unwritable: Unwritable,
    /// When it started, for the line that logs its end.
    since: Instant,
    /// When the store was last tried, so it is tried at most once a [`RETRY_INTERVAL`].
    tried: Instant,
}

impl StoreHealth {
    /// Why the store cannot be written, during an outage.
    pub fn outage(&self) -> Option<Unwritable> {
        self.locked().as_ref().map(|outage| outage.unwritable.clone())
    }

    /// During an outage, why new work is refused now: `None` when the store can be written, or when it is
    /// time to try it again (the caller's write is then the retry).
    pub fn refusal(&self) -> Option<Unwritable> {
        let outage = self.locked();
        outage.as_ref().filter(|outage| outage.tried.elapsed() < RETRY_INTERVAL).map(|outage| outage.unwritable.clone())
    }

    /// How long until the store may be tried again; zero when it may be now (or is not in an outage).
    pub fn until_retry(&self) -> Duration {
        self.locked().as_ref().map_or(Duration::ZERO, |outage| RETRY_INTERVAL.saturating_sub(outage.tried.elapsed()))
    }

    /// A write found the store unwritable: starts an outage (logged once, counted) or goes on with it.
    pub fn failed(&self, unwritable: Unwritable, changes: usize) {
        let mut outage = self.locked();
        let now = Instant::now();
        match outage.as_mut() {
            Some(going_on) => {
                tracing::debug!(%unwritable, changes, "the job store still cannot be written");
                going_on.unwritable = unwritable;
                going_on.tried = now;
            }
            None => {
                tracing::error!(
                    dir = %unwritable.dir,
                    cause = unwritable.cause,
                    reason = %unwritable.reason,
                    changes,
                    "THE JOB STORE CANNOT BE WRITTEN: refusing new submissions and holding finished tiles back \
                     (nothing uncommitted is marked done); reads go on; retrying every second"
                );
                self.outages.fetch_add(1, Ordering::Relaxed);
                *outage = Some(Outage { unwritable, since: now, tried: now });
            }
        }
    }

    /// A write committed: ends the outage, if there was one (logged once).
    pub fn succeeded(&self, changes: usize) {
        let mut outage = self.locked();
        if let Some(ended) = outage.take() {
            let outage_s = ended.since.elapsed().as_secs_f64();
            tracing::info!(
                dir = %ended.unwritable.dir,
                outage_s,
                changes,
                "the job store can be written again: taking finished tiles and submissions again"
            );
        }
    }

    /// The state, taken over if a panic poisoned its lock (every step leaves it whole).
    fn locked(&self) -> MutexGuard<'_, Option<Outage>> {
        self.outage.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// `error` as an [`Unwritable`] store in `dir`, if it is one: the disk is full, or the file system is read-only
/// or failed a read or write. Other errors (a constraint, a bug) are not: retrying would not help.
pub fn unwritable(dir: &str, error: &rusqlite::Error) -> Option<Unwritable> {
    use rusqlite::ErrorCode;
    let rusqlite::Error::SqliteFailure(failure, _) = error else { return None };
    let cause = match failure.code {
        ErrorCode::DiskFull => "its disk is full",
        ErrorCode::ReadOnly => "it is read-only",
        ErrorCode::SystemIoFailure => "its file system failed a write (full, read-only or failing)",
        ErrorCode::CannotOpen => "its database file cannot be opened any more",
        _ => return None,
    };
    Some(Unwritable { dir: dir.to_owned(), cause, reason: error.to_string() })
}

#[cfg(test)]
mod tests {
    use super::{StoreHealth, Unwritable, RETRY_INTERVAL};

    fn full() -> Unwritable {
        Unwritable { dir: "/data".into(), cause: "its disk is full", reason: "database or disk is full".into() }
    }

    #[test]
    fn an_outage_is_counted_once_refuses_until_its_retry_and_ends_at_a_commit() {
        let health = StoreHealth::default();
        assert_eq!((health.outage(), health.refusal()), (None, None));
        health.failed(full(), 3);
        health.failed(full(), 5);
        assert_eq!(health.outages.load(std::sync::atomic::Ordering::Relaxed), 1, "one outage, however many failures");
        assert_eq!(health.refusal(), Some(full()), "just tried: refused");
        assert!(health.until_retry() > RETRY_INTERVAL / 2);
        let message = full().to_string();
        assert!(message.contains("/data") && message.contains("disk is full"), "{message}");
        health.succeeded(1);
        assert_eq!((health.outage(), health.refusal()), (None, None));
    }
}
