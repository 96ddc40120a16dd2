//! [`serve`]: the coordinator's Prometheus metrics at `GET /metrics` (`farm-coordinator --metrics ADDR`), in
//! the text exposition format (version 0.0.4): jobs by state, tiles, leases, workers, scenes, rays.
//!
//! Written by hand rather than with a metrics crate and an HTTP server crate: the values already live in the
//! farm (atomic counters and the locked state), so a registry would only keep a second copy of each; the
//! format is a `# HELP`, a `# TYPE` and a value line per metric; and a scrape is one GET on a fresh
//! connection, which a small reader of the request head answers (8 KiB, 5 s, then `Connection: close`)
//! without the surface of a general HTTP server.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use crate::farm::Farm;
use crate::stats::FarmCounters;

/// The longest request head a scrape may send.
const MAX_REQUEST: usize = 8 * 1024;
/// How long a scraper may take to send its request.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(5);
/// The window of `tilefarm_rays_per_second`: long enough to smooth over the batches results come in, short
/// enough to show a stall within a scrape or two.
const RATE_WINDOW: Duration = Duration::from_secs(10);
/// How often the ray counter is sampled for the rate.
const RATE_SAMPLE: Duration = Duration::from_secs(1);

/// Serves the metrics on `listener` until the task is dropped.
pub async fn serve(farm: Arc<Farm>, listener: TcpListener) {
    let rate = Arc::new(RayRate::default());
    let sampler = tokio::spawn(sample_rays(Arc::clone(&farm), Arc::clone(&rate)));
    let _abort_sampler = AbortOnDrop(sampler);
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(accepted) => accepted,
            Err(error) => {
                // Out of file descriptors and the like: pause rather than spin.
                tracing::warn!(%error, "metrics: accepting a connection failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let (farm, rate) = (Arc::clone(&farm), Arc::clone(&rate));
        tokio::spawn(async move {
            if let Err(error) = answer(stream, &farm, &rate).await {
                tracing::debug!(%peer, %error, "metrics: a scrape failed");
            }
        });
    }
}

/// Aborts the sampler when the server stops.
struct AbortOnDrop(
    /// The sampler task.
    tokio::task::JoinHandle<()>,
);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Reads one request head and answers it: the metrics for `GET /metrics`, 404 for other paths, 405 for other
/// methods, 400 for what is not an HTTP request.
async fn answer(mut stream: TcpStream, farm: &Farm, rate: &RayRate) -> std::io::Result<()> {
    let head = match tokio::time::timeout(REQUEST_TIMEOUT, read_head(&mut stream)).await {
        Ok(head) => head?,
        Err(_) => return Ok(()),
    };
    let request_line = head.lines().next().unwrap_or_default();
    let mut words = request_line.split(' ');
    let (method, target) = (words.next().unwrap_or_default(), words.next().unwrap_or_default());
    let path = target.split('?').next().unwrap_or_default();
    let (status, content_type, body) = match (method, path, words.next()) {
        (_, _, None) => ("400 Bad Request", "text/plain", "not an HTTP request\n".to_owned()),
        ("GET" | "HEAD", "/metrics", Some(_)) => {
            ("200 OK", "text/plain; version=0.0.4; charset=utf-8", render(farm, rate))
        }
        ("GET" | "HEAD", _, Some(_)) => ("404 Not Found", "text/plain", "the metrics are at /metrics\n".to_owned()),
        _ => ("405 Method Not Allowed", "text/plain", "GET /metrics\n".to_owned()),
    };
    let mut response = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    if method != "HEAD" {
        response.push_str(&body);
    }
    stream.write_all(response.as_bytes()).await?;
    stream.shutdown().await
}

/// The request head: bytes up to the blank line (or as many as [`MAX_REQUEST`] allows), as text.
async fn read_head(stream: &mut TcpStream) -> std::io::Result<String> {
    let mut head = Vec::with_capacity(512);
    let mut buffer = [0u8; 1024];
    while !head.windows(4).any(|window| window == b"\r\n\r\n") && head.len() < MAX_REQUEST {
        let read = stream.read(&mut buffer).await?;
        if read == 0 {
            break;
        }
        head.extend_from_slice(&buffer[..read]);
    }
    Ok(String::from_utf8_lossy(&head).into_owned())
}

/// Recent samples of the ray counter, for the rate over [`RATE_WINDOW`].
#[derive(Debug, Default)]
struct RayRate {
    /// (when, rays so far), oldest first, spanning at most the window.
    samples: Mutex<VecDeque<(Instant, u64)>>,
}

impl RayRate {
    /// Records the counter's value now, forgetting samples older than the window.
    fn record(&self, now: Instant, rays: u64) {
        let mut samples = self.samples.lock().unwrap_or_else(PoisonError::into_inner);
        samples.push_back((now, rays));
        while samples.front().is_some_and(|(when, _)| now.duration_since(*when) > RATE_WINDOW) {
            samples.pop_front();
        }
    }

    /// Rays per second between the oldest and the newest sample (0 before there are two).
    fn per_second(&self) -> f64 {
        let samples = self.samples.lock().unwrap_or_else(PoisonError::into_inner);
        match (samples.front(), samples.back()) {
            (Some((first, rays_first)), Some((last, rays_last))) if last > first => {
                rays_last.saturating_sub(*rays_first) as f64 / last.duration_since(*first).as_secs_f64()
            }
            _ => 0.0,
        }
    }
}

/// Samples the ray counter every [`RATE_SAMPLE`].
async fn sample_rays(farm: Arc<Farm>, rate: Arc<RayRate>) {
    let mut ticks = tokio::time::interval(RATE_SAMPLE);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        rate.record(Instant::now(), FarmCounters::read(&farm.counters.rays));
    }
}

