//! [`PrimaryRays`]: the pinhole camera's rays through the image.
//!
//! With `forward = normalize(look_at - eye)`, `right = normalize(forward x up)` and
//! `true_up = right x forward`, the ray through image position `(px, py)` (in pixels, from the top-left
//! corner; pixel `(x, y)` has its centre at `(x + 0.5, y + 0.5)`) has the direction
//! `forward + (2 px / W - 1) aspect tan(fov_y / 2) right + (1 - 2 py / H) tan(fov_y / 2) true_up`,
//! normalised, with `aspect = W / H`. So row 0 is the top of the image and `x` grows to the right, as seen by a
//! viewer looking along `forward` with `up` up.
//!
//! The tangent comes from `libm` so the rays are the same bits on every machine.

use glam::Vec3;

use crate::geometry::Ray;
use crate::scene::Camera;

/// A camera set up for one image size: the frame and scales worked out once, not per ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrimaryRays {
    /// Where every primary ray starts.
    eye: Vec3,
    /// The view direction: the ray through the image's centre.
    forward: Vec3,
    /// `right` scaled by `aspect tan(fov_y / 2)`: the offset from `forward` to the image's right edge.
    right: Vec3,
    /// `true_up` scaled by `tan(fov_y / 2)`: the offset from `forward` to the image's top edge.
    up: Vec3,
    /// The image width in pixels, as the divisor of `px`.
    width: f32,
    /// The image height in pixels, as the divisor of `py`.
    height: f32,
}

impl PrimaryRays {
    /// The rays of `camera` for a `width` x `height` image.
    pub fn new(camera: &Camera, width: u32, height: u32) -> PrimaryRays {
        let forward = (camera.look_at - camera.eye).normalize_or_zero();
        let right = forward.cross(camera.up).normalize_or_zero();
        let true_up = right.cross(forward);
        let half_angle = f64::from(camera.fov_y_degrees).to_radians() * 0.5;
        let tan_half = libm::tan(half_angle) as f32;
        let (width, height) = (width as f32, height as f32);
        let aspect = width / height;
        PrimaryRays {
            eye: camera.eye,
            forward,
            right: right * (aspect * tan_half),
            up: true_up * tan_half,
            width,
            height,
        }
    }

    /// The ray through image position `(px, py)`, in pixels from the top-left corner, with a unit direction.
    /// A camera without a usable frame (only possible in a scene that was not validated) gives a zero
    /// direction, which traces as a miss.
    pub fn ray(&self, px: f32, py: f32) -> Ray {
        let sx = 2.0 * px / self.width - 1.0;
        let sy = 1.0 - 2.0 * py / self.height;
        let direction = self.forward + self.right * sx + self.up * sy;
        Ray::new(self.eye, direction.normalize_or_zero())
    }
}
