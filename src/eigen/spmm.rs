//! Products of a symmetric sparse matrix with a block of vectors, for the Lanczos iteration.
//!
//! faer's CSC product scatters each column into the result, one right-hand side at a time.
//! For a symmetric matrix stored in full, row i of the product is column i of the matrix
//! dotted with the block, so every stored entry gathers a contiguous row of a row-major copy
//! of the block: all right-hand sides at once, and columns split over threads without
//! write conflicts.

use faer::sparse::SparseColMatRef;
use faer::{Mat, MatRef};
use rayon::prelude::*;

/// Columns per parallel task.
const CHUNK: usize = 512;

/// `A x` for a symmetric `a` in full (both triangles) compressed storage.
pub fn symmetric_times_block(a: SparseColMatRef<'_, usize, f64>, x: MatRef<'_, f64>) -> Mat<f64> {
    let (n, b) = (x.nrows(), x.ncols());
    let mut xr = vec![0.0; n * b];
    for j in 0..b {
        for i in 0..n {
            xr[i * b + j] = x[(i, j)];
        }
    }
    let col_ptr = a.col_ptr();
    let col_nnz = a.col_nnz();
    let rows = a.row_idx();
    let vals = a.val();
    let mut yr = vec![0.0; n * b];
    if b > 0 {
        yr.par_chunks_mut(CHUNK * b).enumerate().for_each(|(c, ych)| {
            for (local, acc) in ych.chunks_mut(b).enumerate() {
                let i = c * CHUNK + local;
                let start = col_ptr[i];
                let end = match col_nnz {
                    Some(nz) => start + nz[i],
                    None => col_ptr[i + 1],
                };
                for p in start..end {
                    let v = vals[p];
                    let xrow = &xr[rows[p] * b..rows[p] * b + b];
                    for (y, xv) in acc.iter_mut().zip(xrow) {
                        *y += v * xv;
                    }
                }
            }
        });
    }
    Mat::from_fn(n, b, |i, j| yr[i * b + j])
}


/// A square sparse matrix stored as the dense blocks of its block-diagonal structure (the
/// finest partition into contiguous index ranges with no entry outside the blocks), small
/// neighbouring blocks merged. The mass matrix of an assembled system of superelements is of
/// this kind: one dense block per part, 6 x 6 per rigid body.
#[derive(Debug, Clone)]
pub struct BlockDiagonal {
    n: usize,
    /// (first index, dense block).
    blocks: Vec<(usize, Mat<f64>)>,
}

/// Blocks smaller than this are merged with their successors (one dense product each).
const MIN_BLOCK: usize = 48;

