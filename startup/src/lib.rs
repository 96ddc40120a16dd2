//! `farm-startup`: how the three binaries, `farm`, `farm-coordinator` and `farm-worker`, start and end, the same
//! way each: the same flags for the farm's token and TLS, a bad flag or a failure as one line on stderr, logs
//! through `tracing`, and SIGINT or SIGTERM as the signal to stop.
//!
//! # Layout
//! - [`flags`]: the flags the binaries share: [`TokenArgs`] (the farm's token), [`CoordinatorArgs`] (where a
//!   client or a worker finds the coordinator, and how it proves itself), [`threads`].
//! - [`process`]: [`parse`] (one-line clap errors), [`exit_on_error`] (one-line failures), [`init_logging`],
//!   [`shutdown_signal`] and [`healthcheck`], the probe of the `healthcheck` subcommands.
//!
//! It sits above the wire contract, not in it: [`farm_proto::dial`] knows what a token and a dial are, this
//! crate only how a command line names them.

pub mod flags;
pub mod process;

pub use flags::{threads, CoordinatorArgs, TokenArgs};
pub use process::{exit_on_error, healthcheck, init_logging, one_line, parse, shutdown_signal};
