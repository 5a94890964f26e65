//! Shift-invert block Lanczos for the lowest modes of K x = lambda M x (K, M sparse symmetric,
//! M positive definite), with full M-reorthogonalization, thick restart, and a Sturm
//! sequence check (inertia of K - sigma M) that proves no mode below the cut was missed.
//!
//! Operator: OP = (K - sigma M)^-1 M, self-adjoint in the M inner product, with eigenvalues
//! theta = 1 / (lambda - sigma); the largest theta are the lambda nearest above sigma.
//! The projected matrix H = V^T M OP V is formed explicitly (full reorthogonalization,
//! affordable because the number of wanted modes is small), and the Ritz residual norms
//! come from the Lanczos relation OP V = V H + V_next C.

use std::time::Instant;

use anyhow::{Result, bail};
use faer::linalg::matmul::matmul;
use faer::sparse::SparseColMatRef;
use faer::{Accum, Mat, MatRef, Par};

use super::dense::symmetric_eigen;
use super::factor::{ShiftedPattern, SymFactor, SymbolicFactor};

/// Options of [`solve_generalized`].
#[derive(Clone, Debug)]
pub struct EigenOptions {
    /// Number of lowest modes wanted (rigid + elastic; for a free part ask elastic + 6).
    pub n_modes: usize,
    /// If set, all modes below this frequency [Hz] are returned as well
    /// (the number returned is max(n_modes, count below fmax)).
    pub fmax_hz: Option<f64>,
    /// Shift [Hz]; sigma = sign(f) (2 pi f)^2; must lie below the lowest mode (negative
    /// values give negative sigma), an error is returned otherwise. Default: a small negative shift
    /// sigma = -1e-8 * lambda_scale (see [`lambda_scale`]), so that K - sigma M is positive
    /// definite even for a free-free structure and LLT can be used.
    pub shift_hz: Option<f64>,
    /// Relative convergence tolerance on the Ritz residual of the shift-inverted problem.
    pub tol: f64,
    /// Verify with a Sturm count that no mode below the cut was missed (recovering if so).
    pub sturm_check: bool,
    /// Lanczos block size (0 = automatic).
    pub block_size: usize,
    /// Print progress and timings to stderr.
    pub verbose: bool,
    /// Compute the true residuals ([`EigenSolution::residuals`]; two sparse products with
    /// every vector). Off, they are NaN.
    pub residuals: bool,
    /// Reuse the symbolic analysis (union pattern, AMD ordering) of an earlier solve in this
    /// process whose K and M had exactly the same sparsity patterns (a design study's
    /// variants): see [`super::factor::cached_analysis`]. The analysis is deterministic, so
    /// the results are the same bits either way.
    pub reuse_analysis: bool,
    /// Order the factorization for a matrix of dense cliques (an assembly of superelements):
    /// see [`super::factor::Analysis::new_clique_aware`]. Off: AMD.
    pub clique_order: bool,
    /// Start block `(K - sigma M)^-1 M r` (r seeded random) instead of `r`: without
    /// components in the stiff directions (tied contact, stiff connectors: eigenvalues ~1e13
    /// in an assembled system). A random start keeps them in every Ritz vector at the level
    /// of the residual in the M norm, which K multiplies into a true residual
    /// ||K x - lambda M x|| of 1e5 (measured on the default machine); one solve removes them.
    pub start_inverse: bool,
    /// Largest Lanczos basis before a thick restart (0 = automatic: max(3 nev, nev + 4 block)).
    /// A larger basis converges in fewer passes over the factor for a fast-decaying spectrum.
    pub max_basis: usize,
}

impl Default for EigenOptions {
    fn default() -> Self {
        Self { n_modes: 10, fmax_hz: None, shift_hz: None, tol: 1e-10, sturm_check: true, block_size: 0, verbose: false, residuals: true, reuse_analysis: false, clique_order: false, start_inverse: false, max_basis: 0 }
    }
}

/// Result of the Sturm sequence check.
#[derive(Clone, Debug, PartialEq)]
pub struct SturmCheck {
    /// Shift at which K - sigma M was factored (between the last checked and the next mode).
    pub sigma: f64,
    /// Number of eigenvalues below sigma (negative pivots of K - sigma M).
    pub count_below: usize,
    /// Number of computed eigenvalues below sigma.
    pub found_below: usize,
    /// count_below == found_below.
    pub ok: bool,
}

/// Wall-clock timings of a solve [s].
#[derive(Clone, Debug, Default)]
pub struct EigenTimings {
    /// Pattern union + symbolic analysis (AMD, supernodes).
    pub analyze: f64,
    /// Numeric factorization(s) of K - sigma M at the Lanczos shift.
    pub factor: f64,
    /// Lanczos iterations (solves, orthogonalization, Rayleigh-Ritz).
    pub lanczos: f64,
    /// Sturm check factorizations (including an fmax count).
    pub sturm: f64,
    /// Number of single right-hand-side solves with the shifted factor.
    pub n_solves: usize,
}

