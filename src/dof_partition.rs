//! Partitions of a DOF set (kept/removed, interior/boundary) and the sparse sub-blocks they cut
//! from an assembled matrix: used to eliminate fixed DOFs and to split K into K_ii, K_ib.

use faer::sparse::SparseColMat;

/// A map from the full DOF numbering to a subset, in increasing order.
#[derive(Debug, Clone)]
pub struct DofSubset {
    /// Full DOF index of each subset DOF.
    pub full: Vec<usize>,
    /// Subset index of each full DOF, or `usize::MAX` when not in the subset.
    pub local: Vec<usize>,
}

impl DofSubset {
    /// The subset of `n` DOFs for which `keep` is true.
    pub fn from_mask(keep: &[bool]) -> Self {
        let mut local = vec![usize::MAX; keep.len()];
        let mut full = Vec::new();
        for (i, &k) in keep.iter().enumerate() {
            if k {
                local[i] = full.len();
                full.push(i);
            }
        }
        DofSubset { full, local }
    }

    /// The complement of this subset.
    pub fn complement(&self) -> Self {
        let mask: Vec<bool> = self.local.iter().map(|&l| l == usize::MAX).collect();
        Self::from_mask(&mask)
    }

    /// Number of DOFs in the subset.
    pub fn len(&self) -> usize {
        self.full.len()
    }

    /// True when the subset is empty.
    pub fn is_empty(&self) -> bool {
        self.full.is_empty()
    }

    /// Scatter a subset vector into a full-length vector (zeros elsewhere).
    pub fn expand(&self, v: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.local.len()];
        for (i, &f) in self.full.iter().enumerate() {
            out[f] = v[i];
        }
        out
    }
}

/// The block A[rows, cols] of a sparse matrix as a new sparse matrix.
pub fn sub_block(
    a: &SparseColMat<usize, f64>,
    rows: &DofSubset,
    cols: &DofSubset,
) -> SparseColMat<usize, f64> {
    let col_ptr = a.symbolic().col_ptr();
    let row_idx = a.symbolic().row_idx();
    let val = a.val();
    // Straight into compressed columns (no triplet sort): each source column has distinct
    // rows, so the picked entries of a column are distinct; they are sorted only when the
    // row map does not preserve the order.
    let mut cp = Vec::with_capacity(cols.len() + 1);
    cp.push(0usize);
    let mut ri: Vec<usize> = Vec::new();
    let mut vals: Vec<f64> = Vec::new();
    let mut buf: Vec<(usize, f64)> = Vec::new();
    for &j in &cols.full {
        buf.clear();
        for p in col_ptr[j]..col_ptr[j + 1] {
            let ir = rows.local[row_idx[p]];
            if ir != usize::MAX {
                buf.push((ir, val[p]));
            }
        }
        if !buf.windows(2).all(|w| w[0].0 < w[1].0) {
            buf.sort_unstable_by_key(|e| e.0);
        }
        ri.extend(buf.iter().map(|e| e.0));
        vals.extend(buf.iter().map(|e| e.1));
        cp.push(ri.len());
    }
    // Indices come from a valid matrix and are in range and sorted by construction.
    let sym = faer::sparse::SymbolicSparseColMat::new_checked(rows.len(), cols.len(), cp, None, ri);
    SparseColMat::new(sym, vals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::sparse::Triplet;

    #[test]
    fn sub_block_picks_entries() {
        let t: Vec<_> = (0..4)
            .flat_map(|i| (0..4).map(move |j| Triplet::new(i, j, (10 * i + j) as f64)))
            .collect();
        let a = SparseColMat::try_new_from_triplets(4, 4, &t).unwrap();
        let r = DofSubset::from_mask(&[true, false, true, false]);
        let c = r.complement();
        let b = sub_block(&a, &r, &c);
        let d = b.to_dense();
        assert_eq!(d[(0, 0)], 1.0);
        assert_eq!(d[(1, 1)], 23.0);
    }
}
