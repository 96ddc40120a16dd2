//! [`run`]: a worker's life. Render threads start once; connections to the coordinator come and go (each a
//! [`Session`]), with a growing pause between attempts, until shutdown or a refusal that retrying cannot fix
//! (another renderer version, a wrong token, a bad request: reported at once, never retried).
//!
//! Shutdown is graceful: the worker stops leasing, gives back the leases no thread has started (the
//! coordinator hands them out again at once), lets the running tiles finish within
//! [`WorkerConfig::STOP_GRACE`], returns them, and closes the connection, which releases anything left.
//!
//! Within a session the connection task does all the talking: it tops the local queue up to
//! `threads + prefetch` leases, sends finished tiles back in batches (each batch asking for as many new leases
//! as it frees), reads the event stream (job revoked, work available), and downloads scenes. A separate task
//! sends heartbeats, so a long scene download or a slow tile never lets the leases expire.
//!
//! A coordinator whose job store cannot be written (its disk is full) answers `Complete` by holding the results
//! back (`CompleteResponse.held_reason`): the worker keeps them and sends them again after the pause it asks
//! for, on the same connection, heartbeating meanwhile so its leases stay its own. Nothing rendered is lost,
//! and nothing reconnects.
//!
//! Every call carries the session the coordinator's welcome gave (its secret), and a reconnect presents it
//! again, so the worker keeps its id across a network cut and the tiles it rendered meanwhile still count as
//! its own. A welcome that does not resume the session (the coordinator restarted) starts a new one, and the
//! tiles leased under the old one are dropped: that coordinator no longer knows their leases.

use std::collections::HashMap;
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use bytes::Bytes;
use farm_proto::blob::{parse_hash, BLOB_FORMAT};
use farm_proto::dial::AuthChannel;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::{
    worker_event, CompleteRequest, HeartbeatRequest, JobInfo, JoinRequest, LeaseRequest, LeaseResponse, TileResult,
    WorkerEvent,
};
use farm_proto::settings::decode_settings;
use farm_proto::version::RENDERER_VERSION;
use farm_proto::CHUNK_BYTES;
use tokio::sync::mpsc::{self, UnboundedReceiver};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tonic::{Code, Streaming};

use crate::config::WorkerConfig;
use crate::error::WorkerError;
use crate::queue::{Assignment, Finished, JobContext, WorkQueue};
use crate::render::spawn_threads;
use crate::scene_cache::SceneCache;

/// The most result bytes sent in one call, well under tonic's 4 MiB message limit (a single larger result, a
/// 512 x 512 float tile of 3 MiB, still goes alone).
const BATCH_BYTES: usize = 2 * CHUNK_BYTES;
/// The longest a finished tile waits to be batched with others: short enough that progress shows smoothly
/// and the coordinator sees tiles promptly.
const MAX_RESULT_DELAY: Duration = Duration::from_millis(50);
/// How long an idle worker waits before asking for work again, in case a work notice was lost.
const IDLE_POLL: Duration = Duration::from_secs(2);
/// The longest pause between connection attempts.
const MAX_BACKOFF: Duration = Duration::from_secs(5);
/// The shortest and longest wait before results the coordinator held back (its job store could not be
/// written) are sent again, whatever it asks: never a busy loop, never a long stall once it can take them.
const HOLD_RETRY: std::ops::RangeInclusive<Duration> = Duration::from_millis(100)..=Duration::from_secs(10);

