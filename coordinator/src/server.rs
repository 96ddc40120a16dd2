//! [`run`]: the coordinator's gRPC server on a listener until a shutdown signal: the `Farm` service for
//! clients, the `Worker` service for workers, the standard health service and server reflection (v1 and
//! v1alpha), plus the sweep that takes back expired leases.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use farm_proto::pb::farm_server::FarmServer;
use farm_proto::pb::worker_server::WorkerServer;
use tokio::net::TcpListener;
use tonic::transport::server::TcpIncoming;
use tonic::transport::Server;

use crate::client_service::ClientService;
use crate::config::CoordinatorConfig;
use crate::farm::Farm;
use crate::worker_service::WorkerService;

/// Why the server stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The transport failed (the listener broke).
    #[error("serving gRPC: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// The reflection service could not read a descriptor set (a build problem).
    #[error("setting up reflection: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
}

/// Serves a new coordinator with `config` on `listener` until `shutdown` completes.
pub async fn run(
    listener: TcpListener,
    config: CoordinatorConfig,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServerError> {
    serve(Farm::new(config), listener, shutdown).await
}

/// Serves `farm` on `listener` until `shutdown` completes.
pub async fn serve(
    farm: Arc<Farm>,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServerError> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<FarmServer<ClientService>>().await;
    health.set_serving::<WorkerServer<WorkerService>>().await;
    let descriptors = [
        farm_proto::FILE_DESCRIPTOR_SET,
        tonic_health::pb::FILE_DESCRIPTOR_SET,
        tonic_reflection::pb::v1::FILE_DESCRIPTOR_SET,
        tonic_reflection::pb::v1alpha::FILE_DESCRIPTOR_SET,
    ];
    let mut v1 = tonic_reflection::server::Builder::configure();
    let mut v1alpha = tonic_reflection::server::Builder::configure();
    for set in descriptors {
        v1 = v1.register_encoded_file_descriptor_set(set);
        v1alpha = v1alpha.register_encoded_file_descriptor_set(set);
    }
    let (reflection_v1, reflection_v1alpha) = (v1.build_v1()?, v1alpha.build_v1alpha()?);

    let message_bytes = farm.config.limits.max_message_bytes;
    let sweep = tokio::spawn(sweep_leases(Arc::clone(&farm)));
    // Small unary calls must not wait for Nagle's algorithm.
    let incoming = TcpIncoming::from(listener).with_nodelay(Some(true));
    let served = Server::builder()
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(
            FarmServer::new(ClientService::new(Arc::clone(&farm)))
                .max_decoding_message_size(message_bytes)
                .max_encoding_message_size(message_bytes),
        )
        .add_service(
            WorkerServer::new(WorkerService::new(Arc::clone(&farm)))
                .max_decoding_message_size(message_bytes)
                .max_encoding_message_size(message_bytes),
        )
        .serve_with_incoming_shutdown(incoming, shutdown)
        .await;
    sweep.abort();
    Ok(served?)
}

/// Takes back expired leases, ten times per lease timeout (and at least every 100 ms), so a lease is handed
/// out again within a tenth of the timeout after its deadline.
async fn sweep_leases(farm: Arc<Farm>) {
    let period = (farm.config.lease_timeout / 10).clamp(Duration::from_millis(5), Duration::from_millis(100));
    let mut ticks = tokio::time::interval(period);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        farm.expire(Instant::now());
    }
}
