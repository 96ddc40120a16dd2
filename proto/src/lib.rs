//! `farm-proto`: the tilefarm wire contract, shared by the coordinator, the workers and the `farm` client.
//!
//! # Layout
//! - [`pb`]: the gRPC messages, clients and servers generated from `proto/farm.proto` (the `Farm` service for
//!   clients, the `Worker` service for workers), and [`FILE_DESCRIPTOR_SET`] for server reflection.
//! - [`blob`]: the prepared scene as the coordinator ships it: a small header (format, renderer version, BLAKE3
//!   hash) in front of the bincode-encoded [`PreparedScene`](farm_core::render::PreparedScene).
//! - [`settings`]: a job's render settings as the opaque bytes a lease carries.
//! - [`format`](mod@format): the core's [`ImageFormat`](farm_core::render::ImageFormat) as the wire's
//!   `OutputFormat`. A tile's result carries the image file's own samples in that format
//!   ([`ImageFormat::samples`](farm_core::render::ImageFormat::samples)), so the coordinator only copies them
//!   into place.
//! - [`sampling`](mod@sampling): the core's [`SamplingKind`](farm_core::scene::SamplingKind) as the wire's
//!   `Sampling`, which a job spec asks for and a job's status reports.
//! - [`version`]: what a worker and a coordinator must agree on.
//! - [`dial`]: reaching the coordinator as a client or worker: the shared token, TLS, keepalive, and the
//!   health probe of the `healthcheck` subcommands.
//!
//! Wire types stay here and at the edges of the coordinator and the worker; inside, both use the core's types.

pub mod blob;
pub mod dial;
pub mod format;
pub mod sampling;
pub mod settings;
pub mod version;

/// The generated gRPC code for the `tilefarm.v1` package.
pub mod pb {
    tonic::include_proto!("tilefarm.v1");
}

/// The encoded `FileDescriptorSet` of `farm.proto`, for gRPC server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/tilefarm_descriptor.bin"));

/// The largest payload one chunk message carries (scene files, the prepared scene, the result image): 1 MiB,
/// a quarter of tonic's default 4 MiB message limit, so no message ever comes near it.
pub const CHUNK_BYTES: usize = 1 << 20;
