//! Where a secondary ray starts: the hit point pushed off its surface, so the ray cannot hit the triangle it
//! leaves again ("shadow acne", speckles of self-shadowing).
//!
//! After Wächter and Binder, "A Fast and Robust Method for Avoiding Self-Intersection" (Ray Tracing Gems,
//! chapter 6, 2019): the rounding errors of a hit point and of re-intersecting its triangle grow with the
//! magnitude of the coordinates, so the offset must too. A fixed epsilon is too small far from the origin
//! (acne at 1e5) and too large near it (light leaking through thin walls). Their constants are kept: a step of
//! 256 ulps (a relative `2^-15`) along the normal, and an absolute `1/65536` near zero, where ulps vanish.
//!
//! One change, and why: Wächter and Binder step each coordinate by ulps of *that coordinate*. But a ray
//! re-intersecting its triangle errs by ulps of the *largest* coordinate involved: the watertight test shears
//! the triangle's corners along the ray, so on a wall at `x = 0` whose `y` and `z` are in the hundreds, a
//! shadow ray going mostly along `y` computes its distance from the hundreds, with errors near `1e-4`, while
//! the per-coordinate rule moves `x` by only `1/65536`. That showed as speckled shadows on the default scene's
//! green wall. So here the step is 256 ulps of the largest magnitude among the triangle's corners (which bounds
//! the point's coordinates, the triangle's size and so the test's error), applied along the normal; it is a
//! power of two, so it scales the normal exactly.

use glam::Vec3;

/// The smallest offset, per unit of normal: Wächter and Binder's step for points near the origin.
const FLOAT_SCALE: f32 = 1.0 / 65536.0;
/// The offset relative to the scale of the coordinates: 256 ulps of an `f32` (`256 * 2^-23`).
const RELATIVE_STEP: f32 = 1.0 / 32768.0;

/// `point` moved off its surface towards the side of `normal` (a unit vector: use the geometric normal,
/// pointing to the side the new ray goes). `magnitude` is the largest absolute coordinate of the triangle the
/// point lies on ([`corner_magnitude`]).
pub fn offset_origin(point: Vec3, normal: Vec3, magnitude: f32) -> Vec3 {
    let step = (power_of_two_below(magnitude) * RELATIVE_STEP).max(FLOAT_SCALE);
    point + normal * step
}

/// The largest absolute coordinate of the corners: the scale of the rounding errors on the triangle.
pub fn corner_magnitude(corners: &[Vec3; 3]) -> f32 {
    corners.iter().map(|corner| corner.abs().max_element()).fold(0.0, f32::max)
}

/// The largest power of two not above `value` (its bits with the mantissa cleared), so that a multiple of it is
/// a whole number of `value`'s ulps. Zero, subnormal and NaN give 0, and then the absolute step applies.
fn power_of_two_below(value: f32) -> f32 {
    if value.is_nan() {
        return 0.0;
    }
    f32::from_bits(value.abs().to_bits() & 0x7f80_0000)
}
