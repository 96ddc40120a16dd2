//! `farm-coordinator`: the render farm's coordinator. Listens for clients (`farm submit`, ...) and workers
//! (`farm-worker`), prints the address it bound on its first line of stdout (then the metrics address with
//! `--metrics`, and the web monitor's with `--web-listen`), and serves until SIGINT or SIGTERM. Logs go to stderr through `tracing`
//! (`RUST_LOG`, default `info`). `farm-coordinator healthcheck [URL]` probes a running one.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::{Args, Parser, Subcommand};
use farm_coordinator::{CoordinatorConfig, Limits, ServeOptions};
use farm_core::scene::{SceneBundle, MAX_TRIANGLES};
use farm_proto::dial::Dial;
use farm_startup::flags::read_pem;
use farm_startup::{shutdown_signal, TokenArgs};
use tokio::net::TcpListener;
use tonic::transport::Identity;

#[derive(Parser)]
#[command(name = "farm-coordinator", version, about = "tilefarm coordinator: hands out tiles, assembles images")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The address to listen on; port 0 picks a free port (the bound address is printed).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: String,
    /// Milliseconds a lease lives without a heartbeat before its tile goes to another worker.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_LEASE_TIMEOUT.as_millis() as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(50..))]
    lease_timeout_ms: u64,
    /// Milliseconds after which a lease goes back to the queue even though its worker heartbeats (a hung
    /// render thread); far above the longest legitimate tile.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_MAX_LEASE_AGE.as_millis() as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(100..))]
    max_lease_age_ms: u64,
    /// The tile side of jobs that do not choose one.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_TILE_SIZE)]
    #[arg(value_parser = clap::value_parser!(u32).range(1..=i64::from(Limits::MAX_TILE_SIZE)))]
    tile_size: u32,
    /// Prepared scenes kept for later jobs once no job uses them.
    #[arg(long, default_value_t = CoordinatorConfig::default().scene_cache_entries)]
    scene_cache: usize,
    /// Keep jobs, scenes, finished tiles and results in DIR/farm.sqlite, and resume unfinished jobs on start.
    #[arg(long, env = "FARM_DATA_DIR")]
    data_dir: Option<std::path::PathBuf>,
    /// Finished jobs whose image file stays in memory (older ones are read from --data-dir, or expire).
    #[arg(long, default_value_t = CoordinatorConfig::default().keep_results as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    keep_results: u64,
    /// Finished jobs kept (in memory, and in --data-dir with their image files); the oldest beyond it are
    /// forgotten as new jobs come in, as `farm delete` forgets one.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_KEEP_JOBS as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=1 << 24))]
    keep_jobs: u64,
    /// Bytes the job store's data may take in --data-dir before new submissions are refused.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_MAX_DATA_BYTES)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    max_data_bytes: u64,
    /// Bytes of image buffers all jobs together hold in memory (0: every film on disk); a job whose film does
    /// not fit in what is left keeps its finished tiles in a spill file, and an encode waits for room.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_MAX_FILM_BYTES)]
    max_film_bytes: u64,
    /// Where films beyond --max-film-bytes spill [default: DATA_DIR/films, or the system's temporary directory].
    #[arg(long, value_name = "DIR")]
    film_spill_dir: Option<std::path::PathBuf>,
    #[command(flatten)]
    security: SecurityArgs,
    /// Serve Prometheus metrics at http://ADDR/metrics (port 0 picks one; the address is printed).
    #[arg(long, value_name = "ADDR")]
    metrics: Option<String>,
    /// Serve the web monitor at http://ADDR/ (https with --tls-cert; port 0 picks one; the address is printed
    /// after the metrics'). Its API needs the farm's token, as the gRPC services do.
    #[arg(long, value_name = "ADDR")]
    web_listen: Option<String>,
    #[command(flatten)]
    limits: LimitFlags,
}

/// Who may call, and over what.
#[derive(Args)]
struct SecurityArgs {
    // The token every call of clients and workers must carry (its two flags, shared with `farm` and the worker).
    #[command(flatten)]
    token: TokenArgs,
    /// Allow listening on a non-loopback address without a token: anyone who reaches it may submit and join.
    #[arg(long)]
    insecure: bool,
    /// Serve TLS with this certificate chain (PEM); needs --tls-key.
    #[arg(long, value_name = "PEM", requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM); needs --tls-cert.
    #[arg(long, value_name = "PEM", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Exits 0 if the coordinator at URL answers the standard health check SERVING, else 1 with one line.
    Healthcheck {
        /// The coordinator's URL.
        #[arg(default_value = "http://127.0.0.1:50051")]
        url: String,
        /// The CA certificate (PEM) of an https coordinator.
        #[arg(long, value_name = "PEM", env = farm_proto::dial::TLS_CA_ENV)]
        tls_ca: Option<PathBuf>,
    },
}

