//! Which triangles pass beams on (specular), which receive caustics, and the planes the receivers lie in.
//!
//! A triangle is specular when its material reflects or refracts (`kr` or `kt` not zero): a beam that meets it
//! goes on, as the shader's rays do. Every other triangle with area is a receiver, even a black one, since it
//! stops the beam. Receivers are grouped by plane (coplanar to about 1e-6, whatever their winding or material):
//! a beam landing on a plane forms one caustic triangle there, clipped to each receiver of the plane it overlaps,
//! and each plane has an orthonormal 2D frame for that clipping and a grid that finds those receivers without
//! testing all of them.

use std::collections::HashMap;

use glam::{DVec2, DVec3, Vec3};

use crate::scene::Scene;

/// What a triangle does to a beam.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    /// Nothing: no area, or a material index the scene does not have (a corrupt prepared scene).
    Inert,
    /// It reflects or refracts the beam on.
    Specular,
    /// It stops the beam and may hold caustic triangles.
    Receiver {
        /// Its plane, an index into [`Surfaces::group`].
        group: u32,
        /// Its position among the plane's members.
        member: u32,
    },
}

/// Every triangle's role, the specular ones in order, and the receivers' planes.
#[derive(Debug)]
pub(crate) struct Surfaces {
    /// Per scene triangle.
    roles: Vec<Role>,
    /// The specular triangles' indices, ascending: the sources of beams.
    specular: Vec<u32>,
    /// The receivers' planes, in the order of their first triangle.
    groups: Vec<PlaneGroup>,
}

/// The receivers lying in one plane.
#[derive(Debug)]
pub(crate) struct PlaneGroup {
    /// The plane's unit normal, with its largest component positive (so both windings map to one plane).
    pub normal: DVec3,
    /// A point of the plane near its triangles, the origin of the 2D frame (near, so 2D coordinates stay small).
    origin: DVec3,
    /// The frame's first axis, in the plane.
    axis_u: DVec3,
    /// The second, `normal x axis_u`: counter-clockwise in the frame is counter-clockwise seen from `normal`.
    axis_v: DVec3,
    /// The scene indices of the receivers in this plane.
    members: Vec<u32>,
    /// Each member's corners in the frame, in the triangle's winding order.
    corners: Vec<[DVec2; 3]>,
    /// Whether each member has a diffuse colour at all: a black one absorbs its caustic, which is not stored.
    visible: Vec<bool>,
    /// Finds the members whose bounds meet a rectangle.
    grid: MemberGrid,
}

/// A uniform grid over a plane's members' 2D bounds: each cell lists the members whose bounds touch it.
#[derive(Debug)]
struct MemberGrid {
    /// The lower corner of the members' bounds.
    min: DVec2,
    /// Cells per unit length on each axis.
    inverse_cell: DVec2,
    /// Cells per side.
    side: usize,
    /// Per cell, where its members start in `items` (one more entry than cells).
    starts: Vec<u32>,
    /// The members of the cells, cell after cell.
    items: Vec<u32>,
}

/// Planes whose normals and offsets agree to this many fractional bits (about 1e-6) are one plane.
const PLANE_QUANTUM: f64 = 1_048_576.0;

impl Surfaces {
    /// Sorts the scene's triangles into specular ones, receivers and inert ones, and groups the receivers by plane.
    pub fn classify(scene: &Scene) -> Surfaces {
        let scale = scene
            .triangles
            .iter()
            .flat_map(|triangle| triangle.positions)
            .map(|p| f64::from(p.abs().max_element()))
            .fold(1.0, f64::max);
        let mut roles = Vec::with_capacity(scene.triangles.len());
        let mut specular = Vec::new();
        let mut groups: Vec<PlaneGroup> = Vec::new();
        let mut by_plane: HashMap<[i64; 4], u32> = HashMap::new();
        for (index, triangle) in scene.triangles.iter().enumerate() {
            let material = scene.materials.get(triangle.material as usize);
            let plane = plane_of(&triangle.positions);
            let role = match (material, plane) {
                (Some(material), Some(_)) if material.kr != Vec3::ZERO || material.kt != Vec3::ZERO => {
                    specular.push(index as u32);
                    Role::Specular
                }
                (Some(material), Some((normal, offset))) => {
                    let key =
                        [normal.x, normal.y, normal.z, offset / scale].map(|x| (x * PLANE_QUANTUM).round() as i64);
                    let group = *by_plane.entry(key).or_insert_with(|| {
                        groups.push(PlaneGroup::new(normal, triangle.positions[0].as_dvec3()));
                        (groups.len() - 1) as u32
                    });
                    let plane = &mut groups[group as usize];
                    let member = plane.members.len() as u32;
                    plane.members.push(index as u32);
                    plane.corners.push(triangle.positions.map(|p| plane.to_plane(p.as_dvec3())));
                    plane.visible.push(material.kd != Vec3::ZERO);
                    Role::Receiver { group, member }
                }
                _ => Role::Inert,
            };
            roles.push(role);
        }
        for group in &mut groups {
            group.grid = MemberGrid::build(&group.corners);
        }
        Surfaces { roles, specular, groups }
    }

