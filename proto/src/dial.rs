//! Reaching the coordinator, for the `farm` client and the workers alike: [`Dial`] turns a URL, the shared
//! [`Token`] and the coordinator's CA into a connected channel that sends the token with every call, over TLS
//! (rustls) for an `https` URL, with HTTP/2 and TCP keepalive so a dead peer is noticed; [`health_check`] is
//! the `healthcheck` subcommands' probe.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::interceptor::InterceptedService;
use tonic::service::Interceptor;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Request, Status};
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

/// The environment variable holding the token when neither `--token` nor `--token-file` is given.
pub const TOKEN_ENV: &str = "FARM_TOKEN";
/// The environment variable naming the CA file when `--tls-ca` is not given, so that the commands the CLI
/// prints as hints work as printed on a TLS farm.
pub const TLS_CA_ENV: &str = "FARM_TLS_CA";

/// How often an HTTP/2 PING goes out on a connection that has been quiet this long, on both sides. With
/// [`KEEPALIVE_TIMEOUT`] it bounds how long a peer that vanished without closing its connection (a frozen
/// process, a cut cable) keeps it: at most the sum of the two. Well under the default lease timeout (10 s),
/// so a frozen worker is dropped, and its tiles handed out again, before its leases would expire.
pub const KEEPALIVE_INTERVAL: Duration = Duration::from_secs(3);
/// How long a PING may go unanswered before the connection is closed.
pub const KEEPALIVE_TIMEOUT: Duration = Duration::from_secs(3);
/// TCP keepalive on the sockets, for the kernel to notice a peer whose host went away even when HTTP/2 is idle
/// on both sides (a backstop: the HTTP/2 PINGs notice it sooner).
pub const TCP_KEEPALIVE: Duration = Duration::from_secs(30);
/// How long dialling may take before the coordinator counts as unreachable.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// The first bytes an HTTP/2 client sends (RFC 9113, section 3.4), for the probe of an `http://` coordinator.
const HTTP2_PREFACE: &[u8] = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";

/// Why a coordinator could not be dialled, or a token not read.
#[derive(Debug, thiserror::Error)]
pub enum DialError {
    /// The URL does not parse, or names a scheme other than http and https.
    #[error("{url:?} is not a coordinator URL (like http://127.0.0.1:50051): {reason}")]
    BadUrl {
        /// The URL given.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A CA certificate was given for a plain-text URL, which would silently not use it.
    #[error("--tls-ca (or FARM_TLS_CA) is given but {url} is not an https:// URL")]
    CaWithoutTls {
        /// The URL given.
        url: String,
    },
    /// rustls refused the TLS settings (a CA file that holds no certificate).
    #[error("the TLS settings for {url}: {reason}")]
    Tls {
        /// The URL given.
        url: String,
        /// rustls's reason.
        reason: String,
    },
    /// An `http://` URL names a coordinator that speaks TLS.
    #[error("the coordinator at {url} speaks TLS: use {https} (with --tls-ca CA.pem, or FARM_TLS_CA, if its certificate is signed by your own CA)")]
    SpeaksTls {
        /// The URL given.
        url: String,
        /// The same address with `https://`.
        https: String,
    },
    /// An `https://` URL names a coordinator that answers in plain text.
    #[error("the coordinator at {url} does not speak TLS (it answered the TLS handshake in plain text): use {http}")]
    PlainText {
        /// The URL given.
        url: String,
        /// The same address with `http://`.
        http: String,
    },
    /// The coordinator's certificate was refused: signed by a CA this client does not trust, or for another name.
    #[error("the coordinator at {url} has a certificate this client does not accept ({reason}): {fix}")]
    Certificate {
        /// The URL given.
        url: String,
        /// rustls's reason.
        reason: String,
        /// What to do about it.
        fix: &'static str,
    },
    /// The coordinator did not answer, or the TLS handshake failed.
    #[error("cannot reach the coordinator at {url}: {reason}")]
    Unreachable {
        /// The URL given.
        url: String,
        /// The transport's reason, with its causes.
        reason: String,
    },
    /// `--token` and `--token-file` were both given.
    #[error("--token and --token-file are both given; pass one")]
    TwoTokens,
    /// The token file could not be read.
    #[error("reading the token file {path}: {reason}")]
    TokenFile {
        /// The file.
        path: String,
        /// The system's reason.
        reason: String,
    },
    /// The token is empty or holds characters an HTTP header cannot carry.
    #[error("the token {0}")]
    BadToken(&'static str),
}

/// The shared secret a coordinator requires on every call of its `Farm` and `Worker` services. Its value is
/// never printed: `Debug` shows `Token(..)`, and errors and logs name only its source.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(
    /// The secret; `Arc` so the many clones (one per channel and interceptor) share one copy.
    Arc<str>,
);

impl std::fmt::Debug for Token {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str("Token(..)")
    }
}

