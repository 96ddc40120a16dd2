//! [`SurfacePoint`]: a point on a triangle where a ray met it, with a conservative bound on its rounding error in
//! each coordinate, as Pharr, Jakob and Humphreys carry one with every intersection (Physically Based Rendering,
//! 4th ed., section 6.8, "Managing Rounding Error"). A ray leaving the point starts off the surface by the
//! bound's projection on the geometric normal ([`SurfacePoint::spawn_origin`]): never less than the point's
//! own error (so it cannot start behind the surface and hit it again), and no more (so it does not skip a thin
//! wall or the floor under an object standing on it).
//!
//! # Which point
//! pbrt forms the point from the hit's barycentrics, `b0 p0 + b1 p1 + b2 p2`, with the bound
//! `gamma(7) (|b0 p0| + |b1 p1| + |b2 p2|)` ([`SurfacePoint::from_barycentrics`]), which covers the
//! interpolation's rounding but not the error of the weights themselves. It follows the corners' coordinates: on
//! a floor 10^5 wide seen near its middle it is 10^-2 in the floor's plane, a noticeable shift of a contact
//! shadow against a 1-unit object (only the off-plane part, which is small, moves the ray's start). So the
//! renderer takes the ray's crossing of the triangle's plane instead, computed in f64 and rounded once to f32
//! ([`SurfacePoint::on_plane`]): its bound is half an ulp of each of its own coordinates, plus the f64
//! computation's far smaller error. The barycentric form remains for a ray exactly parallel to the plane,
//! which only a hit reported by rounding can be.

use glam::{DVec3, Vec3};

/// A point with a bound on the error of each coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// The point, rounded to f32.
    pub point: Vec3,
    /// Per coordinate, a bound on the distance between `point` and the exact point on the surface.
    pub error: Vec3,
}

/// The unit roundoff of f64 times 8: a bound on the relative error of a few f64 operations.
const F64_ERROR: f64 = 8.0 * f64::EPSILON * 0.5;

/// `gamma(n)` of f32 arithmetic, `n u / (1 - n u)` with `u = 2^-24`: the bound on `n` roundings.
fn gamma(n: f32) -> f32 {
    let u = f32::EPSILON * 0.5;
    n * u / (1.0 - n * u)
}

impl SurfacePoint {
    /// An f64 point whose coordinates are within `error` of the surface, rounded to f32: the bound gains half an
    /// ulp of each coordinate (at most `2^-24` of it, and the smallest subnormal near zero).
    pub fn from_f64(point: DVec3, error: DVec3) -> SurfacePoint {
        let rounded = point.as_vec3();
        let half_ulp = rounded.abs() * (f32::EPSILON * 0.5) + Vec3::splat(f32::from_bits(1));
        // The f64 bound rounded up to f32, so the sum stays a bound.
        let carried = error.as_vec3() * (1.0 + f32::EPSILON);
        SurfacePoint { point: rounded, error: half_ulp + carried }
    }

