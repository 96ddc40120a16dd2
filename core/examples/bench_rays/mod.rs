//! What the ray benchmarks (`traversal_bench`, `precision_bench`) share: loading a model moved by an offset, and
//! the seeded random and primary rays raykit makes, so every run traces the same rays on every machine.
#![allow(dead_code)] // each example uses a part

use std::path::Path;

use farm_core::geometry::{Aabb, Ray};
use glam::Vec3;

/// The triangles of an OBJ file, in file order, each corner moved by `offset`.
pub fn load_moved(path: &Path, offset: Vec3) -> Result<Vec<[Vec3; 3]>, String> {
    let mesh = farm_core::scene::load_obj_triangles(path).map_err(|error| error.to_string())?;
    Ok(mesh.positions.into_iter().map(|corners| corners.map(|p| p + offset)).collect())
}

/// SplitMix64: small, seeded, and the same sequence on every machine (the one the octree tests use).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// A direction uniform on the sphere.
    pub fn direction(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.unit() * 2.0 - 1.0, self.unit() * 2.0 - 1.0, self.unit() * 2.0 - 1.0);
            let length = v.length();
            if length > 1e-3 && length <= 1.0 {
                return v / length;
            }
        }
    }
}

pub fn bounds(triangles: &[[Vec3; 3]]) -> Aabb {
    let mut b = Aabb::EMPTY;
    triangles.iter().flatten().for_each(|&p| b.grow(p));
    b
}

/// Random rays as raykit makes them: origins uniform in the bounds grown by 20% of the diagonal on every axis,
/// directions uniform on the sphere.
pub fn random_rays(triangles: &[[Vec3; 3]], n: usize, seed: u64) -> Vec<Ray> {
    let b = bounds(triangles);
    let pad = b.extent().length() * 0.2;
    let (lo, size) = (b.min - Vec3::splat(pad), b.extent() + Vec3::splat(2.0 * pad));
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| {
            let origin = lo + size * Vec3::new(rng.unit(), rng.unit(), rng.unit());
            Ray::new(origin, rng.direction())
        })
        .collect()
}

/// Primary rays as raykit makes them: a pinhole camera on +z looking down -z at the model, `side` x `side`.
pub fn primary_rays(triangles: &[[Vec3; 3]], side: usize) -> Vec<Ray> {
    let b = bounds(triangles);
    let diag = b.extent().length();
    let eye = b.center() + Vec3::new(0.0, 0.0, 1.2 * diag);
    let mut rays = Vec::with_capacity(side * side);
    for y in 0..side {
        for x in 0..side {
            let u = (x as f32 + 0.5) / side as f32 * 2.0 - 1.0;
            let v = 1.0 - (y as f32 + 0.5) / side as f32 * 2.0;
            let d = Vec3::new(u * 0.45 * diag, v * 0.45 * diag, -1.2 * diag);
            rays.push(Ray::new(eye, d.normalize()));
        }
    }
    rays
}

/// The value of `--NAME VALUE` in `args`, parsed, or `default`.
pub fn option<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> Result<T, String> {
    match args.iter().position(|arg| arg == name) {
        None => Ok(default),
        Some(at) => args
            .get(at + 1)
            .and_then(|value| value.parse().ok())
            .ok_or_else(|| format!("{name} needs a value of the right kind")),
    }
}
