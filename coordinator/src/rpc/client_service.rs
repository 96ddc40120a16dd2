//! The `Farm` gRPC service for clients: submit, watch, fetch, list, cancel, delete, and the controls of a
//! running job (priority, pause, resume).

use std::sync::Arc;
use std::time::Duration;

use farm_proto::pb::farm_server::Farm as FarmApi;
use farm_proto::pb::{
    CancelRequest, CancelResponse, DeleteJobRequest, DeleteJobResponse, FetchRequest, JobControlResponse,
    JobState as WireState, JobStatus, ListJobsRequest, ListJobsResponse, PauseRequest, ResultChunk, ResumeRequest,
    SetPriorityRequest, SubmitRequest, SubmitResponse, WatchRequest,
};
use farm_proto::CHUNK_BYTES;
use prost::Message;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use super::upload::{receive, UploadBudget};
use super::wire::{job_status, listing, submit_response, wire_state};
use crate::farm::submit::Submitted;
use crate::farm::Farm;
use crate::limits::Limits;

/// How often a watcher is sent progress while nothing but tile counts changes.
const WATCH_INTERVAL: Duration = Duration::from_millis(250);

/// The service, over the shared farm.
#[derive(Debug, Clone)]
pub struct ClientService {
    /// The coordinator's state.
    farm: Arc<Farm>,
    /// What the uploads in progress hold, shared by every `Submit` call.
    uploads: Arc<UploadBudget>,
}

impl ClientService {
    /// The service for `farm`.
    pub fn new(farm: Arc<Farm>) -> ClientService {
        let uploads = UploadBudget::new(farm.config.limits.upload_budget_bytes);
        ClientService { farm, uploads }
    }
}

#[tonic::async_trait]
impl FarmApi for ClientService {
    type WatchStream = ReceiverStream<Result<JobStatus, Status>>;
    type FetchStream = tokio_stream::Iter<std::vec::IntoIter<Result<ResultChunk, Status>>>;

    async fn submit(&self, request: Request<Streaming<SubmitRequest>>) -> Result<Response<SubmitResponse>, Status> {
        // A full queue refuses the upload before it is read; the place taken is the job's once it is queued.
        let admission = self.farm.admit()?;
        let upload = receive(request.into_inner(), &self.farm.config.limits, &self.uploads, &self.farm.counters);
        let (order, bundle) = match upload.await {
            Ok(upload) => upload,
            Err(error) => {
                tracing::info!(%error, "upload refused");
                return Err(error.into());
            }
        };
        let limits = self.farm.config.limits;
        // The reply is made, and its size checked, before the job is queued.
        let reply = |submitted: &Submitted| {
            let response = submit_response(submitted.clone());
            limits.check_reply(response.encoded_len())?;
            Ok(response)
        };
        match self.farm.submit(admission, order, bundle, reply).await {
            Ok(response) => Ok(Response::new(response)),
            Err(error) => {
                tracing::info!(%error, "submission refused");
                Err(error.into())
            }
        }
    }

    async fn watch(&self, request: Request<WatchRequest>) -> Result<Response<Self::WatchStream>, Status> {
        let request = request.into_inner();
        let id = request.job_id;
        self.farm.check_instance(id, request.coordinator_instance)?;
        let first = job_status(self.farm.status(id)?);
        let (sender, receiver) = mpsc::channel(4);
        let farm = Arc::clone(&self.farm);
        tokio::spawn(async move {
            let mut status = first;
            loop {
                let finished = is_finished(&status);
                if sender.send(Ok(status)).await.is_err() || finished {
                    return;
                }
                farm.wait_for_change(WATCH_INTERVAL).await;
                status = match farm.status(id) {
                    Ok(summary) => job_status(summary),
                    Err(error) => {
                        let _ = sender.send(Err(error.into())).await;
                        return;
                    }
                };
            }
        });
        Ok(Response::new(ReceiverStream::new(receiver)))
    }

    async fn fetch(&self, request: Request<FetchRequest>) -> Result<Response<Self::FetchStream>, Status> {
        let request = request.into_inner();
        self.farm.check_instance(request.job_id, request.coordinator_instance)?;
        let (file, format) = if request.partial {
            self.farm.partial_result(request.job_id).await?
        } else {
            self.farm.result(request.job_id)?
        };
        let total_size = file.len() as u64;
        let chunks: Vec<Result<ResultChunk, Status>> = (0..file.len().max(1))
            .step_by(CHUNK_BYTES)
            .map(|offset| {
                let end = (offset + CHUNK_BYTES).min(file.len());
                Ok(ResultChunk {
                    total_size,
                    format: farm_proto::format::to_wire(format),
                    offset: offset as u64,
                    data: file.slice(offset.min(end)..end),
                })
            })
            .collect();
        Ok(Response::new(tokio_stream::iter(chunks)))
    }

    async fn list_jobs(&self, request: Request<ListJobsRequest>) -> Result<Response<ListJobsResponse>, Status> {
        let request = request.into_inner();
        let max_jobs = match request.max_jobs as usize {
            0 => Limits::LIST_PAGE_JOBS,
            asked => asked.min(Limits::LIST_PAGE_JOBS),
        };
        let page = self.farm.list(request.after_job_id, max_jobs);
        // Half the message for the jobs leaves the rest for the workers and the counters.
        let job_bytes = self.farm.config.limits.max_message_bytes / 2;
        Ok(Response::new(listing(page, &self.farm.counters, job_bytes)))
    }

    async fn cancel(&self, request: Request<CancelRequest>) -> Result<Response<CancelResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_instance(request.job_id, request.coordinator_instance)?;
        let state = self.farm.cancel(request.job_id)?;
        Ok(Response::new(CancelResponse { state: wire_state(state).into() }))
    }

    async fn delete_job(&self, request: Request<DeleteJobRequest>) -> Result<Response<DeleteJobResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_instance(request.job_id, request.coordinator_instance)?;
        let state = self.farm.delete(request.job_id).await?;
        Ok(Response::new(DeleteJobResponse { state: wire_state(state).into() }))
    }

    async fn set_priority(&self, request: Request<SetPriorityRequest>) -> Result<Response<JobControlResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_instance(request.job_id, request.coordinator_instance)?;
        let summary = self.farm.set_priority(request.job_id, request.priority)?;
        Ok(Response::new(JobControlResponse { status: Some(job_status(summary)) }))
    }

    async fn pause(&self, request: Request<PauseRequest>) -> Result<Response<JobControlResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_instance(request.job_id, request.coordinator_instance)?;
        let summary = self.farm.set_paused(request.job_id, true)?;
        Ok(Response::new(JobControlResponse { status: Some(job_status(summary)) }))
    }

    async fn resume(&self, request: Request<ResumeRequest>) -> Result<Response<JobControlResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_instance(request.job_id, request.coordinator_instance)?;
        let summary = self.farm.set_paused(request.job_id, false)?;
        Ok(Response::new(JobControlResponse { status: Some(job_status(summary)) }))
    }
}

/// Whether a status is final.
fn is_finished(status: &JobStatus) -> bool {
    matches!(status.state(), WireState::Done | WireState::Failed | WireState::Cancelled)
}
