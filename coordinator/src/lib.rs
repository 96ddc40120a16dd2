//! `farm-coordinator`: the coordinator of the render farm. It prepares each scene once, ships it to the
//! workers, hands out tiles under leases, and assembles each job's image, byte for byte `farm render`'s.
//!
//! # Layout
//! Following a job from `farm submit` to its image file:
//! - `rpc/`: the gRPC edge: the server ([`run`]), the `Farm` service for clients and the `Worker` service for
//!   workers, the token check, receiving an upload, and the mapping between wire messages and the types below.
//! - `limits.rs`: every check a submission passes, and what one request may make the coordinator hold.
//! - `scenes.rs`: each bundle loaded, prepared (octree and caustics) and serialized once, within its limits and
//!   with no lock held, and cached.
//! - `farm/`: the scheduling: admitting and queueing jobs, the job queue in priority order, leases, the joined
//!   workers, taking results, encoding the finished image (and a cancelled job's partial one), resuming after a
//!   restart, forgetting finished jobs.
//! - `jobs.rs`: a job and every change of its state; `film.rs`: its finished tiles as the image file's samples
//!   (kept after a cancel for `farm fetch --partial`), in memory within `film_budget.rs` (`--max-film-bytes`,
//!   which also bounds encodes) or on disk in `film_spill.rs`'s spill file; `tile_grid.rs`: its tiles, each computed from its index;
//!   `tile_order.rs`: centre-first tile order, as a merge that stores nothing per tile; `cost.rs`: what a tile
//!   cost (rays, primary rays, pixels by adaptive sampling's level), checked as a worker reports it, and the
//!   job's sum; `time_left.rs`: the work left predicted from the finished tiles nearest each unfinished one,
//!   for the job's time left.
//! - `store/`: the job store behind `--data-dir` (SQLite), its group commits, and its outages (a full disk:
//!   new work is held back, nothing uncommitted is marked done, and it resumes by itself).
//! - `ids.rs`: the ids and states everything shares; `config.rs`: the tunables; `error.rs`: errors with
//!   their gRPC codes; `stats.rs`: counters; `metrics.rs`: the Prometheus endpoint (`--metrics`).
//! - `web/`: the web monitor (`--web-listen`): the page (compiled in from `web/page/`), its JSON API behind the
//!   token, the event stream naming finished tiles, and the once-a-second history for its plot and rates;
//!   `preview.rs`: a job's image reduced for it, within 512 x 512; `farm/monitor.rs`, `farm/control.rs` and
//!   `farm/events.rs`: what it reads of the farm, the priority and pause controls (also `farm priority`,
//!   `farm pause`, `farm resume`), and the events it hears.
//!
//! The binary (`src/main.rs`) parses `farm-coordinator`'s flags into a [`CoordinatorConfig`] and
//! [`ServeOptions`] and calls [`run`]; nothing else is public.

mod config;
mod cost;
mod error;
mod farm;
mod film;
mod film_budget;
mod film_spill;
mod ids;
mod jobs;
mod limits;
mod metrics;
mod preview;
mod rpc;
mod scenes;
mod stats;
mod store;
mod tile_grid;
mod tile_order;
mod time_left;
mod web;

pub use config::CoordinatorConfig;
pub use limits::Limits;
pub use rpc::server::{run, ServeOptions, ServerError};
pub use web::WebOptions;
