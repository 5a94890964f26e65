//! A dense matrix of a superelement file that stays on disk until first use.
//!
//! The recovery operator and the floating-frame invariants P_ab are most of a superelement
//! file (690 of 800 MB for the default coring tool) while modes, Campbell diagrams and FRFs
//! never touch them. They are stored as raw little-endian sections after the bincode payload;
//! the file's checksum is verified when it is opened, and each section again (its own blake3
//! hash, kept in the payload) when it is read, so a file changed in between is caught.

use super::dense::DenseMatrix;
use serde::de::Error as _;
use serde::ser::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

/// Where the entries of a matrix not yet read live.
#[derive(Debug, Clone)]
struct Source {
    path: Arc<PathBuf>,
    offset: u64,
}

/// A dense matrix loaded on first access (or held in memory from the start).
#[derive(Debug, Clone)]
pub struct LazyMatrix {
    nrows: usize,
    ncols: usize,
    /// blake3 of the little-endian entries (set when read from a file).
    hash: Option<[u8; 32]>,
    cell: OnceLock<DenseMatrix>,
    source: Option<Source>,
}

impl Default for LazyMatrix {
    fn default() -> Self {
        LazyMatrix::from(DenseMatrix::default())
    }
}

impl From<DenseMatrix> for LazyMatrix {
    fn from(m: DenseMatrix) -> Self {
        let cell = OnceLock::new();
        let (nrows, ncols) = (m.nrows, m.ncols);
        let _ = cell.set(m);
        LazyMatrix { nrows, ncols, hash: None, cell, source: None }
    }
}

/// The entries of a matrix as little-endian bytes (the section format).
pub fn section_bytes(m: &DenseMatrix) -> Vec<u8> {
    let mut out = Vec::with_capacity(m.data.len() * 8);
    for x in &m.data {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}

fn matrix_from_section(nrows: usize, ncols: usize, bytes: &[u8]) -> DenseMatrix {
    let data = bytes.chunks_exact(8).map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect();
    DenseMatrix { nrows, ncols, data }
}

impl LazyMatrix {
    /// Rows.
    pub fn nrows(&self) -> usize {
        self.nrows
    }

    /// Columns.
    pub fn ncols(&self) -> usize {
        self.ncols
    }

    /// Bytes of the section in a superelement file.
    pub fn section_len(&self) -> u64 {
        (self.nrows * self.ncols * 8) as u64
    }

    /// Whether the entries are in memory.
    pub fn is_loaded(&self) -> bool {
        self.cell.get().is_some()
    }

    /// The matrix, reading (and checking) its section of the superelement file on first use.
    pub fn get(&self) -> anyhow::Result<&DenseMatrix> {
        if let Some(m) = self.cell.get() {
            return Ok(m);
        }
        let src = self
            .source
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("matrix {}x{} has neither entries nor a file to read them from", self.nrows, self.ncols))?;
        let path = src.path.as_path();
        let stale = || {
            format!(
                "superelement file {}: the section at byte {} no longer matches the file that was checked when it was opened; delete the file to rebuild it",
                path.display(),
                src.offset
            )
        };
        let mut f = std::fs::File::open(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
        f.seek(SeekFrom::Start(src.offset)).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
        let mut bytes = vec![0u8; self.section_len() as usize];
        f.read_exact(&mut bytes).map_err(|_| anyhow::anyhow!("{}", stale()))?;
        if self.hash.is_some_and(|h| blake3::hash(&bytes).as_bytes() != &h) {
            anyhow::bail!("{}", stale());
        }
        let _ = self.cell.set(matrix_from_section(self.nrows, self.ncols, &bytes));
        self.cell.get().ok_or_else(|| anyhow::anyhow!("{}", stale()))
    }

    /// Fill the entries from a section held in memory.
    pub(crate) fn fill_from_section(&mut self, bytes: &[u8]) {
        self.cell = OnceLock::new();
        let _ = self.cell.set(matrix_from_section(self.nrows, self.ncols, bytes));
    }

    /// Point the matrix at its section of a checked file (entries read on first use).
    pub(crate) fn attach(&mut self, path: Arc<PathBuf>, offset: u64) {
        self.source = Some(Source { path, offset });
    }
}

impl PartialEq for LazyMatrix {
    fn eq(&self, other: &Self) -> bool {
        self.nrows == other.nrows
            && self.ncols == other.ncols
            && match (self.get(), other.get()) {
                (Ok(a), Ok(b)) => a == b,
                _ => false,
            }
    }
}

impl Serialize for LazyMatrix {
    /// Only the shape and the section hash go into the payload; the entries are written as a
    /// raw section by the file encoder.
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let m = self.get().map_err(|e| S::Error::custom(e.to_string()))?;
        let hash = *blake3::hash(&section_bytes(m)).as_bytes();
        (self.nrows, self.ncols, hash).serialize(s)
    }
}

impl<'de> Deserialize<'de> for LazyMatrix {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let (nrows, ncols, hash) = <(usize, usize, [u8; 32])>::deserialize(d)?;
        if nrows.checked_mul(ncols).and_then(|n| n.checked_mul(8)).is_none() {
            return Err(D::Error::custom("matrix shape overflows"));
        }
        Ok(LazyMatrix { nrows, ncols, hash: Some(hash), cell: OnceLock::new(), source: None })
    }
}
