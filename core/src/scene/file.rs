//! The scene file's TOML schema, exactly as written, before defaults and validation.
//!
//! Every table denies unknown keys, so a typo such as `colour` is an error with its line instead of a
//! silently ignored setting. Optional keys are `Option`s here; the concept modules ([`super::camera`],
//! [`super::render`], [`super::light`], [`super::transform`], [`super::material`]) apply the defaults and
//! check the values, so each default is stated once, next to the type it belongs to.
//!
//! ```
//! # use farm_core::scene::SceneFile;
//! let text = r#"
//! [camera]
//! eye = [0, 1, 5]
//! look_at = [0, 0.5, 0]
//! fov_y = 40            # vertical, degrees, full angle
//!
//! [render]
//! width = 640
//! spp = 4               # a perfect square: 2 x 2 samples
//! falloff = "inverse_square"
//!
//! [[light]]
//! position = [5, 5, 5]
//! intensity = 50
//!
//! [[mesh]]
//! obj = "../models/spot.obj"
//! material = "glass"    # overrides the OBJ's MTL materials
//! scale = 2
//! rotate = [0, 90, 0]
//! normals = "smooth"    # vertex normals computed, edges over 30 degrees kept sharp
//!
//! [[plane]]             # a built-in 10 x 10 floor
//! scale = 10
//!
//! [material.glass]
//! kd = [0.1, 0.1, 0.1]
//! kt = 0.9
//! ior = 1.5
//! "#;
//! let file = SceneFile::parse("scene.toml", text)?;
//! assert_eq!(file.meshes[0].material.as_deref(), Some("glass"));
//! assert_eq!(file.planes.len(), 1);
//! # Ok::<(), farm_core::scene::SceneError>(())
//! ```

use std::collections::BTreeMap;
use std::fmt;

use glam::{DVec3, Vec3};
use serde::de::{self, Deserializer, IgnoredAny, SeqAccess, Visitor};
use serde::Deserialize;

use super::caustic_quality::{IrradianceMode, QualityPreset};
use super::error::SceneError;
use super::normals::VertexNormals;
use super::render::{CausticsMode, Falloff, ToneMap};
use super::sampling::SamplingKind;

/// A whole scene file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// `[camera]`: required, since no default view would suit an arbitrary mesh.
    pub camera: CameraSection,
    /// `[render]`: optional, every key has a default.
    #[serde(default)]
    pub render: RenderSection,
    /// `[[light]]`, in file order; a scene without lights is lit by the ambient term only.
    #[serde(default, rename = "light")]
    pub lights: Vec<LightSection>,
    /// `[[mesh]]`, in file order, which is also the order of their triangles in the scene.
    #[serde(default, rename = "mesh")]
    pub meshes: Vec<MeshSection>,
    /// `[[plane]]`, in file order: built-in squares, so a floor or a wall needs no OBJ.
    #[serde(default, rename = "plane")]
    pub planes: Vec<ShapeSection>,
    /// `[[box]]`, in file order: built-in cubes.
    #[serde(default, rename = "box")]
    pub boxes: Vec<ShapeSection>,
    /// `[[sphere]]`, in file order: built-in icospheres.
    #[serde(default, rename = "sphere")]
    pub spheres: Vec<SphereSection>,
    /// `[material.NAME]`, by name; a mesh refers to one with `material = "NAME"`.
    #[serde(default, rename = "material")]
    pub materials: BTreeMap<String, MaterialSection>,
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Where the camera is, in f64 like every position (a scene may sit far from the origin).
    pub eye: [f64; 3],
    /// A point the camera looks at; with `eye` it gives the view direction.
    pub look_at: [f64; 3],
    /// Which way is up on the image; default `[0, 1, 0]`.
    pub up: Option<[f64; 3]>,
    /// The vertical field of view in degrees, full angle.
    pub fov_y: f32,
}

