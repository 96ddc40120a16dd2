//! What the octree tests share: the shared models, a seeded random number generator, and ray makers.

use std::path::PathBuf;

use farm_core::geometry::{Aabb, Ray};
use glam::Vec3;

/// `../shared/scenes/models/NAME.obj`.
pub fn model_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/models").join(format!("{name}.obj"))
}

/// The triangles of a shared model, in file order.
pub fn load_model(name: &str) -> Vec<[Vec3; 3]> {
    match farm_core::scene::load_obj_triangles(&model_path(name)) {
        Ok(mesh) => mesh.positions,
        Err(error) => panic!("loading {name}: {error}"),
    }
}

/// SplitMix64: small, seeded, and the same sequence on every machine.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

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

    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// A direction uniform on the sphere.
    pub fn direction(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.unit() * 2.0 - 1.0, self.unit() * 2.0 - 1.0, self.unit() * 2.0 - 1.0);
            let len = v.length();
            if len > 1e-3 && len <= 1.0 {
                return v / len;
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
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let origin = lo + size * Vec3::new(rng.unit(), rng.unit(), rng.unit());
            Ray::new(origin, rng.direction())
        })
        .collect()
}

/// Primary rays as raykit makes them: a pinhole camera on +z looking down -z at the model.
pub fn primary_rays(triangles: &[[Vec3; 3]], width: usize, height: usize) -> Vec<Ray> {
    let b = bounds(triangles);
    let diag = b.extent().length();
    let eye = b.center() + Vec3::new(0.0, 0.0, 1.2 * diag);
    let mut rays = Vec::with_capacity(width * height);
    for y in 0..height {
        for x in 0..width {
            let u = ((x as f32 + 0.5) / width as f32 * 2.0 - 1.0) * (width as f32 / height as f32);
            let v = 1.0 - (y as f32 + 0.5) / height as f32 * 2.0;
            let d = Vec3::new(u * 0.45 * diag, v * 0.45 * diag, -1.2 * diag);
            rays.push(Ray::new(eye, d.normalize()));
        }
    }
    rays
}
