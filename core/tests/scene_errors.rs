//! Bad input: each case checks the error's message, which is what the user sees.

use std::path::PathBuf;

use farm_core::scene::{Scene, SceneBundle, SceneError};

const CAMERA: &str = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n";
const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

/// Loads `scene_toml` (as `scene.toml`) with `obj` as `mesh.obj`.
fn load(scene_toml: &str, obj: &str) -> Result<Scene, SceneError> {
    let files =
        [("scene.toml".to_string(), scene_toml.as_bytes().to_vec()), ("mesh.obj".to_string(), obj.as_bytes().to_vec())];
    Scene::load(&SceneBundle::from_memory("scene.toml", files)?)
}

/// A scene with the usual camera and one mesh, plus `extra` TOML.
fn scene_with(extra: &str) -> String {
    format!("{CAMERA}{extra}\n[[mesh]]\nobj = \"mesh.obj\"\n")
}

/// The message of the error that loading `obj` as the only mesh gives.
fn obj_error(obj: &str) -> String {
    match load(&scene_with(""), obj) {
        Ok(scene) => panic!("expected an error, got {} triangles", scene.triangles.len()),
        Err(error) => error.to_string(),
    }
}

/// The message of the error that loading the scene `extra` gives.
fn scene_error(extra: &str) -> String {
    match load(&scene_with(extra), TRIANGLE) {
        Ok(_) => panic!("expected an error for {extra:?}"),
        Err(error) => error.to_string(),
    }
}

fn assert_contains(message: &str, parts: &[&str]) {
    for part in parts {
        assert!(message.contains(part), "{message:?} should contain {part:?}");
    }
    assert!(!message.contains('\n'), "{message:?} should be one line");
}

/// A fresh directory under the system's temporary directory.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("farm-scene-errors-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temporary directory");
    dir
}

#[test]
fn a_missing_obj_file_names_the_scene_file_and_the_path() {
    let dir = temp_dir("missing-obj");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, format!("{CAMERA}[[mesh]]\nobj = \"models/missing.obj\"\n")).expect("write");
    let message = Scene::from_file(&scene).expect_err("missing OBJ").to_string();
    let looked_for = dir.join("models/missing.obj");
    assert_contains(
        &message,
        &["scene.toml: mesh \"models/missing.obj\" not found (looked for ", &looked_for.display().to_string()],
    );
    assert!(message.starts_with("scene.toml: "), "{message}");
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn a_mesh_missing_from_an_uploaded_bundle_is_an_error() {
    let files = [("scene.toml".to_string(), scene_with("").into_bytes())];
    let bundle = SceneBundle::from_memory("scene.toml", files).expect("valid bundle");
    let message = Scene::load(&bundle).expect_err("no mesh.obj").to_string();
    assert_eq!(message, "scene.toml: mesh \"mesh.obj\" is not in the scene bundle");
}

