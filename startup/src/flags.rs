//! The flags every binary spells the same: the farm's token, where the coordinator is, its CA, and threads.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use farm_proto::dial::{Dial, Token};

/// Where a client or a worker looks for the coordinator unless told otherwise.
pub const DEFAULT_COORDINATOR: &str = "http://127.0.0.1:50051";

/// The farm's shared token: `--token`, `--token-file`, or the `FARM_TOKEN` environment variable.
#[derive(Debug, Clone, Args)]
pub struct TokenArgs {
    /// The farm's shared token (visible to `ps`: prefer --token-file or FARM_TOKEN).
    #[arg(long, value_name = "TOKEN")]
    pub token: Option<String>,
    /// A file holding the token (trailing whitespace trimmed). Without --token or this, FARM_TOKEN is read.
    #[arg(long, value_name = "PATH")]
    pub token_file: Option<PathBuf>,
}

impl TokenArgs {
    /// The token the flags (or the environment) give; `None` if none is set.
    pub fn resolve(&self) -> anyhow::Result<Option<Token>> {
        Ok(Token::resolve(self.token.as_deref(), self.token_file.as_deref())?)
    }
}

/// Where the coordinator is and how to reach it: what `farm submit` and friends and `farm-worker` take.
#[derive(Debug, Clone, Args)]
pub struct CoordinatorArgs {
    /// The coordinator's URL (https:// for TLS).
    #[arg(long, env = "FARM_COORDINATOR", default_value = DEFAULT_COORDINATOR)]
    pub coordinator: String,
    // The token's two flags (no `///` here: clap would take it for their help).
    #[command(flatten)]
    pub token: TokenArgs,
    /// The CA certificate (PEM) that signed an https coordinator's certificate.
    #[arg(long, value_name = "PEM", env = farm_proto::dial::TLS_CA_ENV)]
    pub tls_ca: Option<PathBuf>,
}

impl CoordinatorArgs {
    /// The coordinator and how to reach it, with the token and the CA read.
    pub fn dial(&self) -> anyhow::Result<Dial> {
        let token = self.token.resolve()?;
        let tls_ca = self.tls_ca.as_deref().map(|path| read_pem(path, "--tls-ca")).transpose()?;
        Ok(Dial { url: self.coordinator.clone(), token, tls_ca })
    }
}

/// A PEM file's bytes; the error names the flag that gave it.
pub fn read_pem(path: &Path, flag: &str) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {flag} {}", path.display()))
}

/// The threads a `--threads` flag asks for, or every core without one.
pub fn threads(flag: Option<u32>) -> usize {
    match flag {
        Some(threads) => threads as usize,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    }
}
