//! Receiving a `Submit` stream: the job spec, then the bundle's files in chunks, checked against the declared
//! sizes as they arrive, so a hostile or broken client cannot make the coordinator hold more than the limits
//! allow; and the spec as the farm's [`JobOrder`].
//!
//! Two bounds hold across uploads: an upload's declared bytes are reserved from the [`UploadBudget`] before
//! any chunk is read (and given back when the upload ends, however it ends), so all uploads in progress
//! together hold at most `--upload-budget-bytes`; and an upload that sends nothing for
//! `--upload-idle-timeout-ms` is dropped, which frees its bytes and its reservation.

use std::sync::{Arc, Mutex, PoisonError};

use farm_core::render::{RenderError, RenderOverrides};
use farm_core::scene::{CausticQuality, QualityPreset, SamplingKnobs, SceneBundle};
use farm_proto::pb::{submit_request::Part, JobSpec, SubmitRequest};
use tokio_stream::{Stream, StreamExt};
use tonic::{Code, Status};

use crate::error::FarmError;
use crate::farm::submit::JobOrder;
use crate::limits::Limits;
use crate::stats::FarmCounters;

/// The bytes all uploads in progress have declared, against `--upload-budget-bytes`.
#[derive(Debug)]
pub struct UploadBudget {
    /// The budget.
    limit: u64,
    /// Declared by the uploads in progress, each counted from its spec until it ends.
    held: Mutex<u64>,
}

/// One upload's share of the [`UploadBudget`], given back when dropped.
#[derive(Debug)]
pub struct Reservation {
    /// The budget it came from.
    budget: Arc<UploadBudget>,
    /// The bytes reserved.
    bytes: u64,
}

impl UploadBudget {
    /// A budget of `limit` bytes, none held.
    pub fn new(limit: u64) -> Arc<UploadBudget> {
        Arc::new(UploadBudget { limit, held: Mutex::new(0) })
    }

    /// Reserves `bytes`; or, when the uploads in progress leave less than that, the bytes they hold.
    fn reserve(self: &Arc<Self>, bytes: u64) -> Result<Reservation, u64> {
        let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
        if held.saturating_add(bytes) > self.limit {
            return Err(*held);
        }
        *held += bytes;
        Ok(Reservation { budget: Arc::clone(self), bytes })
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        let mut held = self.budget.held.lock().unwrap_or_else(PoisonError::into_inner);
        *held = held.saturating_sub(self.bytes);
    }
}

/// Reads the whole upload: the order and the bundle it describes, validated. Everything the spec alone can be
/// refused for ([`Limits::check_spec`], an unknown format, no room in the budget) is refused before a chunk is
/// read. The budget is held until this returns.
pub async fn receive(
    mut stream: impl Stream<Item = Result<SubmitRequest, Status>> + Unpin,
    limits: &Limits,
    budget: &Arc<UploadBudget>,
    counters: &FarmCounters,
) -> Result<(JobOrder, SceneBundle), FarmError> {
    let idle = |error: FarmError| {
        if matches!(error, FarmError::Idle(_)) {
            FarmCounters::bump(&counters.uploads_idle_dropped);
        }
        error
    };
    let spec = match next_part(&mut stream, limits, 0).await.map_err(idle)? {
        Some(Part::Spec(spec)) => spec,
        Some(Part::Chunk(_)) => return Err(FarmError::Upload("the first message must be the job spec".into())),
        None => return Err(FarmError::Upload("the stream ended before the job spec".into())),
    };
    limits.check_spec(&spec)?;
    let order = order(&spec)?;
    let declared = spec.files.iter().fold(0_u64, |total, entry| total.saturating_add(entry.size));
    let _reservation = budget.reserve(declared).map_err(|held| {
        FarmCounters::bump(&counters.uploads_refused_budget);
        limits.budget_exhausted(declared, held)
    })?;
    let mut files: Vec<Vec<u8>> = vec![Vec::new(); spec.files.len()];
    // The file being filled: chunks come file after file, in the order declared.
    let mut current = 0;
    let mut received = 0_u64;
    while let Some(part) = next_part(&mut stream, limits, received).await.map_err(idle)? {
        let chunk = match part {
            Part::Chunk(chunk) => chunk,
            Part::Spec(_) => return Err(FarmError::Upload("a second job spec in one upload".into())),
        };
        let index = chunk.file as usize;
        if index >= spec.files.len() {
            return Err(FarmError::Upload(format!(
                "a chunk for file #{index}, but only {} declared",
                spec.files.len()
            )));
        }
        while current < index && files[current].len() as u64 == spec.files[current].size {
            current += 1;
        }
        let entry = &spec.files[index];
        if index != current {
            let (name, have, size) = (&spec.files[current].name, files[current].len(), spec.files[current].size);
            return Err(FarmError::Upload(format!(
                "a chunk of {} (file #{index}) out of order: {name} (file #{current}) has {have} of its {size} \
                 bytes; files are sent one after another, in the order declared",
                entry.name
            )));
        }
        let bytes = &mut files[index];
        let size = (bytes.len() + chunk.data.len()) as u64;
        if size > entry.size {
            return Err(FarmError::Upload(format!("{}: more bytes than the {} declared", entry.name, entry.size)));
        }
        if bytes.capacity() == 0 {
            // Exactly the declared size, which the budget holds: growing by doubling could take twice that.
            bytes.reserve_exact(usize::try_from(entry.size).unwrap_or(0));
        }
        bytes.extend_from_slice(&chunk.data);
        received += chunk.data.len() as u64;
    }
    for (entry, bytes) in spec.files.iter().zip(&files) {
        if bytes.len() as u64 != entry.size {
            return Err(FarmError::Upload(format!(
                "{}: {} of {} bytes received (the upload was cut short)",
                entry.name,
                bytes.len(),
                entry.size
            )));
        }
    }
    let names = spec.files.iter().map(|entry| entry.name.clone());
    let bundle = SceneBundle::from_memory(spec.scene_name.clone(), names.zip(files))?;
    Ok((order, bundle))
}