    /// The role of a scene triangle; inert for an index the scene does not have.
    pub fn role(&self, triangle: u32) -> Role {
        self.roles.get(triangle as usize).copied().unwrap_or(Role::Inert)
    }

    /// The specular triangles, ascending.
    pub fn specular(&self) -> &[u32] {
        &self.specular
    }

    /// A receiver plane by index.
    pub fn group(&self, group: u32) -> Option<&PlaneGroup> {
        self.groups.get(group as usize)
    }
}

impl PlaneGroup {
    /// An empty plane through `origin`.
    fn new(normal: DVec3, origin: DVec3) -> PlaneGroup {
        // The world axis least along the normal gives a well-conditioned first axis.
        let abs = normal.abs();
        let helper = if abs.x <= abs.y && abs.x <= abs.z {
            DVec3::X
        } else if abs.y <= abs.z {
            DVec3::Y
        } else {
            DVec3::Z
        };
        let axis_u = (helper - normal * normal.dot(helper)).normalize();
        let axis_v = normal.cross(axis_u);
        PlaneGroup {
            normal,
            origin,
            axis_u,
            axis_v,
            members: Vec::new(),
            corners: Vec::new(),
            visible: Vec::new(),
            grid: MemberGrid::empty(),
        }
    }

    /// A point's coordinates in the plane's frame (its component along the normal dropped).
    pub fn to_plane(&self, p: DVec3) -> DVec2 {
        let d = p - self.origin;
        DVec2::new(d.dot(self.axis_u), d.dot(self.axis_v))
    }

    /// Where the ray `origin + t direction` (`direction` a unit vector) meets the plane; `None` for a ray
    /// parallel to it or one that meets it behind its origin. `t` may be zero or a rounding error below: the
    /// exact corner of a beam may start on the plane itself (a mirror standing on the floor).
    pub fn intersect(&self, origin: DVec3, direction: DVec3) -> Option<DVec3> {
        // From a point of the plane rather than its offset: the rounding then follows the distance between the
        // two points, not their distance from the origin.
        let along = self.normal.dot(direction);
        let t = self.normal.dot(self.origin - origin) / along;
        let point = origin + direction * t;
        (t >= -behind_tolerance(origin, self.origin, along) && point.is_finite()).then_some(point)
    }

    /// The scene index of member `member`, its corners in the frame, and whether it shows a caustic.
    pub fn member(&self, member: u32) -> Option<(u32, [DVec2; 3], bool)> {
        let m = member as usize;
        Some((*self.members.get(m)?, *self.corners.get(m)?, *self.visible.get(m)?))
    }

    /// The members whose bounds meet the rectangle `lo`..`hi`, ascending and without repeats, into `out`.
    pub fn candidates(&self, lo: DVec2, hi: DVec2, out: &mut Vec<u32>) {
        self.grid.candidates(lo, hi, out);
    }
}

impl MemberGrid {
    /// The most cells per side: enough for planes of tens of thousands of triangles.
    const MAX_SIDE: usize = 256;

    /// A grid with no members.
    fn empty() -> MemberGrid {
        MemberGrid { min: DVec2::ZERO, inverse_cell: DVec2::ZERO, side: 1, starts: vec![0, 0], items: Vec::new() }
    }