/// `[render]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSection {
    /// Image width in pixels; default 640.
    pub width: Option<u32>,
    /// Image height in pixels; default 480.
    pub height: Option<u32>,
    /// Samples per pixel, a perfect square; default 1.
    pub spp: Option<u32>,
    /// Where a pixel's rays go: `"grid"` (default) or `"adaptive"`.
    pub sampling: Option<SamplingKind>,
    /// Adaptive sampling's contrast in linear radiance.
    pub threshold: Option<f32>,
    /// Adaptive sampling's deepest level.
    pub max_level: Option<u32>,
    /// Whether adaptive sampling splits where corners saw different objects or materials.
    pub object_edges: Option<bool>,
    /// How many reflection/refraction bounces a path may take; default 5.
    pub max_depth: Option<u32>,
    /// Ambient light, `[r, g, b]` or one number for gray; default 0.1.
    pub ambient: Option<ScalarOrVec3>,
    /// The colour of rays that hit nothing; default black.
    pub background: Option<ScalarOrVec3>,
    /// How point lights fade with distance; default `"none"`.
    pub falloff: Option<Falloff>,
    /// Whether caustics are traced; default `"auto"`.
    pub caustics: Option<CausticsMode>,
    /// The caustic pass's preset: `"low"`, `"medium"` (default), `"high"` or a level 1 ..= 6.
    pub caustic_quality: Option<QualityPreset>,
    /// Replaces the preset's subdivision limit.
    pub caustic_subdivision_limit: Option<u32>,
    /// Replaces the preset's largest starting beam, in steradians (0: whole triangles).
    pub caustic_max_beam_solid_angle: Option<f64>,
    /// Replaces the preset's smallest beam, in steradians.
    pub caustic_min_beam_solid_angle: Option<f64>,
    /// Replaces the preset's weight below which a beam is dropped.
    pub caustic_min_weight: Option<f32>,
    /// Replaces the preset's irradiance over a caustic triangle: `"interpolated"` or `"constant"`.
    pub caustic_irradiance: Option<IrradianceMode>,
    /// A PNG's brightness change in stops (each doubles the linear values); default 0.
    pub exposure: Option<f32>,
    /// The curve a PNG's values go through after the exposure; default `"none"`.
    pub tone_map: Option<ToneMap>,
}

/// One `[[light]]`: a point light.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSection {
    /// Where the light is, in f64.
    pub position: [f64; 3],
    /// Its colour; default white.
    pub color: Option<ScalarOrVec3>,
    /// A factor on the colour; default 1.
    pub intensity: Option<f32>,
}

/// One `[[mesh]]`: an OBJ file placed in the scene.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSection {
    /// The OBJ file, relative to the scene file's directory.
    pub obj: String,
    /// A `[material.NAME]` that replaces the OBJ's own materials for the whole mesh.
    pub material: Option<String>,
    /// A factor per axis, or one number for all; default 1.
    pub scale: Option<ScalarOrVec3>,
    /// Rotations about x, then y, then z, in degrees; default none.
    pub rotate: Option<[f64; 3]>,
    /// A translation applied last, in f64; default none.
    pub translate: Option<[f64; 3]>,
    /// Where the shading normals come from; default `"file"`.
    pub normals: Option<VertexNormals>,
    /// With `normals = "smooth"`: the largest angle in degrees between two faces' normals across an edge
    /// that is still smoothed over; default 30.
    pub crease_angle: Option<f32>,
}

/// One `[[plane]]` or `[[box]]`: a built-in shape placed like a mesh, with the keys of `[[mesh]]` that apply.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeSection {
    /// A `[material.NAME]` for the whole shape; default the default material.
    pub material: Option<String>,
    /// As `[[mesh]] scale`.
    pub scale: Option<ScalarOrVec3>,
    /// As `[[mesh]] rotate`.
    pub rotate: Option<[f64; 3]>,
    /// As `[[mesh]] translate`.
    pub translate: Option<[f64; 3]>,
}

