//! Caustics by forward ray tracing: light beams from each point light through the specular (reflective or
//! refractive) triangles, and the caustic triangles they leave on the other triangles.
//!
//! The seed's method, in two passes:
//! 1. Once per scene ([`trace_caustics`], run by [`crate::render::PreparedScene::prepare`]): from each light, rays
//!    to the three corners of each specular triangle form a triangular light beam. At that triangle a reflected
//!    and a refracted beam are formed and cast on; where a beam lands on a non-specular triangle, a caustic
//!    triangle is formed in that triangle's plane, clipped to it and stored with it, with the irradiance
//!    `E = flux / area`.
//! 2. While rendering, the shader adds `kd * E` of the caustic triangles covering each shaded point
//!    ([`CausticMap::irradiance`]), like direct light, at every hit, also those reached by reflected and refracted
//!    rays.
//!
//! # A beam
//! A beam is a sub-triangle of one specular source triangle, in that triangle's barycentric coordinates
//! ([`beam`]), and the path of reflections and refractions it follows. Its flux where it leaves the light is
//! ([`flux`]): with `falloff = "inverse_square"`, `I` times the exact solid angle of the sub-triangle from the
//! light; with `falloff = "none"`, `Il cos(theta) area`, which is what the direct term would give the
//! sub-triangle, so that `E = Il AreaSource / AreaHit` holds as the seed writes it. At each specular event the
//! flux is multiplied by the weights the shader gives the reflected and refracted rays there (`kr`, `kt`, or
//! the Fresnel split, the mean over the three corners), so a caustic seen through the shader's own rules has the
//! brightness the shader's reflections would give it. Total internal reflection keeps the flux.
//!
//! # Following the corners
//! Each corner is two rays ([`beam::CornerRay`]): the exact corner, which gives the caustic triangle its shape,
//! and a probe a little inside the beam (1/256 of the way to its centre), which the octree traces to find what
//! that corner of the beam meets. The exact ray is then intersected with the plane of the triangle the probe
//! hit. The probe is what makes corners on edges well defined: a mirror whose lower edge stands on the floor
//! reflects its lower corners onto the floor at distance zero, which no ray query can see, but the probes just
//! inside the beam hit the floor, and the exact corners land exactly on the mirror's foot.
//!
//! # When a beam is split
//! The three probes must agree at every step ([`chain`]): the same specular surface (the same triangle, or
//! neighbouring triangles of one smooth mesh, or coplanar neighbouring flat triangles, with one material, hit
//! from one side), with or without total internal reflection at all corners alike; or all on receivers in one
//! plane, from one side; or all missing the scene. Otherwise (different surfaces, one corner shadowed from the
//! light, one under total internal reflection, one missing) the beam is split 1 into 4 at its edge midpoints
//! ([`subdivision`]), the four solid angles summing to the parent's, and the children are traced again from the
//! light along the same path. Past [`CausticQuality::subdivision_limit`] levels, or below
//! [`CausticQuality::min_beam_solid_angle`], a beam is not split: across facets that are nearly one smooth
//! surface it goes on (each corner by its own facet), otherwise it is dropped and its flux counted as lost; a
//! beam that narrow is also lit or shadowed as a whole, as its centre is. A beam landing across several
//! triangles of one plane is not split for that: its caustic
//! triangle is formed in the plane and clipped to every receiver of the plane it overlaps ([`landing`],
//! [`clip`]), so no flux is lost at receiver edges. A beam landing on several planes is split, since something
//! can stand between them (a box on the floor shadows the floor behind it); at the limit it is formed in each
//! plane and clipped there, its flux shared so none is created.
//!
//! # Irradiance
//! [`IrradianceMode::Constant`] is the seed's constant `E` per caustic triangle. [`IrradianceMode::Interpolated`]
//! gives each corner of a caustic triangle the irradiance of all beams sharing that corner (their flux over
//! their area, [`corner_irradiance`]) and interpolates linearly in between, which converges as the square of the
//! beam size instead of linearly; it is the default, as BENCHMARKS.md measures. A beam focusing to almost
//! nothing is bounded ([`landing`]), a folded beam counts its absolute area, overlapping caustic triangles add,
//! and a point on an edge shared by two caustic triangles is counted once ([`coverage`]).
//!
//! # Looking caustics up
//! [`CausticMap`] ([`receiver_index`]) holds each receiver's caustic triangles in that receiver's barycentric
//! coordinates, in f64 relative to their own bounds, with a quadtree over them, so a shading point (whose f64
//! barycentrics the shader computes from its hit point) tests only the few caustic triangles of its leaf, and
//! nothing is allocated per ray.
//!
//! # Precision
//! Probes start off their surfaces by their hit points' error bounds, as the shader's rays do
//! ([`crate::geometry::SurfacePoint`]); a corner counts as on a plane, and two flat facets as coplanar, within
//! the f32 precision of the points' own coordinates (relative to the scene's anchor), never within a fraction of
//! their distance from the origin. So a scene moved far away splits its beams as it does at the origin.

//! # What is traced
//! Only what the scene needs ([`pass`]): nothing with `caustics = "off"`; with `"auto"`, only pairs of a light and
//! a specular triangle the light can reach (a mirror from its front, glass from either side), and nothing at all
//! when there is none. A beam weaker than [`CausticQuality::min_weight`] of its light's flux, or past `max_depth`
//! specular events (the scene file's, as for the shader), is not followed further. Every ray goes through the
//! octree; no triangle is tested against all others.
//!
//! # Determinism
//! The pass runs on [`CausticParams::threads`] threads, each source triangle on its own, and the results are
//! merged in source order, so the map is the same bytes for any thread count. Everything is IEEE arithmetic and
//! `libm` (the solid angle's `atan2`).
//!
//! - [`params`]: [`CausticParams`] (a [`CausticQuality`], the scene's knobs, with threads and a
//!   [`CausticBudget`]); [`budget`]: keeping a pass to its budget.
//! - [`surfaces`]: which triangles are specular and which receive, and the receivers' planes.
//! - [`flux`]: a beam's flux as it leaves the light.
//! - [`beam`]: beams, their sub-triangles and corner rays.
//! - [`chain`]: what a beam's corners meet, whether they agree, and the reflected and refracted beams.
//! - [`subdivision`]: following one source triangle's beams, splitting them and accounting for their flux.
//! - [`landing`]: caustic triangles in a receiver's plane, clipped to the receivers.
//! - [`clip`]: convex polygon clipping in 2D.
//! - [`corner_irradiance`]: the irradiance at the corners shared by several beams.
//! - [`coverage`]: the point-in-triangle rule that counts shared edges once.
//! - [`receiver_index`]: [`CausticMap`], the per-receiver quadtrees the shader looks into.
//! - [`stats`]: [`CausticStats`], what the pass did.
//! - [`pass`]: [`trace_caustics`], all of it on several threads.

mod beam;
mod budget;
mod chain;
mod clip;
mod corner_irradiance;
mod coverage;
mod flux;
mod landing;
pub mod params;
mod pass;
pub mod receiver_index;
pub mod stats;
mod subdivision;
mod surfaces;

pub use crate::scene::caustic_quality::{CausticQuality, IrradianceMode, QualityPreset};
pub use params::{CausticBudget, CausticParams};
pub use pass::trace_caustics;
pub use receiver_index::{CausticMap, CausticTriangle};
pub use stats::{BudgetLimit, CausticStats, PassOutcome};
