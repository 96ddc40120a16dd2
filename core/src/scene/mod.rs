//! The scene file format and loading: from a TOML scene file naming OBJ/MTL meshes to a [`Scene`] of
//! world-space triangles, materials, lights and a camera.
//!
//! # Loading in two steps
//! 1. [`SceneBundle::from_scene_file`] reads the scene file and every file it references into memory, keyed
//!    by names relative to the scene file's directory. This is the only step that opens files, and it runs
//!    where the files are (the client).
//! 2. [`Scene::load`] builds the scene from a bundle alone, so a coordinator can load what a client uploaded
//!    without opening any path the client wrote. [`Scene::from_file`] does both steps.
//!
//! Loading is deterministic: the same bundle gives the same scene, bit for bit, on every machine (see
//! [`transform`] for the arithmetic), which the render farm relies on to split an image between workers.
//!
//! # Coordinates relative to an anchor
//! Every position in the files (OBJ `v` lines, `eye`, `look_at`, light positions, `translate`) is read and
//! placed in f64, and the scene is stored relative to an f64 anchor point, [`Scene::anchor`] (by default the
//! scene file's `eye`), subtracting it before rounding to f32: triangles, lights and camera. An f32 coordinate
//! is then precise to a fixed fraction of its distance from the eye, the error stays constant on screen, and a
//! scene moved as a whole, however far from the origin, gives the same f32 coordinates (to f64's precision of
//! the move) and so the same image. This is what large-world renderers do (camera-relative rendering); the
//! renderer's own error bounds ([`crate::geometry::surface_point`], the octree's margins) then only ever
//! see coordinates of the scene's own scale.
//!
//! # The scene file
//! TOML with the tables `[camera]` ([`camera`]), `[render]` ([`render`]; its `caustic_*` keys in
//! [`caustic_quality`]), `[[light]]` ([`light`]), `[[mesh]]` ([`transform`] for its placement, [`normals`] for
//! its shading normals), `[[plane]]`, `[[box]]`, `[[sphere]]` ([`shapes`]) and `[material.NAME]`
//! ([`material`]); [`file`](mod@file) has an example. Unknown keys are errors. Every error is one line naming the file, and the line or the key.
//!
//! # Meshes and triangles
//! Each `[[mesh]]` names an OBJ file ([`obj`] says exactly what is read and why it is not `tobj`; [`normals`]
//! where its shading normals come from). Triangle `i` of a mesh is the `i`-th triangle of the OBJ after
//! fan-splitting its polygons, and the scene's triangles are the meshes' in `[[mesh]]` order, then the
//! built-in shapes' ([`shapes`]: `[[plane]]`, `[[box]]`, `[[sphere]]`), so any triangle index can be traced
//! back to a file line or a shape.
//! Zero-area triangles stay in the list, flagged [`Triangle::degenerate`], so indices do not shift; the
//! octree leaves them out. Problems that do not stop loading (skipped lines and points, zero-area
//! triangles, missing material libraries, unknown material names) are collected in [`Scene::warnings`],
//! deduplicated and capped ([`warnings`]) so that no file can make them large.

mod builder;
pub mod bundle;
pub mod camera;
pub mod caustic_quality;
pub mod error;
pub mod file;
pub mod light;
pub mod material;
pub mod normals;
pub mod obj;
pub mod render;
pub mod sampling;
pub mod shapes;
pub mod transform;
pub mod warnings;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

pub use bundle::SceneBundle;
pub use camera::{Camera, WorldCamera};
pub use caustic_quality::{CausticQuality, IrradianceMode, QualityPreset};
pub use error::SceneError;
pub use file::SceneFile;
pub use light::PointLight;
pub use material::Material;
pub use normals::VertexNormals;
pub use render::{CausticsMode, Falloff, RenderSettings, ToneMap};
pub use sampling::{Adaptive, Sampling, SamplingKind, SamplingKnobs};
pub use transform::Transform;
pub use warnings::Warnings;

use builder::{degenerate_warning, is_degenerate, Builder};
use bundle::resolve_reference;
use normals::MeshNormals;
use obj::parse_obj;

/// The most triangles a scene may have (2^26, about 67 million): several times the largest mesh we render,
/// and few enough that the triangles and their octree fit in a worker's memory.
pub const MAX_TRIANGLES: usize = 1 << 26;

/// A loaded scene: everything a worker needs to render any pixel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// The world position, in f64, that every coordinate of the scene is relative to: triangles, lights and
    /// the camera are `world - anchor`, rounded to f32.
    pub anchor: DVec3,
    /// The camera, image size, sampling, recursion depth and global lighting: the scene file's, which a job may
    /// override.
    pub render: RenderSettings,
    /// The point lights, in scene-file order, relative to the anchor.
    pub lights: Vec<PointLight>,
    /// Every material some triangle uses, without duplicates; [`Triangle::material`] indexes it.
    pub materials: Vec<Material>,
    /// The triangles relative to the anchor: mesh after mesh, each in its file's order.
    pub triangles: Vec<Triangle>,
    /// Human-readable problems that did not stop loading, each naming its file, for the CLI to print; the same
    /// text once with its count, and at most [`Warnings::MAX_DISTINCT`] texts.
    pub warnings: Vec<String>,
}

