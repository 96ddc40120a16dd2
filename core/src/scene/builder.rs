//! Assembling a [`Scene`](super::Scene)'s triangles and materials mesh after mesh: parsing each OBJ and
//! material library once, placing the triangles, deduplicating materials and collecting warnings.

use std::collections::HashMap;

use glam::{DVec3, Vec3};

use super::bundle::resolve_reference;
use super::material::{parse_mtl, MaterialLibrary};
use super::normals::{smooth_normals, MeshNormals, VertexNormals};
use super::obj::{parse_obj, plural, ObjMesh, ObjTriangle};
use super::{Material, SceneBundle, SceneError, Transform, Triangle, Warnings, MAX_TRIANGLES};

/// Whether a triangle's edges have an exactly zero cross product.
pub(super) fn is_degenerate([a, b, c]: &[Vec3; 3]) -> bool {
    (*b - *a).cross(*c - *a) == Vec3::ZERO
}

/// The warning for `count` zero-area triangles in `file`.
pub(super) fn degenerate_warning(file: &str, count: usize) -> String {
    format!("{file}: {count} zero-area triangle{} dropped from the octree", plural(count))
}

/// The part of loading that accumulates over meshes: materials, triangles, warnings, and the OBJ and MTL
/// files parsed so far, so a file used twice is parsed (and warned about) once.
pub(super) struct Builder<'a> {
    /// Where files come from.
    bundle: &'a SceneBundle,
    /// The most triangles the scene may have: the caller's limit, at most [`MAX_TRIANGLES`].
    max_triangles: usize,
    /// The world point subtracted from every placed vertex before it is rounded to f32.
    anchor: DVec3,
    /// The scene's materials so far.
    pub(super) materials: Vec<Material>,
    /// Each material's index, by its exact content.
    material_index: HashMap<MaterialKey, u32>,
    /// The scene's triangles so far.
    pub(super) triangles: Vec<Triangle>,
    /// The scene's warnings so far, deduplicated and capped.
    pub(super) warnings: Warnings,
    /// Parsed OBJ files by bundle name.
    meshes: HashMap<String, ObjMesh>,
    /// Parsed material libraries by bundle name; `None` for one that is not in the bundle.
    libraries: HashMap<String, Option<MaterialLibrary>>,
    /// The objects (meshes and shapes) added so far: the next one's [`Triangle::object`].
    objects: u32,
}

/// Where the triangles being added get their shading normals from.
enum CornerNormals {
    /// Their own (from the OBJ's `vn`, or the shape's).
    File,
    /// Nowhere: flat.
    Flat,
    /// Smoothing's, one entry per triangle.
    Computed(Vec<Option<[Vec3; 3]>>),
}

impl CornerNormals {
    /// The normals of triangle `index`, `source`, before the transform.
    fn of(&self, index: usize, source: &ObjTriangle) -> Option<[Vec3; 3]> {
        match self {
            CornerNormals::File => source.normals,
            CornerNormals::Flat => None,
            CornerNormals::Computed(normals) => normals.get(index).copied().flatten(),
        }
    }
}

/// A material's identity for deduplication: its name and the bits of every number.
type MaterialKey = (String, [u32; 17], bool);

/// The deduplication key of a material.
fn material_key(material: &Material) -> MaterialKey {
    let mut bits = [0_u32; 17];
    let values = [material.ka, material.kd, material.ks, material.kr, material.kt]
        .into_iter()
        .flat_map(|value| value.to_array())
        .chain([material.ns, material.ior]);
    for (slot, value) in bits.iter_mut().zip(values) {
        *slot = value.to_bits();
    }
    (material.name.clone(), bits, material.fresnel)
}

