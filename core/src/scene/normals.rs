//! Where a mesh's shading normals come from: `[[mesh]] normals` and `crease_angle`, and the smoothing that
//! computes vertex normals for meshes that have none.
//!
//! | `normals` | the triangles' shading normals |
//! |---|---|
//! | `"file"` (default) | the OBJ's `vn` normals where a face gives them for all three corners, else flat |
//! | `"flat"` | none: every triangle is shaded with its own plane's normal, whatever the OBJ says |
//! | `"smooth"` | computed from the positions, the OBJ's `vn` ignored; edges sharper than `crease_angle` stay sharp |
//!
//! `crease_angle` (degrees, `0 ..= 180`, default 30) is allowed with `"smooth"` only. The default stays
//! `"file"` for an OBJ without normals, which renders flat as before: a scene shows what its files say unless
//! it asks otherwise, and images rendered before these keys existed do not change.
//!
//! # Smoothing
//! As modelling tools do it (Blender's sharp edges by angle, Maya's soften by angle):
//! 1. Corners are the same vertex when their positions are equal (bit for bit, `-0` = `0`), whatever the
//!    OBJ's indices: meshes exported with vertices split at texture seams are still smooth across them.
//! 2. An edge shared by exactly two triangles is smooth when their face normals are at most `crease_angle`
//!    apart (to 1e-12 in the cosine, so faces exactly at the angle count as within); every other edge is sharp, including edges of three or more triangles (non-manifold) and edges
//!    between faces wound against each other (their normals are nearly opposite).
//! 3. At each vertex, the triangles linked by smooth edges around it form a group, and every corner of the
//!    group gets the same normal: the group's face normals weighted by each triangle's angle at that corner.
//!    A crease that runs into a vertex and stops (the faces on both sides still linked around the vertex
//!    the other way) does not split it, as in those tools.
//!
//! Weighting by the corner angle (Thürmer and Wüthrich 1998) rather than by area makes the normal a
//! property of the surface, not of how it was cut into triangles: splitting a face (an OBJ polygon fanned
//! into triangles, a long thin triangle next to a small one) changes the angles' split but not their sum, so
//! the normal stays where it was, while area weights would pull it towards whichever triangles are large.
//!
//! Smoothing works on the OBJ's own coordinates, before the mesh's transform, so it computes the normals the
//! file would have had, and they are then transformed like file normals (with the inverse transpose). A
//! mesh scaled unevenly keeps the creases it was modelled with. The arithmetic is `f64`, in file order, with
//! `libm`'s trigonometry, so the normals are the same on every machine; a group's corners share one sum, so
//! they agree bit for bit. Zero-area triangles take no part and get no normals. A triangle whose three corners
//! all get its own face normal (to about 1.4e-6 radians, the rounding of coplanar neighbours) is left flat,
//! so a box stays a box of flat faces to the caustic pass too.
//!
//! Time and memory are linear in the triangles (apart from sorting the edges), whatever the valence of a
//! vertex, so no mesh can make loading hang.

use std::collections::HashMap;

use glam::{DVec3, Vec3};
use serde::Deserialize;

use super::error::SceneError;
use super::file::{finite_number, MeshSection};

/// `[[mesh]] normals` (and `[[sphere]] normals`): where the shading normals come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VertexNormals {
    /// The OBJ's own `vn` normals, where it has them.
    File,
    /// None at all: faceted.
    Flat,
    /// Computed by the smoothing above.
    Smooth,
}

/// The default `crease_angle`, in degrees: the common default of modelling tools (Blender's auto smooth).
pub const DEFAULT_CREASE_DEGREES: f32 = 30.0;

/// A `[[mesh]]`'s `normals` and `crease_angle`, checked, with the defaults applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeshNormals {
    /// Where the normals come from.
    pub mode: VertexNormals,
    /// The crease angle in degrees, for [`VertexNormals::Smooth`].
    pub crease_degrees: f32,
    /// Whether the scene file wrote `normals`, so that `"file"` on an OBJ without normals is worth a warning
    /// only when it was asked for.
    explicit: bool,
}

