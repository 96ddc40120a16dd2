//! The seed's ray-triangle test: the plane first, then a 2D inside test with the dominant axis dropped.
//!
//! Glassner ("An Introduction to Ray Tracing", 1989) describes it; Badouel's formulation writes the hit point
//! in barycentric coordinates of the projected triangle. Everything that depends only on the triangle is
//! precomputed, in the layout of Wald's thesis (2004, ch. 7): the plane as `p_k + n_u p_u + n_v p_v = n_d`
//! with `k` the normal's dominant axis, and the two barycentric weights as affine functions of the projected
//! hit point. Per ray and triangle that leaves one division and a few multiply-adds. The test is not
//! watertight: the plane and the edge tests round independently per triangle, so a ray through a shared edge
//! can miss both triangles (BENCHMARKS.md counts how often).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::Ray;

/// A triangle prepared for the projection test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProjectedTriangle {
    /// The normal's u component over its dominant component.
    n_u: f32,
    /// The normal's v component over its dominant component.
    n_v: f32,
    /// The plane's offset over the normal's dominant component.
    n_d: f32,
    /// The dominant axis of the normal, the one dropped for the 2D test.
    k: u32,
    /// The weight of the second corner as `b_nu * h_u + b_nv * h_v + b_d` of the projected hit point h.
    b_nu: f32,
    b_nv: f32,
    b_d: f32,
    /// The weight of the third corner, the same way.
    c_nu: f32,
    c_nv: f32,
    c_d: f32,
}

impl ProjectedTriangle {
    /// A plane no ray meets (its offset is NaN, so no `t` passes `t > 0`).
    pub const MISS: ProjectedTriangle = ProjectedTriangle {
        n_u: 0.0,
        n_v: 0.0,
        n_d: f32::NAN,
        k: 0,
        b_nu: 0.0,
        b_nv: 0.0,
        b_d: 0.0,
        c_nu: 0.0,
        c_nv: 0.0,
        c_d: 0.0,
    };

    /// Prepares a triangle; `None` for one without area, which has no plane to intersect.
    pub fn new(corners: &[Vec3; 3]) -> Option<ProjectedTriangle> {
        let [a, b, c] = corners.map(|p| p.as_dvec3());
        let to_b = b - a;
        let to_c = c - a;
        let normal = to_b.cross(to_c);
        let abs = normal.abs();
        let k = if abs.x >= abs.y && abs.x >= abs.z {
            0
        } else if abs.y >= abs.z {
            1
        } else {
            2
        };
        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
        if normal[k] == 0.0 || !normal.is_finite() {
            return None;
        }
        let det = to_b[u] * to_c[v] - to_b[v] * to_c[u];
        if det == 0.0 {
            return None;
        }
        Some(ProjectedTriangle {
            n_u: (normal[u] / normal[k]) as f32,
            n_v: (normal[v] / normal[k]) as f32,
            n_d: (normal.dot(a) / normal[k]) as f32,
            k: k as u32,
            b_nu: (to_c[v] / det) as f32,
            b_nv: (-to_c[u] / det) as f32,
            b_d: ((to_c[u] * a[v] - to_c[v] * a[u]) / det) as f32,
            c_nu: (-to_b[v] / det) as f32,
            c_nv: (to_b[u] / det) as f32,
            c_d: ((to_b[v] * a[u] - to_b[u] * a[v]) / det) as f32,
        })
    }

