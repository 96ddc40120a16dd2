//! The Fresnel reflectance of a smooth boundary between two dielectrics, without approximation (no Schlick).
//!
//! With `eta = n_incident / n_transmitted` and the angles of incidence `i` and transmission `t`:
//! `r_s = (eta cos i - cos t) / (eta cos i + cos t)` and `r_p = (cos i - eta cos t) / (cos i + eta cos t)`,
//! the reflectances are `R_s = r_s^2` and `R_p = r_p^2`, and unpolarised light is reflected by their mean.
//! Under total internal reflection both are 1. Whatever is not reflected is transmitted, so weighting the
//! reflected ray by `R` and the refracted one by `1 - R` never creates energy.

use super::directions::transmitted_cosine;

/// The fraction of light a boundary reflects, for each linear polarisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reflectance {
    /// For light polarised perpendicular to the plane of incidence; it grows steadily with the angle.
    pub s: f32,
    /// For light polarised in the plane of incidence; it falls to zero at Brewster's angle, which is what
    /// tests check the formulas against.
    pub p: f32,
}

impl Reflectance {
    /// Everything is reflected: total internal reflection.
    pub const TOTAL: Reflectance = Reflectance { s: 1.0, p: 1.0 };

    /// The reflectance for unpolarised light, the mean of the two polarisations: what the shader uses.
    pub fn unpolarized(self) -> f32 {
        0.5 * (self.s + self.p)
    }
}

/// The reflectance at incidence `cos_incident` (the cosine between the reversed incident ray and the normal on
/// its side) for the relative index `eta = n_incident / n_transmitted`.
pub fn dielectric(cos_incident: f32, eta: f32) -> Reflectance {
    let cos_i = cos_incident.clamp(0.0, 1.0);
    let Some(cos_t) = transmitted_cosine(cos_i, eta) else {
        return Reflectance::TOTAL;
    };
    // Neither denominator is zero: cos t > 0 here, and eta > 0 for any loaded material.
    let r_s = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_p = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    Reflectance { s: r_s * r_s, p: r_p * r_p }
}
