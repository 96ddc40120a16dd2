//! Coordinator capacity: many simulated workers in this process against a real `farm-coordinator` process over
//! loopback. Each simulated worker has its own connection, joins, keeps `--prefetch` leases and answers every
//! lease at once with a result of the right size (all zeros: no rendering), so the coordinator's own cost per
//! tile is all that is measured. Prints tiles handed out and accepted per second, and the CPU time per tile of
//! the coordinator (from /proc) and of this process.
//!
//! ```sh
//! cargo build --release -p farm-coordinator --bins --examples
//! target/release/examples/farm_capacity --workers 200 --seconds 10 --tile 8
//! target/release/examples/farm_capacity --workers 200 --seconds 10 --tile 8 --data-dir /tmp/capacity-store
//! ```
//!
//! With `--data-dir` the coordinator commits every accepted tile to its SQLite store before answering; it is
//! stopped with SIGTERM at the end, and its last log line gives the transactions and changes it committed.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use bytes::Bytes;
use clap::Parser;
use farm_core::render::default_scene_bundle;
use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::submit_request::Part;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::{
    worker_event, CancelRequest, CompleteRequest, FileChunk, FileEntry, JobSpec, JoinRequest, LeaseRequest,
    SubmitRequest, TileResult,
};
use farm_proto::version::RENDERER_VERSION;
use tonic::transport::{Channel, Endpoint};

