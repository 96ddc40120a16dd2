//! The RPC bounds of issue 15, each sent to a real coordinator over TCP: the global upload budget and the idle
//! timeout (case 5); the bounded `want`, the worker session and the maximum lease age (case 7); the rate-limited
//! log of refused calls (case 10); a scene whose chunks disagree with its declared size (case 14). Each test
//! checks the clear error and that the farm goes on serving other clients.

use std::pin::Pin;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::worker_server::{Worker, WorkerServer};
use farm_proto::pb::{
    submit_request::Part, worker_event, CompleteRequest, CompleteResponse, FetchSceneRequest, FileChunk, FileEntry,
    HeartbeatRequest, HeartbeatResponse, JobInfo, JobSpec, JobState, JoinRequest, LeaseRef, LeaseRequest,
    LeaseResponse, ListJobsRequest, SceneChunk, SubmitRequest, SubmitResponse, TileLease, TileResult, Welcome,
    WorkerEvent,
};
use farm_proto::version::RENDERER_VERSION;
use farm_tests::farm::{assert_success, Security, TestFarm};
use farm_tests::memory::{peak_resident_bytes, resident_bytes};
use farm_tests::metrics::scrape;
use farm_tests::process::Process;
use farm_tests::rpc::{assert_status, block_on, channel};
use farm_tests::scenes::{quick_scene, reference_png};
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::Stream;
use tonic::codegen::Bytes;
use tonic::{Code, Request, Response, Status, Streaming};

const MIB: u64 = 1 << 20;

// ---------------------------------------------------------------------------------------------------------------
// Case 5: uploads.

/// A scene file whose one mesh is `big.obj`.
const BIG_SCENE: &str = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\nwidth = 16\n\
                         height = 16\nspp = 1\n[[light]]\nposition = [0, 5, 5]\n[[mesh]]\nobj = \"big.obj\"\n";

/// `size` bytes of an OBJ: one triangle, then comment lines.
fn big_obj(size: usize) -> Vec<u8> {
    let mut obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
    let line = [b"#".repeat(63), b"\n".to_vec()].concat();
    while obj.len() + line.len() <= size {
        obj.extend_from_slice(&line);
    }
    obj.resize(size, b'\n');
    obj
}

/// An upload of the big scene declaring an OBJ of `declared` bytes and sending its first `sent` bytes, then
/// (unless it sent them all) keeping the stream open without sending more: a stalled client. The answer
/// arrives on the returned channel.
fn start_upload(
    runtime: &tokio::runtime::Runtime,
    url: &str,
    declared: u64,
    sent: u64,
) -> mpsc::Receiver<Result<SubmitResponse, Status>> {
    let (answer, answered) = mpsc::channel();
    let url = url.to_owned();
    runtime.spawn(async move {
        let obj = Bytes::from(big_obj(declared as usize));
        let files = vec![
            FileEntry { name: "scene.toml".into(), size: BIG_SCENE.len() as u64 },
            FileEntry { name: "big.obj".into(), size: declared },
        ];
        let spec = JobSpec { scene_name: "scene.toml".into(), files, ..JobSpec::default() };
        let (sender, receiver) = tokio::sync::mpsc::channel(4);
        let mut client = FarmClient::new(channel(&url).await);
        let call = tokio::spawn(async move { client.submit(ReceiverStream::new(receiver)).await });
        let chunk = |file, data| SubmitRequest { part: Some(Part::Chunk(FileChunk { file, data })) };
        let _ = sender.send(SubmitRequest { part: Some(Part::Spec(spec)) }).await;
        let _ = sender.send(chunk(0, Bytes::from_static(BIG_SCENE.as_bytes()))).await;
        let mut offset = 0;
        while offset < sent as usize {
            let end = (offset + MIB as usize).min(sent as usize);
            if sender.send(chunk(1, obj.slice(offset..end))).await.is_err() {
                break;
            }
            offset = end;
        }
        if sent < declared {
            // Stalled: the stream stays open, with nothing more on it, until the coordinator answers.
            let outcome = call.await;
            drop(sender);
            let outcome = outcome.unwrap_or_else(|error| Err(Status::unknown(error.to_string())));
            let _ = answer.send(outcome.map(Response::into_inner));
        } else {
            drop(sender);
            let outcome = call.await.unwrap_or_else(|error| Err(Status::unknown(error.to_string())));
            let _ = answer.send(outcome.map(Response::into_inner));
        }
    });
    answered
}

