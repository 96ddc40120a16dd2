//! The farm's binaries, as built by cargo for this test run.
//!
//! `CARGO_BIN_EXE_*` only names binaries of the test's own package, so the tests find them in the target
//! directory they run from (`target/<profile>/`, the parent of the test executable's `deps/`), after one
//! `cargo build --workspace --bins` with the same profile: nearly a no-op when `cargo test --workspace` built
//! them already (the whole workspace is selected in both, so features unify the same way and nothing is
//! rebuilt), and what makes `cargo test -p farm-tests` work alone.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The path of a built binary: `farm`, `farm-coordinator` or `farm-worker`.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT.get_or_init(build).join(name)
}

/// Builds the binaries once; returns the directory they are in.
fn build() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_else(|error| panic!("locating the test executable: {error}"));
    // target/<profile>/deps/<test> -> target/<profile>
    let profile_dir = exe.parent().and_then(Path::parent).map(Path::to_path_buf).unwrap_or_default();
    let target_dir = profile_dir.parent().map(Path::to_path_buf).unwrap_or_default();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let mut command = Command::new(cargo);
    command
        .args(["build", "--workspace", "--bins", "--target-dir"])
        .arg(&target_dir)
        .current_dir(crate::workspace_root());
    if profile_dir.file_name().is_some_and(|name| name == "release") {
        command.arg("--release");
    }
    match command.status() {
        Ok(status) if status.success() => {}
        Ok(status) => panic!("building the farm binaries failed: {status}"),
        Err(error) => panic!("running cargo to build the farm binaries: {error}"),
    }
    profile_dir
}
