//! [`TempDir`]: a fresh directory for one test, removed when dropped.

use std::path::{Path, PathBuf};

/// A directory under the system's temporary directory, unique to this process and name.
#[derive(Debug)]
pub struct TempDir(
    /// The directory's path.
    PathBuf,
);

impl TempDir {
    /// Creates it (emptying a leftover of the same name).
    pub fn new(name: &str) -> TempDir {
        let path = std::env::temp_dir().join(format!("farm-tests-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        if let Err(error) = std::fs::create_dir_all(&path) {
            panic!("creating {}: {error}", path.display());
        }
        TempDir(path)
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside it.
    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