/// Lowest eigenpairs of K x = lambda M x.
#[derive(Clone, Debug)]
pub struct EigenSolution {
    /// lambda = omega^2 [rad^2/s^2], ascending.
    pub eigenvalues: Vec<f64>,
    /// Frequencies [Hz], sign(lambda) sqrt(|lambda|) / (2 pi) (tiny negative lambda of rigid modes stay visible).
    pub frequencies_hz: Vec<f64>,
    /// Eigenvectors as columns (n x k), M-orthonormal.
    pub vectors: Mat<f64>,
    /// ||K x - lambda M x|| / max(||K x||, |lambda| ||M x||, |sigma| ||M x||) (2-norms):
    /// the |sigma| ||M x|| term keeps the measure meaningful for rigid modes (K x ~ 0, lambda ~ 0).
    /// NaN when [`EigenOptions::residuals`] is off.
    pub residuals: Vec<f64>,
    /// Number of rigid-body modes among the returned ones, see [`count_rigid_body_modes`].
    pub rigid_body_modes: usize,
    /// Sturm check, if requested.
    pub sturm: Option<SturmCheck>,
    /// The shift sigma used for shift-invert.
    pub shift: f64,
    /// trace(K) / trace(M), the scale used for the default shift and the rigid-mode test.
    pub lambda_scale: f64,
    /// Timings.
    pub timings: EigenTimings,
}

/// trace(K) / trace(M): a cheap estimate of the upper part of the spectrum (of the order of
/// the largest eigenvalue), used to scale the automatic shift and the rigid-mode threshold.
pub fn lambda_scale(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>) -> f64 {
    let tr = |a: SparseColMatRef<'_, usize, f64>| -> f64 {
        let mut t = 0.0;
        for j in 0..a.ncols() {
            for (i, v) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
                if i == j {
                    t += *v;
                }
            }
        }
        t
    };
    let (tk, tm) = (tr(k), tr(m));
    if tm > 0.0 && tk.is_finite() && tk > 0.0 { tk / tm } else { 1.0 }
}

/// Number of rigid-body (zero-frequency) modes in ascending eigenvalues.
///
/// Rule: the first "clearly elastic" mode is the first with lambda > 1e-8 lambda_scale
/// (f > 1e-4 f_scale). Modes with |f| < 1e-3 of that first elastic frequency
/// (|lambda| < 1e-6 lambda_elastic) are rigid. If no mode is clearly elastic, the modes with
/// |lambda| <= 1e-8 lambda_scale are rigid.
pub fn count_rigid_body_modes(eigenvalues: &[f64], lambda_scale: f64) -> usize {
    let thr = 1e-8 * lambda_scale.abs();
    match eigenvalues.iter().find(|&&l| l > thr) {
        Some(&le) => eigenvalues.iter().filter(|&&l| l.abs() < 1e-6 * le).count(),
        None => eigenvalues.iter().filter(|&&l| l.abs() <= thr).count(),
    }
}

/// Frequency [Hz] from lambda, sign-preserving.
pub fn lambda_to_hz(l: f64) -> f64 {
    l.signum() * l.abs().sqrt() / (2.0 * std::f64::consts::PI)
}

/// lambda from a frequency [Hz], sign-preserving.
pub fn hz_to_lambda(f: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * f;
    w.signum() * w * w
}

/// Number of eigenvalues of K x = lambda M x below sigma (Sturm count: negative pivots of K - sigma M).
pub fn sturm_count(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>, sigma: f64) -> Result<usize> {
    let pat = ShiftedPattern::new(k, m)?;
    let sym = SymbolicFactor::analyze(pat.pattern())?;
    sturm_count_with(&pat, &sym, k, m, sigma)
}

fn sturm_count_with(
    pat: &ShiftedPattern,
    sym: &SymbolicFactor,
    k: SparseColMatRef<'_, usize, f64>,
    m: SparseColMatRef<'_, usize, f64>,
    sigma: f64,
) -> Result<usize> {
    let a = pat.shifted(k, m, sigma)?;
    let f = SymFactor::indefinite(sym, a.rb())?;
    let inertia = f.inertia();
    if inertia.zero > 0 {
        bail!("Sturm count: K - sigma M is singular at sigma = {sigma:e} (sigma is an eigenvalue)");
    }
    Ok(inertia.negative)
}

use faer::reborrow::Reborrow;
/// Noise floor of the Ritz residual, in units of eps * theta_max (measured stall ~1 eps theta_max).
const FLOOR: f64 = 10.0;

/// Deterministic pseudo-random numbers (splitmix64) for start vectors.
struct Rng(u64);
impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
    fn mat(&mut self, n: usize, b: usize) -> Mat<f64> {
        Mat::from_fn(n, b, |_, _| self.next_f64())
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The sparse operators of one shift-invert run.
struct Ops<'a> {
    m: SparseColMatRef<'a, usize, f64>,
    /// M as dense diagonal blocks when they are small and dense enough that dense products
    /// are far faster than the sparse one (assembled systems of dense superelement blocks).
    m_dense: Option<super::spmm::BlockDiagonal>,
    solve: &'a (dyn Fn(faer::MatMut<'_, f64>) + Sync),
    par: Par,
    n_solves: usize,
    t_solve: f64,
    t_orth: f64,
    t_rr: f64,
}