#[test]
fn a_missing_scene_file_names_it() {
    let dir = temp_dir("missing-scene");
    let message = Scene::from_file(&dir.join("nope.toml")).expect_err("missing").to_string();
    assert_contains(&message, &["nope.toml", "scene file not found"]);
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn an_unknown_key_names_the_line_and_the_table() {
    let message = scene_error("[[light]]\nposition = [1, 1, 1]\n\n[[light]]\nposition = [1, 2, 3]\ncolour = [1, 0, 0]");
    // The camera takes lines 1-4, so `colour` is on line 10.
    assert_contains(&message, &["scene.toml: line 10, column 1: ", "unknown key `colour`", "(in [[light]] #2)"]);
}

#[test]
fn an_unknown_top_level_table_and_a_type_error_are_reported_with_their_line() {
    assert_contains(&scene_error("[lights]\nposition = [0, 0, 0]"), &["scene.toml: line 5, column ", "lights"]);
    assert_contains(
        &scene_error("[render]\nwidth = \"wide\""),
        &["scene.toml: line 6, column ", "u32", "(in [render])"],
    );
    assert_contains(
        &scene_error("[render]\nambient = [1, 2]"),
        &["scene.toml: line 6, column ", "a number or an array of three numbers"],
    );
}

#[test]
fn a_nan_coordinate_is_an_error_with_the_line() {
    let message = obj_error("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
    assert_contains(&message, &["mesh.obj: line 3: ", "vertex 3 has a NaN coordinate"]);
    let message = obj_error("v 0 0 0\nv 1.#IND 0 0\nv 0 1 0\nf 1 2 3\n");
    assert_contains(&message, &["mesh.obj: line 2: ", "NaN"]);
}

#[test]
fn an_infinite_coordinate_is_an_error_with_the_line() {
    let message = obj_error("v 0 0 0\nv 1 -inf 0\nv 0 1 0\nf 1 2 3\n");
    assert_contains(&message, &["mesh.obj: line 2: ", "vertex 2 has an infinite coordinate (-inf)"]);
    // Finite in f64, but too large for f32, which every coordinate ends up in.
    let message = obj_error("v 0 0 0\nv 1 0 0\nv 0 1e39 0\nf 1 2 3\n");
    assert_contains(&message, &["mesh.obj: line 3: ", "vertex 3 has a coordinate beyond the range of f32 (1e39)"]);
}

#[test]
fn a_face_index_out_of_range_names_the_line_and_the_count() {
    let message = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 40\n");
    assert_eq!(message, "mesh.obj: line 4: face index 40 out of range (the file has 3 vertices)");
    let message = obj_error("v 0 0 0\nv 1 0 0\nf -3 -2 -1\nv 0 1 0\n");
    assert_contains(&message, &["mesh.obj: line 3: face index -3 out of range", "only 2 vertices"]);
    let message = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//2\n");
    assert_contains(&message, &["mesh.obj: line 5: normal index 2 out of range (the file has 1 normals)"]);
    let message = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/7\n");
    assert_contains(&message, &["mesh.obj: line 5: texture coordinate index 7 out of range"]);
}

#[test]
fn a_positive_index_may_refer_forward() {
    let scene = load(&scene_with(""), "f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").expect("forward reference");
    assert_eq!(scene.triangles.len(), 1);
}

#[test]
fn a_face_index_of_zero_is_an_error() {
    let message = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    assert_eq!(message, "mesh.obj: line 4: face index 0 is invalid: OBJ indices start at 1");
    let message = obj_error("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//0 2//1 3//1\n");
    assert_contains(&message, &["mesh.obj: line 5: normal index 0 is invalid"]);
}

#[test]
fn malformed_faces_are_errors() {
    assert_contains(
        &obj_error("v 0 0 0\nv 1 0 0\nf 1 2\n"),
        &["mesh.obj: line 3: face has 2 vertices; a face needs at least 3"],
    );
    assert_contains(&obj_error("v 0 0 0\nf 1/2/3/4 1 1\n"), &["mesh.obj: line 2: ", "1/2/3/4"]);
    assert_contains(&obj_error("v 0 0 0\nf 1 x 1\n"), &["mesh.obj: line 2: ", "\"x\" is not an integer"]);
    assert_contains(&obj_error("v 0 0\n"), &["mesh.obj: line 1: vertex needs three numbers"]);
}

#[test]
fn lines_and_points_are_skipped_with_a_count() {
    let obj = format!("{TRIANGLE}l 1 2\nl 1 2 3\np 1\nf 3 2 1\n");
    let scene = load(&scene_with("[[light]]\nposition = [0, 0, 5]"), &obj).expect("loads");
    assert_eq!(scene.triangles.len(), 2, "an `l` with three vertices is not a triangle");
    assert_eq!(
        scene.warnings,
        [
            "mesh.obj: 2 line (l) statements skipped: only faces are rendered",
            "mesh.obj: 1 point (p) statement skipped: only faces are rendered",
        ]
    );
}

#[test]
fn zero_area_triangles_are_kept_flagged_and_warned_about() {
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\nf 1 1 3\nf 3 2 1\n";
    let scene = load(&scene_with("[[light]]\nposition = [0, 0, 5]"), obj).expect("loads");
    let flags: Vec<bool> = scene.triangles.iter().map(|t| t.degenerate).collect();
    assert_eq!(flags, [false, true, true, false]);
    assert_eq!(scene.warnings, ["mesh.obj: 2 zero-area triangles dropped from the octree"]);
    assert_eq!(scene.triangle_positions().len(), 4, "indices stay those of the file");
}

#[test]
fn zero_area_is_decided_after_the_transform() {
    // A fine triangle whose area underflows to zero in f32 once the mesh is scaled down; this mesh comes
    // before the unscaled one.
    let extra = "[[light]]\nposition = [0, 0, 5]\n[[mesh]]\nobj = \"mesh.obj\"\nscale = 1e-25";
    let scene = load(&scene_with(extra), TRIANGLE).expect("loads");
    let flags: Vec<bool> = scene.triangles.iter().map(|t| t.degenerate).collect();
    assert_eq!(flags, [true, false]);
    assert_eq!(scene.warnings, ["mesh.obj: 1 zero-area triangle dropped from the octree"]);
}

#[test]
fn bad_normals_are_no_error_but_drop_the_triangles_normals() {
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 0 0 0\nvn nan 0 1\n\
               f 1//1 2//1 3//1\nf 1//1 2//2 3//1\nf 1//3 2//1 3//1\nf 1//1 2 3//1\n";
    let scene = load(&scene_with("[[light]]\nposition = [0, 0, 5]"), obj).expect("loads");
    let has_normals: Vec<bool> = scene.triangles.iter().map(|t| t.normals.is_some()).collect();
    assert_eq!(has_normals, [true, false, false, false]);
}

#[test]
fn an_empty_scene_is_an_error() {
    let message = obj_error("# nothing but vertices\nv 0 0 0\nv 1 0 0\nv 0 1 0\n");
    assert_eq!(message, "scene.toml: the scene has no triangles (1 mesh(es) loaded, all empty)");
    let message = match load(CAMERA, TRIANGLE) {
        Ok(_) => panic!("a scene without meshes should fail"),
        Err(error) => error.to_string(),
    };
    assert_contains(&message, &["scene.toml: [[mesh]]: ", "at least one"]);
}

#[test]
fn spp_must_be_a_perfect_square_in_range() {
    assert_eq!(
        scene_error("[render]\nspp = 10"),
        "scene.toml: [render] spp: 10 is not a perfect square (use 1, 4, 9, 16, 25, ...)"
    );
    assert_contains(&scene_error("[render]\nspp = 0"), &["[render] spp: 0 is not in 1..=4096"]);
    assert_contains(&scene_error("[render]\nspp = 4225"), &["[render] spp: 4225 is not in 1..=4096"]);
    assert!(load(&scene_with("[render]\nspp = 4096"), TRIANGLE).is_ok());
}

#[test]
fn width_and_height_must_be_in_range() {
    assert_eq!(scene_error("[render]\nwidth = 0"), "scene.toml: [render] width: 0 is not in 1..=65536");
    assert_eq!(
        scene_error("[render]\nwidth = 1000000000"),
        "scene.toml: [render] width: 1000000000 is not in 1..=65536"
    );
    assert_contains(&scene_error("[render]\nheight = 65537"), &["[render] height: 65537"]);
    // Too large even for the type: still a clear error with the line.
    assert_contains(&scene_error("[render]\nwidth = 10000000000000"), &["scene.toml: line 6, column "]);
    assert_contains(&scene_error("[render]\nwidth = -1"), &["scene.toml: line 6, column "]);
}

#[test]
fn an_unknown_material_name_is_an_error() {
    let extra = "[material.gold]\nkd = 0.5\n[[mesh]]\nobj = \"mesh.obj\"\nmaterial = \"glod\"";
    assert_eq!(
        scene_error(extra),
        "scene.toml: [[mesh]] #1 material: \"glod\" is not defined by a [material.NAME] table (defined: gold)"
    );
}

#[test]
fn the_camera_must_make_sense() {
    let camera = |body: &str| {
        let text = format!("[camera]\n{body}\n[[mesh]]\nobj = \"mesh.obj\"\n");
        match load(&text, TRIANGLE) {
            Ok(_) => panic!("expected an error for {body:?}"),
            Err(error) => error.to_string(),
        }
    };
    assert_eq!(
        camera("eye = [1, 2, 3]\nlook_at = [1, 2, 3]\nfov_y = 40"),
        "scene.toml: [camera] look_at: equals eye [1, 2, 3], so there is no view direction"
    );
    assert_contains(
        &camera("eye = [0, 5, 0]\nlook_at = [0, 0, 0]\nfov_y = 40"),
        &["[camera] up: [0, 1, 0] is zero or parallel to the view direction"],
    );
    assert_contains(&camera("eye = [0, 0, 5]\nlook_at = [0, 0, 0]\nup = [0, 0, 0]\nfov_y = 40"), &["[camera] up"]);
    for fov in ["0", "180", "-5", "nan", "inf"] {
        assert_contains(&camera(&format!("eye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = {fov}")), &["[camera] fov_y"]);
    }
    assert_contains(&camera("eye = [0, 0, 5]\nlook_at = [0, 0, 0]"), &["scene.toml: ", "missing field `fov_y`"]);
}

#[test]
fn numbers_must_be_finite_and_in_range() {
    let cases = [
        ("[[light]]\nposition = [0, nan, 0]", "[[light]] #1 position: [0, NaN, 0] is not a finite number"),
        ("[[light]]\nposition = [0, 0, 0]\nintensity = -1", "[[light]] #1 intensity: -1 is negative"),
        ("[[light]]\nposition = [0, 0, 0]\ncolor = -0.5", "[[light]] #1 color: "),
        ("[render]\nmax_depth = 65", "[render] max_depth: 65 is more than 64"),
        ("[render]\nambient = inf", "[render] ambient: [inf, inf, inf] is not a finite number"),
        ("[render]\nbackground = [0, -1, 0]", "[render] background: "),
        ("[material.m]\nior = 0", "[material.m] ior: 0 is not positive"),
        ("[material.m]\nns = -1", "[material.m] ns: -1 is negative"),
        ("[material.m]\nkt = [0, 0, nan]", "[material.m] kt: "),
        ("[material.m]\nkd = 1e300", "[material.m] kd: [inf, inf, inf] is not a finite number"),
        ("[render]\nfalloff = \"linear\"", "unknown variant `linear`"),
        ("[render]\ncaustics = \"on\"", "unknown variant `on`"),
    ];
    for (extra, expected) in cases {
        assert_contains(&scene_error(extra), &["scene.toml: ", expected]);
    }
}

#[test]
fn mesh_transforms_are_checked() {
    let mesh = |keys: &str| scene_error(&format!("[[mesh]]\nobj = \"mesh.obj\"\n{keys}"));
    assert_contains(&mesh("scale = [1, 0, 1]"), &["[[mesh]] #1 scale: [1, 0, 1] has a zero component"]);
    assert_contains(&mesh("rotate = [0, nan, 0]"), &["[[mesh]] #1 rotate: "]);
    assert_contains(&mesh("translate = [0, 0]"), &["scene.toml: line "]);
    assert_contains(&mesh("scale = 1e38\ntranslate = [3e38, 0, 0]"), &["beyond the range of f32"]);
}

#[test]
fn paths_must_be_relative() {
    let text = format!("{CAMERA}[[mesh]]\nobj = \"/etc/mesh.obj\"\n");
    let message = load(&text, TRIANGLE).expect_err("absolute path").to_string();
    assert_contains(&message, &["scene.toml: [[mesh]] #1 obj \"/etc/mesh.obj\": absolute paths are not allowed"]);
}

#[test]
fn malformed_mtl_files_are_errors_with_the_line() {
    let obj = format!("mtllib m.mtl\nusemtl a\n{TRIANGLE}");
    let with_mtl = |mtl: &str| {
        let files = [
            ("scene.toml".to_string(), scene_with("").into_bytes()),
            ("mesh.obj".to_string(), obj.clone().into_bytes()),
            ("m.mtl".to_string(), mtl.as_bytes().to_vec()),
        ];
        let bundle = SceneBundle::from_memory("scene.toml", files).expect("valid bundle");
        Scene::load(&bundle).map(|_| ()).map_err(|error| error.to_string())
    };
    assert_eq!(with_mtl("newmtl a\nKd 0.5\n"), Ok(()), "one number is a gray");
    assert_contains(&with_mtl("newmtl a\nKd 1 2\n").unwrap_err(), &["m.mtl: line 2: kd: expected 1 or 3 numbers"]);
    assert_contains(&with_mtl("newmtl a\nKs 1 nan 1\n").unwrap_err(), &["m.mtl: line 2: ", "not a finite number"]);
    assert_contains(&with_mtl("newmtl a\nd 1.5\n").unwrap_err(), &["m.mtl: line 2: d: 1.5 is not in 0..=1"]);
    assert_contains(&with_mtl("newmtl a\nillum two\n").unwrap_err(), &["m.mtl: line 2: illum: "]);
    assert_contains(&with_mtl("newmtl\n").unwrap_err(), &["m.mtl: line 1: newmtl without a material name"]);
}

#[test]
fn uploaded_bundles_are_checked() {
    let bad_name = [("../../etc/passwd/".to_string(), Vec::new()), ("scene.toml".to_string(), Vec::new())];
    let message = SceneBundle::from_memory("scene.toml", bad_name).expect_err("bad name").to_string();
    assert_contains(&message, &["scene bundle: ", "not a normalized relative path"]);
    let missing_main = [("mesh.obj".to_string(), Vec::new())];
    let message = SceneBundle::from_memory("scene.toml", missing_main).expect_err("no main").to_string();
    assert_contains(&message, &["scene bundle: the main file \"scene.toml\""]);
    let obj_only = [("mesh.obj".to_string(), TRIANGLE.as_bytes().to_vec())];
    let bundle = SceneBundle::from_memory("mesh.obj", obj_only).expect("valid");
    assert_contains(&Scene::load(&bundle).expect_err("not a scene").to_string(), &["mesh.obj: ", "not a scene file"]);
}

#[test]
fn bundle_limits_are_enforced() {
    let too_many = (0..=SceneBundle::MAX_FILES).map(|index| (format!("f{index}.obj"), Vec::new()));
    let message = SceneBundle::from_memory("f0.obj", too_many).expect_err("too many").to_string();
    assert_contains(&message, &["f0.obj: 4097 files in the bundle, more than the limit of 4096"]);

    // A sparse file is rejected by its size before anything is read.
    let dir = temp_dir("huge");
    let path = dir.join("huge.obj");
    let file = std::fs::File::create(&path).expect("create");
    file.set_len(SceneBundle::MAX_FILE_BYTES + 1).expect("sparse file");
    let message = SceneBundle::from_obj_file(&path).expect_err("too large").to_string();
    assert_eq!(message, "huge.obj: 2147483649 bytes is more than the 2147483648 bytes one file of a scene may have");
    std::fs::remove_dir_all(&dir).expect("clean up");
}
