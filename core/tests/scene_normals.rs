//! `[[mesh]] normals` and `crease_angle`: smoothing a faceted mesh (normals that vary inside faces, agree at
//! shared vertices, stay sharp across creases, weighted by angle), `"flat"` and `"file"`, their errors, and
//! smooth glass that renders the same bytes however the image is split.

use std::collections::HashMap;

use farm_core::render::{encode, render_image, ImageFormat, LocalOptions, PreparedScene};
use farm_core::scene::{Scene, SceneBundle, SceneError, Triangle};
use farm_core::shading::normal::SurfaceNormals;
use glam::{DVec3, Vec3};

const CAMERA: &str = "[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n";

/// Loads a scene of `CAMERA`, one `[[mesh]]` of `obj` with `keys`, and `extra` tables.
fn load_mesh(obj: &str, keys: &str, extra: &str) -> Result<Scene, SceneError> {
    let toml = format!("{CAMERA}{extra}\n[[mesh]]\nobj = \"mesh.obj\"\n{keys}");
    let files = [("scene.toml".to_owned(), toml.into_bytes()), ("mesh.obj".to_owned(), obj.as_bytes().to_vec())];
    // Anchored at the world's origin, so the triangles' positions are the world's.
    Scene::load_with_anchor(&SceneBundle::from_memory("scene.toml", files)?, DVec3::ZERO)
}

fn load(obj: &str, keys: &str) -> Scene {
    load_mesh(obj, keys, "").unwrap_or_else(|error| panic!("{error}"))
}

fn error(obj: &str, keys: &str) -> String {
    match load_mesh(obj, keys, "") {
        Ok(_) => panic!("expected an error for {keys:?}"),
        Err(error) => error.to_string(),
    }
}

fn assert_contains(message: &str, parts: &[&str]) {
    for part in parts {
        assert!(message.contains(part), "{message:?} should contain {part:?}");
    }
    assert!(!message.contains('\n'), "{message:?} should be one line");
}

/// A latitude-longitude sphere of radius 1 without normals, wound outwards: poles as triangle fans, the
/// bands between as quads (which the OBJ reader fans into two triangles each).
fn uv_sphere_obj(rings: usize, segments: usize) -> String {
    let mut obj = String::from("v 0 1 0\n");
    for ring in 1..rings {
        let theta = std::f64::consts::PI * ring as f64 / rings as f64;
        for segment in 0..segments {
            let phi = 2.0 * std::f64::consts::PI * segment as f64 / segments as f64;
            obj += &format!("v {} {} {}\n", theta.sin() * phi.cos(), theta.cos(), -theta.sin() * phi.sin());
        }
    }
    obj += "v 0 -1 0\n";
    let vertex = |ring: usize, segment: usize| 2 + (ring - 1) * segments + segment % segments;
    let south = 2 + (rings - 1) * segments;
    for segment in 0..segments {
        obj += &format!("f 1 {} {}\n", vertex(1, segment), vertex(1, segment + 1));
        for ring in 1..rings - 1 {
            let (a, b) = (vertex(ring, segment), vertex(ring, segment + 1));
            let (c, d) = (vertex(ring + 1, segment + 1), vertex(ring + 1, segment));
            obj += &format!("f {a} {d} {c} {b}\n");
        }
        obj += &format!("f {south} {} {}\n", vertex(rings - 1, segment + 1), vertex(rings - 1, segment));
    }
    obj
}

/// A tent along the x axis: two slopes of `strips` x `strips` quads meeting at the ridge y = 0, each tilted
/// `degrees` from the horizontal, so their normals are twice that apart.
fn tent_obj(degrees: f64, strips: usize) -> String {
    let (sin, cos) = degrees.to_radians().sin_cos();
    let mut obj = String::new();
    // Rows of vertices from the far foot (z < 0) over the ridge to the near foot.
    for row in 0..=2 * strips {
        let across = row as f64 / strips as f64 - 1.0;
        for column in 0..=strips {
            let x = column as f64 / strips as f64 - 0.5;
            obj += &format!("v {x} {} {}\n", -across.abs() * sin, across * cos);
        }
    }
    let vertex = |row: usize, column: usize| 1 + row * (strips + 1) + column;
    for row in 0..2 * strips {
        for column in 0..strips {
            let (a, b) = (vertex(row, column), vertex(row, column + 1));
            let (c, d) = (vertex(row + 1, column + 1), vertex(row + 1, column));
            obj += &format!("f {a} {d} {c} {b}\n");
        }
    }
    obj
}

/// The unit normal of a triangle's plane by its winding.
fn face_normal(triangle: &Triangle) -> Vec3 {
    let [a, b, c] = triangle.positions.map(|p| p.as_dvec3());
    (b - a).cross(c - a).normalize().as_vec3()
}

