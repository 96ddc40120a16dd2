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
//!
//! With `--web-clients N` the coordinator also serves its web monitor (`--web-listen 127.0.0.1:0`, with a token,
//! which every gRPC call then carries too) and N clients read its event stream for the job as the page does:
//! `GET /api/events?job=ID` with `Authorization: Bearer`, HTTP/1.1 over TCP, each on its own thread. Every tile
//! they are told of is timed from the `unix_ms` the coordinator stamped it with when it took the result to the
//! moment its message was read; the median, p99 and largest of those latencies over the measured seconds are
//! printed on a line before the summary. `--web-clients 0` serves the monitor with no client, the baseline the
//! monitor's cost is measured against:
//!
//! ```sh
//! for run in 1 2 3; do for clients in 0 10; do
//!     target/release/examples/farm_capacity --workers 200 --seconds 10 --tile 8 --web-clients $clients
//! done; done
//! ```

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpStream};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};
use bytes::Bytes;
use clap::Parser;
use farm_core::render::default_scene_bundle;
use farm_proto::dial::{Bearer, Dial, Token};
use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::submit_request::Part;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::{
    worker_event, CancelRequest, CompleteRequest, FileChunk, FileEntry, JobSpec, JoinRequest, LeaseRequest,
    SubmitRequest, TileResult,
};
use farm_proto::version::RENDERER_VERSION;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, Endpoint};

