//! The monitor's router: `GET /` (the page), `/app.js` and `/style.css`, open to anyone (they hold no data); and
//! the API under `/api/`, every call of which must carry `Authorization: Bearer <the farm's token>` when the
//! coordinator has one. A refused call gets 401 with an empty body and nothing else: no hint of why, no
//! `WWW-Authenticate` realm. Every answer carries a Content-Security-Policy allowing this origin only.
//!
//! | call | answer |
//! |---|---|
//! | `GET /api/farm` | the instance, whether jobs survive a restart, the counters |
//! | `GET /api/jobs?after=ID&limit=N` | a page of jobs by id (`limit` ≤ 100), `next_after` for the next |
//! | `GET /api/jobs/ID` | one job with its throughput samples |
//! | `GET /api/jobs/ID/tiles` | its done tiles (a bitmap) and leased tiles with their workers |
//! | `GET /api/jobs/ID/preview?x=&y=&w=&h=` | preview pixels, RGBA bytes (`X-Preview-Width`/`-Height`) |
//! | `GET /api/jobs/ID/image` | the finished image file |
//! | `POST /api/jobs/ID/cancel`, `/pause`, `/resume`, `/priority?value=N` | the job after the change |
//! | `DELETE /api/jobs/ID` | forgets a finished job |
//! | `GET /api/workers` | joined workers and the latest that left, with their last minute's work |
//! | `GET /api/events?job=ID` | the event stream ([`events`](super::events)) |

use std::collections::HashMap;
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Path, RawQuery, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use farm_core::render::{ImageFormat, Tile};
use farm_proto::dial::Token;
use serde_json::{json, Value};
use tokio::sync::Semaphore;

use super::api::{self, DEFAULT_PAGE_JOBS, MAX_GRID_TILES, MAX_LEASED_TILES, MAX_PAGE_JOBS, MAX_REGION_IMAGE_PIXELS};
use super::events::{self, Fanout, MAX_EVENT_STREAMS};
use super::history::History;
use crate::error::FarmError;
use crate::farm::Farm;
use crate::ids::JobId;

/// The page, compiled in.
const INDEX_HTML: &str = include_str!("page/index.html");
/// Its script.
const APP_JS: &str = include_str!("page/app.js");
/// Its styles.
const STYLE_CSS: &str = include_str!("page/style.css");

/// Only this origin's own script, styles and connections; images from the page's own canvases (blob: for the
/// download link); no frames, no forms, no plugins.
const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: \
     data:; connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// What every handler shares.
#[derive(Clone)]
pub struct WebState {
    /// The farm.
    pub farm: Arc<Farm>,
    /// The token's digest; `None` when the coordinator runs without a token (every call is let in, as on gRPC).
    token: Option<blake3::Hash>,
    /// The throughput and rate samples.
    pub history: Arc<History>,
    /// Places for event streams: at most [`MAX_EVENT_STREAMS`] at once.
    pub streams: Arc<Semaphore>,
    /// The event streams' shared tiles messages, written once per job rather than by each stream.
    pub fanout: Arc<Fanout>,
}

impl WebState {
    /// The state for `farm`, checking `token`.
    pub fn new(farm: Arc<Farm>, token: Option<&Token>, history: Arc<History>) -> WebState {
        WebState {
            fanout: Fanout::new(Arc::clone(&farm)),
            farm,
            token: token.map(|token| blake3::hash(token.secret().as_bytes())),
            history,
            streams: Arc::new(Semaphore::new(MAX_EVENT_STREAMS)),
        }
    }
}

/// The router over `state`.
pub fn router(state: WebState) -> Router {
    let api = Router::new()
        .route("/farm", get(farm))
        .route("/jobs", get(jobs))
        .route("/jobs/{id}", get(job).delete(delete_job))
        .route("/jobs/{id}/tiles", get(tiles))
        .route("/jobs/{id}/preview", get(preview))
        .route("/jobs/{id}/image", get(image))
        .route("/jobs/{id}/cancel", post(cancel))
        .route("/jobs/{id}/pause", post(pause))
        .route("/jobs/{id}/resume", post(resume))
        .route("/jobs/{id}/priority", post(priority))
        .route("/workers", get(workers))
        .route("/events", get(events::stream))
        .fallback(|| async { error(StatusCode::NOT_FOUND, "no such API call".into()) })
        .layer(axum::middleware::from_fn_with_state(state.clone(), authorize))
        .with_state(state.clone());
    Router::new()
        .route("/", get(|| async { page(INDEX_HTML, "text/html; charset=utf-8") }))
        .route("/app.js", get(|| async { page(APP_JS, "text/javascript; charset=utf-8") }))
        .route("/style.css", get(|| async { page(STYLE_CSS, "text/css; charset=utf-8") }))
        .nest("/api", api)
        .fallback(|| async { error(StatusCode::NOT_FOUND, "not found".into()) })
        .layer(axum::middleware::from_fn(secure_headers))
}

