//! What the precision tests share: scenes written as the files a user would write (OBJ and TOML text with every
//! position given in full f64), placed anywhere, and their images as 8-bit codes.

use std::collections::HashMap;
use std::fmt::Write as _;

use farm_core::render::{linear_to_srgb, render_tile, PreparedScene, Tile};
use farm_core::scene::shapes::{icosahedron_vertices, ICOSAHEDRON_FACES};
use farm_core::scene::{CausticsMode, RenderSettings, SceneBundle};
use glam::DVec3;

/// The non-round offset of issue 12, to be multiplied by 1, 10 or 300.
pub const OFFSET: DVec3 = DVec3::new(12345.678, -23456.789, 34567.891);

/// A closed mesh with per-vertex normals: vertices, their unit normals, and counter-clockwise faces.
pub struct Mesh {
    /// The vertex positions.
    pub vertices: Vec<DVec3>,
    /// A unit normal per vertex, or none for a flat mesh.
    pub normals: Vec<DVec3>,
    /// Triangles, wound counter-clockwise seen from outside.
    pub faces: Vec<[usize; 3]>,
}

/// An icosphere: a regular icosahedron whose faces are split into four `subdivisions` times, every new vertex
/// pushed out onto the sphere (20 * 4^subdivisions triangles), with exact sphere normals.
pub fn icosphere(subdivisions: u32, radius: f64, centre: DVec3) -> Mesh {
    let mut vertices = icosahedron_vertices().to_vec();
    let mut faces = ICOSAHEDRON_FACES.to_vec();
    for _ in 0..subdivisions {
        let mut middle: HashMap<(usize, usize), usize> = HashMap::new();
        let mut split = |a: usize, b: usize, vertices: &mut Vec<DVec3>| {
            *middle.entry((a.min(b), a.max(b))).or_insert_with(|| {
                vertices.push(((vertices[a] + vertices[b]) * 0.5).normalize());
                vertices.len() - 1
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let (ab, bc, ca) = (split(a, b, &mut vertices), split(b, c, &mut vertices), split(c, a, &mut vertices));
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    let normals = vertices.clone();
    Mesh { vertices: vertices.iter().map(|v| centre + *v * radius).collect(), normals, faces }
}

/// A flat rectangle in the plane y = `height` over `[x0, x1] x [z0, z1]`, facing up, as two triangles.
pub fn floor(x0: f64, x1: f64, z0: f64, z1: f64, height: f64) -> Mesh {
    let corner = |x: f64, z: f64| DVec3::new(x, height, z);
    Mesh {
        vertices: vec![corner(x0, z0), corner(x0, z1), corner(x1, z1), corner(x1, z0)],
        normals: Vec::new(),
        faces: vec![[0, 1, 2], [0, 2, 3]],
    }
}

/// An axis-aligned box, 12 triangles wound outwards, flat.
pub fn cuboid(min: DVec3, max: DVec3) -> Mesh {
    let corner = |i: usize| {
        DVec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    };
    let quads = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]];
    Mesh {
        vertices: (0..8).map(corner).collect(),
        normals: Vec::new(),
        faces: quads.iter().flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]]).collect(),
    }
}

/// The mesh as an OBJ file, every position moved by `offset` in f64 and written in full (Rust's shortest form
/// that reads back the same f64).
pub fn obj_text(mesh: &Mesh, offset: DVec3) -> String {
    let mut text = String::new();
    for v in &mesh.vertices {
        let p = *v + offset;
        let _ = writeln!(text, "v {:?} {:?} {:?}", p.x, p.y, p.z);
    }
    for n in &mesh.normals {
        let _ = writeln!(text, "vn {:?} {:?} {:?}", n.x, n.y, n.z);
    }
    for [a, b, c] in &mesh.faces {
        if mesh.normals.is_empty() {
            let _ = writeln!(text, "f {} {} {}", a + 1, b + 1, c + 1);
        } else {
            let _ = writeln!(text, "f {0}//{0} {1}//{1} {2}//{2}", a + 1, b + 1, c + 1);
        }
    }
    text
}

