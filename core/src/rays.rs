//! The raw ray and hit files of `../shared/peers/raykit.py`, so `farm trace-rays` and Embree answer the same
//! rays and their answers can be compared.
//!
//! Both are little-endian with no header: a ray is 6 f32 (origin xyz, direction xyz); a hit is an i32 triangle
//! index (-1 for a miss) then an f32 distance (infinity for a miss).

use std::io::{Read, Write};

use glam::Vec3;

use crate::geometry::{Hit, Ray};

/// Bytes per ray in a `.rays` file.
pub const RAY_BYTES: usize = 24;
/// Bytes per hit in a `.hits` file.
pub const HIT_BYTES: usize = 8;

/// Why a ray or hit file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RayFileError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The file's length is not a multiple of a ray's.
    #[error("{path}: {len} bytes is not a whole number of 24-byte rays")]
    Truncated {
        /// The file.
        path: String,
        /// Its length in bytes.
        len: usize,
    },
}

/// Reads every ray of a `.rays` file.
pub fn read_rays(path: &std::path::Path) -> Result<Vec<Ray>, RayFileError> {
    let name = path.display().to_string();
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| RayFileError::Io { path: name.clone(), source })?;
    if bytes.len() % RAY_BYTES != 0 {
        return Err(RayFileError::Truncated { path: name, len: bytes.len() });
    }
    Ok(bytes
        .chunks_exact(RAY_BYTES)
        .map(|ray| {
            let f = |i: usize| f32::from_le_bytes([ray[4 * i], ray[4 * i + 1], ray[4 * i + 2], ray[4 * i + 3]]);
            Ray::new(Vec3::new(f(0), f(1), f(2)), Vec3::new(f(3), f(4), f(5)))
        })
        .collect())
}

/// Writes one hit per ray in a `.hits` file.
pub fn write_hits(path: &std::path::Path, hits: &[Option<Hit>]) -> Result<(), RayFileError> {
    let mut bytes = Vec::with_capacity(hits.len() * HIT_BYTES);
    for hit in hits {
        let (index, t) = hit.map_or((-1i32, f32::INFINITY), |h| (h.triangle as i32, h.t));
        bytes.extend_from_slice(&index.to_le_bytes());
        bytes.extend_from_slice(&t.to_le_bytes());
    }
    std::fs::File::create(path)
        .and_then(|mut f| f.write_all(&bytes))
        .map_err(|source| RayFileError::Io { path: path.display().to_string(), source })
}

/// Writes rays in the `.rays` format (for tests and benchmarks that make their own).
pub fn write_rays(path: &std::path::Path, rays: &[Ray]) -> Result<(), RayFileError> {
    let mut bytes = Vec::with_capacity(rays.len() * RAY_BYTES);
    for ray in rays {
        for value in ray.origin.to_array().into_iter().chain(ray.direction.to_array()) {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
    }
    std::fs::File::create(path)
        .and_then(|mut f| f.write_all(&bytes))
        .map_err(|source| RayFileError::Io { path: path.display().to_string(), source })
}
