//! `farm jobs`, `farm watch`, `farm cancel` and `farm delete`.

use farm_proto::dial::Dial;
use farm_proto::pb::{CancelRequest, DeleteJobRequest, JobState, JobStatus, ListJobsRequest, ListJobsResponse};

use super::connect::{connect, status_error};
use super::job_ref::JobRef;
use super::progress::follow;
use super::shown;

/// The coordinator's jobs, every page of them, with the workers and counters of the last page.
pub async fn list(coordinator: &Dial) -> anyhow::Result<ListJobsResponse> {
    let mut client = connect(coordinator).await?;
    let mut jobs = Vec::new();
    let mut after_job_id = 0;
    loop {
        let request = ListJobsRequest { after_job_id, max_jobs: 0 };
        let mut page = client.list_jobs(request).await.map_err(status_error)?.into_inner();
        jobs.append(&mut page.jobs);
        // A page that does not move on would loop forever: only a later id continues.
        if page.next_after_job_id <= after_job_id {
            page.jobs = jobs;
            return Ok(page);
        }
        after_job_id = page.next_after_job_id;
    }
}

/// The listing as `farm jobs` prints it: a table (under an adaptive or running job, a line with its sampling,
/// where its rays went and its time left), then the counters on one line.
pub fn format_listing(listing: &ListJobsResponse) -> String {
    let mut text = format!(
        "coordinator instance {:016x}: jobs {}\n",
        listing.coordinator_instance,
        if listing.jobs_survive_restart {
            "survive a restart (--data-dir)"
        } else {
            "are lost on a restart (no --data-dir)"
        }
    );
    text += &format!(
        "{:>5}  {:<10} {:>15} {:>8} {:>12} {:<10} {:>8}  {}\n",
        "ID", "STATE", "TILES", "WORKERS", "SIZE", "SAMPLING", "PRIORITY", "SCENE"
    );
    for job in &listing.jobs {
        text.push_str(&format!(
            "{:>5}  {:<10} {:>15} {:>8} {:>12} {:<10} {:>8}  {}{}\n",
            job.job_id,
            if job.paused && matches!(job.state(), JobState::Queued | JobState::Running) {
                "paused"
            } else {
                state_name(job.state())
            },
            format!("{}/{}", job.tiles_done, job.tiles_total),
            job.workers_active,
            format!("{}x{}", job.width, job.height),
            if shown::is_adaptive(job) { "adaptive".to_owned() } else { format!("spp {}", job.spp) },
            job.priority,
            job.label,
            if job.error.is_empty() { String::new() } else { format!(" ({})", job.error) },
        ));
        // The knobs, where the rays went and the time left do not fit a column: a line of their own, indented
        // under the job, that no table reader takes for a job.
        let time_left = shown::time_left(job);
        if shown::is_adaptive(job) || time_left.is_some() {
            let left = time_left.map_or_else(String::new, |left| format!("; {left}"));
            text.push_str(&format!("{:>7}{}{left}\n", "", shown::sampling_and_rays(job)));
        }
    }
    for worker in &listing.workers {
        text.push_str(&format!(
            "worker {} {}: {} threads, {} leases held, {} tiles done\n",
            worker.worker_id, worker.name, worker.threads, worker.leases, worker.tiles_done
        ));
    }
    if let Some(stats) = &listing.stats {
        text.push_str(&format!(
            "workers {}, scenes prepared {} (cache hits {}), scene downloads {} ({} bytes shipped), tiles done {}, \
             leases expired {}, duplicate results {} (mismatches {}), results rejected {}\n",
            stats.workers,
            stats.scenes_prepared,
            stats.scene_cache_hits,
            stats.scene_fetches,
            stats.scene_bytes_shipped,
            stats.tiles_done,
            stats.leases_expired,
            stats.duplicate_results,
            stats.duplicate_mismatches,
            stats.results_rejected,
        ));
        if !stats.store_unwritable.is_empty() {
            text.push_str(&format!("warning: {}\n", stats.store_unwritable));
        }
    }
    text
}

/// Follows a job until it finishes, with a progress bar; returns its last status.
pub async fn watch(coordinator: &Dial, job: JobRef) -> anyhow::Result<JobStatus> {
    let mut client = connect(coordinator).await?;
    follow(&mut client, job).await
}

/// Cancels a job; returns its state afterwards.
pub async fn cancel(coordinator: &Dial, job: JobRef) -> anyhow::Result<JobState> {
    let mut client = connect(coordinator).await?;
    let request = CancelRequest { job_id: job.id, coordinator_instance: job.instance };
    let response = client.cancel(request).await.map_err(status_error)?.into_inner();
    Ok(response.state())
}

/// Deletes a finished job; returns the state it had finished in.
pub async fn delete(coordinator: &Dial, job: JobRef) -> anyhow::Result<JobState> {
    let mut client = connect(coordinator).await?;
    let request = DeleteJobRequest { job_id: job.id, coordinator_instance: job.instance };
    let response = client.delete_job(request).await.map_err(status_error)?.into_inner();
    Ok(response.state())
}

/// A state as `farm jobs` shows it.
pub fn state_name(state: JobState) -> &'static str {
    match state {
        JobState::Unspecified => "unknown",
        JobState::Queued => "queued",
        JobState::Running => "running",
        JobState::Encoding => "encoding",
        JobState::Done => "done",
        JobState::Failed => "failed",
        JobState::Cancelled => "cancelled",
    }
}
