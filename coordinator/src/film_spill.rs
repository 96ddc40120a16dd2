//! [`SpillFile`]: a film's samples in an image-shaped file instead of memory, for a film that does not fit in
//! what `--max-film-bytes` has left. A tile is written row by row at its rows' offsets, and read back the same
//! way to compare a duplicate; the encoder reads the whole file.
//!
//! The file is removed from its directory as soon as it is created: the open handle keeps it, so its disk space
//! comes back when the job lets go of its film (it finished, was deleted or forgotten), and a coordinator that
//! is killed leaves nothing behind to clean up. It is created at its full size as a sparse file, so the rows no
//! tile has reached read as zeros, as a film in memory's do, and cost no disk.

use std::fs::{File, OpenOptions};
use std::os::unix::fs::{FileExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Why a spilled film could not be written or read.
#[derive(Debug, thiserror::Error)]
#[error(
    "the film budget (--max-film-bytes) is spent, so the job's finished tiles go to disk, but {action} \
     the spill file {} failed: {source}",
    path.display()
)]
pub struct FilmError {
    /// What was being done: creating, writing, reading.
    action: &'static str,
    /// The spill file.
    path: PathBuf,
    /// The operating system's reason.
    source: std::io::Error,
}

/// Spill files created by this process, for unique names.
static CREATED: AtomicU64 = AtomicU64::new(0);

/// A film's samples on disk.
#[derive(Debug)]
pub struct SpillFile {
    /// The open (and already unlinked) file.
    file: File,
    /// Where it was created, for error messages.
    path: PathBuf,
    /// Its size: the whole image's samples.
    bytes: u64,
}

impl SpillFile {
    /// A zero-filled file of `bytes` bytes in `dir` (created if missing).
    pub fn create(dir: &Path, bytes: u64) -> Result<SpillFile, FilmError> {
        let number = CREATED.fetch_add(1, Ordering::Relaxed);
        let path = dir.join(format!("tilefarm-film-{}-{number}.samples", std::process::id()));
        let failed = |action, source| FilmError { action, path: path.clone(), source };
        std::fs::create_dir_all(dir).map_err(|source| failed("creating the directory of", source))?;
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&path)
            .map_err(|source| failed("creating", source))?;
        // Unlinked at once: the handle is the file's only owner from now on.
        std::fs::remove_file(&path).map_err(|source| failed("unlinking", source))?;
        file.set_len(bytes).map_err(|source| failed("sizing", source))?;
        Ok(SpillFile { file, path, bytes })
    }

    /// Writes `data` at `offset`.
    pub fn write_at(&self, data: &[u8], offset: u64) -> Result<(), FilmError> {
        self.file.write_all_at(data, offset).map_err(|source| self.failed("writing", source))
    }

    /// Fills `buffer` from `offset`.
    pub fn read_at(&self, buffer: &mut [u8], offset: u64) -> Result<(), FilmError> {
        self.file.read_exact_at(buffer, offset).map_err(|source| self.failed("reading", source))
    }

    /// The whole file, for the encoder.
    pub fn read_all(&self) -> Result<Vec<u8>, FilmError> {
        let mut samples = vec![0; self.bytes as usize];
        self.read_at(&mut samples, 0)?;
        Ok(samples)
    }

    /// A second handle on the same file, so a cancelled job's partial image is read with no lock held.
    pub fn try_clone(&self) -> Result<SpillFile, FilmError> {
        let file = self.file.try_clone().map_err(|source| self.failed("opening again", source))?;
        Ok(SpillFile { file, path: self.path.clone(), bytes: self.bytes })
    }

    /// A [`FilmError`] about this file.
    fn failed(&self, action: &'static str, source: std::io::Error) -> FilmError {
        FilmError { action, path: self.path.clone(), source }
    }
}
