//! Receiving a `Submit` stream: the job spec, then the bundle's files in chunks, checked against the declared
//! sizes as they arrive, so a hostile or broken client cannot make the coordinator hold more than the limits
//! allow; and the spec as the farm's [`JobOrder`].

use farm_core::render::RenderOverrides;
use farm_core::scene::SceneBundle;
use farm_proto::pb::{submit_request::Part, JobSpec, SubmitRequest};
use tokio_stream::{Stream, StreamExt};
use tonic::{Code, Status};

use crate::error::FarmError;
use crate::farm::submit::JobOrder;
use crate::limits::Limits;

/// Reads the whole upload: the order and the bundle it describes, validated. Everything the spec alone can be
/// refused for ([`Limits::check_spec`], and an unknown format) is refused before a chunk is read.
pub async fn receive(
    mut stream: impl Stream<Item = Result<SubmitRequest, Status>> + Unpin,
    limits: &Limits,
) -> Result<(JobOrder, SceneBundle), FarmError> {
    let spec = match next_part(&mut stream, limits).await? {
        Some(Part::Spec(spec)) => spec,
        Some(Part::Chunk(_)) => return Err(FarmError::Upload("the first message must be the job spec".into())),
        None => return Err(FarmError::Upload("the stream ended before the job spec".into())),
    };
    limits.check_spec(&spec)?;
    let order = order(&spec)?;
    let mut files: Vec<Vec<u8>> = vec![Vec::new(); spec.files.len()];
    // The file being filled: chunks come file after file, in the order declared.
    let mut current = 0;
    while let Some(part) = next_part(&mut stream, limits).await? {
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
        bytes.extend_from_slice(&chunk.data);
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

/// The next message's content, or `None` at the end of the stream.
async fn next_part(
    stream: &mut (impl Stream<Item = Result<SubmitRequest, Status>> + Unpin),
    limits: &Limits,
) -> Result<Option<Part>, FarmError> {
    match stream.next().await {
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
    Ok(JobOrder {
        label: spec.label.clone(),
        priority: spec.priority,
        overrides: RenderOverrides { width: spec.width, height: spec.height, spp: spec.spp, max_depth: spec.max_depth },
        tile_size: (spec.tile_size != 0).then_some(spec.tile_size),
        format,
    })
}
