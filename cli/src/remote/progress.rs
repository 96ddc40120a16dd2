//! Following a job: the coordinator's `Watch` stream shown on stderr. At a terminal it is a progress bar
//! (tiles done, workers active, for an adaptive job its rays a pixel, and the time left); otherwise (a log file,
//! a CI job, a pipe) a line every [`PROGRESS_EVERY`], e.g. `farm: job 3: 120/480 tiles, 25%, 2 workers, about
//! 40 s left`, so a long job shows it is moving.
//!
//! The time left is the coordinator's (`JobStatus.eta_s`), predicted from the work left rather than the tiles
//! left: tiles of one job differ in cost by ten times or more, which a bar's own rate of tiles cannot know.

use std::io::IsTerminal;
use std::time::Duration;

use anyhow::bail;
use farm_proto::pb::{JobState, JobStatus, WatchRequest};
use indicatif::{ProgressBar, ProgressStyle};

use super::connect::{status_error, Client};
use super::job_ref::JobRef;
use super::shown;

/// How often a progress line is printed when stderr is not a terminal.
pub const PROGRESS_EVERY: Duration = Duration::from_secs(5);

/// Follows `job` until it finishes; returns its last status.
pub async fn follow(client: &mut Client, job: JobRef) -> anyhow::Result<JobStatus> {
    let request = WatchRequest { job_id: job.id, coordinator_instance: job.instance };
    let mut stream = client.watch(request).await.map_err(status_error)?.into_inner();
    let terminal = std::io::stderr().is_terminal();
    let bar = ProgressBar::hidden();
    if terminal {
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} tiles, {msg}, {elapsed} elapsed")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.enable_steady_tick(Duration::from_millis(200));
    }
    let mut lines = tokio::time::interval_at(tokio::time::Instant::now() + PROGRESS_EVERY, PROGRESS_EVERY);
    let mut last: Option<JobStatus> = None;
    loop {
        let status = tokio::select! {
            message = stream.message() => match message.map_err(status_error)? {
                Some(status) => status,
                None => break,
            },
            _ = lines.tick(), if !terminal => {
                if let Some(status) = &last {
                    eprintln!("farm: {}", progress_line(status));
                }
                continue;
            }
        };
        bar.set_length(u64::from(status.tiles_total));
        bar.set_position(u64::from(status.tiles_done));
        bar.set_message(doing(&status));
        let finished = matches!(status.state(), JobState::Done | JobState::Failed | JobState::Cancelled);
        last = Some(status);
        if finished {
            break;
        }
    }
    bar.finish_and_clear();
    match last {
        Some(status) => Ok(status),
        None => bail!("the coordinator ended the watch of job {} without a status", job.id),
    }
}

/// What the job is doing, in words: queued, the workers on it, or encoding; for an adaptive job the rays a pixel
/// so far, and the coordinator's time left when it has one.
fn doing(status: &JobStatus) -> String {
    let workers = match status.workers_active {
        1 => "1 worker".to_owned(),
        n => format!("{n} workers"),
    };
    let mut doing = match status.state() {
        JobState::Queued => format!("queued, {workers}"),
        JobState::Encoding => return "encoding the image".to_owned(),
        _ => workers,
    };
    if let Some(per_pixel) = shown::rays_per_pixel(status) {
        doing += &format!(", {per_pixel:.2} rays a pixel");
    }
    if let Some(left) = shown::time_left(status) {
        doing += &format!(", {left}");
    }
    doing
}

/// One line of progress, e.g. `job 3: 120/480 tiles, 25%, 2 workers`.
fn progress_line(status: &JobStatus) -> String {
    let percent = u64::from(status.tiles_done) * 100 / u64::from(status.tiles_total.max(1));
    let (id, done, total) = (status.job_id, status.tiles_done, status.tiles_total);
    format!("job {id}: {done}/{total} tiles, {percent}%, {}", doing(status))
}

/// An error for a job that finished without an image, or `Ok` for a done one.
pub fn require_done(status: &JobStatus) -> anyhow::Result<()> {
    match status.state() {
        JobState::Done => Ok(()),
        JobState::Failed => bail!("job {} failed: {}", status.job_id, status.error),
        JobState::Cancelled => bail!(
            "job {} was cancelled; `farm fetch --partial {} -o OUT` writes the tiles it finished",
            status.job_id,
            status.job_id
        ),
        other => bail!("job {} ended the watch in state {}", status.job_id, other.as_str_name()),
    }
}