impl<'a> Builder<'a> {
    /// An empty scene that reads files from `bundle`.
    pub(super) fn new(bundle: &'a SceneBundle, max_triangles: usize, anchor: DVec3) -> Builder<'a> {
        Builder {
            bundle,
            max_triangles,
            anchor,
            materials: Vec::new(),
            material_index: HashMap::new(),
            triangles: Vec::new(),
            warnings: Warnings::new(),
            meshes: HashMap::new(),
            libraries: HashMap::new(),
            objects: 0,
        }
    }

    /// Adds the triangles of the OBJ `obj_name`, the `number`-th `[[mesh]]`, placed by `transform`, with
    /// `assigned` as every triangle's material if given, else the OBJ's own materials, and shading normals as
    /// `normals` says.
    pub(super) fn add_mesh(
        &mut self,
        number: usize,
        obj_name: &str,
        transform: &Transform,
        assigned: Option<&Material>,
        normals: &MeshNormals,
    ) -> Result<(), SceneError> {
        let mesh = match self.meshes.remove(obj_name) {
            Some(mesh) => mesh,
            None => {
                let bytes = self.bundle.get(obj_name).ok_or_else(|| SceneError::NotInBundle {
                    file: self.bundle.scene_name.clone(),
                    what: "mesh".into(),
                    name: obj_name.to_owned(),
                })?;
                // Parsing stops where this file would take the scene over its limit, and the error names the
                // scene's limit, not what was left of it.
                let remaining = self.max_triangles.saturating_sub(self.triangles.len());
                let mesh = parse_obj(obj_name, bytes, remaining).map_err(|error| match error {
                    SceneError::TooManyTriangles { file, .. } => {
                        SceneError::TooManyTriangles { file, limit: self.max_triangles }
                    }
                    error => error,
                })?;
                self.warnings.extend(mesh.warnings.iter().cloned());
                mesh
            }
        };
        if normals.asked_for_file() && mesh.triangles.iter().all(|triangle| triangle.normals.is_none()) {
            self.warnings.push(format!(
                "{obj_name}: normals = \"file\" but the file has no vertex normals, so [[mesh]] #{number} renders \
                 flat (normals = \"smooth\" computes them)"
            ));
        }
        let corners = match normals.mode {
            VertexNormals::File => CornerNormals::File,
            VertexNormals::Flat => CornerNormals::Flat,
            VertexNormals::Smooth => {
                let positions: Vec<[DVec3; 3]> =
                    mesh.triangles.iter().map(|triangle| triangle.positions.map(DVec3::from)).collect();
                CornerNormals::Computed(smooth_normals(&positions, normals.crease_degrees))
            }
        };
        let table = format!("[[mesh]] #{number}");
        let added = self.add_triangles(&table, obj_name, &mesh, transform, assigned, &corners);
        self.meshes.insert(obj_name.to_owned(), mesh);
        added
    }

    /// Adds a built-in shape's triangles (with their own normals, if any), described as `table` (e.g.
    /// `[[box]] #2`) in errors and warnings.
    pub(super) fn add_shape(
        &mut self,
        table: &str,
        triangles: Vec<ObjTriangle>,
        transform: &Transform,
        assigned: Option<&Material>,
    ) -> Result<(), SceneError> {
        let mesh =
            ObjMesh { triangles, material_names: Vec::new(), material_libraries: Vec::new(), warnings: Vec::new() };
        self.add_triangles(table, table, &mesh, transform, assigned, &CornerNormals::File)
    }

    /// [`Builder::add_mesh`] once the OBJ is parsed, and [`Builder::add_shape`]: `table` is the scene-file
    /// table they come from, `obj_name` the file (or the table, for a shape).
    fn add_triangles(
        &mut self,
        table: &str,
        obj_name: &str,
        mesh: &ObjMesh,
        transform: &Transform,
        assigned: Option<&Material>,
        corners: &CornerNormals,
    ) -> Result<(), SceneError> {
        if self.triangles.len().saturating_add(mesh.triangles.len()) > self.max_triangles {
            return Err(SceneError::TooManyTriangles { file: obj_name.to_owned(), limit: self.max_triangles });
        }
        let default = assigned.cloned().unwrap_or_else(Material::default_diffuse);
        let by_usemtl = match assigned {
            Some(material) => vec![material.clone(); mesh.material_names.len()],
            None => self.obj_materials(obj_name, mesh)?,
        };
        // The scene index of each `usemtl` slot (the last one for faces without `usemtl`), filled on first use
        // so that only materials some triangle uses enter the scene.
        let mut slots: Vec<Option<u32>> = vec![None; by_usemtl.len() + 1];
        let mut degenerate = 0;
        let object = self.objects;
        self.objects += 1;
        for (index, source) in mesh.triangles.iter().enumerate() {
            let slot = source.material.and_then(|index| usize::try_from(index).ok()).unwrap_or(by_usemtl.len());
            let material = match slots.get(slot).copied().flatten() {
                Some(index) => index,
                None => {
                    let index = self.material(by_usemtl.get(slot).unwrap_or(&default))?;
                    if let Some(cached) = slots.get_mut(slot) {
                        *cached = Some(index);
                    }
                    index
                }
            };
            let mut positions = source.positions.map(|position| (transform.point(position) - self.anchor).as_vec3());
            if !positions.iter().all(|position| position.is_finite()) {
                return Err(SceneError::Invalid {
                    file: self.bundle.scene_name.clone(),
                    key: table.to_owned(),
                    message: format!(
                        "the transform moves vertices of {obj_name:?} beyond the range of f32 from the scene's anchor"
                    ),
                });
            }
            let mut normals = corners
                .of(index, source)
                .and_then(|[a, b, c]| Some([transform.normal(a)?, transform.normal(b)?, transform.normal(c)?]));
            if transform.mirrors() {
                positions.swap(1, 2);
                if let Some(normals) = &mut normals {
                    normals.swap(1, 2);
                }
            }
            let triangle = Triangle { positions, normals, material, object, degenerate: is_degenerate(&positions) };
            degenerate += usize::from(triangle.degenerate);
            self.triangles.push(triangle);
        }
        if degenerate > 0 {
            self.warnings.push(degenerate_warning(obj_name, degenerate));
        }
        Ok(())
    }

    /// The material of each of the OBJ's `usemtl` names, from the OBJ's material libraries or the default;
    /// warns about missing libraries and unknown names.
    fn obj_materials(&mut self, obj_name: &str, mesh: &ObjMesh) -> Result<Vec<Material>, SceneError> {
        let mut by_name: HashMap<String, Material> = HashMap::new();
        for reference in &mesh.material_libraries {
            let Ok(name) = resolve_reference(obj_name, reference) else {
                self.warnings.push(format!(
                    "{obj_name}: material library {reference:?} cannot be used (absolute or empty path); \
                     its materials fall back to the default"
                ));
                continue;
            };
            for material in self.library(obj_name, reference, &name)? {
                by_name.insert(material.name.clone(), material.clone());
            }
        }
        let mut uses = vec![0_usize; mesh.material_names.len()];
        for triangle in &mesh.triangles {
            if let Some(count) = triangle.material.and_then(|index| uses.get_mut(usize::try_from(index).ok()?)) {
                *count += 1;
            }
        }
        let mut materials = Vec::with_capacity(mesh.material_names.len());
        for (name, count) in mesh.material_names.iter().zip(uses) {
            match by_name.get(name) {
                Some(material) => materials.push(material.clone()),
                None => {
                    if count > 0 {
                        self.warnings.push(format!(
                            "{obj_name}: usemtl {name:?} names no material in its material libraries; \
                             its {count} triangle{} use the default material",
                            plural(count)
                        ));
                    }
                    materials.push(Material::default_diffuse());
                }
            }
        }
        Ok(materials)
    }

    /// The materials of the library `name` (written `reference` in `obj_name`), parsed once; empty, with a
    /// warning the first time, if the bundle does not have it.
    fn library(&mut self, obj_name: &str, reference: &str, name: &str) -> Result<&[Material], SceneError> {
        if !self.libraries.contains_key(name) {
            let library = match self.bundle.get(name) {
                Some(bytes) => {
                    let library = parse_mtl(name, bytes)?;
                    self.warnings.append(&library.warnings);
                    Some(library)
                }
                None => {
                    self.warnings.push(format!(
                        "{obj_name}: material library {reference:?} not found; its materials fall back to \
                         the default"
                    ));
                    None
                }
            };
            self.libraries.insert(name.to_owned(), library);
        }
        Ok(self.libraries.get(name).and_then(Option::as_ref).map_or(&[], |library| library.materials.as_slice()))
    }

    /// The index of `material` in the scene, adding it if it is new.
    fn material(&mut self, material: &Material) -> Result<u32, SceneError> {
        let key = material_key(material);
        if let Some(&index) = self.material_index.get(&key) {
            return Ok(index);
        }
        let index = u32::try_from(self.materials.len())
            .map_err(|_| SceneError::TooManyTriangles { file: self.bundle.scene_name.clone(), limit: MAX_TRIANGLES })?;
        self.materials.push(material.clone());
        self.material_index.insert(key, index);
        Ok(index)
    }
}
