//! The interior problem of a coupled part, solved without the coupling clique.
//!
//! An RBE3 seat eliminated by transformation makes six seat DOFs dependent on all the other
//! seat DOFs: in the interior matrix K_ii = T^T K T every seat DOF couples with every other
//! one, and that clique roughly doubles the Cholesky fill of a long tube (106k DOFs: 104 M
//! factor entries against 57 M without couplings), because the clique's rows end up in the
//! structure of every separator. Yet the clique is of low rank. Writing the interior columns
//! of T as P + I_D R (P selects the independent DOFs, I_D the m dependent ones, R their
//! m x n coefficients), with K_pD = K[P, D] and K_DD = K[D, D] of the mesh matrix:
//!
//!   K_ii = S + U W U^T,  S = P^T K P (the mesh matrix with the dependent DOFs pinned),
//!   U = [R^T, K_pD],  W = [[K_DD, I], [I, 0]].
//!
//! S has the plain mesh pattern and is positive definite (the six dependent DOFs of a seat
//! determine its rigid motion, so pinning them holds the part). Solves use Woodbury's
//! identity with the 2m x 2m capacitance C = W^-1 + U^T S^-1 U, and the Sturm count of
//! K_ii - sigma M_ii follows from Haynsworth's inertia additivity applied to
//! [[S_s, U_s], [U_s^T, -W_s^-1]] (S_s, U_s, W_s from K - sigma M):
//!
//!   neg(K_ii - sigma M_ii) = neg(S_s) + neg(-W_s^-1 - U_s^T S_s^-1 U_s) - m,
//!
//! since -W_s^-1 = [[0, -I], [-I, A_DD]] has exactly m negative eigenvalues.

use anyhow::{Result, bail};
use faer::sparse::SparseColMat;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Mat, MatMut};

use crate::dof_partition::DofSubset;
use crate::eigen::factor::{ShiftedPattern, SymFactor, SymbolicFactor};

/// Pinned sparse part plus low-rank coupling of an interior problem (see the module doc).
pub struct PinnedInterior {
    /// Interior dimension.
    n: usize,
    /// Number of dependent DOFs m.
    m: usize,
    /// S = P^T K P and P^T M P in the interior numbering (full storage).
    s_k: SparseColMat<usize, f64>,
    s_m: SparseColMat<usize, f64>,
    pattern: ShiftedPattern,
    symbolic: SymbolicFactor,
    /// Cholesky factor of S.
    s_factor: SymFactor,
    /// R^T (n x m), K_pD, M_pD (n x m), K_DD, M_DD (m x m).
    rt: Mat<f64>,
    k_pd: Mat<f64>,
    m_pd: Mat<f64>,
    k_dd: Mat<f64>,
    m_dd: Mat<f64>,
    /// Z = S^-1 U (n x 2m) and C^-1 (2m x 2m) at shift 0.
    z: Mat<f64>,
    c_inv: Mat<f64>,
}

/// The entries (interior index, coefficient) of each original DOF's row of T.
pub type InteriorRows = Vec<Vec<(usize, f64)>>;

