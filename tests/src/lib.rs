//! End-to-end tests for tilefarm: each test in `tests/` starts the real binaries and talks to them as a user
//! would. This library holds what the tests share: where the built binaries and the shared scenes are.

use std::path::PathBuf;

/// The workspace root, so tests can find `../shared` and the built binaries whatever their working directory.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().map(PathBuf::from).unwrap_or_default()
}

/// `../shared/`, the read-only scenes and peers that sit beside the project.
pub fn shared_dir() -> PathBuf {
    workspace_root().join("..").join("shared")
}
