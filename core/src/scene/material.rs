//! [`Material`]: what a surface does with light, from a `[material.NAME]` table or from an MTL file.
//!
//! # The material model
//! Whitted-style: `ka` times the ambient light, plus for each visible light `kd` (Lambert) and `ks` (a Phong
//! highlight with exponent `ns`), plus `kr` times the mirror-reflected ray and `kt` times the refracted ray
//! (index of refraction `ior`). With `fresnel`, the reflected and refracted rays are weighted by the Fresnel
//! terms instead of being used as they are.
//!
//! # `[material.NAME]` in the scene file
//!
//! | key | default | accepted |
//! |---|---|---|
//! | `kd` | 0.8 gray | `[r, g, b]` or one number, each >= 0 (so for every colour below) |
//! | `ka` | `kd` | colour |
//! | `ks` | 0 | colour |
//! | `ns` | 32 | >= 0 |
//! | `kr` | 0 | colour |
//! | `kt` | 0 | colour |
//! | `ior` | 1.5 | > 0 |
//! | `fresnel` | false | bool |
//!
//! A mesh with `material = "NAME"` uses that material for all its triangles, whatever its MTL says.
//!
//! # From MTL
//! The statements read are below; every other one (texture maps, `Ke`, PBR extensions, ...) is ignored.
//! Keywords are matched without regard to case. Colours take one number (gray) or three; `spectral` and
//! `xyz` colours are ignored with a warning.
//!
//! | MTL | material | if absent |
//! |---|---|---|
//! | `Kd` | `kd` | 0.8 gray |
//! | `Ka` | `ka` | `kd` |
//! | `Ks` | `ks`, and `kr` for the reflective `illum` models | 0 |
//! | `Ns` | `ns` | 32 |
//! | `Ni` | `ior` (0 or less, which some exporters write, is ignored with a warning) | 1.5 |
//! | `d`, or `Tr` = 1 - `d` (`d` wins if both are there) | the opacity, used for `kt` below | opaque |
//! | `Tf` | the transmission filter, used for `kt` below | see below |
//! | `illum` | see below | 2 |
//!
//! | `illum` | meaning | `ks` | `kr` | `kt` | `fresnel` |
//! |---|---|---|---|---|---|
//! | 0 | colour only | 0 | 0 | 1 - `d` | no |
//! | 1 | diffuse | 0 | 0 | 1 - `d` | no |
//! | 2 | diffuse and specular highlight | `Ks` | 0 | 1 - `d` | no |
//! | 3 | 2 plus mirror reflection | `Ks` | `Ks` | 0 | no |
//! | 4 | glass: reflection and refraction | `Ks` | `Ks` | glass | no |
//! | 5 | reflection with Fresnel | `Ks` | `Ks` | 0 | yes |
//! | 6 | refraction and reflection | `Ks` | `Ks` | glass | no |
//! | 7 | refraction and reflection with Fresnel | `Ks` | `Ks` | glass | yes |
//! | 8 | like 3 | `Ks` | `Ks` | 0 | no |
//! | 9 | like 4 without the highlight | 0 | `Ks` | glass | no |
//! | 10 | like 2 | `Ks` | 0 | 1 - `d` | no |
//!
//! "1 - `d`" is 0 for an opaque material, so a dissolve below 1 makes the simple models see-through.
//! "glass" is `Tf` if given, else 1 - `d` if an opacity is given, else 1 (fully transparent). Any other
//! `illum` value is treated as 2, with a warning.
//!
//! Within one library, and across the libraries one OBJ names, a later `newmtl` of the same name replaces an
//! earlier one. A face whose `usemtl` names no known material, or that comes before any `usemtl`, and every
//! face of an OBJ without a material library, gets [`Material::default_diffuse`].

use std::borrow::Cow;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::error::SceneError;
use super::file::{colour, finite_number, MaterialSection};
use super::warnings::Warnings;

