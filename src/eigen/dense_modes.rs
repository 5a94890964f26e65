//! Lowest modes of an assembled system of dense superelement blocks, K x = lambda M x, by
//! block Lanczos on K^-1 M with every kernel dense.
//!
//! In a Craig-Bampton assembly the stiffness of a part's fixed-interface modal coordinates is
//! diagonal and uncoupled (K_bm = 0), while the mass couples them to the interface (M_bm
//! dense). The matrix K - sigma M that the general solver ([`super::lanczos`]) factors at its
//! small negative shift therefore has the fill of M (86 % dense for the default machine), but
//! K itself splits into a diagonal part (the modal coordinates, inverted entry by entry) and
//! the coupled interface/rigid-body DOFs, whose block is factored once, dense, by Cholesky.
//! With shift zero (K positive definite: a grounded system) the operator K^-1 M is applied to
//! a whole block of vectors at once: M as its dense diagonal blocks ([`BlockDiagonal`], one
//! matrix product per part) and K^-1 as two blocked triangular solves of the coupled block.
//!
//! The iteration is block Lanczos in the M inner product with full reorthogonalization (two
//! classical Gram-Schmidt passes, Cholesky QR twice for the new block), the projected
//! operator `T = V^T M K^-1 M V` formed explicitly, and the residual of every Ritz pair
//! estimated exactly from the coupling of the last block, `||R s_last||` (M norm). It runs
//! without restart: when the basis would exceed its cap, or K is not positive definite, or a
//! block loses rank, it returns `None` and the caller uses the general solver. Everything is
//! sequential and seeded, so the result is the same bits on any number of threads.

use super::factor::{SymFactor, SymbolicFactor};
use super::spmm::BlockDiagonal;
use anyhow::{Result, anyhow};
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::sparse::SparseColMatRef;
use faer::{Accum, Mat, MatRef, Par};

/// Options of [`lowest_modes`].
#[derive(Debug, Clone)]
pub struct DenseModesOptions {
    /// Number of modes.
    pub n_modes: usize,
    /// Relative tolerance on the Ritz residual of K^-1 M (M norm, relative to theta); 1e-8
    /// as the system's general solver uses (eigenvalue errors of order tol^2).
    pub tol: f64,
    /// Block size (16: measured fastest of 10, 12, 16, 20 on the default machine, 3350 DOFs,
    /// 30 modes: fewer passes over the factor and M per vector, a larger basis).
    pub block: usize,
    /// Largest basis (columns); beyond it the solver gives up (`None`).
    pub max_basis: usize,
}

impl Default for DenseModesOptions {
    fn default() -> Self {
        Self { n_modes: 10, tol: 1e-8, block: 16, max_basis: 400 }
    }
}

/// Converged lowest eigenpairs.
#[derive(Debug, Clone)]
pub struct DenseModes {
    /// Eigenvalues lambda = omega^2, ascending.
    pub eigenvalues: Vec<f64>,
    /// M-orthonormal eigenvectors (columns).
    pub vectors: Mat<f64>,
    /// Estimated relative residuals `||K^-1 M x - x / lambda||_M * lambda`.
    pub residuals: Vec<f64>,
    /// Basis size at convergence.
    pub basis: usize,
    /// Entries of the stiffness factor.
    pub factor_nnz: usize,
}

/// Analyses kept by [`analysis_of`] (most recent last).
const KEPT: usize = 4;

/// The union pattern of K and M and the symbolic factorization of `K - sigma M` on it.
type Analysis = std::sync::Arc<(super::factor::ShiftedPattern, SymbolicFactor)>;

static ANALYSES: std::sync::Mutex<Vec<([u8; 32], Analysis)>> = std::sync::Mutex::new(Vec::new());

