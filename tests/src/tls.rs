//! [`make_certificates`]: a throw-away CA and a coordinator certificate it signed, for the TLS tests.

use std::path::{Path, PathBuf};

use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair};

use crate::farm::TlsFiles;

/// A CA, and a coordinator certificate it signed for `localhost` and 127.0.0.1, as PEM files in `dir`.
pub fn make_certificates(dir: &Path) -> TlsFiles {
    let fail = |error: rcgen::Error| -> ! { panic!("making the test certificates: {error}") };
    let ca_key = KeyPair::generate().unwrap_or_else(|error| fail(error));
    let mut ca_params = CertificateParams::new(Vec::new()).unwrap_or_else(|error| fail(error));
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params.distinguished_name.push(DnType::CommonName, "tilefarm test CA");
    let ca = ca_params.self_signed(&ca_key).unwrap_or_else(|error| fail(error));
    let issuer = Issuer::new(ca_params, ca_key);
    let key = KeyPair::generate().unwrap_or_else(|error| fail(error));
    let names = vec!["localhost".to_owned(), "127.0.0.1".to_owned()];
    let mut params = CertificateParams::new(names).unwrap_or_else(|error| fail(error));
    params.distinguished_name.push(DnType::CommonName, "tilefarm coordinator");
    let cert = params.signed_by(&key, &issuer).unwrap_or_else(|error| fail(error));
    let write = |name: &str, text: String| -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap_or_else(|error| panic!("writing {}: {error}", path.display()));
        path
    };
    TlsFiles {
        cert: write("coordinator.pem", cert.pem()),
        key: write("coordinator-key.pem", key.serialize_pem()),
        ca: write("ca.pem", ca.pem()),
    }
}
