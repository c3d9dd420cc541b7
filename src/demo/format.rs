//! The demonstration file format (`.dqd`), version 3 (version 1 had no object positions,
//! version 2 no action masks).
//!
//! ```text
//! offset  size  content
//! 0       8     magic b"DQAASDEM"
//! 8       4     format version, u32 little-endian (currently 3)
//! 12      8     payload length in bytes, u64 little-endian
//! 20      32    BLAKE3 hash of the payload
//! 52      ...   payload: zstd-compressed postcard encoding of `Dataset`
//! ```
//!
//! Floats are stored as `f32` except the initial states (`f64`, so episodes replay
//! exactly). Files are written atomically (temporary file, then rename).

use super::Dataset;
use std::path::Path;

/// File magic.
const MAGIC: &[u8; 8] = b"DQAASDEM";
/// The version this build reads and writes.
pub const FORMAT_VERSION: u32 = 3;
const HEADER: usize = 8 + 4 + 8 + 32;

/// Why a demonstration file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a demonstration file.
    #[error("{path}: not a dqaas demonstration file (bad magic); expected a .dqd file written by `dqaas demos`")]
    Magic {
        /// The file.
        path: String,
    },
    /// The file was written by another format version.
    #[error("{path}: demonstration format version {found}, but this dqaas reads version {FORMAT_VERSION}; regenerate it with `dqaas demos`")]
    Version {
        /// The file.
        path: String,
        /// The version in the file.
        found: u32,
    },
    /// The content is damaged.
    #[error("{path}: corrupt demonstration file ({why}); regenerate it with `dqaas demos`")]
    Corrupt {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
}

/// Writes `dataset` to `path` atomically.
pub fn save(dataset: &Dataset, path: &Path) -> Result<(), FormatError> {
    let io = |source| FormatError::Io {
        path: path.display().to_string(),
        source,
    };
    let encoded = postcard::to_stdvec(dataset).expect("a dataset always encodes");
    let payload = zstd::bulk::compress(&encoded, 3).map_err(io)?;
    let mut bytes = Vec::with_capacity(HEADER + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(blake3::hash(&payload).as_bytes());
    bytes.extend_from_slice(&payload);
    crate::fsio::write_atomic(path, &bytes).map_err(io)
}

/// Reads a dataset written by [`save`], checking magic, version and checksum.
pub fn load(path: &Path) -> Result<Dataset, FormatError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| FormatError::Io {
        path: name.clone(),
        source,
    })?;
    decode(&bytes, &name)
}

/// Decodes the bytes of a `.dqd` file; `name` appears in errors.
pub fn decode(bytes: &[u8], name: &str) -> Result<Dataset, FormatError> {
    let corrupt = |why: String| FormatError::Corrupt {
        path: name.to_string(),
        why,
    };
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(FormatError::Magic {
            path: name.to_string(),
        });
    }
    if bytes.len() < HEADER {
        return Err(corrupt(format!(
            "truncated header: {} bytes of {HEADER}",
            bytes.len()
        )));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != FORMAT_VERSION {
        return Err(FormatError::Version {
            path: name.to_string(),
            found: version,
        });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap());
    let payload = &bytes[HEADER..];
    if payload.len() as u64 != len {
        return Err(corrupt(format!(
            "payload is {} bytes, header says {len}",
            payload.len()
        )));
    }
    if blake3::hash(payload).as_bytes() != &bytes[20..52] {
        return Err(corrupt("checksum mismatch".into()));
    }
    let encoded = zstd::decode_all(payload).map_err(|e| corrupt(format!("zstd: {e}")))?;
    postcard::from_bytes(&encoded).map_err(|e| corrupt(format!("decoding: {e}")))
}
