//! [`SceneCache`]: prepared scenes by the bundle they were made from, so a second job on the same files builds
//! nothing, and the workers, who cache by the blob's hash, download nothing.
//!
//! Bounded by entry count, least recently used out first. A job holds its own reference to its scene, so an
//! evicted scene stays downloadable for as long as a job needs it.

use std::collections::VecDeque;
use std::sync::Arc;

use farm_core::scene::RenderSettings;
use farm_proto::blob::{SceneBlob, SceneHash};

/// A hash of a scene bundle's names and bytes: the cache key.
pub type BundleHash = [u8; 32];

/// A scene loaded, prepared and serialized, with what jobs need to know about it.
#[derive(Debug)]
pub struct PreparedEntry {
    /// The prepared scene as workers download it.
    pub blob: SceneBlob,
    /// The scene file's `[render]` settings, which a job's overrides start from.
    pub base_settings: RenderSettings,
    /// The loading warnings, shown to every client that submits the scene.
    pub warnings: Vec<String>,
    /// Triangles in the scene, for logs.
    pub triangles: usize,
}

/// Recently used prepared scenes.
#[derive(Debug)]
pub struct SceneCache {
    /// Most recently used last.
    entries: VecDeque<(BundleHash, Arc<PreparedEntry>)>,
    /// The most entries kept.
    capacity: usize,
}

impl SceneCache {
    /// An empty cache keeping at most `capacity` scenes.
    pub fn new(capacity: usize) -> SceneCache {
        SceneCache { entries: VecDeque::new(), capacity }
    }

    /// The scene prepared from this bundle, marked as just used.
    pub fn get(&mut self, bundle: &BundleHash) -> Option<Arc<PreparedEntry>> {
        let position = self.entries.iter().position(|(hash, _)| hash == bundle)?;
        let entry = self.entries.remove(position)?;
        let scene = Arc::clone(&entry.1);
        self.entries.push_back(entry);
        Some(scene)
    }

    /// Adds a scene, evicting the least recently used beyond the capacity.
    pub fn insert(&mut self, bundle: BundleHash, scene: Arc<PreparedEntry>) {
        self.entries.retain(|(hash, _)| *hash != bundle);
        self.entries.push_back((bundle, scene));
        while self.entries.len() > self.capacity {
            self.entries.pop_front();
        }
    }

    /// The blob with this hash, if a cached scene has it.
    pub fn blob(&self, hash: &SceneHash) -> Option<&SceneBlob> {
        self.entries.iter().map(|(_, scene)| &scene.blob).find(|blob| blob.hash() == hash)
    }
}
