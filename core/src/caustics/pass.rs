//! [`trace_caustics`]: the whole caustic pass of a scene, on several threads, as one [`CausticMap`].
//!
//! 1. With `caustics = "off"` nothing is done. Otherwise the sources are every light (with any power) and every
//!    specular triangle it can reach: a mirror (no `kt`) only from the side its winding faces, glass from
//!    either. With none, nothing is done either ([`PassOutcome::NothingReachable`]).
//! 2. The sources are traced ([`super::subdivision`]) by [`CausticParams::threads`] threads, which take the next
//!    source from a shared counter; each source's caustic triangles are kept apart and merged in source order,
//!    so the thread count never changes the result.
//! 3. The corner irradiances are worked out over all beams (interpolated mode), each piece gets its corners'
//!    irradiance and is turned into its receiver's barycentric coordinates, and the map is built.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use glam::{DVec2, DVec3, Vec3};

use super::budget::Meter;
use super::chain::{wound_normal, Scenery};
use super::clip::signed_area;
use super::corner_irradiance::CornerSums;
use super::flux::solid_angle;
use super::landing::{Deposits, LandedBeam, Piece};
use super::params::CausticParams;
use super::receiver_index::{CausticMap, ReceivedCaustic};
use super::stats::{CausticStats, PassOutcome};
use super::subdivision::{Source, Tracer, Work};
use super::surfaces::{Role, Surfaces};
use crate::octree::{Octree, RayScratch};
use crate::scene::caustic_quality::{CausticQuality, IrradianceMode};
use crate::scene::{CausticsMode, Scene};

/// The stack of a pass thread: a beam's steps recurse, once per specular event and split level.
const STACK_BYTES: usize = 16 << 20;

/// What one source left: its caustic triangles and pieces, and its counts.
type SourceOutput = (Deposits, CausticStats);

/// Runs the caustic pass of `scene`, whose triangles `octree` was built over, with the scene file's
/// `caustics`, `falloff` and `max_depth`; an empty map with [`PassOutcome::OverBudget`] if it crosses a limit
/// of [`CausticParams::budget`].
pub fn trace_caustics(scene: &Scene, octree: &Octree, params: &CausticParams) -> CausticMap {
    let started = Instant::now();
    let finish = |outcome: PassOutcome| {
        CausticMap::empty(CausticStats { outcome, pass_seconds: started.elapsed().as_secs_f64(), ..Default::default() })
    };
    if scene.render.caustics == CausticsMode::Off {
        return finish(PassOutcome::Off);
    }
    let surfaces = Surfaces::classify(scene);
    let sources = sources(scene, &surfaces, params);
    if sources.is_empty() {
        return finish(PassOutcome::NothingReachable);
    }
    let tracer = Tracer {
        scenery: Scenery { scene, octree, surfaces: &surfaces },
        falloff: scene.render.falloff,
        max_depth: scene.render.max_depth,
        subdivision_limit: params.quality.effective_subdivision_limit(),
        min_weight: params.quality.min_weight,
        min_beam_solid_angle: params.quality.min_beam_solid_angle,
    };
    let threads = match params.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let meter = Meter::new(params.budget);
    let outputs = trace_all(&tracer, &sources, threads, &meter);
    if let Some(limit) = meter.crossed() {
        return finish(PassOutcome::OverBudget(limit));
    }

    let mut stats = CausticStats { outcome: PassOutcome::Traced, ..Default::default() };
    let mut beams: Vec<LandedBeam> = Vec::new();
    let mut pieces: Vec<Piece> = Vec::new();
    for (deposits, source_stats) in outputs {
        let offset = beams.len() as u32;
        beams.extend(deposits.beams);
        pieces.extend(deposits.pieces.into_iter().map(|piece| Piece { beam: piece.beam + offset, ..piece }));
        stats += source_stats;
    }
    let corner_values = corner_values(&beams, params.quality.irradiance);
    let triangles: Vec<(u32, ReceivedCaustic)> = pieces
        .iter()
        .filter_map(|piece| {
            let beam = beams.get(piece.beam as usize)?;
            let values = corner_values.get(piece.beam as usize)?;
            to_receiver(&surfaces, beam, values, piece).map(|triangle| (piece.receiver, triangle))
        })
        .collect();
    let mut map = CausticMap::build(scene.triangles.len(), triangles, stats);
    map.set_pass_seconds(started.elapsed().as_secs_f64());
    map
}

/// Every pair of a light with some power and a specular triangle it can reach, lights in scene order and
/// triangles ascending, with the starting level that brings its beams under the largest solid angle.
fn sources(scene: &Scene, surfaces: &Surfaces, params: &CausticParams) -> Vec<Source> {
    let mut sources = Vec::new();
    for (light_index, light) in scene.lights.iter().enumerate() {
        let power = (light.color * light.intensity).max_element();
        if power.is_nan() || power <= 0.0 {
            continue;
        }
        let eye = light.position.as_dvec3();
        for &index in surfaces.specular() {
            let Some(triangle) = scene.triangles.get(index as usize) else { continue };
            let Some(material) = scene.materials.get(triangle.material as usize) else { continue };
            let corners = triangle.positions.map(|p| p.as_dvec3());
            let side = wound_normal(triangle).dot(eye - (corners[0] + corners[1] + corners[2]) / 3.0);
            let reaches = if material.kt == Vec3::ZERO { side > 0.0 } else { side != 0.0 };
            if !reaches {
                continue;
            }
            let omega = solid_angle(eye, corners);
            let mut start_level = 0;
            if params.quality.max_beam_solid_angle > 0.0 && params.quality.max_beam_solid_angle.is_finite() {
                while start_level < CausticQuality::MAX_START_LEVEL
                    && omega > params.quality.max_beam_solid_angle * 4_f64.powi(start_level as i32)
                {
                    start_level += 1;
                }
            }
            sources.push(Source { light: light_index as u32, triangle: index, start_level });
        }
    }
    sources
}

