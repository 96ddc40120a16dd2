//! `farm-core`: the tilefarm renderer, shared by `farm render`, the coordinator and the workers.
//!
//! A Whitted-style ray tracer over triangles: a scene file (TOML naming OBJ/MTL meshes) is loaded into a
//! [`scene::Scene`], its triangles go into an [`octree::Octree`] that answers nearest-hit and any-hit queries,
//! and every pixel's ray is shaded from there.
//!
//! Precision comes from each computation's own error, never from the distance to the origin: positions are read
//! in f64 and stored relative to an anchor (the scene file's eye, [`scene::Scene::anchor`]); the watertight test
//! shears in f64 and bounds its distance's error; the octree's margins are each triangle's own and its
//! traversal's tolerances relative to the ray's `t`; hit points carry an error bound that rays leaving them are
//! offset by ([`geometry::SurfacePoint`]); the caustic pass and its map follow the same rules.
//!
//! # Layout
//! - [`scene`]: the scene file format, the scene bundle (a scene file and every file it names, as bytes), OBJ/MTL
//!   parsing with line-numbered errors, smooth vertex normals, the built-in shapes, validation, materials,
//!   lights, camera, the sampling (grid or adaptive), the caustic quality (the `caustic_*` keys), the loading
//!   warnings (deduplicated and capped), and the anchor the scene is stored relative to.
//! - [`geometry`]: rays, boxes, the two ray-triangle tests (the seed's Glassner/Badouel projection test and
//!   the watertight Woop-Benthin-Wald test, also four triangles at a time) with their error margins, the exact triangle-box overlap test the
//!   octree builds with, and hit points with their error bounds and the offsets of the rays leaving them.
//! - [`octree`]: the seed's octree: build, its packing into 64-byte nodes with each child's tight box, the
//!   robust traversal (8 child boxes tested at once and a leaf's triangles four at a time, on the SIMD path the
//!   CPU has), and the seed's stepping
//!   traversal kept for comparison.
//! - [`shading`]: the Whitted shading model: normals, reflection and refraction directions, Fresnel, and the
//!   recursive shader.
//! - [`caustics`]: the caustic pass: light beams from each point light through the specular triangles, the
//!   caustic triangles they leave on the receivers, and the per-receiver index the shader looks them up in;
//!   with a budget (beams, caustic triangles, a deadline) for scenes from others.
//! - [`render`]: the prepared scene (with its anchor), the camera, tiles (on the grid or adaptively sampled, with
//!   the sampling map of where the rays went), the image, a PNG's exposure and tone
//!   curve, its PNG/EXR files (one encoder), local rendering on all cores, and the built-in default scene.
//! - [`rays`]: the raw ray and hit files of `../shared/peers/raykit.py`, which `farm trace-rays` and the
//!   benches' examples read and write.

pub mod caustics;
pub mod geometry;
pub mod octree;
pub mod rays;
pub mod render;
pub mod scene;
pub mod shading;
