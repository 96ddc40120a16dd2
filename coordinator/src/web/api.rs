//! The JSON the monitor's API answers with, built from the farm's own types, and the bounds of what one call
//! may ask for. Field names are the API's contract with the page (and README "The web monitor").

use farm_core::render::ImageFormat;
use serde_json::{json, Value};

use super::history::{Point, Rates};
use crate::error::FarmError;
use crate::farm::monitor::{TileView, WorkerView};
use crate::jobs::JobSummary;
use crate::preview;

/// Jobs on a page when the page does not say.
pub const DEFAULT_PAGE_JOBS: usize = 50;
/// The most jobs on one page.
pub const MAX_PAGE_JOBS: usize = 100;
/// The most tiles a job may have for its done tiles to be sent (a bit each: 8 KiB); beyond, no grid is drawn.
pub const MAX_GRID_TILES: u32 = 1 << 16;
/// The most leased tiles sent for a job (each worker holds at most 1024).
pub const MAX_LEASED_TILES: usize = 4096;
/// The most image pixels one preview request may make the coordinator read (and copy under its lock): 12 MiB
/// of 16-bit samples. The page asks for a large image's preview in bands within it.
pub const MAX_REGION_IMAGE_PIXELS: usize = 1 << 21;

/// The name the API uses for an image format.
fn format_name(format: ImageFormat) -> &'static str {
    match format {
        ImageFormat::Png8 => "png8",
        ImageFormat::Png16 => "png16",
        ImageFormat::Exr => "exr",
    }
}

/// A job, with its throughput samples when given.
pub fn job(summary: &JobSummary, points: Option<&[Point]>) -> Value {
    let settings = summary.settings;
    let (width, height) = settings.map_or((0, 0), |settings| (settings.width, settings.height));
    let (preview_width, preview_height) = preview::size(width, height);
    let mut value = json!({
        "id": summary.id,
        "state": summary.state.name(),
        "paused": summary.paused,
        "label": summary.label,
        "submitter": summary.submitter,
        "priority": summary.priority,
        "width": width,
        "height": height,
        "spp": settings.map_or(0, |settings| settings.spp),
        "sampling": settings.map(|settings| settings.sampling_label()),
        "max_depth": settings.map_or(0, |settings| settings.max_depth),
        "tile_size": summary.tile_size,
        "format": format_name(summary.format),
        "tiles_done": summary.tiles_done,
        "tiles_total": summary.tiles_total,
        "workers_active": summary.workers_active,
        "rays": summary.cost.rays,
        "primary_rays": summary.cost.primary_rays,
        "pixels_done": summary.cost.pixels,
        "rays_per_pixel": summary.cost.rays_per_pixel(),
        "levels": summary.cost.levels.counts(),
        "queued_s": summary.queued_s,
        "running_s": summary.running_s,
        "render_s": summary.render_s,
        // The coordinator's prediction from the work left (see `TimeLeft`), null while unknown.
        "eta_s": summary.eta_s,
        "error": summary.error,
        "result_bytes": summary.result_bytes,
        "scene": {
            "name": summary.scene.name,
            "triangles": summary.scene.triangles,
            "warnings": summary.scene.warnings,
        },
        "preview": {
            "width": preview_width,
            "height": preview_height,
            "factor": preview::factor(width, height),
            "max_region_image_pixels": MAX_REGION_IMAGE_PIXELS,
        },
    });
    if let (Some(points), Some(object)) = (points, value.as_object_mut()) {
        let points: Vec<Value> = points.iter().map(|point| json!([point.at_s, point.tiles, point.rays])).collect();
        object.insert("history".into(), Value::Array(points));
    }
    value
}

/// A job's tiles: the done ones as a bitmap in hex (bit `i % 8` of byte `i / 8`), the leased ones with their
/// workers.
pub fn tiles(view: &TileView) -> Value {
    let done = view.done.as_ref().map(|bits| {
        use std::fmt::Write as _;
        let mut hex = String::with_capacity(bits.len() * 2);
        for byte in bits {
            let _ = write!(hex, "{byte:02x}");
        }
        hex
    });
    let leased: Vec<Value> = view.leased.iter().map(|(tile, worker)| json!([tile, worker])).collect();
    json!({
        "width": view.width,
        "height": view.height,
        "tile_size": view.tile_size,
        "columns": view.columns,
        "rows": view.rows,
        "done": done,
        "leased": leased,
    })
}

/// A worker, with its last minute's work.
pub fn worker(view: &WorkerView, rates: Rates) -> Value {
    json!({
        "id": view.id,
        "name": view.name,
        "address": view.address,
        "threads": view.threads,
        "state": view.state.name(),
        "leases": view.leases,
        "tiles_done": view.tiles_done,
        "rays": view.rays,
        "tiles_last_minute": rates.tiles,
        "mrays_per_s": rates.mrays_per_s,
        "blocked_jobs": view.blocked_jobs,
        "scenes": view.scenes,
        "seconds_ago": view.seconds_ago,
    })
}

/// The HTTP status of a refusal from the farm.
pub fn status_of(error: &FarmError) -> axum::http::StatusCode {
    use axum::http::StatusCode;
    match error {
        FarmError::NoJob(_) | FarmError::NoWorker(_) | FarmError::OtherInstance { .. } => StatusCode::NOT_FOUND,
        FarmError::Expired(_) => StatusCode::GONE,
        FarmError::WrongState(_) | FarmError::Refused(_) => StatusCode::CONFLICT,
        FarmError::Limit(_) => StatusCode::BAD_REQUEST,
        FarmError::Stopping => StatusCode::SERVICE_UNAVAILABLE,
        _ => StatusCode::INTERNAL_SERVER_ERROR,
    }
}
