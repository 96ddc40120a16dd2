//! `farm-worker`: traces the tiles it leases from a coordinator.
//!
//! A worker dials the coordinator (so it can join from any machine that reaches it, at any time), joins with
//! its renderer version, and keeps the join's event stream open while it works. Render threads take leased
//! tiles from a local queue that the connection keeps topped up to `threads + prefetch`, so no thread waits for
//! a round trip; finished tiles go back in batches, each batch asking for as many new leases as it returns.
//! Prepared scenes are downloaded once by hash, in chunks, and kept in a small cache; the octree is never
//! rebuilt here. Every call carries the farm's token, over TLS when the URL is `https`; SIGTERM or SIGINT
//! stops it gracefully (see [`session`]).
//!
//! # Layout
//! - [`config`]: the worker's options.
//! - [`health`]: the standard health service of `--health-listen`, SERVING while joined.
//! - [`session`]: one connection's life: join, heartbeats, leases and results, events; and [`run`], which
//!   reconnects until shutdown.
//! - [`scene_cache`]: prepared scenes by hash, downloaded on first use, bounded.
//! - [`queue`]: the local queue of leased tiles that the render threads take from; a finished tile is tagged
//!   with the worker session that leased it, and a later session (one the coordinator did not resume) drops it.
//! - [`render`]: the render threads.
//! - [`error`](mod@error): [`WorkerError`].

pub mod config;
pub mod error;
pub mod health;
pub mod queue;
pub mod render;
pub mod scene_cache;
pub mod session;

pub use config::WorkerConfig;
pub use error::WorkerError;
pub use session::run;
