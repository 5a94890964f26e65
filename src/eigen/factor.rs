//! Reusable sparse symmetric factorizations (faer supernodal LLT / LDLT / intranode LBLT)
//! with inertia, and the shifted matrix `K - sigma M` on the union pattern.
//!
//! The symbolic analysis (AMD ordering, hubs last: [`super::ordering`], + supernodal structure) is done once per pattern
//! ([`SymbolicFactor`]) and shared by any number of numeric factorizations ([`SymFactor`]),
//! e.g. for several shifts or after a parameter change that keeps the pattern.
//! Only the lower triangle of the input matrices is read.

use std::sync::Arc;

use anyhow::{Context, Result, anyhow, bail};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::{LdltError, LdltRegularization};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, IntranodeLbltRef, LdltRef, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering, factorize_symbolic_cholesky, supernodal,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// Parallelism used by the factorizations: faer's rayon backend on all threads
/// (measured faster than sequential for the 100k-DOF problems on 2 cores).
pub fn default_par() -> Par {
    Par::rayon(0)
}

/// Symbolic analysis of a symmetric sparsity pattern (lower triangle is used):
/// AMD fill-reducing ordering and supernodal elimination structure. Cheap to clone.
#[derive(Clone, Debug)]
pub struct SymbolicFactor {
    inner: Arc<SymbolicCholesky<usize>>,
    /// Column pointers of the analysed pattern, to check that numeric inputs match it.
    col_ptr: Arc<Vec<usize>>,
}

impl SymbolicFactor {
    /// Analyse the pattern of a square matrix (only entries with row >= col are used).
    pub fn analyze(pattern: SymbolicSparseColMatRef<'_, usize>) -> Result<Self> {
        if pattern.nrows() != pattern.ncols() {
            bail!("symbolic factorization: matrix is {}x{}, not square", pattern.nrows(), pattern.ncols());
        }
        let (amd_params, _hubs) = super::ordering::amd_control(pattern);
        Self::analyze_with(pattern, amd_params)
    }

    /// [`SymbolicFactor::analyze`] with the given AMD parameters (e.g. no dense-row
    /// detection for a matrix made of dense cliques, see [`Analysis::new_clique_aware`]).
    pub fn analyze_with(pattern: SymbolicSparseColMatRef<'_, usize>, amd_params: faer::sparse::linalg::amd::Control) -> Result<Self> {
        if pattern.nrows() != pattern.ncols() {
            bail!("symbolic factorization: matrix is {}x{}, not square", pattern.nrows(), pattern.ncols());
        }
        let params = CholeskySymbolicParams {
            amd_params,
            // Always supernodal: dense kernels are much faster for 3D FE matrices, and
            // the inertia extraction relies on the supernodal layout.
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        let inner = factorize_symbolic_cholesky(pattern, Side::Lower, SymmetricOrdering::Amd, params)
            .map_err(|e| anyhow!("symbolic Cholesky analysis failed: {e:?}"))?;
        Ok(Self { inner: Arc::new(inner), col_ptr: Arc::new(pattern.col_ptr().to_vec()) })
    }

    /// Analyse with a given elimination order (`order[k]` = index eliminated k-th).
    pub fn analyze_ordered(pattern: SymbolicSparseColMatRef<'_, usize>, order: &[usize]) -> Result<Self> {
        let n = pattern.nrows();
        if pattern.ncols() != n || order.len() != n {
            bail!("symbolic factorization: matrix is {}x{}, order of length {}", n, pattern.ncols(), order.len());
        }
        let mut inv = vec![usize::MAX; n];
        for (k, &i) in order.iter().enumerate() {
            if i >= n || inv[i] != usize::MAX {
                bail!("symbolic factorization: the order is not a permutation");
            }
            inv[i] = k;
        }
        let perm = faer::perm::PermRef::new_checked(order, &inv, n);
        let params = CholeskySymbolicParams { supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL, ..Default::default() };
        let inner = factorize_symbolic_cholesky(pattern, Side::Lower, SymmetricOrdering::Custom(perm), params)
            .map_err(|e| anyhow!("symbolic Cholesky analysis failed: {e:?}"))?;
        Ok(Self { inner: Arc::new(inner), col_ptr: Arc::new(pattern.col_ptr().to_vec()) })
    }

    /// Matrix dimension.
    pub fn n(&self) -> usize {
        self.inner.nrows()
    }

    /// Number of stored values of the factor L (memory = 8 bytes each).
    pub fn factor_nnz(&self) -> usize {
        self.inner.len_val()
    }

    fn check_pattern(&self, a: SparseColMatRef<'_, usize, f64>) -> Result<()> {
        if a.nrows() != self.n() || a.ncols() != self.n() || a.col_ptr() != self.col_ptr.as_slice() {
            bail!("numeric factorization: matrix pattern differs from the analysed pattern");
        }
        Ok(())
    }
}

/// Which numeric factorization a [`SymFactor`] holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FactorKind {
    /// Cholesky L L^T (matrix positive definite).
    Llt,
    /// L D L^T without pivoting (fast, for indefinite matrices away from singularity).
    Ldlt,
    /// L B L^T with Bunch-Kaufman pivoting inside supernodes (robust fallback).
    Lblt,
}

