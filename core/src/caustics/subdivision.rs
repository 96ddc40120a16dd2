//! Following the beams of one source (a light and a specular triangle it reaches): from the light to the
//! triangle, through each reflection and refraction, to the receivers, splitting a beam whose corners disagree.
//!
//! # The rule
//! A beam is traced one step at a time; at each step its three probes must agree ([`super::chain::agree`]):
//! 1. from the light to the source triangle: all three probes lit (a shadow ray to the light from each, as the
//!    shader's direct term has; glass blocks them, as it does there), or all three shadowed (a beam that can no
//!    longer be split takes its centre's);
//! 2. at a specular surface: all corners with or without a refracted ray alike (total internal reflection);
//! 3. after a surface: all on one specular surface, all on receivers of one plane, or all leaving the scene.
//!
//! A beam that fails is split 1 into 4 ([`Domain::split`]), and each child is traced again from the light along
//! the same path: only the branches the parent took up to the step that failed (its other branches were already
//! followed at the parent's size), and both from there on. A beam is not split past [`Job::limit_level`], nor
//! when it is already narrower than the minimum solid angle (on a finely tessellated mesh every facet edge
//! makes the corners disagree, and splitting there costs much and shows nothing). Such a beam, at the limit:
//! - lands on each plane, if its corners land on receivers of several planes;
//! - goes on as if the surface were smooth, if its corners meet nearly one surface (facets of one material
//!   seen from one side, with normals and distances close, [`nearly_one_surface`]): each corner refracts or
//!   reflects by its own facet, and the caustic triangle spans the crease;
//! - is dropped otherwise, its flux counted as lost.
//!
//! A beam landing on receivers of several planes is split while it can be, since something may stand between
//! the planes (a box on the floor shadows the floor behind it).
//!
//! # Flux
//! A beam starts with its [`launch_flux`]; each event multiplies it by the mean of its corners' weights for the
//! branch taken. Every beam ends in exactly one of: deposited (or lost beyond the receivers, see
//! [`super::landing`]), shadowed, escaped, cut (weaker than the minimum weight, or past `max_depth` events),
//! dropped at the limit; and what an event does not pass on is absorbed.

use glam::{DVec2, DVec3, Vec3};

use super::beam::{point_at, surface_point_at, Branch, CornerRay, Domain, Path};
use super::budget::{Meter, REPORT_EVERY};
use super::chain::{
    agree, arrive, land, nearly_one_surface, scatter, wound_normal, Agreement, Arrival, Landing, Scenery,
};
use super::flux::{launch_flux, solid_angle};
use super::landing::{mean, meets, Arriving, Deposits, Target};
use super::stats::CausticStats;
use crate::geometry::{Ray, SurfacePoint};
use crate::octree::RayScratch;
use crate::scene::{Falloff, PointLight};

/// What the beams of every source are traced with.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tracer<'a> {
    /// The scene, its octree and the triangles' roles.
    pub scenery: Scenery<'a>,
    /// How the lights fall off, for the flux.
    pub falloff: Falloff,
    /// The most specular events a beam may go through, as the shader's rays may bounce.
    pub max_depth: u32,
    /// Splits allowed past a source's starting level.
    pub subdivision_limit: u32,
    /// Below this weight (per channel, the largest) a beam is cut.
    pub min_weight: f32,
    /// A beam of a smaller solid angle (where it leaves the light) is not split.
    pub min_beam_solid_angle: f64,
}

/// A light and a specular triangle it reaches, and how finely its beams start.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Source {
    /// The light's index in the scene.
    pub light: u32,
    /// The specular triangle's index.
    pub triangle: u32,
    /// How many times the triangle is split before any beam is traced (for wide triangles).
    pub start_level: u32,
}

/// A source, resolved.
#[derive(Debug, Clone, Copy)]
struct Job<'a> {
    /// The light's index, for the corner identities.
    light_index: u32,
    /// The light.
    light: &'a PointLight,
    /// The source triangle's index.
    triangle_index: u32,
    /// Its corners in `f64`.
    corners: [DVec3; 3],
    /// Its winding's unit normal, for the side the light is on.
    normal: DVec3,
    /// The deepest level a beam may be split to.
    limit_level: u32,
}