/// The union pattern of `k` and `m` and its symbolic Cholesky analysis (lower triangle),
/// reused within the process for the same patterns (key: blake3 of the dimensions, column
/// pointers and row indices of both; the ordering depends on the patterns only, so reuse
/// gives the same bits). The ordering is the better (fewer factor entries) of AMD without
/// dense-row detection and the static minimum-degree order.
///
/// Why: AMD's default treats rows of degree above 10 sqrt(n) as dense and orders them last,
/// together. In an assembly of superelements every DOF of a large part is such a row (its
/// dense block), so the chuck's and the core bit's DOFs formed one trailing dense block. The
/// static degree order (ascending degree, then index) puts each part's DOFs that no connector
/// touches (simplicial: their neighbours are their part's clique) before the connected ones:
/// 4.55 M factor entries against 4.87-4.90 M (AMD, with or without dense rows) for the
/// default machine.
fn analysis_of(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>) -> Result<Analysis> {
    let mut h = blake3::Hasher::new();
    for a in [k, m] {
        h.update(&(a.nrows() as u64).to_le_bytes());
        let ptr: Vec<u8> = a.col_ptr().iter().flat_map(|&p| (p as u64).to_le_bytes()).collect();
        h.update(&ptr);
        if let Some(nz) = a.col_nnz() {
            let nz: Vec<u8> = nz.iter().flat_map(|&p| (p as u64).to_le_bytes()).collect();
            h.update(&nz);
        }
        let rows: Vec<u8> = a.row_idx().iter().flat_map(|&i| (i as u32).to_le_bytes()).collect();
        h.update(&rows);
    }
    let key = *h.finalize().as_bytes();
    if let Ok(list) = ANALYSES.lock() {
        if let Some((_, s)) = list.iter().find(|(kk, _)| *kk == key) {
            return Ok(s.clone());
        }
    }
    let pat = super::factor::ShiftedPattern::new(k, m)?;
    let p = pat.pattern();
    let control = faer::sparse::linalg::amd::Control { dense: -1.0, ..Default::default() };
    let amd = SymbolicFactor::analyze_with(p, control)?;
    let n = p.nrows();
    let deg = super::ordering::degrees(p);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&j| (deg[j], j));
    let by_degree = SymbolicFactor::analyze_ordered(p, &order)?;
    if std::env::var_os("ROTORCMS_VERBOSE").is_some() {
        eprintln!("dense_modes: factor entries: AMD {}, static degree order {}", amd.factor_nnz(), by_degree.factor_nnz());
    }
    let s = if by_degree.factor_nnz() < amd.factor_nnz() { by_degree } else { amd };
    let a: Analysis = std::sync::Arc::new((pat, s));
    if let Ok(mut list) = ANALYSES.lock() {
        if !list.iter().any(|(kk, _)| *kk == key) {
            if list.len() >= KEPT {
                list.remove(0);
            }
            list.push((key, a.clone()));
        }
    }
    Ok(a)
}

/// (K - sigma M)^-1 for a positive definite K - sigma M: supernodal Cholesky (sequential) with
/// the ordering of [`analysis_of`].
struct StiffnessInverse {
    factor: SymFactor,
}

impl StiffnessInverse {
    /// (K - sigma M)^-1; None when it is not (numerically) positive definite.
    fn new(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>, sigma: f64) -> Result<Option<Self>> {
        let an = analysis_of(k, m)?;
        let a = an.0.shifted(k, m, sigma)?;
        let mut factor = SymFactor::empty_llt(&an.1, Par::Seq);
        if factor.refactor_llt(a.as_ref()).is_err() {
            return Ok(None);
        }
        Ok(Some(Self { factor }))
    }

    /// Factor entries.
    fn nnz(&self) -> usize {
        self.factor.symbolic().factor_nnz()
    }

    /// K^-1 x for a block x.
    fn solve(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        let mut y = x.to_owned();
        self.factor.solve_in_place(y.as_mut());
        y
    }
}

/// Deterministic start block: splitmix64 of the position, uniform in [-1, 1).
fn start_block(n: usize, b: usize) -> Mat<f64> {
    Mat::from_fn(n, b, |i, j| {
        let mut z = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64).wrapping_add(0x5EED).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    })
}

/// `a^T b` (sequential).
fn tmul(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut c = Mat::zeros(a.ncols(), b.ncols());
    matmul(c.as_mut(), Accum::Replace, a.transpose(), b, 1.0, Par::Seq);
    c
}

/// `x -= a c` (sequential).
fn sub_mul(x: faer::MatMut<'_, f64>, a: MatRef<'_, f64>, c: MatRef<'_, f64>) {
    matmul(x, Accum::Add, a, c, -1.0, Par::Seq);
}

