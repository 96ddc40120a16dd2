//! `farm-core`: the tilefarm renderer, shared by `farm render`, the coordinator and the workers.
//!
//! A Whitted-style ray tracer over triangles: a scene file (TOML naming OBJ/MTL meshes) is loaded into a
//! [`scene::Scene`], its triangles go into an [`octree::Octree`] that answers nearest-hit and any-hit queries,
//! and every pixel's ray is shaded from there.
//!
//! # Layout
//! - [`scene`]: the scene file format, the scene bundle (a scene file and every file it names, as bytes), OBJ/MTL
//!   parsing with line-numbered errors, smooth vertex normals, the built-in shapes, validation, materials,
//!   lights, camera, and the loading warnings (deduplicated and capped).
//! - [`geometry`]: rays, boxes, the two ray-triangle tests (the seed's Glassner/Badouel projection test and
//!   the watertight Woop-Benthin-Wald test) and the exact triangle-box overlap test the octree builds with.
//! - [`octree`]: the seed's octree: build, the robust front-to-back traversal, and the seed's stepping
//!   traversal kept for comparison.
//! - [`shading`]: the Whitted shading model: normals, reflection and refraction directions, Fresnel, ray
//!   offsets, and the recursive shader.
//! - [`caustics`]: the caustic pass: light beams from each point light through the specular triangles, the
//!   caustic triangles they leave on the receivers, and the per-receiver index the shader looks them up in;
//!   with a budget (beams, caustic triangles, a deadline) for scenes from others.
//! - [`render`]: the prepared scene, the camera, tiles, the image, a PNG's exposure and tone curve, its PNG/EXR
//!   files (one encoder), local rendering on all cores, and the built-in default scene.

pub mod caustics;
pub mod geometry;
pub mod octree;
pub mod render;
pub mod scene;
pub mod shading;