/// One placed triangle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Triangle {
    /// The corners relative to the scene's anchor, in the file's winding order (the second and third swapped
    /// when the mesh's transform mirrors it, which keeps the winding seen from outside).
    pub positions: [Vec3; 3],
    /// Unit normals per corner for smooth shading, if the OBJ gave all three and they were usable, or
    /// smoothing or a sphere made them; otherwise the shader uses the geometric normal.
    pub normals: Option<[Vec3; 3]>,
    /// Index into [`Scene::materials`].
    pub material: u32,
    /// Which object of the scene file the triangle belongs to: the `[[mesh]]` tables in order, then the built-in
    /// shapes' tables. Adaptive sampling refines where neighbouring samples see different objects, even of
    /// one colour.
    pub object: u32,
    /// Whether the triangle has zero area (its edges' cross product is exactly zero in `f32`): kept so that
    /// triangle indices are the file's, but left out of the octree since no ray can hit it.
    pub degenerate: bool,
}

/// The triangles of one OBJ file without a scene, as `farm trace-rays` needs them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshTriangles {
    /// Every triangle's corners in file order, untransformed and where the file puts them (read in f64, rounded
    /// to f32 once), zero-area ones included so indices match the file and `../shared/peers/raykit.py`.
    pub positions: Vec<[Vec3; 3]>,
    /// Problems that did not stop loading.
    pub warnings: Vec<String>,
}

impl Scene {
    /// Builds a scene from a bundle; only the bundle is read, never the file system.
    pub fn load(bundle: &SceneBundle) -> Result<Scene, SceneError> {
        Scene::load_limited(bundle, MAX_TRIANGLES)
    }

    /// [`Scene::load`] with at most `max_triangles` triangles (capped at [`MAX_TRIANGLES`]): OBJ parsing stops
    /// as soon as the scene would cross it, so a coordinator spends no memory on a scene it will refuse.
    pub fn load_limited(bundle: &SceneBundle, max_triangles: usize) -> Result<Scene, SceneError> {
        Scene::load_anchored(bundle, max_triangles, None)
    }

    /// [`Scene::load`] relative to a given anchor instead of the scene file's eye: for renders of many framings
    /// that should share one prepared scene, or to place the scene's coordinates on purpose (the precision
    /// tests put the anchor at the world's origin, to see the error bounds at work on large coordinates).
    pub fn load_with_anchor(bundle: &SceneBundle, anchor: DVec3) -> Result<Scene, SceneError> {
        Scene::load_anchored(bundle, MAX_TRIANGLES, Some(anchor))
    }

    /// Loading, with the anchor given or (`None`) the scene file's eye.
    fn load_anchored(bundle: &SceneBundle, max_triangles: usize, anchor: Option<DVec3>) -> Result<Scene, SceneError> {
        bundle.validate()?;
        let file = bundle.scene_name.as_str();
        let scene_file = main_file(bundle)?;
        let world_camera = WorldCamera::from_section(file, &scene_file.camera)?;
        let anchor = anchor.unwrap_or(world_camera.eye);
        let camera = world_camera.relative_to(anchor);
        if !(camera.eye.is_finite() && camera.look_at.is_finite()) || camera.view_direction() == Vec3::ZERO {
            return Err(SceneError::invalid(
                file,
                "[camera]",
                "eye and look_at are too far from the scene's anchor, or too close to each other, for f32",
            ));
        }
        let render = RenderSettings::from_section(file, &scene_file.render, camera)?;
        let lights = scene_file
            .lights
            .iter()
            .enumerate()
            .map(|(index, light)| PointLight::from_section(file, index + 1, light, anchor))
            .collect::<Result<Vec<_>, _>>()?;
        let mut defined = BTreeMap::new();
        for (name, section) in &scene_file.materials {
            defined.insert(name.as_str(), Material::from_section(file, name, section)?);
        }
        let shapes = scene_file.planes.len() + scene_file.boxes.len() + scene_file.spheres.len();
        if scene_file.meshes.is_empty() && shapes == 0 {
            return Err(SceneError::invalid(
                file,
                "[[mesh]]",
                "the scene has no [[mesh]] (nor [[plane]], [[box]] or [[sphere]]); it needs at least one",
            ));
        }

        let mut builder = Builder::new(bundle, max_triangles.min(MAX_TRIANGLES), anchor);
        for (index, mesh) in scene_file.meshes.iter().enumerate() {
            let number = index + 1;
            let transform = Transform::from_section(file, number, mesh)?;
            let assigned = match &mesh.material {
                Some(name) => Some(defined_material(file, &format!("[[mesh]] #{number}"), name, &defined)?),
                None => None,
            };
            let normals = MeshNormals::from_section(file, number, mesh)?;
            let obj_name = resolve_reference(file, &mesh.obj).map_err(|reason| SceneError::BadPath {
                file: file.to_owned(),
                what: format!("[[mesh]] #{number} obj"),
                path: mesh.obj.clone(),
                reason,
            })?;
            builder.add_mesh(number, &obj_name, &transform, assigned, &normals)?;
        }
        shapes::add_shapes(&mut builder, file, &scene_file, &defined)?;

        if builder.triangles.is_empty() {
            return Err(SceneError::EmptyScene { file: file.to_owned(), meshes: scene_file.meshes.len() });
        }
        let used: BTreeSet<&str> = (scene_file.meshes.iter().map(|mesh| &mesh.material))
            .chain(scene_file.planes.iter().chain(&scene_file.boxes).map(|shape| &shape.material))
            .chain(scene_file.spheres.iter().map(|sphere| &sphere.material))
            .filter_map(Option::as_deref)
            .collect();
        for name in defined.keys().filter(|name| !used.contains(*name)) {
            builder.warnings.push(format!("{file}: [material.{name}] is defined but no mesh uses it"));
        }
        if lights.is_empty() {
            builder.warnings.push(format!("{file}: no [[light]]: only the ambient light shows the scene"));
        }
        Ok(Scene {
            anchor,
            render,
            lights,
            materials: builder.materials,
            triangles: builder.triangles,
            warnings: builder.warnings.into_lines(),
        })
    }