/// M-orthonormalize the block `x` (with `mx = M x`) against the first `k` columns of `v`
/// (with `mv = M v`) and within itself: two Gram-Schmidt passes, Cholesky QR twice.
/// Returns (q, M q, R) with x_projected = q R, or None when the block has lost rank.
fn orthonormalize(mut x: Mat<f64>, mut mx: Mat<f64>, v: MatRef<'_, f64>, mv: MatRef<'_, f64>) -> Option<(Mat<f64>, Mat<f64>, Mat<f64>)> {
    let b = x.ncols();
    let scale0 = tmul(x.as_ref(), mx.as_ref()).norm_max();
    if v.ncols() > 0 {
        for _ in 0..2 {
            let c = tmul(mv, x.as_ref());
            sub_mul(x.as_mut(), v, c.as_ref());
            sub_mul(mx.as_mut(), mv, c.as_ref());
        }
    }
    let mut r_total = Mat::<f64>::identity(b, b);
    for pass in 0..2 {
        let g = tmul(x.as_ref(), mx.as_ref());
        let gs = Mat::from_fn(b, b, |i, j| 0.5 * (g[(i, j)] + g[(j, i)]));
        // Rank loss: the projected block is (numerically) inside the basis.
        if pass == 0 && (0..b).any(|i| !(gs[(i, i)] > 1e-20 * scale0)) {
            return None;
        }
        let llt = gs.llt(faer::Side::Lower).ok()?;
        let l = llt.L();
        // q = x L^-T: q^T = L^-1 x^T.
        let mut xt = x.transpose().to_owned();
        solve_lower_triangular_in_place(l, xt.as_mut(), Par::Seq);
        let mut mxt = mx.transpose().to_owned();
        solve_lower_triangular_in_place(l, mxt.as_mut(), Par::Seq);
        x = xt.transpose().to_owned();
        mx = mxt.transpose().to_owned();
        // R = L^T R_previous.
        let mut r = Mat::zeros(b, b);
        matmul(r.as_mut(), Accum::Replace, l.transpose(), r_total.as_ref(), 1.0, Par::Seq);
        r_total = r;
    }
    Some((x, mx, r_total))
}