/// The shading normal a triangle has at its corner `corner`.
fn corner_normal(triangle: &Triangle, corner: usize) -> Vec3 {
    triangle.normals.map_or_else(|| face_normal(triangle), |normals| normals[corner])
}

/// Every normal the triangles have at each position, by the position's bits.
fn normals_by_position(triangles: &[Triangle]) -> HashMap<[u32; 3], Vec<Vec3>> {
    let mut at: HashMap<[u32; 3], Vec<Vec3>> = HashMap::new();
    for triangle in triangles {
        for (corner, position) in triangle.positions.iter().enumerate() {
            at.entry(position.to_array().map(f32::to_bits)).or_default().push(corner_normal(triangle, corner));
        }
    }
    at
}

/// The angle between two vectors, in degrees; from the sine and the cosine, so that it stays accurate for
/// nearly parallel ones.
fn degrees_between(a: Vec3, b: Vec3) -> f64 {
    let (a, b) = (a.as_dvec3(), b.as_dvec3());
    a.cross(b).length().atan2(a.dot(b)).to_degrees()
}

#[test]
fn a_smoothed_faceted_sphere_varies_inside_faces_and_agrees_at_shared_vertices() {
    let obj = uv_sphere_obj(12, 24);
    let faceted = load(&obj, "");
    assert!(faceted.triangles.iter().all(|triangle| triangle.normals.is_none()), "the OBJ has no normals");
    let smooth = load(&obj, "normals = \"smooth\"\n");
    assert_eq!(smooth.triangle_positions(), faceted.triangle_positions(), "smoothing moves no vertex");
    for (index, triangle) in smooth.triangles.iter().enumerate() {
        assert!(triangle.normals.is_some(), "triangle {index} was left flat");
        let inwards = -triangle.positions[0].normalize();
        let geometric = face_normal(triangle);
        // Near a corner, the shading normal leans towards that corner's normal, away from the face's.
        let near_corner = SurfaceNormals::at(triangle, 0.1, 0.1, inwards);
        assert!(degrees_between(near_corner.shading, geometric) > 1.0, "triangle {index} shades flat");
        assert_eq!(near_corner.geometric, geometric, "the geometric normal stays the face's");
    }
    // At each vertex every triangle has the same normal, bit for bit, and it points out of the sphere (within
    // a degree: next to the poles, the fan and the band around a vertex tilt it along its meridian).
    for (position, normals) in normals_by_position(&smooth.triangles) {
        let position = Vec3::from_array(position.map(f32::from_bits));
        assert!(normals.iter().all(|normal| *normal == normals[0]), "normals differ at {position}: {normals:?}");
        assert!(degrees_between(normals[0], position.normalize()) < 1.0, "{} at {position}", normals[0]);
    }
    // So the shading normal is continuous across each edge: at an edge's midpoint both triangles agree.
    let mut midpoints: HashMap<[[u32; 3]; 2], Vec3> = HashMap::new();
    for triangle in &smooth.triangles {
        for (i, (u, v)) in [(0.5, 0.0), (0.5, 0.5), (0.0, 0.5)].into_iter().enumerate() {
            let (a, b) = (triangle.positions[i], triangle.positions[(i + 1) % 3]);
            let mut edge = [a, b].map(|p| p.to_array().map(f32::to_bits));
            edge.sort();
            let shading = SurfaceNormals::at(triangle, u, v, -a.normalize()).shading;
            if let Some(other) = midpoints.insert(edge, shading) {
                assert!(degrees_between(other, shading) < 1e-3, "the normal jumps across an edge at {a}-{b}");
            }
        }
    }
}

