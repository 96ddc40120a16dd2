//! The built-in shapes `[[plane]]`, `[[box]]` and `[[sphere]]`: triangles made at load and placed with the
//! keys of `[[mesh]]` that apply to them (`material`, `scale`, `rotate`, `translate`), so that a floor, a wall
//! or a ball needs no OBJ written by hand.
//!
//! | table | before its transform | triangles | normals |
//! |---|---|---|---|
//! | `[[plane]]` | the square of side 1 in the plane y = 0, centred on the origin, facing +y | 2 | flat |
//! | `[[box]]` | the cube of side 1 centred on the origin | 12 | flat |
//! | `[[sphere]]` | the icosphere of radius 1 centred on the origin | 20 x 4^`subdivisions` | `normals` |
//!
//! So `scale` is a plane's or a box's size and a sphere's radius (one number or `[x, y, z]`), `translate`
//! their centre. A sphere has two keys of its own: `subdivisions` (0 ..= 8, default 4: 5120 triangles, whose
//! flat faces come within 0.12% of the radius) and `normals`: `"smooth"` (the default: every vertex gets the
//! true sphere's normal there, so it shades as a sphere) or `"flat"` (faceted).
//!
//! # The exact triangles
//! - The plane is what the OBJ `v -0.5 0 -0.5`, `v -0.5 0 0.5`, `v 0.5 0 0.5`, `v 0.5 0 -0.5`, `f 1 2 3 4`
//!   gives: the triangles (1, 2, 3) and (1, 3, 4), counter-clockwise seen from +y. Such an OBJ as a `[[mesh]]`
//!   with the same keys renders the same bytes.
//! - The box's faces come in the order -x, +x, -y, +y, -z, +z, each the quad (a, b, c, d) counter-clockwise
//!   seen from outside, split as (a, b, c), (a, c, d).
//! - The sphere starts from the icosahedron with the 12 vertices (±1, ±φ, 0), (0, ±1, ±φ), (±φ, 0, ±1) moved
//!   to radius 1 (φ is the golden ratio). Each subdivision replaces every triangle (a, b, c), in order, by its
//!   four: (a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca), where ab is the midpoint of a and b pushed out
//!   to the sphere. The arithmetic is `f64`, rounded to `f32` once at the end; a midpoint depends on its edge's
//!   two ends alone (`a + b` is `b + a`), so neighbouring triangles get the same vertex bit for bit and the
//!   sphere is watertight.
//!
//! The box and the sphere are closed and wound outwards (counter-clockwise seen from outside), which the
//! shader's refraction relies on to tell a ray entering from one leaving. In the scene's triangle list the
//! shapes come after every `[[mesh]]`: the planes, then the boxes, then the spheres, each in file order.

use std::collections::BTreeMap;

use glam::DVec3;

use super::builder::Builder;
use super::error::SceneError;
use super::file::{SceneFile, ShapeSection};
use super::normals::VertexNormals;
use super::obj::ObjTriangle;
use super::{defined_material, Material, Transform};

/// The default `[[sphere]] subdivisions`: smooth enough for a close-up with smooth normals.
pub const DEFAULT_SUBDIVISIONS: u32 = 4;
/// The largest `[[sphere]] subdivisions`: 1,310,720 triangles, beyond what any image shows.
pub const MAX_SUBDIVISIONS: u32 = 8;

/// Adds every `[[plane]]`, `[[box]]` and `[[sphere]]` of `scene_file` to the scene, in that order.
pub(super) fn add_shapes(
    builder: &mut Builder<'_>,
    file: &str,
    scene_file: &SceneFile,
    defined: &BTreeMap<&str, Material>,
) -> Result<(), SceneError> {
    let flat: [FlatShapes<'_>; 2] = [("plane", &scene_file.planes, plane), ("box", &scene_file.boxes, cube)];
    for (name, sections, triangles) in flat {
        for (index, section) in sections.iter().enumerate() {
            let table = format!("[[{name}]] #{}", index + 1);
            let transform = Transform::from_keys(file, &table, section.scale, section.rotate, section.translate)?;
            let material = shape_material(file, &table, section.material.as_deref(), defined)?;
            builder.add_shape(&table, triangles(), &transform, material)?;
        }
    }
    for (index, section) in scene_file.spheres.iter().enumerate() {
        let table = format!("[[sphere]] #{}", index + 1);
        let transform = Transform::from_keys(file, &table, section.scale, section.rotate, section.translate)?;
        let material = shape_material(file, &table, section.material.as_deref(), defined)?;
        let subdivisions = section.subdivisions.unwrap_or(DEFAULT_SUBDIVISIONS);
        if subdivisions > MAX_SUBDIVISIONS {
            return Err(SceneError::invalid(
                file,
                format!("{table} subdivisions"),
                format!("{subdivisions} is more than {MAX_SUBDIVISIONS} (which already makes 1,310,720 triangles)"),
            ));
        }
        let smooth = match section.normals.unwrap_or(VertexNormals::Smooth) {
            VertexNormals::Smooth => true,
            VertexNormals::Flat => false,
            VertexNormals::File => {
                return Err(SceneError::invalid(
                    file,
                    format!("{table} normals"),
                    "a sphere has no file; its normals are \"smooth\" (the default) or \"flat\"",
                ));
            }
        };
        builder.add_shape(&table, sphere(subdivisions, smooth), &transform, material)?;
    }
    Ok(())
}

/// The tables of one flat shape: its name, its sections, and the triangles it is made of.
type FlatShapes<'a> = (&'static str, &'a [ShapeSection], fn() -> Vec<ObjTriangle>);

/// The material a shape's `material` key names, if it has one.
fn shape_material<'a>(
    file: &str,
    table: &str,
    name: Option<&str>,
    defined: &'a BTreeMap<&str, Material>,
) -> Result<Option<&'a Material>, SceneError> {
    name.map(|name| defined_material(file, table, name, defined)).transpose()
}

