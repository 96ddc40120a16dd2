//! A [`Job`] as the wire's [`JobStatus`].

use farm_proto::pb::{JobState as WireState, JobStatus};

use crate::jobs::{Job, JobState};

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

/// The job's status, with `workers_active` workers holding its leases.
pub fn job_status(job: &Job, workers_active: usize) -> JobStatus {
    let settings = &job.request.settings;
    let running_s = match (job.started, job.finished) {
        (Some(started), Some(finished)) => finished.saturating_duration_since(started).as_secs_f64(),
        (Some(started), None) => started.elapsed().as_secs_f64(),
        _ => 0.0,
    };
    let render_s = match (job.started, job.rendered) {
        (Some(started), Some(rendered)) => rendered.saturating_duration_since(started).as_secs_f64(),
        _ => running_s,
    };
    JobStatus {
        job_id: job.id,
        state: wire_state(job.state).into(),
        label: job.request.label.clone(),
        width: settings.width,
        height: settings.height,
        spp: settings.spp,
        tile_size: job.request.tile_size,
        priority: job.request.priority,
        tiles_done: job.done,
        tiles_total: job.tile_count(),
        workers_active: workers_active as u32,
        rays: job.rays,
        queued_s: job.submitted.elapsed().as_secs_f64(),
        running_s,
        error: job.error.clone().unwrap_or_default(),
        format: farm_proto::format::to_wire(job.request.format),
        result_bytes: job.result.as_ref().map_or(0, |file| file.len() as u64),
        render_s,
    }
}
