//! [`Committer`]: the one thread that writes to the store, with group commits.
//!
//! Callers queue their changes and (for tiles and new jobs) wait for the commit before answering their own
//! caller. The thread takes everything queued while the previous commit ran and applies it in one transaction,
//! so a commit's cost (a sync of the log) is shared by every call that arrived meanwhile: one transaction per
//! call when calls are rare, one per many calls when they are many, with no batching delay added to either.
//! Changes are applied in the order they were queued, so a job's tiles land after the job and before its file.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

use tokio::sync::oneshot;

use super::{Change, JobStore, StoreError};

/// The most changes in one transaction, so one huge group cannot hold every caller for long.
const MAX_GROUP: usize = 4096;

/// One caller's changes, and where to say they are committed.
struct Queued {
    /// The changes.
    changes: Vec<Change>,
    /// Told the outcome (absent when the caller does not wait).
    done: Option<oneshot::Sender<Result<(), String>>>,
}

/// A caller's wait for its commit.
#[derive(Debug)]
pub struct Pending(
    /// Answered by the writer thread; `None` when nothing had to be written.
    Option<oneshot::Receiver<Result<(), String>>>,
);

impl Pending {
    /// A wait that is over: nothing was written.
    pub fn nothing() -> Pending {
        Pending(None)
    }

    /// Waits until the changes are committed.
    pub async fn committed(self) -> Result<(), StoreError> {
        let Some(receiver) = self.0 else { return Ok(()) };
        match receiver.await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(message)) => Err(StoreError::Commit(message)),
            Err(_) => Err(StoreError::Closed),
        }
    }
}

/// The writer thread and its queue.
#[derive(Debug)]
pub struct Committer {
    /// The queue; `None` once closed.
    queue: Mutex<Option<mpsc::Sender<Queued>>>,
    /// The thread, joined at close.
    thread: Mutex<Option<JoinHandle<()>>>,
    /// Transactions committed, for the log line at close and the benchmark.
    pub transactions: Arc<AtomicU64>,
    /// Changes committed.
    pub changes: Arc<AtomicU64>,
}

impl Committer {
    /// Starts the writer thread over `store`.
    pub fn start(store: Arc<dyn JobStore>) -> Committer {
        let (sender, receiver) = mpsc::channel::<Queued>();
        let transactions = Arc::new(AtomicU64::new(0));
        let changes = Arc::new(AtomicU64::new(0));
        let (counted_transactions, counted_changes) = (Arc::clone(&transactions), Arc::clone(&changes));
        let thread = std::thread::Builder::new().name("farm-store".into()).spawn(move || {
            while let Ok(first) = receiver.recv() {
                let mut group = vec![first];
                let mut size = group[0].changes.len();
                while size < MAX_GROUP {
                    let Ok(next) = receiver.try_recv() else { break };
                    size += next.changes.len();
                    group.push(next);
                }
                let all: Vec<&Change> = group.iter().flat_map(|queued| &queued.changes).collect();
                let outcome = store.apply(&all).map_err(|error| format!("committing: {error}"));
                match &outcome {
                    Ok(()) => {
                        counted_transactions.fetch_add(1, Ordering::Relaxed);
                        counted_changes.fetch_add(all.len() as u64, Ordering::Relaxed);
                    }
                    Err(message) => tracing::error!(%message, changes = all.len(), "a commit to the job store failed"),
                }
                drop(all);
                for queued in group {
                    if let Some(done) = queued.done {
                        let _ = done.send(outcome.clone());
                    }
                }
            }
        });
        let thread = match thread {
            Ok(thread) => Some(thread),
            Err(error) => {
                tracing::error!(%error, "cannot start the job store's writer thread");
                None
            }
        };
        let queue = Mutex::new(thread.as_ref().map(|_| sender));
        Committer { queue, thread: Mutex::new(thread), transactions, changes }
    }

    /// Queues `changes`; the returned wait completes once they are committed.
    pub fn commit(&self, changes: Vec<Change>) -> Pending {
        if changes.is_empty() {
            return Pending(None);
        }
        let (done, receiver) = oneshot::channel();
        self.send(Queued { changes, done: Some(done) });
        Pending(Some(receiver))
    }

    /// Queues `changes` without waiting for them (state changes a restart can do without for a moment).
    pub fn record(&self, changes: Vec<Change>) {
        if !changes.is_empty() {
            self.send(Queued { changes, done: None });
        }
    }

    /// Sends to the thread; after close the changes are dropped and a waiting caller is told.
    fn send(&self, queued: Queued) {
        let queue = self.queue.lock().unwrap_or_else(PoisonError::into_inner);
        match queue.as_ref() {
            Some(sender) => {
                if let Err(mpsc::SendError(queued)) = sender.send(queued) {
                    if let Some(done) = queued.done {
                        let _ = done.send(Err("the job store's writer stopped".into()));
                    }
                }
            }
            None => {
                if let Some(done) = queued.done {
                    let _ = done.send(Err("the job store is closed".into()));
                }
            }
        }
    }

    /// Commits everything queued, then stops the thread.
    pub fn close(&self) {
        drop(self.queue.lock().unwrap_or_else(PoisonError::into_inner).take());
        if let Some(thread) = self.thread.lock().unwrap_or_else(PoisonError::into_inner).take() {
            let _ = thread.join();
        }
        tracing::info!(
            transactions = self.transactions.load(Ordering::Relaxed),
            changes = self.changes.load(Ordering::Relaxed),
            "job store closed"
        );
    }
}
