//! `farm-coordinator`: the coordinator of the render farm, and the commands of the `farm` client.
//!
//! # Layout
//! - [`render_cmd`]: `farm render`, a whole image on this machine's cores, with progress and statistics.
//! - [`trace_rays`]: `farm trace-rays`, the ray-query tool that answers the rays of `raykit.py` with the
//!   octree, for comparison with Embree.
//!
//! The coordinator (`farm-coordinator`):
//! - [`server`]: [`server::run`], the gRPC server on a listener until shutdown (both services, health,
//!   reflection, the lease sweep, TLS, keepalive); [`config`]: its tunables; [`limits`]: what one request may
//!   make it hold.
//! - [`auth`]: the shared token's check on the `Farm` and `Worker` services; [`metrics`]: the Prometheus
//!   endpoint (`--metrics`).
//! - [`client_service`], [`worker_service`]: the two gRPC services, thin layers over [`farm::Farm`].
//! - [`farm`]: the shared state and the job side (submit, cancel, status, encode, fetch); [`dispatch`]: the
//!   worker side (join, lease, results, heartbeats, expiry).
//! - [`jobs`]: a job and its tiles' states; [`tile_order`]: centre-first tile order; [`leases`]: the lease
//!   table; [`workers`]: the joined workers and their event streams; [`tile_store`]: finished tiles as the
//!   image's samples, which the core's encoder turns into the file.
//! - [`upload`]: receiving a scene bundle; [`prepare`]: load, prepare and serialize it once;
//!   [`scene_cache`]: prepared scenes by bundle.
//! - [`store`]: the job store behind `--data-dir` (SQLite), its group commits, and resuming after a restart.
//! - [`status`], [`stats`], [`error`]: status messages, counters, and errors with their gRPC codes.
//!
//! The `farm` client's farm commands (`submit`, `jobs`, `watch`, `fetch`, `cancel`) are in [`client`].

pub mod auth;
pub mod client_service;
pub mod config;
pub mod dispatch;
pub mod error;
pub mod farm;
pub mod jobs;
pub mod leases;
pub mod limits;
pub mod metrics;
pub mod prepare;
pub mod scene_cache;
pub mod server;
pub mod stats;
pub mod status;
pub mod store;
pub mod tile_order;
pub mod tile_store;
pub mod upload;
pub mod worker_service;
pub mod workers;

pub use config::CoordinatorConfig;
pub use limits::Limits;
pub use server::{run, ServeOptions, ServerError};
