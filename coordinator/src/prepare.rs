//! From an uploaded [`SceneBundle`] to a [`PreparedEntry`]: load and validate, build the octree (and whatever
//! else [`PreparedScene::prepare`] computes), serialize. Runs once per distinct bundle, on a blocking thread.

use std::time::Instant;

use farm_core::render::PreparedScene;
use farm_core::scene::{Scene, SceneBundle};
use farm_proto::blob::{short_hex, SceneBlob};

use crate::error::FarmError;
use crate::limits::Limits;
use crate::scene_cache::{BundleHash, PreparedEntry};

/// A hash of the bundle's main name and every file's name and bytes, lengths included so that no two bundles
/// can run together into the same byte stream.
pub fn bundle_hash(bundle: &SceneBundle) -> BundleHash {
    let mut hasher = blake3::Hasher::new();
    let mut field = |bytes: &[u8]| {
        hasher.update(&(bytes.len() as u64).to_le_bytes());
        hasher.update(bytes);
    };
    field(bundle.scene_name.as_bytes());
    for (name, bytes) in &bundle.files {
        field(name.as_bytes());
        field(bytes);
    }
    *hasher.finalize().as_bytes()
}

/// Loads, prepares and serializes the scene; parsing stops at `--max-triangles`.
pub fn prepare(bundle: &SceneBundle, limits: &Limits) -> Result<PreparedEntry, FarmError> {
    let started = Instant::now();
    let scene = Scene::load_limited(bundle, limits.max_triangles).map_err(|error| limits.scene_error(error))?;
    let loaded = started.elapsed();
    let base_settings = scene.render;
    let warnings = scene.warnings.clone();
    let triangles = scene.triangles.len();
    let prepared = PreparedScene::prepare(scene);
    let built = started.elapsed();
    let blob = SceneBlob::encode(&prepared)?;
    tracing::info!(
        scene = %bundle.scene_name,
        triangles,
        blob = %short_hex(blob.hash()),
        blob_bytes = blob.bytes().len(),
        load_s = loaded.as_secs_f64(),
        prepare_s = (built - loaded).as_secs_f64(),
        serialize_s = (started.elapsed() - built).as_secs_f64(),
        "scene prepared"
    );
    Ok(PreparedEntry { blob, base_settings, warnings, triangles })
}
