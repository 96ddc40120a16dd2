//! What a worker and a coordinator must agree on before a tile changes hands.
//!
//! A tile's bytes depend on the renderer's code, so a worker built from another version could send different
//! pixels for the same tile and break the farm's promise that its image equals `farm render`'s. The coordinator
//! therefore refuses a worker whose renderer version is not its own. Every crate of the workspace shares one
//! version number (`version.workspace = true`), so this crate's version is the renderer's.

/// The renderer's version, sent by a worker when it joins and compared by the coordinator.
pub const RENDERER_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The layout of the prepared-scene blob ([`blob`](crate::blob)) this build writes and reads, also compared
/// at join.
pub const BLOB_FORMAT: u32 = 4;

/// Why a worker may not join, in words for both ends' logs; `None` when it may.
pub fn join_refusal(worker_version: &str, worker_blob_format: u32) -> Option<String> {
    if worker_version != RENDERER_VERSION {
        return Some(format!(
            "renderer version mismatch: the worker runs tilefarm {worker_version}, the coordinator {RENDERER_VERSION}; \
             tiles from another renderer version could differ, so run the same version on both"
        ));
    }
    if worker_blob_format != BLOB_FORMAT {
        return Some(format!(
            "scene format mismatch: the worker reads prepared-scene format {worker_blob_format}, the coordinator \
             writes format {BLOB_FORMAT}"
        ));
    }
    None
}