impl BlockDiagonal {
    /// The block-diagonal form of `a` (both triangles stored); None when `a` is not square or
    /// its dense blocks would hold more than `max_dense_len` entries (checked before anything
    /// is allocated: a part's mass matrix is one block of the whole dimension).
    pub fn of(a: SparseColMatRef<'_, usize, f64>, max_dense_len: usize) -> Option<Self> {
        let n = a.nrows();
        if a.ncols() != n {
            return None;
        }
        // A block ends at j when no column up to j reaches below j (and no row: the reach
        // of a column covers both, rows above j are columns < j already seen).
        let mut bounds = Vec::new();
        let (mut start, mut reach) = (0usize, 0usize);
        for j in 0..n {
            let lo = a.row_idx_of_col(j).next().unwrap_or(j).min(j);
            let hi = a.row_idx_of_col(j).last().unwrap_or(j).max(j);
            // An entry above the current block joins the earlier blocks into this one.
            while lo < start {
                let (s, _) = bounds.pop()?;
                start = s;
            }
            reach = reach.max(hi);
            if reach == j {
                bounds.push((start, j + 1));
                start = j + 1;
                reach = j + 1;
            }
        }
        // Merge small blocks.
        let mut merged: Vec<(usize, usize)> = Vec::new();
        for (s, e) in bounds {
            match merged.last_mut() {
                Some(last) if last.1 - last.0 < MIN_BLOCK => last.1 = e,
                _ => merged.push((s, e)),
            }
        }
        let dense_len: usize = merged.iter().map(|&(s, e)| (e - s) * (e - s)).sum();
        if dense_len > max_dense_len {
            return None;
        }
        let mut blocks: Vec<(usize, Mat<f64>)> = merged.iter().map(|&(s, e)| (s, Mat::zeros(e - s, e - s))).collect();
        let mut bi = 0;
        for j in 0..n {
            while merged[bi].1 <= j {
                bi += 1;
            }
            let (s, blk) = &mut blocks[bi];
            for (i, v) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
                // Inside the block by construction.
                blk[(i - *s, j - *s)] += *v;
            }
        }
        Some(Self { n, blocks })
    }

    /// Number of stored dense entries.
    pub fn dense_len(&self) -> usize {
        self.blocks.iter().map(|(_, b)| b.nrows() * b.ncols()).sum()
    }

    /// Order of the matrix.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Sum of the diagonal entries.
    pub fn trace(&self) -> f64 {
        self.blocks.iter().map(|(_, b)| (0..b.nrows()).map(|i| b[(i, i)]).sum::<f64>()).sum()
    }

    /// Number of blocks.
    pub fn n_blocks(&self) -> usize {
        self.blocks.len()
    }

    /// `A x`, block by block (dense products).
    pub fn times(&self, x: MatRef<'_, f64>, par: faer::Par) -> Mat<f64> {
        assert_eq!(x.nrows(), self.n, "BlockDiagonal::times: dimension");
        let mut y = Mat::zeros(self.n, x.ncols());
        for (s, b) in &self.blocks {
            let r = b.nrows();
            faer::linalg::matmul::matmul(y.as_mut().subrows_mut(*s, r), faer::Accum::Replace, b.as_ref(), x.subrows(*s, r), 1.0, par);
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::sparse::{SparseColMat, Triplet};

    #[test]
    fn equals_the_dense_product() {
        let n = 1300;
        let mut t = Vec::new();
        for i in 0..n {
            t.push(Triplet::new(i, i, 4.0 + i as f64 * 1e-3));
            for d in [1usize, 7, 600] {
                if i + d < n {
                    let v = 1.0 / (1.0 + (i % 13) as f64 + d as f64);
                    t.push(Triplet::new(i + d, i, v));
                    t.push(Triplet::new(i, i + d, v));
                }
            }
        }
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &t).unwrap();
        let x = Mat::from_fn(n, 5, |i, j| ((i * 31 + j * 17) % 23) as f64 - 11.0);
        let y = symmetric_times_block(a.as_ref(), x.as_ref());
        let yd = a.to_dense() * &x;
        let err = (&y - &yd).norm_max();
        assert!(err < 1e-12 * yd.norm_max(), "{err}");
    }

    #[test]
    fn block_diagonal_equals_the_sparse_product() {
        // Blocks 0..3, 3..103 (dense), 103..104, 104..300 (banded), 300..301, and an entry
        // (150, 120) inside the banded block.
        let mut t = Vec::new();
        let sym = |i: usize, j: usize, v: f64, t: &mut Vec<Triplet<usize, usize, f64>>| {
            t.push(Triplet::new(i, j, v));
            if i != j {
                t.push(Triplet::new(j, i, v));
            }
        };
        for i in 0..3 {
            sym(i, i, 2.0 + i as f64, &mut t);
        }
        for i in 3..103 {
            for j in 3..=i {
                sym(i, j, 1.0 / (1.0 + (i - j) as f64), &mut t);
            }
        }
        sym(103, 103, 7.0, &mut t);
        for i in 104..300 {
            sym(i, i, 3.0, &mut t);
            if i + 1 < 300 {
                sym(i + 1, i, -0.5, &mut t);
            }
        }
        sym(150, 120, 0.25, &mut t);
        sym(300, 300, 1.5, &mut t);
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(301, 301, &t).unwrap();
        let bd = BlockDiagonal::of(a.as_ref(), usize::MAX).unwrap();
        // 0..3 merged into 3..103 (small blocks join their successor), 103..104 into
        // 104..300, and the last 1 x 1: 103^2 + 197^2 + 1 entries.
        assert_eq!(bd.n_blocks(), 3);
        assert_eq!(bd.dense_len(), 103 * 103 + 197 * 197 + 1);
        let x = Mat::from_fn(301, 4, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
        let y = bd.times(x.as_ref(), faer::Par::Seq);
        let yd = a.to_dense() * &x;
        assert!((&y - &yd).norm_max() < 1e-12 * yd.norm_max());
        // An entry that couples the first and the last index: one block.
        sym(300, 0, 0.1, &mut t);
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(301, 301, &t).unwrap();
        let bd = BlockDiagonal::of(a.as_ref(), usize::MAX).unwrap();
        assert_eq!(bd.n_blocks(), 1);
        // Over the limit: refused before the 301^2 block is allocated.
        assert!(BlockDiagonal::of(a.as_ref(), 301 * 301 - 1).is_none());
        let yd = a.to_dense() * &x;
        assert!((&bd.times(x.as_ref(), faer::Par::Seq) - &yd).norm_max() < 1e-12 * yd.norm_max());
    }
}