/// One beam in flight: where it left the light, and which part of its path is forced.
#[derive(Debug, Clone, Copy)]
struct Beam<'j> {
    /// Its source.
    job: &'j Job<'j>,
    /// Its part of the source triangle.
    domain: Domain,
    /// The area of that part, in world units, for the bound on concentration.
    source_area: f64,
    /// Whether it may still be split: below the subdivision limit, and wider than the narrowest beam.
    splittable: bool,
    /// The branches it must take (those of the parent that was split), before it branches freely.
    forced: Path,
}

/// What a beam carries from one step to the next.
#[derive(Debug, Clone, Copy)]
struct Carried {
    /// Its flux per channel.
    flux: DVec3,
    /// The product of the weights along its path, per channel, for the cut.
    weight: Vec3,
    /// The branches taken so far.
    path: Path,
}

/// A thread's state while tracing: its ray scratch, and what the sources it traced left.
#[derive(Debug)]
pub(crate) struct Work<'s> {
    /// For the octree queries.
    pub scratch: &'s mut RayScratch,
    /// The caustic triangles and pieces so far.
    pub deposits: Deposits,
    /// The counts and fluxes so far.
    pub stats: CausticStats,
    /// The pass's budget, which every thread reports to.
    pub meter: &'s Meter,
    /// The beams of `stats` already reported to `meter`.
    pub reported_beams: u64,
    /// The pieces of `deposits` already reported to `meter`.
    pub reported_pieces: u64,
}

impl Work<'_> {
    /// Counts one more beam, reporting to the meter every [`REPORT_EVERY`]; false once the pass is over its
    /// budget, and the beam is then not traced.
    fn spend_beam(&mut self) -> bool {
        self.stats.beams += 1;
        if self.stats.beams - self.reported_beams >= REPORT_EVERY {
            self.report();
        }
        self.meter.crossed().is_none()
    }

    /// Reports the beams and caustic triangles made since the last report.
    pub fn report(&mut self) {
        let pieces = self.deposits.pieces.len() as u64;
        self.meter.report(self.stats.beams - self.reported_beams, pieces.saturating_sub(self.reported_pieces));
        self.reported_beams = self.stats.beams;
        self.reported_pieces = pieces;
    }
}