/// Works for the coordinator until `shutdown` completes. Returns an error only for what retrying cannot fix
/// (a refusal, a malformed URL, a wrong token); a coordinator that is away is waited for. `joined` is kept
/// `true` while the worker is joined to a coordinator, `false` while it (re)connects, for the health service.
pub async fn run(
    config: WorkerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
    joined: watch::Sender<bool>,
) -> Result<(), WorkerError> {
    let (stop, stopped) = watch::channel(false);
    tokio::spawn(async move {
        shutdown.await;
        let _ = stop.send(true);
    });
    let queue = WorkQueue::new();
    let (results, mut finished) = mpsc::unbounded_channel();
    let threads = spawn_threads(config.threads, &queue, &results)
        .map_err(|error| WorkerError::Protocol(format!("starting the render threads: {error}")))?;
    drop(results);
    let mut scenes = SceneCache::new(config.scene_cache);
    let mut backoff = Duration::from_millis(100);
    let mut credentials = None;
    let mut session_number = 0;
    let outcome = loop {
        let mut session = Session {
            config: &config,
            queue: &queue,
            scenes: &mut scenes,
            jobs: HashMap::new(),
            instance: 0,
            credentials: &mut credentials,
            session: Bytes::new(),
            session_number: &mut session_number,
        };
        let mut stop_signal = stopped.clone();
        let outcome = session.run(&mut finished, &mut stop_signal, &mut backoff, &joined).await;
        // Whether this session had joined: only then was the coordinator lost, rather than never reached.
        let had_joined = joined.send_replace(false);
        match outcome {
            Ok(()) => break Ok(()),
            Err(error) if error.is_permanent() => break Err(error),
            Err(error) => {
                queue.clear_waiting();
                let retry_in_ms = backoff.as_millis() as u64;
                if had_joined {
                    tracing::warn!(%error, retry_in_ms, "lost the coordinator; reconnecting");
                } else {
                    tracing::warn!(%error, retry_in_ms, "could not reach the coordinator; retrying");
                }
                tokio::select! {
                    _ = tokio::time::sleep(backoff) => {}
                    _ = stop_signal.wait_for(|stop| *stop) => break Ok(()),
                }
                backoff = (backoff * 2).min(MAX_BACKOFF);
            }
        }
    };
    queue.close();
    // A thread still rendering (past the stop grace, or when the connection was given up) is left to the
    // process's exit: waiting for its tile would only delay the exit, and the coordinator has its lease back.
    for thread in threads.into_iter().filter(|thread| thread.is_finished()) {
        let _ = thread.join();
    }
    outcome
}

/// One connection to the coordinator.
struct Session<'a> {
    /// The options.
    config: &'a WorkerConfig,
    /// The local queue the render threads take from.
    queue: &'a Arc<WorkQueue>,
    /// Scenes downloaded so far (they outlive the session).
    scenes: &'a mut SceneCache,
    /// The jobs this session has leases of.
    jobs: HashMap<u64, Arc<JobContext>>,
    /// The coordinator instance this session joined (its welcome says): results of leases from another instance
    /// are dropped, not sent.
    instance: u64,
    /// The worker id and session the last welcome gave, kept across connections to resume them on a reconnect.
    credentials: &'a mut Option<(u64, Bytes)>,
    /// This connection's session, carried by every call.
    session: Bytes,
    /// Counts the sessions the coordinator gave this worker, bumped by a welcome that does not resume the
    /// previous one: results of leases an earlier session took are dropped, not sent, since that coordinator
    /// (restarted, or one that forgot the session) refuses them.
    session_number: &'a mut u64,
}

/// Aborts the heartbeat task when the session ends, however it ends.
struct AbortOnDrop(
    /// The heartbeat task.
    JoinHandle<()>,
);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

