//! [`Committer`]: the one thread that writes to the store, with group commits.
//!
//! Callers queue their changes and (for tiles and new jobs) wait for the commit before answering their own
//! caller. The thread takes everything queued while the previous commit ran and applies it in one transaction,
//! so a commit's cost (a sync of the log) is shared by every call that arrived meanwhile: one transaction per
//! call when calls are rare, one per many calls when they are many, with no batching delay added to either.
//! Changes are applied in the order they were queued, so a job's tiles land after the job and before its file.
//!
//! A commit that finds the store unwritable (a full disk, a read-only file system) starts an outage
//! ([`outage`](super::outage)): waiting callers are told why, changes nobody waits for are held and written
//! first at the next try, and the store is tried at most once a second until a commit goes through.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

use tokio::sync::oneshot;

use super::outage::{StoreHealth, Unwritable};
use super::{Change, JobStore, StoreError};

/// The most changes in one transaction, so one huge group cannot hold every caller for long.
const MAX_GROUP: usize = 4096;

/// Why a group's commit failed, as each of its waiting callers is told.
#[derive(Debug, Clone)]
enum Failure {
    /// The store cannot be written now: the outage's reason.
    Unwritable(Unwritable),
    /// Another failure, in words that name the store.
    Failed(String),
}

/// One caller's changes, and where to say they are committed.
struct Queued {
    /// The changes.
    changes: Vec<Change>,
    /// Told the outcome (absent when the caller does not wait).
    done: Option<oneshot::Sender<Result<(), Failure>>>,
}

/// A caller's wait for its commit.
#[derive(Debug)]
pub struct Pending(
    /// Answered by the writer thread; `None` when nothing had to be written.
    Option<oneshot::Receiver<Result<(), Failure>>>,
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
            Ok(Err(Failure::Unwritable(unwritable))) => Err(StoreError::Unwritable(unwritable)),
            Ok(Err(Failure::Failed(message))) => Err(StoreError::Commit(message)),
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
    /// Whether the store can be written, as the thread last found it.
    pub health: Arc<StoreHealth>,
}

impl Committer {
    /// Starts the writer thread over `store`.
    pub fn start(store: Arc<dyn JobStore>) -> Committer {
        let (sender, receiver) = mpsc::channel::<Queued>();
        let writer = Writer {
            store,
            receiver,
            held: Vec::new(),
            transactions: Arc::new(AtomicU64::new(0)),
            changes: Arc::new(AtomicU64::new(0)),
            health: Arc::new(StoreHealth::default()),
        };
        let (transactions, changes, health) =
            (Arc::clone(&writer.transactions), Arc::clone(&writer.changes), Arc::clone(&writer.health));
        let thread = std::thread::Builder::new().name("farm-store".into()).spawn(move || writer.run());
        let thread = match thread {
            Ok(thread) => Some(thread),
            Err(error) => {
                tracing::error!(%error, "cannot start the job store's writer thread");
                None
            }
        };
        let queue = Mutex::new(thread.as_ref().map(|_| sender));
        Committer { queue, thread: Mutex::new(thread), transactions, changes, health }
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
                        let _ = done.send(Err(Failure::Failed("the job store's writer stopped".into())));
                    }
                }
            }
            None => {
                if let Some(done) = queued.done {
                    let _ = done.send(Err(Failure::Failed("the job store is closed".into())));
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

/// The writer thread's side: the queue's receiving end, and what an outage keeps.
struct Writer {
    /// The store written to.
    store: Arc<dyn JobStore>,
    /// The callers' changes.
    receiver: mpsc::Receiver<Queued>,
    /// The changes nobody waits for (a cancel, a failed job, an image file) whose commit found the store
    /// unwritable, oldest first: written before anything else at the next try, so none is lost to an outage
    /// and their order holds. Bounded by the jobs: each job's state changes and file once.
    held: Vec<Change>,
    /// Transactions committed.
    transactions: Arc<AtomicU64>,
    /// Changes committed.
    changes: Arc<AtomicU64>,
    /// Whether the store can be written.
    health: Arc<StoreHealth>,
}

impl Writer {
    /// Commits group after group until the queue closes. During an outage the store is tried at most once
    /// every [`RETRY_INTERVAL`](super::outage::RETRY_INTERVAL): with the changes held and the next group, or
    /// with the held changes alone when no group comes; a group that comes before then is refused at once.
    fn run(mut self) {
        loop {
            let first = if self.health.outage().is_some() && !self.held.is_empty() {
                match self.receiver.recv_timeout(self.health.until_retry()) {
                    Ok(first) => Some(first),
                    Err(RecvTimeoutError::Timeout) => None,
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            } else {
                match self.receiver.recv() {
                    Ok(first) => Some(first),
                    Err(_) => break,
                }
            };
            let group = first.map(|first| self.group(first)).unwrap_or_default();
            match self.health.refusal() {
                Some(unwritable) => self.refuse(group, unwritable),
                None => self.write(group),
            }
        }
        if !self.held.is_empty() {
            tracing::warn!(
                changes = self.held.len(),
                "stopping with changes the job store could not take; a restart goes on from what it has"
            );
        }
    }

    /// `first` and everything queued behind it, up to [`MAX_GROUP`] changes.
    fn group(&self, first: Queued) -> Vec<Queued> {
        let mut size = first.changes.len();
        let mut group = vec![first];
        while size < MAX_GROUP {
            let Ok(next) = self.receiver.try_recv() else { break };
            size += next.changes.len();
            group.push(next);
        }
        group
    }

    /// Answers a group without writing, during an outage: its waiting callers are told why; what nobody
    /// waits for is held for the next try.
    fn refuse(&mut self, group: Vec<Queued>, unwritable: Unwritable) {
        for queued in group {
            match queued.done {
                Some(done) => {
                    let _ = done.send(Err(Failure::Unwritable(unwritable.clone())));
                }
                None => self.held.extend(queued.changes),
            }
        }
    }

    /// Commits the held changes and `group` in one transaction, and tells the group's callers.
    fn write(&mut self, group: Vec<Queued>) {
        let all: Vec<&Change> = self.held.iter().chain(group.iter().flat_map(|queued| &queued.changes)).collect();
        if all.is_empty() {
            return;
        }
        let count = all.len();
        let outcome = match self.store.apply(&all) {
            Ok(()) => Ok(()),
            Err(StoreError::Unwritable(unwritable)) => Err(Failure::Unwritable(unwritable)),
            Err(error) => Err(Failure::Failed(format!("committing: {error}"))),
        };
        drop(all);
        match &outcome {
            Ok(()) => {
                self.transactions.fetch_add(1, Ordering::Relaxed);
                self.changes.fetch_add(count as u64, Ordering::Relaxed);
                self.held.clear();
                self.health.succeeded(count);
            }
            Err(Failure::Unwritable(unwritable)) => self.health.failed(unwritable.clone(), count),
            Err(Failure::Failed(message)) => {
                // Not the outage's: retrying would fail the same way, so the held changes go with the group's.
                tracing::error!(%message, changes = count, "a commit to the job store failed");
                self.held.clear();
            }
        }
        for queued in group {
            match queued.done {
                Some(done) => {
                    let _ = done.send(outcome.clone());
                }
                None if matches!(outcome, Err(Failure::Unwritable(_))) => self.held.extend(queued.changes),
                None => {}
            }
        }
    }
}
