//! [`SceneBlob`]: a prepared scene as the coordinator ships it to workers.
//!
//! The coordinator loads and prepares a scene once (the octree, and whatever else
//! [`PreparedScene::prepare`] computes); workers only decode it, never rebuild. The blob is
//!
//! ```text
//! magic "TFSCENE\0" | format u32 | BLAKE3 hash of the payload [32] | payload length u64
//!                   | renderer version length u16 | renderer version (UTF-8) | payload
//! ```
//! with little-endian integers and the payload the bincode 2 (standard configuration) encoding of the
//! [`PreparedScene`], which records the f64 anchor its coordinates are relative to (a job's camera, in the job's
//! settings, is relative to it too). The format comes first so a later format can change everything after it; the renderer
//! version is checked because bincode's layout follows the Rust types, which only the same renderer shares; the
//! hash names the blob (workers cache and request scenes by it) and proves a download complete and intact.
//!
//! Decoding checks, in this order and before anything is allocated for the scene: the magic, the format, the
//! renderer version, that the blob holds exactly the payload its header announces, that the payload hashes to
//! both the header's hash and the one the caller asked for; then bincode decodes with a size limit of
//! [`DECODE_LIMIT_FACTOR`] times the payload (see [`decode_payload`]), so that a length inside the payload
//! (a string or a list claiming 2^60 elements) is refused instead of allocated, even in a blob whose hash is
//! right because whoever made it is hostile or buggy.

use std::fmt::Write as _;

use bytes::Bytes;
use farm_core::render::PreparedScene;

/// The blob layout this build writes and reads; kept with what a worker and a coordinator must agree on.
pub use crate::version::BLOB_FORMAT;
use crate::version::RENDERER_VERSION;

/// The blob's first bytes.
const MAGIC: [u8; 8] = *b"TFSCENE\0";

/// The fixed part of the header: magic, format, hash, payload length, version length.
const FIXED_HEADER: usize = 8 + 4 + 32 + 8 + 2;

/// How many bytes bincode may claim per payload byte. Every value bincode decodes claims its in-memory size
/// (8 bytes for a `u64` that varint encoding wrote in 1, at most 16 for any type the scene uses) and every
/// string its length, so a genuine payload claims at most 16 times its length; a claim beyond that is a
/// length no payload of this size can back.
pub const DECODE_LIMIT_FACTOR: usize = 16;

/// A blob's name: the BLAKE3 hash of its payload.
pub type SceneHash = [u8; 32];

/// Why a blob could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum BlobError {
    /// bincode could not encode the prepared scene (a type it cannot represent: a bug in the renderer's types).
    #[error("serializing the prepared scene: {0}")]
    Encode(String),
    /// Fewer bytes than the header, or than the header says the payload has.
    #[error("the scene blob is truncated: {len} bytes, {needed} expected")]
    Truncated {
        /// Bytes present.
        len: usize,
        /// Bytes the header needs or announces.
        needed: usize,
    },
    /// More bytes than the header announces.
    #[error("the scene blob has {extra} bytes after its payload")]
    TrailingBytes {
        /// Bytes beyond the payload.
        extra: usize,
    },
    /// The first bytes are not the magic: not a scene blob at all.
    #[error("not a tilefarm scene blob")]
    BadMagic,
    /// A blob format this build does not read.
    #[error("scene blob format {found}; this program reads format {BLOB_FORMAT}")]
    Format {
        /// The blob's format.
        found: u32,
    },
    /// A blob written by another renderer version, whose types bincode may lay out differently.
    #[error("scene blob written by renderer {found}; this is renderer {RENDERER_VERSION}")]
    Version {
        /// The blob's renderer version.
        found: String,
    },
    /// The payload does not hash to what the header or the requester expected: corrupt or the wrong scene.
    #[error("scene blob hash mismatch: expected {expected}, the content hashes to {actual}")]
    Hash {
        /// The hash asked for.
        expected: String,
        /// The hash of the bytes received.
        actual: String,
    },
    /// bincode could not decode the payload.
    #[error("decoding the prepared scene: {0}")]
    Decode(String),
    /// The payload is larger than any blob this build decodes.
    #[error("the scene blob's payload of {len} bytes is more than this program decodes ({MAX_PAYLOAD_BYTES})")]
    TooLarge {
        /// The payload's length.
        len: usize,
    },
}

/// The largest payload decoded: 2^34 bytes (16 GiB), hundreds of times the largest scene the project ships.
pub const MAX_PAYLOAD_BYTES: usize = 1 << 34;

