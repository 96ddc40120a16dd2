//! The `Farm` gRPC service for clients: submit, watch, fetch, list, cancel.

use std::sync::Arc;
use std::time::Duration;

use farm_proto::pb::farm_server::Farm as FarmApi;
use farm_proto::pb::{
    CancelRequest, CancelResponse, FetchRequest, JobState as WireState, JobStatus, ListJobsRequest, ListJobsResponse,
    ResultChunk, SubmitRequest, SubmitResponse, WatchRequest,
};
use farm_proto::CHUNK_BYTES;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use crate::farm::Farm;
use crate::limits::unfinished_jobs;
use crate::status::wire_state;
use crate::upload::receive;

/// How often a watcher is sent progress while nothing but tile counts changes.
const WATCH_INTERVAL: Duration = Duration::from_millis(250);

/// The service, over the shared farm.
#[derive(Debug, Clone)]
pub struct ClientService {
    /// The coordinator's state.
    farm: Arc<Farm>,
}

impl ClientService {
    /// The service for `farm`.
    pub fn new(farm: Arc<Farm>) -> ClientService {
        ClientService { farm }
    }
}

#[tonic::async_trait]
impl FarmApi for ClientService {
    type WatchStream = ReceiverStream<Result<JobStatus, Status>>;
    type FetchStream = tokio_stream::Iter<std::vec::IntoIter<Result<ResultChunk, Status>>>;

    async fn submit(&self, request: Request<Streaming<SubmitRequest>>) -> Result<Response<SubmitResponse>, Status> {
        let limits = &self.farm.config.limits;
        // A full queue refuses the upload before it is read (and again when the job would be added).
        limits.check_queue(unfinished_jobs(&self.farm.lock()))?;
        let (spec, bundle) = match receive(request.into_inner(), limits).await {
            Ok(upload) => upload,
            Err(error) => {
                tracing::info!(%error, "upload refused");
                return Err(error.into());
            }
        };
        match self.farm.submit(spec, bundle).await {
            Ok(response) => Ok(Response::new(response)),
            Err(error) => {
                tracing::info!(%error, "submission refused");
                Err(error.into())
            }
        }
    }

    async fn watch(&self, request: Request<WatchRequest>) -> Result<Response<Self::WatchStream>, Status> {
        let id = request.into_inner().job_id;
        let first = self.farm.status(id)?;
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
                    Ok(status) => status,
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
        let (file, format) = self.farm.result(request.into_inner().job_id)?;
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

    async fn list_jobs(&self, _request: Request<ListJobsRequest>) -> Result<Response<ListJobsResponse>, Status> {
        Ok(Response::new(self.farm.list()))
    }

    async fn cancel(&self, request: Request<CancelRequest>) -> Result<Response<CancelResponse>, Status> {
        let state = self.farm.cancel(request.into_inner().job_id)?;
        Ok(Response::new(CancelResponse { state: wire_state(state).into() }))
    }
}

/// Whether a status is final.
fn is_finished(status: &JobStatus) -> bool {
    matches!(status.state(), WireState::Done | WireState::Failed | WireState::Cancelled)
}
