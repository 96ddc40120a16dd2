//! The `Worker` gRPC service: the wire side of [`dispatch`](crate::farm::dispatch) and of scene downloads.

use std::pin::Pin;
use std::sync::Arc;

use farm_proto::blob::{parse_hash, short_hex};
use farm_proto::pb::worker_server::Worker;
use farm_proto::pb::{
    worker_event, CompleteRequest, CompleteResponse, FetchSceneRequest, HeartbeatRequest, HeartbeatResponse,
    JoinRequest, LeaseRequest, LeaseResponse, SceneChunk, Welcome, WorkerEvent,
};
use farm_proto::version::{join_refusal, RENDERER_VERSION};
use farm_proto::CHUNK_BYTES;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status};

use super::wire::{complete_response, lease_id, lease_ref, lease_response, notice_event, tile_report};
use crate::error::FarmError;
use crate::farm::Farm;
use crate::stats::FarmCounters;

/// How many events may wait for a worker to read them; more mean it is not reading, and notices are dropped.
const EVENT_BUFFER: usize = 64;

/// The service, over the shared farm.
#[derive(Debug, Clone)]
pub struct WorkerService {
    /// The coordinator's state.
    farm: Arc<Farm>,
}

impl WorkerService {
    /// The service for `farm`.
    pub fn new(farm: Arc<Farm>) -> WorkerService {
        WorkerService { farm }
    }
}

#[tonic::async_trait]
impl Worker for WorkerService {
    type JoinStream = Pin<Box<dyn Stream<Item = Result<WorkerEvent, Status>> + Send>>;
    type FetchSceneStream = ReceiverStream<Result<SceneChunk, Status>>;

    async fn join(&self, request: Request<JoinRequest>) -> Result<Response<Self::JoinStream>, Status> {
        // Where the worker connects from, for the monitor ("" when the transport does not say).
        let address = request.remote_addr().map(|address| address.to_string()).unwrap_or_default();
        let join = request.into_inner();
        if let Some(reason) = join_refusal(&join.renderer_version, join.blob_format) {
            tracing::warn!(worker = %join.name, %reason, "worker refused");
            return Err(FarmError::Refused(reason).into());
        }
        let (events, receiver) = mpsc::channel(EVENT_BUFFER);
        let resumed = (join.resume_worker_id != 0)
            .then(|| {
                let (name, threads) = (join.name.clone(), join.threads);
                let address = address.clone();
                self.farm.rejoin(join.resume_worker_id, &join.resume_session, name, address, threads, events.clone())
            })
            .flatten();
        let id = resumed.unwrap_or_else(|| self.farm.join(join.name, address, join.threads, events.clone()));
        let config = &self.farm.config;
        let welcome = Welcome {
            worker_id: id,
            session: self.farm.session(id),
            lease_timeout_ms: config.lease_timeout.as_millis().try_into().unwrap_or(u32::MAX),
            heartbeat_interval_ms: config.heartbeat_interval.as_millis().try_into().unwrap_or(u32::MAX),
            coordinator_version: RENDERER_VERSION.to_owned(),
            coordinator_instance: self.farm.instance(),
        };
        let welcome = WorkerEvent { event: Some(worker_event::Event::Welcome(welcome)) };
        // The stream lives as long as the worker's connection: when the worker goes, its leases go back at once.
        let farm = Arc::clone(&self.farm);
        tokio::spawn(async move {
            events.closed().await;
            farm.disconnected(id, &events);
        });
        let notices = ReceiverStream::new(receiver).map(notice_event);
        Ok(Response::new(Box::pin(tokio_stream::once(Ok(welcome)).chain(notices))))
    }

    async fn fetch_scene(
        &self,
        request: Request<FetchSceneRequest>,
    ) -> Result<Response<Self::FetchSceneStream>, Status> {
        let request = request.into_inner();
        let hash =
            parse_hash(&request.scene_hash).ok_or_else(|| Status::invalid_argument("a scene hash has 32 bytes"))?;
        let blob = self
            .farm
            .blob(&hash)
            .ok_or_else(|| Status::not_found(format!("no scene {} on this coordinator", short_hex(&hash))))?;
        let bytes = blob.bytes().clone();
        let total = bytes.len() as u64;
        if request.offset > total {
            return Err(Status::out_of_range(format!("offset {} is past the scene's {total} bytes", request.offset)));
        }
        tracing::info!(worker = request.worker_id, scene = %short_hex(&hash), bytes = total, offset = request.offset, "scene download");
        let (sender, receiver) = mpsc::channel(4);
        let farm = Arc::clone(&self.farm);
        tokio::spawn(async move {
            let mut offset = request.offset as usize;
            while offset < bytes.len() {
                let end = (offset + CHUNK_BYTES).min(bytes.len());
                let chunk = SceneChunk { total_size: total, offset: offset as u64, data: bytes.slice(offset..end) };
                if sender.send(Ok(chunk)).await.is_err() {
                    return;
                }
                farm.counters
                    .scene_bytes_shipped
                    .fetch_add((end - offset) as u64, std::sync::atomic::Ordering::Relaxed);
                offset = end;
            }
            FarmCounters::bump(&farm.counters.scene_fetches);
        });
        Ok(Response::new(ReceiverStream::new(receiver)))
    }

    async fn lease(&self, request: Request<LeaseRequest>) -> Result<Response<LeaseResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_session(request.worker_id, &request.session)?;
        Ok(Response::new(lease_response(self.farm.lease(request.worker_id, request.want)?)))
    }

    async fn complete(&self, request: Request<CompleteRequest>) -> Result<Response<CompleteResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_session(request.worker_id, &request.session)?;
        if !request.released.is_empty() {
            self.farm.release(request.worker_id, request.released.into_iter().map(lease_id).collect())?;
        }
        let results = request.results.into_iter().map(tile_report).collect();
        let completed = self.farm.complete(request.worker_id, results, request.want).await?;
        Ok(Response::new(complete_response(completed)))
    }

    async fn heartbeat(&self, request: Request<HeartbeatRequest>) -> Result<Response<HeartbeatResponse>, Status> {
        let request = request.into_inner();
        self.farm.check_session(request.worker_id, &request.session)?;
        let held = request.held.into_iter().map(lease_id).collect();
        let lost = self.farm.heartbeat(request.worker_id, held)?;
        Ok(Response::new(HeartbeatResponse { lost: lost.into_iter().map(lease_ref).collect() }))
    }
}