impl MeshNormals {
    /// The keys of the `number`-th (1-based) `[[mesh]]`.
    pub(crate) fn from_section(file: &str, number: usize, section: &MeshSection) -> Result<MeshNormals, SceneError> {
        let mode = section.normals.unwrap_or(VertexNormals::File);
        let key = format!("[[mesh]] #{number} crease_angle");
        let crease_degrees = match section.crease_angle {
            None => DEFAULT_CREASE_DEGREES,
            Some(_) if mode != VertexNormals::Smooth => {
                return Err(SceneError::invalid(file, key, "applies only with normals = \"smooth\""));
            }
            Some(degrees) => {
                let degrees = finite_number(file, &key, degrees)?;
                if !(0.0..=180.0).contains(&degrees) {
                    return Err(SceneError::invalid(file, key, format!("{degrees} is not in 0..=180 degrees")));
                }
                degrees
            }
        };
        Ok(MeshNormals { mode, crease_degrees, explicit: section.normals.is_some() })
    }

    /// Whether the scene file asked for the file's normals in so many words.
    pub(crate) fn asked_for_file(&self) -> bool {
        self.explicit && self.mode == VertexNormals::File
    }
}

/// How much below the crease angle's cosine two faces' normals may be and still count as within it, so that
/// faces exactly at the angle (a cube's with `crease_angle = 90`, whose cosine rounds to 6e-17, not 0) are.
const CREASE_TOLERANCE: f64 = 1e-12;

/// How far a smoothed corner normal may be from its own face's normal and still count as that normal:
/// `1 - cos` of about 1.4e-6 radians, far above the rounding of coplanar neighbours, far below any real bend.
const FLAT_TOLERANCE: f64 = 1e-12;

/// Smooth vertex normals for triangles given by their corners (in the OBJ's coordinates), with edges whose
/// face normals are more than `crease_degrees` apart kept sharp; `None` for a triangle that stays flat. One
/// entry per triangle, in order.
pub(crate) fn smooth_normals(triangles: &[[DVec3; 3]], crease_degrees: f32) -> Vec<Option<[Vec3; 3]>> {
    let faces: Vec<Option<Face>> = triangles.iter().map(Face::new).collect();
    let vertices = vertex_ids(triangles);
    let mut groups = Groups::new(vertices.len());
    let min_cos = libm::cos(f64::from(crease_degrees).to_radians()) - CREASE_TOLERANCE;
    for (first, i, second) in shared_edges(&vertices, &faces) {
        let (Some(Some(a)), Some(Some(b))) = (faces.get(first), faces.get(second)) else {
            continue;
        };
        if a.normal.dot(b.normal) < min_cos {
            continue;
        }
        // Link each end of the edge in `first` to the corner of `second` at the same vertex.
        for end in [i, (i + 1) % 3] {
            let vertex = vertices.get(first * 3 + end).copied();
            let matching = (0..3).find(|&k| vertices.get(second * 3 + k).copied() == vertex);
            if let Some(k) = matching {
                groups.union(first * 3 + end, second * 3 + k);
            }
        }
    }
    // Every corner adds its weighted face normal to its group's sum, in corner order, so the sum is the same
    // whichever corner the union-find made the root.
    let roots: Vec<usize> = (0..vertices.len()).map(|corner| groups.find(corner)).collect();
    let mut sums = vec![DVec3::ZERO; vertices.len()];
    for (t, face) in faces.iter().enumerate() {
        let Some(face) = face else {
            continue;
        };
        for (c, angle) in face.angles.iter().enumerate() {
            if let Some(sum) = roots.get(t * 3 + c).and_then(|&root| sums.get_mut(root)) {
                *sum += face.normal * *angle;
            }
        }
    }
    faces
        .iter()
        .enumerate()
        .map(|(t, face)| {
            let face = face.as_ref()?;
            let corners: [DVec3; 3] = std::array::from_fn(|c| {
                let sum = roots.get(t * 3 + c).and_then(|&root| sums.get(root)).copied().unwrap_or(DVec3::ZERO);
                sum.try_normalize().unwrap_or(face.normal)
            });
            let flat = corners.iter().all(|normal| normal.dot(face.normal) >= 1.0 - FLAT_TOLERANCE);
            (!flat).then(|| corners.map(|normal| normal.as_vec3()))
        })
        .collect()
}