/// Inertia of a symmetric matrix: counts of negative, zero and positive pivots
/// (equal to the counts of its eigenvalues by Sylvester's law of inertia).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Inertia {
    /// Negative eigenvalues.
    pub negative: usize,
    /// Zero pivots.
    pub zero: usize,
    /// Positive eigenvalues.
    pub positive: usize,
}

/// A numeric factorization of a symmetric sparse matrix, reusable for many solves.
#[derive(Debug)]
pub struct SymFactor {
    symbolic: SymbolicFactor,
    kind: FactorKind,
    values: Vec<f64>,
    /// LBLT only: off-diagonal of 2x2 pivot blocks, and the pivoting permutation.
    subdiag: Vec<f64>,
    perm_fwd: Vec<usize>,
    perm_inv: Vec<usize>,
    par: Par,
}

impl SymFactor {
    /// Cholesky factorization; fails if the matrix is not numerically positive definite.
    pub fn cholesky(symbolic: &SymbolicFactor, a: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        let mut f = Self::empty(symbolic, FactorKind::Llt);
        f.refactor_llt(a)?;
        Ok(f)
    }

    /// Indefinite factorization: LDLT, falling back to intranode-pivoted LBLT on a zero pivot.
    pub fn indefinite(symbolic: &SymbolicFactor, a: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        let mut f = Self::empty(symbolic, FactorKind::Ldlt);
        f.refactor_indefinite(a)?;
        Ok(f)
    }

    /// Bunch-Kaufman (intranode pivoting) LBLT factorization.
    pub fn lblt(symbolic: &SymbolicFactor, a: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        let mut f = Self::empty(symbolic, FactorKind::Lblt);
        f.refactor_lblt(a)?;
        Ok(f)
    }

    /// Positive definite if possible (LLT), otherwise indefinite (LDLT / LBLT).
    pub fn auto(symbolic: &SymbolicFactor, a: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        match Self::cholesky(symbolic, a) {
            Ok(f) => Ok(f),
            Err(_) => Self::indefinite(symbolic, a),
        }
    }

    /// An empty Cholesky factorization with the given parallelism, to be filled by
    /// [`SymFactor::refactor_llt`].
    pub fn empty_llt(symbolic: &SymbolicFactor, par: Par) -> Self {
        let mut f = Self::empty(symbolic, FactorKind::Llt);
        f.par = par;
        f
    }

    fn empty(symbolic: &SymbolicFactor, kind: FactorKind) -> Self {
        Self {
            symbolic: symbolic.clone(),
            kind,
            values: Vec::new(),
            subdiag: Vec::new(),
            perm_fwd: Vec::new(),
            perm_inv: Vec::new(),
            par: default_par(),
        }
    }

    /// Set the parallelism for later factorizations and solves.
    pub fn set_par(&mut self, par: Par) {
        self.par = par;
    }

