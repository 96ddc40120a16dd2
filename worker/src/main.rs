//! `farm-worker`: renders tiles for a coordinator until SIGINT or SIGTERM. Logs go to stderr through
//! `tracing` (`RUST_LOG`, default `info`).

use clap::Parser;
use farm_worker::WorkerConfig;
use tracing_subscriber::EnvFilter;

#[derive(Parser)]
#[command(name = "farm-worker", version, about = "tilefarm worker: renders the tiles a coordinator leases it")]
struct Cli {
    /// The coordinator's URL.
    #[arg(long, env = "FARM_COORDINATOR", default_value = "http://127.0.0.1:50051")]
    coordinator: String,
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
    let config = WorkerConfig {
        coordinator: cli.coordinator,
        threads,
        prefetch: cli.prefetch,
        scene_cache: cli.scene_cache,
        name,
    };
    // One thread for the network is plenty: it only waits; the rendering happens on the render threads.
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(farm_worker::run(config, shutdown_signal()))?;
    Ok(())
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