impl Session<'_> {
    /// Connects, joins and works until the connection breaks (an error) or shutdown (`Ok`).
    async fn run(
        &mut self,
        finished: &mut UnboundedReceiver<Finished>,
        stop: &mut watch::Receiver<bool>,
        backoff: &mut Duration,
        joined: &watch::Sender<bool>,
    ) -> Result<(), WorkerError> {
        let url = &self.config.coordinator.url;
        let mut client = WorkerClient::new(self.config.coordinator.connect().await?);
        let (resume_worker_id, resume_session) = self.credentials.clone().unwrap_or_default();
        let join = JoinRequest {
            renderer_version: RENDERER_VERSION.to_owned(),
            blob_format: BLOB_FORMAT,
            name: self.config.name.clone(),
            threads: self.config.threads as u32,
            resume_worker_id,
            resume_session,
        };
        let mut events = client.join(join).await.map_err(|status| match status.code() {
            Code::FailedPrecondition => WorkerError::Refused(status.message().to_owned()),
            _ => WorkerError::call("joining")(status),
        })?;
        let events = events.get_mut();
        let welcome = match events.message().await.map_err(WorkerError::call("joining"))? {
            Some(WorkerEvent { event: Some(worker_event::Event::Welcome(welcome)) }) => welcome,
            _ => return Err(WorkerError::Protocol("the first event was not a welcome".into())),
        };
        *backoff = Duration::from_millis(100);
        joined.send_replace(true);
        let worker_id = welcome.worker_id;
        if resume_worker_id != 0 && resume_worker_id != worker_id {
            tracing::info!(
                previous = resume_worker_id,
                worker_id,
                "the coordinator did not resume the session (it restarted?); joined afresh"
            );
        }
        if self.credentials.as_ref().is_none_or(|(_, session)| *session != welcome.session) {
            *self.session_number += 1;
        }
        self.session = welcome.session.clone();
        *self.credentials = Some((worker_id, welcome.session));
        self.instance = welcome.coordinator_instance;
        if self.queue.serve_instance(self.instance) && self.instance != 0 {
            tracing::debug!(instance = %format!("{:016x}", self.instance), "serving a new coordinator instance");
        }
        tracing::info!(worker_id, coordinator = %url, threads = self.config.threads, lease_timeout_ms = welcome.lease_timeout_ms, "joined");
        let interval = Duration::from_millis(u64::from(welcome.heartbeat_interval_ms.max(10)));
        let beat = heartbeat(client.clone(), worker_id, self.session.clone(), Arc::clone(self.queue), interval);
        let _heartbeat = AbortOnDrop(tokio::spawn(beat));
        self.work(&mut client, worker_id, events, finished, stop).await
    }

    /// The connection task's loop. Finished tiles are held back until half the prefetch is used up (or the
    /// queue runs dry, or [`MAX_RESULT_DELAY`] passes), then returned in one call that also refills the queue:
    /// one round trip per batch instead of one or two per tile.
    async fn work(
        &mut self,
        client: &mut WorkerClient<AuthChannel>,
        worker_id: u64,
        events: &mut Streaming<WorkerEvent>,
        finished: &mut UnboundedReceiver<Finished>,
        stop: &mut watch::Receiver<bool>,
    ) -> Result<(), WorkerError> {
        let target = self.config.target_leases();
        let batch = (self.config.prefetch / 2).max(1);
        // Whether the coordinator had nothing for us at the last ask: then we wait for a work notice.
        let mut idle = false;
        let mut pending: Vec<TileResult> = Vec::new();
        let mut oldest = Instant::now();
        // While the coordinator holds results back: when to send them again.
        let mut held_until: Option<Instant> = None;
        loop {
            if *stop.borrow() {
                return self.stop(client, worker_id, finished, pending).await;
            }
            while let Ok(result) = finished.try_recv() {
                if pending.is_empty() {
                    oldest = Instant::now();
                }
                pending.extend(self.ours(result));
            }
            let want = target.saturating_sub(self.queue.outstanding());
            let bytes: usize = pending.iter().map(|result| result.samples.len()).sum();
            let due = pending.len() >= batch
                || self.queue.waiting() == 0
                || bytes >= BATCH_BYTES
                || oldest.elapsed() >= MAX_RESULT_DELAY;
            let due = due && held_until.is_none_or(|until| Instant::now() >= until);
            if !pending.is_empty() && due {
                let results = take_batch(&mut pending);
                let session = self.session.clone();
                // A copy (of references to the samples) to keep, should the coordinator hold them back.
                let sent = results.clone();
                let request = CompleteRequest { worker_id, results, want: want as u32, released: Vec::new(), session };
                let response = match client.complete(request).await {
                    Ok(response) => response.into_inner(),
                    // Some results were refused (e.g. leases from before the coordinator restarted); the others
                    // were taken. Nothing to redo: ask for work afresh.
                    Err(status) if status.code() == Code::FailedPrecondition => {
                        tracing::warn!(status = %status.message(), "the coordinator refused some results");
                        idle = false;
                        continue;
                    }
                    Err(status) => return Err(WorkerError::call("returning tiles")(status)),
                };
                if !response.held_reason.is_empty() {
                    let retry = hold_retry(response.retry_after_ms);
                    if held_until.is_none() {
                        tracing::warn!(
                            reason = %response.held_reason,
                            results = sent.len() + pending.len(),
                            retry_in_ms = retry.as_millis() as u64,
                            "the coordinator cannot store results now; keeping them and sending them again"
                        );
                    }
                    held_until = Some(Instant::now() + retry);
                    pending.splice(0..0, sent);
                    continue;
                }
                if held_until.take().is_some() {
                    tracing::info!(results = sent.len(), "the coordinator takes results again");
                }
                let grant = response.next.unwrap_or_default();
                idle = grant.leases.len() < want;
                self.accept(client, worker_id, grant).await?;
                continue;
            }
            if pending.is_empty() && want > 0 && !idle {
                let grant = client
                    .lease(LeaseRequest { worker_id, want: want as u32, session: self.session.clone() })
                    .await
                    .map_err(WorkerError::call("leasing tiles"))?
                    .into_inner();
                idle = grant.leases.len() < want;
                self.accept(client, worker_id, grant).await?;
                continue;
            }
            tokio::select! {
                biased;
                _ = stop.wait_for(|stop| *stop) => return self.stop(client, worker_id, finished, pending).await,
                event = events.message() => match event.map_err(WorkerError::call("the event stream"))? {
                    None => return Err(WorkerError::Protocol("the coordinator closed the event stream".into())),
                    Some(WorkerEvent { event: Some(worker_event::Event::Revoked(revoked)) }) => {
                        let dropped = self.queue.revoke(revoked.job_id);
                        self.jobs.remove(&revoked.job_id);
                        pending.retain(|result| result.job_id != revoked.job_id);
                        tracing::info!(job = revoked.job_id, dropped, "job revoked");
                    }
                    Some(_) => idle = false,
                },
                Some(result) = finished.recv() => {
                    if pending.is_empty() {
                        oldest = Instant::now();
                    }
                    pending.extend(self.ours(result));
                }
                _ = tokio::time::sleep_until(send_at(oldest, held_until).into()), if !pending.is_empty() => {}
                _ = tokio::time::sleep(IDLE_POLL), if idle && pending.is_empty() => idle = false,
            }
        }
    }

    /// The graceful end of a session: gives back the leases no thread has started, in one call with the
    /// results waiting to go; closes the queue so the threads stop after their current tile; returns those
    /// tiles as they finish, for at most [`WorkerConfig::STOP_GRACE`].
    async fn stop(
        &mut self,
        client: &mut WorkerClient<AuthChannel>,
        worker_id: u64,
        finished: &mut UnboundedReceiver<Finished>,
        mut pending: Vec<TileResult>,
    ) -> Result<(), WorkerError> {
        let released = self.queue.take_waiting();
        self.queue.close();
        tracing::info!(
            released = released.len(),
            running = self.queue.outstanding(),
            "stopping: giving back the leases not started"
        );
        let mut first = Some(released);
        let deadline = tokio::time::Instant::now() + WorkerConfig::STOP_GRACE;
        loop {
            while let Ok(result) = finished.try_recv() {
                pending.extend(self.ours(result));
            }
            while !pending.is_empty() || first.is_some() {
                let results = take_batch(&mut pending);
                let released = first.take().unwrap_or_default();
                let sent = results.clone();
                let response = client
                    .complete(CompleteRequest { worker_id, results, want: 0, released, session: self.session.clone() })
                    .await
                    .map_err(WorkerError::call("returning tiles while stopping"))?
                    .into_inner();
                if response.held_reason.is_empty() {
                    continue;
                }
                let retry = hold_retry(response.retry_after_ms);
                if tokio::time::Instant::now() + retry > deadline {
                    tracing::warn!(
                        results = sent.len() + pending.len(),
                        reason = %response.held_reason,
                        "stopping without the tiles the coordinator cannot store now; it hands them out again"
                    );
                    tracing::info!("stopped");
                    return Ok(());
                }
                pending.splice(0..0, sent);
                tokio::time::sleep(retry).await;
            }
            // The channel closes when the last render thread, out of leases, has exited.
            match tokio::time::timeout_at(deadline, finished.recv()).await {
                Ok(Some(result)) => pending.extend(self.ours(result)),
                Ok(None) => break,
                Err(_) => {
                    tracing::warn!(
                        running = self.queue.outstanding(),
                        grace_s = WorkerConfig::STOP_GRACE.as_secs(),
                        "stopping without the tiles still rendering; the coordinator hands them out again"
                    );
                    break;
                }
            }
        }
        tracing::info!("stopped");
        Ok(())
    }

    /// Queues a grant's leases, downloading the scenes of jobs new to this session first.
    async fn accept(
        &mut self,
        client: &mut WorkerClient<AuthChannel>,
        worker_id: u64,
        grant: LeaseResponse,
    ) -> Result<(), WorkerError> {
        if grant.leases.is_empty() {
            return Ok(());
        }
        let mut failed: HashMap<u64, Unrenderable> = HashMap::new();
        for info in &grant.jobs {
            if self.jobs.contains_key(&info.job_id) {
                continue;
            }
            match self.context(client, worker_id, info).await? {
                Ok(context) => {
                    self.jobs.insert(info.job_id, Arc::new(context));
                }
                Err(reason) => {
                    failed.insert(info.job_id, reason);
                }
            }
        }
        let mut assignments = Vec::with_capacity(grant.leases.len());
        let mut failures = Vec::new();
        for lease in grant.leases {
            if let Some(unrenderable) = failed.get(&lease.job_id) {
                failures.push(TileResult {
                    job_id: lease.job_id,
                    tile: lease.tile,
                    attempt: lease.attempt,
                    error: unrenderable.reason.clone(),
                    bad_scene: unrenderable.bad_scene,
                    ..TileResult::default()
                });
            } else if let Some(job) = self.jobs.get(&lease.job_id) {
                assignments.push(Assignment { lease, job: Arc::clone(job) });
            }
        }
        self.queue.push(assignments);
        if !failures.is_empty() {
            // The job cannot be rendered here; saying so fails it with the reason, for the user to see.
            let session = self.session.clone();
            client
                .complete(CompleteRequest { worker_id, results: failures, want: 0, released: Vec::new(), session })
                .await
                .map_err(WorkerError::call("reporting a scene failure"))?;
        }
        // Jobs whose leases are all gone need not keep their scene alive beyond the cache.
        self.jobs.retain(|_, job| Arc::strong_count(job) > 1);
        Ok(())
    }

    /// What the tiles of a job need: its settings decoded and its scene at hand. The inner error says why the
    /// job cannot be rendered by this worker.
    async fn context(
        &mut self,
        client: &mut WorkerClient<AuthChannel>,
        worker_id: u64,
        info: &JobInfo,
    ) -> Result<Result<JobContext, Unrenderable>, WorkerError> {
        let Some(hash) = parse_hash(&info.scene_hash) else {
            return Ok(Err(Unrenderable::job("the job names a scene hash of the wrong length".into())));
        };
        let settings = match decode_settings(&info.settings) {
            Ok(settings) => settings,
            Err(error) => {
                return Ok(Err(Unrenderable::job(format!("the worker cannot read the job's settings: {error}"))))
            }
        };
        let Some(format) = farm_proto::format::from_wire(info.format) else {
            let reason = format!("the job asks for sample format {}, unknown to this worker", info.format);
            return Ok(Err(Unrenderable::job(reason)));
        };
        let scene = match self.scenes.get(client, worker_id, &hash, info.scene_size).await? {
            Ok(scene) => scene,
            Err(bad) => return Ok(Err(Unrenderable { reason: bad.to_string(), bad_scene: true })),
        };
        Ok(Ok(JobContext {
            id: info.job_id,
            instance: self.instance,
            session: *self.session_number,
            scene,
            scene_hash: hash,
            settings,
            format,
        }))
    }

    /// A rendered tile's result if it answers a lease of this session. One leased by an instance that has since
    /// restarted without its store is dropped: there, its (job, tile, attempt) may name another job's tile. One
    /// leased by an earlier session of the same instance (the coordinator restarted with its store, and did not
    /// resume the session) is dropped too: that coordinator hands the tile out again, and would refuse the
    /// result as a lease this worker never held. A session resumed after a network cut keeps its tiles: the
    /// coordinator counts the late results of the leases it took back as the same worker's.
    fn ours(&self, finished: Finished) -> Option<TileResult> {
        let (job, tile) = (finished.result.job_id, finished.result.tile);
        if finished.instance != self.instance {
            tracing::info!(
                job,
                tile,
                "dropping a tile rendered for a coordinator instance that has restarted without its job store"
            );
            return None;
        }
        if finished.session != *self.session_number {
            tracing::info!(
                job,
                tile,
                "dropping a tile leased by an earlier session, which the coordinator did not resume: it hands the \
                 tile out again"
            );
            return None;
        }
        Some(finished.result)
    }
}