/// An `[x, y, z]` in TOML, in full f64.
pub fn toml_point(p: DVec3) -> String {
    format!("[{:?}, {:?}, {:?}]", p.x, p.y, p.z)
}

/// A scene of named meshes with a material each, one point light and a camera, every position moved by
/// `offset` in the files' text; `render` is the `[render]` table's body.
pub struct SceneSpec<'a> {
    /// `(file stem, mesh, material table body)` per mesh.
    pub meshes: Vec<(&'a str, Mesh, &'a str)>,
    /// The light.
    pub light: DVec3,
    /// The camera's eye and the point it looks at.
    pub eye: DVec3,
    pub look_at: DVec3,
    /// The vertical field of view, degrees.
    pub fov_y: f64,
    /// The `[render]` table's lines.
    pub render: &'a str,
}

impl SceneSpec<'_> {
    /// The scene's files, moved by `offset`.
    pub fn bundle(&self, offset: DVec3) -> SceneBundle {
        let mut toml = format!(
            "[camera]\neye = {}\nlook_at = {}\nfov_y = {}\n\n[render]\n{}\n\n[[light]]\nposition = {}\nintensity = 1\n",
            toml_point(self.eye + offset),
            toml_point(self.look_at + offset),
            self.fov_y,
            self.render,
            toml_point(self.light + offset),
        );
        let mut files = Vec::new();
        for (name, mesh, material) in &self.meshes {
            let _ = write!(
                toml,
                "\n[material.{name}]\n{material}\n\n[[mesh]]\nobj = \"{name}.obj\"\nmaterial = \"{name}\"\n"
            );
            files.push((format!("{name}.obj"), obj_text(mesh, offset).into_bytes()));
        }
        files.push(("scene.toml".to_owned(), toml.into_bytes()));
        match SceneBundle::from_memory("scene.toml", files) {
            Ok(bundle) => bundle,
            Err(error) => panic!("the test scene's bundle: {error}"),
        }
    }
}

/// The linear image of a prepared scene with `settings`, as one tile.
pub fn linear(prepared: &PreparedScene, settings: &RenderSettings) -> Vec<[f32; 3]> {
    let tile = Tile { x: 0, y: 0, width: settings.width, height: settings.height };
    match render_tile(prepared, settings, tile) {
        Ok(pixels) => pixels.pixels,
        Err(error) => panic!("rendering: {error}"),
    }
}

/// A render with and without caustics: the 8-bit codes of the first, and the caustics' share of the light in
/// view, summed over the pixels (the two images' difference, mean of the channels).
pub fn codes_and_caustic_flux(prepared: &PreparedScene) -> (Vec<[u8; 3]>, f64) {
    let settings = prepared.scene().render;
    let with = linear(prepared, &settings);
    let without = linear(prepared, &RenderSettings { caustics: CausticsMode::Off, ..settings });
    let code = |value: f32| (linear_to_srgb(value) * 255.0).round() as u8;
    let codes = with.iter().map(|p| p.map(code)).collect();
    let flux =
        with.iter().zip(&without).map(|(a, b)| (0..3).map(|c| f64::from(a[c] - b[c])).sum::<f64>() / 3.0).sum::<f64>();
    (codes, flux)
}

/// How two 8-bit images differ: the share of pixels with any code different, and the largest difference.
pub fn code_difference(a: &[[u8; 3]], b: &[[u8; 3]]) -> (f64, u8) {
    let mut differing = 0;
    let mut largest = 0;
    for (p, q) in a.iter().zip(b) {
        let difference = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap_or(0);
        differing += usize::from(difference > 0);
        largest = largest.max(difference);
    }
    (differing as f64 / a.len().max(1) as f64, largest)
}
