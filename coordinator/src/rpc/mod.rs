//! The coordinator's gRPC edge: the server, its two services over the [`Farm`](crate::farm::Farm), and the
//! mapping between the wire's messages and the farm's types. Nothing inside the coordinator speaks the wire.
//!
//! - [`server`]: [`run`](server::run), the server on a listener until shutdown (both services, health,
//!   reflection, the lease sweep, TLS, keepalive, the metrics endpoint).
//! - [`auth`]: the shared token's check on the `Farm` and `Worker` services.
//! - [`client_service`]: the `Farm` service for clients: submit, watch, fetch, list, cancel; [`upload`]:
//!   receiving a scene bundle and its job spec, within the budget of all uploads and the idle timeout.
//! - [`worker_service`]: the `Worker` service: join, leases, results, heartbeats, scene downloads.
//! - [`wire`]: the farm's types as the wire's messages, and back.

pub mod auth;
pub mod client_service;
pub mod server;
pub mod upload;
pub mod wire;
pub mod worker_service;