/// The `n_modes` lowest eigenpairs of K x = lambda M x, K and M given sparse (full storage),
/// M also as its dense diagonal blocks `m` (for the products). `Ok(None)` when this solver does not apply (see the module
/// doc); the caller then uses the general solver.
pub fn lowest_modes(k: SparseColMatRef<'_, usize, f64>, m_sparse: SparseColMatRef<'_, usize, f64>, m: &BlockDiagonal, opts: &DenseModesOptions) -> Result<Option<DenseModes>> {
    let n = k.nrows();
    if k.ncols() != n || m.n() != n {
        return Err(anyhow!("dense_modes: K is {}x{}, M of order {}", k.nrows(), k.ncols(), m.n()));
    }
    let want = opts.n_modes.max(1).min(n);
    let b = opts.block.max(1).min(n);
    let cap = opts.max_basis.min(n);
    if want + b > cap {
        return Ok(None);
    }
    let verbose = std::env::var_os("ROTORCMS_VERBOSE").is_some();
    let t_start = std::time::Instant::now();
    // trace(K) / trace(M), the scale of the shift and of the rigid-mode test below.
    let tr_k: f64 = (0..n).map(|j| k.row_idx_of_col(j).zip(k.val_of_col(j)).filter(|(i, _)| *i == j).map(|(_, v)| *v).sum::<f64>()).sum();
    let lscale = tr_k / m.trace();
    // The general solver's shift (`lanczos::solve_generalized` default): K - sigma M is far
    // better conditioned than K when stiff connectors hold soft modes (1e13 against 4e2 here).
    let sigma = -1e-8 * lscale;
    let Some(kinv) = StiffnessInverse::new(k, m_sparse, sigma)? else {
        return Ok(None);
    };
    let t_factor = t_start.elapsed().as_secs_f64();
    let (mut t_solve, mut t_mass, mut t_orth, mut t_rr) = (0.0, 0.0, 0.0, 0.0);
    let mut v = Mat::<f64>::zeros(n, cap);
    let mut mv = Mat::<f64>::zeros(n, cap);
    let mut t = Mat::<f64>::zeros(cap, cap);
    // Start block K^-1 M (random): without components in the stiff directions (tied
    // contact, stiff connectors: eigenvalues ~1e13 here). A random start keeps them in every
    // Ritz vector at the level of the residual in the M norm, which K multiplies into a true
    // residual ||K x - lambda M x|| of 1e5 (measured); after this step they are gone.
    let r0 = start_block(n, b);
    let x0 = kinv.solve(m.times(r0.as_ref(), Par::Seq).as_ref());
    let mx0 = m.times(x0.as_ref(), Par::Seq);
    let Some((q, mq, _)) = orthonormalize(x0, mx0, v.as_ref().subcols(0, 0), mv.as_ref().subcols(0, 0)) else {
        return Ok(None);
    };
    v.as_mut().subcols_mut(0, b).copy_from(&q);
    mv.as_mut().subcols_mut(0, b).copy_from(&mq);
    let mut used = b;
    let mut j0 = 0;
    loop {
        let bj = used - j0;
        // W = (K - sigma M)^-1 M V_last.
        let t0 = std::time::Instant::now();
        let w = kinv.solve(mv.as_ref().subcols(j0, bj));
        t_solve += t0.elapsed().as_secs_f64();
        let t0 = std::time::Instant::now();
        let mw = m.times(w.as_ref(), Par::Seq);
        t_mass += t0.elapsed().as_secs_f64();
        let t0 = std::time::Instant::now();
        // T[.., last] = V^T M W (and its transpose).
        let tc = tmul(mv.as_ref().subcols(0, used), w.as_ref());
        for jj in 0..bj {
            for i in 0..used {
                t[(i, j0 + jj)] = tc[(i, jj)];
                t[(j0 + jj, i)] = tc[(i, jj)];
            }
        }
        // Residual block of the Krylov relation, orthonormalized: K^-1 M V = V T + Q R E^T.
        let next = orthonormalize(w, mw, v.as_ref().subcols(0, used), mv.as_ref().subcols(0, used));
        t_orth += t0.elapsed().as_secs_f64();
        let t0 = std::time::Instant::now();
        // Rayleigh-Ritz.
        let ts = Mat::from_fn(used, used, |i, j| 0.5 * (t[(i, j)] + t[(j, i)]));
        let (theta, s) = super::dense::symmetric_eigen(ts.as_ref())?;
        // Largest theta first.
        let top: Vec<usize> = (0..used).rev().take(want).collect();
        t_rr += t0.elapsed().as_secs_f64();
        let (conv, res): (bool, Vec<f64>) = match &next {
            Some((_, _, r)) => {
                let mut all = true;
                let mut res = Vec::with_capacity(want);
                for &c in &top {
                    let sl = s.as_ref().subrows(j0, bj).col(c);
                    let mut nrm = 0.0;
                    for i in 0..bj {
                        let mut acc = 0.0;
                        for jj in 0..bj {
                            acc += r[(i, jj)] * sl[jj];
                        }
                        nrm += acc * acc;
                    }
                    let rel = nrm.sqrt() / theta[c].abs().max(f64::MIN_POSITIVE);
                    all &= theta[c] > 0.0 && rel <= opts.tol;
                    res.push(rel);
                }
                (all && top.len() == want, res)
            }
            // The Krylov space is invariant: the Ritz pairs are exact.
            None if used == n => (top.len() == want, vec![0.0; top.len()]),
            None => return Ok(None),
        };
        if conv {
            let sel = Mat::from_fn(used, want, |i, c| s[(i, top[c])]);
            let mut y = Mat::<f64>::zeros(n, want);
            matmul(y.as_mut(), Accum::Replace, v.as_ref().subcols(0, used), sel.as_ref(), 1.0, Par::Seq);
            let eigenvalues: Vec<f64> = top.iter().map(|&c| sigma + 1.0 / theta[c]).collect();
            // A singular K (free rigid-body motion) factors with a round-off pivot into a
            // meaningless huge theta: refuse eigenvalues that look like rigid modes (the
            // test of `lanczos::count_rigid_body_modes`, tighter), for the shifted solver.
            let top_l = eigenvalues[want - 1];
            if !(eigenvalues[0] > 1e-14 * lscale.abs() && eigenvalues[0] > 1e-8 * top_l) {
                return Ok(None);
            }
            if verbose {
                eprintln!("dense_modes: factor {t_factor:.3} s, solves {t_solve:.3} s, M products {t_mass:.3} s, orthogonalization {t_orth:.3} s, Rayleigh-Ritz {t_rr:.3} s, block {b}, basis {used}");
            }
            return Ok(Some(DenseModes { eigenvalues, vectors: y, residuals: res, basis: used, factor_nnz: kinv.nnz() }));
        }
        let Some((q, mq, _)) = next else { return Ok(None) };
        if used + b > cap {
            return Ok(None);
        }
        v.as_mut().subcols_mut(used, b).copy_from(&q);
        mv.as_mut().subcols_mut(used, b).copy_from(&mq);
        j0 = used;
        used += b;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::sparse::{SparseColMat, Triplet};

    /// A small Craig-Bampton-like system: two "parts" whose modal DOFs have diagonal
    /// stiffness and mass coupled to their interface DOFs, joined by a spring, checked
    /// against the dense generalized solver.
    #[test]
    fn equals_the_dense_solver() {
        let nb = 6; // interface DOFs per part
        let nm = 60; // modal DOFs per part
        let np = nb + nm;
        let n = 2 * np;
        let mut tk = Vec::new();
        let mut tm = Vec::new();
        for p in 0..2 {
            let o = p * np;
            for i in 0..nb {
                for j in 0..nb {
                    let v = if i == j { 4.0e4 } else { -1.0e4 / (1.0 + (i + j) as f64) };
                    tk.push(Triplet::new(o + i, o + j, v));
                    let mvv = if i == j { 2.0 } else { 0.1 / (1.0 + (i + j) as f64) };
                    tm.push(Triplet::new(o + i, o + j, mvv));
                }
            }
            for r in 0..nm {
                let i = o + nb + r;
                tk.push(Triplet::new(i, i, 1.0e4 * (1.0 + r as f64 + p as f64 * 0.37).powi(2)));
                tm.push(Triplet::new(i, i, 1.0));
                for c in 0..nb {
                    let v = 0.05 * (((r * 7 + c * 3 + p) % 11) as f64 - 5.0) / 5.0;
                    tm.push(Triplet::new(i, o + c, v));
                    tm.push(Triplet::new(o + c, i, v));
                }
            }
        }
        // Spring between interface DOF 0 of both parts, and a ground spring on part 0.
        for (i, j, v) in [(0, 0, 3e3), (np, np, 3e3), (0, np, -3e3), (np, 0, -3e3), (1, 1, 1e3)] {
            tk.push(Triplet::new(i, j, v));
        }
        let k = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &tk).unwrap();
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &tm).unwrap();
        let bd = BlockDiagonal::of(m.as_ref(), usize::MAX).unwrap();
        let opts = DenseModesOptions { n_modes: 12, block: 4, max_basis: n, tol: 1e-10 };
        let sol = lowest_modes(k.as_ref(), m.as_ref(), &bd, &opts).unwrap().expect("applies");
        let (lam, _) = crate::eigen::dense_generalized(k.to_dense().as_ref(), m.to_dense().as_ref()).unwrap();
        for (a, e) in sol.eigenvalues.iter().zip(&lam) {
            assert!((a - e).abs() <= 1e-11 * e.abs(), "{a} vs {e}");
        }
        // M-orthonormal vectors with K x = lambda M x.
        let x = &sol.vectors;
        let mx = m.as_ref() * x;
        let kx = k.as_ref() * x;
        let g = x.transpose() * &mx;
        assert!((&g - Mat::<f64>::identity(12, 12)).norm_max() < 1e-12);
        for j in 0..12 {
            let r: f64 = (0..n).map(|i| (kx[(i, j)] - sol.eigenvalues[j] * mx[(i, j)]).powi(2)).sum::<f64>().sqrt();
            let s: f64 = (0..n).map(|i| kx[(i, j)].powi(2)).sum::<f64>().sqrt();
            assert!(r <= 1e-8 * s, "mode {j}: residual {r} of {s}");
        }
    }

    /// A singular K (free-free system) is refused, for the general solver to handle.
    #[test]
    fn refuses_a_singular_stiffness() {
        let n = 40;
        let mut tk = Vec::new();
        let mut tm = Vec::new();
        for i in 0..n {
            tm.push(Triplet::new(i, i, 1.0));
            if i + 1 < n {
                for (a, b, v) in [(i, i, 1.0), (i + 1, i + 1, 1.0), (i, i + 1, -1.0), (i + 1, i, -1.0)] {
                    tk.push(Triplet::new(a, b, v));
                }
            }
        }
        let k = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &tk).unwrap();
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &tm).unwrap();
        let bd = BlockDiagonal::of(m.as_ref(), usize::MAX).unwrap();
        assert!(lowest_modes(k.as_ref(), m.as_ref(), &bd, &DenseModesOptions { n_modes: 4, block: 2, ..Default::default() }).unwrap().is_none());
    }
}