/// Traces every source on `threads` threads, until the meter's budget is spent; the outputs come back in
/// source order.
fn trace_all(tracer: &Tracer, sources: &[Source], threads: usize, meter: &Meter) -> Vec<SourceOutput> {
    let next = AtomicUsize::new(0);
    let worker = || -> Vec<(usize, SourceOutput)> {
        let mut scratch = RayScratch::new();
        let mut done = Vec::new();
        while meter.crossed().is_none() {
            let index = next.fetch_add(1, Ordering::Relaxed);
            let Some(source) = sources.get(index) else { break };
            let mut work = Work {
                scratch: &mut scratch,
                deposits: Deposits::default(),
                stats: CausticStats::default(),
                meter,
                reported_beams: 0,
                reported_pieces: 0,
            };
            tracer.trace_source(source, &mut work);
            work.report();
            done.push((index, (work.deposits, work.stats)));
        }
        done
    };
    let finished: Vec<Vec<(usize, SourceOutput)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads.clamp(1, sources.len().max(1)))
            .filter_map(|_| std::thread::Builder::new().stack_size(STACK_BYTES).spawn_scoped(scope, worker).ok())
            .collect();
        if handles.is_empty() {
            // No thread could be started: this one does all the work (on its own, smaller, stack).
            return vec![worker()];
        }
        handles
            .into_iter()
            // A panic in a pass thread is a bug; it goes on to the caller unchanged.
            .map(|handle| handle.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
            .collect()
    });
    let mut ordered: Vec<Option<SourceOutput>> = (0..sources.len()).map(|_| None).collect();
    for (index, output) in finished.into_iter().flatten() {
        if let Some(slot) = ordered.get_mut(index) {
            *slot = Some(output);
        }
    }
    ordered.into_iter().flatten().collect()
}

/// The irradiance at each corner of each caustic triangle: the beam's own in constant mode, the shared corner
/// sums in interpolated mode.
fn corner_values(beams: &[LandedBeam], mode: IrradianceMode) -> Vec<[DVec3; 3]> {
    match mode {
        IrradianceMode::Constant => beams.iter().map(|beam| [beam.irradiance; 3]).collect(),
        IrradianceMode::Interpolated => {
            let mut sums = CornerSums::default();
            for beam in beams {
                for key in beam.keys {
                    sums.add(key, beam.irradiance, beam.area);
                }
            }
            beams.iter().map(|beam| beam.keys.map(|key| sums.irradiance(&key).unwrap_or(beam.irradiance))).collect()
        }
    }
}

/// A piece as its receiver stores it: corners in the receiver's barycentric coordinates, counter-clockwise in
/// them, each with the irradiance interpolated from its caustic triangle's corners.
fn to_receiver(surfaces: &Surfaces, beam: &LandedBeam, values: &[DVec3; 3], piece: &Piece) -> Option<ReceivedCaustic> {
    let Role::Receiver { group, member } = surfaces.role(piece.receiver) else { return None };
    let (_, [a, b, c], _) = surfaces.group(group)?.member(member)?;
    let determinant = (b - a).perp_dot(c - a);
    let whole = signed_area(&beam.corners);
    if !(determinant != 0.0 && determinant.is_finite() && whole > 0.0) {
        return None;
    }
    let corner = |p: DVec2| {
        let uv = [(p - a).perp_dot(c - a) / determinant, (b - a).perp_dot(p - a) / determinant];
        // The point's weights in its caustic triangle, for the interpolation.
        let [q0, q1, q2] = beam.corners;
        let w = [signed_area(&[p, q1, q2]), signed_area(&[q0, p, q2]), signed_area(&[q0, q1, p])].map(|w| w / whole);
        let irradiance = (values[0] * w[0] + values[1] * w[1] + values[2] * w[2]).max(DVec3::ZERO);
        (uv, irradiance.as_vec3().to_array())
    };
    let mut corners = piece.corners.map(corner);
    // Barycentric coordinates run the other way round when the receiver faces against the plane's normal.
    if determinant < 0.0 {
        corners.swap(1, 2);
    }
    let triangle = ReceivedCaustic {
        corners: corners.map(|(uv, _)| uv),
        irradiance: corners.map(|(_, irradiance)| irradiance),
        area: piece.area as f32,
        front: piece.front,
    };
    let finite = triangle.corners.iter().flatten().all(|x| x.is_finite())
        && triangle.irradiance.iter().flatten().all(|x| x.is_finite());
    finite.then_some(triangle)
}