/// How a surface reflects, refracts and shades.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// The name from `newmtl` or `[material.NAME]`, to tell materials apart in logs and tools.
    pub name: String,
    /// Ambient reflectance, times `[render] ambient`: the colour of surfaces that no light reaches.
    pub ka: Vec3,
    /// Diffuse (Lambert) reflectance: the surface's colour under a light.
    pub kd: Vec3,
    /// Specular highlight colour (Phong).
    pub ks: Vec3,
    /// The highlight's exponent: higher is smaller and sharper.
    pub ns: f32,
    /// How much of the mirror-reflected ray is added.
    pub kr: Vec3,
    /// How much of the refracted ray is added: the transparency.
    pub kt: Vec3,
    /// Index of refraction, for the direction of refracted rays and for the Fresnel terms.
    pub ior: f32,
    /// Whether `kr` and `kt` are weighted by the Fresnel terms, as for real glass and water.
    pub fresnel: bool,
}

impl Material {
    /// The name of [`Material::default_diffuse`].
    pub const DEFAULT_NAME: &'static str = "default";
    /// The default diffuse reflectance, a light gray that shows shading well.
    pub const DEFAULT_KD: Vec3 = Vec3::splat(0.8);
    /// The default Phong exponent.
    pub const DEFAULT_NS: f32 = 32.0;
    /// The default index of refraction, that of common glass.
    pub const DEFAULT_IOR: f32 = 1.5;

    /// The material of faces that have none: diffuse light gray (`kd` = `ka` = 0.8), no highlight,
    /// reflection or refraction; named `"default"`.
    pub fn default_diffuse() -> Material {
        Material {
            name: Self::DEFAULT_NAME.to_owned(),
            ka: Self::DEFAULT_KD,
            kd: Self::DEFAULT_KD,
            ks: Vec3::ZERO,
            ns: Self::DEFAULT_NS,
            kr: Vec3::ZERO,
            kt: Vec3::ZERO,
            ior: Self::DEFAULT_IOR,
            fresnel: false,
        }
    }

    /// Applies the defaults to `[material.NAME]` and checks it.
    pub(crate) fn from_section(file: &str, name: &str, section: &MaterialSection) -> Result<Material, SceneError> {
        let key = |field: &str| format!("[material.{name}] {field}");
        let colour_or = |field: &str, value: Option<super::file::ScalarOrVec3>, default: Vec3| {
            colour(file, &key(field), value.map_or(default, |value| value.vec3()))
        };
        let kd = colour_or("kd", section.kd, Self::DEFAULT_KD)?;
        let ns = finite_number(file, &key("ns"), section.ns.unwrap_or(Self::DEFAULT_NS))?;
        if ns < 0.0 {
            return Err(SceneError::invalid(file, key("ns"), format!("{ns} is negative")));
        }
        let ior = finite_number(file, &key("ior"), section.ior.unwrap_or(Self::DEFAULT_IOR))?;
        if ior <= 0.0 {
            return Err(SceneError::invalid(file, key("ior"), format!("{ior} is not positive")));
        }
        Ok(Material {
            name: name.to_owned(),
            ka: colour_or("ka", section.ka, kd)?,
            kd,
            ks: colour_or("ks", section.ks, Vec3::ZERO)?,
            ns,
            kr: colour_or("kr", section.kr, Vec3::ZERO)?,
            kt: colour_or("kt", section.kt, Vec3::ZERO)?,
            ior,
            fresnel: section.fresnel.unwrap_or(false),
        })
    }
}

/// The materials of one MTL file, mapped as the module documentation describes, in file order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MaterialLibrary {
    /// The materials; a name may appear twice, and then the later one is the one that counts.
    pub materials: Vec<Material>,
    /// Problems that did not stop loading, each naming the file and line; capped, so a file of bad lines
    /// cannot make millions.
    pub warnings: Warnings,
}