/// A channel that carries the token, when the coordinator has one (only with `--web-clients`).
type AuthChannel = InterceptedService<Channel, Bearer>;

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
    /// Serve the coordinator's web monitor and attach this many event-stream clients (0: the monitor, no
    /// client). Without it the coordinator serves no monitor and needs no token.
    #[arg(long)]
    web_clients: Option<usize>,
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
    // The monitor's API needs the token as the page sends it; one made up for this run, passed in the
    // environment (not the command line, which `ps` shows).
    let token = match args.web_clients {
        Some(_) => {
            let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |since| since.as_nanos());
            let token = Token::new(&format!("capacity-{:x}-{nanos:x}", std::process::id()))?;
            command.args(["--web-listen", "127.0.0.1:0"]).env("FARM_TOKEN", token.secret());
            Some(token)
        }
        None => None,
    };
    let mut coordinator = command
        .env("RUST_LOG", "warn,farm_coordinator::store=info")
        .stdout(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {}", bin.display()))?;
    let pid = coordinator.id();
    let mut stdout = BufReader::new(coordinator.stdout.take().context("no stdout")?);
    let mut line = String::new();
    stdout.read_line(&mut line)?;
    let address = line.trim().strip_prefix("farm-coordinator listening on ").context("no address line")?.to_owned();
    let url = format!("http://{address}");
    // The monitor's line follows the gRPC one (there is no metrics line between: no --metrics).
    let web = match &token {
        Some(token) => {
            line.clear();
            stdout.read_line(&mut line)?;
            let web = line
                .trim()
                .strip_prefix("farm-coordinator web monitor on http://")
                .and_then(|rest| rest.strip_suffix('/'))
                .with_context(|| format!("no web monitor line: {line:?}"))?;
            Some(Web { address: web.to_owned(), token: token.clone() })
        }
        None => None,
    };
    let runtime = tokio::runtime::Runtime::new()?;
    let outcome = runtime.block_on(measure(&args, &url, pid, web.as_ref()));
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

/// Where the coordinator's web monitor is, and the token it wants.
struct Web {
    /// `HOST:PORT`.
    address: String,
    /// The farm's token.
    token: Token,
}

async fn measure(args: &Args, url: &str, pid: u32, web: Option<&Web>) -> anyhow::Result<()> {
    // The same endpoint as without a token; the interceptor adds nothing when there is none.
    let bearer = Dial { url: url.to_owned(), token: web.map(|web| web.token.clone()), tls_ca: None }.bearer();
    let channel = |url: String| {
        let bearer = bearer.clone();
        async move {
            let channel = Endpoint::from_shared(url)?.connect().await?;
            Ok::<_, anyhow::Error>(InterceptedService::new(channel, bearer))
        }
    };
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
    // The clients attach before the workers start, each having read its `hello`, so all are listening from
    // the first tile; the latencies are only kept while the CPU is measured.
    let measuring = Arc::new(AtomicBool::new(false));
    let mut streams = Vec::new();
    if let (Some(web), Some(count)) = (web, args.web_clients) {
        for index in 0..count {
            let stream = EventStream::open(&web.address, &web.token, job.job_id)
                .with_context(|| format!("opening event stream {index}"))?;
            streams.push(Listener::start(stream, Arc::clone(&measuring))?);
        }
    }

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
    measuring.store(true, Ordering::Relaxed);
    let (cpu0, self0, done0, calls0, t0) =
        (process_cpu(pid)?, self_cpu(), done.load(Ordering::Relaxed), calls.load(Ordering::Relaxed), Instant::now());
    tokio::time::sleep(Duration::from_secs(args.seconds)).await;
    let (cpu1, self1, done1, calls1, elapsed) =
        (process_cpu(pid)?, self_cpu(), done.load(Ordering::Relaxed), calls.load(Ordering::Relaxed), t0.elapsed());
    measuring.store(false, Ordering::Relaxed);
    stop.store(true, Ordering::Relaxed);
    if starved.load(Ordering::Relaxed) {
        println!("WARNING: the job ran out of tiles during the measurement; use a larger --size");
    }
    if let Some(count) = args.web_clients {
        report_streams(count, streams, done1 - done0)?;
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
    mut client: WorkerClient<AuthChannel>,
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

/// The most bytes of a response head, and of a chunk-size line: the coordinator's are far smaller.
const MAX_HEAD_BYTES: u64 = 16 * 1024;
/// The most bytes of one event (a `tiles` message of 4,096 tiles is about 160 KB).
const MAX_EVENT_BYTES: usize = 16 << 20;

/// One server-sent event.
struct SseEvent {
    /// Its `event:` name (`message` without one).
    name: String,
    /// Its `data:` lines, joined.
    data: String,
    /// When the read that completed it returned, Unix milliseconds.
    received_ms: f64,
}

/// `GET /api/events?job=ID` read over HTTP/1.1 as the page reads it, the chunked body decoded by hand (the
/// coordinator streams it chunked), events split on blank lines.
struct EventStream {
    /// The socket, buffered.
    reader: BufReader<TcpStream>,
    /// Whether the body is chunked (else it runs to the connection's end).
    chunked: bool,
    /// Body bytes read and not yet split into events.
    body: Vec<u8>,
    /// When the latest read returned, Unix milliseconds.
    received_ms: f64,
}

impl EventStream {
    /// Connects, sends the request with the token and reads the answer's head and the `hello` event.
    fn open(address: &str, token: &Token, job: u64) -> anyhow::Result<EventStream> {
        let mut socket = TcpStream::connect(address).with_context(|| format!("connecting to {address}"))?;
        socket.set_nodelay(true)?;
        write!(
            socket,
            "GET /api/events?job={job} HTTP/1.1\r\nHost: {address}\r\nAuthorization: Bearer {}\r\nAccept: \
             text/event-stream\r\n\r\n",
            token.secret()
        )?;
        let mut reader = BufReader::with_capacity(64 * 1024, socket);
        let mut head = Vec::new();
        loop {
            let mut line = Vec::new();
            (&mut reader).take(MAX_HEAD_BYTES).read_until(b'\n', &mut line)?;
            if !line.ends_with(b"\n") {
                bail!("the response head ended early or is too long");
            }
            let line = String::from_utf8_lossy(&line).trim_end().to_owned();
            if line.is_empty() {
                break;
            }
            head.push(line);
            if head.len() > 100 {
                bail!("the response head has over 100 lines");
            }
        }
        let status = head.first().context("no status line")?;
        if status.split_whitespace().nth(1) != Some("200") {
            bail!("the event stream was refused: {status}");
        }
        let header = |name: &str| {
            head.iter().skip(1).find_map(|line| {
                let (key, value) = line.split_once(':')?;
                key.trim().eq_ignore_ascii_case(name).then(|| value.trim().to_ascii_lowercase())
            })
        };
        if !header("content-type").is_some_and(|value| value.starts_with("text/event-stream")) {
            bail!("not an event stream: {head:?}");
        }
        let chunked = header("transfer-encoding").is_some_and(|value| value.contains("chunked"));
        let mut stream = EventStream { reader, chunked, body: Vec::new(), received_ms: 0.0 };
        match stream.next()? {
            Some(event) if event.name == "hello" => Ok(stream),
            Some(event) => bail!("the first event is {:?}, not hello", event.name),
            None => bail!("the event stream ended before its hello"),
        }
    }

    /// The next event (comments skipped), or `None` when the stream ended.
    fn next(&mut self) -> anyhow::Result<Option<SseEvent>> {
        loop {
            if let Some(end) = self.body.windows(2).position(|pair| pair == b"\n\n") {
                let block: Vec<u8> = self.body.drain(..end + 2).collect();
                let block = std::str::from_utf8(&block).context("an event that is not UTF-8")?;
                if block.starts_with(':') {
                    continue;
                }
                let (mut name, mut data) = ("message".to_owned(), String::new());
                for line in block.lines() {
                    if let Some(value) = line.strip_prefix("event:") {
                        name = value.trim().to_owned();
                    } else if let Some(value) = line.strip_prefix("data:") {
                        data.push_str(value.trim());
                    }
                }
                return Ok(Some(SseEvent { name, data, received_ms: self.received_ms }));
            }
            if self.body.len() > MAX_EVENT_BYTES {
                bail!("an event of over {MAX_EVENT_BYTES} bytes");
            }
            if !self.fill()? {
                return Ok(None);
            }
        }
    }

    /// Reads more of the body; `false` at its end.
    fn fill(&mut self) -> anyhow::Result<bool> {
        if !self.chunked {
            let mut buffer = [0u8; 64 * 1024];
            let read = self.reader.read(&mut buffer)?;
            self.received_ms = unix_ms();
            self.body.extend_from_slice(&buffer[..read]);
            return Ok(read > 0);
        }
        let mut line = Vec::new();
        (&mut self.reader).take(MAX_HEAD_BYTES).read_until(b'\n', &mut line)?;
        if line.is_empty() {
            return Ok(false);
        }
        let text = std::str::from_utf8(&line).context("a chunk size that is not text")?;
        let hex = text.split(';').next().unwrap_or_default().trim();
        let size = usize::from_str_radix(hex, 16).with_context(|| format!("a bad chunk size {text:?}"))?;
        if size == 0 {
            return Ok(false);
        }
        if size > MAX_EVENT_BYTES {
            bail!("a chunk of {size} bytes");
        }
        let start = self.body.len();
        self.body.resize(start + size, 0);
        self.reader.read_exact(&mut self.body[start..])?;
        self.received_ms = unix_ms();
        let mut end = [0u8; 2];
        self.reader.read_exact(&mut end)?;
        if &end != b"\r\n" {
            bail!("a chunk not ended by CRLF");
        }
        Ok(true)
    }
}

/// Now as Unix milliseconds, the clock the coordinator stamps tiles with.
fn unix_ms() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |since| since.as_secs_f64() * 1e3)
}

/// What one event-stream client heard.
#[derive(Default)]
struct Heard {
    /// The latency of each tile named while measuring, milliseconds.
    latencies_ms: Vec<f64>,
    /// `tiles` messages read while measuring.
    messages: u64,
    /// `lagged` messages read at all.
    lagged: u64,
    /// Why the stream ended, if it did.
    ended: Option<String>,
}

/// An event-stream client on its own thread (so the simulated workers' runtime never delays its reads).
struct Listener {
    /// A handle on its socket, to end it.
    socket: TcpStream,
    /// What it heard so far.
    heard: Arc<Mutex<Heard>>,
    /// Its thread.
    thread: std::thread::JoinHandle<()>,
}

impl Listener {
    /// Reads `stream` on a new thread, keeping latencies while `measuring` is set.
    fn start(mut stream: EventStream, measuring: Arc<AtomicBool>) -> anyhow::Result<Listener> {
        let socket = stream.reader.get_ref().try_clone()?;
        let heard = Arc::new(Mutex::new(Heard::default()));
        let shared = Arc::clone(&heard);
        let thread = std::thread::spawn(move || {
            let ended = loop {
                let event = match stream.next() {
                    Ok(Some(event)) => event,
                    Ok(None) => break "the stream ended".to_owned(),
                    Err(error) => break format!("{error:#}"),
                };
                let mut heard = shared.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                match event.name.as_str() {
                    "tiles" if measuring.load(Ordering::Relaxed) => {
                        let latencies = match tile_latencies(&event) {
                            Ok(latencies) => latencies,
                            Err(error) => break format!("{error:#}"),
                        };
                        heard.latencies_ms.extend(latencies);
                        heard.messages += 1;
                    }
                    "lagged" => heard.lagged += 1,
                    _ => {}
                }
            };
            shared.lock().unwrap_or_else(std::sync::PoisonError::into_inner).ended = Some(ended);
        });
        Ok(Listener { socket, heard, thread })
    }
}

/// Each tile's latency in a `tiles` message: from its `unix_ms` to the message's receipt.
fn tile_latencies(event: &SseEvent) -> anyhow::Result<Vec<f64>> {
    let data: serde_json::Value = serde_json::from_str(&event.data).context("a tiles message that is not JSON")?;
    let tiles = data.get("tiles").and_then(serde_json::Value::as_array).context("a tiles message without tiles")?;
    tiles
        .iter()
        .map(|tile| {
            let unix_ms = tile.get(2).and_then(serde_json::Value::as_f64).context("a tile without its unix_ms")?;
            Ok(event.received_ms - unix_ms)
        })
        .collect()
}

/// Prints what the clients heard over the measurement (warning of any that ended or lagged), then ends them.
fn report_streams(count: usize, listeners: Vec<Listener>, accepted: u64) -> anyhow::Result<()> {
    let mut latencies = Vec::new();
    let (mut messages, mut lagged) = (0, 0);
    let mut ended = Vec::new();
    for (index, listener) in listeners.iter().enumerate() {
        let mut heard = listener.heard.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        latencies.append(&mut heard.latencies_ms);
        messages += heard.messages;
        lagged += heard.lagged;
        if let Some(reason) = &heard.ended {
            ended.push(format!("event stream {index}: {reason}"));
        }
    }
    for listener in listeners {
        let _ = listener.socket.shutdown(Shutdown::Both);
        let _ = listener.thread.join();
    }
    if count == 0 {
        println!("web monitor on, no event-stream client");
        return Ok(());
    }
    for reason in &ended {
        println!("WARNING: {reason} during the run: fewer clients than asked were listening");
    }
    if lagged > 0 {
        println!("WARNING: {lagged} lagged messages: the streams skipped tiles");
    }
    latencies.sort_by(f64::total_cmp);
    let at =
        |fraction: f64| latencies.get(((latencies.len() as f64 * fraction) as usize).min(latencies.len().max(1) - 1));
    let (Some(median), Some(p99), Some(max)) = (at(0.5), at(0.99), latencies.last()) else {
        bail!("the {count} event streams named no tile while measuring");
    };
    println!(
        "{count} event streams: {:.3} of the accepted tiles named per stream, {:.0} tiles a message; latency from \
         the coordinator taking a tile to its message read: median {median:.2} ms, p99 {p99:.2} ms, max {max:.2} ms",
        latencies.len() as f64 / count as f64 / accepted.max(1) as f64,
        latencies.len() as f64 / messages.max(1) as f64,
    );
    Ok(())
}
