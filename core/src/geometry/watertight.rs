//! The watertight ray-triangle test of Woop, Benthin and Wald (JCGT 2, 1, 2013), with its distance and its
//! error bound computed so that neither depends on how far the ray or the triangle is from the origin.
//!
//! The ray is made the z axis of a sheared frame (a permutation that puts the direction's largest component
//! last, then a shear), so each edge's side test is a 2D cross product of two translated vertices. Two
//! triangles that share an edge compute that cross product from the same two vertices in the same order (up to
//! a sign flip, which floating point reproduces exactly), so a ray through the edge is inside one of them or
//! both; when an edge function is exactly zero it is recomputed in f64, where the products are exact, so the
//! tie is decided the same way by both triangles. There is no back-face culling: the nearest hit from either
//! side counts.
//!
//! # Precision
//! - The translation and the shear run in f64 and are rounded to f32 once, so a sheared corner is off by half
//!   an ulp of *its own* sheared coordinate, its distance across the ray, which for a hit is at most the
//!   triangle's size. In f32 (the paper's form) the translation `p - o` already rounds by half an ulp of the
//!   corner's distance from the ray's origin, so a ray from 10^4 units away could not tell a triangle from its
//!   neighbour 10^-3 away. [`watertight_margin`] is the resulting bound on how far outside a triangle a reported
//!   hit can lie: a multiple of the triangle's size, the margin the octree and brute force grow boxes by.
//! - Once the edge tests pass, `t` is the ray's crossing of the triangle's plane, `n . (a - o) / n . d`, in
//!   f64, with `n` the f64 cross product of the edges (exact up to the last bits), rather than the f32
//!   interpolation of the corners' depths, whose error is a fraction of the corners' spread in depth: for a
//!   10^5-unit floor, units.
//! - Its error bound (the rounding of the cross product and the two dot products, in the manner of Pharr, Jakob
//!   and Humphreys, PBR 4th ed., section 6.8) is computed with it, and a hit whose `t` lies within that bound of
//!   the origin is rejected: it could be the surface the ray starts on.

use glam::{DVec3, Vec3};

use super::{Margin, Ray};

/// The per-ray constants of the test, computed once per ray and shared by every triangle it meets: the axis
/// permutation, the origin permuted, and the shear.
#[derive(Debug, Clone, Copy)]
pub struct WatertightRay {
    /// The axes the sheared x, y and z are taken from: kz is the axis of the direction's largest component.
    pub(super) axes: [usize; 3],
    /// The ray's origin, permuted, subtracted from each vertex before shearing (exactly, in f64).
    pub(super) origin: [f64; 3],
    /// The shear: `d[kx] / d[kz]` and `d[ky] / d[kz]`.
    pub(super) shear: [f64; 2],
    /// The ray's origin, for the plane crossing.
    start: DVec3,
    /// The ray's direction, for the plane crossing.
    direction: DVec3,
}

/// The bound on the relative rounding of the plane crossing's few f64 operations: 2^-48, 32 times the unit
/// roundoff, where a dozen roundings of the cross product and the dot products need at most 8.
const CROSSING_ERROR: f64 = 1.0 / 281_474_976_710_656.0;

impl WatertightRay {
    pub fn new(ray: &Ray) -> WatertightRay {
        let d = ray.direction.to_array();
        let abs = ray.direction.abs();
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
        let o = ray.origin.to_array().map(f64::from);
        let d64 = d.map(f64::from);
        WatertightRay {
            axes: [kx, ky, kz],
            origin: [o[kx], o[ky], o[kz]],
            shear: [d64[kx] / d64[kz], d64[ky] / d64[kz]],
            start: DVec3::from_array(o),
            direction: DVec3::from_array(d64),
        }
    }

    /// The hit `(t, u, v)` with the triangle `corners`, if `0 < t < t_max` and `t` is beyond its own error bound;
    /// `u` and `v` are the barycentric weights of the second and third corner.
    #[inline(always)]
    pub fn intersect(&self, corners: &[Vec3; 3], t_max: f32) -> Option<(f32, f32, f32)> {
        let [a, b, c] = corners.map(|p| self.sheared(p.to_array()));
        let edges = edge_functions(a, b, c);
        if !passes_edge_tests(edges) {
            return None;
        }
        self.finish(corners, edges, t_max)
    }

