//! [`History`]: what the monitor plots and rates, sampled once a second off the farm's counters rather than
//! recorded per tile, so the farm's hot path pays nothing for it: each job's tiles and rays over its life (the
//! throughput plot), each worker's over the last minute (its tiles and Mrays/s).
//!
//! Bounded: a job keeps at most [`MAX_POINTS`] samples (when full, every other one is dropped and the spacing
//! doubles, so the whole life stays in view), and only jobs the farm still has are kept; a worker keeps the
//! samples of the last [`WINDOW`].

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use crate::farm::Farm;
use crate::ids::{JobId, WorkerId};

/// The most samples kept per job.
pub const MAX_POINTS: usize = 512;
/// The window of a worker's rates.
pub const WINDOW: Duration = Duration::from_secs(60);
/// How often the counters are sampled.
const PERIOD: Duration = Duration::from_secs(1);

/// One sample of a job's counters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Seconds since the sampler started.
    pub at_s: f64,
    /// Tiles done so far.
    pub tiles: u32,
    /// Rays traced so far.
    pub rays: u64,
}

/// A job's samples, and the spacing they are taken at now.
#[derive(Debug, Default)]
struct JobTrace {
    /// The samples, oldest first.
    points: Vec<Point>,
    /// Samples are kept every `stride` periods (doubled each time the trace fills).
    stride: u32,
    /// Periods since the last kept sample.
    skipped: u32,
    /// Whether the job finished (its last sample is taken).
    finished: bool,
}

/// The samples, shared between the sampler and the handlers.
#[derive(Debug, Default)]
struct Traces {
    /// Each job's.
    jobs: HashMap<JobId, JobTrace>,
    /// Each joined worker's (when, tiles, rays), the last [`WINDOW`] of them.
    workers: HashMap<WorkerId, VecDeque<(Instant, u64, u64)>>,
}

/// The sampler's results, and the task taking them.
#[derive(Debug)]
pub struct History {
    /// The samples.
    traces: Mutex<Traces>,
    /// When sampling began: the zero of [`Point::at_s`].
    started: Instant,
    /// The sampler, stopped when the history is dropped.
    task: Mutex<Option<tokio::task::JoinHandle<()>>>,
}

impl Drop for History {
    fn drop(&mut self) {
        if let Some(task) = self.task.lock().unwrap_or_else(PoisonError::into_inner).take() {
            task.abort();
        }
    }
}

/// A worker's work over the last [`WINDOW`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rates {
    /// Tiles it returned in the window.
    pub tiles: u64,
    /// Its millions of rays per second over the window (over the time it has been sampled, if shorter).
    pub mrays_per_s: f64,
}

impl History {
    /// Starts sampling `farm` once a second.
    pub fn start(farm: Arc<Farm>) -> Arc<History> {
        let history = Arc::new(History {
            traces: Mutex::new(Traces::default()),
            started: Instant::now(),
            task: Mutex::new(None),
        });
        // The task holds the history weakly, so dropping the server's handle ends both.
        let weak = Arc::downgrade(&history);
        let task = tokio::spawn(async move {
            let mut ticks = tokio::time::interval(PERIOD);
            ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                ticks.tick().await;
                let Some(history) = weak.upgrade() else { return };
                history.sample(&farm);
            }
        });
        *history.task.lock().unwrap_or_else(PoisonError::into_inner) = Some(task);
        history
    }

    /// Takes one sample of every job and worker.
    fn sample(&self, farm: &Farm) {
        let (progress, workers) = (farm.progress(), farm.worker_counts());
        let (now, at_s) = (Instant::now(), self.started.elapsed().as_secs_f64());
        let mut traces = self.traces.lock().unwrap_or_else(PoisonError::into_inner);
        let alive: std::collections::HashSet<JobId> = progress.iter().map(|(id, ..)| *id).collect();
        traces.jobs.retain(|id, _| alive.contains(id));
        for (id, tiles, rays, finished) in progress {
            let trace = traces.jobs.entry(id).or_insert_with(|| JobTrace { stride: 1, ..JobTrace::default() });
            if trace.finished {
                continue;
            }
            trace.finished = finished;
            trace.skipped += 1;
            if trace.skipped < trace.stride && !finished {
                continue;
            }
            trace.skipped = 0;
            trace.points.push(Point { at_s, tiles, rays });
            if trace.points.len() > MAX_POINTS {
                // Every other sample goes (the first and the latest stay), and samples come half as often.
                let last = trace.points.len() - 1;
                let kept: Vec<Point> = trace
                    .points
                    .iter()
                    .enumerate()
                    .filter(|(index, _)| index % 2 == 0 || *index == last)
                    .map(|(_, point)| *point)
                    .collect();
                trace.points = kept;
                trace.stride = trace.stride.saturating_mul(2);
            }
        }
        let joined: std::collections::HashSet<WorkerId> = workers.iter().map(|(id, ..)| *id).collect();
        traces.workers.retain(|id, _| joined.contains(id));
        for (id, tiles, rays) in workers {
            let samples = traces.workers.entry(id).or_default();
            samples.push_back((now, tiles, rays));
            while samples.front().is_some_and(|(at, ..)| now.saturating_duration_since(*at) > WINDOW) {
                samples.pop_front();
            }
        }
    }

    /// Job `id`'s samples, oldest first.
    pub fn job(&self, id: JobId) -> Vec<Point> {
        let traces = self.traces.lock().unwrap_or_else(PoisonError::into_inner);
        traces.jobs.get(&id).map(|trace| trace.points.clone()).unwrap_or_default()
    }

    /// Worker `id`'s work over the last minute, from its samples.
    pub fn worker(&self, id: WorkerId) -> Rates {
        let traces = self.traces.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(samples) = traces.workers.get(&id) else { return Rates::default() };
        let (Some(first), Some(last)) = (samples.front(), samples.back()) else { return Rates::default() };
        let seconds = last.0.saturating_duration_since(first.0).as_secs_f64();
        let rays = last.2.saturating_sub(first.2) as f64;
        Rates {
            tiles: last.1.saturating_sub(first.1),
            mrays_per_s: if seconds > 0.0 { rays / seconds / 1e6 } else { 0.0 },
        }
    }
}
