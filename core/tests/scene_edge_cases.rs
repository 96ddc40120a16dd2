//! Every OBJ in `shared/scenes/obj-edge-cases` (tinyobjloader's test files) has a stated outcome: loaded
//! with a given triangle count, or rejected with an error naming the file. A change in behaviour, a panic, or
//! a new file without a stated outcome fails the test.

use std::collections::BTreeMap;
use std::panic::catch_unwind;
use std::path::{Path, PathBuf};

use farm_core::scene::{load_obj_triangles, Scene, SceneBundle, SceneError};
use glam::Vec3;

fn edge_cases() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/obj-edge-cases")
}

/// What each file must do.
enum Outcome {
    /// Loads with this many triangles.
    Loads(usize),
    /// Fails with a message containing this (besides the file name).
    Fails(&'static str),
}

fn expected() -> BTreeMap<&'static str, Outcome> {
    use Outcome::{Fails, Loads};
    BTreeMap::from([
        // 18 quads (the front wall's face is commented out).
        ("cornell_box.obj", Loads(36)),
        ("cube.obj", Loads(12)),
        // `f 1` and `f 8 7`: faces with fewer than three vertices.
        ("invalid-face-definition.obj", Fails("line 15: face has 1 vertex; a face needs at least 3")),
        ("issue-140-zero-face-idx.obj", Fails("line 16: face index 0 is invalid")),
        // The same box with its `mtllib` commented out: loads, with default materials.
        ("missing_material_file.obj", Loads(36)),
        ("pbr-mat-ext.obj", Loads(2)),
        ("refl.obj", Loads(12)),
        // `v nan -nan nan` on line 12, then `inf` and MSVC's `1.#IND` / `1.#INF`.
        ("test-nan.obj", Fails("line 12: vertex 1 has a NaN coordinate")),
        ("tr-and-d-issue-43.obj", Loads(400)),
    ])
}

/// The OBJ loaded as a scene, from a bundle holding the OBJ, its material libraries and a scene file.
fn load_as_scene(path: &Path) -> Result<Scene, SceneError> {
    let obj_bundle = SceneBundle::from_obj_file(path)?;
    let scene_toml = format!(
        "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[[light]]\nposition = [0, 5, 5]\n\
         [[mesh]]\nobj = {:?}\nscale = 2\nrotate = [10, 20, 30]\n",
        obj_bundle.scene_name
    );
    let mut files = obj_bundle.files;
    files.insert("scene.toml".into(), scene_toml.into_bytes());
    Scene::load(&SceneBundle::from_memory("scene.toml", files)?)
}

#[test]
fn every_edge_case_file_has_its_expected_outcome_and_nothing_panics() {
    let expected = expected();
    let mut seen = Vec::new();
    let mut entries: Vec<PathBuf> = std::fs::read_dir(edge_cases())
        .expect("the edge-case directory")
        .map(|entry| entry.expect("a directory entry").path())
        .filter(|path| path.extension().is_some_and(|extension| extension == "obj"))
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().and_then(|name| name.to_str()).expect("UTF-8 name").to_owned();
        let outcome = expected
            .get(name.as_str())
            .unwrap_or_else(|| panic!("{name} is new: state its expected outcome in this test"));
        let triangles = catch_unwind(|| load_obj_triangles(&path)).unwrap_or_else(|_| panic!("{name} panicked"));
        let scene = catch_unwind(|| load_as_scene(&path)).unwrap_or_else(|_| panic!("{name} panicked as a scene"));
        match outcome {
            Outcome::Loads(count) => {
                let triangles = triangles.unwrap_or_else(|error| panic!("{name}: {error}"));
                assert_eq!(triangles.positions.len(), *count, "{name}");
                let scene = scene.unwrap_or_else(|error| panic!("{name} as a scene: {error}"));
                assert_eq!(scene.triangles.len(), *count, "{name} as a scene");
            }
            Outcome::Fails(part) => {
                for result in [triangles.map(|_| ()), scene.map(|_| ())] {
                    let message = result.expect_err(&name).to_string();
                    assert!(message.starts_with(&format!("{name}: ")), "{message:?} should name {name}");
                    assert!(message.contains(part), "{message:?} should contain {part:?}");
                }
            }
        }
        seen.push(name);
    }
    let missing: Vec<&&str> = expected.keys().filter(|name| !seen.iter().any(|seen| seen == *name)).collect();
    assert!(missing.is_empty(), "files expected but not found: {missing:?}");
}

#[test]
fn materials_of_the_edge_cases_map_as_documented() {
    let scene = load_as_scene(&edge_cases().join("cornell_box.obj")).expect("loads");
    let names: Vec<&str> = scene.materials.iter().map(|material| material.name.as_str()).collect();
    // In order of first use; the front wall's blue has no face.
    assert_eq!(names, ["white", "light", "green", "red"], "{:?}", scene.materials);
    let light = &scene.materials[1];
    assert_eq!((light.ka, light.kd), (Vec3::splat(20.0), Vec3::ONE));
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);

    // `d 0.75` and `Tr 0.5` in both orders: `d` wins, and (illum 2 by default) 1 - d becomes kt.
    let scene = load_as_scene(&edge_cases().join("tr-and-d-issue-43.obj")).expect("loads");
    assert_eq!(scene.materials.len(), 2);
    for material in &scene.materials {
        assert_eq!(material.kt, Vec3::splat(0.25), "{}", material.name);
    }

    // No material library at all: every face gets the default, with a warning per unknown name.
    let scene = load_as_scene(&edge_cases().join("missing_material_file.obj")).expect("loads");
    assert_eq!(scene.materials.len(), 1);
    assert_eq!(scene.materials[0].name, "default");
    assert!(scene.warnings.iter().any(|warning| warning.contains("usemtl \"white\"")), "{:?}", scene.warnings);
}
