//! The normals at a hit: the geometric one, which decides sides (which way offsets go, whether a ray enters or
//! leaves a closed mesh, whether a light is behind the surface), and the shading one, interpolated from the
//! vertex normals, which the lighting and the secondary directions use so that meshes look smooth.
//!
//! Both are turned to the side of the surface the viewer (the incoming ray) is on, so the shading formulas need
//! not care which way the triangle is wound.
//!
//! Interpolated normals can be unusable or contradictory, and each such case has a defined answer:
//! - zero or not finite (opposite vertex normals cancel, a corrupt file): the geometric normal is used;
//! - on the other side of the surface from the viewer, seen against the geometric normal (vertex normals that
//!   point inwards, or a mesh seen from inside): the shading normal is flipped to the viewer's side. Shading
//!   with a normal that faces away from the viewer would make the visible side black, or send reflected rays
//!   into the surface.

use glam::{DVec3, Vec3};

use crate::scene::Triangle;

/// The normals of a surface point as the shader needs them, all unit vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceNormals {
    /// The triangle's plane normal, turned to the viewer's side: offsets and the "light is behind the surface"
    /// test use it, since it is the true surface.
    pub geometric: Vec3,
    /// The interpolated vertex normal (or the geometric one), on the viewer's side: lighting and the reflected
    /// and refracted directions use it.
    pub shading: Vec3,
    /// Whether the viewer is on the side the triangle's winding points to (counter-clockwise seen from there):
    /// for a closed mesh wound outwards, whether the ray is entering it.
    pub front: bool,
}

impl SurfaceNormals {
    /// The normals of `triangle` at barycentrics `(u, v)` (the weights of its second and third corner) for a
    /// ray travelling in `direction`.
    pub fn at(triangle: &Triangle, u: f32, v: f32, direction: Vec3) -> SurfaceNormals {
        let wound = geometric_normal(&triangle.positions);
        // Exactly grazing (dot = 0) counts as leaving, as in the refraction rule of the shader.
        let front = direction.dot(wound) < 0.0;
        let geometric = if front { wound } else { -wound };
        let interpolated = triangle.normals.and_then(|[n0, n1, n2]| {
            let n = n0 * (1.0 - u - v) + n1 * u + n2 * v;
            let unit = n.normalize_or_zero();
            (unit != Vec3::ZERO).then_some(unit)
        });
        let shading = match interpolated {
            Some(n) if n.dot(geometric) < 0.0 => -n,
            Some(n) => n,
            None => geometric,
        };
        SurfaceNormals { geometric, shading, front }
    }
}

/// The unit normal of the triangle's plane, by the right-hand rule on its winding. Computed in `f64` so that
/// tiny triangles, whose `f32` cross product can underflow to zero, still get their true normal.
fn geometric_normal(positions: &[Vec3; 3]) -> Vec3 {
    let [a, b, c]: [DVec3; 3] = positions.map(|p| p.as_dvec3());
    (b - a).cross(c - a).normalize_or_zero().as_vec3()
}