impl Ops<'_> {
    fn m_mul(&self, x: MatRef<'_, f64>) -> Mat<f64> {
        match &self.m_dense {
            Some(md) => md.times(x, self.par),
            None => super::spmm::symmetric_times_block(self.m, x),
        }
    }

    /// Block M-orthonormalization by Cholesky QR, twice, given the block `x` and `mx = M x`
    /// (the only sparse product of a Lanczos step). `pre` holds the Euclidean column norms
    /// before the projection. Returns None when the block is too ill-conditioned (deflation),
    /// so that the caller falls back to column-wise Gram-Schmidt with replacement.
    fn chol_qr2(&self, x: &Mat<f64>, mx: &Mat<f64>, pre: &[f64]) -> Option<(Mat<f64>, Mat<f64>)> {
        let b = x.ncols();
        if b == 0 {
            return None;
        }
        let mut q = x.clone();
        let mut mq = mx.clone();
        // Column scaling first, so that only true near-dependence (not different column
        // norms) triggers the fallback.
        for j in 0..b {
            let e2 = q.col_as_slice(j).iter().map(|v| v * v).sum::<f64>().sqrt();
            let nj = dot(q.col_as_slice(j), mq.col_as_slice(j)).max(0.0).sqrt();
            if !(e2 > 1e-10 * pre[j]) || nj == 0.0 {
                return None;
            }
            let inv = 1.0 / nj;
            q.col_as_slice_mut(j).iter_mut().for_each(|v| *v *= inv);
            mq.col_as_slice_mut(j).iter_mut().for_each(|v| *v *= inv);
        }
        for pass in 0..2 {
            let g0 = q.transpose() * &mq;
            let g = Mat::from_fn(b, b, |i, j| 0.5 * (g0[(i, j)] + g0[(j, i)]));
            if pass == 0 {
                let (ev, _) = symmetric_eigen(g.as_ref()).ok()?;
                let (lo, hi) = (ev[0], ev[b - 1]);
                if !(lo > 1e-10 * hi) {
                    return None;
                }
            }
            let l = g.llt(faer::Side::Lower).ok()?;
            let mut linv = Mat::<f64>::identity(b, b);
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(l.L(), linv.as_mut(), Par::Seq);
            let mut q2 = Mat::<f64>::zeros(q.nrows(), b);
            matmul(q2.as_mut(), Accum::Replace, q.as_ref(), linv.transpose(), 1.0, self.par);
            let mut mq2 = Mat::<f64>::zeros(q.nrows(), b);
            matmul(mq2.as_mut(), Accum::Replace, mq.as_ref(), linv.transpose(), 1.0, self.par);
            q = q2;
            mq = mq2;
        }
        Some((q, mq))
    }

    /// M-orthonormalize the columns of x against the bases (pairs V, MV with MV = M V,
    /// V M-orthonormal) and among themselves. Deflated columns are replaced by random
    /// vectors once, then dropped. Returns (Q, MQ).
    fn orthonormalize(&self, mut x: Mat<f64>, bases: &[(MatRef<'_, f64>, MatRef<'_, f64>)], rng: &mut Rng) -> (Mat<f64>, Mat<f64>) {
        let n = x.nrows();
        // Deflation is judged on Euclidean norms, so no sparse product is spent before the
        // projection; M x is formed once, after it.
        let pre: Vec<f64> = (0..x.ncols()).map(|j| x.col_as_slice(j).iter().map(|v| v * v).sum::<f64>().sqrt()).collect();
        let project = |x: &mut Mat<f64>| {
            for _pass in 0..2 {
                for (v, mv) in bases {
                    if v.ncols() == 0 {
                        continue;
                    }
                    let mut c = Mat::zeros(v.ncols(), x.ncols());
                    matmul(c.as_mut(), Accum::Replace, mv.transpose(), x.as_ref(), 1.0, self.par);
                    matmul(x.as_mut(), Accum::Add, *v, c.as_ref(), -1.0, self.par);
                }
            }
        };
        project(&mut x);
        let mx_block = self.m_mul(x.as_ref());
        if let Some(out) = self.chol_qr2(&x, &mx_block, &pre) {
            return out;
        }
        let mut q: Vec<Vec<f64>> = Vec::new();
        let mut mq: Vec<Vec<f64>> = Vec::new();
        // Gram-Schmidt updates x and M x together (M (x - c q) = M x - c M q), so no sparse
        // product per column.
        for j in 0..x.ncols() {
            let mut r: Vec<f64> = x.col_as_slice(j).to_vec();
            let mut rm: Vec<f64> = mx_block.col_as_slice(j).to_vec();
            let mut ref_norm = pre[j];
            for attempt in 0..2 {
                if attempt == 1 {
                    // Replace a deflated direction by a random one, orthogonalized afresh.
                    let mut rnd = rng.mat(n, 1);
                    ref_norm = rnd.col_as_slice(0).iter().map(|v| v * v).sum::<f64>().sqrt();
                    project(&mut rnd);
                    r = rnd.col_as_slice(0).to_vec();
                    rm = self.m_mul(rnd.as_ref()).col_as_slice(0).to_vec();
                }
                for _pass in 0..2 {
                    for (qi, mqi) in q.iter().zip(&mq) {
                        let c = dot(mqi, &r);
                        r.iter_mut().zip(qi).for_each(|(a, b)| *a -= c * b);
                        rm.iter_mut().zip(mqi).for_each(|(a, b)| *a -= c * b);
                    }
                }
                let nr = dot(&r, &rm).max(0.0).sqrt();
                let e2 = r.iter().map(|v| v * v).sum::<f64>().sqrt();
                if e2 > 1e-10 * ref_norm && nr > 0.0 {
                    let inv = 1.0 / nr;
                    q.push(r.iter().map(|a| a * inv).collect());
                    mq.push(rm.iter().map(|a| a * inv).collect());
                    break;
                }
            }
        }
        let qm = Mat::from_fn(n, q.len(), |i, j| q[j][i]);
        let mqm = Mat::from_fn(n, q.len(), |i, j| mq[j][i]);
        (qm, mqm)
    }
}

