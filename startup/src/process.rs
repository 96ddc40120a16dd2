//! A binary's life: its arguments parsed (a bad one is one line), its logs set up, its failure reported as one
//! line, and the signal that stops it.

use std::time::Duration;

use farm_core::octree::SimdPath;
use farm_proto::dial::{error_chain, health_check, Dial};
use tracing_subscriber::EnvFilter;

/// The command line parsed into `C`. Help and version are printed as clap prints them; a bad argument is one
/// line, `PROGRAM: what is wrong (see PROGRAM --help)`, and exit status 2. The traversal's SIMD path is chosen
/// here too, from `TILEFARM_SIMD` ([`SimdPath::from_environment`]): a path this CPU lacks or a name that is none
/// is the same kind of one-line error.
pub fn parse<C: clap::Parser>(program: &str) -> C {
    match SimdPath::from_environment() {
        Ok(path) => SimdPath::choose(path),
        Err(error) => {
            eprintln!("{program}: {error}");
            std::process::exit(2);
        }
    }
    match C::try_parse() {
        Ok(cli) => cli,
        // Help and version are not errors; clap prints them as they are.
        Err(error) if !error.use_stderr() => error.exit(),
        Err(error) => {
            // clap's own message spans several lines (usage, a hint); its first line says what is wrong, and
            // the indented lines right after it name what it is about (the missing flags), when there are any.
            let rendered = error.render().to_string();
            let mut lines = rendered.lines();
            let first = lines.next().unwrap_or("bad arguments").trim_start_matches("error: ");
            let named: Vec<&str> = lines
                .take_while(|line| line.starts_with(char::is_whitespace) && !line.trim().is_empty())
                .map(str::trim)
                .collect();
            let message = match named.is_empty() {
                true => first.to_owned(),
                false => format!("{} {}", first, named.join(", ")),
            };
            eprintln!("{program}: {message} (see {program} --help)");
            std::process::exit(2);
        }
    }
}

/// Logs to stderr through `tracing`, filtered by `RUST_LOG` (`info` without it).
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")))
        .with_writer(std::io::stderr)
        // Colours only for a person at a terminal, not in log files.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

/// Ends the process with status 1 and the error as one line, `PROGRAM: error`, if `result` is one.
pub fn exit_on_error(program: &str, result: anyhow::Result<()>) {
    if let Err(error) = result {
        eprintln!("{program}: {}", one_line(&error));
        std::process::exit(1);
    }
}

/// The error and its causes on one line, leaving out a cause whose text the line already holds: the core's
/// errors put their source's text in their own message, and it should show once.
pub fn one_line(error: &anyhow::Error) -> String {
    error_chain(error.as_ref()).replace('\n', "; ")
}

/// The `healthcheck` subcommand: asks the standard health service at the dial `dial` makes; 0 if it answers
/// SERVING within 5 s, else 1 after one line on stderr.
pub fn healthcheck(program: &str, dial: impl FnOnce() -> anyhow::Result<Dial>) -> i32 {
    let probe = || -> anyhow::Result<()> {
        let dial = dial()?;
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        runtime.block_on(health_check(&dial, Duration::from_secs(5))).map_err(anyhow::Error::msg)
    };
    match probe() {
        Ok(()) => 0,
        Err(error) => {
            eprintln!("{program} healthcheck: {}", one_line(&error));
            1
        }
    }
}

/// Completes on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut terminate = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(signal) => signal,
            Err(error) => {
                tracing::warn!(%error, "cannot listen for SIGTERM; only SIGINT stops this process");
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
