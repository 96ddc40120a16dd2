//! `GET /api/events?job=ID`: the monitor's event stream, as server-sent events, read by the page with `fetch`
//! (so the token travels in a header, never in the URL as `EventSource` would need).
//!
//! - `hello`: first, with the coordinator instance (a page that reconnects to another instance knows the
//!   coordinator restarted without its store);
//! - `tiles`: the tiles of job ID taken since the last message, `[[tile, worker, unix_ms], ...]`, at most
//!   [`MAX_TILES_PER_MESSAGE`] a message: the page fetches their preview pixels;
//! - `changed`: something else changed (a job's state or controls, a worker came or went), at most every
//!   [`CHANGED_INTERVAL`]: the page reloads its lists;
//! - `lagged`: the stream fell behind the farm and skipped events: the page reloads everything;
//! - a comment every [`KEEPALIVE`], so proxies and the page can tell a quiet farm from a dead connection.
//!
//! At most [`MAX_EVENT_STREAMS`] streams at once (one more gets 503); each is a task and a channel of
//! [`BUFFER`] messages, and a client that does not read its messages is cut off rather than buffered for.

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::{RawQuery, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, Sse};
use axum::response::{IntoResponse, Response};
use serde_json::json;
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

use super::routes::WebState;
use crate::farm::events::FarmEvent;

/// The most event streams open at once.
pub const MAX_EVENT_STREAMS: usize = 16;
/// The most tiles one `tiles` message names.
pub const MAX_TILES_PER_MESSAGE: usize = 1024;
/// The least time between two `changed` messages.
pub const CHANGED_INTERVAL: Duration = Duration::from_millis(250);
/// How often a quiet stream sends a comment.
pub const KEEPALIVE: Duration = Duration::from_secs(15);
/// Messages buffered for a client; a client this far behind is cut off.
const BUFFER: usize = 16;

/// Opens an event stream.
pub async fn stream(State(state): State<WebState>, RawQuery(raw): RawQuery) -> Response {
    let job = raw
        .unwrap_or_default()
        .split('&')
        .find_map(|pair| pair.strip_prefix("job="))
        .map(|text| text.parse::<u64>().map_err(|_| text.to_owned()))
        .transpose();
    let job = match job {
        Ok(job) => job,
        Err(text) => return (StatusCode::BAD_REQUEST, format!("job={text:?} is not a job id")).into_response(),
    };
    let Ok(place) = std::sync::Arc::clone(&state.streams).try_acquire_owned() else {
        return (StatusCode::SERVICE_UNAVAILABLE, format!("{MAX_EVENT_STREAMS} event streams are open already"))
            .into_response();
    };
    let mut events = state.farm.events.subscribe();
    let (sender, receiver) = mpsc::channel::<Result<Event, Infallible>>(BUFFER);
    let instance = format!("{:016x}", state.farm.instance());
    tokio::spawn(async move {
        let _place = place;
        let hello = Event::default().event("hello").data(json!({ "instance": instance, "job": job }).to_string());
        if sender.send(Ok(hello)).await.is_err() {
            return;
        }
        let mut changed_pending = false;
        let mut last_changed = tokio::time::Instant::now() - CHANGED_INTERVAL;
        loop {
            let wait = if changed_pending {
                (last_changed + CHANGED_INTERVAL).saturating_duration_since(tokio::time::Instant::now())
            } else {
                KEEPALIVE
            };
            let first = tokio::select! {
                received = events.recv() => Some(received),
                () = tokio::time::sleep(wait) => None,
                () = sender.closed() => return,
            };
            let mut tiles = Vec::new();
            let mut lagged = false;
            let mut note = |received: Result<FarmEvent, RecvError>, tiles: &mut Vec<serde_json::Value>| match received {
                Ok(FarmEvent::Tile { job: of, tile, worker, unix_ms, .. }) if Some(of) == job => {
                    tiles.push(json!([tile, worker, unix_ms]));
                }
                Ok(FarmEvent::Tile { .. }) => {}
                Ok(FarmEvent::Changed) => changed_pending = true,
                Err(RecvError::Lagged(_)) => lagged = true,
                Err(RecvError::Closed) => {}
            };
            let quiet = first.is_none();
            if let Some(received) = first {
                note(received, &mut tiles);
                // Whatever else is waiting goes in the same message: a busy farm batches itself.
                while tiles.len() < MAX_TILES_PER_MESSAGE {
                    match events.try_recv() {
                        Ok(event) => note(Ok(event), &mut tiles),
                        Err(tokio::sync::broadcast::error::TryRecvError::Lagged(skipped)) => {
                            note(Err(RecvError::Lagged(skipped)), &mut tiles)
                        }
                        Err(_) => break,
                    }
                }
            }
            let mut messages = Vec::new();
            if lagged {
                messages.push(Event::default().event("lagged").data("{}"));
            }
            if !tiles.is_empty() {
                messages.push(Event::default().event("tiles").data(json!({ "job": job, "tiles": tiles }).to_string()));
            }
            let now = tokio::time::Instant::now();
            if changed_pending && now.saturating_duration_since(last_changed) >= CHANGED_INTERVAL {
                messages.push(Event::default().event("changed").data("{}"));
                (changed_pending, last_changed) = (false, now);
            }
            if quiet && messages.is_empty() {
                messages.push(Event::default().comment("keepalive"));
            }
            for message in messages {
                // A client this far behind is cut off: the farm never waits for it.
                if sender.try_send(Ok(message)).is_err() {
                    return;
                }
            }
        }
    });
    Sse::new(ReceiverStream::new(receiver)).into_response()
}