impl PinnedInterior {
    /// Split the interior problem. `rows[o]` lists the interior columns of T's row for the
    /// original DOF `o`; `k`, `m` are the mesh matrices (original numbering, full storage).
    /// Returns `Ok(None)` when there is nothing to split (no dependent row) or the split does
    /// not apply (an interior DOF that no plain row selects, S not positive definite), so that
    /// the caller factors K_ii directly.
    pub fn new(rows: &InteriorRows, n: usize, k: &SparseColMat<usize, f64>, m: &SparseColMat<usize, f64>) -> Result<Option<Self>> {
        let n_orig = rows.len();
        let mut p_of_i = vec![usize::MAX; n];
        let mut i_of_o = vec![usize::MAX; n_orig];
        let mut d_of_o = vec![usize::MAX; n_orig];
        let mut dep: Vec<usize> = Vec::new();
        for (o, row) in rows.iter().enumerate() {
            match row.as_slice() {
                [] => {}
                [(i, v)] if *v == 1.0 && p_of_i[*i] == usize::MAX => {
                    p_of_i[*i] = o;
                    i_of_o[o] = *i;
                }
                _ => {
                    d_of_o[o] = dep.len();
                    dep.push(o);
                }
            }
        }
        let nd = dep.len();
        if nd == 0 || p_of_i.contains(&usize::MAX) {
            return Ok(None);
        }
        let sub = |a: &SparseColMat<usize, f64>| -> Result<SparseColMat<usize, f64>> {
            let mut rows_of = DofSubset { full: p_of_i.clone(), local: i_of_o.clone() };
            rows_of.full.shrink_to_fit();
            Ok(crate::dof_partition::sub_block(a, &rows_of, &rows_of))
        };
        let s_k = sub(k)?;
        let s_m = sub(m)?;
        let coupling = |a: &SparseColMat<usize, f64>| -> (Mat<f64>, Mat<f64>) {
            let (cp, ri, va) = (a.symbolic().col_ptr(), a.symbolic().row_idx(), a.val());
            let mut pd = Mat::<f64>::zeros(n, nd);
            let mut dd = Mat::<f64>::zeros(nd, nd);
            for (d, &o) in dep.iter().enumerate() {
                for p in cp[o]..cp[o + 1] {
                    let r = ri[p];
                    if i_of_o[r] != usize::MAX {
                        pd[(i_of_o[r], d)] += va[p];
                    } else if d_of_o[r] != usize::MAX {
                        dd[(d_of_o[r], d)] += va[p];
                    }
                }
            }
            (pd, dd)
        };
        let (k_pd, k_dd) = coupling(k);
        let (m_pd, m_dd) = coupling(m);
        let mut rt = Mat::<f64>::zeros(n, nd);
        for (d, &o) in dep.iter().enumerate() {
            for &(i, v) in &rows[o] {
                rt[(i, d)] += v;
            }
        }
        let pattern = ShiftedPattern::new(s_k.as_ref(), s_m.as_ref())?;
        let symbolic = SymbolicFactor::analyze(pattern.pattern())?;
        let s0 = pattern.shifted(s_k.as_ref(), s_m.as_ref(), 0.0)?;
        let Ok(s_factor) = SymFactor::cholesky(&symbolic, s0.as_ref()) else {
            return Ok(None);
        };
        drop(s0);
        let mut me = Self {
            n,
            m: nd,
            s_k,
            s_m,
            pattern,
            symbolic,
            s_factor,
            rt,
            k_pd,
            m_pd,
            k_dd,
            m_dd,
            z: Mat::zeros(0, 0),
            c_inv: Mat::zeros(0, 0),
        };
        let (u, w_inv) = me.low_rank(0.0);
        let mut z = u.clone();
        me.s_factor.solve_in_place(z.as_mut());
        // C mixes coefficients of R (order 1/seat size) with stiffness entries (order E h):
        // inverted as D (D C D)^-1 D after equilibration, by LU with full pivoting, so the
        // small-scale block keeps its digits.
        let c = sym(&(&w_inv + u.transpose() * &z));
        let (ce, d) = equilibrate(c);
        let (ev, _) = crate::eigen::dense::symmetric_eigen(ce.as_ref())?;
        let big = ev.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        if ev.iter().any(|&l| !(l.abs() > 1e-12 * big)) {
            return Ok(None);
        }
        let ce_inv = faer::linalg::solvers::DenseSolveCore::inverse(&ce.full_piv_lu());
        me.c_inv = Mat::from_fn(2 * nd, 2 * nd, |a, b| d[a] * ce_inv[(a, b)] * d[b]);
        me.z = z;
        Ok(Some(me))
    }

    /// Interior dimension.
    pub fn order(&self) -> usize {
        self.n
    }

    /// Number of dependent DOFs whose coupling is carried as the low-rank term.
    pub fn rank_half(&self) -> usize {
        self.m
    }

    /// Entries of the Cholesky factor of S.
    pub fn factor_nnz(&self) -> usize {
        self.symbolic.factor_nnz()
    }

    /// U and W^-1 of the split of K - sigma M.
    fn low_rank(&self, sigma: f64) -> (Mat<f64>, Mat<f64>) {
        let (n, m) = (self.n, self.m);
        let mut u = Mat::<f64>::zeros(n, 2 * m);
        u.as_mut().subcols_mut(0, m).copy_from(&self.rt);
        u.as_mut().subcols_mut(m, m).copy_from(&(&self.k_pd - faer::Scale(sigma) * &self.m_pd));
        let a_dd = &self.k_dd - faer::Scale(sigma) * &self.m_dd;
        // W = [[A, I], [I, 0]]  =>  W^-1 = [[0, I], [I, -A]].
        let w_inv = Mat::from_fn(2 * m, 2 * m, |r, c| match (r < m, c < m) {
            (true, true) => 0.0,
            (true, false) | (false, true) => {
                if r % m == c % m {
                    1.0
                } else {
                    0.0
                }
            }
            (false, false) => -0.5 * (a_dd[(r - m, c - m)] + a_dd[(c - m, r - m)]),
        });
        (u, w_inv)
    }

