//! `GET /api/events?job=ID`: the monitor's event stream, as server-sent events, read by the page with `fetch`
//! (so the token travels in a header, never in the URL as `EventSource` would need).
//!
//! - `hello`: first, with the coordinator instance (a page that reconnects to another instance knows the
//!   coordinator restarted without its store);
//! - `tiles`: tiles of job ID taken since the last message, `[[tile, worker, unix_ms], ...]`, every tile named
//!   once, at most [`MAX_TILES_PER_MESSAGE`] a message, sent every [`TILE_INTERVAL`] while tiles come: the
//!   page fetches their preview pixels;
//! - `changed`: something else changed (a job's state or controls, a worker came or went), at most every
//!   [`CHANGED_INTERVAL`]: the page reloads its lists;
//! - `lagged`: the stream fell behind the farm and skipped events: the page reloads everything;
//! - a comment every [`KEEPALIVE`], so proxies and the page can tell a quiet farm from a dead connection.
//!
//! Every open stream of a job hears every tile of it, so the tiles are the monitor's cost: the streams' JSON
//! is written once, by the [`Fanout`], and its bytes shared by all streams of the job (a stream only writes
//! them). The fan-out is a task that runs only while a stream of a job is open: every [`TILE_INTERVAL`] it
//! takes the tiles the farm buffered ([`FarmEvents::take_tiles`](crate::farm::events::FarmEvents::take_tiles)),
//! so the farm wakes nobody per tile, and while no such stream is open the farm does not even buffer them.
//!
//! At most [`MAX_EVENT_STREAMS`] streams at once (one more gets 503); each is a task and two channels of
//! [`BUFFER`] messages each, and a client that does not read its messages is cut off rather than buffered for.

use std::collections::HashMap;
use std::convert::Infallible;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use axum::body::Body;
use axum::extract::{RawQuery, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use serde_json::json;
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

use super::routes::WebState;
use crate::farm::events::{FarmEvent, TileListener};
use crate::farm::Farm;
use crate::ids::JobId;

/// The most event streams open at once.
pub const MAX_EVENT_STREAMS: usize = 16;
/// The most tiles one `tiles` message names (about 180 KB of JSON at most): a tick's tiles of the fastest farm
/// measured here (54,000 tiles/s) fit in one message, so each stream is woken and writes once a tick.
pub const MAX_TILES_PER_MESSAGE: usize = 4096;
/// How often the tiles taken are sent: a tile reaches the page this much later at most, plus the network;
/// in exchange a busy farm's tiles are a few messages a second per stream, not one per tile or per call.
pub const TILE_INTERVAL: Duration = Duration::from_millis(100);
/// The least time between two `changed` messages.
pub const CHANGED_INTERVAL: Duration = Duration::from_millis(250);
/// How often a quiet stream sends a comment.
pub const KEEPALIVE: Duration = Duration::from_secs(15);
/// Messages buffered for a client, on each of its two channels (the fan-out's to its task, its task's to the
/// connection); a client this far behind is cut off. The tiles' messages are shared by every stream of the
/// job, so what they buffer is bounded by [`BUFFER`] messages of [`MAX_TILES_PER_MESSAGE`] tiles per job,
/// however many streams: about 6 MB, three seconds or more of the fastest farm measured here.
const BUFFER: usize = 32;

/// The `lagged` message: tiles were skipped.
const LAGGED: &[u8] = b"event: lagged\ndata: {}\n\n";
/// The `changed` message.
const CHANGED: &[u8] = b"event: changed\ndata: {}\n\n";
/// The keep-alive comment.
const KEEPALIVE_COMMENT: &[u8] = b": keepalive\n\n";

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
    let Ok(place) = Arc::clone(&state.streams).try_acquire_owned() else {
        return (StatusCode::SERVICE_UNAVAILABLE, format!("{MAX_EVENT_STREAMS} event streams are open already"))
            .into_response();
    };
    let mut changes = state.farm.events.subscribe();
    // A stream with no job hears no tiles, and costs the fan-out nothing.
    let mut tiles = job.map(|job| state.fanout.register(job));
    let (sender, receiver) = mpsc::channel::<Result<Bytes, Infallible>>(BUFFER);
    let instance = format!("{:016x}", state.farm.instance());
    tokio::spawn(async move {
        let _place = place;
        let hello = json!({ "instance": instance, "job": job }).to_string();
        if sender.send(Ok(Bytes::from(format!("event: hello\ndata: {hello}\n\n")))).await.is_err() {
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
            let message = tokio::select! {
                received = changes.recv() => match received {
                    Ok(FarmEvent::Changed) => {
                        changed_pending = true;
                        None
                    }
                    Err(RecvError::Lagged(_)) => Some(Bytes::from_static(LAGGED)),
                    // The farm is gone with the coordinator; the connection goes with it.
                    Err(RecvError::Closed) => return,
                },
                shared = async { tiles.as_mut()?.recv().await }, if tiles.is_some() => match shared {
                    Some(shared) => Some(shared),
                    // The fan-out cut this stream off: its client fell behind.
                    None => return,
                },
                () = tokio::time::sleep(wait) => {
                    if changed_pending { None } else { Some(Bytes::from_static(KEEPALIVE_COMMENT)) }
                }
                () = sender.closed() => return,
            };
            let now = tokio::time::Instant::now();
            let changed = changed_pending && now.saturating_duration_since(last_changed) >= CHANGED_INTERVAL;
            if changed {
                (changed_pending, last_changed) = (false, now);
            }
            for message in message.into_iter().chain(changed.then(|| Bytes::from_static(CHANGED))) {
                // A client this far behind is cut off: the farm never waits for it.
                if sender.try_send(Ok(message)).is_err() {
                    return;
                }
            }
        }
    });
    (
        [(header::CONTENT_TYPE, "text/event-stream"), (header::CACHE_CONTROL, "no-cache")],
        Body::from_stream(ReceiverStream::new(receiver)),
    )
        .into_response()
}

