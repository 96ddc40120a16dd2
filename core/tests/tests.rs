//! The core's tests, one test binary (one link step instead of one per topic, as ripgrep's `tests/tests.rs`):
//! each topic is a module below, named by the part of the renderer it tests (caustics, octree, precision,
//! render, scene, shading), and [`support`] holds what they share.

mod support;

mod caustics_concave;
mod caustics_default_scene;
mod caustics_determinism;
mod caustics_flux;
mod caustics_mirror;
mod caustics_modes;
mod caustics_quality;
mod caustics_shadow;
mod caustics_slab;
mod octree_exact;
mod octree_hard_cases;
mod octree_watertight;
mod precision_anchor;
mod precision_octree;
mod precision_offsets;
mod render_acne;
mod render_adaptive;
mod render_determinism;
mod render_glass;
mod render_image_files;
mod render_mirror;
mod render_prepared;
mod render_single_triangle;
mod render_tone;
mod scene_edge_cases;
mod scene_errors;
mod scene_load;
mod scene_models;
mod scene_normals;
mod scene_shapes;
mod shading_directions;
mod shading_hard_cases;