    /// Kind of the stored factorization.
    pub fn kind(&self) -> FactorKind {
        self.kind
    }

    /// The shared symbolic analysis.
    pub fn symbolic(&self) -> &SymbolicFactor {
        &self.symbolic
    }

    /// Re-factor a new matrix of the same pattern with LLT (reusing the symbolic analysis).
    pub fn refactor_llt(&mut self, a: SparseColMatRef<'_, usize, f64>) -> Result<()> {
        self.symbolic.check_pattern(a)?;
        let sym = &*self.symbolic.inner;
        let req = sym.factorize_numeric_llt_scratch::<f64>(self.par, Default::default());
        let mut mem = MemBuffer::try_new(req).map_err(|_| anyhow!("out of memory for LLT workspace"))?;
        self.values.clear();
        self.values.resize(sym.len_val(), 0.0);
        let res = sym.factorize_numeric_llt(
            &mut self.values,
            a,
            Side::Lower,
            LltRegularization::default(),
            self.par,
            MemStack::new(&mut mem),
            Default::default(),
        );
        match res {
            Ok(_) => {
                self.kind = FactorKind::Llt;
                Ok(())
            }
            Err(e) => Err(anyhow!("matrix is not positive definite ({e:?})")),
        }
    }

    /// Re-factor with LDLT (no pivoting); on a zero pivot, fall back to LBLT.
    pub fn refactor_indefinite(&mut self, a: SparseColMatRef<'_, usize, f64>) -> Result<()> {
        self.symbolic.check_pattern(a)?;
        let sym = &*self.symbolic.inner;
        let req = sym.factorize_numeric_ldlt_scratch::<f64>(self.par, Default::default());
        let mut mem = MemBuffer::try_new(req).map_err(|_| anyhow!("out of memory for LDLT workspace"))?;
        self.values.clear();
        self.values.resize(sym.len_val(), 0.0);
        let res = sym.factorize_numeric_ldlt(
            &mut self.values,
            a,
            Side::Lower,
            LdltRegularization::default(),
            self.par,
            MemStack::new(&mut mem),
            Default::default(),
        );
        match res {
            Ok(_) => {
                self.kind = FactorKind::Ldlt;
                // Without pivoting, a tiny pivot means large growth; pivoted LBLT is safer then.
                if self.ldlt_pivot_growth_suspect() {
                    return self.refactor_lblt(a);
                }
                Ok(())
            }
            Err(LdltError::ZeroPivot { .. }) => self.refactor_lblt(a),
        }
    }

    /// Re-factor with intranode Bunch-Kaufman LBLT.
    pub fn refactor_lblt(&mut self, a: SparseColMatRef<'_, usize, f64>) -> Result<()> {
        self.symbolic.check_pattern(a)?;
        let sym = &*self.symbolic.inner;
        let n = sym.nrows();
        let req = sym.factorize_numeric_intranode_lblt_scratch::<f64>(self.par, Default::default());
        let mut mem = MemBuffer::try_new(req).map_err(|_| anyhow!("out of memory for LBLT workspace"))?;
        self.values.clear();
        self.values.resize(sym.len_val(), 0.0);
        self.subdiag = vec![0.0; n];
        self.perm_fwd = vec![0; n];
        self.perm_inv = vec![0; n];
        let _ = sym.factorize_numeric_intranode_lblt(
            &mut self.values,
            &mut self.subdiag,
            &mut self.perm_fwd,
            &mut self.perm_inv,
            a,
            Side::Lower,
            self.par,
            MemStack::new(&mut mem),
            Default::default(),
        );
        self.kind = FactorKind::Lblt;
        Ok(())
    }

    /// Diagonal of D (LDLT/LBLT) or of L (LLT), in factor order.
    fn factor_diagonal(&self) -> Vec<f64> {
        let mut d = Vec::with_capacity(self.symbolic.n());
        if let SymbolicCholeskyRaw::Supernodal(sn) = self.symbolic.inner.raw() {
            let l = supernodal::SupernodalLdltRef::new(sn, &self.values);
            for s in 0..sn.n_supernodes() {
                let node = l.supernode(s);
                let v = node.val();
                for j in 0..v.ncols() {
                    d.push(v[(j, j)]);
                }
            }
        }
        d
    }

