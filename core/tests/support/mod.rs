//! What the core's tests share: the shared models and ray makers ([`models`]), the octree's exactness check
//! against brute force ([`exact`]), and scenes built in code for
//! the caustics tests ([`caustics`]: the closed-form scenes) and the render and shading tests ([`render`]), and
//! scenes written as files and placed anywhere for the precision tests ([`precision`]).
//! The two scene builders share their materials and triangles, here.

pub mod caustics;
pub mod exact;
pub mod models;
pub mod precision;
pub mod render;

use farm_core::scene::{Material, Triangle};
use glam::Vec3;

/// A material with no term at all; tests set the ones they need.
pub fn black() -> Material {
    Material {
        name: "test".into(),
        ka: Vec3::ZERO,
        kd: Vec3::ZERO,
        ks: Vec3::ZERO,
        ns: 1.0,
        kr: Vec3::ZERO,
        kt: Vec3::ZERO,
        ior: 1.5,
        fresnel: false,
    }
}

/// A flat triangle of material `material`.
pub fn triangle(positions: [Vec3; 3], material: u32) -> Triangle {
    Triangle { positions, normals: None, material, object: 0, degenerate: false }
}
