//! End-to-end tests for tilefarm: each test in `tests/` starts the real binaries and talks to them as a user
//! would. This library holds what the tests share.
//!
//! - [`bins`]: the built `farm`, `farm-coordinator` and `farm-worker`, built first if need be.
//! - [`process`]: a started process that is killed (after a SIGCONT) when dropped, even when a test fails,
//!   and whose log is shown when it does.
//! - [`farm`]: a coordinator on an ephemeral loopback port with workers, and the `farm` client against it,
//!   with or without a token and TLS.
//! - [`memory`]: a process's resident and peak memory, and an address-space limit put on it.
//! - [`metrics`]: scraping a coordinator's Prometheus metrics over TCP.
//! - [`rpc`]: reading a live coordinator's jobs and counters over gRPC, waiting for a condition, and checking
//!   the status of a refused call.
//! - [`scenes`]: the scenes the tests render, and `farm render`'s images of them to compare against.
//! - [`temp`]: temporary directories.
//! - [`tls`]: a CA and a coordinator certificate made for a test.
//! - [`web`]: the web monitor's API and event stream over plain HTTP.

pub mod bins;
pub mod farm;
pub mod memory;
pub mod metrics;
pub mod process;
pub mod rpc;
pub mod scenes;
pub mod temp;
pub mod tls;
pub mod web;

use std::path::PathBuf;

/// The workspace root, so tests can find `../shared` and the built binaries whatever their working directory.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().map(PathBuf::from).unwrap_or_default()
}

/// `../shared/`, the read-only scenes and peers that sit beside the project.
pub fn shared_dir() -> PathBuf {
    workspace_root().join("..").join("shared")
}
