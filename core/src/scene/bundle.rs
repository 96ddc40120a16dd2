//! [`SceneBundle`]: a scene file and every file it references, as bytes, keyed by normalized relative names.
//!
//! The bundle is the only thing [`Scene::load`](super::Scene::load) reads, so a coordinator can load a scene
//! that a client uploaded without ever opening a path that the client wrote. Only
//! [`SceneBundle::from_scene_file`] and [`SceneBundle::from_obj_file`], which run on the client's own
//! machine, touch the file system.
//!
//! # Names
//! Every name is relative to the scene file's directory, lexically normalized (`.` dropped, `a/..` folded,
//! leading `..` kept) and written with `/`: a scene in `scenes/` that says `obj = "../models/./spot.obj"`
//! stores the mesh as `../models/spot.obj`, and `mtllib spot.mtl` inside it becomes `../models/spot.mtl`.
//! Both `/` and `\` separate components in what a file says, so scenes written on Windows load anywhere.
//! Absolute paths are rejected: a scene has to be movable to another machine. Because names are lexical, a
//! `..` after a symbolic link means the link's parent, not the target's.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::SceneError;
use super::file::SceneFile;
use super::obj::mtllib_references;

/// A scene file plus the OBJ and MTL files it references, ready to be shipped and loaded anywhere.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SceneBundle {
    /// The name of the main file inside [`files`](Self::files): the scene TOML, or the OBJ for a bundle made
    /// by [`SceneBundle::from_obj_file`]. It is also how every error message names that file.
    pub scene_name: String,
    /// Every file's bytes by normalized name; a `BTreeMap` so that serializing a bundle always gives the same
    /// bytes, whatever order the files were read in.
    pub files: BTreeMap<String, Vec<u8>>,
}

impl SceneBundle {
    /// The largest file a bundle may hold (2 GiB): bigger than any mesh we render, small enough that a
    /// mistyped path to a disk image fails at once instead of filling memory.
    pub const MAX_FILE_BYTES: u64 = 2 << 30;
    /// The largest total a bundle may hold (4 GiB), for the same reason.
    pub const MAX_TOTAL_BYTES: u64 = 4 << 30;
    /// The most files a bundle may hold: far more than a hand-written scene references, few enough that a
    /// scene generated with a runaway loop is stopped before it opens thousands of files.
    pub const MAX_FILES: usize = 4096;

    /// Reads the scene file at `path`, every `[[mesh]]` OBJ it names (relative to the scene file's directory)
    /// and every material library those OBJs name with `mtllib` (relative to the OBJ).
    ///
    /// A missing OBJ is an error naming the scene file and the path that was tried. A missing material
    /// library is not: [`Scene::load`](super::Scene::load) warns and uses the default material instead.
    pub fn from_scene_file(path: &Path) -> Result<SceneBundle, SceneError> {
        let mut reader = BundleReader::new(path)?;
        let scene_name = reader.scene_name.clone();
        let bytes = reader.read_main(path, "scene file")?;
        let scene_file = SceneFile::from_bytes(&scene_name, &bytes)?;
        reader.insert(scene_name.clone(), bytes)?;
        for (index, mesh) in scene_file.meshes.iter().enumerate() {
            let name = resolve_reference(&scene_name, &mesh.obj).map_err(|reason| SceneError::BadPath {
                file: scene_name.clone(),
                what: format!("[[mesh]] #{} obj", index + 1),
                path: mesh.obj.clone(),
                reason,
            })?;
            reader.add_obj(&scene_name, &name, &format!("mesh {:?}", mesh.obj))?;
        }
        Ok(reader.finish())
    }