/// Answers that have arrived, of uploads still waited for; removes them.
fn answered(pending: &mut Vec<mpsc::Receiver<Result<SubmitResponse, Status>>>) -> Vec<Result<SubmitResponse, Status>> {
    let mut answers = Vec::new();
    pending.retain(|receiver| match receiver.try_recv() {
        Ok(answer) => {
            answers.push(answer);
            false
        }
        Err(_) => true,
    });
    answers
}

#[test]
fn stalled_uploads_stay_within_the_budget_are_dropped_when_idle_and_others_are_served() {
    let args =
        ["--max-upload-bytes", "33554432", "--upload-budget-bytes", "67108864", "--upload-idle-timeout-ms", "5000"];
    let mut farm = TestFarm::start_with_args("upload-budget", 10_000, &args);
    farm.add_worker(1);
    let runtime = tokio::runtime::Runtime::new().unwrap_or_else(|error| panic!("a runtime: {error}"));
    let rss_before = resident_bytes(farm.coordinator_pid());
    // Six uploads of 30 MiB each that send 28 MiB and stall: the budget (64 MiB) holds two of them.
    let mut pending: Vec<_> = (0..6).map(|_| start_upload(&runtime, &farm.url, 30 * MIB, 28 * MIB)).collect();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut refused = Vec::new();
    while refused.len() < 4 {
        assert!(Instant::now() < deadline, "only {} uploads refused", refused.len());
        refused.extend(answered(&mut pending));
        std::thread::sleep(Duration::from_millis(20));
    }
    for answer in refused {
        assert_status(answer, Code::ResourceExhausted, &["--upload-budget-bytes (67108864)", "31457"]);
    }
    // The two admitted ones have sent their 28 MiB; the coordinator holds them, and no more.
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(pending.len(), 2, "two uploads are held, stalled");
    let (rss_held, peak_held) = (resident_bytes(farm.coordinator_pid()), peak_resident_bytes(farm.coordinator_pid()));
    let grown = peak_held.saturating_sub(rss_before);
    eprintln!("coordinator RSS {rss_before} before, {rss_held} with two stalled uploads held, peak {peak_held}");
    assert!(grown < 110 * MIB, "six stalled uploads of 28 MiB grew the coordinator's peak by {grown} bytes");

    // Meanwhile other clients are served: a small scene fits in what the budget has left, and renders.
    let output = farm.dir.join("meanwhile.png");
    let scene = quick_scene().display().to_string();
    let submitted = farm.farm(&["submit", &scene, "-o", &output.display().to_string()]);
    assert_success(&submitted, "farm submit while stalled uploads hold the budget");
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading the image: {error}"));
    assert!(image == reference_png(Some(quick_scene()), &[]), "the image is farm render's");

    // The stalled uploads are dropped after the idle timeout, and their budget given back.
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut dropped = Vec::new();
    while dropped.len() < 2 {
        assert!(Instant::now() < deadline, "the stalled uploads were not dropped");
        dropped.extend(answered(&mut pending));
        std::thread::sleep(Duration::from_millis(20));
    }
    for answer in dropped {
        assert_status(answer, Code::DeadlineExceeded, &["sent nothing for 5000 ms", "--upload-idle-timeout-ms"]);
    }
    let whole = start_upload(&runtime, &farm.url, 30 * MIB, 30 * MIB);
    let answer = whole.recv_timeout(Duration::from_secs(120)).unwrap_or_else(|_| panic!("no answer to a whole upload"));
    let job = answer.unwrap_or_else(|status| panic!("a whole upload after the stalled ones went: {status}"));
    let listing = farm.wait_for("the whole upload's job to finish", Duration::from_secs(60), |listing| {
        listing.jobs.iter().any(|status| status.job_id == job.job_id && status.state() == JobState::Done)
    });
    let stats = listing.stats.unwrap_or_default();
    assert_eq!((stats.uploads_refused_budget, stats.uploads_idle_dropped), (4, 2), "{stats:?}");
}