/// What an MTL file says about one material, before [`map_mtl`] turns it into a [`Material`].
#[derive(Debug, Default)]
struct MtlMaterial {
    /// The `newmtl` name.
    name: String,
    /// The `newmtl` line, for warnings about this material.
    line: usize,
    /// `Ka`.
    ka: Option<Vec3>,
    /// `Kd`.
    kd: Option<Vec3>,
    /// `Ks`.
    ks: Option<Vec3>,
    /// `Tf`.
    tf: Option<Vec3>,
    /// `Ns`.
    ns: Option<f32>,
    /// `Ni`.
    ni: Option<f32>,
    /// `d`.
    d: Option<f32>,
    /// `Tr`.
    tr: Option<f32>,
    /// `illum`.
    illum: Option<i64>,
}

/// Parses an MTL file; `file` names it in errors and warnings. Numbers that do not parse, are not finite, or
/// are out of range (negative colours, opacities outside 0..=1) are errors with the line.
pub(crate) fn parse_mtl(file: &str, bytes: &[u8]) -> Result<MaterialLibrary, SceneError> {
    let mut raw: Vec<MtlMaterial> = Vec::new();
    let mut warnings = Warnings::new();
    for (index, line) in bytes.split(|&byte| byte == b'\n').enumerate() {
        let number = index + 1;
        let text = String::from_utf8_lossy(line);
        let text = text.trim();
        let Some(keyword) = text.split_whitespace().next() else {
            continue;
        };
        let keyword = keyword.to_ascii_lowercase();
        if keyword == "newmtl" {
            let name = text.get(6..).unwrap_or("").trim();
            if name.is_empty() {
                return Err(SceneError::at_line(file, number, "newmtl without a material name"));
            }
            raw.push(MtlMaterial { name: name.to_owned(), line: number, ..MtlMaterial::default() });
            continue;
        }
        let Some(current) = raw.last_mut() else {
            continue;
        };
        let values = statement_values(text);
        let statement = Statement { file, line: number, keyword: &keyword, values: &values };
        match keyword.as_str() {
            "ka" | "kd" | "ks" | "tf" => {
                let Some(value) = statement.colour(&mut warnings)? else {
                    continue;
                };
                let slot = match keyword.as_str() {
                    "ka" => &mut current.ka,
                    "kd" => &mut current.kd,
                    "ks" => &mut current.ks,
                    _ => &mut current.tf,
                };
                *slot = Some(value);
            }
            "ns" => current.ns = Some(statement.number(0.0, f32::INFINITY)?),
            "ni" => current.ni = Some(statement.number(f32::NEG_INFINITY, f32::INFINITY)?),
            "d" => current.d = Some(statement.number(0.0, 1.0)?),
            "tr" => current.tr = Some(statement.number(0.0, 1.0)?),
            "illum" => current.illum = Some(statement.integer()?),
            _ => {}
        }
    }
    let materials = raw.iter().map(|material| map_mtl(file, material, &mut warnings)).collect();
    Ok(MaterialLibrary { materials, warnings })
}

/// The words after the keyword, without a trailing comment and without `d`'s `-halo` option, which changes
/// how dissolve varies with the view angle and has no meaning for this renderer.
fn statement_values(text: &str) -> Vec<&str> {
    text.split_whitespace().skip(1).take_while(|word| !word.starts_with('#')).filter(|word| *word != "-halo").collect()
}

/// One MTL statement's values, with what is needed to report a problem with them.
struct Statement<'a> {
    /// The MTL file.
    file: &'a str,
    /// Its 1-based line.
    line: usize,
    /// The keyword, lower case.
    keyword: &'a str,
    /// The words after the keyword.
    values: &'a [&'a str],
}

