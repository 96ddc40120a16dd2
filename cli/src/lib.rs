//! `farm-cli`: the `farm` command. It renders on this machine (`farm render`), answers raykit's ray files
//! (`farm trace-rays`), and sends jobs to a farm and follows them (`farm submit`, `watch`, `fetch`, `jobs`,
//! `cancel`). It links the renderer and the wire contract, never the coordinator.
//!
//! # Layout
//! - [`image_args`]: [`ImageArgs`](image_args::ImageArgs), the scene, image file and settings that
//!   `render` and `submit` share.
//! - [`render`]: `farm render`, a whole image on this machine's cores, with progress and statistics.
//! - [`trace_rays`]: `farm trace-rays`, nearest hits for raykit's rays (read and written with
//!   [`farm_core::rays`]), for comparison with Embree.
//! - [`remote`]: the farm commands, each a thin layer over the coordinator's `Farm` service.
//!
//! `src/main.rs` parses the command line (the flags shared with the other binaries come from
//! [`farm_startup`]) and prints each command's one line.

pub mod image_args;
pub mod remote;
pub mod render;
pub mod trace_rays;
