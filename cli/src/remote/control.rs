//! `farm priority`, `farm pause` and `farm resume`: a queued or running job's controls, the same calls the web
//! monitor's buttons make.

use farm_proto::dial::Dial;
use farm_proto::pb::{JobControlResponse, JobStatus, PauseRequest, ResumeRequest, SetPriorityRequest};

use super::connect::{connect, status_error};
use super::job_ref::JobRef;

/// Sets a job's priority; returns its status afterwards.
pub async fn set_priority(coordinator: &Dial, job: JobRef, priority: i32) -> anyhow::Result<JobStatus> {
    let mut client = connect(coordinator).await?;
    let request = SetPriorityRequest { job_id: job.id, coordinator_instance: job.instance, priority };
    status(client.set_priority(request).await.map_err(status_error)?.into_inner())
}

/// Pauses a job; returns its status afterwards.
pub async fn pause(coordinator: &Dial, job: JobRef) -> anyhow::Result<JobStatus> {
    let mut client = connect(coordinator).await?;
    let request = PauseRequest { job_id: job.id, coordinator_instance: job.instance };
    status(client.pause(request).await.map_err(status_error)?.into_inner())
}

/// Resumes a paused job; returns its status afterwards.
pub async fn resume(coordinator: &Dial, job: JobRef) -> anyhow::Result<JobStatus> {
    let mut client = connect(coordinator).await?;
    let request = ResumeRequest { job_id: job.id, coordinator_instance: job.instance };
    status(client.resume(request).await.map_err(status_error)?.into_inner())
}

/// The status in a control's answer (a coordinator always sends one).
fn status(response: JobControlResponse) -> anyhow::Result<JobStatus> {
    response.status.ok_or_else(|| anyhow::anyhow!("the coordinator answered without the job's status"))
}
