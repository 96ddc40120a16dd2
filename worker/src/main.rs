//! `farm-worker`: renders tiles for a coordinator until SIGINT or SIGTERM, then stops gracefully and exits 0.
//! Logs go to stderr through `tracing` (`RUST_LOG`, default `info`). `farm-worker healthcheck [URL]` probes
//! a running worker's `--health-listen` service.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use farm_proto::dial::{health_check, Dial, Token};
use farm_worker::WorkerConfig;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tracing_subscriber::EnvFilter;

#[derive(Parser)]
#[command(name = "farm-worker", version, about = "tilefarm worker: renders the tiles a coordinator leases it")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The coordinator's URL (https:// for TLS).
    #[arg(long, env = "FARM_COORDINATOR", default_value = "http://127.0.0.1:50051")]
    coordinator: String,
    /// The farm's shared token (visible to `ps`: prefer --token-file or FARM_TOKEN).
    #[arg(long, value_name = "TOKEN")]
    token: Option<String>,
    /// A file holding the token (trailing whitespace trimmed). Without --token or this, FARM_TOKEN is read.
    #[arg(long, value_name = "PATH")]
    token_file: Option<PathBuf>,
    /// The CA certificate (PEM) that signed an https coordinator's certificate.
    #[arg(long, value_name = "PEM", env = farm_proto::dial::TLS_CA_ENV)]
    tls_ca: Option<PathBuf>,
    /// Serve the standard gRPC health service here: SERVING while joined, NOT_SERVING while connecting.
    #[arg(long, env = "FARM_WORKER_HEALTH_LISTEN", value_name = "ADDR")]
    health_listen: Option<String>,
    /// Rendering threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    threads: Option<u32>,
    /// Leased tiles kept waiting beyond one per thread.
    #[arg(long, default_value_t = WorkerConfig::DEFAULT_PREFETCH)]
    prefetch: usize,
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
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(error) if !error.use_stderr() => error.exit(),
        Err(error) => {
            let rendered = error.render().to_string();
            let first = rendered.lines().next().unwrap_or("bad arguments");
            eprintln!("farm-worker: {} (see farm-worker --help)", first.trim_start_matches("error: "));
            std::process::exit(2);
        }
    };
    if let Some(Command::Healthcheck { url }) = cli.command {
        std::process::exit(healthcheck(url));
    }
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")))
        .with_writer(std::io::stderr)
        // Colours only for a person at a terminal, not in log files.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    if let Err(error) = run(cli) {
        eprintln!("farm-worker: {error:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let threads = match cli.threads {
        Some(threads) => threads as usize,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let name = cli.name.unwrap_or_else(default_name);
    let token = Token::resolve(cli.token.as_deref(), cli.token_file.as_deref())?;
    let tls_ca = match &cli.tls_ca {
        Some(path) => Some(std::fs::read(path).with_context(|| format!("reading --tls-ca {}", path.display()))?),
        None => None,
    };
    let coordinator = Dial { url: cli.coordinator, token, tls_ca };
    // A malformed URL or CA is the user's to fix: say so before anything starts.
    coordinator.endpoint()?;
    let config = WorkerConfig { coordinator, threads, prefetch: cli.prefetch, scene_cache: cli.scene_cache, name };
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
        farm_worker::run(config, shutdown_signal(), joined).await?;
        anyhow::Ok(())
    })
}

/// `farm-worker healthcheck`: 0 if SERVING, else 1 after one line on stderr.
fn healthcheck(url: String) -> i32 {
    let probe = || -> anyhow::Result<()> {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        runtime.block_on(health_check(&Dial::plain(&url), Duration::from_secs(5))).map_err(anyhow::Error::msg)
    };
    match probe() {
        Ok(()) => 0,
        Err(error) => {
            eprintln!("farm-worker healthcheck: {error:#}");
            1
        }
    }
}

/// The host name and process id, e.g. `render-07/4121`.
fn default_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_else(|_| "worker".into());
    format!("{}/{}", host.trim(), std::process::id())
}

/// Completes on SIGINT or SIGTERM.
async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let Ok(mut terminate) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) else {
            let _ = interrupt.await;
            return;
        };
        tokio::select! {
            _ = interrupt => {}
            _ = terminate.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = interrupt.await;
}
