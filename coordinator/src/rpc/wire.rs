//! The farm's types as the wire's, and back: the one place the two meet (`proto/farm.proto` says what each
//! field means).

use farm_proto::format::to_wire;
use farm_proto::pb::{
    worker_event, CompleteResponse, FarmStats, JobInfo, JobRevoked, JobState as WireState, JobStatus, LeaseRef,
    LeaseResponse, ListJobsResponse, SubmitResponse, TileLease, TileResult, WorkAvailable, WorkerEvent, WorkerStatus,
};
use prost::Message;
use tonic::Status;

use crate::cost::Reported;
use crate::farm::dispatch::{Completed, Grant, TileReport};
use crate::farm::leases::LeaseId;
use crate::farm::submit::Submitted;
use crate::farm::workers::Notice;
use crate::farm::Listing;
use crate::ids::JobState;
use crate::jobs::JobSummary;
use crate::stats::FarmCounters;
use crate::store::outage::RETRY_INTERVAL;

/// The wire's name for a job state.
pub fn wire_state(state: JobState) -> WireState {
    match state {
        JobState::Queued => WireState::Queued,
        JobState::Running => WireState::Running,
        JobState::Encoding => WireState::Encoding,
        JobState::Done => WireState::Done,
        JobState::Failed => WireState::Failed,
        JobState::Cancelled => WireState::Cancelled,
    }
}

/// A job's status.
pub fn job_status(job: JobSummary) -> JobStatus {
    JobStatus {
        job_id: job.id,
        state: wire_state(job.state).into(),
        label: job.label,
        width: job.settings.map_or(0, |settings| settings.width),
        height: job.settings.map_or(0, |settings| settings.height),
        spp: job.settings.map_or(0, |settings| settings.spp),
        sampling: job.settings.map_or(0, |settings| farm_proto::sampling::to_wire(settings.sampling.kind())),
        sampling_label: job.settings.map_or_else(String::new, |settings| settings.sampling_label()),
        primary_rays: job.cost.primary_rays,
        pixels_done: job.cost.pixels,
        levels: job.cost.levels.counts().to_vec(),
        eta_s: job.eta_s.unwrap_or(0.0),
        tile_size: job.tile_size,
        priority: job.priority,
        tiles_done: job.tiles_done,
        tiles_total: job.tiles_total,
        workers_active: job.workers_active as u32,
        rays: job.cost.rays,
        queued_s: job.queued_s,
        running_s: job.running_s,
        error: job.error.unwrap_or_default(),
        format: to_wire(job.format),
        result_bytes: job.result_bytes,
        render_s: job.render_s,
        submitter: job.submitter,
        paused: job.paused,
    }
}

/// The answer to a submission.
pub fn submit_response(submitted: Submitted) -> SubmitResponse {
    SubmitResponse {
        job_id: submitted.id,
        status: Some(job_status(submitted.summary)),
        warnings: submitted.warnings,
        scene_cached: submitted.scene_cached,
        coordinator_instance: submitted.instance,
    }
}

/// A page of jobs, every worker and the counters, for `farm jobs`; the page is cut short before its job statuses
/// pass `job_bytes` encoded (but holds at least one), so the answer always fits in a message.
pub fn listing(listing: Listing, counters: &FarmCounters, job_bytes: usize) -> ListJobsResponse {
    let mut jobs = Vec::new();
    let mut bytes = 0;
    let mut cut = false;
    for summary in listing.jobs {
        let status = job_status(summary);
        // The field's tag and length prefix come on top of the message.
        let size = status.encoded_len() + 16;
        if !jobs.is_empty() && bytes + size > job_bytes {
            cut = true;
            break;
        }
        bytes += size;
        jobs.push(status);
    }
    let next_after_job_id = if cut || listing.more { jobs.last().map_or(0, |last: &JobStatus| last.job_id) } else { 0 };
    let workers: Vec<WorkerStatus> = listing
        .workers
        .into_iter()
        .map(|worker| WorkerStatus {
            worker_id: worker.id,
            name: worker.name,
            threads: worker.threads,
            leases: worker.leases as u32,
            tiles_done: worker.tiles_done,
        })
        .collect();
    ListJobsResponse {
        jobs,
        stats: Some(FarmStats {
            store_outages: listing.store_outages,
            store_unwritable: listing.store_unwritable.map(|unwritable| unwritable.to_string()).unwrap_or_default(),
            ..farm_stats(counters, workers.len())
        }),
        workers,
        coordinator_instance: listing.instance,
        jobs_survive_restart: listing.durable,
        next_after_job_id,
    }
}

