//! Following a job: the coordinator's `Watch` stream shown as a progress bar on stderr (tiles done, workers
//! active, time left), drawn only when stderr is a terminal.

use std::time::Duration;

use anyhow::bail;
use farm_proto::pb::{JobState, JobStatus, WatchRequest};
use indicatif::{ProgressBar, ProgressStyle};

use super::connect::{status_error, Client};
use super::job_ref::JobRef;

/// Follows `job` until it finishes; returns its last status.
pub async fn follow(client: &mut Client, job: JobRef) -> anyhow::Result<JobStatus> {
    let request = WatchRequest { job_id: job.id, coordinator_instance: job.instance };
    let mut stream = client.watch(request).await.map_err(status_error)?.into_inner();
    let bar = ProgressBar::hidden();
    bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} tiles, {msg}, {elapsed} elapsed, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(Duration::from_millis(200));
    let mut last = None;
    while let Some(status) = stream.message().await.map_err(status_error)? {
        bar.set_length(u64::from(status.tiles_total));
        bar.set_position(u64::from(status.tiles_done));
        let workers = match status.workers_active {
            1 => "1 worker".to_owned(),
            n => format!("{n} workers"),
        };
        bar.set_message(match status.state() {
            JobState::Queued => format!("queued, {workers}"),
            JobState::Encoding => "encoding the image".to_owned(),
            _ => workers,
        });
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

/// An error for a job that finished without an image, or `Ok` for a done one.
pub fn require_done(status: &JobStatus) -> anyhow::Result<()> {
    match status.state() {
        JobState::Done => Ok(()),
        JobState::Failed => bail!("job {} failed: {}", status.job_id, status.error),
        JobState::Cancelled => bail!("job {} was cancelled", status.job_id),
        other => bail!("job {} ended the watch in state {}", status.job_id, other.as_str_name()),
    }
}