/// The `--max-*` flags: what one request may make the coordinator hold or do (see README, "Limits and bad input").
#[derive(clap::Args)]
struct LimitFlags {
    /// The most bytes one scene upload may declare, all its files together.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_UPLOAD_BYTES)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=SceneBundle::MAX_TOTAL_BYTES))]
    max_upload_bytes: u64,
    /// The most triangles a scene may have.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_TRIANGLES as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=MAX_TRIANGLES as u64))]
    max_triangles: u64,
    /// The most pixels (width x height) a job's image may have.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_PIXELS, value_parser = clap::value_parser!(u64).range(1..))]
    max_pixels: u64,
    /// The most samples per pixel a job may ask for.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_SPP, value_parser = clap::value_parser!(u32).range(1..))]
    max_spp: u32,
    /// The deepest reflection and refraction a job may ask for.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_DEPTH)]
    max_depth: u32,
    /// The most unfinished jobs (queued, running, encoding) at once.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_QUEUED_JOBS as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=1 << 20))]
    max_queued_jobs: u64,
    /// The largest gRPC message the coordinator decodes or encodes, in bytes.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_MESSAGE_BYTES as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(Limits::MIN_MESSAGE_BYTES as u64..=1 << 30))]
    max_message_bytes: u64,
    /// The most point lights a scene may have.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_LIGHTS as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(0..=1 << 20))]
    max_lights: u64,
    /// The most beams one scene's caustic pass may trace.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_CAUSTIC_BEAMS)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    max_caustic_beams: u64,
    /// The most caustic triangles one scene's caustic pass may make.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_CAUSTIC_TRIANGLES)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    max_caustic_triangles: u64,
    /// The largest prepared scene (what every worker downloads), in bytes.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_SCENE_BLOB_BYTES)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    max_scene_blob_bytes: u64,
    /// The longest one scene may take to load and prepare, in seconds.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_PREPARE.as_secs())]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=86_400))]
    max_prepare_seconds: u64,
    /// The most scenes prepared at once; a new scene beyond them is refused until one is done.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_PREPARATIONS as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=64))]
    max_preparations: u64,
    /// The longest job label, in bytes.
    #[arg(long, default_value_t = Limits::DEFAULT_MAX_LABEL_BYTES as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..=1 << 16))]
    max_label_bytes: u64,
    /// The most bytes all uploads in progress may declare together (at least --max-upload-bytes).
    #[arg(long, default_value_t = Limits::DEFAULT_UPLOAD_BUDGET_BYTES)]
    #[arg(value_parser = clap::value_parser!(u64).range(1..))]
    upload_budget_bytes: u64,
    /// Milliseconds an upload may send nothing before it is dropped and its bytes freed.
    #[arg(long, default_value_t = Limits::DEFAULT_UPLOAD_IDLE_TIMEOUT.as_millis() as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(100..))]
    upload_idle_timeout_ms: u64,
}

impl LimitFlags {
    /// The limits the flags set (every range is checked by clap, and fits a `usize` on 64-bit targets); refused
    /// when the upload budget could not hold one upload of the largest size allowed.
    fn limits(&self) -> anyhow::Result<Limits> {
        if self.upload_budget_bytes < self.max_upload_bytes {
            bail!(
                "--upload-budget-bytes ({}) is less than --max-upload-bytes ({}): an upload of the largest size \
                 allowed could never start",
                self.upload_budget_bytes,
                self.max_upload_bytes
            );
        }
        let size = |value: u64| usize::try_from(value).unwrap_or(usize::MAX);
        Ok(Limits {
            max_upload_bytes: self.max_upload_bytes,
            max_triangles: size(self.max_triangles),
            max_pixels: self.max_pixels,
            max_spp: self.max_spp,
            max_depth: self.max_depth,
            max_queued_jobs: size(self.max_queued_jobs),
            max_message_bytes: size(self.max_message_bytes),
            max_lights: size(self.max_lights),
            max_caustic_beams: self.max_caustic_beams,
            max_caustic_triangles: self.max_caustic_triangles,
            max_scene_blob_bytes: self.max_scene_blob_bytes,
            max_prepare: Duration::from_secs(self.max_prepare_seconds),
            max_preparations: size(self.max_preparations),
            max_label_bytes: size(self.max_label_bytes),
            upload_budget_bytes: self.upload_budget_bytes,
            upload_idle_timeout: Duration::from_millis(self.upload_idle_timeout_ms),
        })
    }
}

