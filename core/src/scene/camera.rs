//! [`Camera`]: the `[camera]` table, a pinhole camera.
//!
//! | key | default | accepted |
//! |---|---|---|
//! | `eye` | required | `[x, y, z]` |
//! | `look_at` | required | `[x, y, z]`, not equal to `eye` |
//! | `up` | `[0, 1, 0]` | `[x, y, z]`, not zero and not parallel to `look_at - eye` |
//! | `fov_y` | required | degrees, the full vertical angle, strictly between 0 and 180 |
//!
//! The file's positions are world coordinates, read as f64 ([`WorldCamera`]); the renderer's [`Camera`] is
//! relative to the scene's anchor ([`super::Scene::anchor`]), in f32, like every other coordinate it uses.

use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

use super::error::SceneError;
use super::file::{finite_f64, finite_number, show_f64, CameraSection};

/// A pinhole camera, relative to the scene's anchor.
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

/// A pinhole camera in world coordinates, as the scene file gives it: what a job's framing is before it is
/// expressed relative to a prepared scene's anchor ([`WorldCamera::relative_to`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldCamera {
    /// Where the camera is.
    pub eye: DVec3,
    /// A point in the middle of the image.
    pub look_at: DVec3,
    /// Which way is up on the image.
    pub up: Vec3,
    /// The vertical field of view in degrees, full angle.
    pub fov_y_degrees: f32,
}

impl Camera {
    /// The default `up`: y is up, as in most OBJ files.
    pub const DEFAULT_UP: Vec3 = Vec3::Y;

    /// The unit vector from `eye` towards `look_at`.
    pub fn view_direction(&self) -> Vec3 {
        (self.look_at - self.eye).normalize_or_zero()
    }
}

impl WorldCamera {
    /// Applies the defaults to `[camera]` and checks that it describes a usable view.
    pub(crate) fn from_section(file: &str, section: &CameraSection) -> Result<WorldCamera, SceneError> {
        let eye = finite_f64(file, "[camera] eye", DVec3::from_array(section.eye))?;
        let look_at = finite_f64(file, "[camera] look_at", DVec3::from_array(section.look_at))?;
        let up = finite_f64(file, "[camera] up", section.up.map_or(Camera::DEFAULT_UP.as_dvec3(), DVec3::from_array))?;
        let fov_y_degrees = finite_number(file, "[camera] fov_y", section.fov_y)?;
        if !(fov_y_degrees > 0.0 && fov_y_degrees < 180.0) {
            return Err(SceneError::invalid(
                file,
                "[camera] fov_y",
                format!("{fov_y_degrees} degrees is not strictly between 0 and 180"),
            ));
        }
        let view = (look_at - eye).normalize_or_zero();
        if view == DVec3::ZERO {
            return Err(SceneError::invalid(
                file,
                "[camera] look_at",
                format!("equals eye {}, so there is no view direction", show_f64(eye)),
            ));
        }
        // Compared on unit vectors so the test does not depend on the scene's scale.
        let sideways = view.cross(up.normalize_or_zero());
        if sideways.length() <= 1e-6 {
            return Err(SceneError::invalid(
                file,
                "[camera] up",
                format!("{} is zero or parallel to the view direction", show_f64(up)),
            ));
        }
        Ok(WorldCamera { eye, look_at, up: up.as_vec3(), fov_y_degrees })
    }

    /// The camera relative to `anchor`: its points minus the anchor, in f64, rounded once to f32. With the eye
    /// as the anchor, the eye is exactly the origin and the view direction loses nothing.
    pub fn relative_to(&self, anchor: DVec3) -> Camera {
        Camera {
            eye: (self.eye - anchor).as_vec3(),
            look_at: (self.look_at - anchor).as_vec3(),
            up: self.up,
            fov_y_degrees: self.fov_y_degrees,
        }
    }
}