    /// A corner in the ray's sheared frame, `(x - sx z, y - sy z)` after the permutation and the translation,
    /// all in f64 and rounded to f32 once. [`super::triangle_packet`] computes the same operations lane by lane.
    #[inline(always)]
    pub(super) fn sheared(&self, p: [f32; 3]) -> (f32, f32) {
        let [kx, ky, kz] = self.axes;
        let [ox, oy, oz] = self.origin;
        let [sx, sy] = self.shear;
        let (x, y, z) = (f64::from(p[kx]) - ox, f64::from(p[ky]) - oy, f64::from(p[kz]) - oz);
        ((x - sx * z) as f32, (y - sy * z) as f32)
    }

    /// The rest of the test once the edge functions `[u, v, w]` have passed [`passes_edge_tests`]: the plane
    /// crossing in f64, its range, and the barycentric weights. The scalar and the packet tests share it.
    #[inline(always)]
    pub fn finish(&self, corners: &[Vec3; 3], [u, v, w]: [f32; 3], t_max: f32) -> Option<(f32, f32, f32)> {
        let det = u + v + w;
        let t = self.plane_distance(corners)?;
        let t32 = t as f32;
        if !(t32 > 0.0 && t32 < t_max) {
            return None;
        }
        let inv_det = 1.0 / det;
        Some((t32, v * inv_det, w * inv_det))
    }

    /// Where the ray crosses the triangle's plane, in f64, if that is beyond the computation's own error bound
    /// (so certainly ahead of the origin); `None` for a ray parallel to the plane.
    #[inline(always)]
    fn plane_distance(&self, corners: &[Vec3; 3]) -> Option<f64> {
        let [a, b, c] = corners.map(|p| p.as_dvec3());
        let (e1, e2) = (b - a, c - a);
        // The cross product's terms, kept apart so their magnitudes bound its rounding.
        let (xy, xz, yz) = (e1.y * e2.z, e1.z * e2.y, e1.z * e2.x);
        let (zx, xy2, yx) = (e1.x * e2.z, e1.x * e2.y, e1.y * e2.x);
        let normal = DVec3::new(xy - xz, yz - zx, xy2 - yx);
        let scale = DVec3::new(xy.abs() + xz.abs(), yz.abs() + zx.abs(), xy2.abs() + yx.abs());
        let to_corner = a - self.start;
        let inverse = 1.0 / dot(normal, self.direction);
        let t = dot(normal, to_corner) * inverse;
        if !t.is_finite() {
            return None;
        }
        let bound =
            CROSSING_ERROR * (dot(scale, to_corner.abs()) + t.abs() * dot(scale, self.direction.abs())) * inverse.abs();
        (t > bound).then_some(t)
    }
}

/// The three edge functions of a sheared triangle, `[u, v, w]` (each twice the area of the triangle the ray
/// makes with one edge): f32, and recomputed in f64 when any is exactly zero, so that two triangles sharing an
/// edge decide a ray through it the same way.
#[inline(always)]
pub(super) fn edge_functions((ax, ay): (f32, f32), (bx, by): (f32, f32), (cx, cy): (f32, f32)) -> [f32; 3] {
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    // Non-short-circuit `|`: one well-predicted branch instead of three.
    if (u == 0.0) | (v == 0.0) | (w == 0.0) {
        exact_edge_functions((ax, ay), (bx, by), (cx, cy))
    } else {
        [u, v, w]
    }
}

/// The edge functions with the products in f64: an f32 product of two f32 values is exact in f64, so each
/// difference is correctly rounded and its sign is the true sign of the edge function for the sheared points.
#[inline(always)]
pub(super) fn exact_edge_functions((ax, ay): (f32, f32), (bx, by): (f32, f32), (cx, cy): (f32, f32)) -> [f32; 3] {
    let (ax, ay, bx, by, cx, cy) = (ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64);
    [(cx * by - cy * bx) as f32, (ax * cy - ay * cx) as f32, (bx * ay - by * ax) as f32]
}

