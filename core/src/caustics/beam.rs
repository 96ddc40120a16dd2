//! Beams: where one leaves its light (a [`Domain`], part of a specular source triangle), which reflections and
//! refractions it has taken (a [`Path`]), and its corners once it has left a surface ([`CornerRay`]).
//!
//! A domain is a triangle in the source triangle's barycentric coordinates `(u, v)`, the weights of its second
//! and third corner. Splitting at the edge midpoints halves dyadic coordinates exactly, so a corner shared by
//! two children, or by two source triangles along their shared edge, is the same point to the last bit, and the
//! beams that share it land on the same point too: what lets [`super::corner_irradiance`] find them.

use glam::{DVec2, DVec3, Vec3};

use crate::geometry::{Ray, SurfacePoint};

/// How far a probe sits inside its beam: this fraction of the way from the corner to the beam's centre.
const PROBE_INSET: f64 = 1.0 / 256.0;

/// The part of a source triangle a beam covers, where it leaves the light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Domain {
    /// The three corners in the source triangle's barycentric coordinates, counter-clockwise in `(u, v)`.
    pub corners: [DVec2; 3],
    /// How many times it has been split from the whole triangle: the subdivision limit counts these.
    pub level: u32,
}

/// One of the two ways a beam leaves a specular surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Branch {
    /// The mirror direction.
    Reflect,
    /// Snell's law.
    Refract,
}

/// The branches a beam has taken at its specular events, in order; at most 64, the deepest `max_depth`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Path {
    /// Bit `i` is set when event `i` refracted.
    refracted: u64,
    /// The number of events.
    len: u32,
}

/// One corner of a beam that has left a surface.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CornerRay {
    /// Where the exact corner left the surface (on it, not offset): the caustic triangle's corners come from here.
    pub origin: DVec3,
    /// The exact corner's unit direction.
    pub direction: Vec3,
    /// The probe: a ray just inside the beam near this corner, offset off the surface, for the octree.
    pub probe: Ray,
}

impl Domain {
    /// The whole source triangle.
    pub fn whole() -> Domain {
        Domain { corners: [DVec2::ZERO, DVec2::X, DVec2::Y], level: 0 }
    }

    /// The four children: one at each corner, then the middle one, all counter-clockwise like the parent.
    pub fn split(&self) -> [Domain; 4] {
        let [a, b, c] = self.corners;
        let (ab, bc, ca) = ((a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5);
        let level = self.level + 1;
        [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]].map(|corners| Domain { corners, level })
    }

    /// The barycentric coordinates of the probe for corner `corner`.
    pub fn probe(&self, corner: usize) -> DVec2 {
        let [a, b, c] = self.corners;
        let centre = (a + b + c) / 3.0;
        let at = self.corners[corner % 3];
        at + (centre - at) * PROBE_INSET
    }
}

/// The point with barycentric coordinates `bary` on the triangle `corners`, as `w0 p0 + w1 p1 + w2 p2`: a zero
/// weight adds an exact zero, so a point on an edge comes out the same from both triangles sharing the edge.
pub(crate) fn point_at(corners: &[DVec3; 3], bary: DVec2) -> DVec3 {
    let w0 = 1.0 - bary.x - bary.y;
    corners[0] * w0 + corners[1] * bary.x + corners[2] * bary.y
}

/// [`point_at`] rounded to f32, with its error bound: the f64 sum's few roundings of its terms, then half an
/// ulp of each coordinate.
pub(crate) fn surface_point_at(corners: &[DVec3; 3], bary: DVec2) -> SurfacePoint {
    let w0 = 1.0 - bary.x - bary.y;
    let terms = (corners[0] * w0).abs() + (corners[1] * bary.x).abs() + (corners[2] * bary.y).abs();
    SurfacePoint::from_f64(point_at(corners, bary), terms * (4.0 * f64::EPSILON))
}

impl Path {
    /// This path with one more event.
    pub fn then(self, branch: Branch) -> Path {
        let bit = u64::from(branch == Branch::Refract) << self.len.min(63);
        Path { refracted: self.refracted | bit, len: self.len + 1 }
    }

    /// The branch taken at event `index` (0 for the first), if the path is that long.
    pub fn get(&self, index: u32) -> Option<Branch> {
        (index < self.len).then(|| {
            if self.refracted >> index.min(63) & 1 == 1 {
                Branch::Refract
            } else {
                Branch::Reflect
            }
        })
    }

    /// The number of events.
    pub fn len(&self) -> u32 {
        self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_tile_the_parent_and_keep_its_orientation() {
        let parent = Domain::whole();
        let area = |d: &Domain| {
            let [a, b, c] = d.corners;
            0.5 * (b - a).perp_dot(c - a)
        };
        let children = parent.split();
        let sum: f64 = children.iter().map(area).sum();
        assert_eq!(sum, area(&parent));
        assert!(children.iter().all(|child| area(child) > 0.0 && child.level == 1));
    }

    #[test]
    fn a_path_remembers_its_branches() {
        let path = Path::default().then(Branch::Refract).then(Branch::Reflect).then(Branch::Refract);
        assert_eq!(path.len(), 3);
        assert_eq!(
            [path.get(0), path.get(1), path.get(2), path.get(3)],
            [Some(Branch::Refract), Some(Branch::Reflect), Some(Branch::Refract), None]
        );
    }
}
