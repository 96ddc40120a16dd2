//! [`Camera`]: the `[camera]` table, a pinhole camera.
//!
//! | key | default | accepted |
//! |---|---|---|
//! | `eye` | required | `[x, y, z]` |
//! | `look_at` | required | `[x, y, z]`, not equal to `eye` |
//! | `up` | `[0, 1, 0]` | `[x, y, z]`, not zero and not parallel to `look_at - eye` |
//! | `fov_y` | required | degrees, the full vertical angle, strictly between 0 and 180 |

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::error::SceneError;
use super::file::{finite, finite_number, show, CameraSection};

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Where the camera is: every primary ray starts here.
    pub eye: Vec3,
    /// A point in the middle of the image, giving the view direction.
    pub look_at: Vec3,
    /// Which way is up on the image; need not be perpendicular to the view direction, only not parallel.
    pub up: Vec3,
    /// The vertical field of view in degrees, full angle; the horizontal one follows from the aspect ratio.
    pub fov_y_degrees: f32,
}

impl Camera {
    /// The default `up`: y is up, as in most OBJ files.
    pub const DEFAULT_UP: Vec3 = Vec3::Y;

    /// Applies the defaults to `[camera]` and checks that it describes a usable view.
    pub(crate) fn from_section(file: &str, section: &CameraSection) -> Result<Camera, SceneError> {
        let eye = finite(file, "[camera] eye", Vec3::from_array(section.eye))?;
        let look_at = finite(file, "[camera] look_at", Vec3::from_array(section.look_at))?;
        let up = finite(file, "[camera] up", section.up.map_or(Self::DEFAULT_UP, Vec3::from_array))?;
        let fov_y_degrees = finite_number(file, "[camera] fov_y", section.fov_y)?;
        if !(fov_y_degrees > 0.0 && fov_y_degrees < 180.0) {
            return Err(SceneError::invalid(
                file,
                "[camera] fov_y",
                format!("{fov_y_degrees} degrees is not strictly between 0 and 180"),
            ));
        }
        if eye == look_at {
            return Err(SceneError::invalid(
                file,
                "[camera] look_at",
                format!("equals eye {}, so there is no view direction", show(eye)),
            ));
        }
        let camera = Camera { eye, look_at, up, fov_y_degrees };
        // Compared on unit vectors so the test does not depend on the scene's scale.
        let sideways = camera.view_direction().cross(up.normalize_or_zero());
        if sideways.length() <= 1e-6 {
            return Err(SceneError::invalid(
                file,
                "[camera] up",
                format!("{} is zero or parallel to the view direction", show(up)),
            ));
        }
        Ok(camera)
    }

    /// The unit vector from `eye` towards `look_at`.
    pub fn view_direction(&self) -> Vec3 {
        (self.look_at - self.eye).normalize_or_zero()
    }
}
