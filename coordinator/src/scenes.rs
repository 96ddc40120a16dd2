//! [`Scenes`]: every bundle prepared once for each caustic quality asked of it. A submission (or a job resumed
//! after a restart) asks [`Scenes::get_or_prepare`] for the scene of its bundle: a scene made from the same files
//! (and the same caustic quality, when the job asks for one of its own) before is taken from the cache, one
//! being prepared for another submission is waited for, and a new one is loaded, validated, prepared
//! ([`PreparedScene::prepare_with`]: the octree and the caustic pass) and serialized on a blocking thread.
//! Workers cache by the blob's hash, so a second job on the same files also downloads nothing; nor does a job
//! that asks for its file's own caustic quality by name, which is prepared again into the same bytes.
//!
//! Preparing is the one step whose cost the scene file sets, so it is bounded on every side: the lights, the
//! caustic pass's beams and caustic triangles, the time and the blob's size ([`Limits`], each refusal naming
//! its flag), and how many scenes are prepared at once (`--max-preparations`; a new scene beyond them is refused
//! at once rather than queued, since a waiting submission would hold its whole upload in memory). No lock is
//! held while a scene is prepared: another scene's submission, a cached scene's, and every running job go on.
//!
//! The cache is bounded by entry count, least recently used out first. A job holds its own reference to its
//! scene, so an evicted scene stays downloadable for as long as a job needs it.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use farm_core::caustics::{CausticParams, PassOutcome};
use farm_core::render::PreparedScene;
use farm_core::scene::{CausticQuality, RenderSettings, Scene, SceneBundle};
use farm_proto::blob::{short_hex, SceneBlob, SceneHash};
use tokio::sync::{watch, OwnedSemaphorePermit, Semaphore};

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
    /// The scene's triangles, for the monitor.
    pub triangles: usize,
}

/// How a preparation ended, as every submission waiting for it sees it.
type Outcome = Result<Arc<PreparedEntry>, Arc<FarmError>>;

/// Whether a caller waits for a preparation slot or is refused when none is free.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// A client's submission: refused at once when `--max-preparations` scenes are being prepared.
    RefuseWhenBusy,
    /// A job resumed after a restart: nobody waits on it, so it waits its turn.
    WaitForOne,
}

/// The prepared scenes, and the preparations under way.
#[derive(Debug)]
pub struct Scenes {
    /// Recently prepared scenes, most recently used last.
    cache: Mutex<VecDeque<(SceneKey, Arc<PreparedEntry>)>>,
    /// The most scenes kept.
    capacity: usize,
    /// The bundles being prepared, each with where its outcome will be published: a second submission of the
    /// same new bundle waits for the first's preparation instead of preparing it again (which would take the
    /// cores twice and give the workers a second blob to download).
    preparing: Mutex<HashMap<SceneKey, watch::Receiver<Option<Outcome>>>>,
    /// One permit per preparation that may run at once (`--max-preparations`).
    slots: Arc<Semaphore>,
    /// What a scene may cost.
    limits: Limits,
}

impl Scenes {
    /// No scenes yet; at most `capacity` kept.
    pub fn new(capacity: usize, limits: Limits) -> Scenes {
        Scenes {
            cache: Mutex::new(VecDeque::new()),
            capacity,
            preparing: Mutex::new(HashMap::new()),
            slots: Arc::new(Semaphore::new(limits.max_preparations.max(1))),
            limits,
        }
    }

    /// The prepared scene of `bundle`, whose hash is `hash`, with its caustics made to `quality` (`None`:
    /// the scene file's own): the cached one made from the same files and quality, the one being prepared from
    /// them, or a new one; and whether this call prepared nothing.
    pub async fn get_or_prepare(
        self: &Arc<Self>,
        hash: BundleHash,
        bundle: Arc<SceneBundle>,
        quality: Option<CausticQuality>,
        slot: Slot,
    ) -> Result<(Arc<PreparedEntry>, bool), FarmError> {
        let key = scene_key(&hash, quality.as_ref());
        if let Some(scene) = self.get(&key) {
            return Ok((scene, true));
        }
        let waited = match slot {
            Slot::WaitForOne => Some(
                Arc::clone(&self.slots)
                    .acquire_owned()
                    .await
                    .map_err(|error| FarmError::Internal(format!("waiting to prepare the scene: {error}")))?,
            ),
            Slot::RefuseWhenBusy => None,
        };
        let (mut outcome, started) = {
            let mut preparing = self.preparing.lock().unwrap_or_else(PoisonError::into_inner);
            // Looked at again under the lock: a preparation publishes to the cache before it leaves `preparing`.
            if let Some(scene) = self.get(&key) {
                return Ok((scene, true));
            }
            match preparing.get(&key) {
                Some(outcome) => {
                    // Waiting for another's preparation takes no slot.
                    drop(waited);
                    (outcome.clone(), false)
                }
                None => {
                    let permit = match waited {
                        Some(permit) => permit,
                        None => {
                            Arc::clone(&self.slots).try_acquire_owned().map_err(|_| self.limits.preparations_busy())?
                        }
                    };
                    let (sender, outcome) = watch::channel(None);
                    preparing.insert(key, outcome.clone());
                    self.spawn_preparation(key, bundle, quality, permit, sender);
                    (outcome, true)
                }
            }
        };
        let published = outcome
            .wait_for(Option::is_some)
            .await
            .map_err(|_| FarmError::Internal("the scene's preparation ended without an outcome".into()))?;
        match published.as_ref() {
            Some(Ok(scene)) => Ok((Arc::clone(scene), !started)),
            Some(Err(error)) => Err(FarmError::Prepared(Arc::clone(error))),
            None => Err(FarmError::Internal("the scene's preparation ended without an outcome".into())),
        }
    }