/// Why this worker cannot render a job's tiles, reported as their results' error.
struct Unrenderable {
    /// The reason, for the job's error.
    reason: String,
    /// Whether the scene as served is bad (the same for every worker, so the job fails at once), rather than
    /// something this worker cannot do.
    bad_scene: bool,
}

impl Unrenderable {
    /// A reason about the job's own fields.
    fn job(reason: String) -> Unrenderable {
        Unrenderable { reason, bad_scene: false }
    }
}

/// How long to wait before sending held-back results again: what the coordinator asks, within [`HOLD_RETRY`].
fn hold_retry(retry_after_ms: u32) -> Duration {
    Duration::from_millis(u64::from(retry_after_ms)).clamp(*HOLD_RETRY.start(), *HOLD_RETRY.end())
}

/// When the pending results go: [`MAX_RESULT_DELAY`] after the oldest came in, and not before a hold ends.
fn send_at(oldest: Instant, held_until: Option<Instant>) -> Instant {
    let batched = oldest + MAX_RESULT_DELAY;
    held_until.map_or(batched, |until| until.max(batched))
}

/// The oldest pending results, up to [`BATCH_BYTES`] of samples (at least one).
fn take_batch(pending: &mut Vec<TileResult>) -> Vec<TileResult> {
    let mut bytes = 0;
    let count = pending
        .iter()
        .position(|result| {
            bytes += result.samples.len();
            bytes > BATCH_BYTES
        })
        .map_or(pending.len(), |over| over.max(1));
    pending.drain(..count).collect()
}

/// Renews the leases every `interval`, and drops the ones the coordinator says this worker lost.
async fn heartbeat(
    mut client: WorkerClient<AuthChannel>,
    worker_id: u64,
    session: Bytes,
    queue: Arc<WorkQueue>,
    interval: Duration,
) {
    let mut ticks = tokio::time::interval(interval);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        let held = queue.held();
        match client.heartbeat(HeartbeatRequest { worker_id, held, session: session.clone() }).await {
            Ok(response) => {
                let dropped = queue.drop_lost(&response.into_inner().lost);
                if dropped > 0 {
                    tracing::info!(dropped, "the coordinator took back leases; dropped them");
                }
            }
            Err(status) => tracing::warn!(status = %status.message(), "heartbeat failed"),
        }
    }
}