/// Peak RSS of a coordinator under six stalled 190 MiB uploads (issue 15's case 5), for the README. Run by
/// hand: `FARM_RSS_COORDINATOR=path/to/farm-coordinator FARM_RSS_ARGS="--upload-budget-bytes 268435456"
/// cargo test -p farm-tests --test bounds_rpc stalled_uploads_peak_rss -- --ignored --nocapture`.
#[test]
#[ignore = "a measurement of about 1.2 GB, run by hand"]
fn stalled_uploads_peak_rss() {
    let binary = std::env::var("FARM_RSS_COORDINATOR")
        .map_or_else(|_| farm_tests::bins::binary("farm-coordinator"), std::path::PathBuf::from);
    let extra = std::env::var("FARM_RSS_ARGS").unwrap_or_default();
    let dir = farm_tests::temp::TempDir::new("stalled-rss");
    let mut command = Command::new(&binary);
    command.args(["--listen", "127.0.0.1:0"]).args(extra.split_whitespace()).stdout(Stdio::piped());
    let mut coordinator = Process::spawn("farm-coordinator", command, &dir.join("coordinator.log"));
    let stdout = coordinator.child_mut().stdout.take().unwrap_or_else(|| panic!("no stdout"));
    let mut line = String::new();
    let _ = std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line);
    let address = line.trim().strip_prefix("farm-coordinator listening on ").unwrap_or_else(|| panic!("{line:?}"));
    let url = format!("http://{address}");
    let runtime = tokio::runtime::Runtime::new().unwrap_or_else(|error| panic!("a runtime: {error}"));
    let before = resident_bytes(coordinator.pid());
    let pending: Vec<_> = (0..6).map(|_| start_upload(&runtime, &url, 190 * MIB, 190 * MIB - 1)).collect();
    std::thread::sleep(Duration::from_secs(20));
    let (now, peak) = (resident_bytes(coordinator.pid()), peak_resident_bytes(coordinator.pid()));
    let refused = pending.iter().filter(|receiver| receiver.try_recv().is_ok()).count();
    println!(
        "{}: RSS {:.0} MB before, {:.0} MB with six stalled 190 MiB uploads, peak {:.0} MB; {refused} refused",
        binary.display(),
        before as f64 / 1e6,
        now as f64 / 1e6,
        peak as f64 / 1e6
    );
}

// ---------------------------------------------------------------------------------------------------------------
// Case 7: leases.

/// A worker of the test's own, speaking the protocol by hand over its own connection.
struct HandWorker {
    /// Its connection.
    client: WorkerClient<tonic::transport::Channel>,
    /// Its event stream, kept open: closing it is leaving.
    _events: Streaming<WorkerEvent>,
    /// Its welcome.
    welcome: Welcome,
}

impl HandWorker {
    /// Joins the coordinator at `url`, resuming `resume` (worker id and session) if given.
    async fn join(url: &str, name: &str, resume: Option<(u64, Bytes)>) -> HandWorker {
        let mut client = WorkerClient::new(channel(url).await);
        let (resume_worker_id, resume_session) = resume.unwrap_or_default();
        let join = JoinRequest {
            renderer_version: RENDERER_VERSION.to_owned(),
            blob_format: farm_proto::blob::BLOB_FORMAT,
            name: name.to_owned(),
            threads: 1,
            resume_worker_id,
            resume_session,
        };
        let mut events = client.join(join).await.unwrap_or_else(|status| panic!("join: {status}")).into_inner();
        let welcome = match events.message().await {
            Ok(Some(WorkerEvent { event: Some(worker_event::Event::Welcome(welcome)) })) => welcome,
            other => panic!("no welcome: {other:?}"),
        };
        HandWorker { client, _events: events, welcome }
    }

    /// Its id and session.
    fn credentials(&self) -> (u64, Bytes) {
        (self.welcome.worker_id, self.welcome.session.clone())
    }

