//! Receiving a `Submit` stream: the job spec, then the bundle's files in chunks, checked against the declared
//! sizes and the bundle's limits as they arrive, so a hostile or broken client cannot make the coordinator hold
//! more than the limits allow.

use farm_core::scene::SceneBundle;
use farm_proto::pb::{submit_request::Part, JobSpec, SubmitRequest};
use tokio_stream::{Stream, StreamExt};
use tonic::Status;

use crate::error::FarmError;

/// Reads the whole upload: the spec and the bundle it describes, validated.
pub async fn receive(
    mut stream: impl Stream<Item = Result<SubmitRequest, Status>> + Unpin,
) -> Result<(JobSpec, SceneBundle), FarmError> {
    let spec = match next_part(&mut stream).await? {
        Some(Part::Spec(spec)) => spec,
        Some(Part::Chunk(_)) => return Err(FarmError::Upload("the first message must be the job spec".into())),
        None => return Err(FarmError::Upload("the stream ended before the job spec".into())),
    };
    check_declared(&spec)?;
    let mut files: Vec<Vec<u8>> = vec![Vec::new(); spec.files.len()];
    while let Some(part) = next_part(&mut stream).await? {
        let chunk = match part {
            Part::Chunk(chunk) => chunk,
            Part::Spec(_) => return Err(FarmError::Upload("a second job spec in one upload".into())),
        };
        let index = chunk.file as usize;
        let (Some(entry), Some(bytes)) = (spec.files.get(index), files.get_mut(index)) else {
            return Err(FarmError::Upload(format!(
                "a chunk for file #{index}, but only {} declared",
                spec.files.len()
            )));
        };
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
    let names: Vec<String> = spec.files.iter().map(|entry| entry.name.clone()).collect();
    if names.len() != names.iter().collect::<std::collections::BTreeSet<_>>().len() {
        return Err(FarmError::Upload("a file name appears twice".into()));
    }
    let bundle = SceneBundle::from_memory(spec.scene_name.clone(), names.into_iter().zip(files))?;
    Ok((spec, bundle))
}

/// The next message's content, or `None` at the end of the stream.
async fn next_part(
    stream: &mut (impl Stream<Item = Result<SubmitRequest, Status>> + Unpin),
) -> Result<Option<Part>, FarmError> {
    match stream.next().await {
        None => Ok(None),
        Some(Err(status)) => Err(FarmError::Upload(format!("the stream broke: {}", status.message()))),
        Some(Ok(SubmitRequest { part: None })) => Err(FarmError::Upload("an empty message".into())),
        Some(Ok(SubmitRequest { part: Some(part) })) => Ok(Some(part)),
    }
}

/// Refuses a declaration beyond the bundle's limits before any byte is received.
fn check_declared(spec: &JobSpec) -> Result<(), FarmError> {
    if spec.files.len() > SceneBundle::MAX_FILES {
        return Err(FarmError::TooLarge(format!(
            "{} files declared, more than the limit of {}",
            spec.files.len(),
            SceneBundle::MAX_FILES
        )));
    }
    let mut total: u64 = 0;
    for entry in &spec.files {
        if entry.size > SceneBundle::MAX_FILE_BYTES {
            return Err(FarmError::TooLarge(format!(
                "{}: {} bytes, more than the per-file limit of {}",
                entry.name,
                entry.size,
                SceneBundle::MAX_FILE_BYTES
            )));
        }
        total = total.saturating_add(entry.size);
    }
    if total > SceneBundle::MAX_TOTAL_BYTES {
        return Err(FarmError::TooLarge(format!(
            "{total} bytes declared, more than the limit of {}",
            SceneBundle::MAX_TOTAL_BYTES
        )));
    }
    Ok(())
}
