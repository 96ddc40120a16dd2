//! [`SceneCache`]: prepared scenes by hash, downloaded from the coordinator the first time a lease needs one,
//! kept for later jobs (least recently used out first), never rebuilt.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

use farm_core::render::PreparedScene;
use farm_proto::blob::{short_hex, BlobError, SceneBlob, SceneHash};
use farm_proto::dial::AuthChannel;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::FetchSceneRequest;

use crate::error::WorkerError;

/// How many times a broken download is resumed before the connection is given up.
const DOWNLOAD_TRIES: usize = 3;

/// Recently used prepared scenes.
#[derive(Debug)]
pub struct SceneCache {
    /// Most recently used last.
    entries: VecDeque<(SceneHash, Arc<PreparedScene>)>,
    /// The most scenes kept; a job in progress holds its own reference, so eviction never pulls a scene from
    /// under a render thread.
    capacity: usize,
}

impl SceneCache {
    /// An empty cache of at most `capacity` scenes (at least one).
    pub fn new(capacity: usize) -> SceneCache {
        SceneCache { entries: VecDeque::new(), capacity: capacity.max(1) }
    }

    /// The scene with this hash, from the cache or downloaded. The outer error is the connection's; the inner
    /// one says the download arrived but does not decode, which the caller reports as the job's failure.
    pub async fn get(
        &mut self,
        client: &mut WorkerClient<AuthChannel>,
        worker_id: u64,
        hash: &SceneHash,
        size: u64,
    ) -> Result<Result<Arc<PreparedScene>, BlobError>, WorkerError> {
        if let Some(position) = self.entries.iter().position(|(cached, _)| cached == hash) {
            if let Some(entry) = self.entries.remove(position) {
                let scene = Arc::clone(&entry.1);
                self.entries.push_back(entry);
                return Ok(Ok(scene));
            }
        }
        let started = Instant::now();
        let bytes = download(client, worker_id, hash, size).await?;
        let downloaded = started.elapsed();
        let expected = *hash;
        let decoding = bytes.len();
        let decoded = tokio::task::spawn_blocking(move || SceneBlob::decode(&bytes, &expected))
            .await
            .map_err(|error| WorkerError::Protocol(format!("the scene decoder stopped: {error}")))?;
        let scene = match decoded {
            Ok(scene) => Arc::new(scene),
            Err(error) => {
                tracing::error!(scene = %short_hex(hash), %error, "the downloaded scene does not decode");
                return Ok(Err(error));
            }
        };
        let ready = started.elapsed();
        let megabytes = decoding as f64 / 1e6;
        tracing::info!(
            scene = %short_hex(hash),
            megabytes,
            download_s = downloaded.as_secs_f64(),
            download_mb_per_s = megabytes / downloaded.as_secs_f64().max(1e-9),
            decode_s = (ready - downloaded).as_secs_f64(),
            ready_s = ready.as_secs_f64(),
            triangles = scene.scene().triangles.len(),
            "scene ready"
        );
        self.entries.push_back((*hash, Arc::clone(&scene)));
        while self.entries.len() > self.capacity {
            self.entries.pop_front();
        }
        Ok(Ok(scene))
    }
}

/// Downloads a blob in chunks, resuming where a broken stream stopped.
async fn download(
    client: &mut WorkerClient<AuthChannel>,
    worker_id: u64,
    hash: &SceneHash,
    size: u64,
) -> Result<Vec<u8>, WorkerError> {
    // The size is only a hint for the first allocation; the chunks' own total is what counts.
    let mut bytes = Vec::with_capacity(usize::try_from(size.min(1 << 32)).unwrap_or(0));
    let mut tries = 0;
    loop {
        tries += 1;
        let request = FetchSceneRequest { worker_id, scene_hash: hash.to_vec().into(), offset: bytes.len() as u64 };
        let outcome: Result<Result<Option<u64>, String>, tonic::Status> = async {
            let mut stream = client.fetch_scene(request).await?.into_inner();
            let mut total = None;
            while let Some(chunk) = stream.message().await? {
                if chunk.offset != bytes.len() as u64 {
                    return Ok(Err(format!("chunk at offset {} after {} bytes", chunk.offset, bytes.len())));
                }
                total = Some(chunk.total_size);
                bytes.extend_from_slice(&chunk.data);
            }
            Ok(Ok(total))
        }
        .await;
        match outcome {
            Ok(Ok(total)) if total.is_none_or(|total| total == bytes.len() as u64) => return Ok(bytes),
            Ok(Ok(total)) => {
                tracing::warn!(received = bytes.len(), total, "scene download ended early; resuming");
            }
            Ok(Err(message)) => return Err(WorkerError::Protocol(message)),
            Err(status) if tries < DOWNLOAD_TRIES && status.code() != tonic::Code::NotFound => {
                tracing::warn!(received = bytes.len(), status = %status.message(), "scene download broke; resuming");
            }
            Err(status) => return Err(WorkerError::call("downloading the scene")(status)),
        }
        if tries >= DOWNLOAD_TRIES {
            return Err(WorkerError::Protocol(format!("the scene download stopped {tries} times")));
        }
    }
}