impl Statement<'_> {
    /// A colour: one number for gray or three; `None` (with a warning) for `spectral` and `xyz` colours.
    fn colour(&self, warnings: &mut Warnings) -> Result<Option<Vec3>, SceneError> {
        if let Some(kind @ ("spectral" | "xyz")) = self.values.first().copied() {
            warnings.push(format!(
                "{}: line {}: {} {kind} colours are not supported; ignored",
                self.file, self.line, self.keyword
            ));
            return Ok(None);
        }
        let numbers = self.values.iter().map(|word| self.parse(word)).collect::<Result<Vec<f32>, SceneError>>()?;
        let value = match numbers.as_slice() {
            [gray] => Vec3::splat(*gray),
            [r, g, b] => Vec3::new(*r, *g, *b),
            _ => return Err(self.error(format!("expected 1 or 3 numbers, found {}", numbers.len()))),
        };
        if value.min_element() < 0.0 {
            return Err(self.error("a colour component is negative"));
        }
        Ok(Some(value))
    }

    /// A single number within `min..=max`.
    fn number(&self, min: f32, max: f32) -> Result<f32, SceneError> {
        let [word] = self.values else {
            return Err(self.error(format!("expected 1 number, found {} values", self.values.len())));
        };
        let value = self.parse(word)?;
        if !(min..=max).contains(&value) {
            return Err(self.error(format!("{value} is not in {min}..={max}")));
        }
        Ok(value)
    }

    /// A single integer.
    fn integer(&self) -> Result<i64, SceneError> {
        match self.values {
            [word] => word.parse().map_err(|_| self.error(format!("{word:?} is not an integer"))),
            _ => Err(self.error(format!("expected 1 integer, found {} values", self.values.len()))),
        }
    }

    /// A finite `f32`.
    fn parse(&self, word: &str) -> Result<f32, SceneError> {
        match word.parse::<f32>() {
            Ok(value) if value.is_finite() => Ok(value),
            Ok(_) => Err(self.error(format!("{word:?} is not a finite number"))),
            Err(_) => Err(self.error(format!("{word:?} is not a number"))),
        }
    }

    /// An error about this statement.
    fn error(&self, message: impl Into<Cow<'static, str>>) -> SceneError {
        let message: Cow<'static, str> = message.into();
        SceneError::at_line(self.file, self.line, format!("{}: {message}", self.keyword))
    }
}

/// Maps what an MTL file says to a [`Material`], following the tables in the module documentation.
fn map_mtl(file: &str, mtl: &MtlMaterial, warnings: &mut Warnings) -> Material {
    let kd = mtl.kd.unwrap_or(Material::DEFAULT_KD);
    let specular = mtl.ks.unwrap_or(Vec3::ZERO);
    let opacity = mtl.d.or(mtl.tr.map(|tr| 1.0 - tr));
    let dissolve = Vec3::splat(1.0 - opacity.unwrap_or(1.0));
    let glass = mtl.tf.or(opacity.map(|d| Vec3::splat(1.0 - d))).unwrap_or(Vec3::ONE);
    let illum = mtl.illum.unwrap_or(2);
    // (ks, kr, kt, fresnel) per illumination model.
    let (ks, kr, kt, fresnel) = match illum {
        0 | 1 => (Vec3::ZERO, Vec3::ZERO, dissolve, false),
        2 | 10 => (specular, Vec3::ZERO, dissolve, false),
        3 | 8 => (specular, specular, Vec3::ZERO, false),
        4 | 6 => (specular, specular, glass, false),
        5 => (specular, specular, Vec3::ZERO, true),
        7 => (specular, specular, glass, true),
        9 => (Vec3::ZERO, specular, glass, false),
        other => {
            warnings.push(format!(
                "{file}: line {}: material {:?} has illum {other}, which is not a known model; treated as 2",
                mtl.line, mtl.name
            ));
            (specular, Vec3::ZERO, dissolve, false)
        }
    };
    let ior = match mtl.ni {
        Some(ni) if ni > 0.0 => ni,
        Some(ni) => {
            warnings.push(format!(
                "{file}: line {}: material {:?} has Ni {ni}, which is not a refractive index; using {}",
                mtl.line,
                mtl.name,
                Material::DEFAULT_IOR
            ));
            Material::DEFAULT_IOR
        }
        None => Material::DEFAULT_IOR,
    };
    Material {
        name: mtl.name.clone(),
        ka: mtl.ka.unwrap_or(kd),
        kd,
        ks,
        ns: mtl.ns.unwrap_or(Material::DEFAULT_NS),
        kr,
        kt,
        ior,
        fresnel,
    }
}