fn main() {
    let cli: Cli = farm_startup::parse("farm-coordinator");
    if let Some(Command::Healthcheck { url, tls_ca }) = cli.command {
        std::process::exit(farm_startup::healthcheck("farm-coordinator", || {
            let tls_ca = tls_ca.as_deref().map(|path| read_pem(path, "--tls-ca")).transpose()?;
            Ok(Dial { url, token: None, tls_ca })
        }));
    }
    farm_startup::init_logging();
    farm_startup::exit_on_error("farm-coordinator", run(cli));
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let config = CoordinatorConfig {
        scene_cache_entries: cli.scene_cache,
        default_tile_size: cli.tile_size,
        data_dir: cli.data_dir.clone(),
        keep_results: cli.keep_results as usize,
        keep_jobs: cli.keep_jobs as usize,
        max_data_bytes: cli.max_data_bytes,
        max_film_bytes: cli.max_film_bytes,
        film_spill_dir: cli.film_spill_dir.clone(),
        limits: cli.limits.limits()?,
        max_lease_age: Duration::from_millis(cli.max_lease_age_ms),
        ..CoordinatorConfig::with_lease_timeout(Duration::from_millis(cli.lease_timeout_ms))
    };
    let security = &cli.security;
    let token = security.token.resolve()?;
    let pems = match (&security.tls_cert, &security.tls_key) {
        (Some(cert), Some(key)) => Some((read_pem(cert, "--tls-cert")?, read_pem(key, "--tls-key")?)),
        _ => None,
    };
    let tls = pems.clone().map(|(cert, key)| Identity::from_pem(cert, key));
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async {
        let listener = TcpListener::bind(&cli.listen).await.with_context(|| format!("listening on {}", cli.listen))?;
        let address = listener.local_addr().context("reading the bound address")?;
        if token.is_none() && !address.ip().is_loopback() && !security.insecure {
            bail!(
                "refusing to listen on {address} without a token: anyone who reaches it could submit jobs and join \
                 as a worker; set --token, --token-file or FARM_TOKEN (or pass --insecure on a trusted network)"
            );
        }
        let metrics = match &cli.metrics {
            Some(metrics) => {
                Some(TcpListener::bind(metrics).await.with_context(|| format!("listening for metrics on {metrics}"))?)
            }
            None => None,
        };
        let metrics_address = metrics.as_ref().map(TcpListener::local_addr).transpose()?;
        let web = match &cli.web_listen {
            Some(web) => {
                let listener =
                    TcpListener::bind(web).await.with_context(|| format!("listening for the web monitor on {web}"))?;
                let web_address = listener.local_addr().context("reading the web monitor's address")?;
                // The same rule as the gRPC port's: the API can cancel and delete jobs.
                if token.is_none() && !web_address.ip().is_loopback() && !security.insecure {
                    bail!(
                        "refusing to serve the web monitor on {web_address} without a token: anyone who reaches it \
                         could cancel and delete jobs; set --token, --token-file or FARM_TOKEN (or pass --insecure)"
                    );
                }
                Some(farm_coordinator::WebOptions { listener, tls: pems.clone() })
            }
            None => None,
        };
        let web_url = web
            .as_ref()
            .map(|web| {
                web.listener.local_addr().map(|address| (address, if pems.is_some() { "https" } else { "http" }))
            })
            .transpose()?;
        let (lease_timeout_ms, tile_size) = (cli.lease_timeout_ms, cli.tile_size);
        let (has_token, has_tls, durable) = (token.is_some(), tls.is_some(), cli.data_dir.is_some());
        // Said once the store, the stored jobs, TLS and the ports are all ready, never before.
        let on_ready = Box::new(move || {
            // The first line of stdout, for scripts and tests that listen on port 0; the metrics address second.
            println!("farm-coordinator listening on {address}");
            if let Some(metrics_address) = metrics_address {
                println!("farm-coordinator metrics on http://{metrics_address}/metrics");
            }
            if let Some((web_address, scheme)) = web_url {
                println!("farm-coordinator web monitor on {scheme}://{web_address}/");
            }
            tracing::info!(
                %address,
                lease_timeout_ms,
                tile_size,
                token = has_token,
                tls = has_tls,
                metrics = ?metrics_address,
                jobs_survive_restart = durable,
                "coordinator started"
            );
        });
        let options = ServeOptions { token, tls, metrics, web, on_ready: Some(on_ready) };
        farm_coordinator::run(listener, config, options, shutdown_signal()).await?;
        tracing::info!("coordinator stopped");
        Ok(())
    })
}
