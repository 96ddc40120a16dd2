//! [`serve`]: the worker's standard gRPC health service (`farm-worker --health-listen ADDR`), for container
//! health checks: the whole server (service `""`) is SERVING while the worker is joined to a coordinator and
//! NOT_SERVING while it connects or reconnects.

use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic::transport::server::TcpIncoming;
use tonic::transport::Server;
use tonic_health::ServingStatus;

/// Serves the health service on `listener`, following `joined`, until the worker stops (`joined`'s sender
/// is dropped).
pub async fn serve(listener: TcpListener, mut joined: watch::Receiver<bool>) -> Result<(), tonic::transport::Error> {
    let (reporter, service) = tonic_health::server::health_reporter();
    let status = |joined: bool| if joined { ServingStatus::Serving } else { ServingStatus::NotServing };
    let first = status(*joined.borrow_and_update());
    reporter.set_service_status("", first).await;
    let follow = async move {
        while joined.changed().await.is_ok() {
            let now = status(*joined.borrow_and_update());
            reporter.set_service_status("", now).await;
        }
    };
    Server::builder().add_service(service).serve_with_incoming_shutdown(TcpIncoming::from(listener), follow).await
}
