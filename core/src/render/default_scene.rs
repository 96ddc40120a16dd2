//! The scene `farm render` draws without a scene file: a Cornell box (the original's measurements, open at
//! the front) with a mirror block, a glass ball on the floor and a point light under the ceiling, placed so
//! that both caustics show: the mirror's on the ceiling and walls, the ball's in its shadow. Its
//! files, in `core/assets/default-scene/` (where `SOURCES.md` says where the geometry comes from), are compiled
//! into the binary and loaded through the same [`SceneBundle`] path as any scene, so the binary needs no files
//! and the scene is checked like any other.

use crate::scene::{Scene, SceneBundle, SceneError};

/// The name of the default scene's TOML inside its bundle, and so in any message about it.
pub const DEFAULT_SCENE_NAME: &str = "default-scene/scene.toml";

/// The default scene's files, by bundle name.
const FILES: [(&str, &[u8]); 6] = [
    (DEFAULT_SCENE_NAME, include_bytes!("../../assets/default-scene/scene.toml")),
    ("default-scene/room.obj", include_bytes!("../../assets/default-scene/room.obj")),
    ("default-scene/room.mtl", include_bytes!("../../assets/default-scene/room.mtl")),
    ("default-scene/short_block.obj", include_bytes!("../../assets/default-scene/short_block.obj")),
    ("default-scene/tall_block.obj", include_bytes!("../../assets/default-scene/tall_block.obj")),
    ("default-scene/glass_sphere.obj", include_bytes!("../../assets/default-scene/glass_sphere.obj")),
];

/// The default scene's files as a bundle, e.g. to ship to a farm.
pub fn default_scene_bundle() -> Result<SceneBundle, SceneError> {
    SceneBundle::from_memory(DEFAULT_SCENE_NAME, FILES.iter().map(|(name, bytes)| ((*name).to_owned(), bytes.to_vec())))
}

/// The default scene, loaded.
pub fn default_scene() -> Result<Scene, SceneError> {
    Scene::load(&default_scene_bundle()?)
}
