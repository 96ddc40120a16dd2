//! [`SceneCache`]: prepared scenes by hash, downloaded from the coordinator the first time a lease needs one,
//! kept for later jobs (least recently used out first), never rebuilt.
//!
//! A download whose chunks disagree with the job's declared scene size (a total size other than declared, an
//! offset out of order, bytes past the end), or whose bytes do not decode, is a [`BadScene`]: every worker gets
//! the same bytes, so the worker reports the job's scene as bad (and the coordinator fails the job) instead of
//! reconnecting to download it again for ever.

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

/// Why a downloaded scene cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BadScene {
    /// The chunks disagree with the job's declared size, or with each other.
    #[error("the scene as served is bad: {0}")]
    Download(String),
    /// The bytes arrived as declared but are not the scene (hash, format, length, payload).
    #[error("the downloaded scene does not decode: {0}")]
    Decode(#[from] BlobError),
}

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
    /// one says the scene as served is bad, which the caller reports as the job's failure.
    pub async fn get(
        &mut self,
        client: &mut WorkerClient<AuthChannel>,
        worker_id: u64,
        hash: &SceneHash,
        size: u64,
    ) -> Result<Result<Arc<PreparedScene>, BadScene>, WorkerError> {
        if let Some(position) = self.entries.iter().position(|(cached, _)| cached == hash) {
            if let Some(entry) = self.entries.remove(position) {
                let scene = Arc::clone(&entry.1);
                self.entries.push_back(entry);
                return Ok(Ok(scene));
            }
        }
        let started = Instant::now();
        let bytes = match download(client, worker_id, hash, size).await? {
            Ok(bytes) => bytes,
            Err(reason) => {
                tracing::error!(scene = %short_hex(hash), %reason, "the scene download disagrees with the job");
                return Ok(Err(BadScene::Download(reason)));
            }
        };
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
                return Ok(Err(error.into()));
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

/// Downloads a blob in chunks, resuming where a broken stream stopped. The inner error says how the chunks
/// disagree with the declared `size`.
async fn download(
    client: &mut WorkerClient<AuthChannel>,
    worker_id: u64,
    hash: &SceneHash,
    size: u64,
) -> Result<Result<Vec<u8>, String>, WorkerError> {
    // The job's declared size bounds the download: no chunk may go past it, so a coordinator that keeps
    // sending cannot fill the worker's memory. Only part of it is reserved up front.
    let mut bytes = Vec::with_capacity(usize::try_from(size.min(1 << 26)).unwrap_or(0));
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
                let end = bytes.len() as u64 + chunk.data.len() as u64;
                if chunk.total_size != size || end > size {
                    return Ok(Err(format!(
                        "the scene is {size} bytes, but a chunk says {} and reaches {end}",
                        chunk.total_size
                    )));
                }
                total = Some(chunk.total_size);
                bytes.extend_from_slice(&chunk.data);
            }
            Ok(Ok(total))
        }
        .await;
        match outcome {
            Ok(Ok(total)) if total.is_none_or(|total| total == bytes.len() as u64) => return Ok(Ok(bytes)),
            Ok(Ok(total)) => {
                tracing::warn!(received = bytes.len(), total, "scene download ended early; resuming");
            }
            Ok(Err(message)) => return Ok(Err(message)),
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