    /// Heuristic: an unpivoted LDLT pivot far smaller than the largest one suggests
    /// element growth, so the (pivoted) LBLT is used instead.
    fn ldlt_pivot_growth_suspect(&self) -> bool {
        let d = self.factor_diagonal();
        let dmax = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        d.iter().any(|x| !x.is_finite() || x.abs() < 1e-13 * dmax)
    }

    /// Inertia (negative, zero, positive) of the factored matrix.
    /// Pivots with |d| <= 1e-300 count as zero.
    pub fn inertia(&self) -> Inertia {
        let n = self.symbolic.n();
        let d = self.factor_diagonal();
        let mut out = Inertia { negative: 0, zero: 0, positive: 0 };
        let mut add = |x: f64| {
            if x.abs() <= 1e-300 {
                out.zero += 1
            } else if x < 0.0 {
                out.negative += 1
            } else {
                out.positive += 1
            }
        };
        match self.kind {
            FactorKind::Llt => out.positive = n,
            FactorKind::Ldlt => d.iter().for_each(|&x| add(x)),
            FactorKind::Lblt => {
                let mut j = 0;
                while j < d.len() {
                    let s = self.subdiag.get(j).copied().unwrap_or(0.0);
                    if s != 0.0 && j + 1 < d.len() {
                        // 2x2 block [a s; s b]: eigenvalue signs from det and trace.
                        let (a, b) = (d[j], d[j + 1]);
                        let det = a * b - s * s;
                        if det < 0.0 {
                            add(-1.0);
                            add(1.0);
                        } else {
                            add(a + b);
                            add(a + b);
                        }
                        j += 2;
                    } else {
                        add(d[j]);
                        j += 1;
                    }
                }
            }
        }
        out
    }

    /// Solve A X = B in place for all columns of `rhs` (n x k).
    pub fn solve_in_place(&self, rhs: MatMut<'_, f64>) {
        let sym = &*self.symbolic.inner;
        // Triangular solves are sequential: a supernodal solve with a few right-hand sides
        // is memory-bound, and the parallel one synchronizes at every supernode (106k tube,
        // 220 Lanczos solves: 11.2 s parallel vs 7.5 s sequential, and the spinning workers
        // slowed the dense products that follow from 2.5 to 8.8 s).
        let par = Par::Seq;
        let req = sym.solve_in_place_scratch::<f64>(rhs.ncols(), par);
        let mut mem = MemBuffer::new(req);
        let stack = MemStack::new(&mut mem);
        match self.kind {
            FactorKind::Llt => LltRef::new(sym, &self.values).solve_in_place_with_conj(Conj::No, rhs, par, stack),
            FactorKind::Ldlt => LdltRef::new(sym, &self.values).solve_in_place_with_conj(Conj::No, rhs, par, stack),
            FactorKind::Lblt => {
                // SAFETY: perm_fwd/perm_inv were produced together by the LBLT factorization.
                let perm = unsafe { faer::perm::PermRef::new_unchecked(&self.perm_fwd, &self.perm_inv, sym.nrows()) };
                IntranodeLbltRef::new(sym, &self.values, &self.subdiag, perm)
                    .solve_in_place_with_conj(Conj::No, rhs, par, stack)
            }
        }
    }
}

/// The union pattern of K and M (lower triangle) with maps from their entries, so
/// that `K - sigma M` can be formed for any sigma in O(nnz) with a fixed pattern
/// (one symbolic analysis serves all shifts).
#[derive(Clone, Debug)]
pub struct ShiftedPattern {
    pattern: SymbolicSparseColMat<usize>,
    k_map: Vec<(usize, usize)>,
    m_map: Vec<(usize, usize)>,
    k_nnz: usize,
    m_nnz: usize,
}