/// The exposition text.
fn render(farm: &Farm, rate: &RayRate) -> String {
    let gauges = farm.gauges();
    let mut text = String::with_capacity(4096);
    let mut metric = |name: &str, kind: &str, help: &str, values: &[(&str, f64)]| {
        let _ = writeln!(text, "# HELP {name} {help}\n# TYPE {name} {kind}");
        for (labels, value) in values {
            let _ = writeln!(text, "{name}{labels} {value}");
        }
    };
    let labels: Vec<String> = gauges.jobs.iter().map(|(state, _)| format!("{{state=\"{}\"}}", state.name())).collect();
    let by_state: Vec<(&str, f64)> =
        labels.iter().zip(&gauges.jobs).map(|(labels, (_, count))| (labels.as_str(), *count as f64)).collect();
    metric("tilefarm_jobs", "gauge", "Jobs known to the coordinator, by state.", &by_state);
    let counters = &farm.counters;
    let read = |counter| FarmCounters::read(counter) as f64;
    let totals = [
        ("tilefarm_tiles_done_total", "Tiles accepted (first results).", &counters.tiles_done),
        ("tilefarm_tiles_leased_total", "Leases handed out, first attempts and repeats.", &counters.tiles_leased),
        (
            "tilefarm_leases_expired_total",
            "Leases taken back from silent workers and handed out again.",
            &counters.leases_expired,
        ),
        (
            "tilefarm_leases_released_total",
            "Leases given back unrendered by stopping workers.",
            &counters.leases_released,
        ),
        (
            "tilefarm_results_rejected_total",
            "Tile results refused (not held, wrong size, job gone).",
            &counters.results_rejected,
        ),
        (
            "tilefarm_duplicate_results_total",
            "Results for tiles already done, identical to the stored ones.",
            &counters.duplicate_results,
        ),
        (
            "tilefarm_duplicate_mismatches_total",
            "Results for tiles already done that differed: a broken worker.",
            &counters.duplicate_mismatches,
        ),
        ("tilefarm_scenes_prepared_total", "Scenes loaded and prepared.", &counters.scenes_prepared),
        (
            "tilefarm_scene_cache_hits_total",
            "Submissions whose scene was prepared already.",
            &counters.scene_cache_hits,
        ),
        ("tilefarm_scene_fetches_total", "Prepared-scene downloads by workers.", &counters.scene_fetches),
        (
            "tilefarm_scene_bytes_shipped_total",
            "Bytes of prepared scenes sent to workers.",
            &counters.scene_bytes_shipped,
        ),
        ("tilefarm_rays_total", "Rays traced for the accepted tiles.", &counters.rays),
        (
            "tilefarm_calls_unauthenticated_total",
            "Calls refused for a missing or wrong token.",
            &counters.calls_unauthenticated,
        ),
        (
            "tilefarm_uploads_refused_budget_total",
            "Uploads refused because the uploads in progress held --upload-budget-bytes.",
            &counters.uploads_refused_budget,
        ),
        (
            "tilefarm_uploads_idle_dropped_total",
            "Uploads dropped after sending nothing for --upload-idle-timeout-ms.",
            &counters.uploads_idle_dropped,
        ),
        (
            "tilefarm_leases_aged_out_total",
            "Leases taken back at --max-lease-age-ms from a worker that kept heartbeating.",
            &counters.leases_aged_out,
        ),
        (
            "tilefarm_calls_wrong_session_total",
            "Worker calls refused for naming a worker id without its session.",
            &counters.calls_wrong_session,
        ),
        ("tilefarm_bad_scenes_total", "Jobs failed because a worker found their scene bad.", &counters.bad_scenes),
        (
            "tilefarm_results_held_total",
            "Tile results workers were told to keep and send again because the job store could not be written.",
            &counters.results_held,
        ),
    ];
    for (name, help, counter) in totals {
        metric(name, "counter", help, &[("", read(counter))]);
    }
    let help = "Times the job store became unwritable (disk full, read-only or failing file system).";
    metric("tilefarm_store_outages_total", "counter", help, &[("", farm.store_outages() as f64)]);
    let help = "1 while the job store can be written, 0 during an outage (submissions refused, tiles held back).";
    metric("tilefarm_store_writable", "gauge", help, &[("", if farm.store_outage().is_some() { 0.0 } else { 1.0 })]);
    metric("tilefarm_leases_active", "gauge", "Leases held by workers now.", &[("", gauges.leases as f64)]);
    metric("tilefarm_workers_connected", "gauge", "Workers joined now.", &[("", gauges.workers as f64)]);
    let help = "Rays traced per second over the last 10 s.";
    metric("tilefarm_rays_per_second", "gauge", help, &[("", rate.per_second())]);
    text
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::RayRate;

    #[test]
    fn the_ray_rate_spans_the_window() {
        let rate = RayRate::default();
        let start = Instant::now();
        assert_eq!(rate.per_second(), 0.0);
        rate.record(start, 0);
        rate.record(start + Duration::from_secs(2), 1_000);
        assert_eq!(rate.per_second(), 500.0);
        // Samples older than the window drop out: the rate is that of the last 10 s only.
        rate.record(start + Duration::from_secs(13), 1_000);
        assert_eq!(rate.per_second(), 0.0);
    }
}
