//! The scenes the tests render, and `farm render`'s image of each (made once per test run) and its statistics.
//!
//! The built-in Cornell box is what users render first, so one test renders it; its caustic pass makes
//! preparing it take seconds, though, so the other tests render [`quick_scene`]: the same room, blocks and
//! ball, with caustics off, which prepares in milliseconds and renders the same code paths (mirror, glass,
//! shadows).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

use crate::bins::binary;
use crate::farm::assert_success;

/// The quick scene's TOML.
const QUICK_SCENE: &str = r#"
[camera]
eye = [278, 273, -800]
look_at = [278, 273, 0]
fov_y = 39.3

[render]
width = 160
height = 120
spp = 4
caustics = "off"

[[light]]
position = [278, 500, 40]

[material.white]
kd = 0.75

[material.mirror]
kd = 0.03
ks = 0.3
ns = 200
kr = 0.9

[material.glass]
kd = 0
ks = 0.6
ns = 400
kr = 1
kt = 1
ior = 1.5
fresnel = true

[[mesh]]
obj = "room.obj"

[[mesh]]
obj = "short_block.obj"
material = "white"

[[mesh]]
obj = "tall_block.obj"
material = "mirror"

[[mesh]]
obj = "glass_sphere.obj"
material = "glass"
"#;

/// The quick scene's TOML path, written (with the default scene's meshes beside it) on first use. The
/// directory is shared by every test run; each file is replaced by an atomic rename, so concurrent runs never
/// see half a file and nothing accumulates.
pub fn quick_scene() -> &'static Path {
    static SCENE: OnceLock<PathBuf> = OnceLock::new();
    SCENE.get_or_init(|| {
        let dir = crate::workspace_root().join("target").join("farm-tests").join("quick-scene");
        let assets = crate::workspace_root().join("core").join("assets").join("default-scene");
        if let Err(error) = std::fs::create_dir_all(&dir) {
            panic!("creating {}: {error}", dir.display());
        }
        for file in ["room.obj", "room.mtl", "short_block.obj", "tall_block.obj", "glass_sphere.obj"] {
            let bytes = std::fs::read(assets.join(file)).unwrap_or_else(|error| panic!("reading {file}: {error}"));
            write_atomically(&dir.join(file), &bytes);
        }
        let path = dir.join("scene.toml");
        write_atomically(&path, QUICK_SCENE.as_bytes());
        path
    })
}

/// Writes `bytes` to `path` through a temporary file beside it and a rename.
fn write_atomically(path: &Path, bytes: &[u8]) {
    let temporary = path.with_extension(format!("tmp-{}", std::process::id()));
    let written = std::fs::write(&temporary, bytes).and_then(|()| std::fs::rename(&temporary, path));
    if let Err(error) = written {
        panic!("writing {}: {error}", path.display());
    }
}

/// `farm render`'s PNG of `scene` (`None`: the default scene) with `args`, and its `--stats-json` (the rays by
/// kind, the sampling, the levels), to compare a farm job's figures with.
pub fn reference_render(scene: Option<&Path>, args: &[&str]) -> (Vec<u8>, serde_json::Value) {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let dir = crate::temp::TempDir::new(&format!("reference-stats-{}", NEXT.fetch_add(1, Ordering::Relaxed)));
    let (output_path, stats_path) = (dir.join("reference.png"), dir.join("stats.json"));
    let mut command = Command::new(binary("farm"));
    command.arg("render");
    if let Some(scene) = scene {
        command.arg(scene);
    }
    command.arg("-o").arg(&output_path).arg("--stats-json").arg(&stats_path).args(args);
    let output = command.output().unwrap_or_else(|error| panic!("running farm render: {error}"));
    assert_success(&output, "farm render --stats-json");
    let read = |path: &Path| std::fs::read(path).unwrap_or_else(|error| panic!("reading {}: {error}", path.display()));
    let stats = serde_json::from_slice(&read(&stats_path)).unwrap_or_else(|error| panic!("the statistics: {error}"));
    (read(&output_path), stats)
}

/// `farm render`'s PNG of `scene` (`None`: the default scene) with `args`, made once per distinct request.
pub fn reference_png(scene: Option<&Path>, args: &[&str]) -> Vec<u8> {
    static CACHE: OnceLock<Mutex<HashMap<String, Vec<u8>>>> = OnceLock::new();
    let key = format!("{scene:?} {args:?}");
    let cache = CACHE.get_or_init(Mutex::default);
    if let Some(bytes) = cache.lock().unwrap_or_else(std::sync::PoisonError::into_inner).get(&key) {
        return bytes.clone();
    }
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let dir = crate::temp::TempDir::new(&format!("reference-{}", NEXT.fetch_add(1, Ordering::Relaxed)));
    let output_path = dir.join("reference.png");
    let mut command = Command::new(binary("farm"));
    command.arg("render");
    if let Some(scene) = scene {
        command.arg(scene);
    }
    command.arg("-o").arg(&output_path).args(args);
    let output = command.output().unwrap_or_else(|error| panic!("running farm render: {error}"));
    assert_success(&output, "farm render");
    let bytes = std::fs::read(&output_path).unwrap_or_else(|error| panic!("reading the reference image: {error}"));
    cache.lock().unwrap_or_else(std::sync::PoisonError::into_inner).insert(key, bytes.clone());
    bytes
}
