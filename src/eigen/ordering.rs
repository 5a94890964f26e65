//! Fill-reducing ordering for the sparse Cholesky factorizations: AMD, with "hub" rows
//! (degree far above the mesh's typical degree) ordered last.
//!
//! Why: a distributing coupling (rbe3) eliminated by transformation couples every DOF of its
//! seat with every other one, a clique of hundreds of DOFs. AMD's own dense-row test
//! (degree > 10 sqrt(n)) does not see such a clique on a 100k-DOF mesh, and plain AMD then
//! interleaves the clique with the mesh: the K_ii factor of the 106k-DOF tube with two rbe3
//! seats had 116 M entries against 57 M for the same mesh without couplings. Treating the
//! hubs as dense (AMD removes them and orders them last) restores the mesh ordering; the
//! clique then only fills its own dense trailing block.

use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd::Control;

/// A row is a hub when its degree exceeds this multiple of the median degree. Solid meshes
/// have a max/median degree ratio of about 2 (C3D20) to 3 (C3D10); coupling cliques of a
/// seat ring are 5-10x the median.
const HUB_OVER_MEDIAN: f64 = 4.0;

/// Degrees (off-diagonal entries per row and column) of the symmetric matrix whose lower
/// triangle is `pattern`.
pub fn degrees(pattern: SymbolicSparseColMatRef<'_, usize>) -> Vec<usize> {
    let n = pattern.ncols();
    let mut d = vec![0usize; n];
    for j in 0..n {
        for i in pattern.row_idx_of_col(j) {
            if i > j {
                d[i] += 1;
                d[j] += 1;
            }
        }
    }
    d
}

/// AMD parameters for `pattern` (lower triangle of a symmetric matrix): the default unless
/// the pattern has hub rows, whose degree then marks them dense so that AMD orders them last.
/// Returns the parameters and the number of hub rows.
pub fn amd_control(pattern: SymbolicSparseColMatRef<'_, usize>) -> (Control, usize) {
    let n = pattern.ncols();
    let default = Control::default();
    if n < 1000 {
        return (default, 0);
    }
    let deg = degrees(pattern);
    let mut sorted = deg.clone();
    sorted.sort_unstable();
    let median = sorted[n / 2].max(1) as f64;
    let threshold = HUB_OVER_MEDIAN * median;
    let hubs = deg.iter().filter(|&&d| d as f64 > threshold).count();
    // AMD's own test is degree > dense * sqrt(n); only lower it, and only when hubs exist.
    let dense = threshold / (n as f64).sqrt();
    if hubs == 0 || dense >= default.dense {
        return (default, 0);
    }
    (Control { dense, ..default }, hubs)
}
