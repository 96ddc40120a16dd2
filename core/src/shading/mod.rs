//! Whitted shading: what colour a ray brings back from the scene.
//!
//! At the nearest hit, per RGB channel,
//! `I = ka Ia + sum over visible lights [kd Il max(N.L, 0) + ks Is max(R.V, 0)^ns] + kr C_reflected + kt C_refracted`
//! (Whitted, "An Improved Illumination Model for Shaded Display", CACM 1980), with the material terms of
//! [`crate::scene::material`]. [`whitted`] evaluates it; the pieces it is built from are here one per file:
//! - [`normal`]: the geometric and shading normals at a hit, and which side of the surface the viewer is on.
//! - [`directions`]: the mirror direction and Snell's law.
//! - [`fresnel`]: the exact dielectric Fresnel reflectance, which splits light between the two.
//! - [`counts`]: how many rays of each kind were traced.
//!
//! Where a secondary ray starts, so that it neither hits the surface it leaves ("acne") nor skips a thin wall,
//! is [`crate::geometry::surface_point`]'s: the hit point's own error bound, projected on the geometric normal.

pub mod counts;
pub mod directions;
pub mod fresnel;
pub mod normal;
mod packet;
pub mod whitted;

pub use counts::RayCounts;
pub use whitted::{FirstHit, Whitted};