    /// Reads the scene file at `path` and everything it references, then loads it.
    pub fn from_file(path: &Path) -> Result<Scene, SceneError> {
        Scene::load(&SceneBundle::from_scene_file(path)?)
    }

    /// Every triangle's corners, degenerate ones included, for code that needs only the geometry.
    pub fn triangle_positions(&self) -> Vec<[Vec3; 3]> {
        self.triangles.iter().map(|triangle| triangle.positions).collect()
    }
}

impl MeshTriangles {
    /// The triangles of the OBJ that is the main file of `bundle` (see [`SceneBundle::from_obj_file`]).
    /// Material libraries are not read: only positions matter here.
    pub fn from_bundle(bundle: &SceneBundle) -> Result<MeshTriangles, SceneError> {
        bundle.validate()?;
        let file = bundle.scene_name.as_str();
        let bytes = bundle.get(file).unwrap_or_default();
        let mesh = parse_obj(file, bytes, MAX_TRIANGLES)?;
        let positions: Vec<[Vec3; 3]> =
            mesh.triangles.iter().map(|triangle| triangle.positions.map(|p| p.as_vec3())).collect();
        let mut warnings = mesh.warnings;
        let degenerate = positions.iter().filter(|corners| is_degenerate(corners)).count();
        if degenerate > 0 {
            warnings.push(degenerate_warning(file, degenerate));
        }
        Ok(MeshTriangles { positions, warnings })
    }
}

/// For `farm trace-rays`: the triangles of one OBJ file, no scene file, no transform; positions in file order
/// (degenerate ones included).
pub fn load_obj_triangles(path: &Path) -> Result<MeshTriangles, SceneError> {
    MeshTriangles::from_bundle(&SceneBundle::from_obj_file(path)?)
}

/// The `[material.NAME]` that `table` (e.g. `[[mesh]] #2`) assigns, or an error listing the defined ones.
fn defined_material<'a>(
    file: &str,
    table: &str,
    name: &str,
    defined: &'a BTreeMap<&str, Material>,
) -> Result<&'a Material, SceneError> {
    defined.get(name).ok_or_else(|| {
        let known: Vec<&str> = defined.keys().copied().collect();
        let known = if known.is_empty() { "none".to_owned() } else { known.join(", ") };
        SceneError::invalid(
            file,
            format!("{table} material"),
            format!("{name:?} is not defined by a [material.NAME] table (defined: {known})"),
        )
    })
}

/// Parses the bundle's main file, which must be a scene file.
fn main_file(bundle: &SceneBundle) -> Result<SceneFile, SceneError> {
    let file = bundle.scene_name.as_str();
    let is_obj = Path::new(file).extension().is_some_and(|extension| extension.eq_ignore_ascii_case("obj"));
    if is_obj {
        return Err(SceneError::Parse {
            file: file.to_owned(),
            line: None,
            column: None,
            message: "this bundle holds an OBJ file, not a scene file".into(),
        });
    }
    SceneFile::from_bytes(file, bundle.get(file).unwrap_or_default())
}
