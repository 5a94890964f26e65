//! Superelement files and the cache of reduced parts.
//!
//! File layout (version 3): 8-byte magic `RCMS-SE\0`, u32 format version (little endian),
//! 32-byte content key (blake3 of mesh, materials, interfaces and settings), 32-byte blake3
//! checksum of the body, u64 payload length, u64 sections length; the body is the bincode
//! payload followed by the raw little-endian sections of the bulk matrices (recovery operator,
//! P_ab; see [`super::lazy_matrix`]), which are read on first use. A file whose magic, version,
//! key, lengths or checksum do not match is never used: the caller rebuilds it (with a
//! warning) and overwrites it atomically.

use super::coupling::Interface;
use super::craig_bampton::{ReductionSettings, Superelement};
use crate::mesh::Mesh;
use std::path::{Path, PathBuf};

/// File magic.
pub const MAGIC: &[u8; 8] = b"RCMS-SE\0";
/// Bump when the payload layout or the reduction's meaning changes.
pub const FORMAT_VERSION: u32 = 3;
const HEADER_LEN: usize = 8 + 4 + 32 + 32 + 8 + 8;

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
    let mut sections = Vec::new();
    for m in se.sections() {
        sections.extend_from_slice(&super::lazy_matrix::section_bytes(m.get()?));
    }
    let mut h = blake3::Hasher::new();
    h.update(&payload);
    h.update(&sections);
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len() + sections.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(key);
    out.extend_from_slice(h.finalize().as_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&(sections.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    out.extend_from_slice(&sections);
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

/// The checked fields of a file header.
struct Header {
    key: [u8; 32],
    sum: [u8; 32],
    payload_len: u64,
    sections_len: u64,
}

/// Check the header (the first `HEADER_LEN` bytes, or all there are); `file_len` is the
/// length of the whole file.
fn parse_header(head: &[u8], file_len: u64, expected_key: Option<&[u8; 32]>) -> Result<Header, Rejection> {
    if head.len() < 12 || &head[..8] != MAGIC {
        return Err(if head.len() < 12 && head.starts_with(&MAGIC[..head.len().min(8)]) && !head.is_empty() {
            Rejection::Truncated
        } else {
            Rejection::BadMagic
        });
    }
    let version = u32::from_le_bytes([head[8], head[9], head[10], head[11]]);
    if version != FORMAT_VERSION {
        return Err(Rejection::Version(version));
    }
    if head.len() < HEADER_LEN {
        return Err(Rejection::Truncated);
    }
    let mut key = [0u8; 32];
    key.copy_from_slice(&head[12..44]);
    if let Some(k) = expected_key {
        if &key != k {
            return Err(Rejection::Stale);
        }
    }
    let mut sum = [0u8; 32];
    sum.copy_from_slice(&head[44..76]);
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&head[i..i + 8]);
        u64::from_le_bytes(b)
    };
    let (payload_len, sections_len) = (u64_at(76), u64_at(84));
    let body = payload_len.checked_add(sections_len).ok_or(Rejection::Corrupt)?;
    let have = file_len.saturating_sub(HEADER_LEN as u64);
    if have < body {
        return Err(Rejection::Truncated);
    }
    if have > body {
        return Err(Rejection::Corrupt);
    }
    Ok(Header { key, sum, payload_len, sections_len })
}

/// Decode the payload and check that the sections it announces fill `sections_len`.
fn decode_payload(payload: &[u8], sections_len: u64) -> Result<Superelement, Rejection> {
    let (se, _) = bincode::serde::decode_from_slice::<Superelement, _>(payload, bincode::config::standard())
        .map_err(|e| Rejection::Undecodable(e.to_string()))?;
    let announced: u64 = se.sections().iter().map(|m| m.section_len()).sum();
    if announced != sections_len {
        return Err(Rejection::Undecodable(format!("sections of {announced} bytes announced, {sections_len} stored")));
    }
    Ok(se)
}