impl Token {
    /// A token from its text: visible ASCII without spaces (what a `Bearer` header carries), not empty.
    pub fn new(text: &str) -> Result<Token, DialError> {
        if text.is_empty() {
            return Err(DialError::BadToken("is empty"));
        }
        if !text.bytes().all(|byte| byte.is_ascii_graphic()) {
            return Err(DialError::BadToken("holds spaces, control or non-ASCII characters"));
        }
        Ok(Token(Arc::from(text)))
    }

    /// The token from `--token`, else the content of `--token-file` (trailing whitespace trimmed, so a file
    /// written by `echo` works), else `FARM_TOKEN`; `None` if none is set.
    pub fn resolve(flag: Option<&str>, file: Option<&Path>) -> Result<Option<Token>, DialError> {
        match (flag, file) {
            (Some(_), Some(_)) => Err(DialError::TwoTokens),
            (Some(text), None) => Token::new(text).map(Some),
            (None, Some(path)) => {
                let text = std::fs::read_to_string(path).map_err(|error| DialError::TokenFile {
                    path: path.display().to_string(),
                    reason: error.to_string(),
                })?;
                Token::new(text.trim_end()).map(Some)
            }
            (None, None) => match std::env::var(TOKEN_ENV) {
                Ok(text) => Token::new(&text).map(Some),
                Err(std::env::VarError::NotPresent) => Ok(None),
                Err(std::env::VarError::NotUnicode(_)) => Err(DialError::BadToken("in FARM_TOKEN is not text")),
            },
        }
    }

    /// The token's secret text, for the coordinator's check.
    pub fn secret(&self) -> &str {
        &self.0
    }

    /// The `authorization` header's value, `Bearer <token>`.
    fn header(&self) -> MetadataValue<Ascii> {
        // `Token::new` admits visible ASCII only, which is always a valid header value.
        MetadataValue::try_from(format!("Bearer {}", self.0)).unwrap_or_else(|_| MetadataValue::from_static(""))
    }
}

/// Adds `authorization: Bearer <token>` to every call, when there is a token.
#[derive(Debug, Clone)]
pub struct Bearer(
    /// The header value, or `None` for a coordinator without a token.
    Option<MetadataValue<Ascii>>,
);

impl Interceptor for Bearer {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(header) = &self.0 {
            request.metadata_mut().insert("authorization", header.clone());
        }
        Ok(request)
    }
}

/// A channel to the coordinator that sends the token with every call.
pub type AuthChannel = InterceptedService<Channel, Bearer>;

/// Where the coordinator is and how to prove who we are to it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dial {
    /// The coordinator's URL: `http://HOST:PORT`, or `https://HOST:PORT` for TLS.
    pub url: String,
    /// The shared token, if the coordinator requires one.
    pub token: Option<Token>,
    /// The PEM of the CA that signed the coordinator's certificate (`--tls-ca`); without it an `https` URL is
    /// checked against the Mozilla root certificates (webpki-roots).
    pub tls_ca: Option<Vec<u8>>,
}

impl Dial {
    /// A plain-text, token-less coordinator at `url`.
    pub fn plain(url: &str) -> Dial {
        Dial { url: url.to_owned(), token: None, tls_ca: None }
    }

