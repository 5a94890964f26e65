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
}
