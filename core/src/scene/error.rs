//! [`SceneError`]: everything that can go wrong between a scene file on disk (or a bundle received from a
//! client) and a loaded [`Scene`](super::Scene).
//!
//! Every message is a single line that starts with the file it is about, as named inside the bundle (relative
//! to the scene file's directory), followed by the line number where there is one, so that the CLI can print it
//! as is and a coordinator can send it back to the client that uploaded the scene.

use std::fmt;
use std::io;
use std::path::PathBuf;

/// Why a scene, a bundle or a mesh could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read from disk while building a bundle.
    #[error("{file}: {what} (looked for {}): {source}", path.display())]
    Read {
        /// The file whose reference led here (the scene file for a mesh, the OBJ for a material library), or
        /// the file itself when it is the one named on the command line.
        file: String,
        /// What was being read, e.g. `mesh "missing.obj" not found`.
        what: String,
        /// The absolute path that was tried, so the user can see how the relative name was resolved.
        path: PathBuf,
        /// The operating system's reason.
        source: io::Error,
    },

    /// A file is larger than a bundle may hold; checked before reading it so a huge file costs nothing.
    #[error("{file}: {size} bytes is more than the {limit} bytes one file of a scene may have")]
    FileTooLarge {
        /// The file, as named in the bundle.
        file: String,
        /// Its size in bytes.
        size: u64,
        /// [`SceneBundle::MAX_FILE_BYTES`](super::SceneBundle::MAX_FILE_BYTES).
        limit: u64,
    },

    /// The bundle as a whole is too large: too many files, or too many bytes altogether.
    #[error("{file}: {message}")]
    BundleTooLarge {
        /// The scene file the bundle is for.
        file: String,
        /// Which limit was crossed and by how much.
        message: String,
    },

    /// A file's content could not be parsed: TOML syntax or schema, an OBJ or MTL statement.
    #[error("{file}: {}{message}", LineLabel(*line, *column))]
    Parse {
        /// The file, as named in the bundle.
        file: String,
        /// The 1-based line the problem is on, where known.
        line: Option<usize>,
        /// The 1-based column (in characters), where known: TOML gives one, OBJ and MTL statements are
        /// whole lines.
        column: Option<usize>,
        /// What is wrong, in words.
        message: String,
    },

    /// A value in the scene file parsed but is not acceptable (out of range, inconsistent, unknown name).
    #[error("{file}: {key}: {message}")]
    Invalid {
        /// The scene file.
        file: String,
        /// Where the value is, in TOML terms, e.g. `[render] spp` or `[[mesh]] #2 material`.
        key: String,
        /// Why it is rejected.
        message: String,
    },

    /// A path in a scene or OBJ file cannot be turned into a name inside the bundle.
    #[error("{file}: {what} {path:?}: {reason}")]
    BadPath {
        /// The file that holds the path.
        file: String,
        /// What the path is for, e.g. `mesh`.
        what: String,
        /// The path as written.
        path: String,
        /// Why it is rejected.
        reason: String,
    },

    /// A bundle lacks a file that its scene file references (only possible for a bundle that was not built by
    /// [`SceneBundle::from_scene_file`](super::SceneBundle::from_scene_file), e.g. one uploaded by a client).
    #[error("{file}: {what} {name:?} is not in the scene bundle")]
    NotInBundle {
        /// The file that references the missing one.
        file: String,
        /// What the missing file is for, e.g. `mesh`.
        what: String,
        /// The normalized name that was looked up.
        name: String,
    },

    /// A bundle's own structure is wrong: a name that is not normalized, or a scene name missing from the files.
    #[error("scene bundle: {message}")]
    BadBundle {
        /// What is wrong.
        message: String,
    },

    /// Every mesh loaded, but together they hold no triangle, so there would be nothing to render.
    #[error("{file}: the scene has no triangles ({meshes} mesh(es) loaded, all empty)")]
    EmptyScene {
        /// The scene file.
        file: String,
        /// How many meshes were loaded, to tell "no faces" apart from a typo in the mesh list.
        meshes: usize,
    },

    /// The meshes together hold more triangles than the renderer indexes.
    #[error("{file}: more than {limit} triangles in the scene")]
    TooManyTriangles {
        /// The file that crossed the limit.
        file: String,
        /// [`MAX_TRIANGLES`](super::MAX_TRIANGLES).
        limit: usize,
    },
}

/// Formats `line N: ` or `line N, column M: ` as far as they are known, and nothing otherwise, so
/// [`SceneError::Parse`] reads as one line either way.
struct LineLabel(Option<usize>, Option<usize>);

impl fmt::Display for LineLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.0, self.1) {
            (Some(line), Some(column)) => write!(f, "line {line}, column {column}: "),
            (Some(line), None) => write!(f, "line {line}: "),
            (None, _) => Ok(()),
        }
    }
}

impl SceneError {
    /// A [`SceneError::Parse`] at a known line; the common case for OBJ and MTL problems.
    pub(crate) fn at_line(file: &str, line: usize, message: impl Into<String>) -> SceneError {
        SceneError::Parse { file: file.to_owned(), line: Some(line), column: None, message: message.into() }
    }

    /// A [`SceneError::Invalid`] for a scene-file value.
    pub(crate) fn invalid(file: &str, key: impl Into<String>, message: impl Into<String>) -> SceneError {
        SceneError::Invalid { file: file.to_owned(), key: key.into(), message: message.into() }
    }
}