/// What smoothing needs of a triangle with area.
#[derive(Debug, Clone, Copy)]
struct Face {
    /// The unit normal by the right-hand rule on the winding.
    normal: DVec3,
    /// The angle at each corner, in radians.
    angles: [f64; 3],
}

impl Face {
    /// `None` for a triangle whose normal is zero (no area).
    fn new(&[a, b, c]: &[DVec3; 3]) -> Option<Face> {
        let normal = (b - a).cross(c - a).try_normalize()?;
        let angle = |at: DVec3, p: DVec3, q: DVec3| {
            let (u, v) = (p - at, q - at);
            libm::atan2(u.cross(v).length(), u.dot(v))
        };
        Some(Face { normal, angles: [angle(a, b, c), angle(b, c, a), angle(c, a, b)] })
    }
}

/// A vertex number for each corner (`3 t + c`), equal for corners at the same position.
fn vertex_ids(triangles: &[[DVec3; 3]]) -> Vec<u32> {
    let mut ids: HashMap<[u64; 3], u32> = HashMap::new();
    let mut vertices = Vec::with_capacity(triangles.len() * 3);
    for position in triangles.iter().flatten() {
        // Adding 0 turns -0 into +0, so the two zeros are one position.
        let key = (*position + DVec3::ZERO).to_array().map(f64::to_bits);
        let next = u32::try_from(ids.len()).unwrap_or(u32::MAX);
        vertices.push(*ids.entry(key).or_insert(next));
    }
    vertices
}

/// The pairs of triangles that share an edge no third triangle shares: the first triangle, the number of
/// the edge in it (edge `i` runs from corner `i` to corner `i + 1`), the second triangle.
fn shared_edges(vertices: &[u32], faces: &[Option<Face>]) -> Vec<(usize, usize, usize)> {
    let mut edges: Vec<(u32, u32, usize, usize)> = Vec::with_capacity(vertices.len());
    for (t, face) in faces.iter().enumerate() {
        if face.is_none() {
            continue;
        }
        for i in 0..3 {
            let (Some(&p), Some(&q)) = (vertices.get(t * 3 + i), vertices.get(t * 3 + (i + 1) % 3)) else {
                continue;
            };
            edges.push((p.min(q), p.max(q), t, i));
        }
    }
    edges.sort_unstable();
    let mut pairs = Vec::new();
    for run in edges.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
        if let [(_, _, first, i), (_, _, second, _)] = run {
            if first != second {
                pairs.push((*first, *i, *second));
            }
        }
    }
    pairs
}

/// Disjoint sets of corners, the groups that share a normal: union-find by size with path halving, so any
/// sequence of unions and finds takes nearly linear time.
struct Groups {
    /// Each corner's parent; a root is its own.
    parent: Vec<usize>,
    /// For a root, how many corners its group has.
    size: Vec<usize>,
}

impl Groups {
    /// Every corner alone.
    fn new(corners: usize) -> Groups {
        Groups { parent: (0..corners).collect(), size: vec![1; corners] }
    }

    /// The root of `corner`'s group, pointing corners on the way at their grandparents.
    fn find(&mut self, mut corner: usize) -> usize {
        loop {
            let Some(&parent) = self.parent.get(corner) else {
                return corner;
            };
            if parent == corner {
                return corner;
            }
            let grandparent = self.parent.get(parent).copied().unwrap_or(parent);
            if let Some(slot) = self.parent.get_mut(corner) {
                *slot = grandparent;
            }
            corner = grandparent;
        }
    }

    /// Puts the groups of `a` and `b` together under the larger one's root.
    fn union(&mut self, a: usize, b: usize) {
        let (a, b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        let size = |root: usize, sizes: &[usize]| sizes.get(root).copied().unwrap_or(1);
        let (root, child) = if size(a, &self.size) >= size(b, &self.size) { (a, b) } else { (b, a) };
        let merged = size(root, &self.size) + size(child, &self.size);
        if let Some(parent) = self.parent.get_mut(child) {
            *parent = root;
        }
        if let Some(slot) = self.size.get_mut(root) {
            *slot = merged;
        }
    }
}