/// Decode a file held in memory, checking everything and loading every section;
/// `expected_key` None accepts any key.
pub fn decode(bytes: &[u8], expected_key: Option<&[u8; 32]>) -> Result<(Superelement, [u8; 32]), Rejection> {
    let h = parse_header(&bytes[..bytes.len().min(HEADER_LEN)], bytes.len() as u64, expected_key)?;
    let body = &bytes[HEADER_LEN..];
    if blake3::hash(body).as_bytes() != &h.sum {
        return Err(Rejection::Corrupt);
    }
    let (payload, sections) = body.split_at(h.payload_len as usize);
    let mut se = decode_payload(payload, h.sections_len)?;
    let mut at = 0usize;
    for m in se.sections_mut() {
        let n = m.section_len() as usize;
        m.fill_from_section(&sections[at..at + n]);
        at += n;
    }
    Ok((se, h.key))
}

/// Files whose body checksum this process has verified, by (path, length, modification time,
/// inode): a design study opens the same superelement files once per variant.
static VERIFIED: std::sync::Mutex<Vec<(PathBuf, u64, std::time::SystemTime, u64)>> = std::sync::Mutex::new(Vec::new());

fn file_identity(path: &Path, md: &std::fs::Metadata) -> Option<(PathBuf, u64, std::time::SystemTime, u64)> {
    #[cfg(unix)]
    let ino = std::os::unix::fs::MetadataExt::ino(md);
    #[cfg(not(unix))]
    let ino = 0u64;
    Some((std::fs::canonicalize(path).ok()?, md.len(), md.modified().ok()?, ino))
}

/// Open and check a superelement file: the whole body is checksummed (streamed, nothing
/// kept) and the payload decoded; the bulk sections stay on disk until first use. A file
/// this process has already verified (same path, length, modification time and inode; an
/// atomic rewrite changes the inode) is not checksummed again.
pub fn open_file(path: &Path, expected_key: Option<&[u8; 32]>) -> anyhow::Result<Result<Superelement, Rejection>> {
    use std::io::Read;
    let io = |e: std::io::Error| anyhow::anyhow!("reading {}: {e}", path.display());
    let mut f = std::fs::File::open(path).map_err(io)?;
    let md = f.metadata().map_err(io)?;
    let file_len = md.len();
    let ident = file_identity(path, &md);
    let known = ident.as_ref().is_some_and(|id| VERIFIED.lock().map(|v| v.contains(id)).unwrap_or(false));
    let mut head = Vec::with_capacity(HEADER_LEN);
    (&mut f).take(HEADER_LEN as u64).read_to_end(&mut head).map_err(io)?;
    let h = match parse_header(&head, file_len, expected_key) {
        Ok(h) => h,
        Err(r) => return Ok(Err(r)),
    };
    let mut payload = vec![0u8; h.payload_len as usize];
    f.read_exact(&mut payload).map_err(io)?;
    if !known {
        let mut hasher = blake3::Hasher::new();
        hasher.update(&payload);
        let mut buf = vec![0u8; 1 << 22];
        let mut left = h.sections_len;
        while left > 0 {
            let n = (buf.len() as u64).min(left) as usize;
            f.read_exact(&mut buf[..n]).map_err(io)?;
            hasher.update(&buf[..n]);
            left -= n as u64;
        }
        if hasher.finalize().as_bytes() != &h.sum {
            return Ok(Err(Rejection::Corrupt));
        }
        if let (Some(id), Ok(mut v)) = (ident, VERIFIED.lock()) {
            if !v.contains(&id) {
                v.push(id);
            }
        }
    }
    let mut se = match decode_payload(&payload, h.sections_len) {
        Ok(se) => se,
        Err(r) => return Ok(Err(r)),
    };
    let shared = std::sync::Arc::new(path.to_path_buf());
    let mut at = (HEADER_LEN as u64) + h.payload_len;
    for m in se.sections_mut() {
        m.attach(shared.clone(), at);
        at += m.section_len();
    }
    Ok(Ok(se))
}

/// Read and check a superelement file, loading every section now.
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
        match open_file(&path, Some(&key)) {
            Ok(checked) => match checked {
                Ok(se) => return Ok((se, CacheOutcome::Hit, path)),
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