/// One `[[sphere]]`: a built-in icosphere.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereSection {
    /// A `[material.NAME]` for the whole sphere; default the default material.
    pub material: Option<String>,
    /// As `[[mesh]] scale`: the radius, or the semi-axes of an ellipsoid.
    pub scale: Option<ScalarOrVec3>,
    /// As `[[mesh]] rotate`.
    pub rotate: Option<[f64; 3]>,
    /// As `[[mesh]] translate`: the centre.
    pub translate: Option<[f64; 3]>,
    /// How many times the icosahedron's triangles are split in four; default 4.
    pub subdivisions: Option<u32>,
    /// `"smooth"` (the true sphere's normal at each vertex) or `"flat"`; default `"smooth"`.
    pub normals: Option<VertexNormals>,
}

/// One `[material.NAME]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    /// Ambient reflectance; default `kd`.
    pub ka: Option<ScalarOrVec3>,
    /// Diffuse reflectance; default 0.8 gray.
    pub kd: Option<ScalarOrVec3>,
    /// Specular highlight colour; default 0.
    pub ks: Option<ScalarOrVec3>,
    /// Specular (Phong) exponent; default 32.
    pub ns: Option<f32>,
    /// Mirror reflection; default 0.
    pub kr: Option<ScalarOrVec3>,
    /// Refraction (transmission); default 0.
    pub kt: Option<ScalarOrVec3>,
    /// Index of refraction; default 1.5.
    pub ior: Option<f32>,
    /// Whether `kr` and `kt` are weighted by the Fresnel terms; default false.
    pub fresnel: Option<bool>,
}

/// A colour or scale written either as `[x, y, z]` or as one number meaning all three, as read (f64).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarOrVec3(pub DVec3);

impl ScalarOrVec3 {
    /// The value in f32, for colours; values beyond f32's range become infinite, which validation refuses.
    pub fn vec3(self) -> Vec3 {
        self.0.as_vec3()
    }
}

impl<'de> Deserialize<'de> for ScalarOrVec3 {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(ScalarOrVec3Visitor)
    }
}

/// Accepts an integer, a float or a sequence of exactly three numbers.
struct ScalarOrVec3Visitor;

impl<'de> Visitor<'de> for ScalarOrVec3Visitor {
    type Value = ScalarOrVec3;

    fn expecting(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        formatter.write_str("a number or an array of three numbers")
    }

    fn visit_f64<E: de::Error>(self, value: f64) -> Result<ScalarOrVec3, E> {
        Ok(ScalarOrVec3(DVec3::splat(value)))
    }

    fn visit_i64<E: de::Error>(self, value: i64) -> Result<ScalarOrVec3, E> {
        Ok(ScalarOrVec3(DVec3::splat(value as f64)))
    }

    fn visit_u64<E: de::Error>(self, value: u64) -> Result<ScalarOrVec3, E> {
        Ok(ScalarOrVec3(DVec3::splat(value as f64)))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<ScalarOrVec3, A::Error> {
        let mut values = [0.0_f64; 3];
        for (index, value) in values.iter_mut().enumerate() {
            *value = seq.next_element()?.ok_or_else(|| de::Error::invalid_length(index, &self))?;
        }
        if seq.next_element::<IgnoredAny>()?.is_some() {
            return Err(de::Error::invalid_length(4, &self));
        }
        Ok(ScalarOrVec3(DVec3::from_array(values)))
    }
}

impl SceneFile {
    /// Parses a scene file's text; `file` names it in errors, which keep TOML's line and column.
    pub fn parse(file: &str, text: &str) -> Result<SceneFile, SceneError> {
        toml::from_str(text).map_err(|error| toml_error(file, text, &error))
    }