    /// Where the ray `origin + t direction` crosses the plane of `corners`, computed in f64 (the cross product of
    /// the edges, the crossing's `t`, the point) with the bound of that computation; `None` when the ray is
    /// parallel to the plane.
    pub fn on_plane(origin: Vec3, direction: Vec3, corners: &[Vec3; 3]) -> Option<SurfacePoint> {
        let (o, d) = (origin.as_dvec3(), direction.as_dvec3());
        let [a, b, c] = corners.map(|p| p.as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let normal = e1.cross(e2);
        let to_corner = a - o;
        let inverse = 1.0 / normal.dot(d);
        let t = normal.dot(to_corner) * inverse;
        if !t.is_finite() {
            return None;
        }
        let travel = d * t;
        let point = o + travel;
        // The cross product's components err by a few ulps of the products they are made of, bounded by the
        // edges' lengths; the dot products by a few ulps of their terms.
        let edges = e1.abs().max_element() * e2.abs().max_element() * 2.0;
        let t_error =
            F64_ERROR * edges * (to_corner.abs().element_sum() + t.abs() * d.abs().element_sum()) * inverse.abs();
        let error = d.abs() * t_error + (o.abs() + travel.abs()) * F64_ERROR;
        point.is_finite().then(|| SurfacePoint::from_f64(point, error))
    }

    /// pbrt's barycentric point `b0 p0 + b1 p1 + b2 p2` (with `b1 = u`, `b2 = v`), in f32, and its bound
    /// `gamma(7) (|b0 p0| + |b1 p1| + |b2 p2|)`.
    pub fn from_barycentrics(corners: &[Vec3; 3], u: f32, v: f32) -> SurfacePoint {
        let [a, b, c] = *corners;
        let w = 1.0 - u - v;
        let point = a * w + b * u + c * v;
        let sum = (a * w).abs() + (b * u).abs() + (c * v).abs();
        SurfacePoint { point, error: sum * gamma(7.0) }
    }

    /// The hit of a ray on a triangle: the plane crossing, or the barycentric point for a ray parallel to the
    /// plane.
    pub fn at_hit(origin: Vec3, direction: Vec3, corners: &[Vec3; 3], u: f32, v: f32) -> SurfacePoint {
        SurfacePoint::on_plane(origin, direction, corners)
            .unwrap_or_else(|| SurfacePoint::from_barycentrics(corners, u, v))
    }

    /// The point's barycentric weights of the second and third of `corners` (of the triangle it lies on), in
    /// f64: on a large triangle the hit's own f32 weights place it only to 2^-24 of the triangle's size (6
    /// thousandths on a floor 10^5 wide), these to the point's own precision.
    pub fn barycentrics(&self, corners: &[Vec3; 3]) -> (f64, f64) {
        let [a, b, c] = corners.map(|p| p.as_dvec3());
        let (e1, e2, offset) = (b - a, c - a, self.point.as_dvec3() - a);
        let normal = e1.cross(e2);
        let squared = normal.length_squared();
        (offset.cross(e2).dot(normal) / squared, e1.cross(offset).dot(normal) / squared)
    }

    /// Where a ray leaving the point towards `direction` starts: moved along the unit geometric `normal` by the
    /// error bound's projection on it, to the side `direction` goes, then each coordinate rounded one more ulp
    /// away from the point so that the move is not lost to rounding.
    pub fn spawn_origin(&self, normal: Vec3, direction: Vec3) -> Vec3 {
        let distance = normal.abs().dot(self.error);
        let offset = if direction.dot(normal) < 0.0 { -normal * distance } else { normal * distance };
        let moved = self.point + offset;
        let away = |moved: f32, offset: f32| {
            if offset > 0.0 {
                moved.next_up()
            } else if offset < 0.0 {
                moved.next_down()
            } else {
                moved
            }
        };
        Vec3::new(away(moved.x, offset.x), away(moved.y, offset.y), away(moved.z, offset.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plane_point_of_a_huge_floor_is_as_precise_as_its_own_coordinates() {
        let floor = [Vec3::new(-5e4, -1.0, -5e4), Vec3::new(5e4, -1.0, -5e4), Vec3::new(0.0, -1.0, 5e4)];
        let point = SurfacePoint::on_plane(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.3, -0.5, 0.2), &floor);
        let Some(point) = point else { panic!("the ray meets the floor") };
        assert_eq!(point.point.y, -1.0);
        assert!(point.error.max_element() < 1e-6, "{:?}", point.error);
        // The barycentric bound of the same point is dominated by the corners' 5e4.
        let barycentric = SurfacePoint::from_barycentrics(&floor, 0.3, 0.3);
        assert!(barycentric.error.x > 1e-3, "{:?}", barycentric.error);
    }

    #[test]
    fn a_spawned_origin_is_on_the_side_the_ray_goes_and_within_the_bound() {
        let tri = [Vec3::new(1e5, 0.0, 0.0), Vec3::new(1e5, 1.0, 0.0), Vec3::new(1e5, 0.0, 1.0)];
        let hit = SurfacePoint::on_plane(Vec3::new(0.0, 0.25, 0.25), Vec3::X, &tri).unwrap_or_else(|| panic!());
        for (direction, side) in [(Vec3::new(-1.0, 0.2, 0.0), -1.0f32), (Vec3::new(1.0, 0.0, 0.3), 1.0)] {
            let origin = hit.spawn_origin(Vec3::X, direction);
            assert_eq!((origin.x - 1e5).signum(), side, "{origin}");
            assert!((origin.x - 1e5).abs() <= 4.0 * hit.error.x + 0.02, "{origin} {:?}", hit.error);
        }
    }
}
