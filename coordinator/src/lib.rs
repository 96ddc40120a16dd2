//! `farm-coordinator`: the coordinator of the render farm, and the commands of the `farm` client.
//!
//! # Layout
//! - [`render_cmd`]: `farm render`, a whole image on this machine's cores, with progress and statistics.
//! - [`trace_rays`]: `farm trace-rays`, the ray-query tool that answers the rays of `raykit.py` with the
//!   octree, for comparison with Embree.

pub mod render_cmd;
pub mod trace_rays;