/// An encoded prepared scene and its hash.
#[derive(Debug, Clone)]
pub struct SceneBlob {
    /// The header and payload, shared: every worker's download is a slice of these bytes, never a copy.
    bytes: Bytes,
    /// The payload's BLAKE3 hash, the blob's name.
    hash: SceneHash,
}

/// bincode's configuration for the payload, on both ends.
fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

impl SceneBlob {
    /// Encodes `prepared` behind the header.
    pub fn encode(prepared: &PreparedScene) -> Result<SceneBlob, BlobError> {
        // The payload is written after room for the header, which is filled in once the hash is known.
        let header_len = header(&[0; 32], 0)?.len();
        let mut bytes = vec![0; header_len];
        bincode::serde::encode_into_std_write(prepared, &mut bytes, config())
            .map_err(|error| BlobError::Encode(error.to_string()))?;
        let hash = *blake3::hash(&bytes[header_len..]).as_bytes();
        let header = header(&hash, (bytes.len() - header_len) as u64)?;
        bytes[..header_len].copy_from_slice(&header);
        Ok(SceneBlob { bytes: Bytes::from(bytes), hash })
    }

    /// The whole blob, header included.
    pub fn bytes(&self) -> &Bytes {
        &self.bytes
    }

    /// The blob's name.
    pub fn hash(&self) -> &SceneHash {
        &self.hash
    }

    /// Decodes a downloaded blob, checking the header and that the payload hashes to `expected`.
    pub fn decode(bytes: &[u8], expected: &SceneHash) -> Result<PreparedScene, BlobError> {
        let truncated = |needed: usize| BlobError::Truncated { len: bytes.len(), needed };
        let fixed = bytes.get(..FIXED_HEADER).ok_or_else(|| truncated(FIXED_HEADER))?;
        if fixed[..8] != MAGIC {
            return Err(BlobError::BadMagic);
        }
        let format = u32::from_le_bytes([fixed[8], fixed[9], fixed[10], fixed[11]]);
        if format != BLOB_FORMAT {
            return Err(BlobError::Format { found: format });
        }
        let mut header_hash = [0; 32];
        header_hash.copy_from_slice(&fixed[12..44]);
        let mut length = [0; 8];
        length.copy_from_slice(&fixed[44..52]);
        let payload_len = usize::try_from(u64::from_le_bytes(length)).unwrap_or(usize::MAX);
        let version_len = usize::from(u16::from_le_bytes([fixed[52], fixed[53]]));
        let header_len = FIXED_HEADER + version_len;
        let version = bytes.get(FIXED_HEADER..header_len).ok_or_else(|| truncated(header_len))?;
        if version != RENDERER_VERSION.as_bytes() {
            return Err(BlobError::Version { found: String::from_utf8_lossy(version).into_owned() });
        }
        let needed = header_len.saturating_add(payload_len);
        let payload = bytes.get(header_len..needed).ok_or_else(|| truncated(needed))?;
        if bytes.len() > needed {
            return Err(BlobError::TrailingBytes { extra: bytes.len() - needed });
        }
        let actual = *blake3::hash(payload).as_bytes();
        for claimed in [&header_hash, expected] {
            if *claimed != actual {
                return Err(BlobError::Hash { expected: hex(claimed), actual: hex(&actual) });
            }
        }
        decode_payload(payload)
    }
}

/// The header for a payload of `payload_len` bytes hashing to `hash`, in this build's format and version.
fn header(hash: &SceneHash, payload_len: u64) -> Result<Vec<u8>, BlobError> {
    let version = RENDERER_VERSION.as_bytes();
    let version_len = u16::try_from(version.len()).map_err(|_| BlobError::Encode("version too long".into()))?;
    let mut header = Vec::with_capacity(FIXED_HEADER + version.len());
    header.extend_from_slice(&MAGIC);
    header.extend_from_slice(&BLOB_FORMAT.to_le_bytes());
    header.extend_from_slice(hash);
    header.extend_from_slice(&payload_len.to_le_bytes());
    header.extend_from_slice(&version_len.to_le_bytes());
    header.extend_from_slice(version);
    Ok(header)
}

