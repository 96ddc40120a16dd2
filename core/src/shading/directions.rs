//! The directions of secondary rays: the mirror direction and Snell's law of refraction.
//!
//! Every function takes and returns unit vectors; `normal` is always the one on the side the incident ray comes
//! from (`incident . normal <= 0`), and `eta` is the relative index `n_incident / n_transmitted`.

use glam::Vec3;

/// `incident` mirrored about `normal`: `d - 2 (d . n) n`. Renormalised, so rounding does not let the length
/// drift over many bounces; a zero result (only from a zero input) stays zero and is traced as a miss.
pub fn reflect(incident: Vec3, normal: Vec3) -> Vec3 {
    (incident - normal * (2.0 * incident.dot(normal))).normalize_or_zero()
}

/// The cosine of the transmitted ray's angle to the normal, from the incident one's, by Snell's law
/// `sin t = eta sin i`; `None` under total internal reflection (`sin t >= 1`).
///
/// [`refract`] and [`crate::shading::fresnel::dielectric`] both decide total internal reflection here, so the
/// refracted ray is dropped exactly when the Fresnel reflectance is 1.
pub fn transmitted_cosine(cos_incident: f32, eta: f32) -> Option<f32> {
    let cos_i = cos_incident.clamp(0.0, 1.0);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    // A NaN (only from a corrupt scene's index) counts as total reflection, so no NaN ray is traced.
    if sin2_t.is_nan() || sin2_t >= 1.0 {
        return None;
    }
    Some((1.0 - sin2_t).sqrt())
}

/// The refracted direction, `eta d + (eta cos i - cos t) n`, or `None` under total internal reflection.
pub fn refract(incident: Vec3, normal: Vec3, eta: f32) -> Option<Vec3> {
    // Clamped so a shading normal that leans past the ray (possible at silhouettes) gives a grazing
    // refraction instead of a direction from the wrong branch of the formula.
    let cos_i = (-incident.dot(normal)).clamp(0.0, 1.0);
    let cos_t = transmitted_cosine(cos_i, eta)?;
    Some((incident * eta + normal * (eta * cos_i - cos_t)).normalize_or_zero())
}