impl ShiftedPattern {
    /// Build the union pattern of the lower triangles of `k` and `m` (same square size).
    pub fn new(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        let n = k.nrows();
        if k.ncols() != n || m.nrows() != n || m.ncols() != n {
            bail!(
                "K ({}x{}) and M ({}x{}) must be square of the same size",
                k.nrows(),
                k.ncols(),
                m.nrows(),
                m.ncols()
            );
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0usize);
        let mut row_idx: Vec<usize> = Vec::with_capacity(k.compute_nnz() / 2 + n);
        let mut mark = vec![usize::MAX; n];
        let mut local: Vec<usize> = Vec::new();
        for j in 0..n {
            local.clear();
            for i in k.row_idx_of_col(j).chain(m.row_idx_of_col(j)) {
                if i >= j && mark[i] != j {
                    mark[i] = j;
                    local.push(i);
                }
            }
            local.sort_unstable();
            row_idx.extend_from_slice(&local);
            col_ptr.push(row_idx.len());
        }
        // Position lookup per column via the `mark` array reused as a position table.
        let mut pos = vec![usize::MAX; n];
        let mut k_map = Vec::new();
        let mut m_map = Vec::new();
        for j in 0..n {
            for p in col_ptr[j]..col_ptr[j + 1] {
                pos[row_idx[p]] = p;
            }
            for (mat, map) in [(k, &mut k_map), (m, &mut m_map)] {
                let range = mat.col_range(j);
                for (off, i) in mat.row_idx_of_col(j).enumerate() {
                    if i >= j {
                        map.push((range.start + off, pos[i]));
                    }
                }
            }
        }
        let nnz = row_idx.len();
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let _ = nnz;
        Ok(Self { pattern, k_map, m_map, k_nnz: k.compute_nnz(), m_nnz: m.compute_nnz() })
    }

    /// The union pattern (lower triangle).
    pub fn pattern(&self) -> SymbolicSparseColMatRef<'_, usize> {
        self.pattern.rb()
    }

    /// `K - sigma M` (lower triangle) on the union pattern. `k`, `m` must be the matrices
    /// this pattern was built from (same patterns).
    pub fn shifted(
        &self,
        k: SparseColMatRef<'_, usize, f64>,
        m: SparseColMatRef<'_, usize, f64>,
        sigma: f64,
    ) -> Result<SparseColMat<usize, f64>> {
        if k.compute_nnz() != self.k_nnz || m.compute_nnz() != self.m_nnz {
            bail!("K or M pattern differs from the one the shifted pattern was built from");
        }
        let mut vals = vec![0.0; self.pattern.row_idx().len()];
        let (kv, mv) = (k.val(), m.val());
        for &(src, dst) in &self.k_map {
            vals[dst] += kv[src];
        }
        if sigma != 0.0 {
            for &(src, dst) in &self.m_map {
                vals[dst] -= sigma * mv[src];
            }
        }
        Ok(SparseColMat::new(self.pattern.clone(), vals))
    }
}

/// Convenience: lower triangle of `K - sigma M` on the union pattern.
pub fn shifted_matrix(
    k: SparseColMatRef<'_, usize, f64>,
    m: SparseColMatRef<'_, usize, f64>,
    sigma: f64,
) -> Result<SparseColMat<usize, f64>> {
    ShiftedPattern::new(k, m)?.shifted(k, m, sigma).context("forming K - sigma M")
}

use faer::reborrow::Reborrow;

/// The symbolic part of a shift-invert solve of `K x = lambda M x`: the union pattern of the
/// lower triangles and its symbolic Cholesky analysis (AMD ordering, supernodes).
#[derive(Debug)]
pub struct Analysis {
    /// Union pattern with the positions of K's and M's entries in it.
    pub pattern: ShiftedPattern,
    /// Symbolic factorization of the pattern.
    pub symbolic: SymbolicFactor,
}

impl Analysis {
    /// Analyse the patterns of `k` and `m`.
    pub fn new(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        let pattern = ShiftedPattern::new(k, m)?;
        let symbolic = SymbolicFactor::analyze(pattern.pattern())?;
        Ok(Self { pattern, symbolic })
    }

