//! The web monitor (`farm-coordinator --web-listen ADDR`): one page and a small JSON API over HTTP/1.1, TLS with
//! the coordinator's own certificate when it has one.
//!
//! - this file: [`serve`], the accept loop: at most [`MAX_CONNECTIONS`] connections at once, each with a
//!   deadline for its request head, the TLS handshake first when configured;
//! - [`routes`]: the router: the page's three files, and the API behind the token check;
//! - [`api`]: the JSON the API answers with, and its bounds;
//! - [`events`]: the event stream (server-sent events) naming the finished tiles;
//! - [`history`]: the once-a-second sampler behind the throughput plot and the workers' last-minute rates.
//!
//! The page's HTML, script and styles are compiled in (`page/`), so nothing is fetched from anywhere else
//! and the Content-Security-Policy can allow only this origin.

pub mod api;
pub mod events;
pub mod history;
pub mod routes;

use std::sync::Arc;
use std::time::Duration;

use farm_proto::dial::Token;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio_rustls::rustls;
use tokio_rustls::TlsAcceptor;

use crate::farm::Farm;

/// The most connections served at once; one beyond is closed at once. A browser opens up to six.
pub const MAX_CONNECTIONS: usize = 64;
/// How long a client may take to send a request head (and a TLS handshake), so idle sockets do not hold
/// connection places.
const HEAD_TIMEOUT: Duration = Duration::from_secs(10);

/// Where and how to serve the monitor.
pub struct WebOptions {
    /// The listener (`--web-listen`).
    pub listener: TcpListener,
    /// The certificate chain and private key (PEM) to serve TLS with: the coordinator's own; `None` for HTTP.
    pub tls: Option<(Vec<u8>, Vec<u8>)>,
}

impl std::fmt::Debug for WebOptions {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter
            .debug_struct("WebOptions")
            .field("listener", &self.listener)
            .field("tls", &self.tls.is_some())
            .finish()
    }
}

/// Why the monitor could not start.
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    /// The certificate or key do not make a TLS configuration.
    #[error("the web monitor's TLS (--tls-cert, --tls-key): {0}")]
    Tls(String),
}

/// The TLS acceptor for a PEM certificate chain and key.
pub fn tls_acceptor(cert: &[u8], key: &[u8]) -> Result<TlsAcceptor, WebError> {
    use rustls::pki_types::pem::PemObject;
    use rustls::pki_types::{CertificateDer, PrivateKeyDer};
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_slice_iter(cert)
        .collect::<Result<_, _>>()
        .map_err(|error| WebError::Tls(format!("reading the certificate: {error}")))?;
    let key = PrivateKeyDer::from_pem_slice(key).map_err(|error| WebError::Tls(format!("reading the key: {error}")))?;
    // The process's crypto provider, as tonic's own TLS takes it (ring, the one the workspace builds).
    let mut config = rustls::ServerConfig::builder()
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .map_err(|error| WebError::Tls(error.to_string()))?;
    // HTTP/1.1 only: what the server speaks.
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(TlsAcceptor::from(Arc::new(config)))
}

/// Serves the monitor for `farm` on `listener` (through `tls`, if set) until the task is dropped.
pub async fn serve(farm: Arc<Farm>, listener: TcpListener, tls: Option<TlsAcceptor>, token: Option<&Token>) {
    let history = history::History::start(Arc::clone(&farm));
    let router = routes::router(routes::WebState::new(farm, token, history));
    let places = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    // Every connection's task, so they all end when this one is dropped (the coordinator stopping).
    let mut connections = tokio::task::JoinSet::new();
    loop {
        while connections.try_join_next().is_some() {}
        let (stream, peer) = match listener.accept().await {
            Ok(accepted) => accepted,
            Err(error) => {
                // Out of file descriptors and the like: pause rather than spin.
                tracing::warn!(%error, "web: accepting a connection failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(place) = Arc::clone(&places).try_acquire_owned() else {
            tracing::debug!(%peer, "web: {MAX_CONNECTIONS} connections open; one more is closed");
            continue;
        };
        let _ = stream.set_nodelay(true);
        let (router, tls) = (router.clone(), tls.clone());
        connections.spawn(async move {
            let service = TowerToHyperService::new(router);
            let mut http = hyper::server::conn::http1::Builder::new();
            http.timer(TokioTimer::new()).header_read_timeout(HEAD_TIMEOUT);
            let served = match tls {
                None => http.serve_connection(TokioIo::new(stream), service).await,
                Some(acceptor) => match tokio::time::timeout(HEAD_TIMEOUT, acceptor.accept(stream)).await {
                    Ok(Ok(stream)) => http.serve_connection(TokioIo::new(stream), service).await,
                    Ok(Err(error)) => {
                        tracing::debug!(%peer, %error, "web: a TLS handshake failed");
                        return;
                    }
                    Err(_) => return,
                },
            };
            if let Err(error) = served {
                tracing::debug!(%peer, %error, "web: a connection ended with an error");
            }
            drop(place);
        });
    }
}