    /// Asks for `want` leases.
    async fn lease(&mut self, want: u32) -> Result<LeaseResponse, Status> {
        let request = LeaseRequest { worker_id: self.welcome.worker_id, want, session: self.welcome.session.clone() };
        self.client.lease(request).await.map(Response::into_inner)
    }

    /// Returns `results`, asking for nothing more.
    async fn complete(&mut self, results: Vec<TileResult>) -> Result<CompleteResponse, Status> {
        let (worker_id, session) = self.credentials();
        let request = CompleteRequest { worker_id, results, session, ..CompleteRequest::default() };
        self.client.complete(request).await.map(Response::into_inner)
    }
}

/// A result of black samples for `lease`.
fn black(lease: &TileLease) -> TileResult {
    let samples = vec![0_u8; (lease.width * lease.height * 3) as usize];
    TileResult {
        job_id: lease.job_id,
        tile: lease.tile,
        attempt: lease.attempt,
        samples: samples.into(),
        rays: 1,
        ..TileResult::default()
    }
}

/// The reference to a lease.
fn lease_ref(lease: &TileLease) -> LeaseRef {
    LeaseRef { job_id: lease.job_id, tile: lease.tile, attempt: lease.attempt }
}

#[test]
fn leases_are_bounded_held_by_their_session_and_taken_back_at_their_age() {
    let args = ["--max-lease-age-ms", "2500", "--tile-size", "4"];
    let mut farm = TestFarm::start_with_args("lease-bounds", 10_000, &args);
    let scene = quick_scene().display().to_string();
    // 160 x 120 in 4 x 4 tiles: 1200 tiles, more than a worker may hold.
    let queued = farm.farm(&["submit", &scene, "--detach", "--width", "160", "--height", "120", "--spp", "1"]);
    assert_success(&queued, "farm submit --detach");
    let url = farm.url.clone();
    // A runtime that outlives the block below: the hand worker's connection stays open (and heartbeating)
    // while a real worker finishes the job.
    let runtime = tokio::runtime::Runtime::new().unwrap_or_else(|error| panic!("a runtime: {error}"));
    let lost = runtime.block_on(async {
        let mut owner = HandWorker::join(&url, "owner", None).await;
        let started = Instant::now();
        let grant = owner.lease(u32::MAX).await.unwrap_or_else(|status| panic!("lease: {status}"));
        let took = started.elapsed();
        assert_eq!(grant.leases.len(), 1024, "a want of 2^32 - 1 is clamped to the 1024 a worker may hold");
        assert!(took < Duration::from_secs(2), "the lease call took {took:?}");
        let more = owner.lease(u32::MAX).await.unwrap_or_else(|status| panic!("lease: {status}"));
        assert!(more.leases.is_empty(), "a worker holding 1024 gets no more: {}", more.leases.len());

        // Another connection, with the owner's worker id but not its session, is refused on every call.
        let (owner_id, session) = owner.credentials();
        let mut thief = WorkerClient::new(channel(&url).await);
        let stolen = black(&grant.leases[0]);
        for presented in [Bytes::new(), Bytes::from(vec![7_u8; 32])] {
            let request = CompleteRequest {
                worker_id: owner_id,
                results: vec![stolen.clone()],
                session: presented.clone(),
                ..CompleteRequest::default()
            };
            let mentions = ["does not carry worker", "session"];
            assert_status(client_complete(&mut thief, request).await, Code::PermissionDenied, &mentions);
            let lease = LeaseRequest { worker_id: owner_id, want: 1, session: presented.clone() };
            assert_status(thief.lease(lease).await, Code::PermissionDenied, &mentions);
            let beat = HeartbeatRequest { worker_id: owner_id, held: Vec::new(), session: presented };
            assert_status(thief.heartbeat(beat).await, Code::PermissionDenied, &mentions);
        }

        // The owner, reconnecting with its session, keeps its id, and its result for a lease it was given counts.
        let mut again = HandWorker::join(&url, "owner", Some((owner_id, session))).await;
        assert_eq!(again.welcome.worker_id, owner_id, "the session survives the reconnect");
        again.complete(vec![black(&grant.leases[0])]).await.unwrap_or_else(|status| panic!("{status}"));

        // Heartbeats renew leases, but not past --max-lease-age-ms: the owner heartbeats and never renders.
        let held: Vec<LeaseRef> =
            again.lease(8).await.unwrap_or_else(|status| panic!("{status}")).leases.iter().map(lease_ref).collect();
        assert_eq!(held.len(), 8);
        let leased = Instant::now();
        let (worker_id, session) = again.credentials();
        let lost = loop {
            let beat = HeartbeatRequest { worker_id, held: held.clone(), session: session.clone() };
            let lost = again.client.heartbeat(beat).await.unwrap_or_else(|status| panic!("{status}")).into_inner().lost;
            if !lost.is_empty() {
                break leased.elapsed();
            }
            assert!(leased.elapsed() < Duration::from_secs(20), "the leases never aged out");
            tokio::time::sleep(Duration::from_millis(200)).await;
        };
        tokio::spawn(async move {
            // The whole worker, event stream included, not just the client the loop uses.
            let mut again = again;
            loop {
                let beat = HeartbeatRequest { worker_id, held: held.clone(), session: session.clone() };
                if let Err(status) = again.client.heartbeat(beat).await {
                    eprintln!("the hand worker's heartbeat failed: {status}");
                    return;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        });
        lost
    });
    assert!(lost >= Duration::from_millis(2000), "leases taken back after {lost:?}, before their age limit");
    let listing = farm.list();
    let stats = listing.stats.unwrap_or_default();
    assert_eq!(stats.tiles_done, 1, "the resumed session's result was taken, the thief's were not: {stats:?}");
    assert_eq!(stats.calls_wrong_session, 6, "{stats:?}");
    assert!(stats.leases_aged_out >= 8, "{stats:?}");
    assert!(farm.coordinator_log().contains("lease reached --max-lease-age-ms"));
    // The farm goes on: a real worker finishes the job while the hand worker stays joined.
    farm.add_worker(1);
    let listing = farm.wait_for("the job to finish", Duration::from_secs(120), |listing| {
        listing.jobs.first().is_some_and(|job| job.state() == JobState::Done)
    });
    assert!(listing.workers.iter().any(|worker| worker.name == "owner"), "the hand worker stayed joined");
    drop(runtime);

    // `farm-worker --prefetch` is bounded.
    let output = farm.worker_command(&["--prefetch", "100000"]).stderr(Stdio::piped()).output();
    let output = output.unwrap_or_else(|error| panic!("running farm-worker: {error}"));
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("--prefetch") && stderr.contains("0..=256"), "{stderr}");
}

/// `Complete` on a raw client.
async fn client_complete(
    client: &mut WorkerClient<tonic::transport::Channel>,
    request: CompleteRequest,
) -> Result<CompleteResponse, Status> {
    client.complete(request).await.map(Response::into_inner)
}

// ---------------------------------------------------------------------------------------------------------------
// Case 10: refused calls.

#[test]
fn refused_calls_are_counted_and_logged_at_most_once_per_interval() {
    let security = Security { token: Some("a-token-for-the-rate-limit-test".into()), tls: None };
    let farm = TestFarm::start_with("refusal-log", 10_000, security, &["--metrics", "127.0.0.1:0"]);
    let url = farm.url.clone();
    // A fresh connection for every 500 calls, as separate clients would make: HTTP/2 (h2's
    // `max_local_error_reset_streams`, 1024) ends a connection with ENHANCE_YOUR_CALM, which the client sees as
    // RESOURCE_EXHAUSTED, once it has reset that many streams, and an answer sent before the request's end
    // (as a refusal can be, on a busy machine) resets its stream.
    let refused = |count: usize| {
        block_on(async {
            let mut client = FarmClient::new(channel(&url).await);
            for call in 0..count {
                if call > 0 && call % 500 == 0 {
                    client = FarmClient::new(channel(&url).await);
                }
                let status =
                    client.list_jobs(ListJobsRequest::default()).await.err().unwrap_or_else(|| panic!("let in"));
                assert_eq!(status.code(), Code::Unauthenticated, "call {call}: {status}");
            }
        });
    };
    let lines = || farm.coordinator_log().matches("call refused: unauthenticated").count();
    refused(3000);
    assert_eq!(farm.list().jobs.len(), 0, "the farm answers its own clients meanwhile");
    let metrics_url = farm.metrics_url.clone().unwrap_or_default();
    assert_eq!(scrape(&metrics_url).get("tilefarm_calls_unauthenticated_total"), Some(&3000.0));
    assert_eq!(lines(), 1, "3000 refusals logged one line: {}", farm.coordinator_log());
    std::thread::sleep(Duration::from_millis(5200));
    refused(1);
    let log = farm.coordinator_log();
    assert_eq!(lines(), 2, "{log}");
    assert!(log.contains("suppressed=2999"), "the next line counts the refusals not logged: {log}");
}

// ---------------------------------------------------------------------------------------------------------------
// Case 14: a scene whose chunks disagree with its declared size.

/// What the test's own coordinator saw.
#[derive(Debug, Default)]
struct Seen {
    /// Joins, counting reconnects.
    joins: AtomicUsize,
    /// Every result returned.
    results: Mutex<Vec<TileResult>>,
}

/// A coordinator of the test's own that leases one tile of `job` and serves its scene with chunks that say the
/// scene is twice the size the job declares.
struct LyingCoordinator {
    /// The job it leases (a real coordinator's, for settings a worker can decode).
    job: JobInfo,
    /// The lease.
    lease: TileLease,
    /// Whether the lease was handed out.
    leased: Arc<Mutex<bool>>,
    /// What it saw.
    seen: Arc<Seen>,
}

type EventStream = Pin<Box<dyn Stream<Item = Result<WorkerEvent, Status>> + Send>>;

#[tonic::async_trait]
impl Worker for LyingCoordinator {
    type JoinStream = EventStream;
    type FetchSceneStream = ReceiverStream<Result<SceneChunk, Status>>;

    async fn join(&self, _request: Request<JoinRequest>) -> Result<Response<EventStream>, Status> {
        self.seen.joins.fetch_add(1, Ordering::Relaxed);
        let welcome = Welcome {
            worker_id: 1,
            lease_timeout_ms: 10_000,
            heartbeat_interval_ms: 2_500,
            coordinator_version: RENDERER_VERSION.to_owned(),
            coordinator_instance: 7,
            session: Bytes::from_static(b"lying"),
        };
        let first = WorkerEvent { event: Some(worker_event::Event::Welcome(welcome)) };
        let events = tokio_stream::StreamExt::chain(tokio_stream::once(Ok(first)), tokio_stream::pending());
        Ok(Response::new(Box::pin(events)))
    }

    async fn fetch_scene(&self, _: Request<FetchSceneRequest>) -> Result<Response<Self::FetchSceneStream>, Status> {
        let (sender, receiver) = tokio::sync::mpsc::channel(1);
        let chunk = SceneChunk { total_size: self.job.scene_size * 2, offset: 0, data: vec![0; 64].into() };
        let _ = sender.send(Ok(chunk)).await;
        Ok(Response::new(ReceiverStream::new(receiver)))
    }

    async fn lease(&self, _: Request<LeaseRequest>) -> Result<Response<LeaseResponse>, Status> {
        let mut leased = self.leased.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if std::mem::replace(&mut *leased, true) {
            return Ok(Response::new(LeaseResponse::default()));
        }
        Ok(Response::new(LeaseResponse { leases: vec![self.lease], jobs: vec![self.job.clone()] }))
    }

    async fn complete(&self, request: Request<CompleteRequest>) -> Result<Response<CompleteResponse>, Status> {
        let results = request.into_inner().results;
        self.seen.results.lock().unwrap_or_else(std::sync::PoisonError::into_inner).extend(results);
        Ok(Response::new(CompleteResponse::default()))
    }

    async fn heartbeat(&self, _: Request<HeartbeatRequest>) -> Result<Response<HeartbeatResponse>, Status> {
        Ok(Response::new(HeartbeatResponse::default()))
    }
}

#[test]
fn a_scene_whose_chunks_disagree_with_its_size_fails_its_job_with_the_reason() {
    let mut farm = TestFarm::start("bad-scene", 10_000);
    let scene = quick_scene().display().to_string();
    let queued = farm.farm(&["submit", &scene, "--detach", "--tile", "16"]);
    assert_success(&queued, "farm submit --detach");
    let url = farm.url.clone();
    // The coordinator's side, through the real RPC: a bad-scene report of a lease the reporter holds fails the
    // job at once with the reason; one from a worker that was not given the lease is refused.
    let (job, lease) = block_on(async {
        let mut holder = HandWorker::join(&url, "holder", None).await;
        let mut other = HandWorker::join(&url, "other", None).await;
        let grant = holder.lease(1).await.unwrap_or_else(|status| panic!("lease: {status}"));
        let lease = grant.leases.first().cloned().unwrap_or_else(|| panic!("no lease"));
        let report = TileResult {
            job_id: lease.job_id,
            tile: lease.tile,
            attempt: lease.attempt,
            error: "the scene as served is bad: a chunk says 2 bytes".into(),
            bad_scene: true,
            ..TileResult::default()
        };
        assert_status(other.complete(vec![report.clone()]).await, Code::FailedPrecondition, &["does not hold"]);
        holder.complete(vec![report]).await.unwrap_or_else(|status| panic!("the report: {status}"));
        (grant.jobs.first().cloned().unwrap_or_else(|| panic!("no job info")), lease)
    });
    let listing = farm.wait_for("the job to fail", Duration::from_secs(10), |listing| {
        listing.jobs.first().is_some_and(|job| job.state() == JobState::Failed)
    });
    let failed = &listing.jobs[0];
    assert!(
        failed.error.contains("the prepared scene is bad") && failed.error.contains("a chunk says 2 bytes"),
        "{}",
        failed.error
    );
    assert_eq!(listing.stats.unwrap_or_default().bad_scenes, 1);
    // The farm goes on: the next job renders.
    farm.add_worker(1);
    let output = farm.dir.join("after.png");
    let submitted = farm.farm(&["submit", &scene, "-o", &output.display().to_string()]);
    assert_success(&submitted, "farm submit after the bad scene");
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading the image: {error}"));
    assert!(image == reference_png(Some(quick_scene()), &[]), "the image is farm render's");

    // The worker's side: a real farm-worker against a coordinator of the test's own that serves chunks
    // disagreeing with the declared size reports the scene as bad, once, and does not reconnect.
    let declared = job.scene_size;
    let seen = Arc::new(Seen::default());
    let lying = LyingCoordinator { job, lease, leased: Arc::default(), seen: Arc::clone(&seen) };
    let runtime = tokio::runtime::Runtime::new().unwrap_or_else(|error| panic!("a runtime: {error}"));
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap_or_else(|error| panic!("binding: {error}"));
    let address = listener.local_addr().unwrap_or_else(|error| panic!("{error}"));
    runtime.spawn(
        tonic::transport::Server::builder()
            .add_service(WorkerServer::new(lying))
            .serve_with_incoming(tonic::transport::server::TcpIncoming::from(listener)),
    );
    let mut command = Command::new(farm_tests::bins::binary("farm-worker"));
    command.args(["--coordinator", &format!("http://{address}"), "--threads", "1"]).env("RUST_LOG", "info");
    let worker = Process::spawn("farm-worker", command, &farm.dir.join("lied-to-worker.log"));
    let deadline = Instant::now() + Duration::from_secs(30);
    let report = loop {
        if let Some(result) = seen.results.lock().unwrap_or_else(std::sync::PoisonError::into_inner).first() {
            break result.clone();
        }
        assert!(Instant::now() < deadline, "no report; joins {:?}: {}", seen.joins, worker.log());
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(report.bad_scene, "{report:?}");
    assert!(report.error.contains("the scene as served is bad"), "{}", report.error);
    let declared = format!("the scene is {declared} bytes, but a chunk says {}", declared * 2);
    assert!(report.error.contains(&declared), "{}", report.error);
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(seen.joins.load(Ordering::Relaxed), 1, "the worker reconnected: {}", worker.log());
}