    /// The hit `(t, u, v)`, if `0 < t < t_max` and `t` is beyond its own error bound; `u` and `v` are the
    /// weights of the second and third corner.
    #[inline(always)]
    pub fn intersect(&self, ray: &GlassnerRay, t_max: f32) -> Option<(f32, f32, f32)> {
        let k = (self.k & 3) as usize;
        let (o, d) = (&ray.origin, &ray.direction);
        let denominator = d[k] + self.n_u * d[k + 1] + self.n_v * d[k + 2];
        let t = (self.n_d - o[k] - self.n_u * o[k + 1] - self.n_v * o[k + 2]) / denominator;
        if !(t > 0.0 && t < t_max) {
            return None;
        }
        let hu = o[k + 1] + t * d[k + 1];
        let hv = o[k + 2] + t * d[k + 2];
        let beta = self.b_nu * hu + self.b_nv * hv + self.b_d;
        if beta < 0.0 {
            return None;
        }
        let gamma = self.c_nu * hu + self.c_nv * hv + self.c_d;
        if gamma < 0.0 || beta + gamma > 1.0 {
            return None;
        }
        // The numerator's terms bound its rounding (a few ulps of the largest); a `t` within that of the origin
        // could be the surface the ray starts on.
        let terms = self.n_d.abs() + o[k].abs() + (self.n_u * o[k + 1]).abs() + (self.n_v * o[k + 2]).abs();
        if t <= terms * (1.0 / 2_097_152.0) / denominator.abs() {
            return None;
        }
        Some((t, beta, gamma))
    }
}

/// How far outside a triangle a hit the projection test reports can lie. The test works in world coordinates
/// (the plane's offset, the projected hit point `o + t d`), so its rounding grows with the coordinates of the
/// triangle and of the ray's origin, whichever is larger: 2^-17 (64 unit roundoffs) of the larger of the
/// corners' largest coordinate and `reach`, the largest coordinate a ray's origin is expected to have. That is
/// the seed's own precision, kept for comparison; the watertight test's does not depend on the coordinates.
pub fn glassner_margin(corners: &[Vec3; 3], reach: f32) -> f64 {
    let magnitude = corners.iter().map(|p| p.abs().max_element()).fold(reach.abs(), f32::max);
    f64::from(magnitude) * (1.0 / 131_072.0) + 1e-30
}

/// A ray laid out for the projection test: each coordinate array repeats x and y after z, so the axes `k`,
/// `k + 1` and `k + 2` (mod 3) of any dominant axis `k` are read without a division or a branch.
#[derive(Debug, Clone, Copy)]
pub struct GlassnerRay {
    /// The origin as x, y, z, x, y, and padding up to 8 so indexing by `k & 3` plus 2 needs no bounds check.
    origin: [f32; 8],
    /// The direction, laid out the same way.
    direction: [f32; 8],
}

impl GlassnerRay {
    pub fn new(ray: &Ray) -> GlassnerRay {
        let spread = |v: Vec3| [v.x, v.y, v.z, v.x, v.y, 0.0, 0.0, 0.0];
        GlassnerRay { origin: spread(ray.origin), direction: spread(ray.direction) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_plane_crossing_on_every_dominant_axis() {
        let tris = [[Vec3::ZERO, Vec3::Y, Vec3::Z], [Vec3::ZERO, Vec3::Z, Vec3::X], [Vec3::ZERO, Vec3::X, Vec3::Y]];
        for (axis, tri) in tris.iter().enumerate() {
            let p = ProjectedTriangle::new(tri).unwrap();
            let mut origin = Vec3::splat(0.25);
            origin[axis] = 2.0;
            let mut dir = Vec3::ZERO;
            dir[axis] = -1.0;
            let (t, u, v) = p.intersect(&GlassnerRay::new(&Ray::new(origin, dir)), f32::INFINITY).unwrap();
            assert_eq!((t, u, v), (2.0, 0.25, 0.25));
            dir[axis] = 1.0;
            assert!(
                p.intersect(&GlassnerRay::new(&Ray::new(origin, dir)), f32::INFINITY).is_none(),
                "behind the origin"
            );
        }
    }

    #[test]
    fn degenerate_triangles_have_no_plane() {
        assert!(ProjectedTriangle::new(&[Vec3::ZERO, Vec3::X, Vec3::X * 2.0]).is_none());
        assert!(ProjectedTriangle::new(&[Vec3::ONE; 3]).is_none());
    }
}