/// Decodes a whole payload with a bincode limit of at least [`DECODE_LIMIT_FACTOR`] times its length.
///
/// bincode's limit is a type parameter, so the limit is the first of a few powers of two (each 8 times the
/// last) that is large enough: a claim is refused beyond 16 to 128 times the payload's length. Nothing is
/// allocated for a length bincode refuses; a length within the limit that the payload cannot back fails when
/// its bytes run out.
pub fn decode_payload<T: serde::de::DeserializeOwned>(payload: &[u8]) -> Result<T, BlobError> {
    let needed = payload.len().saturating_mul(DECODE_LIMIT_FACTOR);
    if needed <= 1 << 23 {
        decode_limited::<T, { 1 << 23 }>(payload)
    } else if needed <= 1 << 26 {
        decode_limited::<T, { 1 << 26 }>(payload)
    } else if needed <= 1 << 29 {
        decode_limited::<T, { 1 << 29 }>(payload)
    } else if needed <= 1 << 32 {
        decode_limited::<T, { 1 << 32 }>(payload)
    } else if needed <= 1 << 35 {
        decode_limited::<T, { 1 << 35 }>(payload)
    } else if payload.len() <= MAX_PAYLOAD_BYTES {
        decode_limited::<T, { MAX_PAYLOAD_BYTES * DECODE_LIMIT_FACTOR }>(payload)
    } else {
        Err(BlobError::TooLarge { len: payload.len() })
    }
}

/// Decodes a whole payload with bincode claiming at most `LIMIT` bytes.
fn decode_limited<T: serde::de::DeserializeOwned, const LIMIT: usize>(payload: &[u8]) -> Result<T, BlobError> {
    let (value, used) = bincode::serde::decode_from_slice::<T, _>(payload, config().with_limit::<LIMIT>()).map_err(
        |error| match error {
            bincode::error::DecodeError::LimitExceeded => BlobError::Decode(format!(
                "a length in the payload claims more than its {} bytes can hold (limit {LIMIT} bytes)",
                payload.len()
            )),
            error => BlobError::Decode(error.to_string()),
        },
    )?;
    if used != payload.len() {
        return Err(BlobError::TrailingBytes { extra: payload.len() - used });
    }
    Ok(value)
}

/// A hash as lowercase hex, for logs and messages.
pub fn hex(hash: &[u8]) -> String {
    hash.iter().fold(String::with_capacity(hash.len() * 2), |mut text, byte| {
        let _ = write!(text, "{byte:02x}");
        text
    })
}

/// The first 12 hex digits of a hash: enough to tell scenes apart in a log line.
pub fn short_hex(hash: &[u8]) -> String {
    hex(hash.get(..6).unwrap_or(hash))
}

/// A hash received as bytes, if it has the right length.
pub fn parse_hash(bytes: &[u8]) -> Option<SceneHash> {
    bytes.try_into().ok()
}

#[cfg(test)]
mod tests {
    use farm_core::render::PreparedScene;
    use farm_core::scene::{Scene, SceneBundle};

    use super::{BlobError, SceneBlob};

    /// A one-triangle scene: the blob's framing is what is tested, not the renderer's types.
    fn blob() -> SceneBlob {
        let toml = "[camera]\neye = [12345.678, 0, 5]\nlook_at = [12345.678, 0, 0]\nfov_y = 40\n[[light]]\n\
                    position = [12345.678, 5, 5]\n[[mesh]]\nobj = \"tri.obj\"\n";
        let files = [
            ("scene.toml".to_owned(), toml.as_bytes().to_vec()),
            ("tri.obj".to_owned(), b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec()),
        ];
        let bundle = SceneBundle::from_memory("scene.toml", files).unwrap_or_else(|error| panic!("bundle: {error}"));
        let scene = Scene::load(&bundle).unwrap_or_else(|error| panic!("scene: {error}"));
        SceneBlob::encode(&PreparedScene::prepare(scene)).unwrap_or_else(|error| panic!("encode: {error}"))
    }

    #[test]
    fn a_blob_decodes_to_the_scene_it_was_made_from() {
        let blob = blob();
        let decoded = SceneBlob::decode(blob.bytes(), blob.hash()).unwrap_or_else(|error| panic!("decode: {error}"));
        let again = SceneBlob::encode(&decoded).unwrap_or_else(|error| panic!("encode: {error}"));
        assert_eq!(again.bytes(), blob.bytes(), "decoding and encoding again gives the same bytes");
        assert_eq!(decoded.anchor().to_array(), [12345.678, 0.0, 5.0], "the blob records the anchor");
    }

    /// The blob's payload (everything after the header).
    fn payload(blob: &SceneBlob) -> Vec<u8> {
        blob.bytes()[header_len()..].to_vec()
    }

    /// The length of this build's header.
    fn header_len() -> usize {
        super::header(&[0; 32], 0).unwrap_or_else(|error| panic!("header: {error}")).len()
    }

    /// A well-framed blob around `payload`, with its true hash: what a hostile or buggy coordinator could send.
    fn reframe(payload: &[u8]) -> (Vec<u8>, [u8; 32]) {
        let hash = *blake3::hash(payload).as_bytes();
        let mut bytes = super::header(&hash, payload.len() as u64).unwrap_or_else(|error| panic!("header: {error}"));
        bytes.extend_from_slice(payload);
        (bytes, hash)
    }