    /// The endpoint with TLS and keepalive set, not yet connected; checks the URL and the CA.
    pub fn endpoint(&self) -> Result<Endpoint, DialError> {
        let url = &self.url;
        let bad_url = |reason: String| DialError::BadUrl { url: url.clone(), reason };
        let endpoint = Endpoint::from_shared(url.clone()).map_err(|error| bad_url(error_chain(&error)))?;
        let endpoint = endpoint
            .connect_timeout(CONNECT_TIMEOUT)
            .tcp_nodelay(true)
            .tcp_keepalive(Some(TCP_KEEPALIVE))
            .http2_keep_alive_interval(KEEPALIVE_INTERVAL)
            .keep_alive_timeout(KEEPALIVE_TIMEOUT)
            .keep_alive_while_idle(true);
        match endpoint.uri().scheme_str() {
            Some("https") => {
                let tls = match &self.tls_ca {
                    Some(pem) => ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem)),
                    None => ClientTlsConfig::new().with_webpki_roots(),
                };
                endpoint
                    .tls_config(tls)
                    .map_err(|error| DialError::Tls { url: url.clone(), reason: error_chain(&error) })
            }
            Some("http") if self.tls_ca.is_some() => Err(DialError::CaWithoutTls { url: url.clone() }),
            Some("http") => Ok(endpoint),
            _ => Err(bad_url("the scheme must be http:// or https://".to_owned())),
        }
    }

    /// A connected channel that sends the token with every call (so an unreachable coordinator is the first
    /// error, and a wrong token the first call's). TLS mistakes are told apart, each naming its fix: `http://`
    /// for a TLS coordinator (found by a probe, since HTTP/2 over plain TCP only fails at the first call, with a
    /// protocol error), `https://` for a plain one, and an untrusted certificate.
    pub async fn connect(&self) -> Result<AuthChannel, DialError> {
        let endpoint = self.endpoint()?;
        if endpoint.uri().scheme_str() == Some("http") && speaks_tls(endpoint.uri()).await {
            let https = self.url.replacen("http://", "https://", 1);
            return Err(DialError::SpeaksTls { url: self.url.clone(), https });
        }
        let channel = endpoint.connect().await.map_err(|error| self.connect_error(&error))?;
        Ok(InterceptedService::new(channel, self.bearer()))
    }

    /// Why connecting failed, told apart by the TLS error in its causes.
    fn connect_error(&self, error: &(dyn std::error::Error + 'static)) -> DialError {
        let url = self.url.clone();
        match tls_error(error) {
            Some(rustls::Error::InvalidMessage(_)) => {
                DialError::PlainText { http: url.replacen("https://", "http://", 1), url }
            }
            Some(rustls::Error::InvalidCertificate(reason)) => {
                let fix = match reason {
                    rustls::CertificateError::UnknownIssuer | rustls::CertificateError::BadSignature => {
                        if self.tls_ca.is_some() {
                            "--tls-ca (or FARM_TLS_CA) names another CA than the one that signed it"
                        } else {
                            "pass --tls-ca CA.pem (or set FARM_TLS_CA) naming the CA that signed it"
                        }
                    }
                    rustls::CertificateError::NotValidForName
                    | rustls::CertificateError::NotValidForNameContext { .. } => {
                        "connect by a name or address the certificate was issued for"
                    }
                    _ => "check the coordinator's certificate and --tls-ca",
                };
                DialError::Certificate { url, reason: format!("{reason:?}"), fix }
            }
            _ => DialError::Unreachable { url, reason: error_chain(error) },
        }
    }

    /// The interceptor that adds this dial's token.
    pub fn bearer(&self) -> Bearer {
        Bearer(self.token.as_ref().map(Token::header))
    }
}

