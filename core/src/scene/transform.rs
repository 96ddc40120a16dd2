//! [`Transform`]: how a `[[mesh]]` is placed in the world.
//!
//! | key | default | accepted |
//! |---|---|---|
//! | `scale` | 1 | one number or `[x, y, z]`, no component 0 (negative mirrors the mesh, see [`Transform::mirrors`]) |
//! | `rotate` | `[0, 0, 0]` | `[x, y, z]`, degrees |
//! | `translate` | `[0, 0, 0]` | `[x, y, z]` |
//!
//! A vertex is scaled first, then rotated about the x axis, then about y, then about z (right-handed:
//! a positive angle turns y towards z about x, z towards x about y, x towards y about z), then translated.
//! Normals go through the inverse transpose of the linear part, which for a rotation after a scale is the same
//! rotation after dividing by the scale, and are renormalized.
//!
//! Every value is read as f64 and the arithmetic is done in f64: the placed vertex stays f64 until the scene
//! subtracts its anchor ([`super::Scene`]), so a mesh translated by 10^7 keeps its shape to f64's precision
//! instead of f32's (1 unit at 10^7). Sines and cosines come from `libm`, so a scene gives the same bytes on
//! every machine: std's `sin`/`cos` call the platform's math library, whose last bits differ between systems.
//! Angles that are multiples of 90 degrees use exact sines and cosines, so quarter turns move vertices without
//! rounding noise.

use glam::{DVec3, Vec3};

use super::error::SceneError;
use super::file::{finite_f64, show_f64, MeshSection, ScalarOrVec3};

/// Scale, rotation and translation of one mesh, with the rotation's sines and cosines worked out once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// The scale per axis, applied first.
    scale: [f64; 3],
    /// Sine and cosine of the rotation about x, y and z; `None` for no rotation, which is skipped rather
    /// than multiplied by cos 0 = 1 and sin 0 = 0, so an unrotated mesh gets no rounding from it.
    rotations: [Option<(f64, f64)>; 3],
    /// The translation, applied last.
    translate: [f64; 3],
}

impl Transform {
    /// A transform that scales, then rotates about x, y and z by `rotate_degrees`, then translates.
    pub fn new(scale: DVec3, rotate_degrees: DVec3, translate: DVec3) -> Transform {
        Transform {
            scale: scale.to_array(),
            rotations: rotate_degrees.to_array().map(sin_cos_degrees),
            translate: translate.to_array(),
        }
    }

    /// The transform of the `number`-th (1-based) `[[mesh]]`, checked: finite, and no zero scale, which
    /// would flatten the mesh and leave its normals undefined.
    pub(crate) fn from_section(file: &str, number: usize, section: &MeshSection) -> Result<Transform, SceneError> {
        let table = format!("[[mesh]] #{number}");
        Transform::from_keys(file, &table, section.scale, section.rotate, section.translate)
    }

    /// [`Transform::from_section`] for any table with the three keys, named `table` (e.g. `[[box]] #2`) in
    /// errors: the built-in shapes are placed like meshes.
    pub(crate) fn from_keys(
        file: &str,
        table: &str,
        scale: Option<ScalarOrVec3>,
        rotate: Option<[f64; 3]>,
        translate: Option<[f64; 3]>,
    ) -> Result<Transform, SceneError> {
        let key = |name: &str| format!("{table} {name}");
        let scale = finite_f64(file, &key("scale"), scale.map_or(DVec3::ONE, |value| value.0))?;
        if scale.to_array().contains(&0.0) {
            return Err(SceneError::invalid(file, key("scale"), format!("{} has a zero component", show_f64(scale))));
        }
        let rotate = finite_f64(file, &key("rotate"), rotate.map_or(DVec3::ZERO, DVec3::from_array))?;
        let translate = finite_f64(file, &key("translate"), translate.map_or(DVec3::ZERO, DVec3::from_array))?;
        Ok(Transform::new(scale, rotate, translate))
    }

    /// Whether the transform mirrors (an odd number of negative scale components), which turns a triangle's
    /// winding around; the scene reverses the corners of such a mesh's triangles, so a closed mesh stays wound
    /// outwards for refraction.
    pub fn mirrors(&self) -> bool {
        self.scale.iter().filter(|factor| **factor < 0.0).count() % 2 == 1
    }