/// The streams' shared tiles: one task, running only while a stream of a job is open, that takes the farm's
/// buffered tiles every [`TILE_INTERVAL`], writes each job's `tiles` messages once and hands the same bytes to
/// every stream of the job.
pub struct Fanout {
    /// The farm whose tiles it takes.
    farm: Arc<Farm>,
    /// The streams, by job, and whether the task runs; locked by a registration and once a tick by the task.
    streams: Mutex<Streams>,
}

/// What the fan-out serves.
#[derive(Default)]
struct Streams {
    /// Each job's streams' channels; a job without streams has no entry.
    jobs: HashMap<JobId, Vec<mpsc::Sender<Bytes>>>,
    /// Whether the task runs (it stops, unregistering from the farm's tiles, once no stream is left).
    running: bool,
}

impl Fanout {
    /// The fan-out of `farm`'s tiles; no task until a stream registers.
    pub fn new(farm: Arc<Farm>) -> Arc<Fanout> {
        Arc::new(Fanout { farm, streams: Mutex::new(Streams::default()) })
    }

    /// A new stream of `job`'s tiles: the channel its messages come on, closed if it falls behind.
    fn register(self: &Arc<Self>, job: JobId) -> mpsc::Receiver<Bytes> {
        let (sender, receiver) = mpsc::channel(BUFFER);
        let mut streams = self.lock();
        streams.jobs.entry(job).or_default().push(sender);
        if !streams.running {
            streams.running = true;
            // Registered before the lock is let go, so no tile taken after this stream opened is missed.
            let listener = self.farm.events.listen_tiles();
            tokio::spawn(Arc::clone(self).run(listener));
        }
        receiver
    }