#[test]
fn creases_sharper_than_the_angle_stay_sharp_and_gentler_ones_are_smoothed() {
    let on_ridge = |triangle: &Triangle, corner: usize| triangle.positions[corner].y == 0.0;
    // Slopes 20 degrees from level: their normals are 40 degrees apart, more than the default 30.
    let steep = tent_obj(20.0, 3);
    for keys in ["normals = \"smooth\"\n", "normals = \"smooth\"\ncrease_angle = 39\n"] {
        let scene = load(&steep, keys);
        for triangle in &scene.triangles {
            for corner in 0..3 {
                let normal = corner_normal(triangle, corner);
                assert!(degrees_between(normal, face_normal(triangle)) < 1e-4, "{keys:?}: smoothed over the crease");
            }
        }
        assert!(scene.triangles.iter().all(|triangle| triangle.normals.is_none()), "flat slopes stay flat");
    }
    // With a crease angle above 40 degrees the ridge is rounded: both slopes meet with the normal straight up,
    // the same bits on both sides, and the feet keep their slope's normal.
    let scene = load(&steep, "normals = \"smooth\"\ncrease_angle = 41\n");
    let ridge = normals_by_position(&scene.triangles);
    for triangle in &scene.triangles {
        for corner in 0..3 {
            let normal = corner_normal(triangle, corner);
            if on_ridge(triangle, corner) {
                let key = triangle.positions[corner].to_array().map(f32::to_bits);
                assert!(ridge[&key].iter().all(|other| *other == normal), "the ridge's normals differ");
                assert!(degrees_between(normal, Vec3::Y) < 1e-4, "ridge normal {normal}");
            } else if triangle.positions[corner].z.abs() > 0.9 {
                assert!(degrees_between(normal, face_normal(triangle)) < 1e-4, "foot normal {normal}");
            }
        }
    }
    // Slopes 10 degrees from level (20 apart) are smoothed with the default angle.
    let gentle = load(&tent_obj(10.0, 3), "normals = \"smooth\"\n");
    assert!(gentle.triangles.iter().any(|triangle| triangle.normals.is_some()));
    for triangle in &gentle.triangles {
        for corner in (0..3).filter(|&corner| on_ridge(triangle, corner)) {
            assert!(degrees_between(corner_normal(triangle, corner), Vec3::Y) < 1e-4);
        }
    }
}

#[test]
fn a_cube_keeps_its_edges_and_stays_flat() {
    let cube = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 4 8 7 3\nf 1 5 8 4\nf 2 3 7 6\n";
    let scene = load(cube, "normals = \"smooth\"\n");
    assert_eq!(scene.triangles.len(), 12);
    assert!(scene.triangles.iter().all(|triangle| triangle.normals.is_none()));
    // Only a crease angle of 90 degrees or more rounds it: then every corner is the cube's diagonal.
    let rounded = load(cube, "normals = \"smooth\"\ncrease_angle = 90\n");
    assert!(rounded.triangles.iter().all(|triangle| triangle.normals.is_some()));
    for triangle in &rounded.triangles {
        for (position, normal) in triangle.positions.iter().zip(triangle.normals.unwrap_or_default()) {
            let diagonal = (*position - Vec3::splat(0.5)).normalize();
            assert!(degrees_between(normal, diagonal) < 1e-4, "{normal} at {position}");
        }
    }
}

#[test]
fn corner_angles_weight_the_normal_so_cutting_a_face_does_not_move_it() {
    // At the origin: the face (o, a, b) in z = 0, and (o, b, c) tilted 26.6 degrees from it. Both have a right
    // angle at o, so the angle-weighted normal there is halfway between theirs.
    let whole = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv -1 0 0.5\nf 1 2 3\nf 1 3 4\n";
    // The first face cut in two at the midpoint of o-a: only the half at o touches o, with the same angle
    // there but half the area.
    let cut = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv -1 0 0.5\nv 0.5 0 0\nf 1 5 3\nf 5 2 3\nf 1 3 4\n";
    let at_origin = |scene: &Scene| {
        let triangle = &scene.triangles[0];
        assert_eq!(triangle.positions[0], Vec3::ZERO);
        corner_normal(triangle, 0)
    };
    let whole = at_origin(&load(whole, "normals = \"smooth\"\n"));
    let cut = at_origin(&load(cut, "normals = \"smooth\"\n"));
    let tilted = DVec3::new(0.5, 0.0, 1.0).normalize();
    let by_angle = (DVec3::Z + tilted).normalize().as_vec3();
    assert!(degrees_between(whole, by_angle) < 1e-4, "{whole} is not the angle-weighted {by_angle}");
    assert!(degrees_between(cut, whole) < 1e-4, "cutting the face moved the normal from {whole} to {cut}");
    // Weighting by area would have moved it: 0.5 and 0.56 before the cut, 0.25 and 0.56 after.
    let by_area = |first: f64| (DVec3::Z * first + tilted * 0.559).normalize().as_vec3();
    assert!(degrees_between(by_area(0.5), by_area(0.25)) > 3.0);
}

