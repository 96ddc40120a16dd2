//! The watertight ray-triangle test of Woop, Benthin and Wald (JCGT 2, 1, 2013).
//!
//! The ray is made the z axis of a sheared frame (a permutation that puts the direction's largest component
//! last, then a shear), so each edge's side test is a 2D cross product of two translated vertices. Two
//! triangles that share an edge compute that cross product from the same two vertices in the same order (up to
//! a sign flip, which floating point reproduces exactly), so a ray through the edge is inside one of them or
//! both; when an edge function is exactly zero it is recomputed in f64, where the products are exact, so the
//! tie is decided the same way by both triangles. There is no back-face culling: the nearest hit from either
//! side counts.

use glam::Vec3;

use super::Ray;

/// The per-ray constants of the test, computed once per ray and shared by every triangle it meets.
///
/// The permutation and shear are folded into three row vectors, so a vertex's sheared coordinates are dot
/// products: `x' = p[kx] - sx p[kz]` becomes `p . (e_kx - sx e_kz)`. The extra terms are exact zeros, so the
/// values are those of the paper's formulas bit for bit, and no coordinate is picked by a run-time index.
#[derive(Debug, Clone, Copy)]
pub struct WatertightRay {
    /// The ray's origin, subtracted from each vertex before shearing.
    origin: Vec3,
    /// Sheared x: `e_kx - sx e_kz`, where kz is the axis of the direction's largest component.
    row_x: Vec3,
    /// Sheared y: `e_ky - sy e_kz`.
    row_y: Vec3,
    /// Sheared z, the distance along the ray: `e_kz / d[kz]`.
    row_z: Vec3,
}

impl WatertightRay {
    pub fn new(ray: &Ray) -> WatertightRay {
        let d = ray.direction;
        let abs = d.abs();
        let kz = if abs.x >= abs.y && abs.x >= abs.z {
            0
        } else if abs.y >= abs.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Keeps the winding of the sheared triangle, so the edge functions' signs mean the same for all rays.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let unit = |axis: usize| Vec3::AXES[axis];
        let (sx, sy, sz) = (d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
        WatertightRay {
            origin: ray.origin,
            row_x: unit(kx) - unit(kz) * sx,
            row_y: unit(ky) - unit(kz) * sy,
            row_z: unit(kz) * sz,
        }
    }

    /// The hit `(t, u, v)` with the triangle `corners`, if `0 < t < t_max`; `u` and `v` are the barycentric
    /// weights of the second and third corner.
    #[inline(always)]
    pub fn intersect(&self, corners: &[Vec3; 3], t_max: f32) -> Option<(f32, f32, f32)> {
        let shear = |p: Vec3| {
            let p = p - self.origin;
            (dot(p, self.row_x), dot(p, self.row_y))
        };
        let (ax, ay) = shear(corners[0]);
        let (bx, by) = shear(corners[1]);
        let (cx, cy) = shear(corners[2]);
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        // Non-short-circuit `|`: one well-predicted branch instead of three.
        if (u == 0.0) | (v == 0.0) | (w == 0.0) {
            // An f32 product of two f32 values is exact in f64, so the difference below is correctly rounded
            // and its sign is the true sign of the edge function for the sheared points.
            let (ax, ay, bx, by, cx, cy) = (ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64);
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        let any_negative = (u < 0.0) | (v < 0.0) | (w < 0.0);
        let any_positive = (u > 0.0) | (v > 0.0) | (w > 0.0);
        if any_negative & any_positive {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let depth = |p: Vec3| dot(p - self.origin, self.row_z);
        let scaled_t = u * depth(corners[0]) + v * depth(corners[1]) + w * depth(corners[2]);
        let inv_det = 1.0 / det;
        let t = scaled_t * inv_det;
        if !(t > 0.0 && t < t_max) {
            return None;
        }
        Some((t, v * inv_det, w * inv_det))
    }
}

/// A dot product in a fixed order of operations (glam's may use SIMD shuffles whose rounding order differs
/// between builds): the shared-edge guarantee needs each vertex sheared the same way every time.
#[inline(always)]
fn dot(a: Vec3, b: Vec3) -> f32 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_corner_rays() -> ([Vec3; 3], [Vec3; 3]) {
        let p0 = Vec3::new(0.0, 0.0, 0.0);
        let p1 = Vec3::new(1.0, 0.0, 0.0);
        let p2 = Vec3::new(1.0, 1.0, 0.0);
        let p3 = Vec3::new(0.0, 1.0, 0.0);
        ([p0, p1, p2], [p0, p2, p3])
    }

    #[test]
    fn a_ray_through_the_shared_diagonal_hits_one_of_the_two_triangles() {
        let (lower, upper) = square_corner_rays();
        for i in 0..=100 {
            let s = i as f32 / 100.0;
            let target = Vec3::new(s, s, 0.0);
            let origin = Vec3::new(0.3, -0.7, 2.0);
            let ray = Ray::new(origin, target - origin);
            let w = WatertightRay::new(&ray);
            let hit = w.intersect(&lower, f32::INFINITY).or(w.intersect(&upper, f32::INFINITY));
            assert!(hit.is_some(), "crack at s = {s}");
        }
    }

    #[test]
    fn barycentrics_and_distance_are_those_of_the_plane_crossing() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let ray = Ray::new(Vec3::new(0.25, 0.5, 3.0), Vec3::new(0.0, 0.0, -2.0));
        let (t, u, v) = WatertightRay::new(&ray).intersect(&tri, f32::INFINITY).unwrap();
        assert_eq!((t, u, v), (1.5, 0.25, 0.5));
        let back = Ray::new(Vec3::new(0.25, 0.5, -3.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(WatertightRay::new(&back).intersect(&tri, f32::INFINITY).map(|h| h.0), Some(3.0));
        assert!(WatertightRay::new(&back).intersect(&tri, 3.0).is_none(), "t_max is exclusive");
    }
}
