//! [`PreparedScene`]: a loaded scene with everything rendering needs precomputed, built once and then only read.
//!
//! It is what a render farm ships to its workers (serialized, e.g. with bincode), so it holds only what
//! depends on the scene itself: per-job settings (image size, samples, bounce limit) are passed to
//! [`render_tile`](super::render_tile) instead, and one prepared scene serves every job over it.

use serde::{Deserialize, Serialize};

use crate::octree::{Octree, OctreeParams};
use crate::scene::Scene;

/// A scene and its octree. The fields are private so that nothing can change one without the other after
/// [`PreparedScene::prepare`]; rendering takes it by shared reference from any number of threads.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PreparedScene {
    /// The triangles, materials, lights, camera and the scene file's render settings.
    scene: Scene,
    /// The octree over `scene`'s triangles, indexed as they are.
    octree: Octree,
}

impl PreparedScene {
    /// Builds the octree over the scene's triangles with the default parameters.
    pub fn prepare(scene: Scene) -> PreparedScene {
        let octree = Octree::build(&scene.triangle_positions(), OctreeParams::default());
        PreparedScene { scene, octree }
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The octree over the scene's triangles, with its build statistics.
    pub fn octree(&self) -> &Octree {
        &self.octree
    }
}