/// Whether the ray passes inside (or on) the triangle: the edge functions do not have both signs, and the
/// triangle is not seen edge-on (their sum, the determinant, is not zero; a NaN passes, as it fails no
/// comparison, and the plane crossing then rejects it).
#[inline(always)]
pub(super) fn passes_edge_tests([u, v, w]: [f32; 3]) -> bool {
    let any_negative = (u < 0.0) | (v < 0.0) | (w < 0.0);
    let any_positive = (u > 0.0) | (v > 0.0) | (w > 0.0);
    !(any_negative & any_positive) & (u + v + w != 0.0)
}

/// How far from a triangle a hit the watertight test reports can lie. Beside it, in its plane: rounding a
/// sheared corner to f32 moves it by half an ulp of its distance across the ray (at most the triangle's size for
/// any ray that comes near it), and the edge functions' own rounding is a few ulps of that again; 2^-20 (16 unit
/// roundoffs) of the sum of the bounding box's sides covers both with room. Off its plane: nothing, since the
/// distance is the exact ray's crossing of the plane up to f64 rounding, which `2^-40` of the corners' largest
/// coordinate covers (as it covers the f64 translation beside the triangle, for rays from up to 2^10 times as
/// far away as the triangle is from the origin; the absolute floor does it for a triangle at the origin).
pub fn watertight_margin(corners: &[Vec3; 3]) -> Margin {
    let [a, b, c] = corners.map(|p| p.as_dvec3());
    let lo = a.min(b).min(c);
    let hi = a.max(b).max(c);
    let size = (hi - lo).element_sum();
    let rounding = lo.abs().max(hi.abs()).max_element() * (1.0 / 1_099_511_627_776.0) + 1e-30;
    Margin { along_plane: size * (1.0 / 1_048_576.0) + rounding, across_plane: rounding }
}

/// A dot product in a fixed order of operations (glam's may use SIMD shuffles whose rounding order differs
/// between builds), so the crossing is the same bits for the octree and brute force.
#[inline(always)]
fn dot(a: DVec3, b: DVec3) -> f64 {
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
        for offset in [0.0f32, 1e4, 1e7] {
            let lower = lower.map(|p| p + Vec3::splat(offset));
            let upper = upper.map(|p| p + Vec3::splat(offset));
            // Inside the diagonal: at its ends (the square's outer corners) a ray aimed at the corner misses by its
            // own rounding, which is no crack.
            for i in 1..100 {
                let s = i as f32 / 100.0;
                let target = Vec3::new(s, s, 0.0) + Vec3::splat(offset);
                let origin = Vec3::new(0.3, -0.7, 2.0) + Vec3::splat(offset);
                let ray = Ray::new(origin, target - origin);
                let w = WatertightRay::new(&ray);
                let hit = w.intersect(&lower, f32::INFINITY).or(w.intersect(&upper, f32::INFINITY));
                assert!(hit.is_some(), "crack at s = {s}, offset {offset}");
            }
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

    #[test]
    fn the_distance_to_a_huge_triangle_is_exact_to_f32_however_far_its_corners_are() {
        // A floor 10^5 wide, a ray from just above it going down steeply: the f32 interpolation of the
        // corners' depths would be off by units, the plane crossing is off by less than an ulp.
        let floor = [Vec3::new(-5e4, 0.0, -5e4), Vec3::new(5e4, 0.0, -5e4), Vec3::new(0.0, 0.0, 5e4)];
        let ray = Ray::new(Vec3::new(0.3, 0.01, 0.2), Vec3::new(0.6, -0.8, 0.0));
        let (t, _, _) = WatertightRay::new(&ray).intersect(&floor, f32::INFINITY).unwrap();
        assert_eq!(t, (f64::from(0.01f32) / f64::from(0.8f32)) as f32);
    }

    #[test]
    fn a_hit_within_the_error_bound_of_the_origin_is_rejected() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        // Starting on the plane itself: t is exactly 0 and so never a hit, from either side.
        for dz in [1.0f32, -1.0] {
            let ray = Ray::new(Vec3::new(0.25, 0.25, 0.0), Vec3::new(0.1, 0.1, dz));
            assert!(WatertightRay::new(&ray).intersect(&tri, f32::INFINITY).is_none());
        }
        // A hair in front of it, a true hit: the bound is far smaller than that.
        let ray = Ray::new(Vec3::new(0.25, 0.25, 1e-6), Vec3::new(0.0, 0.0, -1.0));
        assert!(WatertightRay::new(&ray).intersect(&tri, f32::INFINITY).is_some());
    }
}