    /// A bundle holding one OBJ (named by its file name) and the material libraries it names, with no scene
    /// file; for `farm trace-rays`, which needs only the triangles.
    pub fn from_obj_file(path: &Path) -> Result<SceneBundle, SceneError> {
        let mut reader = BundleReader::new(path)?;
        let name = reader.scene_name.clone();
        let bytes = reader.read_main(path, "OBJ file")?;
        reader.add_material_libraries(&name, &bytes)?;
        reader.insert(name, bytes)?;
        Ok(reader.finish())
    }

    /// A bundle from files already in memory (an upload, or a test), checked with [`SceneBundle::validate`].
    pub fn from_memory(
        scene_name: impl Into<String>,
        files: impl IntoIterator<Item = (String, Vec<u8>)>,
    ) -> Result<SceneBundle, SceneError> {
        let bundle = SceneBundle { scene_name: scene_name.into(), files: files.into_iter().collect() };
        bundle.validate()?;
        Ok(bundle)
    }

    /// Checks what a bundle that arrived over the network could get wrong: the limits, that every name is
    /// normalized (so two spellings of one file cannot both be present), and that the main file is there.
    pub fn validate(&self) -> Result<(), SceneError> {
        if self.files.len() > Self::MAX_FILES {
            return Err(SceneError::BundleTooLarge {
                file: self.scene_name.clone(),
                message: format!(
                    "{} files in the bundle, more than the limit of {}",
                    self.files.len(),
                    Self::MAX_FILES
                ),
            });
        }
        for (name, bytes) in &self.files {
            if resolve_reference("", name).as_deref() != Ok(name.as_str()) {
                return Err(SceneError::BadBundle {
                    message: format!("file name {name:?} is not a normalized relative path"),
                });
            }
            let size = byte_len(bytes);
            if size > Self::MAX_FILE_BYTES {
                return Err(SceneError::FileTooLarge { file: name.clone(), size, limit: Self::MAX_FILE_BYTES });
            }
        }
        let total = self.total_bytes();
        if total > Self::MAX_TOTAL_BYTES {
            return Err(SceneError::BundleTooLarge {
                file: self.scene_name.clone(),
                message: format!("{total} bytes in the bundle, more than the limit of {}", Self::MAX_TOTAL_BYTES),
            });
        }
        if !self.files.contains_key(&self.scene_name) {
            return Err(SceneError::BadBundle {
                message: format!("the main file {:?} is not among the bundle's files", self.scene_name),
            });
        }
        Ok(())
    }

    /// The bytes of the file with this normalized name, if the bundle has it.
    pub fn get(&self, name: &str) -> Option<&[u8]> {
        self.files.get(name).map(Vec::as_slice)
    }

    /// The number of bytes in all files together, e.g. to show upload progress.
    pub fn total_bytes(&self) -> u64 {
        self.files.values().map(|bytes| byte_len(bytes)).sum()
    }
}

/// `bytes.len()` as a `u64`, saturating on the (theoretical) platform where it would not fit.
fn byte_len(bytes: &[u8]) -> u64 {
    u64::try_from(bytes.len()).unwrap_or(u64::MAX)
}

/// Resolves `reference`, a path written inside the file named `referrer`, to a bundle name: relative to the
/// referrer's directory, lexically normalized, with `/` separators.
///
/// With an empty `referrer` this normalizes `reference` itself, which is how bundle names are checked. The
/// error is the reason in words, for the caller to wrap with the file and the key it came from.
pub(crate) fn resolve_reference(referrer: &str, reference: &str) -> Result<String, String> {
    let is_separator = |c: char| c == '/' || c == '\\';
    let bytes = reference.as_bytes();
    let drive_letter = matches!(bytes, [letter, b':', ..] if letter.is_ascii_alphabetic());
    if reference.starts_with(is_separator) || drive_letter {
        return Err("absolute paths are not allowed: write it relative to the file that names it".into());
    }
    let directory = referrer.rsplit_once('/').map_or("", |(directory, _)| directory);
    let mut components: Vec<&str> = Vec::new();
    for component in directory.split('/').chain(reference.split(is_separator)) {
        match component {
            "" | "." => {}
            ".." => {
                if components.last().is_some_and(|last| *last != "..") {
                    components.pop();
                } else {
                    components.push("..");
                }
            }
            normal => components.push(normal),
        }
    }
    match components.last() {
        None | Some(&"..") => Err("does not name a file".into()),
        Some(_) => Ok(components.join("/")),
    }
}

