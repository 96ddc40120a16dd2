//! Receiving a `Submit` stream: the job spec, then the bundle's files in chunks, checked against the declared
//! sizes and the bundle's limits as they arrive, so a hostile or broken client cannot make the coordinator hold
//! more than the limits allow.

use std::collections::BTreeSet;

use farm_core::scene::SceneBundle;
use farm_proto::pb::{submit_request::Part, JobSpec, SubmitRequest};
use tokio_stream::{Stream, StreamExt};
use tonic::{Code, Status};

use crate::error::FarmError;
use crate::limits::Limits;

/// Reads the whole upload: the spec and the bundle it describes, validated. Everything the spec alone can be
/// refused for (its settings, its declared sizes, its file names) is refused before a chunk is read.
pub async fn receive(
    mut stream: impl Stream<Item = Result<SubmitRequest, Status>> + Unpin,
    limits: &Limits,
) -> Result<(JobSpec, SceneBundle), FarmError> {
    let spec = match next_part(&mut stream, limits).await? {
        Some(Part::Spec(spec)) => spec,
        Some(Part::Chunk(_)) => return Err(FarmError::Upload("the first message must be the job spec".into())),
        None => return Err(FarmError::Upload("the stream ended before the job spec".into())),
    };
    limits.check_overrides(&spec)?;
    check_declared(&spec, limits)?;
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
    Ok((spec, bundle))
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
            Err(FarmError::Limit(format!(
                "a message of the scene upload exceeds --max-message-bytes ({}); send files in chunks of at \
                 most {} bytes",
                limits.max_message_bytes,
                farm_proto::CHUNK_BYTES
            )))
        }
        Some(Err(status)) => Err(FarmError::Upload(format!("the stream broke: {}", status.message()))),
        Some(Ok(SubmitRequest { part: None })) => Err(FarmError::Upload("an empty message".into())),
        Some(Ok(SubmitRequest { part: Some(part) })) => Ok(Some(part)),
    }
}

/// Refuses a declaration beyond the limits, or with file names no bundle may have, before any byte is received.
fn check_declared(spec: &JobSpec, limits: &Limits) -> Result<(), FarmError> {
    if spec.files.len() > SceneBundle::MAX_FILES {
        return Err(FarmError::TooLarge(format!(
            "{} files declared, more than the limit of {}",
            spec.files.len(),
            SceneBundle::MAX_FILES
        )));
    }
    if let Some(entry) = spec.files.iter().find(|entry| entry.size > SceneBundle::MAX_FILE_BYTES) {
        return Err(FarmError::TooLarge(format!(
            "{}: {} bytes, more than the per-file limit of {}",
            entry.name,
            entry.size,
            SceneBundle::MAX_FILE_BYTES
        )));
    }
    let total = spec.files.iter().fold(0_u64, |total, entry| total.saturating_add(entry.size));
    limits.check_declared_upload(total)?;
    let names: BTreeSet<&str> = spec.files.iter().map(|entry| entry.name.as_str()).collect();
    if names.len() != spec.files.len() {
        return Err(FarmError::Upload("a file name appears twice".into()));
    }
    // The names and the main file, checked on an empty bundle with them.
    let empty = spec.files.iter().map(|entry| (entry.name.clone(), Vec::new()));
    SceneBundle::from_memory(spec.scene_name.clone(), empty)?;
    Ok(())
}