/// The counters, with the number of workers joined now.
fn farm_stats(counters: &FarmCounters, workers: usize) -> FarmStats {
    let read = FarmCounters::read;
    FarmStats {
        workers: workers as u32,
        scenes_prepared: read(&counters.scenes_prepared),
        scene_cache_hits: read(&counters.scene_cache_hits),
        scene_fetches: read(&counters.scene_fetches),
        scene_bytes_shipped: read(&counters.scene_bytes_shipped),
        tiles_done: read(&counters.tiles_done),
        leases_expired: read(&counters.leases_expired),
        duplicate_results: read(&counters.duplicate_results),
        duplicate_mismatches: read(&counters.duplicate_mismatches),
        results_rejected: read(&counters.results_rejected),
        late_results: read(&counters.late_results),
        tile_failures: read(&counters.tile_failures),
        uploads_refused_budget: read(&counters.uploads_refused_budget),
        uploads_idle_dropped: read(&counters.uploads_idle_dropped),
        leases_aged_out: read(&counters.leases_aged_out),
        calls_wrong_session: read(&counters.calls_wrong_session),
        bad_scenes: read(&counters.bad_scenes),
        results_held: read(&counters.results_held),
        // The store's state is the listing's, not a counter's.
        store_outages: 0,
        store_unwritable: String::new(),
    }
}

/// The answer to a `Complete` call: the new leases, or the results held back while the store cannot be
/// written.
pub fn complete_response(completed: Completed) -> CompleteResponse {
    match completed {
        Completed::Taken(grant) => {
            CompleteResponse { next: Some(lease_response(grant)), held_reason: String::new(), retry_after_ms: 0 }
        }
        Completed::Held(unwritable) => CompleteResponse {
            next: Some(LeaseResponse::default()),
            held_reason: unwritable.to_string(),
            retry_after_ms: RETRY_INTERVAL.as_millis() as u32,
        },
    }
}

/// New leases, with their jobs.
pub fn lease_response(grant: Grant) -> LeaseResponse {
    LeaseResponse {
        leases: grant
            .leases
            .into_iter()
            .map(|lease| TileLease {
                job_id: lease.job,
                tile: lease.tile,
                attempt: lease.attempt,
                x: lease.rect.x,
                y: lease.rect.y,
                width: lease.rect.width,
                height: lease.rect.height,
            })
            .collect(),
        jobs: grant
            .jobs
            .into_iter()
            .map(|job| JobInfo {
                job_id: job.job,
                scene_hash: job.scene_hash.to_vec().into(),
                scene_size: job.scene_size,
                settings: job.settings,
                format: to_wire(job.format),
            })
            .collect(),
    }
}

/// A worker's result: its samples, or (with `error` set) why it could not render the tile.
pub fn tile_report(result: TileResult) -> TileReport {
    let lease = LeaseId { job: result.job_id, tile: result.tile, attempt: result.attempt };
    let samples = if result.error.is_empty() { Ok(result.samples) } else { Err(result.error) };
    let cost = Reported { rays: result.rays, primary_rays: result.primary_rays, levels: result.levels };
    TileReport { lease, cost, samples, bad_scene: result.bad_scene }
}

/// A lease as a worker names it.
pub fn lease_id(lease: LeaseRef) -> LeaseId {
    LeaseId { job: lease.job_id, tile: lease.tile, attempt: lease.attempt }
}

/// A lease named back to a worker.
pub fn lease_ref(lease: LeaseId) -> LeaseRef {
    LeaseRef { job_id: lease.job, tile: lease.tile, attempt: lease.attempt }
}

/// A notice as the event a worker's `Join` stream carries; the stopping notice ends the stream with UNAVAILABLE,
/// which sends the worker to reconnect.
pub fn notice_event(notice: Notice) -> Result<WorkerEvent, Status> {
    let event = match notice {
        Notice::WorkAvailable => worker_event::Event::WorkAvailable(WorkAvailable {}),
        Notice::Revoked(job) => worker_event::Event::Revoked(JobRevoked { job_id: job }),
        Notice::Stopping => return Err(Status::unavailable("the coordinator is stopping")),
    };
    Ok(WorkerEvent { event: Some(event) })
}
