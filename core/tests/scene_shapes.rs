//! The built-in shapes `[[plane]]`, `[[box]]` and `[[sphere]]`: their triangles (counts, closed, wound
//! outwards, also when mirrored), their keys and their errors, and a plane that renders the same bytes as the
//! OBJ it stands for.

use std::collections::HashMap;

use farm_core::render::{encode, render_image, ImageFormat, LocalOptions, PreparedScene};
use farm_core::scene::{Scene, SceneBundle, SceneError, Triangle};
use glam::{DVec3, Vec3};

const CAMERA: &str = "[camera]\neye = [0, 2, 6]\nlook_at = [0, 0, 0]\nfov_y = 40\n";

/// Loads `toml` as `scene.toml`, with `files` beside it.
fn load_with(toml: &str, files: &[(&str, &str)]) -> Result<Scene, SceneError> {
    let mut all = vec![("scene.toml".to_owned(), toml.as_bytes().to_vec())];
    all.extend(files.iter().map(|(name, text)| ((*name).to_owned(), text.as_bytes().to_vec())));
    // Anchored at the world's origin, so the triangles' positions are the world's.
    Scene::load_with_anchor(&SceneBundle::from_memory("scene.toml", all)?, DVec3::ZERO)
}

/// Loads a scene of `CAMERA` and `tables`, which must succeed.
fn load(tables: &str) -> Scene {
    load_with(&format!("{CAMERA}{tables}"), &[]).unwrap_or_else(|error| panic!("{error}"))
}

/// The error message loading `tables` gives.
fn error(tables: &str) -> String {
    match load_with(&format!("{CAMERA}{tables}"), &[]) {
        Ok(scene) => panic!("expected an error, got {} triangles", scene.triangles.len()),
        Err(error) => error.to_string(),
    }
}

fn assert_contains(message: &str, parts: &[&str]) {
    for part in parts {
        assert!(message.contains(part), "{message:?} should contain {part:?}");
    }
    assert!(!message.contains('\n'), "{message:?} should be one line");
}

/// A position's bits, `-0` as `0`.
fn key(p: Vec3) -> [u32; 3] {
    (p + Vec3::ZERO).to_array().map(f32::to_bits)
}

/// Asserts the triangles form a closed surface with consistent winding: every directed edge appears exactly
/// once and its reverse exactly once.
fn assert_closed(triangles: &[Triangle], what: &str) {
    let mut directed: HashMap<([u32; 3], [u32; 3]), usize> = HashMap::new();
    for triangle in triangles {
        let [a, b, c] = triangle.positions.map(key);
        for edge in [(a, b), (b, c), (c, a)] {
            *directed.entry(edge).or_default() += 1;
        }
    }
    for (&(from, to), &count) in &directed {
        assert_eq!(count, 1, "{what}: edge {from:?} -> {to:?} is used {count} times in that direction");
        assert_eq!(directed.get(&(to, from)), Some(&1), "{what}: edge {from:?} -> {to:?} has no reverse");
    }
}

/// The wound normal (right-hand rule) of a triangle, in f64.
fn wound_normal(triangle: &Triangle) -> DVec3 {
    let [a, b, c] = triangle.positions.map(|p| p.as_dvec3());
    (b - a).cross(c - a)
}