    #[test]
    fn reframing_the_payload_gives_the_same_blob() {
        let blob = blob();
        let (bytes, hash) = reframe(&payload(&blob));
        assert_eq!(&bytes[..], &blob.bytes()[..]);
        assert_eq!(&hash, blob.hash());
    }

    #[test]
    fn every_single_flipped_bit_or_cut_is_refused() {
        let blob = blob();
        let bytes = blob.bytes().to_vec();
        let hash = *blob.hash();
        for position in 0..bytes.len() {
            let mut flipped = bytes.clone();
            flipped[position] ^= 0x10;
            assert!(SceneBlob::decode(&flipped, &hash).is_err(), "a flipped bit at {position} is noticed");
        }
        for len in 0..bytes.len() {
            assert!(SceneBlob::decode(&bytes[..len], &hash).is_err(), "a cut at {len} is noticed");
        }
    }

    #[test]
    fn another_renderer_version_is_refused_by_name() {
        let blob = blob();
        let mut bytes = blob.bytes().to_vec();
        let first_version_byte = super::FIXED_HEADER;
        bytes[first_version_byte] ^= 1;
        let error = SceneBlob::decode(&bytes, blob.hash()).err();
        assert!(matches!(error, Some(BlobError::Version { .. })), "{error:?}");
        let message = error.map(|error| error.to_string()).unwrap_or_default();
        assert!(message.contains("written by renderer") && message.contains(crate::version::RENDERER_VERSION));
    }

    #[test]
    fn a_declared_payload_of_2_to_the_60_is_truncation_not_an_allocation() {
        let blob = blob();
        let mut bytes = blob.bytes().to_vec();
        bytes[44..52].copy_from_slice(&(1_u64 << 60).to_le_bytes());
        let error = SceneBlob::decode(&bytes, blob.hash()).err();
        assert!(matches!(error, Some(BlobError::Truncated { .. })), "{error:?}");
    }

    #[test]
    fn a_length_of_2_to_the_60_inside_a_well_hashed_payload_hits_the_decode_limit() {
        // The material's name, "default", is a bincode string: its varint length (7) then its bytes. Make the
        // length 2^60 (varint marker 253, then a u64): without the limit bincode would allocate it.
        let blob = blob();
        let original = payload(&blob);
        let at = original
            .windows(8)
            .position(|window| window == b"\x07default")
            .unwrap_or_else(|| panic!("the payload holds the material name"));
        let mut hostile = original[..at].to_vec();
        hostile.push(253);
        hostile.extend_from_slice(&(1_u64 << 60).to_le_bytes());
        hostile.extend_from_slice(&original[at + 1..]);
        let (bytes, hash) = reframe(&hostile);
        let error = SceneBlob::decode(&bytes, &hash).err();
        assert!(matches!(&error, Some(BlobError::Decode(message)) if message.contains("limit")), "{error:?}");
        // A length just past what the payload holds but within the limit fails when the bytes run out.
        let mut short = original[..at].to_vec();
        short.push(252);
        short.extend_from_slice(&((original.len() * 4) as u32).to_le_bytes());
        short.extend_from_slice(&original[at + 1..]);
        let (bytes, hash) = reframe(&short);
        assert!(matches!(SceneBlob::decode(&bytes, &hash), Err(BlobError::Decode(_))));
    }

    #[test]
    fn damaged_blobs_are_refused_with_the_reason() {
        let blob = blob();
        let bytes = blob.bytes().to_vec();
        let hash = *blob.hash();
        let truncated = SceneBlob::decode(&bytes[..bytes.len() - 1], &hash);
        assert!(matches!(truncated, Err(BlobError::Truncated { .. })), "{truncated:?}");
        let mut flipped = bytes.clone();
        if let Some(last) = flipped.last_mut() {
            *last ^= 1;
        }
        assert!(matches!(SceneBlob::decode(&flipped, &hash), Err(BlobError::Hash { .. })));
        assert!(matches!(SceneBlob::decode(&bytes, &[0; 32]), Err(BlobError::Hash { .. })));
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(SceneBlob::decode(&longer, &hash), Err(BlobError::TrailingBytes { .. })));
        assert!(matches!(
            SceneBlob::decode(b"not a blob at all, but long enough to hold a whole header", &hash),
            Err(BlobError::BadMagic)
        ));
        let mut format = bytes;
        format[8] = 99;
        assert!(matches!(SceneBlob::decode(&format, &hash), Err(BlobError::Format { found: 99 })));
    }
}
