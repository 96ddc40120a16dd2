//! [`PreparedScene`]: a loaded scene with everything rendering needs precomputed, built once and then only read.
//!
//! It is what a render farm ships to its workers (serialized, e.g. with bincode), so it holds only what
//! depends on the scene itself: per-job settings (image size, samples, bounce limit) are passed to
//! [`render_tile`](super::render_tile) instead, and one prepared scene serves every job over it. The caustic
//! pass is part of preparing, with the scene file's `caustics`, `falloff`, `max_depth` and caustic quality: a job
//! that asks for another bounce limit still gets the scene's caustics, and one with `caustics = "off"` does not
//! show them; one that asks for another caustic quality needs the scene prepared again.
//!
//! Every coordinate in it is relative to the scene's anchor ([`PreparedScene::anchor`], f64 world coordinates,
//! by default the scene file's eye), and so is the camera a job renders with
//! ([`RenderSettings::camera`](crate::scene::RenderSettings::camera)): one prepared scene serves any framing,
//! each expressed relative to the same anchor ([`crate::scene::WorldCamera::relative_to`]).

use serde::{Deserialize, Serialize};

use crate::caustics::{trace_caustics, CausticMap, CausticParams};
use crate::octree::{Octree, OctreeParams};
use crate::scene::Scene;

/// A scene, its octree and its caustics. The fields are private so that nothing can change one without the
/// others after [`PreparedScene::prepare`]; rendering takes it by shared reference from any number of threads.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PreparedScene {
    /// The triangles, materials, lights, camera and the scene file's render settings.
    scene: Scene,
    /// The octree over `scene`'s triangles, indexed as they are.
    octree: Octree,
    /// The caustic triangles on the receivers, from the caustic pass over `scene` and `octree`.
    caustics: CausticMap,
}

impl PreparedScene {
    /// Builds the octree over the scene's triangles with the default parameters, then runs the caustic pass
    /// to the scene's own caustic quality (its `caustic_*` keys) on all cores.
    pub fn prepare(scene: Scene) -> PreparedScene {
        let params = CausticParams { quality: scene.render.caustic_quality, ..CausticParams::default() };
        PreparedScene::prepare_with(scene, &params)
    }

    /// Like [`PreparedScene::prepare`], with the caustic pass's parameters given (its thread count among them,
    /// which never changes the result). The scene's settings then name the quality its caustics were made with,
    /// so a job's settings that start from them ask for these caustics.
    pub fn prepare_with(mut scene: Scene, caustics: &CausticParams) -> PreparedScene {
        scene.render.caustic_quality = caustics.quality;
        let octree = Octree::build(&scene.triangle_positions(), OctreeParams::default());
        let caustics = trace_caustics(&scene, &octree, caustics);
        PreparedScene { scene, octree, caustics }
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The world point every coordinate of the prepared scene (and of a job's camera) is relative to.
    pub fn anchor(&self) -> glam::DVec3 {
        self.scene.anchor
    }

    /// The octree over the scene's triangles, with its build statistics.
    pub fn octree(&self) -> &Octree {
        &self.octree
    }

    /// The caustics, with the statistics of the pass that made them.
    pub fn caustics(&self) -> &CausticMap {
        &self.caustics
    }
}