    /// The task: a tick every [`TILE_INTERVAL`] until no stream is left.
    async fn run(self: Arc<Self>, listener: TileListener) {
        let mut ticks = tokio::time::interval(TILE_INTERVAL);
        ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut taken = Vec::new();
        let mut lists: HashMap<JobId, TileList> = HashMap::new();
        loop {
            ticks.tick().await;
            let skipped = self.farm.events.take_tiles(&mut taken);
            let mut streams = self.lock();
            streams.jobs.retain(|_, senders| {
                senders.retain(|sender| !sender.is_closed());
                !senders.is_empty()
            });
            if streams.jobs.is_empty() {
                streams.running = false;
                // Unregistered under the lock, so a stream registering now starts a new task that registers anew.
                drop(listener);
                return;
            }
            let mut messages: Vec<(JobId, Bytes)> = Vec::new();
            if skipped > 0 {
                messages.extend(streams.jobs.keys().map(|&job| (job, Bytes::from_static(LAGGED))));
            }
            for tile in &taken {
                if !streams.jobs.contains_key(&tile.job) {
                    continue;
                }
                let list = lists.entry(tile.job).or_default();
                list.push(tile.tile, tile.worker, tile.unix_ms);
                if list.count == MAX_TILES_PER_MESSAGE {
                    messages.push((tile.job, list.take_message(tile.job)));
                }
            }
            for (&job, list) in &mut lists {
                if list.count > 0 {
                    messages.push((job, list.take_message(job)));
                }
            }
            // Lists of jobs whose streams all closed are not kept.
            lists.retain(|job, _| streams.jobs.contains_key(job));
            for (job, message) in messages {
                if let Some(senders) = streams.jobs.get_mut(&job) {
                    // A stream whose channel is full is cut off (its sender dropped): the farm never waits.
                    senders.retain(|sender| sender.try_send(message.clone()).is_ok());
                }
            }
        }
    }

    /// The streams; a panic while they were held left nothing half-done worth refusing the lock for.
    fn lock(&self) -> std::sync::MutexGuard<'_, Streams> {
        self.streams.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// The tiles of one `tiles` message, written as JSON as they are taken, once for every stream of the job: a
/// `serde_json::Value` per tile (an array of three numbers, allocated, serialised, freed) took 10% of a busy
/// coordinator's CPU when each of 10 streams wrote its own, and `write!` with the `f64`'s shortest form still
/// 8% (`perf record` under `farm_capacity --web-clients 10`), so the digits are written by hand and `unix_ms`
/// with three decimals (microseconds, finer than any latency the page or the benchmark reads from it).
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

    /// The whole `tiles` message, framed as a server-sent event: `event: tiles`, then as data
    /// `{"job":ID,"tiles":[...]}` (the numbers `serde_json` wrote before, `unix_ms` to the microsecond); the
    /// list is emptied for the next.
    fn take_message(&mut self, job: JobId) -> Bytes {
        let mut message = Vec::with_capacity(self.json.len() + 64);
        message.extend_from_slice(b"event: tiles\ndata: {\"job\":");
        push_decimal(&mut message, job);
        message.extend_from_slice(b",\"tiles\":[");
        message.extend_from_slice(&self.json);
        message.extend_from_slice(b"]}\n\n");
        self.json.clear();
        self.count = 0;
        Bytes::from(message)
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
        let message = tiles.take_message(12);
        let text = std::str::from_utf8(&message).unwrap_or_else(|error| panic!("{error}"));
        let data =
            "{\"job\":12,\"tiles\":[[7,3,1734400000123.250],[4294967295,18446744073709551615,0.000],[0,1,0.002],\
                    [10,0,0.000]]}";
        assert_eq!(text, format!("event: tiles\ndata: {data}\n\n"));
        let parsed: serde_json::Value = serde_json::from_str(data).unwrap_or_else(|error| panic!("{error}"));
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
        assert_eq!(tiles.count, 0, "taking the message empties the list");
        tiles.push(1, 2, 3.0);
        assert_eq!(&tiles.take_message(5)[..], b"event: tiles\ndata: {\"job\":5,\"tiles\":[[1,2,3.000]]}\n\n");
    }
}
