//! The flux of a beam as it leaves its light: what the direct term would give the beam's part of the specular
//! triangle, so that the caustic it casts is neither brighter nor darker than the light that made it.
//!
//! - `falloff = "inverse_square"`: a point light of intensity `I` (per steradian) sends `I * omega` into a
//!   triangle of solid angle `omega`, with `omega` exact (Van Oosterom and Strackee, "The solid angle of a plane
//!   triangle", IEEE Trans. Biomed. Eng. 30, 1983): `tan(omega / 2) = |a . (b x c)| / (abc + (a . b) c +
//!   (a . c) b + (b . c) a)` for the corners `a, b, c` seen from the light. Four children of a beam (a triangle
//!   split at its edge midpoints) tile it, so their solid angles sum to its own.
//! - `falloff = "none"`: the direct term gives every point `Il cos(theta)`, so the flux is
//!   `Il cos(theta) area`, with `theta` the angle between the triangle's normal and the light seen from its
//!   centroid: the seed's `E = Il AreaSourceTri / AreaHitTri` (with the cosine the direct term has).

use glam::DVec3;

use crate::scene::{Falloff, PointLight};

/// The solid angle of the triangle `corners` seen from `eye`, in steradians (its absolute value: the winding
/// does not matter).
pub(crate) fn solid_angle(eye: DVec3, corners: [DVec3; 3]) -> f64 {
    let [a, b, c] = corners.map(|corner| corner - eye);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let numerator = a.dot(b.cross(c)).abs();
    let denominator = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    // atan2 keeps the angle right past a hemisphere, where the denominator turns negative.
    2.0 * libm::atan2(numerator, denominator)
}

/// The flux per colour channel that `light` sends into the triangle `corners`.
pub(crate) fn launch_flux(light: &PointLight, falloff: Falloff, corners: [DVec3; 3]) -> DVec3 {
    let power = (light.color * light.intensity).as_dvec3();
    let eye = light.position.as_dvec3();
    match falloff {
        Falloff::InverseSquare => power * solid_angle(eye, corners),
        Falloff::None => {
            let [a, b, c] = corners;
            let cross = (b - a).cross(c - a);
            let area = 0.5 * cross.length();
            let to_light = eye - (a + b + c) / 3.0;
            let cosine = (cross.dot(to_light) / (cross.length() * to_light.length())).abs();
            if cosine.is_finite() {
                power * (cosine * area)
            } else {
                DVec3::ZERO
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_octant_is_an_eighth_of_the_sphere() {
        let omega = solid_angle(DVec3::ZERO, [DVec3::X, DVec3::Y, DVec3::Z]);
        assert!((omega - std::f64::consts::PI / 2.0).abs() < 1e-15);
    }

    #[test]
    fn the_four_children_of_a_triangle_sum_to_its_solid_angle() {
        let eye = DVec3::new(0.0, 0.0, 1.0);
        let [a, b, c] = [DVec3::new(-1.0, -1.0, 0.0), DVec3::new(-1.0, 1.0, 0.0), DVec3::new(-1.0, 1.0, 0.9)];
        let (ab, bc, ca) = ((a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5);
        let children = [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]];
        let sum: f64 = children.iter().map(|child| solid_angle(eye, *child)).sum();
        assert!((sum - solid_angle(eye, [a, b, c])).abs() < 1e-15);
    }
}
