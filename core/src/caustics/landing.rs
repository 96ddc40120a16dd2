//! Where a beam lands: its caustic triangle in the receiver plane, clipped to every receiver of the plane it
//! overlaps, with the irradiance `E = flux / area`.
//!
//! The caustic triangle's corners are where the beam's exact corner rays meet the plane, so its area is the
//! area in the receiver's plane, and `E` needs no cosine: the flux through the triangle is spread over exactly
//! that area. It is clipped to each receiver of the plane whose bounds meet it ([`super::surfaces`] finds them
//! with a grid), and the pieces (a convex polygon per receiver, as a fan of triangles) are what is stored.
//!
//! - A folded beam (corners landing in the opposite order) counts its absolute area.
//! - A beam focusing to almost nothing is bounded: its area counts as at least [`MAX_CONCENTRATION`]`^-1` of the
//!   area of its source sub-triangle, and the flux this leaves unplaced is reported as lost, so `E` stays
//!   finite and no flux is created.
//! - The part of a caustic triangle beyond every receiver of its plane (past the floor's edge, over a hole) is
//!   lost flux too.
//! - A beam landing in several planes at the subdivision limit forms a caustic triangle in each; when their
//!   pieces together cover more than one triangle's worth of area (a beam half on a block, half on the floor
//!   the block stands on), the irradiance is scaled down so the beam never places more than its flux.

use glam::{DVec2, DVec3};

use super::beam::CornerRay;
use super::clip::{clip_triangle, signed_area};
use super::corner_irradiance::{corner_key, CornerKey};
use super::stats::CausticStats;
use super::surfaces::{bounds_of, Surfaces};

/// The most a beam may be concentrated, as the ratio of its source sub-triangle's area to its caustic
/// triangle's: far beyond any real lens or mirror, only a bound against dividing by a vanishing area.
pub(crate) const MAX_CONCENTRATION: f64 = 1e6;

/// A caustic triangle in a receiver plane, before clipping.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LandedBeam {
    /// The plane.
    pub group: u32,
    /// The corners in the plane's frame, counter-clockwise.
    pub corners: [DVec2; 3],
    /// The corners' identities, for the corner irradiance.
    pub keys: [CornerKey; 3],
    /// The triangle's area in the plane (absolute: a folded beam counts like an unfolded one).
    pub area: f64,
    /// The beam's constant irradiance per channel: its flux over its (bounded) area.
    pub irradiance: DVec3,
}

/// A piece of a caustic triangle on one receiver.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Piece {
    /// The receiver's scene index.
    pub receiver: u32,
    /// Which landed beam it is a piece of (an index into the list the pieces are stored with).
    pub beam: u32,
    /// The corners in the plane's frame, counter-clockwise.
    pub corners: [DVec2; 3],
    /// Its area in the plane.
    pub area: f64,
    /// Whether the light arrives on the side the receiver's winding faces (the shader compares it with the
    /// viewer's side, so a caustic does not show through a two-sided wall).
    pub front: bool,
}

/// One receiver plane a beam lands on: which, and from which side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Target {
    /// The plane.
    pub group: u32,
    /// Whether the beam arrives on the side the plane's normal faces.
    pub toward_normal: bool,
}

/// A beam arriving at receivers.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Arriving<'r> {
    /// The light it came from.
    pub light: u32,
    /// Its corner rays, from the last specular surface.
    pub rays: &'r [CornerRay; 3],
    /// Its flux per channel.
    pub flux: DVec3,
    /// The area of its sub-triangle on the source triangle, for the bound on concentration.
    pub source_area: f64,
}

/// The caustic triangles and pieces of the beams traced so far, and a scratch list for the clipping.
#[derive(Debug, Default)]
pub(crate) struct Deposits {
    /// The caustic triangles, in the order the beams landed.
    pub beams: Vec<LandedBeam>,
    /// Their pieces, in the same order.
    pub pieces: Vec<Piece>,
    /// The receivers a caustic triangle may overlap, reused between beams.
    candidates: Vec<u32>,
}

/// What one caustic triangle covered.
#[derive(Debug, Clone, Copy, Default)]
struct Covered {
    /// Area on receivers with a diffuse colour.
    visible: f64,
    /// Area on black receivers, which absorb it.
    black: f64,
}