impl Tracer<'_> {
    /// Traces every beam of `source`, adding what it leaves to `work`.
    pub fn trace_source(&self, source: &Source, work: &mut Work) {
        let scene = self.scenery.scene;
        let (Some(light), Some(triangle)) =
            (scene.lights.get(source.light as usize), scene.triangles.get(source.triangle as usize))
        else {
            return;
        };
        let job = Job {
            light_index: source.light,
            light,
            triangle_index: source.triangle,
            corners: triangle.positions.map(|p| p.as_dvec3()),
            normal: wound_normal(triangle),
            limit_level: source.start_level + self.subdivision_limit,
        };
        work.stats.sources += 1;
        let mut domains = vec![Domain::whole()];
        for _ in 0..source.start_level {
            domains = domains.iter().flat_map(Domain::split).collect();
        }
        work.stats.subdivisions += (domains.len() as u64 - 1) / 3;
        for domain in domains {
            let exact = domain.corners.map(|bary| point_at(&job.corners, bary));
            work.stats.launched_flux += mean(launch_flux(light, self.falloff, exact));
            self.process(&job, domain, Path::default(), work);
        }
    }

    /// Traces one beam from the light, taking only the `forced` branches until they run out.
    fn process(&self, job: &Job, domain: Domain, forced: Path, work: &mut Work) {
        if !work.spend_beam() {
            return;
        }
        let exact = domain.corners.map(|bary| point_at(&job.corners, bary));
        let source_area = 0.5 * (exact[1] - exact[0]).cross(exact[2] - exact[0]).length();
        let light = job.light.position.as_dvec3();
        let splittable = domain.level < job.limit_level && solid_angle(light, exact) > self.min_beam_solid_angle;
        let beam = Beam { job, domain, source_area, splittable, forced };
        let flux = launch_flux(job.light, self.falloff, exact);
        // A beam that cannot be split could not follow a shadow's edge anyway: it is lit, or shadowed, as its
        // centre is, for one shadow ray instead of three.
        let whole = (!splittable).then(|| {
            let centre =
                surface_point_at(&job.corners, (domain.corners[0] + domain.corners[1] + domain.corners[2]) / 3.0);
            self.reaches(job, &centre, work.scratch)
        });
        let mut arrivals = [None; 3];
        let mut lit = 0;
        for (corner, arrival) in arrivals.iter_mut().enumerate() {
            let probe_bary = domain.probe(corner);
            let probe = surface_point_at(&job.corners, probe_bary);
            let probe_exact = point_at(&job.corners, probe_bary);
            if !whole.unwrap_or_else(|| self.reaches(job, &probe, work.scratch)) {
                continue;
            }
            lit += 1;
            *arrival = Some(Arrival {
                triangle: job.triangle_index,
                point: exact[corner],
                incident: (exact[corner] - light).normalize_or_zero().as_vec3(),
                bary: bary_f32(domain.corners[corner]),
                probe_incident: (probe_exact - light).normalize_or_zero().as_vec3(),
                probe_point: probe,
                probe_bary: bary_f32(probe_bary),
            });
        }
        match arrivals {
            [Some(a), Some(b), Some(c)] => {
                let carried = Carried { flux, weight: Vec3::ONE, path: Path::default() };
                self.follow(&beam, &[a, b, c], carried, work);
            }
            _ if lit == 0 => work.stats.shadowed_flux += mean(flux),
            _ => self.split_or_drop(&beam, Path::default(), flux, work),
        }
    }

    /// Whether the light reaches the point `probe` of the source triangle: a shadow ray, as the shader casts.
    fn reaches(&self, job: &Job, probe: &SurfacePoint, scratch: &mut RayScratch) -> bool {
        let light = job.light.position;
        let origin = probe.spawn_origin(job.normal.as_vec3(), light - probe.point);
        let towards = light - origin;
        let distance = towards.length();
        if !(distance > 0.0 && distance.is_finite()) {
            return false;
        }
        !self.scenery.octree.occluded(&Ray::new(origin, towards / distance), distance, scratch)
    }

    /// At a specular event: the reflected and refracted beams, each cast on unless cut.
    fn follow(&self, beam: &Beam, arrivals: &[Arrival; 3], carried: Carried, work: &mut Work) {
        let Some(onward) = scatter(self.scenery.scene, arrivals) else {
            return self.split_or_drop(beam, prefix(carried.path, beam.forced), carried.flux, work);
        };
        let event = carried.path.len();
        let free = event >= beam.forced.len();
        let mut passed = 0.0;
        for (branch, leaving) in [Branch::Reflect, Branch::Refract].into_iter().zip(onward) {
            if !free && beam.forced.get(event) != Some(branch) {
                continue;
            }
            let Some(leaving) = leaving else {
                continue;
            };
            let next = Carried {
                flux: carried.flux * leaving.weight.as_dvec3(),
                weight: carried.weight * leaving.weight,
                path: carried.path.then(branch),
            };
            passed += mean(next.flux);
            if next.weight.max_element() < self.min_weight {
                work.stats.cut_flux += mean(next.flux);
                continue;
            }
            self.cast(beam, &leaving.rays, next, work);
        }
        // Forced events were accounted for by the parent, at its size.
        if free {
            work.stats.absorbed_flux += mean(carried.flux) - passed;
        }
    }

    /// A beam leaving a surface: what its corners meet next.
    fn cast(&self, beam: &Beam, rays: &[CornerRay; 3], carried: Carried, work: &mut Work) {
        if !work.spend_beam() {
            return;
        }
        let landings = land(&self.scenery, rays.each_ref().map(|ray| ray.probe), work.scratch);
        let arriving =
            Arriving { light: beam.job.light_index, rays, flux: carried.flux, source_area: beam.source_area };
        match agree(self.scenery.scene, &landings) {
            Agreement::Missed => work.stats.escaped_flux += mean(carried.flux),
            Agreement::Specular => self.onto_surface(beam, rays, &landings, carried, work),
            Agreement::Receiver { group } => {
                let toward_normal = matches!(landings[0], Landing::Receiver { toward_normal: true, .. });
                self.deposit(beam, &arriving, &[Target { group, toward_normal }], carried.path, work);
            }
            Agreement::Disagree if !beam.splittable && nearly_one_surface(self.scenery.scene, &landings) => {
                self.onto_surface(beam, rays, &landings, carried, work);
            }
            Agreement::Planes if !beam.splittable => {
                let mut targets: Vec<Target> = Vec::with_capacity(3);
                for landing in &landings {
                    if let Landing::Receiver { group, toward_normal } = *landing {
                        let target = Target { group, toward_normal };
                        if !targets.contains(&target) {
                            targets.push(target);
                        }
                    }
                }
                self.deposit(beam, &arriving, &targets, carried.path, work);
            }
            Agreement::Planes | Agreement::Disagree => {
                self.split_or_drop(beam, prefix(carried.path, beam.forced), carried.flux, work);
            }
        }
    }

    /// A beam whose corners meet one specular surface: the event there, unless past `max_depth`.
    fn onto_surface(
        &self,
        beam: &Beam,
        rays: &[CornerRay; 3],
        landings: &[Landing; 3],
        carried: Carried,
        work: &mut Work,
    ) {
        if carried.path.len() >= self.max_depth {
            work.stats.cut_flux += mean(carried.flux);
            return;
        }
        let mut arrivals = [None; 3];
        for ((arrival, ray), landing) in arrivals.iter_mut().zip(rays).zip(landings) {
            if let Landing::Specular { hit, .. } = landing {
                *arrival = arrive(self.scenery.scene, ray, hit);
            }
        }
        match arrivals {
            [Some(a), Some(b), Some(c)] => self.follow(beam, &[a, b, c], carried, work),
            _ => self.split_or_drop(beam, prefix(carried.path, beam.forced), carried.flux, work),
        }
    }

    /// Lands a beam whose probes agree on `targets`, or splits it when one of its exact corners does not meet
    /// them.
    fn deposit(&self, beam: &Beam, arriving: &Arriving, targets: &[Target], path: Path, work: &mut Work) {
        if meets(self.scenery.surfaces, arriving.rays, targets) {
            work.deposits.land(self.scenery.surfaces, arriving, targets, &mut work.stats);
        } else {
            self.split_or_drop(beam, prefix(path, beam.forced), arriving.flux, work);
        }
    }

    /// Splits a beam that failed a step into 4, each traced again from the light along `path`; at the limit,
    /// drops it and counts `flux` as lost.
    fn split_or_drop(&self, beam: &Beam, path: Path, flux: DVec3, work: &mut Work) {
        if beam.splittable {
            work.stats.subdivisions += 1;
            for child in beam.domain.split() {
                self.process(beam.job, child, path, work);
            }
        } else {
            work.stats.dropped_beams += 1;
            work.stats.lost_flux += mean(flux);
            work.stats.lost_at_limit_flux += mean(flux);
        }
    }
}

/// The path a split beam's children must follow: the forced one while the beam is still inside it (a child of
/// a child keeps its grandparent's constraint), else the path taken so far.
fn prefix(path: Path, forced: Path) -> Path {
    if path.len() < forced.len() {
        forced
    } else {
        path
    }
}

/// Barycentric coordinates in `f32`, as the shading normals take them.
fn bary_f32(bary: DVec2) -> (f32, f32) {
    (bary.x as f32, bary.y as f32)
}