/// The next message's content, or `None` at the end of the stream; an error if none comes within
/// `--upload-idle-timeout-ms` (`received` bytes so far, for the message).
async fn next_part(
    stream: &mut (impl Stream<Item = Result<SubmitRequest, Status>> + Unpin),
    limits: &Limits,
    received: u64,
) -> Result<Option<Part>, FarmError> {
    let next = tokio::time::timeout(limits.upload_idle_timeout, stream.next()).await;
    let Ok(next) = next else { return Err(limits.upload_idle(received)) };
    match next {
        None => Ok(None),
        // tonic refuses an oversized message from its length prefix, before reading it, as OUT_OF_RANGE.
        Some(Err(status)) if status.code() == Code::OutOfRange && status.message().contains("too large") => {
            Err(limits.message_too_large())
        }
        Some(Err(status)) => Err(FarmError::Upload(format!("the stream broke: {}", status.message()))),
        Some(Ok(SubmitRequest { part: None })) => Err(FarmError::Upload("an empty message".into())),
        Some(Ok(SubmitRequest { part: Some(part) })) => Ok(Some(part)),
    }
}

/// What the spec asks the farm to render.
fn order(spec: &JobSpec) -> Result<JobOrder, FarmError> {
    let format = farm_proto::format::from_wire(spec.format)
        .ok_or_else(|| FarmError::Upload(format!("unknown output format {}", spec.format)))?;
    let kind = spec
        .sampling
        .map(|sampling| {
            farm_proto::sampling::from_wire(sampling)
                .ok_or_else(|| FarmError::Upload(format!("unknown sampling {sampling}")))
        })
        .transpose()?;
    let caustic_quality = spec
        .caustic_quality
        .as_ref()
        .map(|preset| {
            QualityPreset::Name(preset.clone()).level().map(CausticQuality::preset).map_err(|message| {
                FarmError::Settings(RenderError::InvalidSetting { setting: "caustic_quality", message })
            })
        })
        .transpose()?;
    Ok(JobOrder {
        label: spec.label.clone(),
        priority: spec.priority,
        overrides: RenderOverrides {
            width: spec.width,
            height: spec.height,
            spp: spec.spp,
            max_depth: spec.max_depth,
            // The knobs as the client gave them: the renderer checks them against the scene's sampling, so a
            // knob of the other sampling, a negative threshold or a depth past its own is its message.
            sampling: SamplingKnobs { kind, threshold: spec.threshold, max_level: spec.max_level, object_edges: None },
            caustic_quality,
        },
        tile_size: (spec.tile_size != 0).then_some(spec.tile_size),
        format,
        submitter: spec.submitter.clone(),
    })
}