/// Asks the standard health service at `dial` about the whole server (service `""`) within `timeout`:
/// `Ok` if it answers SERVING, else the reason in one line.
pub async fn health_check(dial: &Dial, timeout: Duration) -> Result<(), String> {
    let check = async {
        let channel = dial.connect().await.map_err(|error| error.to_string())?;
        let response = HealthClient::new(channel)
            .check(HealthCheckRequest { service: String::new() })
            .await
            .map_err(|status| format!("{}: {} ({:?})", dial.url, status.message(), status.code()))?;
        match response.into_inner().status() {
            ServingStatus::Serving => Ok(()),
            other => Err(format!("{} is {}", dial.url, other.as_str_name())),
        }
    };
    match tokio::time::timeout(timeout, check).await {
        Ok(outcome) => outcome,
        Err(_) => Err(format!("{} did not answer within {} s", dial.url, timeout.as_secs_f64())),
    }
}

/// Whether the server at `uri` answers an HTTP/2 preface with a TLS record (an alert or a handshake): a TLS
/// server reached with `http://`. Any failure to ask says no, leaving the report to the real connection.
async fn speaks_tls(uri: &tonic::codegen::http::Uri) -> bool {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let Some(authority) = uri.authority() else { return false };
    let address = match uri.port_u16() {
        Some(_) => authority.as_str().to_owned(),
        None => format!("{}:80", authority.host()),
    };
    let probe = async {
        let mut stream = tokio::net::TcpStream::connect(address).await.ok()?;
        stream.write_all(HTTP2_PREFACE).await.ok()?;
        let mut head = [0u8; 2];
        stream.read_exact(&mut head).await.ok()?;
        // A TLS record starts with its content type (21 alert, 22 handshake), then major version 3.
        Some(matches!(head, [21 | 22, 3]))
    };
    matches!(tokio::time::timeout(CONNECT_TIMEOUT, probe).await, Ok(Some(true)))
}

/// The rustls error among `error`'s causes, if any. Transport errors carry it inside an `io::Error`, whose
/// `source` skips the error it wraps, so those are looked into.
fn tls_error<'a>(error: &'a (dyn std::error::Error + 'static)) -> Option<&'a rustls::Error> {
    let mut current = Some(error);
    while let Some(error) = current {
        if let Some(tls) = error.downcast_ref::<rustls::Error>() {
            return Some(tls);
        }
        if let Some(inner) = error.downcast_ref::<std::io::Error>().and_then(std::io::Error::get_ref) {
            if let Some(tls) = tls_error(inner) {
                return Some(tls);
            }
        }
        current = error.source();
    }
    None
}

/// An error and its causes on one line, each cause once.
pub fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        let cause_text = cause.to_string();
        if !text.contains(&cause_text) {
            text.push_str(": ");
            text.push_str(&cause_text);
        }
        source = cause.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::{Dial, DialError, Token};

    #[test]
    fn tokens_are_checked_and_never_shown() {
        assert!(matches!(Token::new(""), Err(DialError::BadToken(_))));
        assert!(matches!(Token::new("two words"), Err(DialError::BadToken(_))));
        let token = Token::new("s3cret-value").unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(format!("{token:?}"), "Token(..)");
        let dial = Dial { url: "http://x:1".into(), token: Some(token), tls_ca: None };
        assert!(!format!("{dial:?}").contains("s3cret"), "{dial:?}");
    }

    #[test]
    fn a_token_file_is_trimmed_and_two_sources_are_refused() {
        let path = std::env::temp_dir().join(format!("farm-proto-token-{}", std::process::id()));
        std::fs::write(&path, "abc123\n").unwrap_or_else(|error| panic!("{error}"));
        let token = Token::resolve(None, Some(&path)).unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(token.as_ref().map(Token::secret), Some("abc123"));
        assert!(matches!(Token::resolve(Some("x"), Some(&path)), Err(DialError::TwoTokens)));
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_ca_needs_an_https_url() {
        let dial = Dial { url: "http://127.0.0.1:1".into(), token: None, tls_ca: Some(b"pem".to_vec()) };
        assert!(matches!(dial.endpoint(), Err(DialError::CaWithoutTls { .. })));
        assert!(matches!(Dial::plain("ftp://x:1").endpoint(), Err(DialError::BadUrl { .. })));
    }
}
