//! [`PointLight`]: one `[[light]]` table.
//!
//! | key | default | accepted |
//! |---|---|---|
//! | `position` | required | `[x, y, z]` |
//! | `color` | `[1, 1, 1]` | `[r, g, b]` or one number for gray, each >= 0 |
//! | `intensity` | 1 | >= 0 |
//!
//! What reaches a surface is `color * intensity`, divided by the squared distance when
//! `[render] falloff = "inverse_square"`. The position is read in f64 and kept relative to the scene's anchor.

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::error::SceneError;
use super::file::{colour, finite, finite_f64, finite_number, LightSection};

/// A point light.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointLight {
    /// Where the light is, relative to the scene's anchor; shadow rays are traced towards it.
    pub position: Vec3,
    /// Its colour, kept apart from the intensity so a scene can dim a light without retyping its colour.
    pub color: Vec3,
    /// A factor on the colour.
    pub intensity: f32,
}

impl PointLight {
    /// Applies the defaults to the `number`-th (1-based) `[[light]]`, places it relative to `anchor` and checks
    /// it.
    pub(crate) fn from_section(
        file: &str,
        number: usize,
        section: &LightSection,
        anchor: DVec3,
    ) -> Result<PointLight, SceneError> {
        let key = |name: &str| format!("[[light]] #{number} {name}");
        let intensity = finite_number(file, &key("intensity"), section.intensity.unwrap_or(1.0))?;
        if intensity < 0.0 {
            return Err(SceneError::invalid(file, key("intensity"), format!("{intensity} is negative")));
        }
        let position = finite_f64(file, &key("position"), DVec3::from_array(section.position))?;
        Ok(PointLight {
            position: finite(file, &key("position"), (position - anchor).as_vec3())?,
            color: colour(file, &key("color"), section.color.map_or(Vec3::ONE, |value| value.vec3()))?,
            intensity,
        })
    }
}