/// One converged (or best) Ritz pair of the shift-inverted problem.
struct RitzSet {
    lambdas: Vec<f64>,
    vectors: Mat<f64>,
}

/// Shift-invert block Lanczos with thick restart for the `nev` eigenvalues nearest above
/// sigma, deflating the M-orthonormal `locked` vectors.
#[allow(clippy::too_many_arguments)]
fn lanczos_run(
    ops: &mut Ops<'_>,
    sigma: f64,
    nev: usize,
    block: usize,
    tol: f64,
    locked: MatRef<'_, f64>,
    locked_m: MatRef<'_, f64>,
    seed: u64,
    verbose: bool,
    start_inverse: bool,
    max_basis: usize,
) -> Result<RitzSet> {
    let n = ops.m.nrows();
    let nl = locked.ncols();
    let avail = n.saturating_sub(nl);
    let nev = nev.min(avail);
    if nev == 0 {
        return Ok(RitzSet { lambdas: Vec::new(), vectors: Mat::zeros(n, 0) });
    }
    let b = block.max(1).min(avail);
    let cap = (3 * nev).max(nev + 4 * b).max(max_basis).min(avail);
    let mut rng = Rng(seed);
    let mut v = Mat::<f64>::zeros(n, cap);
    let mut mv = Mat::<f64>::zeros(n, cap);
    let mut w = Mat::<f64>::zeros(n, cap);
    let mut h = Mat::<f64>::zeros(cap, cap);
    let mut p = 0usize;
    let mut r0 = rng.mat(n, b);
    if start_inverse {
        r0 = ops.m_mul(r0.as_ref());
        (ops.solve)(r0.as_mut());
        ops.n_solves += b;
    }
    let (mut vn, mut mvn) = ops.orthonormalize(r0, &[(locked, locked_m)], &mut rng);
    let max_outer = 200;
    for it in 0..max_outer {
        // A partial block only happens when the basis is about to span the whole space.
        let bn = vn.ncols().min(cap - p);
        if bn == 0 {
            bail!("Lanczos: Krylov space exhausted before convergence");
        }
        v.as_mut().subcols_mut(p, bn).copy_from(vn.as_ref().subcols(0, bn));
        mv.as_mut().subcols_mut(p, bn).copy_from(mvn.as_ref().subcols(0, bn));
        // W = (K - sigma M)^-1 M V_new
        let mut wn = mvn.as_ref().subcols(0, bn).to_owned();
        let ts = Instant::now();
        (ops.solve)(wn.as_mut());
        ops.t_solve += ts.elapsed().as_secs_f64();
        ops.n_solves += bn;
        w.as_mut().subcols_mut(p, bn).copy_from(wn.as_ref());
        let pe = p + bn;
        let mut c = Mat::<f64>::zeros(pe, bn);
        matmul(c.as_mut(), Accum::Replace, mv.as_ref().subcols(0, pe).transpose(), wn.as_ref(), 1.0, ops.par);
        for jj in 0..bn {
            for i in 0..pe {
                h[(i, p + jj)] = c[(i, jj)];
                if i < p {
                    h[(p + jj, i)] = c[(i, jj)];
                }
            }
        }
        // Symmetrize the new diagonal block.
        for a in p..pe {
            for bb in p..a {
                let s = 0.5 * (h[(a, bb)] + h[(bb, a)]);
                h[(a, bb)] = s;
                h[(bb, a)] = s;
            }
        }
        p = pe;
        let exhausted = p + nl >= n;
        // Next block: residual directions of W_new.
        let ts = Instant::now();
        if !exhausted {
            let (a, bm) = ops.orthonormalize(wn, &[(locked, locked_m), (v.as_ref().subcols(0, p), mv.as_ref().subcols(0, p))], &mut rng);
            vn = a;
            mvn = bm;
        } else {
            vn = Mat::zeros(n, 0);
            mvn = Mat::zeros(n, 0);
        }
        ops.t_orth += ts.elapsed().as_secs_f64();
        let ts = Instant::now();
        // Rayleigh-Ritz.
        let hp = h.as_ref().submatrix(0, 0, p, p).to_owned();
        let (theta_all, s_all) = symmetric_eigen(hp.as_ref())?;
        // Descending theta order.
        let order: Vec<usize> = (0..p).rev().collect();
        let mut cn = Mat::<f64>::zeros(vn.ncols(), p);
        if vn.ncols() > 0 {
            matmul(cn.as_mut(), Accum::Replace, mvn.transpose(), w.as_ref().subcols(0, p), 1.0, ops.par);
        }
        let theta_max = order.first().map(|&i| theta_all[i].abs()).unwrap_or(0.0);
        let mut nconv = 0;
        let mut worst = 0.0f64;
        for &i in order.iter().take(nev) {
            let s = s_all.col(i);
            let res = if cn.nrows() > 0 { (&cn * s).norm_l2() } else { 0.0 };
            let th = theta_all[i];
            let lim = tol * th.abs() + FLOOR * f64::EPSILON * theta_max;
            worst = worst.max(res / th.abs().max(f64::MIN_POSITIVE));
            if res <= lim {
                nconv += 1;
            } else {
                break;
            }
        }
        ops.t_rr += ts.elapsed().as_secs_f64();
        if verbose {
            eprintln!("  lanczos it {it}: basis {p}, converged {nconv}/{nev}, worst rel res {worst:.2e}");
        }
        if (nconv >= nev && p >= nev) || exhausted {
            let take = nev.min(p);
            let idx: Vec<usize> = order.iter().take(take).copied().collect();
            let sk = Mat::from_fn(p, take, |r, cc| s_all[(r, idx[cc])]);
            let mut x = Mat::<f64>::zeros(n, take);
            matmul(x.as_mut(), Accum::Replace, v.as_ref().subcols(0, p), sk.as_ref(), 1.0, ops.par);
            let lambdas = idx.iter().map(|&i| sigma + 1.0 / theta_all[i]).collect();
            return Ok(RitzSet { lambdas, vectors: x });
        }
        // Thick restart when the next block does not fit.
        if p + b > cap && cap < avail {
            let keep = (nev + (cap - nev) / 3).max(nev).min(p.saturating_sub(1)).max(1);
            let idx: Vec<usize> = order.iter().take(keep).copied().collect();
            let sk = Mat::from_fn(p, keep, |r, cc| s_all[(r, idx[cc])]);
            for mat in [&mut v, &mut mv, &mut w] {
                let mut tmp = Mat::<f64>::zeros(n, keep);
                matmul(tmp.as_mut(), Accum::Replace, mat.as_ref().subcols(0, p), sk.as_ref(), 1.0, ops.par);
                mat.as_mut().subcols_mut(0, keep).copy_from(tmp.as_ref());
            }
            h.fill(0.0);
            for (cc, &i) in idx.iter().enumerate() {
                h[(cc, cc)] = theta_all[i];
            }
            p = keep;
        }
    }
    bail!("Lanczos: no convergence after {max_outer} block iterations")
}

