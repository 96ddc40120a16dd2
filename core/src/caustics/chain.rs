//! One step of a beam: what its three probes meet ([`land`]), whether that is one surface ([`agree`]), and, at a
//! specular surface, the reflected and refracted beams ([`scatter`]).
//!
//! The reflected and refracted directions and weights are the shader's own ([`crate::shading::whitted`]), from
//! the same normals, so a caustic follows exactly the rules the camera's rays do (smooth normals, the
//! entering/leaving rule by winding, Fresnel, total internal reflection).
//!
//! # One surface
//! Three probes meet one specular surface when they hit triangles of one material from one side, each pair being
//! the same triangle or neighbours (sharing a corner) that are both smooth-shaded (the interpolated normals are
//! continuous across their edge, so the beam stays one beam) or both flat and coplanar (a mirror or a slab face
//! made of many triangles acts as one plane). Anything else, such as a crease between flat facets, changes the
//! beam inside it, and it is split; a beam too narrow to split still goes on across facets that are nearly one
//! surface ([`nearly_one_surface`]).

use glam::{DVec3, Vec3};

use super::beam::CornerRay;
use super::surfaces::{behind_tolerance, Role, Surfaces};
use crate::geometry::{Hit, Ray, SurfacePoint};
use crate::octree::{Octree, RayScratch};
use crate::scene::{Scene, Triangle};
use crate::shading::normal::SurfaceNormals;
use crate::shading::whitted::branches;

/// What the pass traces in: the scene, its octree and the triangles' roles.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scenery<'a> {
    /// The triangles, materials and lights.
    pub scene: &'a Scene,
    /// Answers every probe.
    pub octree: &'a Octree,
    /// Which triangles are specular and which receive.
    pub surfaces: &'a Surfaces,
}

/// What one probe met.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Landing {
    /// Nothing: the probe left the scene.
    Missed,
    /// A specular triangle.
    Specular {
        /// The probe's hit.
        hit: Hit,
        /// Whether the probe came from the side the triangle's winding faces.
        front: bool,
    },
    /// A receiver.
    Receiver {
        /// The receiver's plane.
        group: u32,
        /// Whether the probe travels against the plane's normal, i.e. arrives on the side the normal faces.
        toward_normal: bool,
    },
}

/// Whether three probes met one thing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Agreement {
    /// All left the scene.
    Missed,
    /// All met one specular surface.
    Specular,
    /// All met receivers of one plane, from one side.
    Receiver {
        /// The plane.
        group: u32,
    },
    /// All met receivers, from one side of each plane, but in more than one plane.
    Planes,
    /// Anything else.
    Disagree,
}

/// A corner of a beam arriving at a specular triangle: the exact corner and its probe.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Arrival {
    /// The triangle the probe hit (for the source triangle, the source itself).
    pub triangle: u32,
    /// Where the exact corner meets that triangle's plane.
    pub point: DVec3,
    /// The exact corner's unit direction of travel.
    pub incident: Vec3,
    /// The exact point's barycentric weights of the triangle's second and third corner, for its normal.
    pub bary: (f32, f32),
    /// Where the probe hit, with its error bound: where the probes of the onward beams start from.
    pub probe_point: SurfacePoint,
    /// The probe's unit direction.
    pub probe_incident: Vec3,
    /// The probe's barycentrics.
    pub probe_bary: (f32, f32),
}

/// One beam leaving a specular surface: its corners and the weight of the surface's reflection or refraction.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Onward {
    /// The corner rays.
    pub rays: [CornerRay; 3],
    /// The mean of the corners' weights, per channel.
    pub weight: Vec3,
}

/// Traces a beam's three probes, as one packet (each gets its own nearest hit, as alone), and says what each met.
pub(crate) fn land(scenery: &Scenery, probes: [Ray; 3], scratch: &mut RayScratch) -> [Landing; 3] {
    let mut hits = [None; 3];
    scenery.octree.nearest_packet(&probes, f32::INFINITY, scratch, &mut hits);
    [0, 1, 2].map(|k| landing(scenery, &probes[k], hits[k]))
}

/// What a probe met, from its nearest hit.
fn landing(scenery: &Scenery, probe: &Ray, hit: Option<Hit>) -> Landing {
    let Some(hit) = hit else {
        return Landing::Missed;
    };
    match scenery.surfaces.role(hit.triangle) {
        // Only a corrupt prepared scene has triangles without a usable material; the beam cannot go on.
        Role::Inert => Landing::Missed,
        Role::Specular => {
            let front = scenery
                .scene
                .triangles
                .get(hit.triangle as usize)
                .is_some_and(|triangle| wound_normal(triangle).dot(probe.direction.as_dvec3()) < 0.0);
            Landing::Specular { hit, front }
        }
        Role::Receiver { group, .. } => {
            let toward_normal =
                scenery.surfaces.group(group).is_some_and(|plane| plane.normal.dot(probe.direction.as_dvec3()) < 0.0);
            Landing::Receiver { group, toward_normal }
        }
    }
}