/// Refuses an API call without the farm's token: 401 and an empty body.
async fn authorize(State(state): State<WebState>, request: Request, next: Next) -> Response {
    if let Some(expected) = state.token {
        let presented = request
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|value| value.to_str().ok())
            .and_then(|value| value.strip_prefix("Bearer "));
        // Compared by digest, in constant time (blake3::Hash's equality), as the gRPC check does.
        if presented.is_none_or(|token| blake3::hash(token.as_bytes()) != expected) {
            return StatusCode::UNAUTHORIZED.into_response();
        }
    }
    next.run(request).await
}

/// The headers every answer carries.
async fn secure_headers(request: Request, next: Next) -> Response {
    let api = request.uri().path().starts_with("/api/");
    let mut response = next.run(request).await;
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    headers.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    headers.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    headers.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    if api {
        headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    }
    response
}

/// One of the page's files.
fn page(body: &'static str, content_type: &'static str) -> Response {
    ([(header::CONTENT_TYPE, content_type)], body).into_response()
}

/// A JSON answer.
fn json_response(value: &Value) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], value.to_string()).into_response()
}

/// A refusal with its reason, as JSON.
fn error(status: StatusCode, message: String) -> Response {
    let mut response = json_response(&json!({ "error": message }));
    *response.status_mut() = status;
    response
}

/// The farm's refusal as an answer.
fn refused(error_: FarmError) -> Response {
    error(api::status_of(&error_), error_.to_string())
}

/// The query's `name=value` pairs (the API's values are numbers: nothing needs decoding).
fn query(raw: Option<String>) -> HashMap<String, String> {
    raw.unwrap_or_default()
        .split('&')
        .filter_map(|pair| pair.split_once('='))
        .map(|(name, value)| (name.to_owned(), value.to_owned()))
        .collect()
}

/// A number from the query: `default` when absent, a 400 when it does not parse.
fn number<T: std::str::FromStr>(query: &HashMap<String, String>, name: &str, default: T) -> Result<T, Response> {
    match query.get(name) {
        None => Ok(default),
        Some(text) => {
            text.parse().map_err(|_| error(StatusCode::BAD_REQUEST, format!("{name}={text:?} is not a valid number")))
        }
    }
}

/// A job id from the path: a 404 when it is not one (no job has it).
fn job_id(text: &str) -> Result<JobId, Response> {
    text.parse().map_err(|_| error(StatusCode::NOT_FOUND, format!("there is no job {text:?}")))
}

/// `GET /api/farm`.
async fn farm(State(state): State<WebState>) -> Response {
    let listing = state.farm.list(0, 0);
    let counters = &state.farm.counters;
    let load = |counter: &std::sync::atomic::AtomicU64| counter.load(std::sync::atomic::Ordering::Relaxed);
    json_response(&json!({
        "instance": format!("{:016x}", listing.instance),
        "jobs_survive_restart": listing.durable,
        "version": farm_proto::version::RENDERER_VERSION,
        "workers": listing.workers.len(),
        "tiles_done": load(&counters.tiles_done),
        "rays": load(&counters.rays),
        "store_unwritable": listing.store_unwritable.map(|reason| reason.to_string()),
    }))
}

/// `GET /api/jobs?after=ID&limit=N`.
async fn jobs(State(state): State<WebState>, RawQuery(raw): RawQuery) -> Response {
    let query = query(raw);
    let (after, limit) = match (number(&query, "after", 0_u64), number(&query, "limit", DEFAULT_PAGE_JOBS)) {
        (Ok(after), Ok(limit)) => (after, limit.clamp(1, MAX_PAGE_JOBS)),
        (Err(response), _) | (_, Err(response)) => return response,
    };
    let listing = state.farm.list(after, limit);
    let next_after = (listing.more).then(|| listing.jobs.last().map(|job| job.id)).flatten();
    let jobs: Vec<Value> = listing.jobs.iter().map(|job| api::job(job, None)).collect();
    json_response(&json!({ "jobs": jobs, "next_after": next_after, "limit": limit }))
}

/// `GET /api/jobs/ID`.
async fn job(State(state): State<WebState>, Path(id): Path<String>) -> Response {
    let id = match job_id(&id) {
        Ok(id) => id,
        Err(response) => return response,
    };
    match state.farm.status(id) {
        Ok(summary) => json_response(&api::job(&summary, Some(&state.history.job(id)))),
        Err(error_) => refused(error_),
    }
}

/// `GET /api/jobs/ID/tiles`.
async fn tiles(State(state): State<WebState>, Path(id): Path<String>) -> Response {
    let id = match job_id(&id) {
        Ok(id) => id,
        Err(response) => return response,
    };
    match state.farm.tile_view(id, MAX_GRID_TILES, MAX_LEASED_TILES) {
        Ok(view) => json_response(&api::tiles(&view)),
        Err(error_) => refused(error_),
    }
}