impl Deposits {
    /// Lands `beam` on each of `targets`, adding its deposited, absorbed and lost flux to `stats`.
    pub fn land(&mut self, surfaces: &Surfaces, beam: &Arriving, targets: &[Target], stats: &mut CausticStats) {
        let Arriving { light, rays, flux, source_area } = *beam;
        let first_beam = self.beams.len();
        let first_piece = self.pieces.len();
        let mut covered = Vec::with_capacity(targets.len());
        for target in targets {
            let Some(landed) = project(surfaces, light, rays, target.group) else {
                // Only for a beam [`meets`] refused: nothing sensible to store.
                self.beams.truncate(first_beam);
                self.pieces.truncate(first_piece);
                stats.lost_flux += mean(flux);
                return;
            };
            let index = self.beams.len() as u32;
            covered.push(self.clip(surfaces, &landed, index, target.toward_normal));
            self.beams.push(landed);
        }
        // How many caustic triangles' worth of area the pieces cover: above 1 only for several planes.
        let share: f64 = self.beams[first_beam..]
            .iter()
            .zip(&covered)
            .map(
                |(landed, covered)| {
                    if landed.area > 0.0 {
                        (covered.visible + covered.black) / landed.area
                    } else {
                        0.0
                    }
                },
            )
            .sum::<f64>()
            .max(1.0);
        let least_area = source_area / MAX_CONCENTRATION;
        let mut placed = 0.0;
        for (landed, covered) in self.beams[first_beam..].iter_mut().zip(&covered) {
            let irradiance = flux / (landed.area.max(least_area) * share);
            landed.irradiance = if irradiance.is_finite() { irradiance } else { DVec3::ZERO };
            let e = mean(landed.irradiance);
            stats.deposited_flux += e * covered.visible;
            stats.absorbed_flux += e * covered.black;
            placed += e * (covered.visible + covered.black);
        }
        stats.lost_flux += mean(flux) - placed;
    }

    /// Clips a caustic triangle to the receivers of its plane, adding its pieces on receivers with a colour.
    fn clip(&mut self, surfaces: &Surfaces, beam: &LandedBeam, index: u32, toward_normal: bool) -> Covered {
        let mut covered = Covered::default();
        let Some(plane) = surfaces.group(beam.group) else {
            return covered;
        };
        let (lo, hi) = bounds_of(&beam.corners);
        plane.candidates(lo, hi, &mut self.candidates);
        for &member in &self.candidates {
            let Some((receiver, corners, visible)) = plane.member(member) else {
                continue;
            };
            // The receiver's winding faces the plane's normal when its corners run counter-clockwise.
            let along_normal = signed_area(&corners) > 0.0;
            let counter_clockwise = if along_normal { corners } else { [corners[0], corners[2], corners[1]] };
            let polygon = clip_triangle(&beam.corners, &counter_clockwise);
            for corners in polygon.fan() {
                let area = signed_area(&corners);
                if area.is_nan() || area <= 0.0 {
                    continue;
                }
                if visible {
                    covered.visible += area;
                    self.pieces.push(Piece {
                        receiver,
                        beam: index,
                        corners,
                        area,
                        front: toward_normal == along_normal,
                    });
                } else {
                    covered.black += area;
                }
            }
        }
        covered
    }
}

/// Whether every exact corner of the beam meets every target plane ahead of it; a beam whose probes landed on a
/// plane but one of whose corners does not (the corner ray runs parallel to the plane or away from it) straddles
/// the plane's horizon, and must be split rather than landed.
pub(crate) fn meets(surfaces: &Surfaces, rays: &[CornerRay; 3], targets: &[Target]) -> bool {
    targets.iter().all(|target| {
        surfaces
            .group(target.group)
            .is_some_and(|plane| rays.iter().all(|ray| plane.intersect(ray.origin, ray.direction.as_dvec3()).is_some()))
    })
}

/// The caustic triangle of the corner rays from light `light` in plane `group`, counter-clockwise, with its
/// irradiance still unset; `None` when a corner ray is parallel to the plane.
fn project(surfaces: &Surfaces, light: u32, rays: &[CornerRay; 3], group: u32) -> Option<LandedBeam> {
    let plane = surfaces.group(group)?;
    let mut corners = [DVec2::ZERO; 3];
    for (corner, ray) in corners.iter_mut().zip(rays) {
        *corner = plane.to_plane(plane.intersect(ray.origin, ray.direction.as_dvec3())?);
    }
    let signed = signed_area(&corners);
    if signed < 0.0 {
        corners.swap(1, 2);
    }
    Some(LandedBeam {
        group,
        corners,
        keys: corners.map(|corner| corner_key(group, light, corner)),
        area: signed.abs(),
        irradiance: DVec3::ZERO,
    })
}

/// The mean of the three channels: how fluxes are reported.
pub(crate) fn mean(value: DVec3) -> f64 {
    (value.x + value.y + value.z) / 3.0
}