    /// Prepares `bundle` in a task of its own, so that it finishes, is cached and is told to everyone waiting
    /// even when the client that asked for it goes away.
    fn spawn_preparation(
        self: &Arc<Self>,
        key: SceneKey,
        bundle: Arc<SceneBundle>,
        quality: Option<CausticQuality>,
        permit: OwnedSemaphorePermit,
        sender: watch::Sender<Option<Outcome>>,
    ) {
        let scenes = Arc::clone(self);
        tokio::spawn(async move {
            let limits = scenes.limits;
            let outcome = match tokio::task::spawn_blocking(move || prepare(&bundle, quality, &limits)).await {
                Ok(Ok(scene)) => Ok(Arc::new(scene)),
                Ok(Err(error)) => Err(Arc::new(error)),
                Err(error) => Err(Arc::new(FarmError::Internal(format!("preparing the scene: {error}")))),
            };
            if let Ok(scene) = &outcome {
                scenes.insert(key, Arc::clone(scene));
            }
            scenes.preparing.lock().unwrap_or_else(PoisonError::into_inner).remove(&key);
            drop(permit);
            // Nobody may be waiting any more (every submitter went away): nothing to tell then.
            let _ = sender.send(Some(outcome));
        });
    }

    /// The blob with this hash, if a cached scene has it.
    pub fn blob(&self, hash: &SceneHash) -> Option<SceneBlob> {
        let cache = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        cache.iter().map(|(_, scene)| &scene.blob).find(|blob| blob.hash() == hash).cloned()
    }

    /// The scene prepared under this key, marked as just used.
    fn get(&self, key: &SceneKey) -> Option<Arc<PreparedEntry>> {
        let mut cache = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        let position = cache.iter().position(|(cached, _)| cached == key)?;
        let entry = cache.remove(position)?;
        let scene = Arc::clone(&entry.1);
        cache.push_back(entry);
        Some(scene)
    }

    /// Adds a scene, evicting the least recently used beyond the capacity.
    fn insert(&self, key: SceneKey, scene: Arc<PreparedEntry>) {
        let mut cache = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        cache.retain(|(cached, _)| *cached != key);
        cache.push_back((key, scene));
        while cache.len() > self.capacity {
            cache.pop_front();
        }
    }
}

/// What a prepared scene is cached under: its bundle's hash alone for the scene file's own caustic quality, or
/// that hash and the quality a job asked for hashed together (another quality is another preparation).
type SceneKey = [u8; 32];

/// The key of `bundle_hash`'s files prepared with `quality`.
fn scene_key(bundle_hash: &BundleHash, quality: Option<&CausticQuality>) -> SceneKey {
    let Some(quality) = quality else { return *bundle_hash };
    let mut hasher = blake3::Hasher::new();
    hasher.update(b"caustic quality");
    hasher.update(bundle_hash);
    // Every knob, a field added later included: the cache lives in memory only, so the text need not be stable
    // across versions, and Rust prints each float so that it reads back as the same bits.
    hasher.update(format!("{quality:?}").as_bytes());
    *hasher.finalize().as_bytes()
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

/// Loads, prepares and serializes the scene within the limits, its caustics made to `quality` (`None`: the scene
/// file's): parsing stops at `--max-triangles`, the caustic pass at its budget, and each of the others is checked
/// as soon as what it limits is known.
fn prepare(bundle: &SceneBundle, quality: Option<CausticQuality>, limits: &Limits) -> Result<PreparedEntry, FarmError> {
    let started = Instant::now();
    let deadline = started + limits.max_prepare;
    let file = bundle.scene_name.as_str();
    let mut scene = Scene::load_limited(bundle, limits.max_triangles).map_err(|error| limits.scene_error(error))?;
    if let Some(quality) = quality {
        scene.render.caustic_quality = quality;
    }
    limits.check_lights(file, scene.lights.len())?;
    let loaded = started.elapsed();
    let base_settings = scene.render;
    let warnings = scene.warnings.clone();
    let triangles = scene.triangles.len();
    let params = CausticParams {
        quality: scene.render.caustic_quality,
        budget: limits.caustic_budget(deadline),
        ..CausticParams::default()
    };
    let prepared = PreparedScene::prepare_with(scene, &params);
    if let PassOutcome::OverBudget(limit) = prepared.caustics().stats().outcome {
        return Err(limits.caustics_error(file, limit));
    }
    // The octree is built before the pass looks at the clock.
    if Instant::now() > deadline {
        return Err(limits.prepare_time_error(file));
    }
    let built = started.elapsed();
    let caustics = *prepared.caustics().stats();
    let blob = SceneBlob::encode(&prepared)?;
    limits.check_blob(file, blob.bytes().len())?;
    tracing::info!(
        scene = %bundle.scene_name,
        triangles,
        lights = prepared.scene().lights.len(),
        caustic_beams = caustics.beams,
        caustic_triangles = caustics.caustic_triangles,
        blob = %short_hex(blob.hash()),
        blob_bytes = blob.bytes().len(),
        load_s = loaded.as_secs_f64(),
        prepare_s = (built - loaded).as_secs_f64(),
        serialize_s = (started.elapsed() - built).as_secs_f64(),
        "scene prepared"
    );
    Ok(PreparedEntry { blob, base_settings, warnings, triangles })
}
