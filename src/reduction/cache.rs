//! Superelement files and the cache of reduced parts.
//!
//! File layout: 8-byte magic `RCMS-SE\0`, u32 format version (little endian), 32-byte content
//! key (blake3 of mesh, materials, interfaces and settings), 32-byte blake3 checksum of the
//! payload, u64 payload length, then the bincode payload. A file whose magic, version, key,
//! length or checksum does not match is never used: the caller rebuilds it (with a warning)
//! and overwrites it atomically.

use super::coupling::Interface;
use super::craig_bampton::{ReductionSettings, Superelement};
use crate::mesh::Mesh;
use std::path::{Path, PathBuf};

/// File magic.
pub const MAGIC: &[u8; 8] = b"RCMS-SE\0";
/// Bump when the payload layout or the reduction's meaning changes.
pub const FORMAT_VERSION: u32 = 2;
const HEADER_LEN: usize = 8 + 4 + 32 + 32 + 8;

/// The content key of a reduction: everything that determines the result.
pub fn content_key(mesh: &Mesh, interfaces: &[Interface], settings: &ReductionSettings) -> [u8; 32] {
    let cfg = bincode::config::standard();
    let mut h = blake3::Hasher::new();
    h.update(MAGIC);
    h.update(&FORMAT_VERSION.to_le_bytes());
    for part in [
        bincode::serde::encode_to_vec(mesh, cfg),
        bincode::serde::encode_to_vec(interfaces, cfg),
        bincode::serde::encode_to_vec(settings, cfg),
    ] {
        // Encoding plain data into a Vec cannot fail; an error would only drop cache hits.
        let bytes = part.unwrap_or_default();
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    *h.finalize().as_bytes()
}

/// Hex string of a key (for file names and JSON).
pub fn key_hex(key: &[u8; 32]) -> String {
    key.iter().map(|b| format!("{b:02x}")).collect()
}

/// Serialize a superelement with its header.
pub fn encode(se: &Superelement, key: &[u8; 32]) -> anyhow::Result<Vec<u8>> {
    let payload = bincode::serde::encode_to_vec(se, bincode::config::standard())?;
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(key);
    out.extend_from_slice(blake3::hash(&payload).as_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Why a file was not usable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Rejection {
    /// Not a superelement file.
    BadMagic,
    /// Another format version.
    Version(u32),
    /// Made from other inputs.
    Stale,
    /// Shorter than its header says.
    Truncated,
    /// Checksum mismatch (flipped bytes).
    Corrupt,
    /// The payload does not decode.
    Undecodable(String),
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::BadMagic => write!(f, "not a rotorcms superelement file"),
            Rejection::Version(v) => write!(f, "format version {v}, expected {FORMAT_VERSION}"),
            Rejection::Stale => write!(f, "made from other inputs (content key differs)"),
            Rejection::Truncated => write!(f, "truncated"),
            Rejection::Corrupt => write!(f, "checksum mismatch (corrupt)"),
            Rejection::Undecodable(e) => write!(f, "payload does not decode: {e}"),
        }
    }
}

/// Decode a file, checking everything; `expected_key` None accepts any key.
pub fn decode(bytes: &[u8], expected_key: Option<&[u8; 32]>) -> Result<(Superelement, [u8; 32]), Rejection> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(if bytes.len() < 12 && bytes.starts_with(&MAGIC[..bytes.len().min(8)]) && !bytes.is_empty() {
            Rejection::Truncated
        } else {
            Rejection::BadMagic
        });
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != FORMAT_VERSION {
        return Err(Rejection::Version(version));
    }
    if bytes.len() < HEADER_LEN {
        return Err(Rejection::Truncated);
    }
    let mut key = [0u8; 32];
    key.copy_from_slice(&bytes[12..44]);
    if let Some(k) = expected_key {
        if &key != k {
            return Err(Rejection::Stale);
        }
    }
    let mut sum = [0u8; 32];
    sum.copy_from_slice(&bytes[44..76]);
    let mut len_b = [0u8; 8];
    len_b.copy_from_slice(&bytes[76..84]);
    let len = u64::from_le_bytes(len_b) as usize;
    let payload = &bytes[HEADER_LEN..];
    if payload.len() < len {
        return Err(Rejection::Truncated);
    }
    if payload.len() > len || blake3::hash(payload).as_bytes() != &sum {
        return Err(Rejection::Corrupt);
    }
    let (se, _) = bincode::serde::decode_from_slice::<Superelement, _>(payload, bincode::config::standard())
        .map_err(|e| Rejection::Undecodable(e.to_string()))?;
    Ok((se, key))
}

/// Read and check a superelement file.
pub fn read_file(path: &Path, expected_key: Option<&[u8; 32]>) -> anyhow::Result<Result<Superelement, Rejection>> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    Ok(decode(&bytes, expected_key).map(|(se, _)| se))
}

/// Write a superelement file atomically.
pub fn write_file(path: &Path, se: &Superelement, key: &[u8; 32]) -> anyhow::Result<()> {
    if let Some(d) = path.parent() {
        if !d.as_os_str().is_empty() {
            std::fs::create_dir_all(d).map_err(|e| anyhow::anyhow!("creating {}: {e}", d.display()))?;
        }
    }
    let bytes = encode(se, key)?;
    crate::atomic_write::write_atomic(path, &bytes).map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
}

/// Where a cached superelement lives.
pub fn cache_path(dir: &Path, name: &str, key: &[u8; 32]) -> PathBuf {
    let safe: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' }).collect();
    dir.join(format!("{safe}-{}.rcse", &key_hex(key)[..16]))
}

/// How a cached reduction was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CacheOutcome {
    /// Read from a valid cache file.
    Hit,
    /// Not cached yet: reduced and stored.
    Built,
    /// A cache file existed but was rejected (warned): reduced and overwritten.
    Rebuilt,
}

/// Get the superelement for these inputs from `dir`, reducing (and storing) it when absent
/// or unusable. Rejected files are reported through `warn`.
pub fn cached_reduce(
    dir: &Path,
    name: &str,
    mesh: &Mesh,
    interfaces: &[Interface],
    settings: &ReductionSettings,
    warn: &dyn Fn(&str),
    progress: &dyn Fn(&str),
) -> anyhow::Result<(Superelement, CacheOutcome, PathBuf)> {
    let key = content_key(mesh, interfaces, settings);
    let path = cache_path(dir, name, &key);
    let mut outcome = CacheOutcome::Built;
    if path.exists() {
        match std::fs::read(&path) {
            Ok(bytes) => match decode(&bytes, Some(&key)) {
                Ok((se, _)) => return Ok((se, CacheOutcome::Hit, path)),
                Err(r) => {
                    warn(&format!("cache file {} rejected ({r}); rebuilding", path.display()));
                    outcome = CacheOutcome::Rebuilt;
                }
            },
            Err(e) => {
                warn(&format!("cache file {} unreadable ({e}); rebuilding", path.display()));
                outcome = CacheOutcome::Rebuilt;
            }
        }
    }
    let se = super::craig_bampton::reduce(name, mesh, interfaces, settings, progress)?;
    write_file(&path, &se, &key)?;
    Ok((se, outcome, path))
}
