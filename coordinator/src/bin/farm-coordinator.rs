//! `farm-coordinator`: the render farm's coordinator. Listens for clients (`farm submit`, ...) and workers
//! (`farm-worker`), prints the address it bound on its first line of stdout, and serves until SIGINT or SIGTERM.
//! Logs go to stderr through `tracing` (`RUST_LOG`, default `info`).

use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use farm_coordinator::config::CoordinatorConfig;
use farm_coordinator::limits::Limits;
use farm_core::scene::{SceneBundle, MAX_TRIANGLES};
use tokio::net::TcpListener;
use tracing_subscriber::EnvFilter;

#[derive(Parser)]
#[command(name = "farm-coordinator", version, about = "tilefarm coordinator: hands out tiles, assembles images")]
struct Cli {
    /// The address to listen on; port 0 picks a free port (the bound address is printed).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: String,
    /// Milliseconds a lease lives without a heartbeat before its tile goes to another worker.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_LEASE_TIMEOUT.as_millis() as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(50..))]
    lease_timeout_ms: u64,
    /// The tile side of jobs that do not choose one.
    #[arg(long, default_value_t = CoordinatorConfig::DEFAULT_TILE_SIZE)]
    #[arg(value_parser = clap::value_parser!(u32).range(1..=i64::from(CoordinatorConfig::MAX_TILE_SIZE)))]
    tile_size: u32,
    /// Prepared scenes kept for later jobs once no job uses them.
    #[arg(long, default_value_t = CoordinatorConfig::default().scene_cache_entries)]
    scene_cache: usize,
    #[command(flatten)]
    limits: LimitFlags,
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
}

impl LimitFlags {
    /// The limits the flags set (every range is checked by clap, and fits a `usize` on 64-bit targets).
    fn limits(&self) -> Limits {
        let size = |value: u64| usize::try_from(value).unwrap_or(usize::MAX);
        Limits {
            max_upload_bytes: self.max_upload_bytes,
            max_triangles: size(self.max_triangles),
            max_pixels: self.max_pixels,
            max_spp: self.max_spp,
            max_depth: self.max_depth,
            max_queued_jobs: size(self.max_queued_jobs),
            max_message_bytes: size(self.max_message_bytes),
        }
    }
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(error) if !error.use_stderr() => error.exit(),
        Err(error) => {
            let rendered = error.render().to_string();
            let first = rendered.lines().next().unwrap_or("bad arguments");
            eprintln!("farm-coordinator: {} (see farm-coordinator --help)", first.trim_start_matches("error: "));
            std::process::exit(2);
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")))
        .with_writer(std::io::stderr)
        // Colours only for a person at a terminal, not in log files.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    if let Err(error) = run(cli) {
        eprintln!("farm-coordinator: {error:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let config = CoordinatorConfig {
        scene_cache_entries: cli.scene_cache,
        default_tile_size: cli.tile_size,
        limits: cli.limits.limits(),
        ..CoordinatorConfig::with_lease_timeout(Duration::from_millis(cli.lease_timeout_ms))
    };
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async {
        let listener =
            TcpListener::bind(&cli.listen).await.with_context(|| format!("listening on {}", cli.listen))?;
        let address = listener.local_addr().context("reading the bound address")?;
        // The first line of stdout, for scripts and tests that listen on port 0.
        println!("farm-coordinator listening on {address}");
        tracing::info!(%address, lease_timeout_ms = cli.lease_timeout_ms, tile_size = cli.tile_size, "coordinator started");
        farm_coordinator::server::run(listener, config, shutdown_signal()).await?;
        tracing::info!("coordinator stopped");
        Ok(())
    })
}

/// Completes on SIGINT or SIGTERM.
async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut terminate = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(signal) => signal,
            Err(error) => {
                tracing::warn!(%error, "cannot listen for SIGTERM; only SIGINT stops the coordinator");
                let _ = interrupt.await;
                return;
            }
        };
        tokio::select! {
            _ = interrupt => {}
            _ = terminate.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = interrupt.await;
}