    /// Analyse the patterns of `k` and `m` for a matrix made of dense cliques (an assembly of
    /// superelements): the ordering is the better (fewer factor entries) of AMD without
    /// dense-row detection and the static minimum-degree order (ascending degree, then index).
    ///
    /// Why: AMD's default treats rows of degree above 10 sqrt(n) as dense and orders them
    /// last, together. In an assembly of superelements every DOF of a large part is such a
    /// row (its dense block), so the chuck's and the core bit's DOFs formed one trailing
    /// dense block. The static degree order puts each part's DOFs that no connector touches
    /// (their neighbours are their part's clique) before the connected ones: 4.55 M factor
    /// entries against 4.87-4.90 M (AMD, with or without dense rows) for the default machine.
    pub fn new_clique_aware(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>) -> Result<Self> {
        let pattern = ShiftedPattern::new(k, m)?;
        let p = pattern.pattern();
        let control = faer::sparse::linalg::amd::Control { dense: -1.0, ..Default::default() };
        let amd = SymbolicFactor::analyze_with(p, control)?;
        let deg = super::ordering::degrees(p);
        let mut order: Vec<usize> = (0..p.nrows()).collect();
        order.sort_by_key(|&j| (deg[j], j));
        let by_degree = SymbolicFactor::analyze_ordered(p, &order)?;
        let symbolic = if by_degree.factor_nnz() < amd.factor_nnz() { by_degree } else { amd };
        Ok(Self { pattern, symbolic })
    }
}

/// Analyses kept by [`cached_analysis`] (most recent last).
const ANALYSES_KEPT: usize = 4;

static ANALYSES: std::sync::Mutex<Vec<([u8; 32], Arc<Analysis>)>> = std::sync::Mutex::new(Vec::new());

/// The [`Analysis`] of `k` and `m`, reused from an earlier call in this process when both
/// sparsity patterns are exactly the same (key: blake3 of the dimensions, column pointers and
/// row indices of both). The ordering and the supernodal structure depend on the pattern
/// only, so a reused analysis gives bit-identical factorizations; the values of `k` and `m`
/// are never part of it. Keeps the last few patterns (a design study has one per geometry).
pub fn cached_analysis(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>) -> Result<Arc<Analysis>> {
    cached_analysis_with(k, m, false)
}

/// [`cached_analysis`], with [`Analysis::new_clique_aware`] when `clique_order` (the flag is
/// part of the key).
pub fn cached_analysis_with(k: SparseColMatRef<'_, usize, f64>, m: SparseColMatRef<'_, usize, f64>, clique_order: bool) -> Result<Arc<Analysis>> {
    let mut h = blake3::Hasher::new();
    h.update(&[clique_order as u8]);
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 16);
    let feed = |h: &mut blake3::Hasher, buf: &mut Vec<u8>, v: usize, flush: bool| {
        buf.extend_from_slice(&(v as u64).to_le_bytes());
        if flush || buf.len() >= (1 << 16) {
            h.update(buf);
            buf.clear();
        }
    };
    for a in [k, m] {
        feed(&mut h, &mut buf, a.nrows(), false);
        feed(&mut h, &mut buf, a.ncols(), false);
        for j in 0..a.ncols() {
            feed(&mut h, &mut buf, a.col_range(j).len(), false);
            for i in a.row_idx_of_col(j) {
                feed(&mut h, &mut buf, i, false);
            }
        }
    }
    h.update(&buf);
    let key = *h.finalize().as_bytes();
    if let Ok(list) = ANALYSES.lock() {
        if let Some((_, a)) = list.iter().find(|(kk, _)| *kk == key) {
            return Ok(a.clone());
        }
    }
    // Analysed outside the lock (two threads may both analyse a new pattern: same result).
    let a = Arc::new(if clique_order { Analysis::new_clique_aware(k, m)? } else { Analysis::new(k, m)? });
    if let Ok(mut list) = ANALYSES.lock() {
        if !list.iter().any(|(kk, _)| *kk == key) {
            if list.len() >= ANALYSES_KEPT {
                list.remove(0);
            }
            list.push((key, a.clone()));
        }
    }
    Ok(a)
}
