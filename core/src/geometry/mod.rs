//! Rays, boxes and the ray-triangle tests.
//!
//! Two triangle tests answer the same question, "where along this ray does it cross this triangle":
//! - [`glassner`]: the seed's method. Intersect the triangle's plane, drop the dominant axis of its normal and
//!   decide inside/outside in 2D (Glassner's "An Introduction to Ray Tracing", in Badouel's formulation with the
//!   per-triangle constants precomputed as in Wald's thesis).
//! - [`watertight`]: Woop, Benthin and Wald, "Watertight Ray/Triangle Intersection" (JCGT 2013). Edge functions
//!   shared by two triangles are computed from the same two vertices and so agree exactly in sign: a ray that
//!   meets an edge or a vertex cannot slip between the triangles that share it.
//!
//! [`triangle_packet`] holds four triangles side by side for the watertight test's edge functions on all four at
//! once, lane for lane the scalar test's operations.
//!
//! [`overlap`] is the exact triangle-box test the octree is built with; [`surface_point`] is a hit point with a
//! bound on its rounding error, and where rays leaving it start.

pub mod aabb;
pub mod glassner;
pub mod overlap;
pub mod surface_point;
pub mod triangle_packet;
pub mod watertight;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use aabb::Aabb;
pub use surface_point::SurfacePoint;

/// A ray `origin + t * direction`, `t > 0`. The direction need not be unit length; `t` is in its units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ray {
    /// Where the ray starts (the camera, or a surface point offset off its surface).
    pub origin: Vec3,
    /// Which way it goes; zero components are allowed and handled exactly.
    pub direction: Vec3,
}

impl Ray {
    pub fn new(origin: Vec3, direction: Vec3) -> Ray {
        Ray { origin, direction }
    }

    /// A ray that can be traced: finite origin and direction, and a direction that is not zero. Anything else
    /// is reported as a miss before any voxel is visited.
    pub fn is_traceable(&self) -> bool {
        self.origin.is_finite() && self.direction.is_finite() && self.direction != Vec3::ZERO
    }

    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.direction * t
    }
}

/// The nearest (or any) intersection of a ray with the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray, in units of its direction's length.
    pub t: f32,
    /// The triangle's index in the scene: its position in the OBJ files after fan-splitting.
    pub triangle: u32,
    /// Barycentric weight of the triangle's second corner, for interpolating normals.
    pub u: f32,
    /// Barycentric weight of the triangle's third corner.
    pub v: f32,
}

impl Hit {
    /// The order every query uses to pick between two hits: nearer first, and at exactly the same distance the
    /// lower triangle index, so the octree and brute force agree even where two triangles meet.
    #[inline(always)]
    pub fn is_before(&self, t: f32, triangle: u32) -> bool {
        t < self.t || (t == self.t && triangle < self.triangle)
    }
}

/// Which ray-triangle test a query uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TriangleTest {
    /// The seed's plane-then-2D projection test (Glassner/Badouel).
    Glassner,
    /// The watertight test of Woop, Benthin and Wald: no cracks at shared edges and vertices.
    #[default]
    Watertight,
}

impl std::str::FromStr for TriangleTest {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "glassner" => Ok(TriangleTest::Glassner),
            "watertight" => Ok(TriangleTest::Watertight),
            other => Err(format!("unknown triangle test \"{other}\" (expected glassner or watertight)")),
        }
    }
}

/// How far from its triangle a hit a triangle test reports can lie, in world units: what the octree grows a
/// voxel by when it decides whether to store the triangle in it, and brute force the triangle's bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margin {
    /// Beside the triangle, in its plane.
    pub along_plane: f64,
    /// Off the triangle's plane.
    pub across_plane: f64,
}

impl TriangleTest {
    /// The margin of this test's hits on `corners`. `reach` is the largest coordinate a ray's origin is expected
    /// to have (the octree's root box), which only the Glassner test's error depends on.
    pub fn margin(self, corners: &[Vec3; 3], reach: f32) -> Margin {
        match self {
            TriangleTest::Watertight => watertight::watertight_margin(corners),
            TriangleTest::Glassner => {
                let margin = glassner::glassner_margin(corners, reach);
                Margin { along_plane: margin, across_plane: margin }
            }
        }
    }
}

/// True when a triangle has no area: its corners' cross product, in f64, is zero or not finite. Such triangles
/// are kept in the scene (their indices stay those of the file) but never enter the octree, since neither test
/// can hit them meaningfully. The same f64 cross product gives the seed's test its plane, so every triangle that
/// is not degenerate has one.
pub fn is_degenerate(corners: &[Vec3; 3]) -> bool {
    let [a, b, c] = corners.map(|p| p.as_dvec3());
    let normal = (b - a).cross(c - a);
    normal == glam::DVec3::ZERO || !normal.is_finite()
}