/// Whether the three probes met one surface (see the module's rule).
pub(crate) fn agree(scene: &Scene, landings: &[Landing; 3]) -> Agreement {
    match *landings {
        [Landing::Missed, Landing::Missed, Landing::Missed] => Agreement::Missed,
        [Landing::Specular { hit: a, front: fa }, Landing::Specular { hit: b, front: fb }, Landing::Specular { hit: c, front: fc }] =>
        {
            let one_side = fa == fb && fb == fc;
            let together = neighbours(scene, a.triangle, b.triangle)
                && neighbours(scene, b.triangle, c.triangle)
                && neighbours(scene, a.triangle, c.triangle);
            if one_side && together {
                Agreement::Specular
            } else {
                Agreement::Disagree
            }
        }
        [Landing::Receiver { group: ga, toward_normal: sa }, Landing::Receiver { group: gb, toward_normal: sb }, Landing::Receiver { group: gc, toward_normal: sc }] =>
        {
            let pairs = [(ga, sa, gb, sb), (gb, sb, gc, sc), (ga, sa, gc, sc)];
            // Within one plane the corners must arrive from one side; across planes the sides are unrelated.
            if pairs.iter().any(|&(g1, s1, g2, s2)| g1 == g2 && s1 != s2) {
                Agreement::Disagree
            } else if ga == gb && gb == gc {
                Agreement::Receiver { group: ga }
            } else {
                Agreement::Planes
            }
        }
        _ => Agreement::Disagree,
    }
}

/// For a beam that can no longer be split: whether its probes, which disagree, still met nearly one surface:
/// specular triangles of one material, hit from one side, whose normals differ by less than
/// [`MAX_CREASE_COSINE`]'s angle and whose distances along the probes are within a factor of 1.5. That is a
/// tessellated glass or mirror seen across a few facets (a 100,000-triangle bust), where going on as if the
/// facets were one smooth surface misplaces light only within the beam; two parts of a mesh one behind the
/// other, or a sharp edge, fail it.
pub(crate) fn nearly_one_surface(scene: &Scene, landings: &[Landing; 3]) -> bool {
    let mut facets = [(DVec3::ZERO, 0.0_f32, 0_u32, false); 3];
    for (facet, landing) in facets.iter_mut().zip(landings) {
        let Landing::Specular { hit, front } = *landing else { return false };
        let Some(triangle) = scene.triangles.get(hit.triangle as usize) else { return false };
        *facet = (wound_normal(triangle), hit.t, triangle.material, front);
    }
    let (shortest, longest) = facets.iter().fold((f32::INFINITY, 0.0_f32), |(lo, hi), f| (lo.min(f.1), hi.max(f.1)));
    let close = |a: &(DVec3, f32, u32, bool), b: &(DVec3, f32, u32, bool)| {
        a.2 == b.2 && a.3 == b.3 && a.0.dot(b.0) >= MAX_CREASE_COSINE
    };
    longest <= 1.5 * shortest
        && close(&facets[0], &facets[1])
        && close(&facets[1], &facets[2])
        && close(&facets[0], &facets[2])
}

/// Neighbouring facets whose normals differ by up to 30 degrees count as nearly one surface.
const MAX_CREASE_COSINE: f64 = 0.866;

/// Where a corner of a beam meets the specular triangle its probe hit: the exact corner ray against that
/// triangle's plane, and the probe's own hit.
pub(crate) fn arrive(scene: &Scene, corner: &CornerRay, hit: &Hit) -> Option<Arrival> {
    let triangle = scene.triangles.get(hit.triangle as usize)?;
    let (point, u, v) = on_plane(triangle, corner.origin, corner.direction.as_dvec3())?;
    Some(Arrival {
        triangle: hit.triangle,
        point,
        incident: corner.direction,
        bary: (u as f32, v as f32),
        probe_point: SurfacePoint::at_hit(
            corner.probe.origin,
            corner.probe.direction,
            &triangle.positions,
            hit.u,
            hit.v,
        ),
        probe_incident: corner.probe.direction,
        probe_bary: (hit.u, hit.v),
    })
}