/// Why one file could not be read.
enum ReadFailure {
    /// The operating system refused, or the file is not there.
    Io(io::Error),
    /// The file is larger than [`SceneBundle::MAX_FILE_BYTES`]; its size.
    TooLarge(u64),
}

/// Reads at most [`SceneBundle::MAX_FILE_BYTES`] from `path`, checking the size first so a huge file is
/// rejected before any of it is read, and again after, in case the file grew meanwhile.
fn read_limited(path: &Path) -> Result<Vec<u8>, ReadFailure> {
    let file = File::open(path).map_err(ReadFailure::Io)?;
    let size = file.metadata().map_err(ReadFailure::Io)?.len();
    if size > SceneBundle::MAX_FILE_BYTES {
        return Err(ReadFailure::TooLarge(size));
    }
    let mut bytes = Vec::new();
    file.take(SceneBundle::MAX_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(ReadFailure::Io)?;
    let read = byte_len(&bytes);
    if read > SceneBundle::MAX_FILE_BYTES {
        return Err(ReadFailure::TooLarge(read));
    }
    Ok(bytes)
}

/// The file system side of building a bundle: where names are resolved from, and the limits so far.
struct BundleReader {
    /// The directory of the main file, which every bundle name is relative to.
    directory: PathBuf,
    /// The main file's name, which is its file name.
    scene_name: String,
    /// What has been read so far.
    files: BTreeMap<String, Vec<u8>>,
    /// Bytes read so far, for [`SceneBundle::MAX_TOTAL_BYTES`].
    total: u64,
}

impl BundleReader {
    /// Starts a bundle whose main file is `path`.
    fn new(path: &Path) -> Result<BundleReader, SceneError> {
        let shown = path.display().to_string();
        let scene_name = path
            .file_name()
            .and_then(|name| name.to_str())
            .ok_or_else(|| SceneError::BadPath {
                file: shown.clone(),
                what: "scene path".into(),
                path: shown.clone(),
                reason: "does not end in a UTF-8 file name".into(),
            })?
            .to_owned();
        let directory = path.parent().unwrap_or(Path::new("")).to_path_buf();
        Ok(BundleReader { directory, scene_name, files: BTreeMap::new(), total: 0 })
    }

    /// Reads the main file, which the user named directly, so errors name it by the path they gave.
    fn read_main(&self, path: &Path, what: &str) -> Result<Vec<u8>, SceneError> {
        read_limited(path).map_err(|failure| match failure {
            ReadFailure::Io(source) => SceneError::Read {
                file: path.display().to_string(),
                what: describe_io(what, &source),
                path: absolute(path),
                source,
            },
            ReadFailure::TooLarge(size) => {
                SceneError::FileTooLarge { file: self.scene_name.clone(), size, limit: SceneBundle::MAX_FILE_BYTES }
            }
        })
    }

    /// Reads the OBJ `name` (unless already read) and its material libraries; `what` says how `referrer`
    /// named it, for the error if it is missing.
    fn add_obj(&mut self, referrer: &str, name: &str, what: &str) -> Result<(), SceneError> {
        if self.files.contains_key(name) {
            return Ok(());
        }
        let path = self.directory.join(name);
        let bytes = read_limited(&path).map_err(|failure| self.failure(failure, referrer, name, what, &path))?;
        self.add_material_libraries(name, &bytes)?;
        self.insert(name.to_owned(), bytes)
    }

    /// Reads every material library that the OBJ `obj_name` names. A library that is not there, or whose
    /// path cannot be a bundle name, is skipped: loading the scene warns about it.
    fn add_material_libraries(&mut self, obj_name: &str, obj: &[u8]) -> Result<(), SceneError> {
        for library in mtllib_references(obj) {
            let Ok(name) = resolve_reference(obj_name, &library) else {
                continue;
            };
            if self.files.contains_key(&name) {
                continue;
            }
            let path = self.directory.join(&name);
            match read_limited(&path) {
                Ok(bytes) => self.insert(name, bytes)?,
                Err(ReadFailure::Io(e)) if e.kind() == io::ErrorKind::NotFound => {}
                Err(failure) => {
                    let what = format!("material library {library:?}");
                    return Err(self.failure(failure, obj_name, &name, &what, &path));
                }
            }
        }
        Ok(())
    }

    /// Adds a file, enforcing the bundle's count and total size limits.
    fn insert(&mut self, name: String, bytes: Vec<u8>) -> Result<(), SceneError> {
        if self.files.len() >= SceneBundle::MAX_FILES {
            return Err(SceneError::BundleTooLarge {
                file: self.scene_name.clone(),
                message: format!("the scene references more than {} files", SceneBundle::MAX_FILES),
            });
        }
        self.total = self.total.saturating_add(byte_len(&bytes));
        if self.total > SceneBundle::MAX_TOTAL_BYTES {
            return Err(SceneError::BundleTooLarge {
                file: self.scene_name.clone(),
                message: format!("the scene's files add up to more than {} bytes", SceneBundle::MAX_TOTAL_BYTES),
            });
        }
        self.files.insert(name, bytes);
        Ok(())
    }

    /// The error for a referenced file that could not be read.
    fn failure(&self, failure: ReadFailure, referrer: &str, name: &str, what: &str, path: &Path) -> SceneError {
        match failure {
            ReadFailure::Io(source) => SceneError::Read {
                file: referrer.to_owned(),
                what: describe_io(what, &source),
                path: absolute(path),
                source,
            },
            ReadFailure::TooLarge(size) => {
                SceneError::FileTooLarge { file: name.to_owned(), size, limit: SceneBundle::MAX_FILE_BYTES }
            }
        }
    }

    /// The finished bundle.
    fn finish(self) -> SceneBundle {
        SceneBundle { scene_name: self.scene_name, files: self.files }
    }
}

/// `mesh "x.obj" not found` or `mesh "x.obj" could not be read`: the OS error follows in the message anyway,
/// but "not found" is what the user needs to see first when it is that.
fn describe_io(what: &str, error: &io::Error) -> String {
    if error.kind() == io::ErrorKind::NotFound {
        format!("{what} not found")
    } else {
        format!("{what} could not be read")
    }
}

/// The absolute form of `path` for messages, falling back to the path itself if the current directory is
/// gone.
fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::resolve_reference;

    #[test]
    fn references_resolve_relative_to_the_referrer_and_normalize() {
        let cases = [
            ("scene.toml", "models/spot.obj", "models/spot.obj"),
            ("scene.toml", "./models/../models/./spot.obj", "models/spot.obj"),
            ("scene.toml", "../models/spot.obj", "../models/spot.obj"),
            ("../models/spot.obj", "spot.mtl", "../models/spot.mtl"),
            ("../models/spot.obj", "../../x.mtl", "../../x.mtl"),
            ("a/b.obj", "..\\c\\d.mtl", "c/d.mtl"),
            ("", "a//b", "a/b"),
        ];
        for (referrer, reference, expected) in cases {
            assert_eq!(resolve_reference(referrer, reference).as_deref(), Ok(expected), "{referrer} + {reference}");
        }
        for bad in ["/etc/passwd", "\\x.obj", "C:\\x.obj", "", ".", "a/..", "models/.."] {
            assert!(resolve_reference("scene.toml", bad).is_err(), "{bad:?} should be rejected");
        }
    }
}