    /// Solve K_ii X = B in place (Woodbury).
    pub fn solve_in_place(&self, mut b: MatMut<'_, f64>) {
        self.s_factor.solve_in_place(b.rb_mut());
        // X = S^-1 B - Z C^-1 U^T S^-1 B, with U^T y = [R y; K_Dp y].
        let (m, k) = (self.m, b.ncols());
        let mut uty = Mat::<f64>::zeros(2 * m, k);
        faer::linalg::matmul::matmul(uty.as_mut().subrows_mut(0, m), faer::Accum::Replace, self.rt.transpose(), b.rb(), 1.0, faer::Par::Seq);
        faer::linalg::matmul::matmul(uty.as_mut().subrows_mut(m, m), faer::Accum::Replace, self.k_pd.transpose(), b.rb(), 1.0, faer::Par::Seq);
        let t = &self.c_inv * &uty;
        faer::linalg::matmul::matmul(b, faer::Accum::Add, self.z.as_ref(), t.as_ref(), -1.0, faer::Par::Seq);
    }

    /// Number of eigenvalues of K_ii x = lambda M_ii x below sigma (module doc).
    pub fn sturm_count(&self, sigma: f64) -> Result<usize> {
        let a = self.pattern.shifted(self.s_k.as_ref(), self.s_m.as_ref(), sigma)?;
        let f = SymFactor::indefinite(&self.symbolic, a.as_ref())?;
        drop(a);
        let inertia = f.inertia();
        if inertia.zero > 0 {
            bail!("Sturm count: the pinned interior matrix is singular at sigma = {sigma:e}");
        }
        let (u, w_inv) = self.low_rank(sigma);
        let mut z = u.clone();
        f.solve_in_place(z.as_mut());
        let (schur, _) = equilibrate(sym(&(-(&w_inv + u.transpose() * &z))));
        let (ev, _) = crate::eigen::dense::symmetric_eigen(schur.as_ref())?;
        let big = ev.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        if ev.iter().any(|&l| !(l.abs() > 1e-12 * big)) {
            bail!("Sturm count: the coupling Schur complement is singular at sigma = {sigma:e} (sigma is an eigenvalue)");
        }
        let neg = inertia.negative + ev.iter().filter(|&&l| l < 0.0).count();
        if neg < self.m {
            bail!("Sturm count: inconsistent inertia at sigma = {sigma:e}");
        }
        Ok(neg - self.m)
    }
}

/// (D X D, D) with a positive diagonal D (Ruiz scaling: rows and columns of unit max norm).
/// The blocks of the Schur complement differ in scale by the stiffness (coefficients of R
/// against entries of K); the congruence keeps the inertia and makes the eigenvalue test
/// meaningful.
fn equilibrate(mut x: Mat<f64>) -> (Mat<f64>, Vec<f64>) {
    let n = x.nrows();
    let mut dt = vec![1.0; n];
    for _ in 0..6 {
        let d: Vec<f64> = (0..n)
            .map(|i| {
                let mx = (0..n).fold(0.0f64, |a, j| a.max(x[(i, j)].abs()));
                if mx > 0.0 { 1.0 / mx.sqrt() } else { 1.0 }
            })
            .collect();
        x = Mat::from_fn(n, n, |i, j| d[i] * x[(i, j)] * d[j]);
        dt.iter_mut().zip(&d).for_each(|(a, b)| *a *= b);
    }
    (x, dt)
}

fn sym(a: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| 0.5 * (a[(i, j)] + a[(j, i)]))
}

impl crate::eigen::lanczos::InverseOperator for PinnedInterior {
    fn order(&self) -> usize {
        self.n
    }
    fn solve_in_place(&self, rhs: MatMut<'_, f64>) {
        PinnedInterior::solve_in_place(self, rhs)
    }
    fn sturm_count(&self, sigma: f64) -> Result<usize> {
        PinnedInterior::sturm_count(self, sigma)
    }
}