/// Lowest modes of K x = lambda M x (see the module doc and [`EigenOptions`]).
///
/// `k` and `m` are symmetric sparse matrices (full or lower storage: only the lower triangle
/// is used for factorizations; products use the matrices as given, so pass full storage).
pub fn solve_generalized(
    k: &faer::sparse::SparseColMat<usize, f64>,
    m: &faer::sparse::SparseColMat<usize, f64>,
    opts: &EigenOptions,
) -> Result<EigenSolution> {
    solve_generalized_with(k, m, opts, None)
}

/// [`solve_generalized`] for a positive definite `k` whose Cholesky factor the caller already
/// has (a Craig-Bampton interior problem, factorized for the constraint modes): the shift is
/// zero and no second factorization is made. `None` factorizes `K - sigma M` as usual.
pub fn solve_generalized_with(
    k: &faer::sparse::SparseColMat<usize, f64>,
    m: &faer::sparse::SparseColMat<usize, f64>,
    opts: &EigenOptions,
    k_factor: Option<&SymFactor>,
) -> Result<EigenSolution> {
    match k_factor {
        Some(f) => solve_generalized_given(k, m, opts, Given::Factor(f)),
        None => solve_generalized_given(k, m, opts, Given::Nothing),
    }
}

/// [`solve_generalized`] with the symbolic analysis of K's and M's patterns given by the
/// caller (e.g. kept with an assembly template whose pattern does not change between
/// evaluations, see `system::linear::AssemblyCache`): no pattern hashing, no analysis here.
/// The analysis must be the one of these patterns with the ordering `opts.clique_order`
/// asks for; the results are then identical to [`solve_generalized`]'s.
pub fn solve_generalized_analysed(
    k: &faer::sparse::SparseColMat<usize, f64>,
    m: &faer::sparse::SparseColMat<usize, f64>,
    opts: &EigenOptions,
    analysis: &std::sync::Arc<super::factor::Analysis>,
) -> Result<EigenSolution> {
    if analysis.symbolic.n() != k.nrows() {
        bail!("eigen: the given analysis is of order {}, K of order {}", analysis.symbolic.n(), k.nrows());
    }
    solve_generalized_given(k, m, opts, Given::Analysis(analysis))
}