#[derive(Parser)]
struct Args {
    /// Simulated workers, each with its own connection.
    #[arg(long, default_value_t = 200)]
    workers: usize,
    /// Seconds measured (after two seconds of warm-up).
    #[arg(long, default_value_t = 10)]
    seconds: u64,
    /// Tile side of the job.
    #[arg(long, default_value_t = 8)]
    tile: u32,
    /// Leases each simulated worker holds, and so results per call.
    #[arg(long, default_value_t = 4)]
    prefetch: u32,
    /// Image side: enough tiles that the job outlasts the measurement.
    #[arg(long, default_value_t = 16384)]
    size: u32,
    /// Passed to the coordinator: keep its state in a store there (emptied first).
    #[arg(long)]
    data_dir: Option<std::path::PathBuf>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let exe = std::env::current_exe()?;
    let bin = exe.parent().and_then(|dir| dir.parent()).context("locating target/<profile>")?.join("farm-coordinator");
    let mut command = Command::new(&bin);
    // The job must outlast the measurement, which can take an image beyond the default --max-pixels.
    let pixels = u64::from(args.size) * u64::from(args.size);
    command.args(["--listen", "127.0.0.1:0", "--lease-timeout-ms", "60000", "--max-pixels", &pixels.to_string()]);
    if let Some(dir) = &args.data_dir {
        let _ = std::fs::remove_dir_all(dir);
        command.arg("--data-dir").arg(dir);
    }
    let mut coordinator = command
        .env("RUST_LOG", "warn,farm_coordinator::store=info")
        .stdout(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {}", bin.display()))?;
    let pid = coordinator.id();
    let mut line = String::new();
    BufReader::new(coordinator.stdout.take().context("no stdout")?).read_line(&mut line)?;
    let address = line.trim().strip_prefix("farm-coordinator listening on ").context("no address line")?.to_owned();
    let url = format!("http://{address}");
    let runtime = tokio::runtime::Runtime::new()?;
    let outcome = runtime.block_on(measure(&args, &url, pid));
    // SIGTERM: a coordinator with a store commits what it has and logs its commit counts.
    // SAFETY: kill(2) on our own child, not yet reaped.
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    let deadline = Instant::now() + Duration::from_secs(20);
    while coordinator.try_wait()?.is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = coordinator.kill();
    let _ = coordinator.wait();
    outcome
}

async fn measure(args: &Args, url: &str, pid: u32) -> anyhow::Result<()> {
    let channel = |url: String| async move { Endpoint::from_shared(url)?.connect().await };
    let mut client = FarmClient::new(channel(url.to_owned()).await?);
    let bundle = default_scene_bundle()?;
    let spec = JobSpec {
        scene_name: bundle.scene_name.clone(),
        files: bundle
            .files
            .iter()
            .map(|(name, bytes)| FileEntry { name: name.clone(), size: bytes.len() as u64 })
            .collect(),
        width: Some(args.size),
        height: Some(args.size),
        spp: Some(1),
        tile_size: args.tile,
        ..JobSpec::default()
    };
    let mut messages = vec![SubmitRequest { part: Some(Part::Spec(spec)) }];
    for (index, (_, bytes)) in bundle.files.into_iter().enumerate() {
        messages.push(SubmitRequest { part: Some(Part::Chunk(FileChunk { file: index as u32, data: bytes.into() })) });
    }
    let job = client.submit(tokio_stream::iter(messages)).await?.into_inner();
    let tiles = job.status.map_or(0, |status| status.tiles_total);
    println!("job {}: {tiles} tiles of {} px", job.job_id, args.tile);

    let done = Arc::new(AtomicU64::new(0));
    let calls = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    // Set when a simulated worker found no work: the job ran out, and the figures would be wrong.
    let starved = Arc::new(AtomicBool::new(false));
    let samples = Bytes::from(vec![0u8; (args.tile * args.tile * 3) as usize]);
    let mut tasks = Vec::new();
    for index in 0..args.workers {
        let worker = WorkerClient::new(channel(url.to_owned()).await?);
        let counters = Counters {
            done: Arc::clone(&done),
            calls: Arc::clone(&calls),
            stop: Arc::clone(&stop),
            starved: Arc::clone(&starved),
        };
        let (prefetch, samples) = (args.prefetch, samples.clone());
        tasks.push(tokio::spawn(async move { simulate(worker, index, prefetch, samples, counters).await }));
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    starved.store(false, Ordering::Relaxed);
    let (cpu0, self0, done0, calls0, t0) =
        (process_cpu(pid)?, self_cpu(), done.load(Ordering::Relaxed), calls.load(Ordering::Relaxed), Instant::now());
    tokio::time::sleep(Duration::from_secs(args.seconds)).await;
    let (cpu1, self1, done1, calls1, elapsed) =
        (process_cpu(pid)?, self_cpu(), done.load(Ordering::Relaxed), calls.load(Ordering::Relaxed), t0.elapsed());
    stop.store(true, Ordering::Relaxed);
    if starved.load(Ordering::Relaxed) {
        println!("WARNING: the job ran out of tiles during the measurement; use a larger --size");
    }
    let accepted = (done1 - done0) as f64;
    let seconds = elapsed.as_secs_f64();
    println!(
        "{} simulated workers, prefetch {}, tile {} px: {:.0} tiles/s accepted ({:.0} calls/s); coordinator CPU \
         {:.1} us/tile ({:.2} cores), simulators' CPU {:.1} us/tile",
        args.workers,
        args.prefetch,
        args.tile,
        accepted / seconds,
        (calls1 - calls0) as f64 / seconds,
        (cpu1 - cpu0) / accepted * 1e6,
        (cpu1 - cpu0) / seconds,
        (self1 - self0) / accepted * 1e6,
    );
    let _ = client.cancel(CancelRequest { job_id: job.job_id, coordinator_instance: job.coordinator_instance }).await;
    // A simulated worker that failed (a refused join, a refused result) would otherwise only lower the
    // figures: each failure is reported, and none may go unnoticed.
    let mut failures = Vec::new();
    for (index, task) in tasks.into_iter().enumerate() {
        if !task.is_finished() {
            task.abort();
            continue;
        }
        match task.await {
            Ok(Ok(())) => {}
            Ok(Err(error)) => failures.push(format!("simulated worker {index}: {error:#}")),
            Err(error) => failures.push(format!("simulated worker {index}: {error}")),
        }
    }
    if let Some(first) = failures.first() {
        bail!("{} of {} simulated workers failed; the first: {first}", failures.len(), args.workers);
    }
    Ok(())
}

/// What the simulated workers count, shared.
struct Counters {
    /// Results sent and accepted.
    done: Arc<AtomicU64>,
    /// Complete calls made.
    calls: Arc<AtomicU64>,
    /// Set to end the simulation.
    stop: Arc<AtomicBool>,
    /// Set when a worker got no lease.
    starved: Arc<AtomicBool>,
}

/// One simulated worker: join, then answer every lease at once until told to stop.
async fn simulate(
    mut client: WorkerClient<Channel>,
    index: usize,
    prefetch: u32,
    samples: Bytes,
    counters: Counters,
) -> anyhow::Result<()> {
    let Counters { done, calls, stop, starved } = counters;
    let join = JoinRequest {
        renderer_version: RENDERER_VERSION.to_owned(),
        blob_format: farm_proto::blob::BLOB_FORMAT,
        name: format!("sim-{index}"),
        threads: 1,
        ..JoinRequest::default()
    };
    // The stream must stay open: closing it is leaving.
    let mut events = client.join(join).await.context("joining")?.into_inner();
    let (worker_id, session) = match events.message().await.context("the welcome")? {
        Some(farm_proto::pb::WorkerEvent { event: Some(worker_event::Event::Welcome(welcome)) }) => {
            (welcome.worker_id, welcome.session)
        }
        _ => bail!("no welcome"),
    };
    let lease = LeaseRequest { worker_id, want: prefetch, session: session.clone() };
    let mut leases = client.lease(lease.clone()).await.context("leasing")?.into_inner().leases;
    while !stop.load(Ordering::Relaxed) {
        let results: Vec<TileResult> = leases
            .iter()
            .map(|lease| TileResult {
                job_id: lease.job_id,
                tile: lease.tile,
                attempt: lease.attempt,
                samples: samples.slice(..(lease.width * lease.height * 3) as usize),
                ..TileResult::default()
            })
            .collect();
        let count = results.len() as u64;
        let response = client
            .complete(CompleteRequest {
                worker_id,
                results,
                want: prefetch,
                released: Vec::new(),
                session: session.clone(),
            })
            .await
            .context("returning results")?
            .into_inner();
        done.fetch_add(count, Ordering::Relaxed);
        calls.fetch_add(1, Ordering::Relaxed);
        leases = response.next.unwrap_or_default().leases;
        if leases.is_empty() {
            starved.store(true, Ordering::Relaxed);
            tokio::time::sleep(Duration::from_millis(10)).await;
            leases = client.lease(lease.clone()).await.context("leasing")?.into_inner().leases;
        }
    }
    drop(events);
    Ok(())
}

/// A process's user and system CPU seconds, from /proc/PID/stat.
fn process_cpu(pid: u32) -> anyhow::Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    let fields: Vec<&str> = stat.rsplit_once(')').context("malformed stat")?.1.split_whitespace().collect();
    // After the command name: state is field 3, utime 14 and stime 15 (1-based) of the whole line.
    let ticks: f64 =
        fields.get(11..13).context("short stat")?.iter().filter_map(|field| field.parse::<f64>().ok()).sum();
    // SAFETY: sysconf has no preconditions.
    let per_second = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Ok(ticks / per_second)
}

/// This process's CPU seconds.
fn self_cpu() -> f64 {
    // SAFETY: getrusage writes into the struct we pass.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let seconds = |time: libc::timeval| time.tv_sec as f64 + time.tv_usec as f64 / 1e6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}