/// The volume enclosed, positive for a closed surface wound outwards (counter-clockwise seen from outside).
fn signed_volume(triangles: &[Triangle]) -> f64 {
    triangles
        .iter()
        .map(|triangle| {
            let [a, b, c] = triangle.positions.map(|p| p.as_dvec3());
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// Asserts every face of a convex shape around `centre` faces away from it.
fn assert_outwards(triangles: &[Triangle], centre: Vec3, what: &str) {
    for (index, triangle) in triangles.iter().enumerate() {
        let centroid = triangle.positions.iter().map(|p| p.as_dvec3()).sum::<DVec3>() / 3.0;
        let outwards = wound_normal(triangle).dot(centroid - centre.as_dvec3());
        assert!(outwards > 0.0, "{what}: triangle {index} is wound inwards");
    }
}

#[test]
fn each_shape_has_the_documented_number_of_triangles() {
    assert_eq!(load("[[plane]]\n").triangles.len(), 2);
    assert_eq!(load("[[box]]\n").triangles.len(), 12);
    assert_eq!(load("[[sphere]]\n").triangles.len(), 5120, "the default is 4 subdivisions");
    for subdivisions in 0..=5_u32 {
        let scene = load(&format!("[[sphere]]\nsubdivisions = {subdivisions}\n"));
        assert_eq!(scene.triangles.len(), 20 * 4_usize.pow(subdivisions), "{subdivisions} subdivisions");
    }
    // Every table in one scene: the shapes follow in the order plane, box, sphere.
    let scene = load("[[sphere]]\nsubdivisions = 0\n[[box]]\n[[plane]]\n[[plane]]\ntranslate = [0, 1, 0]\n");
    assert_eq!(scene.triangles.len(), 2 + 2 + 12 + 20);
    assert!(scene.triangles[..2].iter().all(|triangle| triangle.positions.iter().all(|p| p.y == 0.0)));
    assert!(scene.triangles[2..4].iter().all(|triangle| triangle.positions.iter().all(|p| p.y == 1.0)));
    assert!(scene.triangles[4..16]
        .iter()
        .all(|triangle| triangle.positions.iter().all(|p| p.abs().max_element() == 0.5)));
}

#[test]
fn the_box_and_the_sphere_are_closed_and_wound_outwards_wherever_they_are_placed() {
    let placements = [
        ("", Vec3::ZERO),
        ("scale = [2, 0.5, 3]\nrotate = [10, 20, 30]\ntranslate = [1, -2, 3]\n", Vec3::new(1.0, -2.0, 3.0)),
        // A mirror image: the corners are reversed so the shape stays wound outwards.
        ("scale = [-1, 1, 1]\ntranslate = [0, 0, 5]\n", Vec3::new(0.0, 0.0, 5.0)),
        ("scale = [-1, -2, -1]\n", Vec3::ZERO),
    ];
    for (keys, centre) in placements {
        for table in ["[[box]]", "[[sphere]]\nsubdivisions = 3"] {
            let what = format!("{table} with {keys:?}");
            let scene = load(&format!("{table}\n{keys}"));
            assert_closed(&scene.triangles, &what);
            assert_outwards(&scene.triangles, centre, &what);
            assert!(signed_volume(&scene.triangles) > 0.0, "{what}: wound inwards");
        }
    }
    // The unit box's volume is exactly 1; the sphere's is just under 4/3 pi.
    assert!((signed_volume(&load("[[box]]\n").triangles) - 1.0).abs() < 1e-12);
    let sphere = signed_volume(&load("[[sphere]]\n").triangles);
    let ball = 4.0 / 3.0 * std::f64::consts::PI;
    assert!(sphere < ball && sphere > 0.995 * ball, "sphere volume {sphere}");
}

#[test]
fn the_plane_is_a_unit_square_facing_up() {
    let scene = load("[[plane]]\n");
    for triangle in &scene.triangles {
        assert!(wound_normal(triangle).normalize().dot(DVec3::Y) == 1.0, "{triangle:?}");
        assert_eq!(triangle.normals, None);
        assert!(triangle.positions.iter().all(|p| p.x.abs() == 0.5 && p.y == 0.0 && p.z.abs() == 0.5));
    }
    let area: f64 = scene.triangles.iter().map(|triangle| wound_normal(triangle).length() / 2.0).sum();
    assert_eq!(area, 1.0);
    // A wall: turned to face +z, 4 wide and 3 high.
    let wall = load("[[plane]]\nscale = [4, 1, 3]\nrotate = [90, 0, 0]\n");
    for triangle in &wall.triangles {
        assert!(wound_normal(triangle).normalize().dot(DVec3::Z) > 0.999_999);
    }
    let area: f64 = wall.triangles.iter().map(|triangle| wound_normal(triangle).length() / 2.0).sum();
    assert!((area - 12.0).abs() < 1e-9, "area {area}");
}

#[test]
fn a_smooth_sphere_has_the_true_normals_and_a_flat_one_none() {
    let smooth = load("[[sphere]]\nsubdivisions = 2\nscale = 2\ntranslate = [1, 1, 1]\n");
    for triangle in &smooth.triangles {
        let Some(normals) = triangle.normals else { panic!("a smooth sphere's triangle has no normals") };
        for (position, normal) in triangle.positions.iter().zip(normals) {
            let radial = (*position - Vec3::ONE).normalize();
            assert!(radial.dot(normal) > 0.999_999, "normal {normal} at {position}");
            assert!(((*position - Vec3::ONE).length() - 2.0).abs() < 1e-5, "{position} is not on the sphere");
        }
    }
    let flat = load("[[sphere]]\nsubdivisions = 2\nnormals = \"flat\"\n");
    assert!(flat.triangles.iter().all(|triangle| triangle.normals.is_none()));
    assert_eq!(flat.triangle_positions(), load("[[sphere]]\nsubdivisions = 2\n").triangle_positions());
    // An ellipsoid's normals go through the inverse transpose, like a mesh's: at the end of the long axis the
    // normal is still along it, and between the axes it leans towards the short one.
    let ellipsoid = load("[[sphere]]\nsubdivisions = 1\nscale = [4, 1, 1]\n");
    for triangle in &ellipsoid.triangles {
        for (position, normal) in triangle.positions.iter().zip(triangle.normals.unwrap_or_default()) {
            let expected = Vec3::new(position.x / 16.0, position.y, position.z).normalize();
            assert!(expected.dot(normal) > 0.999_99, "normal {normal} at {position}, expected {expected}");
        }
    }
}

#[test]
fn shapes_take_materials_and_need_no_mesh() {
    let scene = load(
        "[material.red]\nkd = [1, 0, 0]\n[material.glass]\nkt = 1\nior = 1.5\n\
         [[plane]]\nmaterial = \"red\"\n[[box]]\n[[sphere]]\nmaterial = \"glass\"\nsubdivisions = 0\n",
    );
    let name = |triangle: &Triangle| scene.materials[triangle.material as usize].name.clone();
    assert!(scene.triangles[..2].iter().all(|triangle| name(triangle) == "red"));
    assert!(scene.triangles[2..14].iter().all(|triangle| name(triangle) == "default"));
    assert!(scene.triangles[14..].iter().all(|triangle| name(triangle) == "glass"));
    assert!(scene.warnings.iter().all(|warning| !warning.contains("no mesh uses it")), "{:?}", scene.warnings);
    // A material defined and used by no table still gets its warning.
    let unused = load("[material.blue]\nkd = 0.5\n[[box]]\n");
    assert!(unused.warnings.iter().any(|warning| warning.contains("[material.blue] is defined but no mesh uses it")));
}

#[test]
fn a_plane_renders_the_same_bytes_as_the_obj_it_stands_for() {
    let obj = "v -0.5 0 -0.5\nv -0.5 0 0.5\nv 0.5 0 0.5\nv 0.5 0 -0.5\nf 1 2 3 4\n";
    // A ball on the floor casts a shadow and is mirrored in it; shapes follow meshes, so in both scenes the
    // floor's triangles come first and the ball's after.
    let common = "[render]\nwidth = 48\nheight = 36\nspp = 4\n[[light]]\nposition = [1, 4, 2]\n\
                  [material.floor]\nkd = [0.6, 0.5, 0.4]\nks = 0.3\nkr = 0.2\n\
                  [[sphere]]\nsubdivisions = 2\ntranslate = [0, 0.8, 0]\n";
    let keys = "material = \"floor\"\nscale = [8, 1, 6]\nrotate = [5, 10, 0]\ntranslate = [0, -0.2, 0]\n";
    let shape = load_with(&format!("{CAMERA}{common}[[plane]]\n{keys}"), &[]);
    let mesh = load_with(&format!("{CAMERA}{common}[[mesh]]\nobj = \"plane.obj\"\n{keys}"), &[("plane.obj", obj)]);
    let (shape, mesh) = match (shape, mesh) {
        (Ok(shape), Ok(mesh)) => (shape, mesh),
        (shape, mesh) => panic!("loading: {:?} {:?}", shape.err(), mesh.err()),
    };
    assert_eq!(shape.triangles, mesh.triangles, "the plane's triangles are the OBJ's");
    assert_eq!(shape.materials, mesh.materials);
    let png = |scene: Scene| {
        let settings = scene.render;
        let prepared = PreparedScene::prepare(scene);
        let options = LocalOptions { threads: 2, tile_size: 8 };
        let rendered = render_image(&prepared, &settings, options, &|_| {}).unwrap_or_else(|error| panic!("{error}"));
        assert!(rendered.rays.shadow > 0 && rendered.rays.reflected > 0);
        encode(&rendered.image, ImageFormat::Png8).unwrap_or_else(|error| panic!("{error}"))
    };
    assert!(png(shape) == png(mesh), "the [[plane]] and the OBJ plane render different PNGs");
}

#[test]
fn bad_shape_keys_get_one_clear_error() {
    // Keys a table does not have: TOML's line and column, and the table.
    assert_contains(
        &error("[[box]]\nsize = 2\n"),
        &["scene.toml: line 6, column 1: unknown key `size`", "material", "(in [[box]] #1)"],
    );
    assert_contains(
        &error("[[plane]]\n[[plane]]\nnormals = \"smooth\"\n"),
        &["line 7", "unknown key `normals`", "(in [[plane]] #2)"],
    );
    assert_contains(&error("[[sphere]]\nradius = 2\n"), &["line 6", "unknown key `radius`", "subdivisions"]);
    assert_contains(&error("[[sphere]]\nsubdivisions = -1\n"), &["line 6, column 16", "(in [[sphere]] #1)"]);
    assert_contains(&error("[[sphere]]\nnormals = \"smoth\"\n"), &["line 6", "unknown variant `smoth`", "smooth"]);
    // Values out of range: the table and the key.
    assert_contains(
        &error("[[sphere]]\nsubdivisions = 9\n"),
        &["scene.toml: [[sphere]] #1 subdivisions: 9 is more than 8"],
    );
    assert_contains(&error("[[sphere]]\nnormals = \"file\"\n"), &["[[sphere]] #1 normals", "\"smooth\"", "\"flat\""]);
    assert_contains(
        &error("[[box]]\n[[box]]\nscale = [1, 0, 1]\n"),
        &["[[box]] #2 scale: [1, 0, 1] has a zero component"],
    );
    assert_contains(&error("[[plane]]\ntranslate = [0, nan, 0]\n"), &["[[plane]] #1 translate", "not a finite number"]);
    assert_contains(
        &error("[material.red]\n[[sphere]]\nmaterial = \"blue\"\n"),
        &["[[sphere]] #1 material: \"blue\" is not defined", "defined: red"],
    );
    // No geometry at all names every table that would do.
    assert_contains(&error(""), &["[[mesh]]", "[[plane]]", "[[box]]", "[[sphere]]", "needs at least one"]);
}

#[test]
fn a_scene_of_shapes_loads_from_disk() {
    let dir = std::env::temp_dir().join(format!("farm-scene-shapes-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|error| panic!("{error}"));
    let path = dir.join("scene.toml");
    std::fs::write(&path, format!("{CAMERA}[[plane]]\nscale = 10\n[[sphere]]\ntranslate = [0, 1, 0]\n"))
        .unwrap_or_else(|error| panic!("{error}"));
    let scene = Scene::from_file(&path).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(scene.triangles.len(), 2 + 5120);
    let _ = std::fs::remove_dir_all(&dir);
}
