//! [`Scenes`]: every bundle prepared once. A submission (or a job resumed after a restart) asks
//! [`Scenes::get_or_prepare`] for the scene of its bundle: a scene made from the same files before is taken from
//! the cache, and a new one is loaded, validated, prepared ([`PreparedScene::prepare`]: the octree and the
//! caustic pass) and serialized, on a blocking thread, while the farm goes on. Workers cache by the blob's hash,
//! so a second job on the same files also downloads nothing.
//!
//! The cache is bounded by entry count, least recently used out first. A job holds its own reference to its
//! scene, so an evicted scene stays downloadable for as long as a job needs it.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use farm_core::render::PreparedScene;
use farm_core::scene::{RenderSettings, Scene, SceneBundle};
use farm_proto::blob::{short_hex, SceneBlob, SceneHash};

use crate::error::FarmError;
use crate::ids::BundleHash;
use crate::limits::Limits;

/// A scene loaded, prepared and serialized, with what jobs need to know about it.
#[derive(Debug)]
pub struct PreparedEntry {
    /// The prepared scene as workers download it.
    pub blob: SceneBlob,
    /// The scene file's `[render]` settings, which a job's overrides start from.
    pub base_settings: RenderSettings,
    /// The loading warnings, shown to every client that submits the scene.
    pub warnings: Vec<String>,
}

/// The prepared scenes, and the one preparation at a time.
#[derive(Debug)]
pub struct Scenes {
    /// Recently prepared scenes, most recently used last.
    cache: Mutex<VecDeque<(BundleHash, Arc<PreparedEntry>)>>,
    /// The most scenes kept.
    capacity: usize,
    /// Held while a scene is prepared, so two submissions of the same new scene prepare it once (the second
    /// finds it cached) rather than twice: preparing takes every core, and the second preparation would be
    /// wasted work and a second blob for the workers to download.
    preparing: tokio::sync::Mutex<()>,
    /// Where parsing stops (`--max-triangles`).
    limits: Limits,
}

impl Scenes {
    /// No scenes yet; at most `capacity` kept.
    pub fn new(capacity: usize, limits: Limits) -> Scenes {
        Scenes { cache: Mutex::new(VecDeque::new()), capacity, preparing: tokio::sync::Mutex::new(()), limits }
    }

    /// The prepared scene of `bundle`, whose hash is `key`: the cached one made from the same files, or a new
    /// one; and whether it was cached.
    pub async fn get_or_prepare(
        &self,
        key: BundleHash,
        bundle: Arc<SceneBundle>,
    ) -> Result<(Arc<PreparedEntry>, bool), FarmError> {
        let preparing = self.preparing.lock().await;
        if let Some(scene) = self.get(&key) {
            return Ok((scene, true));
        }
        let limits = self.limits;
        let scene = tokio::task::spawn_blocking(move || prepare(&bundle, &limits))
            .await
            .map_err(|error| FarmError::Internal(format!("preparing the scene: {error}")))??;
        let scene = Arc::new(scene);
        self.insert(key, Arc::clone(&scene));
        drop(preparing);
        Ok((scene, false))
    }

    /// The blob with this hash, if a cached scene has it.
    pub fn blob(&self, hash: &SceneHash) -> Option<SceneBlob> {
        let cache = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        cache.iter().map(|(_, scene)| &scene.blob).find(|blob| blob.hash() == hash).cloned()
    }

    /// The scene prepared from this bundle, marked as just used.
    fn get(&self, bundle: &BundleHash) -> Option<Arc<PreparedEntry>> {
        let mut cache = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        let position = cache.iter().position(|(hash, _)| hash == bundle)?;
        let entry = cache.remove(position)?;
        let scene = Arc::clone(&entry.1);
        cache.push_back(entry);
        Some(scene)
    }

    /// Adds a scene, evicting the least recently used beyond the capacity.
    fn insert(&self, bundle: BundleHash, scene: Arc<PreparedEntry>) {
        let mut cache = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        cache.retain(|(hash, _)| *hash != bundle);
        cache.push_back((bundle, scene));
        while cache.len() > self.capacity {
            cache.pop_front();
        }
    }
}

/// The bundle's hash, on a blocking thread (a bundle may be hundreds of megabytes).
pub async fn hash_bundle(bundle: &Arc<SceneBundle>) -> Result<BundleHash, FarmError> {
    let hashing = Arc::clone(bundle);
    tokio::task::spawn_blocking(move || bundle_hash(&hashing))
        .await
        .map_err(|error| FarmError::Internal(format!("hashing the scene: {error}")))
}

/// A hash of the bundle's main name and every file's name and bytes, lengths included so that no two bundles
/// can run together into the same byte stream.
fn bundle_hash(bundle: &SceneBundle) -> BundleHash {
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
fn prepare(bundle: &SceneBundle, limits: &Limits) -> Result<PreparedEntry, FarmError> {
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
    Ok(PreparedEntry { blob, base_settings, warnings })
}
