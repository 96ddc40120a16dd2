//! [`run`]: the coordinator's gRPC server on a listener until a shutdown signal: the `Farm` service for
//! clients, the `Worker` service for workers (both behind the token check of [`auth`](super::auth)), the
//! standard health service and server reflection (v1 and v1alpha, open without a token), plus the sweep that
//! takes back expired leases and, when asked, the [`metrics`](crate::metrics) endpoint. TLS (rustls) and
//! HTTP/2 keepalive are set here; [`ServeOptions`] carries what `farm-coordinator`'s security flags chose.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use farm_proto::dial::{Token, KEEPALIVE_INTERVAL, KEEPALIVE_TIMEOUT, TCP_KEEPALIVE};
use farm_proto::pb::farm_server::FarmServer;
use farm_proto::pb::worker_server::WorkerServer;
use tokio::net::TcpListener;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::server::TcpIncoming;
use tonic::transport::{Identity, Server, ServerTlsConfig};

use super::auth::{Authenticator, RefusalLog};
use super::client_service::ClientService;
use super::worker_service::WorkerService;
use crate::config::CoordinatorConfig;
use crate::farm::Farm;

/// What `farm-coordinator`'s security and operations flags add to the server.
#[derive(Default)]
pub struct ServeOptions {
    /// The shared token every `Farm` and `Worker` call must carry; `None` lets every call in.
    pub token: Option<Token>,
    /// The certificate chain and private key to serve TLS with; `None` serves plain-text HTTP/2.
    pub tls: Option<Identity>,
    /// Where to serve the Prometheus metrics, if anywhere.
    pub metrics: Option<TcpListener>,
    /// Where to serve the web monitor (`--web-listen`), if anywhere.
    pub web: Option<crate::web::WebOptions>,
    /// Called once the store is open, the stored jobs resumed and TLS set up, just before serving: what
    /// `farm-coordinator` prints as "listening" is said only then, so a start-up that fails never claims it.
    pub on_ready: Option<Box<dyn FnOnce() + Send>>,
}

impl std::fmt::Debug for ServeOptions {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter
            .debug_struct("ServeOptions")
            .field("token", &self.token)
            .field("tls", &self.tls.is_some())
            .field("metrics", &self.metrics)
            .field("web", &self.web)
            .finish_non_exhaustive()
    }
}

/// Why the server stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The transport failed (the listener broke).
    #[error("serving gRPC: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// The reflection service could not read a descriptor set (a build problem).
    #[error("setting up reflection: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    /// The job store (`--data-dir`) could not be opened or read.
    #[error("{0}")]
    Store(#[from] crate::store::StoreError),
    /// The web monitor could not be set up (its TLS).
    #[error("{0}")]
    Web(#[from] crate::web::WebError),
    /// The TLS certificate and key do not make a TLS configuration (swapped, mismatched, not PEM).
    #[error(
        "the TLS certificate (--tls-cert) and key (--tls-key) cannot be used: {0}; --tls-cert must name the \
         certificate chain and --tls-key its private key, both PEM"
    )]
    Tls(String),
}

/// Serves a coordinator with `config` on `listener` until `shutdown` completes. Its store is opened (and the
/// stored jobs resumed) before it serves; at shutdown it stops handing out work and commits what it has.
pub async fn run(
    listener: TcpListener,
    config: CoordinatorConfig,
    options: ServeOptions,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), ServerError> {
    let farm = Farm::open(config)?;
    let instance = format!("{:016x}", farm.instance());
    if farm.durable() {
        tracing::info!(instance, "jobs survive a restart: they are kept in the job store (--data-dir)");
    } else {
        tracing::info!(
            instance,
            "jobs do not survive a restart: without --data-dir they are kept in memory only, and clients of this \
             instance's jobs are told they are gone if it restarts"
        );
    }
    farm.resume();
    let stopping = Arc::clone(&farm);
    let shutdown = async move {
        shutdown.await;
        // No more work goes out from here; open calls then have `serve`'s grace to end.
        stopping.stop();
    };
    let served = serve(Arc::clone(&farm), listener, options, shutdown).await;
    farm.close();
    served
}

