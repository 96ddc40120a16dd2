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
            let mut tiles = TileList::default();
            let mut lagged = false;
            let mut note = |received: Result<FarmEvent, RecvError>, tiles: &mut TileList| match received {
                Ok(FarmEvent::Tile { job: of, tile, worker, unix_ms, .. }) if Some(of) == job => {
                    tiles.push(tile, worker, unix_ms);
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
                while tiles.count < MAX_TILES_PER_MESSAGE {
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
            if tiles.count > 0 {
                messages.push(Event::default().event("tiles").data(tiles.message(job)));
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

/// The tiles of one `tiles` message, written as JSON as they are taken off the channel. Every stream writes
/// every tile of its job, so this is the monitor's cost per tile: a `serde_json::Value` per tile (an array of
/// three numbers, allocated, serialised, freed) took 10% of a busy coordinator's CPU with 10 streams open, and
/// `write!` with the `f64`'s shortest form still 8% (`perf record` under `farm_capacity --web-clients 10`), so
/// the digits are written by hand and `unix_ms` with three decimals (microseconds, finer than any latency the
/// page or the benchmark reads from it).
#[derive(Default)]
struct TileList {
    /// `[tile,worker,unix_ms],...`, without the brackets around the list: ASCII, bytes so that each is a
    /// plain push.
    json: Vec<u8>,
    /// The tiles in it.
    count: usize,
}

impl TileList {
    /// Adds a tile.
    fn push(&mut self, tile: u32, worker: u64, unix_ms: f64) {
        if self.count > 0 {
            self.json.push(b',');
        }
        self.json.push(b'[');
        push_decimal(&mut self.json, u64::from(tile));
        self.json.push(b',');
        push_decimal(&mut self.json, worker);
        self.json.push(b',');
        // Whole microseconds. A clock before 1970 (or a NaN, which `SystemTime` never gives) is written as 0
        // rather than as something that is not a JSON number; the cast saturates, so nothing overflows.
        let micros = if unix_ms > 0.0 { (unix_ms * 1e3).round() as u64 } else { 0 };
        push_decimal(&mut self.json, micros / 1000);
        let fraction = micros % 1000;
        self.json.extend_from_slice(&[
            b'.',
            b'0' + (fraction / 100) as u8,
            b'0' + (fraction / 10 % 10) as u8,
            b'0' + (fraction % 10) as u8,
            b']',
        ]);
        self.count += 1;
    }

    /// The message's data: `{"job":ID,"tiles":[...]}`: the numbers `serde_json` wrote before, `unix_ms` to the
    /// microsecond.
    fn message(&self, job: Option<u64>) -> String {
        let job = job.map_or_else(|| "null".to_owned(), |job| job.to_string());
        // Only ASCII digits and punctuation were pushed: the lossy conversion never replaces anything.
        format!("{{\"job\":{job},\"tiles\":[{}]}}", String::from_utf8_lossy(&self.json))
    }
}

/// Appends `value` in decimal, without `fmt`'s machinery.
fn push_decimal(out: &mut Vec<u8>, mut value: u64) {
    let mut digits = [0u8; 20];
    let mut start = digits.len();
    loop {
        start -= 1;
        digits[start] = b'0' + (value % 10) as u8;
        value /= 10;
        if value == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[start..]);
}

#[cfg(test)]
mod tests {
    use super::TileList;

    #[test]
    fn a_tile_list_is_the_json_serde_json_would_parse_back() {
        let mut tiles = TileList::default();
        tiles.push(7, 3, 1_734_400_000_123.25);
        tiles.push(u32::MAX, u64::MAX, f64::NAN);
        tiles.push(0, 1, 0.0015);
        tiles.push(10, 0, -5.0);
        assert_eq!(
            tiles.message(Some(12)),
            "{\"job\":12,\"tiles\":[[7,3,1734400000123.250],[4294967295,18446744073709551615,0.000],[0,1,0.002],\
             [10,0,0.000]]}"
        );
        let parsed: serde_json::Value =
            serde_json::from_str(&tiles.message(Some(12))).unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(parsed["job"], 12);
        let read: Vec<(Option<u64>, Option<u64>, Option<f64>)> = parsed["tiles"]
            .as_array()
            .map(|tiles| tiles.iter().map(|tile| (tile[0].as_u64(), tile[1].as_u64(), tile[2].as_f64())).collect())
            .unwrap_or_default();
        assert_eq!(
            read,
            [
                (Some(7), Some(3), Some(1_734_400_000_123.25)),
                (Some(u64::from(u32::MAX)), Some(u64::MAX), Some(0.0)),
                (Some(0), Some(1), Some(0.002)),
                (Some(10), Some(0), Some(0.0)),
            ]
        );
        let empty: serde_json::Value =
            serde_json::from_str(&TileList::default().message(None)).unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(empty, serde_json::json!({ "job": null, "tiles": [] }));
    }
}
