//! `farm-worker`: renders tiles for a coordinator until SIGINT or SIGTERM, then stops gracefully and exits 0.
//! Logs go to stderr through `tracing` (`RUST_LOG`, default `info`). `farm-worker healthcheck [URL]` probes
//! a running worker's `--health-listen` service.

use anyhow::Context;
use clap::{Parser, Subcommand};
use farm_proto::dial::Dial;
use farm_startup::CoordinatorArgs;
use farm_worker::WorkerConfig;
use tokio::net::TcpListener;
use tokio::sync::watch;

#[derive(Parser)]
#[command(name = "farm-worker", version, about = "tilefarm worker: renders the tiles a coordinator leases it")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    // The coordinator, the farm's token and the coordinator's CA, as `farm submit` takes them.
    #[command(flatten)]
    coordinator: CoordinatorArgs,
    /// Serve the standard gRPC health service here: SERVING while joined, NOT_SERVING while connecting.
    #[arg(long, env = "FARM_WORKER_HEALTH_LISTEN", value_name = "ADDR")]
    health_listen: Option<String>,
    /// Rendering threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    threads: Option<u32>,
    /// Leased tiles kept waiting beyond one per thread (at most 256).
    #[arg(long, default_value_t = WorkerConfig::DEFAULT_PREFETCH as u64)]
    #[arg(value_parser = clap::value_parser!(u64).range(0..=WorkerConfig::MAX_PREFETCH as u64))]
    prefetch: u64,
    /// Prepared scenes kept in memory for later jobs.
    #[arg(long, default_value_t = WorkerConfig::DEFAULT_SCENE_CACHE)]
    scene_cache: usize,
    /// How the coordinator's logs name this worker (default: host name and process id).
    #[arg(long)]
    name: Option<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Exits 0 if the worker's health service at URL answers SERVING (joined), else 1 with one line.
    Healthcheck {
        /// The worker's --health-listen address as a URL.
        #[arg(default_value = "http://127.0.0.1:50052")]
        url: String,
    },
}

fn main() {
    let cli: Cli = farm_startup::parse("farm-worker");
    if let Some(Command::Healthcheck { url }) = cli.command {
        std::process::exit(farm_startup::healthcheck("farm-worker", || Ok(Dial::plain(&url))));
    }
    farm_startup::init_logging();
    farm_startup::exit_on_error("farm-worker", run(cli));
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let threads = farm_startup::threads(cli.threads);
    let name = cli.name.unwrap_or_else(default_name);
    let coordinator = cli.coordinator.dial()?;
    // A malformed URL or CA is the user's to fix: say so before anything starts.
    coordinator.endpoint()?;
    let prefetch = usize::try_from(cli.prefetch).unwrap_or(WorkerConfig::MAX_PREFETCH);
    let config = WorkerConfig { coordinator, threads, prefetch, scene_cache: cli.scene_cache, name };
    // One thread for the network is plenty: it only waits; the rendering happens on the render threads.
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        let (joined, joined_now) = watch::channel(false);
        if let Some(address) = &cli.health_listen {
            let listener = TcpListener::bind(address)
                .await
                .with_context(|| format!("listening for health checks on {address}"))?;
            tracing::info!(address = %listener.local_addr()?, "health service listening");
            tokio::spawn(async move {
                if let Err(error) = farm_worker::health::serve(listener, joined_now).await {
                    tracing::error!(%error, "the health service stopped");
                }
            });
        }
        farm_worker::run(config, farm_startup::shutdown_signal(), joined).await?;
        anyhow::Ok(())
    })
}

/// The host name and process id, e.g. `render-07/4121`.
fn default_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_else(|_| "worker".into());
    format!("{}/{}", host.trim(), std::process::id())
}
