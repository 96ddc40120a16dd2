//! The real meshes in `shared/scenes/models`: triangle counts, and the same triangles in the same order as
//! `tobj` reads them (on these well-formed files the two parsers must agree exactly).

use std::io::Cursor;
use std::path::{Path, PathBuf};

use farm_core::scene::{load_obj_triangles, Scene, SceneBundle};
use glam::Vec3;

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/models")
}

const COUNTS: [(&str, usize); 7] = [
    ("stanford-bunny.obj", 69451),
    ("nefertiti.obj", 99938),
    ("fandisk.obj", 12946),
    ("teapot.obj", 6320),
    ("spot.obj", 5856),
    ("cow.obj", 5804),
    ("suzanne.obj", 968),
];

/// The triangles as `tobj` gives them with triangulation, concatenating its models in order.
fn tobj_triangles(path: &Path) -> Vec<[Vec3; 3]> {
    let bytes = std::fs::read(path).expect("the model");
    let options = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _) = tobj::load_obj_buf(&mut Cursor::new(bytes), &options, |_| Err(tobj::LoadError::OpenFileFailed))
        .expect("tobj reads the model");
    let mut triangles = Vec::new();
    for model in models {
        let mesh = model.mesh;
        let position = |index: u32| {
            let start = index as usize * 3;
            Vec3::from_slice(&mesh.positions[start..start + 3])
        };
        for corners in mesh.indices.chunks_exact(3) {
            triangles.push([position(corners[0]), position(corners[1]), position(corners[2])]);
        }
    }
    triangles
}

#[test]
fn every_model_has_its_triangle_count_and_matches_tobj() {
    for (name, count) in COUNTS {
        let path = models().join(name);
        let mesh = load_obj_triangles(&path).unwrap_or_else(|error| panic!("{name}: {error}"));
        assert_eq!(mesh.positions.len(), count, "{name}");
        let reference = tobj_triangles(&path);
        assert_eq!(reference.len(), count, "{name} through tobj");
        if let Some(index) = (0..count).find(|&index| mesh.positions[index] != reference[index]) {
            panic!("{name}: triangle {index} is {:?}, tobj has {:?}", mesh.positions[index], reference[index]);
        }
        for warning in &mesh.warnings {
            assert!(warning.starts_with(&format!("{name}: ")), "{warning}");
        }
    }
}

#[test]
fn models_load_as_a_scene_from_files_in_other_directories() {
    // A scene in scenes/ referring to ../models/, as the shared scenes are laid out; the models are copied so
    // the test can add a material library next to one.
    let root = std::env::temp_dir().join(format!("farm-scene-models-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("scenes")).expect("scenes/");
    std::fs::create_dir_all(root.join("models")).expect("models/");
    let suzanne = std::fs::read_to_string(models().join("suzanne.obj")).expect("suzanne");
    let with_material = format!("mtllib suzanne.mtl\nmtllib ../missing/lib.mtl\nusemtl skin\n{suzanne}");
    std::fs::write(root.join("models/suzanne.obj"), with_material).expect("write");
    std::fs::write(root.join("models/suzanne.mtl"), "newmtl skin\nKd 0.9 0.6 0.5\n").expect("write");
    std::fs::copy(models().join("cow.obj"), root.join("models/cow.obj")).expect("copy");
    let scene_toml = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
                      [[light]]\nposition = [3, 3, 3]\n\
                      [[mesh]]\nobj = \"../models/suzanne.obj\"\n\
                      [[mesh]]\nobj = \"./../models/./cow.obj\"\nscale = 0.5\n\
                      [[mesh]]\nobj = \"../scenes/../models/suzanne.obj\"\ntranslate = [2, 0, 0]\n";
    std::fs::write(root.join("scenes/scene.toml"), scene_toml).expect("write");

    let bundle = SceneBundle::from_scene_file(&root.join("scenes/scene.toml")).expect("bundle");
    let names: Vec<&str> = bundle.files.keys().map(String::as_str).collect();
    assert_eq!(names, ["../models/cow.obj", "../models/suzanne.mtl", "../models/suzanne.obj", "scene.toml"]);
    assert_eq!(bundle.scene_name, "scene.toml");
    let expected_size: u64 = bundle.files.values().map(|bytes| bytes.len() as u64).sum();
    assert_eq!(bundle.total_bytes(), expected_size);
    assert_eq!(bundle.get("scene.toml"), Some(scene_toml.as_bytes()));

    // Loading needs only the bundle: the files can go.
    std::fs::remove_dir_all(&root).expect("clean up");
    let scene = Scene::load(&bundle).expect("loads");
    assert_eq!(scene.triangles.len(), 968 + 5804 + 968);
    let skin = &scene.materials[scene.triangles[0].material as usize];
    assert_eq!(skin.kd, Vec3::new(0.9, 0.6, 0.5));
    let cow = &scene.materials[scene.triangles[968].material as usize];
    assert_eq!(cow.name, "default");
    // Translated by 2 in f64 before the anchor is subtracted, so equal to the f32 sum up to its rounding.
    let moved = scene.triangles[968 + 5804].positions[0] - (scene.triangles[0].positions[0] + Vec3::X * 2.0);
    assert!(moved.abs().max_element() < 1e-6, "{moved}");
    let missing = "../models/suzanne.obj: material library \"../missing/lib.mtl\" not found";
    assert!(scene.warnings.iter().any(|warning| warning.starts_with(missing)), "{:?}", scene.warnings);
    // Suzanne has normals on every corner.
    assert!(scene.triangles[..968].iter().all(|triangle| triangle.normals.is_some()));

    // A bundle survives serialization unchanged, as it will over the network.
    let text = toml::to_string(&bundle).expect("serialize");
    let back: SceneBundle = toml::from_str(&text).expect("deserialize");
    assert_eq!(back, bundle);
}