    /// A grid of about one cell per member over the members' bounds.
    fn build(corners: &[[DVec2; 3]]) -> MemberGrid {
        let bounds: Vec<(DVec2, DVec2)> = corners.iter().map(bounds_of).collect();
        let (min, max) =
            bounds.iter().fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(lo, hi), (a, b)| (lo.min(*a), hi.max(*b)));
        if !(min.is_finite() && max.is_finite()) {
            return MemberGrid::empty();
        }
        let side = (corners.len() as f64).sqrt().ceil().clamp(1.0, Self::MAX_SIDE as f64) as usize;
        let extent = (max - min).max(DVec2::splat(f64::MIN_POSITIVE));
        let mut grid = MemberGrid {
            min,
            inverse_cell: DVec2::splat(side as f64) / extent,
            side,
            starts: vec![0; side * side + 1],
            items: Vec::new(),
        };
        // Count each cell's members, turn the counts into starts, then place the members.
        for (lo, hi) in &bounds {
            for cell in grid.cells(*lo, *hi) {
                grid.starts[cell + 1] += 1;
            }
        }
        for cell in 0..side * side {
            grid.starts[cell + 1] += grid.starts[cell];
        }
        let mut items = vec![0; grid.starts[side * side] as usize];
        let mut next = grid.starts.clone();
        for (member, (lo, hi)) in bounds.iter().enumerate() {
            for cell in grid.cells(*lo, *hi) {
                if let Some(slot) = items.get_mut(next[cell] as usize) {
                    *slot = member as u32;
                }
                next[cell] += 1;
            }
        }
        grid.items = items;
        grid
    }

    /// The indices of the cells the rectangle `lo`..`hi` touches, clamped to the grid, row by row.
    fn cells(&self, lo: DVec2, hi: DVec2) -> impl Iterator<Item = usize> {
        let cell = |p: DVec2| {
            let c = (p - self.min) * self.inverse_cell;
            // `as usize` takes NaN and negatives to 0 and saturates above; the grid's last cell is the limit.
            ((c.x as usize).min(self.side - 1), (c.y as usize).min(self.side - 1))
        };
        let ((x0, y0), (x1, y1)) = (cell(lo), cell(hi));
        let side = self.side;
        (y0..=y1).flat_map(move |y| (x0..=x1).map(move |x| y * side + x))
    }

    /// The members listed in the cells the rectangle touches, ascending and without repeats.
    fn candidates(&self, lo: DVec2, hi: DVec2, out: &mut Vec<u32>) {
        out.clear();
        for cell in self.cells(lo, hi) {
            let (Some(&start), Some(&end)) = (self.starts.get(cell), self.starts.get(cell + 1)) else {
                continue;
            };
            out.extend_from_slice(self.items.get(start as usize..end as usize).unwrap_or_default());
        }
        out.sort_unstable();
        out.dedup();
    }
}

/// How far behind its origin (in units of a unit direction) a ray may meet a plane and still count as meeting
/// it: a point meant to lie on a plane (a mirror's corner standing on the floor) does so only to the precision
/// of the f32 coordinates both come from, four ulps of the larger of the ray's `origin` and a point `on_plane`
/// of the plane, divided by the cosine `along` between the plane's unit normal and the ray's unit direction to
/// turn that distance into `t`. Relative to the points' own coordinates, which are relative to the scene's
/// anchor, like every error bound of the renderer.
pub(crate) fn behind_tolerance(origin: DVec3, on_plane: DVec3, along: f64) -> f64 {
    let magnitude = origin.abs().max_element().max(on_plane.abs().max_element());
    (magnitude * (4.0 * f64::from(f32::EPSILON)) + 1e-30) / along.abs()
}

/// The 2D bounds of a triangle.
pub(crate) fn bounds_of(corners: &[DVec2; 3]) -> (DVec2, DVec2) {
    let [a, b, c] = *corners;
    (a.min(b).min(c), a.max(b).max(c))
}

/// The triangle's unit normal with its largest component positive, and its offset; `None` without area.
fn plane_of(corners: &[Vec3; 3]) -> Option<(DVec3, f64)> {
    let [a, b, c] = corners.map(|p| p.as_dvec3());
    let cross = (b - a).cross(c - a);
    let length = cross.length();
    if !(length > 0.0 && length.is_finite()) {
        return None;
    }
    let normal = cross / length;
    let abs = normal.abs();
    let largest = if abs.x >= abs.y && abs.x >= abs.z {
        normal.x
    } else if abs.y >= abs.z {
        normal.y
    } else {
        normal.z
    };
    let normal = if largest < 0.0 { -normal } else { normal };
    Some((normal, normal.dot(a)))
}