/// Serves `farm` on `listener` until `shutdown` completes.
async fn serve(
    farm: Arc<Farm>,
    listener: TcpListener,
    options: ServeOptions,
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
    let metrics = options.metrics.map(|listener| tokio::spawn(crate::metrics::serve(Arc::clone(&farm), listener)));
    let web = match options.web {
        Some(web) => {
            let tls = web.tls.as_ref().map(|(cert, key)| crate::web::tls_acceptor(cert, key)).transpose()?;
            let (farm, token) = (Arc::clone(&farm), options.token.clone());
            Some(tokio::spawn(async move { crate::web::serve(farm, web.listener, tls, token.as_ref()).await }))
        }
        None => None,
    };
    // Small unary calls must not wait for Nagle's algorithm; TCP keepalive is the backstop for a peer whose
    // host vanished while HTTP/2 was idle.
    let incoming = TcpIncoming::from(listener).with_nodelay(Some(true)).with_keepalive(Some(TCP_KEEPALIVE));
    // HTTP/2 PINGs close a connection whose peer stopped answering (a frozen or cut-off worker) within
    // KEEPALIVE_INTERVAL + KEEPALIVE_TIMEOUT; closing a worker's connection hands its tiles out again at once.
    let mut builder = Server::builder()
        .http2_keepalive_interval(Some(KEEPALIVE_INTERVAL))
        .http2_keepalive_timeout(Some(KEEPALIVE_TIMEOUT));
    if let Some(identity) = options.tls {
        builder = builder
            .tls_config(ServerTlsConfig::new().identity(identity))
            .map_err(|error| ServerError::Tls(farm_proto::dial::error_chain(&error)))?;
    }
    if let Some(ready) = options.on_ready {
        ready();
    }
    // Workers' event streams and clients' watches never end by themselves, and graceful shutdown waits for every
    // open call: after SHUTDOWN_GRACE the server stops without them (their peers see the connection close and
    // reconnect, or report it).
    let (signalled, signal_seen) = tokio::sync::oneshot::channel::<()>();
    let shutdown = async move {
        shutdown.await;
        let _ = signalled.send(());
    };
    let grace_over = async move {
        if signal_seen.await.is_ok() {
            tokio::time::sleep(SHUTDOWN_GRACE).await;
        } else {
            std::future::pending::<()>().await;
        }
    };
    let token = options.token.as_ref();
    let refusals = Arc::new(RefusalLog::default());
    let clients = Authenticator::new(token, "Farm", Arc::clone(&farm), Arc::clone(&refusals));
    let workers = Authenticator::new(token, "Worker", Arc::clone(&farm), refusals);
    let serving = builder
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(InterceptedService::new(
            FarmServer::new(ClientService::new(Arc::clone(&farm)))
                .max_decoding_message_size(message_bytes)
                .max_encoding_message_size(message_bytes),
            clients,
        ))
        .add_service(InterceptedService::new(
            WorkerServer::new(WorkerService::new(Arc::clone(&farm)))
                .max_decoding_message_size(message_bytes)
                .max_encoding_message_size(message_bytes),
            workers,
        ))
        .serve_with_incoming_shutdown(incoming, shutdown);
    let served = tokio::select! {
        served = serving => served,
        () = grace_over => {
            tracing::info!(grace_ms = SHUTDOWN_GRACE.as_millis() as u64, "calls still open after the grace; closing them");
            Ok(())
        }
    };
    sweep.abort();
    if let Some(metrics) = metrics {
        metrics.abort();
    }
    if let Some(web) = web {
        web.abort();
    }
    Ok(served?)
}

/// How long a stopping coordinator lets open calls finish before it closes their connections.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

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