/// `GET /api/jobs/ID/preview?x=&y=&w=&h=`: the preview's pixels in that rectangle (the whole preview without
/// one), as RGBA bytes; the reduction runs on a blocking thread.
async fn preview(State(state): State<WebState>, Path(id): Path<String>, RawQuery(raw): RawQuery) -> Response {
    let id = match job_id(&id) {
        Ok(id) => id,
        Err(response) => return response,
    };
    let query = query(raw);
    let side = crate::preview::MAX_SIDE;
    let rect =
        match (number(&query, "x", 0), number(&query, "y", 0), number(&query, "w", side), number(&query, "h", side)) {
            (Ok(x), Ok(y), Ok(width), Ok(height)) => Tile { x, y, width, height },
            (Err(response), ..) | (_, Err(response), ..) | (_, _, Err(response), _) | (.., Err(response)) => {
                return response
            }
        };
    let farm = Arc::clone(&state.farm);
    let reduced = tokio::task::spawn_blocking(move || farm.preview(id, rect, MAX_REGION_IMAGE_PIXELS)).await;
    match reduced {
        Ok(Ok(image)) => {
            let mut headers = HeaderMap::new();
            headers.insert(header::CONTENT_TYPE, HeaderValue::from_static("application/octet-stream"));
            headers.insert("x-preview-width", HeaderValue::from(image.width));
            headers.insert("x-preview-height", HeaderValue::from(image.height));
            (headers, Body::from(image.rgba)).into_response()
        }
        Ok(Err(error_)) => refused(error_),
        Err(join) => error(StatusCode::INTERNAL_SERVER_ERROR, format!("reducing the preview: {join}")),
    }
}

/// `GET /api/jobs/ID/image`: the finished image file, as an attachment.
async fn image(State(state): State<WebState>, Path(id): Path<String>) -> Response {
    let id = match job_id(&id) {
        Ok(id) => id,
        Err(response) => return response,
    };
    match state.farm.result(id) {
        Ok((file, format)) => {
            let (content_type, extension) = match format {
                ImageFormat::Png8 | ImageFormat::Png16 => ("image/png", "png"),
                ImageFormat::Exr => ("image/x-exr", "exr"),
            };
            let disposition = format!("attachment; filename=\"job-{id}.{extension}\"");
            let mut headers = HeaderMap::new();
            headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
            if let Ok(value) = HeaderValue::from_str(&disposition) {
                headers.insert(header::CONTENT_DISPOSITION, value);
            }
            (headers, Body::from(file)).into_response()
        }
        Err(error_) => refused(error_),
    }
}

/// The job after a change, or the refusal.
fn changed(outcome: Result<crate::jobs::JobSummary, FarmError>) -> Response {
    match outcome {
        Ok(summary) => json_response(&api::job(&summary, None)),
        Err(error_) => refused(error_),
    }
}

/// `POST /api/jobs/ID/cancel`.
async fn cancel(State(state): State<WebState>, Path(id): Path<String>) -> Response {
    let id = match job_id(&id) {
        Ok(id) => id,
        Err(response) => return response,
    };
    match state.farm.cancel(id) {
        Ok(_) => changed(state.farm.status(id)),
        Err(error_) => refused(error_),
    }
}

/// `POST /api/jobs/ID/pause`.
async fn pause(State(state): State<WebState>, Path(id): Path<String>) -> Response {
    match job_id(&id) {
        Ok(id) => changed(state.farm.set_paused(id, true)),
        Err(response) => response,
    }
}

/// `POST /api/jobs/ID/resume`.
async fn resume(State(state): State<WebState>, Path(id): Path<String>) -> Response {
    match job_id(&id) {
        Ok(id) => changed(state.farm.set_paused(id, false)),
        Err(response) => response,
    }
}

/// `POST /api/jobs/ID/priority?value=N`.
async fn priority(State(state): State<WebState>, Path(id): Path<String>, RawQuery(raw): RawQuery) -> Response {
    let id = match job_id(&id) {
        Ok(id) => id,
        Err(response) => return response,
    };
    let query = query(raw);
    if !query.contains_key("value") {
        return error(StatusCode::BAD_REQUEST, "priority?value=N: the new priority is missing".into());
    }
    match number(&query, "value", 0_i32) {
        Ok(value) => changed(state.farm.set_priority(id, value)),
        Err(response) => response,
    }
}

/// `DELETE /api/jobs/ID`.
async fn delete_job(State(state): State<WebState>, Path(id): Path<String>) -> Response {
    let id = match job_id(&id) {
        Ok(id) => id,
        Err(response) => return response,
    };
    match state.farm.delete(id).await {
        Ok(finished) => json_response(&json!({ "id": id, "state": finished.name(), "deleted": true })),
        Err(error_) => refused(error_),
    }
}

/// `GET /api/workers`.
async fn workers(State(state): State<WebState>) -> Response {
    let views = state.farm.worker_views();
    let workers: Vec<Value> = views.iter().map(|view| api::worker(view, state.history.worker(view.id))).collect();
    json_response(&json!({ "workers": workers }))
}