/// The inverse of a positive definite K with its own Sturm count, for problems whose K is
/// better not factored as one sparse matrix (see `reduction::pinned_interior`).
pub trait InverseOperator: Sync {
    /// Order of K.
    fn order(&self) -> usize;
    /// X <- K^-1 X.
    fn solve_in_place(&self, rhs: faer::MatMut<'_, f64>);
    /// Number of eigenvalues of K x = lambda M x below sigma.
    fn sturm_count(&self, sigma: f64) -> Result<usize>;
}

/// [`solve_generalized`] with shift zero through a caller's [`InverseOperator`] of K: no
/// factorization and no symbolic analysis of K here; the Sturm check asks the operator.
pub fn solve_generalized_op(
    k: &faer::sparse::SparseColMat<usize, f64>,
    m: &faer::sparse::SparseColMat<usize, f64>,
    opts: &EigenOptions,
    op: &dyn InverseOperator,
) -> Result<EigenSolution> {
    solve_generalized_given(k, m, opts, Given::Operator(op))
}

/// What the caller provides for the shift-invert solves.
enum Given<'a> {
    Nothing,
    /// As `Nothing`, with the symbolic analysis given.
    Analysis(&'a std::sync::Arc<super::factor::Analysis>),
    Factor(&'a SymFactor),
    Operator(&'a dyn InverseOperator),
}

fn solve_generalized_given(
    k: &faer::sparse::SparseColMat<usize, f64>,
    m: &faer::sparse::SparseColMat<usize, f64>,
    opts: &EigenOptions,
    given: Given<'_>,
) -> Result<EigenSolution> {
    let (k, m) = (k.rb(), m.rb());
    let n = k.nrows();
    let mut tm = EigenTimings::default();
    let t0 = Instant::now();
    let analysis = match given {
        Given::Operator(op) => {
            if op.order() != n {
                bail!("eigen: the given operator is of order {}, K of order {n}", op.order());
            }
            None
        }
        Given::Analysis(a) => Some(a.clone()),
        _ if opts.reuse_analysis => Some(super::factor::cached_analysis_with(k, m, opts.clique_order)?),
        _ if opts.clique_order => Some(std::sync::Arc::new(super::factor::Analysis::new_clique_aware(k, m)?)),
        _ => Some(std::sync::Arc::new(super::factor::Analysis::new(k, m)?)),
    };
    let sturm_of = |sigma: f64| -> Result<usize> {
        match (&given, &analysis) {
            (Given::Operator(op), _) => op.sturm_count(sigma),
            (_, Some(a)) => sturm_count_with(&a.pattern, &a.symbolic, k, m, sigma),
            (_, None) => unreachable!("an analysis exists unless an operator is given"),
        }
    };
    tm.analyze = t0.elapsed().as_secs_f64();
    let lscale = lambda_scale(k, m);
    if opts.verbose {
        let nnz = analysis.as_ref().map(|a| a.symbolic.factor_nnz().to_string()).unwrap_or_else(|| "(operator)".into());
        eprintln!("eigen: n = {n}, factor nnz = {nnz}, analyze {:.2} s, lambda_scale {lscale:.3e}", tm.analyze);
    }
    // How many modes.
    let mut fmax_count = None;
    if let Some(f) = opts.fmax_hz {
        if !(f > 0.0 && f.is_finite()) {
            bail!("fmax_hz must be positive and finite, got {f}");
        }
        let t = Instant::now();
        let c = sturm_of(hz_to_lambda(f))?;
        tm.sturm += t.elapsed().as_secs_f64();
        fmax_count = Some(c);
    }
    let want = opts.n_modes.max(fmax_count.unwrap_or(0)).min(n);
    let sigma = match (&given, opts.shift_hz) {
        (Given::Factor(_) | Given::Operator(_), _) => 0.0,
        (Given::Nothing | Given::Analysis(_), Some(f)) => hz_to_lambda(f),
        (Given::Nothing | Given::Analysis(_), None) => -1e-8 * lscale,
    };
    if want == 0 {
        return Ok(EigenSolution {
            eigenvalues: vec![],
            frequencies_hz: vec![],
            vectors: Mat::zeros(n, 0),
            residuals: vec![],
            rigid_body_modes: 0,
            sturm: fmax_count.map(|c| SturmCheck { sigma: hz_to_lambda(opts.fmax_hz.unwrap_or(0.0)), count_below: c, found_below: 0, ok: c == 0 }),
            shift: sigma,
            lambda_scale: lscale,
            timings: tm,
        });
    }
    let t = Instant::now();
    let owned_factor: SymFactor;
    let solve: Box<dyn Fn(faer::MatMut<'_, f64>) + Sync + '_> = match &given {
        Given::Operator(op) => Box::new(move |x: faer::MatMut<'_, f64>| op.solve_in_place(x)),
        Given::Factor(f) => {
            if f.symbolic().n() != n {
                bail!("eigen: the given factor is of order {}, K of order {n}", f.symbolic().n());
            }
            Box::new(move |x: faer::MatMut<'_, f64>| f.solve_in_place(x))
        }
        Given::Nothing | Given::Analysis(_) => {
            let Some(an) = &analysis else { unreachable!("an analysis exists unless an operator is given") };
            let a = an.pattern.shifted(k, m, sigma)?;
            // The shift must lie below the wanted modes (the lowest are sought as the largest
            // theta), so K - sigma M must be positive definite.
            owned_factor = match SymFactor::cholesky(&an.symbolic, a.rb()) {
                Ok(f) => f,
                Err(e) => match opts.shift_hz {
                    Some(f) => bail!(
                        "eigen: K - sigma M is not positive definite at the shift {f} Hz (sigma = {sigma:e}): \
                         the shift must lie below the lowest mode, e.g. a negative shift ({e})"
                    ),
                    None => bail!(
                        "eigen: K - sigma M is not positive definite at the automatic shift sigma = {sigma:e}: \
                         K may be indefinite or M not positive definite ({e})"
                    ),
                },
            };
            drop(a);
            let f = &owned_factor;
            Box::new(move |x: faer::MatMut<'_, f64>| f.solve_in_place(x))
        }
    };
    tm.factor = t.elapsed().as_secs_f64();
    if opts.verbose {
        eprintln!("eigen: sigma = {sigma:.3e}, factorization {:.2} s", tm.factor);
    }
    let block = if opts.block_size > 0 { opts.block_size } else { (want / 3).clamp(4, 12) };
    let tol = if opts.tol > 0.0 { opts.tol } else { 1e-10 };
    // Tall-skinny dense products and M products are memory-bound: sequential is as fast on
    // 2 cores and does not suffer when the machine is oversubscribed (measured).
    // Dense diagonal blocks of M (at most 200 MB) pay off above about 15 % fill: the dense
    // product streams contiguous memory at several times the speed of the scattered sparse
    // one. An assembled system's M is block diagonal (one block per part), so only the
    // blocks are stored and multiplied.
    let m_dense = super::spmm::BlockDiagonal::of(m, 25_000_000).filter(|b| m.compute_nnz() as f64 > 0.15 * b.dense_len() as f64);
    let mut ops = Ops { m, m_dense, solve: &*solve, par: Par::Seq, n_solves: 0, t_solve: 0.0, t_orth: 0.0, t_rr: 0.0 };

    // Found eigenpairs (unsorted until assembled).
    let mut lambdas: Vec<f64> = Vec::new();
    let mut vecs = Mat::<f64>::zeros(n, 0);
    // A margin above the wanted count: the Sturm shift needs a clear gap above the cut, and
    // axisymmetric parts have their modes in pairs, so `want + 1` often ends inside a pair and
    // forced a second, deflated run (slow: the next modes converge from scratch in a small
    // basis; 106k tube: 55 extra block iterations against 19 for the first 31 modes).
    let margin = if opts.sturm_check { (want / 10).max(2) } else { 1 };
    let mut nev = (want + margin).min(n);
    let mut sturm: Option<SturmCheck> = None;
    let max_attempts = 6;
    let mut attempt = 0;
    loop {
        attempt += 1;
        let t = Instant::now();
        let locked_m = ops.m_mul(vecs.as_ref());
        let need = nev.saturating_sub(lambdas.len()).max(1);
        let rs = lanczos_run(&mut ops, sigma, need, block, tol, vecs.as_ref(), locked_m.as_ref(), 0x5EED + attempt as u64, opts.verbose, opts.start_inverse, opts.max_basis)?;
        tm.lanczos += t.elapsed().as_secs_f64();
        // Merge and sort by lambda.
        let mut all: Vec<(f64, Vec<f64>)> = Vec::new();
        for j in 0..vecs.ncols() {
            all.push((lambdas[j], vecs.col_as_slice(j).to_vec()));
        }
        for j in 0..rs.vectors.ncols() {
            all.push((rs.lambdas[j], rs.vectors.col_as_slice(j).to_vec()));
        }
        all.sort_by(|x, y| x.0.total_cmp(&y.0));
        lambdas = all.iter().map(|x| x.0).collect();
        vecs = Mat::from_fn(n, all.len(), |i, j| all[j].1[i]);
        drop(all);
        if !opts.sturm_check || lambdas.len() >= n {
            break;
        }
        // Cut: first index c >= want with a clear gap below it (a multiple eigenvalue
        // straddling the cut would make the Sturm shift ambiguous).
        let gap_ok = |c: usize| {
            let (lo, hi) = (lambdas[c - 1], lambdas[c]);
            hi - lo > 1e-6 * hi.abs().max(lo.abs()).max(1e-12 * lscale.abs())
        };
        let cut = (want.max(1)..lambdas.len()).find(|&c| gap_ok(c));
        let Some(c) = cut else {
            nev = lambdas.len() + block;
            if attempt >= max_attempts {
                bail!("eigen: could not find a spectral gap for the Sturm check after {attempt} attempts");
            }
            continue;
        };
        // At fmax the inertia is already known from the count that set `want`: no second
        // factorization at the same shift.
        let (sig_chk, known) = match (fmax_count, opts.fmax_hz) {
            (Some(cnt), Some(f)) if c == want && want == cnt => (hz_to_lambda(f), Some(cnt)),
            _ => (0.5 * (lambdas[c - 1] + lambdas[c]), None),
        };
        let t = Instant::now();
        let count = match known {
            Some(cnt) => cnt,
            None => sturm_of(sig_chk)?,
        };
        tm.sturm += t.elapsed().as_secs_f64();
        let found = lambdas.iter().filter(|&&l| l < sig_chk).count();
        if opts.verbose {
            eprintln!("eigen: Sturm check at {sig_chk:.6e}: count {count}, found {found}");
        }
        sturm = Some(SturmCheck { sigma: sig_chk, count_below: count, found_below: found, ok: count == found });
        if count == found {
            break;
        }
        if attempt >= max_attempts {
            bail!("eigen: Sturm check failed: {count} eigenvalues below {sig_chk:e}, found {found}");
        }
        if count > found {
            // Missed modes: search again, deflating all found ones.
            nev = lambdas.len() + (count - found) + 1;
        } else {
            // More found than exist: a spurious copy; restart from scratch with more modes.
            lambdas.clear();
            vecs = Mat::zeros(n, 0);
            nev = (count + 2).min(n);
        }
    }
    tm.n_solves = ops.n_solves;
    if opts.verbose {
        eprintln!("eigen: lanczos time: solves {:.2} s ({} vectors), orthogonalization {:.2} s, Rayleigh-Ritz {:.2} s; Sturm {:.2} s", ops.t_solve, ops.n_solves, ops.t_orth, ops.t_rr, tm.sturm);
    }
    drop(ops);
    let nret = want.min(lambdas.len());
    let lambdas: Vec<f64> = lambdas[..nret].to_vec();
    let vectors = vecs.as_ref().subcols(0, nret).to_owned();
    // True residuals.
    let nres = if opts.residuals { nret } else { 0 };
    let mut kx = Mat::<f64>::zeros(n, nres);
    let mut mx = Mat::<f64>::zeros(n, nres);
    if nres > 0 {
        // Full storage (see the doc): the gathered symmetric product, all vectors at once.
        kx = super::spmm::symmetric_times_block(k, vectors.as_ref());
        mx = super::spmm::symmetric_times_block(m, vectors.as_ref());
    }
    let residuals = (0..nret)
        .map(|j| {
            if !opts.residuals {
                return f64::NAN;
            }
            let (kc, mc) = (kx.col_as_slice(j), mx.col_as_slice(j));
            let l = lambdas[j];
            let r = kc.iter().zip(mc).map(|(a, b)| (a - l * b).powi(2)).sum::<f64>().sqrt();
            let nk = dot(kc, kc).sqrt();
            let nm = dot(mc, mc).sqrt();
            r / nk.max(l.abs() * nm).max(sigma.abs() * nm).max(f64::MIN_POSITIVE)
        })
        .collect();
    let rigid = count_rigid_body_modes(&lambdas, lscale);
    Ok(EigenSolution {
        frequencies_hz: lambdas.iter().map(|&l| lambda_to_hz(l)).collect(),
        eigenvalues: lambdas,
        vectors,
        residuals,
        rigid_body_modes: rigid,
        sturm,
        shift: sigma,
        lambda_scale: lscale,
        timings: tm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::sparse::{SparseColMat, Triplet};

    /// The options of an assembled system (clique-aware ordering, start block
    /// (K - sigma M)^-1 M r, blocks of 16 in a large basis) on a small Craig-Bampton-like
    /// system: two "parts" whose modal DOFs have diagonal stiffness and mass coupled to their
    /// interface DOFs (M in dense diagonal blocks), joined by a spring, checked against the
    /// dense generalized solver. Tolerance: eigenvalues to 1e-11 relative (Lanczos at tol
    /// 1e-10 converges eigenvalues to about tol^2, the dense solver to round-off), true
    /// residuals 1e-8, M-orthonormality 1e-12.
    #[test]
    fn assembled_system_options_equal_the_dense_solver() {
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
        let (lam, _) = crate::eigen::dense_generalized(k.to_dense().as_ref(), m.to_dense().as_ref()).unwrap();
        let opts = EigenOptions { n_modes: 12, sturm_check: false, clique_order: true, start_inverse: true, block_size: 4, max_basis: 100, ..Default::default() };
        let sol = solve_generalized(&k, &m, &opts).unwrap();
        assert_eq!(sol.eigenvalues.len(), 12);
        for (a, e) in sol.eigenvalues.iter().zip(&lam) {
            assert!((a - e).abs() <= 1e-11 * e.abs(), "{a} vs {e}");
        }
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
        // The clique-aware ordering is never worse than AMD on this pattern.
        let amd = crate::eigen::factor::Analysis::new(k.as_ref(), m.as_ref()).unwrap();
        let cl = crate::eigen::factor::Analysis::new_clique_aware(k.as_ref(), m.as_ref()).unwrap();
        assert!(cl.symbolic.factor_nnz() <= amd.symbolic.factor_nnz() + n, "{} vs {}", cl.symbolic.factor_nnz(), amd.symbolic.factor_nnz());
    }
}