    /// Parses a scene file's bytes, which TOML requires to be UTF-8.
    pub fn from_bytes(file: &str, bytes: &[u8]) -> Result<SceneFile, SceneError> {
        let text = std::str::from_utf8(bytes).map_err(|error| SceneError::Parse {
            file: file.to_owned(),
            line: None,
            column: None,
            message: format!("the scene file is not UTF-8 text ({error})"),
        })?;
        SceneFile::parse(file, text)
    }
}

/// Turns a TOML error into one line with the line number and, where it helps, the table it happened in.
fn toml_error(file: &str, text: &str, error: &toml::de::Error) -> SceneError {
    let before = error.span().and_then(|span| text.get(..span.start));
    let line = before.map(|before| before.matches('\n').count() + 1);
    let column = before.map(|before| {
        let line_start = before.rfind('\n').map_or(0, |newline| newline + 1);
        before.get(line_start..).map_or(0, |start| start.chars().count()) + 1
    });
    let message = error.message().trim().replacen("unknown field", "unknown key", 1).replace('\n', "; ");
    let message = match line.and_then(|line| enclosing_table(text, line)) {
        Some(table) => format!("{message} (in {table})"),
        None => message,
    };
    SceneError::Parse { file: file.to_owned(), line, column, message }
}

/// The header of the table that 1-based `line` belongs to, e.g. `[[light]] #2` (the second `[[light]]`) or
/// `[render]`; `None` at the top level or on a header line itself, where the message already shows it.
fn enclosing_table(text: &str, line: usize) -> Option<String> {
    let mut current: Option<(String, usize)> = None;
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for (index, content) in text.lines().enumerate().take(line) {
        let Some(header) = table_header(content) else {
            continue;
        };
        if index + 1 == line {
            return None;
        }
        let count = counts.entry(header.to_owned()).or_insert(0);
        *count += 1;
        current = Some((header.to_owned(), *count));
    }
    current.map(|(header, count)| if header.starts_with("[[") { format!("{header} #{count}") } else { header })
}

/// A line's table header (`[name]` or `[[name]]`, whitespace removed), if the line is one. Lines of a
/// multi-line array also start with `[`, but hold commas or numbers, which a header of this schema never does.
fn table_header(line: &str) -> Option<&str> {
    let content = line.split('#').next().unwrap_or("").trim();
    let is_header = content.starts_with('[')
        && content.ends_with(']')
        && !content.contains(',')
        && content.chars().any(|c| c.is_alphabetic());
    is_header.then_some(content)
}

/// Checks that every component of a vector from the scene file is finite.
pub(crate) fn finite(file: &str, key: &str, value: Vec3) -> Result<Vec3, SceneError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(SceneError::invalid(file, key, format!("{} is not a finite number", show(value))))
    }
}

/// Checks that a colour from the scene file is finite and has no negative component.
pub(crate) fn colour(file: &str, key: &str, value: Vec3) -> Result<Vec3, SceneError> {
    let value = finite(file, key, value)?;
    if value.min_element() < 0.0 {
        return Err(SceneError::invalid(file, key, format!("{} has a negative component", show(value))));
    }
    Ok(value)
}

/// Checks that a number from the scene file is finite.
pub(crate) fn finite_number(file: &str, key: &str, value: f32) -> Result<f32, SceneError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(SceneError::invalid(file, key, format!("{value} is not a finite number")))
    }
}

/// A vector as the user wrote it, `[x, y, z]`.
pub(crate) fn show(value: Vec3) -> String {
    format!("[{}, {}, {}]", value.x, value.y, value.z)
}

/// Checks that every component of an f64 vector from the scene file (a position, a transform) is finite.
pub(crate) fn finite_f64(file: &str, key: &str, value: DVec3) -> Result<DVec3, SceneError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(SceneError::invalid(file, key, format!("{} is not a finite number", show_f64(value))))
    }
}

/// An f64 vector as the user wrote it, `[x, y, z]` (the shortest form that reads back the same).
pub(crate) fn show_f64(value: DVec3) -> String {
    format!("[{}, {}, {}]", value.x, value.y, value.z)
}