/// A flat triangle.
fn flat_triangle(positions: [DVec3; 3]) -> ObjTriangle {
    ObjTriangle { positions, normals: None, material: None }
}

/// The quad `a b c d` as the two triangles an OBJ face `f a b c d` makes.
fn quad([a, b, c, d]: [DVec3; 4]) -> [ObjTriangle; 2] {
    [flat_triangle([a, b, c]), flat_triangle([a, c, d])]
}

/// The unit square in y = 0, facing +y.
fn plane() -> Vec<ObjTriangle> {
    let corner = |x: f64, z: f64| DVec3::new(x, 0.0, z);
    quad([corner(-0.5, -0.5), corner(-0.5, 0.5), corner(0.5, 0.5), corner(0.5, -0.5)]).to_vec()
}

/// The unit cube centred on the origin, wound outwards.
fn cube() -> Vec<ObjTriangle> {
    let corner = |x: bool, y: bool, z: bool| {
        let side = |positive: bool| if positive { 0.5 } else { -0.5 };
        DVec3::new(side(x), side(y), side(z))
    };
    let (f, t) = (false, true);
    let faces = [
        [corner(f, f, f), corner(f, f, t), corner(f, t, t), corner(f, t, f)],
        [corner(t, f, f), corner(t, t, f), corner(t, t, t), corner(t, f, t)],
        [corner(f, f, f), corner(t, f, f), corner(t, f, t), corner(f, f, t)],
        [corner(f, t, f), corner(f, t, t), corner(t, t, t), corner(t, t, f)],
        [corner(f, f, f), corner(f, t, f), corner(t, t, f), corner(t, f, f)],
        [corner(f, f, t), corner(t, f, t), corner(t, t, t), corner(f, t, t)],
    ];
    faces.into_iter().flat_map(quad).collect()
}

/// The icosahedron's 20 faces, counter-clockwise seen from outside, as indices into [`icosahedron_vertices`]
/// (public for tests that write an icosphere as an OBJ file).
pub const ICOSAHEDRON_FACES: [[usize; 3]; 20] = [
    [0, 11, 5],
    [0, 5, 1],
    [0, 1, 7],
    [0, 7, 10],
    [0, 10, 11],
    [1, 5, 9],
    [5, 11, 4],
    [11, 10, 2],
    [10, 7, 6],
    [7, 1, 8],
    [3, 9, 4],
    [3, 4, 2],
    [3, 2, 6],
    [3, 6, 8],
    [3, 8, 9],
    [4, 9, 5],
    [2, 4, 11],
    [6, 2, 10],
    [8, 6, 7],
    [9, 8, 1],
];

/// The icosahedron's 12 vertices on the unit sphere.
pub fn icosahedron_vertices() -> [DVec3; 12] {
    let phi = (1.0 + 5.0_f64.sqrt()) / 2.0;
    [
        DVec3::new(-1.0, phi, 0.0),
        DVec3::new(1.0, phi, 0.0),
        DVec3::new(-1.0, -phi, 0.0),
        DVec3::new(1.0, -phi, 0.0),
        DVec3::new(0.0, -1.0, phi),
        DVec3::new(0.0, 1.0, phi),
        DVec3::new(0.0, -1.0, -phi),
        DVec3::new(0.0, 1.0, -phi),
        DVec3::new(phi, 0.0, -1.0),
        DVec3::new(phi, 0.0, 1.0),
        DVec3::new(-phi, 0.0, -1.0),
        DVec3::new(-phi, 0.0, 1.0),
    ]
    .map(DVec3::normalize)
}

/// The icosphere of radius 1 after `subdivisions` splits, with the sphere's normals at the vertices if
/// `smooth`.
fn sphere(subdivisions: u32, smooth: bool) -> Vec<ObjTriangle> {
    let vertices = icosahedron_vertices();
    let mut triangles: Vec<[DVec3; 3]> = ICOSAHEDRON_FACES
        .iter()
        .map(|face| face.map(|index| vertices.get(index).copied().unwrap_or_default()))
        .collect();
    for _ in 0..subdivisions {
        let mut split = Vec::with_capacity(triangles.len() * 4);
        for [a, b, c] in triangles {
            let midpoint = |p: DVec3, q: DVec3| (p + q).normalize();
            let (ab, bc, ca) = (midpoint(a, b), midpoint(b, c), midpoint(c, a));
            split.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        triangles = split;
    }
    triangles
        .into_iter()
        .map(|corners| ObjTriangle {
            positions: corners,
            // On the unit sphere a vertex is its own normal.
            normals: smooth.then(|| corners.map(|corner| corner.as_vec3())),
            material: None,
        })
        .collect()
}