#[test]
fn flat_drops_the_files_normals_and_file_keeps_them() {
    // Normals that are not the geometry's, so where they come from shows.
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0.2\nvn 1 0 1\nvn 0 1 1\nvn 0 0 1\nvn 1 1 1\n\
               f 1//1 2//2 3//3\nf 2//2 4//4 3//3\n";
    let from_file = load(obj, "");
    assert!(from_file.triangles.iter().all(|triangle| triangle.normals.is_some()), "\"file\" is the default");
    assert_eq!(load(obj, "normals = \"file\"\n").triangles, from_file.triangles);
    assert!(load(obj, "normals = \"flat\"\n").triangles.iter().all(|triangle| triangle.normals.is_none()));
    // Smoothing ignores the file's normals: the two faces are 16 degrees apart, so at the shared corners
    // both get their angle-weighted mean, which no file normal is.
    let smooth = load(obj, "normals = \"smooth\"\n");
    let [first, second] = [&smooth.triangles[0], &smooth.triangles[1]];
    assert_eq!(corner_normal(first, 1), corner_normal(second, 0));
    assert_eq!(corner_normal(first, 2), corner_normal(second, 2));
    assert!(degrees_between(corner_normal(first, 1), face_normal(first)) < 16.0);
    assert!(degrees_between(corner_normal(first, 1), Vec3::new(0.0, 1.0, 1.0).normalize()) > 30.0);
    // Asking for the file's normals of a file without any is worth a warning; the default is not.
    let triangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let warned = load(triangle, "normals = \"file\"\n");
    assert!(
        warned.warnings.iter().any(|warning| warning.contains("mesh.obj: normals = \"file\" but the file has no")),
        "{:?}",
        warned.warnings
    );
    assert!(load(triangle, "").warnings.iter().all(|warning| !warning.contains("normals")));
}

#[test]
fn bad_normals_keys_get_one_clear_error() {
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    assert_contains(
        &error(obj, "normals = \"smoth\"\n"),
        &["scene.toml: line 8, column 11", "unknown variant `smoth`", "`smooth`", "(in [[mesh]] #1)"],
    );
    assert_contains(
        &error(obj, "crease_angle = 40\n"),
        &["[[mesh]] #1 crease_angle: applies only with normals = \"smooth\""],
    );
    assert_contains(
        &error(obj, "normals = \"flat\"\ncrease_angle = 40\n"),
        &["[[mesh]] #1 crease_angle: applies only with normals = \"smooth\""],
    );
    assert_contains(
        &error(obj, "normals = \"smooth\"\ncrease_angle = 181\n"),
        &["[[mesh]] #1 crease_angle: 181 is not in 0..=180 degrees"],
    );
    assert_contains(
        &error(obj, "normals = \"smooth\"\ncrease_angle = nan\n"),
        &["[[mesh]] #1 crease_angle", "not a finite number"],
    );
    assert_contains(&error(obj, "normals = 1\n"), &["line 8", "(in [[mesh]] #1)"]);
}

#[test]
fn smooth_glass_spot_renders_the_same_bytes_for_every_tiling_and_thread_count() {
    let models = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/scenes/models/spot.obj");
    let obj = std::fs::read_to_string(models).unwrap_or_else(|error| panic!("reading spot.obj: {error}"));
    let extra = "[render]\nwidth = 48\nheight = 36\nspp = 4\ncaustics = \"off\"\nbackground = [0.2, 0.3, 0.4]\n\
                 [[light]]\nposition = [2, 4, 3]\n[material.glass]\nkd = 0\nks = 0.5\nns = 200\nkr = 1\nkt = 1\n\
                 fresnel = true\n";
    let keys = "material = \"glass\"\nrotate = [0, 150, 0]\nscale = 1.6\n";
    let scene = |normals: &str| {
        load_mesh(&obj, &format!("{keys}{normals}"), extra).unwrap_or_else(|error| panic!("loading spot: {error}"))
    };
    let smooth = scene("normals = \"smooth\"\n");
    assert_eq!(smooth, scene("normals = \"smooth\"\n"), "loading is deterministic");
    let with_normals = smooth.triangles.iter().filter(|triangle| triangle.normals.is_some()).count();
    assert!(with_normals * 10 > smooth.triangles.len() * 9, "only {with_normals} triangles were smoothed");
    let png = |scene: &Scene, threads: usize, tile_size: u32| {
        let prepared = PreparedScene::prepare(scene.clone());
        let options = LocalOptions { threads, tile_size };
        let rendered =
            render_image(&prepared, &scene.render, options, &|_| {}).unwrap_or_else(|error| panic!("{error}"));
        assert!(rendered.rays.refracted > 0);
        encode(&rendered.image, ImageFormat::Png8).unwrap_or_else(|error| panic!("{error}"))
    };
    let reference = png(&smooth, 1, 48);
    for (threads, tile_size) in [(1, 1), (2, 7), (2, 16)] {
        assert!(png(&smooth, threads, tile_size) == reference, "{threads} threads, {tile_size}-pixel tiles");
    }
    assert!(png(&scene(""), 2, 16) != reference, "smoothing changed nothing in the picture");
}
