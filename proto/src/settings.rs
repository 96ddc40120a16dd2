//! A job's [`RenderSettings`] as the opaque bytes a [`JobInfo`](crate::pb::JobInfo) carries.
//!
//! The settings are the renderer's type, and the renderer may grow fields (caustics did); sending them in the
//! same bincode encoding as the prepared scene means the wire contract never has to follow. Coordinator and
//! worker run the same renderer version (checked at join), so they agree on the layout.

use farm_core::scene::RenderSettings;

use crate::blob::BlobError;

/// The settings encoded.
pub fn encode_settings(settings: &RenderSettings) -> Result<Vec<u8>, BlobError> {
    bincode::serde::encode_to_vec(settings, bincode::config::standard())
        .map_err(|error| BlobError::Encode(error.to_string()))
}

/// Settings decoded; every byte must be used.
pub fn decode_settings(bytes: &[u8]) -> Result<RenderSettings, BlobError> {
    let (settings, used) = bincode::serde::decode_from_slice::<RenderSettings, _>(bytes, bincode::config::standard())
        .map_err(|error| BlobError::Decode(format!("render settings: {error}")))?;
    if used != bytes.len() {
        return Err(BlobError::TrailingBytes { extra: bytes.len() - used });
    }
    Ok(settings)
}
