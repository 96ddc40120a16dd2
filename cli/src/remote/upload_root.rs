//! The upload root of `farm submit`: only files under it leave this machine.
//!
//! A scene file can name any path (`obj = "../../../../etc/passwd"`, or a symbolic link to a private file
//! beside a valid mesh), and a scene file from someone else must not be able to send the user's files to a
//! coordinator. So every file the scene names is resolved (symbolic links followed, `..` applied) and must lie
//! under the root: the scene file's folder by default, or `--root DIR`. The scene file itself is exempt: the
//! user named it on the command line.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use farm_core::scene::SceneBundle;

/// One file of the bundle as it would be uploaded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UploadFile {
    /// Its name in the bundle (relative to the scene file's folder).
    pub name: String,
    /// Where it is on this machine, symbolic links resolved.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
}

/// The root resolved, and every file of `bundle` (read for the scene file `scene`) resolved; refused with the
/// first one (in bundle order) that lies outside `root` (the scene file's folder when `None`).
pub fn files_under_root(
    scene: &Path,
    root: Option<&Path>,
    bundle: &SceneBundle,
) -> anyhow::Result<(PathBuf, Vec<UploadFile>)> {
    let folder = scene.parent().filter(|folder| !folder.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let given_root = root.unwrap_or(folder);
    let resolved_root =
        given_root.canonicalize().with_context(|| format!("the upload root {}", given_root.display()))?;
    let mut files = Vec::with_capacity(bundle.files.len());
    for (name, bytes) in &bundle.files {
        let path = folder.join(name);
        let path = path.canonicalize().with_context(|| format!("{name}: resolving {}", path.display()))?;
        if *name != bundle.scene_name && !path.starts_with(&resolved_root) {
            bail!(
                "{name} is outside the upload root {} (it is {}): farm submit uploads only files under the \
                 scene file's folder, or under --root DIR; pass --root with a folder that holds it if it is \
                 meant to be sent",
                resolved_root.display(),
                path.display()
            );
        }
        files.push(UploadFile { name: name.clone(), path, bytes: bytes.len() as u64 });
    }
    Ok((resolved_root, files))
}

/// What `farm submit --dry-run` prints: one line per file (size, name, resolved path) and the total.
pub fn listing(root: &Path, files: &[UploadFile]) -> String {
    let mut text = String::new();
    for file in files {
        text.push_str(&format!("{:>12}  {}  ({})\n", file.bytes, file.name, file.path.display()));
    }
    let total: u64 = files.iter().map(|file| file.bytes).sum();
    text.push_str(&format!(
        "{} file{}, {total} bytes, all under {}; nothing was sent",
        files.len(),
        if files.len() == 1 { "" } else { "s" },
        root.display()
    ));
    text
}