/// The reflected and refracted beams (in that order) leaving a specular surface, or `None` when the corners do
/// not agree on which of them exist (total internal reflection at some corners only).
pub(crate) fn scatter(scene: &Scene, arrivals: &[Arrival; 3]) -> Option<[Option<Onward>; 2]> {
    let mut rays: [[Option<CornerRay>; 3]; 2] = [[None; 3]; 2];
    let mut weights = [Vec3::ZERO; 2];
    for (corner, arrival) in arrivals.iter().enumerate() {
        let triangle = scene.triangles.get(arrival.triangle as usize)?;
        let material = scene.materials.get(triangle.material as usize)?;
        let exact = SurfaceNormals::at(triangle, arrival.bary.0, arrival.bary.1, arrival.incident);
        let probe = SurfaceNormals::at(triangle, arrival.probe_bary.0, arrival.probe_bary.1, arrival.probe_incident);
        let (exact_reflected, exact_refracted) = branches(arrival.incident, &exact, material);
        let (probe_reflected, probe_refracted) = branches(arrival.probe_incident, &probe, material);
        for (kind, (exact_branch, probe_branch)) in
            [(exact_reflected, probe_reflected), (exact_refracted, probe_refracted)].into_iter().enumerate()
        {
            match (exact_branch, probe_branch) {
                (Some(exact_branch), Some(probe_branch)) => {
                    let origin = arrival.probe_point.spawn_origin(probe.geometric, probe_branch.direction);
                    rays[kind][corner] = Some(CornerRay {
                        origin: arrival.point,
                        direction: exact_branch.direction,
                        probe: Ray::new(origin, probe_branch.direction),
                    });
                    weights[kind] += exact_branch.weight / 3.0;
                }
                (None, None) => {}
                _ => return None,
            }
        }
    }
    let mut onward = [None, None];
    for (kind, corners) in rays.iter().enumerate() {
        match *corners {
            [Some(a), Some(b), Some(c)] => onward[kind] = Some(Onward { rays: [a, b, c], weight: weights[kind] }),
            [None, None, None] => {}
            _ => return None,
        }
    }
    Some(onward)
}

/// The unit normal of a triangle's winding, in `f64`.
pub(crate) fn wound_normal(triangle: &Triangle) -> DVec3 {
    let [a, b, c] = triangle.positions.map(|p| p.as_dvec3());
    (b - a).cross(c - a).normalize_or_zero()
}

/// Where the ray `origin + t direction` (`direction` a unit vector) meets the triangle's plane ahead of its
/// origin (or on it, where an exact corner starts), and the point's barycentric weights of the second and third
/// corner (outside `[0, 1]` if the point lies a little outside the triangle, which only extrapolates its normals
/// slightly). `None` when the exact corner meets the plane behind it: its probe saw the plane ahead, so the beam
/// straddles the plane's horizon and must be split.
fn on_plane(triangle: &Triangle, origin: DVec3, direction: DVec3) -> Option<(DVec3, f64, f64)> {
    let [a, b, c] = triangle.positions.map(|p| p.as_dvec3());
    let (e1, e2) = (b - a, c - a);
    let normal = e1.cross(e2);
    let along = normal.dot(direction);
    let t = normal.dot(a - origin) / along;
    if t.is_nan() || t < -behind_tolerance(origin, a, along / normal.length()) {
        return None;
    }
    let point = origin + direction * t;
    let squared = normal.length_squared();
    let offset = point - a;
    let u = offset.cross(e2).dot(normal) / squared;
    let v = e1.cross(offset).dot(normal) / squared;
    (point.is_finite() && u.is_finite() && v.is_finite()).then_some((point, u, v))
}

/// Whether two specular triangles act as one surface for a beam (see the module's rule).
fn neighbours(scene: &Scene, i: u32, j: u32) -> bool {
    if i == j {
        return true;
    }
    let (Some(first), Some(second)) = (scene.triangles.get(i as usize), scene.triangles.get(j as usize)) else {
        return false;
    };
    let share_corner = first
        .positions
        .iter()
        .any(|p| second.positions.iter().any(|q| p.to_array().map(f32::to_bits) == q.to_array().map(f32::to_bits)));
    if first.material != second.material || !share_corner {
        return false;
    }
    match (first.normals.is_some(), second.normals.is_some()) {
        (true, true) => true,
        (false, false) => coplanar(first, second),
        _ => false,
    }
}

/// Whether two flat triangles lie in one plane, facing the same way: their corners within 1e-6 of the triangles'
/// size of one plane, or within the precision of their own f32 coordinates (four ulps of the largest), which
/// two triangles of one flat mirror share however far from the anchor they are.
fn coplanar(first: &Triangle, second: &Triangle) -> bool {
    let (n1, n2) = (wound_normal(first), wound_normal(second));
    let corners = first.positions.iter().chain(&second.positions).map(|p| p.as_dvec3());
    let (lo, hi) = corners.fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| (lo.min(p), hi.max(p)));
    let size = (hi - lo).max_element();
    let magnitude = lo.abs().max(hi.abs()).max_element();
    let tolerance = 1e-6 * size + 4.0 * f64::from(f32::EPSILON) * magnitude;
    let apart =
        second.positions.iter().map(|p| n1.dot(p.as_dvec3() - first.positions[0].as_dvec3()).abs()).fold(0.0, f64::max);
    n1.dot(n2) > 1.0 - 1e-9 && apart <= tolerance
}