    /// Places a vertex, in f64. The result can be infinite if the scale or translation is huge; the caller
    /// checks.
    pub fn point(&self, point: DVec3) -> DVec3 {
        let [sx, sy, sz] = self.scale;
        let scaled = [point.x * sx, point.y * sy, point.z * sz];
        let [x, y, z] = self.rotate(scaled);
        let [tx, ty, tz] = self.translate;
        DVec3::new(x + tx, y + ty, z + tz)
    }

    /// Transforms and normalizes a normal; `None` when it is zero or not finite, before or after, so the
    /// shader falls back to the geometric normal.
    pub fn normal(&self, normal: Vec3) -> Option<Vec3> {
        let [sx, sy, sz] = self.scale;
        let unscaled = [f64::from(normal.x) / sx, f64::from(normal.y) / sy, f64::from(normal.z) / sz];
        let [x, y, z] = self.rotate(unscaled);
        let length = (x * x + y * y + z * z).sqrt();
        if !(length.is_finite() && length > 0.0) {
            return None;
        }
        let unit = Vec3::new((x / length) as f32, (y / length) as f32, (z / length) as f32);
        (unit.is_finite() && unit != Vec3::ZERO).then_some(unit)
    }

    /// Rotates about x, then y, then z.
    fn rotate(&self, [mut x, mut y, mut z]: [f64; 3]) -> [f64; 3] {
        let [about_x, about_y, about_z] = self.rotations;
        if let Some((sin, cos)) = about_x {
            (y, z) = (cos * y - sin * z, sin * y + cos * z);
        }
        if let Some((sin, cos)) = about_y {
            (z, x) = (cos * z - sin * x, sin * z + cos * x);
        }
        if let Some((sin, cos)) = about_z {
            (x, y) = (cos * x - sin * y, sin * x + cos * y);
        }
        [x, y, z]
    }
}

/// `(sin, cos)` of an angle in degrees, `None` for no rotation; exact for multiples of 90 degrees.
fn sin_cos_degrees(degrees: f64) -> Option<(f64, f64)> {
    if degrees == 0.0 {
        return None;
    }
    let quarter_turns = degrees / 90.0;
    if quarter_turns.fract() == 0.0 {
        let exact = match quarter_turns.rem_euclid(4.0) as u8 {
            0 => (0.0, 1.0),
            1 => (1.0, 0.0),
            2 => (0.0, -1.0),
            _ => (-1.0, 0.0),
        };
        return Some(exact);
    }
    let radians = degrees.to_radians();
    Some((libm::sin(radians), libm::cos(radians)))
}

#[cfg(test)]
mod tests {
    use glam::{DVec3, Vec3};

    use super::Transform;

    #[test]
    fn quarter_turns_are_exact_and_follow_the_right_hand_rule() {
        let about_x = Transform::new(DVec3::ONE, DVec3::new(90.0, 0.0, 0.0), DVec3::ZERO);
        assert_eq!(about_x.point(DVec3::Y), DVec3::Z);
        let about_y = Transform::new(DVec3::ONE, DVec3::new(0.0, 90.0, 0.0), DVec3::ZERO);
        assert_eq!(about_y.point(DVec3::Z), DVec3::X);
        let about_z = Transform::new(DVec3::ONE, DVec3::new(0.0, 0.0, -270.0), DVec3::ZERO);
        assert_eq!(about_z.point(DVec3::X), DVec3::Y);
    }

    #[test]
    fn a_far_translation_keeps_the_vertex_to_f64_precision() {
        let far = Transform::new(DVec3::ONE, DVec3::ZERO, DVec3::new(12345.678, -23456.789, 34567.891) * 300.0);
        let moved = far.point(DVec3::new(0.001, 0.002, 0.003));
        let back = moved - DVec3::new(12345.678, -23456.789, 34567.891) * 300.0;
        assert!((back - DVec3::new(0.001, 0.002, 0.003)).abs().max_element() < 1e-8, "{back}");
    }

    #[test]
    fn normals_use_the_inverse_transpose() {
        // A plane x + y = 0 squashed along x: its normal tilts towards x, not towards y as the points do.
        let squash = Transform::new(DVec3::new(0.5, 1.0, 1.0), DVec3::ZERO, DVec3::ZERO);
        let normal = squash.normal(Vec3::new(1.0, 1.0, 0.0)).unwrap_or(Vec3::ZERO);
        let expected = Vec3::new(2.0, 1.0, 0.0).normalize();
        assert!((normal - expected).length() < 1e-6, "{normal}");
        assert_eq!(squash.normal(Vec3::ZERO), None);
        assert_eq!(squash.normal(Vec3::new(f32::NAN, 0.0, 1.0)), None);
    }
}
