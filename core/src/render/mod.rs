//! Rendering: from a loaded scene to image files, the same way on one machine and on the farm.
//!
//! ```text
//! Scene ── PreparedScene::prepare ──> PreparedScene        octree built, caustics traced, immutable from here on
//!        └─ render_tile(&prepared, &settings, tile) ──> TilePixels   linear f32 RGB, a pure function
//!           └─ Image::insert, for every tile ──> Image ──> encode / write_image: PNG (sRGB) or EXR (linear)
//!              (a PNG's pixels go through the ViewTransform first: exposure and tone curve)
//! ```
//! - [`prepared`]: [`PreparedScene`], what a farm ships to its workers.
//! - [`settings`]: the per-job settings (size, samples, depth) and their checks.
//! - [`camera`]: the pinhole camera's primary rays.
//! - [`tile`]: [`Tile`] and [`render_tile`], the sampling of each pixel; `adaptive`, adaptive supersampling.
//! - [`image`](mod@image): [`Image`], the assembled linear image.
//! - [`tone`]: [`ViewTransform`], a PNG's exposure and tone curve, applied before encoding.
//! - [`encode`](mod@encode): the one encoder: a tile's or an image's pixels as the file's samples, and the PNG
//!   or EXR file from an image's samples.
//! - [`local`]: [`render_image`], every tile on this machine's cores.
//! - [`sampling_map`]: where adaptive sampling put its rays: [`LevelHistogram`] and [`SamplingMap`].
//! - [`default_scene`](mod@default_scene): the built-in Cornell box.
//! - [`error`](mod@error): [`RenderError`].
//!
//! Shading itself is [`crate::shading`].

mod adaptive;
pub mod camera;
pub mod default_scene;
pub mod encode;
pub mod error;
pub mod image;
pub mod local;
pub mod prepared;
pub mod sampling_map;
pub mod settings;
pub mod tile;
pub mod tone;

pub use camera::PrimaryRays;
pub use default_scene::{default_scene, default_scene_bundle};
pub use encode::{encode, linear_to_srgb, write_image, ImageFormat};
pub use error::RenderError;
pub use image::Image;
pub use local::{render_image, LocalOptions, RenderedImage};
pub use prepared::PreparedScene;
pub use sampling_map::{LevelHistogram, SamplingMap};
pub use settings::{check_settings, RenderOverrides};
pub use tile::{render_tile, render_tile_with, Tile, TilePixels};
pub use tone::ViewTransform;

pub use crate::shading::RayCounts;
