//! The Craig-Bampton reduction: u = Psi u_b + Phi eta.
//!
//! Interfaces are first applied as couplings (see `coupling`), giving an ordinary sparse
//! problem whose boundary DOFs are the reference-node DOFs and the DOFs of `nodes`
//! interfaces. One sparse Cholesky factorization of K_ii yields every static constraint mode
//! Psi_i = -K_ii^-1 K_ib; the fixed-interface normal modes Phi come from the shift-invert
//! Lanczos solver on (K_ii, M_ii) up to a cutoff or a count. Reduced matrices are formed as
//! X^T K X and X^T M X with the full basis X and symmetrized (they are symmetric to round-off).

use super::coupling::{CouplingTransform, Interface, InterfaceDofs, build_transform};
use super::dense::DenseMatrix;
use crate::dof_partition::{DofSubset, sub_block};
use crate::eigen::factor::{SymFactor, SymbolicFactor};
use crate::eigen::lanczos::{EigenOptions, solve_generalized_with};
use crate::mesh::Mesh;
use faer::Mat;
use faer::sparse::SparseColMat;
use serde::{Deserialize, Serialize};

/// How many fixed-interface modes to keep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ModeSelection {
    /// A fixed number of modes.
    Count(usize),
    /// All modes below this frequency (Hz).
    Cutoff(f64),
}

/// Settings of one reduction.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReductionSettings {
    /// Fixed-interface modes kept.
    pub modes: ModeSelection,
    /// Nodes clamped in all translations before the reduction (supports of the part).
    pub clamp_nodes: Vec<usize>,
    /// Interface whose reference node defines the floating frame (frame condition of the
    /// rotating-body terms); with it, centrifugal stress stiffening is computed.
    #[serde(default)]
    pub frame_interface: Option<String>,
    /// Spin axis of the part (point, direction) in part coordinates, for the inertial-frame
    /// gyroscopic and convective operators; `None`: the principal axis of the distinct
    /// moment of inertia through the centre of mass (the symmetry axis of a rotor).
    #[serde(default)]
    pub spin_axis: Option<([f64; 3], [f64; 3])>,
    /// Residual vectors for interior loads, appended to the fixed-interface modes:
    /// "centrifugal" (unit spin about the spin axis), "gravity_x", "gravity_y", "gravity_z"
    /// (uniform unit acceleration).
    #[serde(default)]
    pub residual_vectors: Vec<String>,
}

/// Mass properties from the consistent mass matrix: exact for the discretized body.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MassProperties {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass (m).
    pub centre_of_mass: [f64; 3],
    /// Inertia tensor about the centre of mass (kg m^2).
    pub inertia_com: [[f64; 3]; 3],
    /// The 6x6 rigid-body mass matrix about the origin (translations, rotations).
    pub rigid_mass_6x6: [[f64; 6]; 6],
}

impl MassProperties {
    /// From the 6x6 rigid-body mass matrix about the origin.
    pub fn from_rigid_mass(r: [[f64; 6]; 6]) -> Self {
        let m = r[0][0];
        // r[0..3][3..6] = -m skew(c) for translations x rotations: recover c.
        let c = if m > 0.0 { [r[2][4] / m, r[0][5] / m, r[1][3] / m] } else { [0.0; 3] };
        let mut j = [[0.0; 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                j[a][b] = r[3 + a][3 + b];
            }
        }
        // Parallel-axis theorem: J_c = J_o - m (|c|^2 I - c c^T).
        let cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
        for a in 0..3 {
            for b in 0..3 {
                j[a][b] -= m * ((if a == b { cc } else { 0.0 }) - c[a] * c[b]);
            }
        }
        MassProperties { mass: m, centre_of_mass: c, inertia_com: j, rigid_mass_6x6: r }
    }
}

/// The six rigid-body fields (ux, uy, uz, rx, ry, rz about the origin) on the mesh nodes.
pub fn rigid_fields(coords: &[[f64; 3]]) -> Mat<f64> {
    let n = coords.len();
    let mut r = Mat::<f64>::zeros(3 * n, 6);
    for (i, x) in coords.iter().enumerate() {
        for d in 0..3 {
            r[(3 * i + d, d)] = 1.0;
        }
        // theta x x for unit theta about each axis
        r[(3 * i + 1, 3)] = -x[2];
        r[(3 * i + 2, 3)] = x[1];
        r[(3 * i, 4)] = x[2];
        r[(3 * i + 2, 4)] = -x[0];
        r[(3 * i, 5)] = -x[1];
        r[(3 * i + 1, 5)] = x[0];
    }
    r
}

/// A Craig-Bampton superelement of one part.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Superelement {
    /// Part name.
    pub name: String,
    /// Interfaces with their DOFs in the reduced numbering (boundary DOFs come first).
    pub interfaces: Vec<InterfaceDofs>,
    /// Number of boundary DOFs.
    pub n_boundary: usize,
    /// Number of fixed-interface modes.
    pub n_modal: usize,
    /// Cutoff used (Hz): the requested cutoff, or the highest kept mode for a count.
    pub fcut_hz: f64,
    /// Frequencies of the kept fixed-interface modes (Hz).
    pub modal_frequencies_hz: Vec<f64>,
    /// Reduced stiffness (nb + nm square).
    pub k: DenseMatrix,
    /// Reduced mass.
    pub m: DenseMatrix,
    /// Recovery operator back to the mesh DOFs (3 per node): u = R q (read from the file on
    /// first use).
    pub recovery: super::lazy_matrix::LazyMatrix,
    /// Mass properties of the full mesh.
    pub mass_full: MassProperties,
    /// Mass properties of the reduced model.
    pub mass_reduced: MassProperties,
    /// Mesh DOFs clamped before the reduction.
    pub clamped_dofs: Vec<usize>,
    /// Rotating-body invariants (gyroscopic, spin softening, centrifugal, stress stiffening).
    #[serde(default)]
    pub rotating: Option<super::rotating::RotatingInvariants>,
}

/// Interiors smaller than this are factored directly (see [`InteriorSolver::new`]).
pub const SPLIT_MIN_DOFS: usize = 30_000;

/// How the interior problem K_ii is solved: one sparse Cholesky factor, or the pinned split
/// that keeps an RBE3 seat's coupling clique out of the factor (see
/// [`super::pinned_interior`]).
pub enum InteriorSolver {
    /// Cholesky factor of the assembled K_ii.
    Direct(SymFactor),
    /// Pinned sparse factor plus low-rank coupling (Woodbury).
    Split(super::pinned_interior::PinnedInterior),
}

impl InteriorSolver {
    /// The split when the couplings have dependent DOFs and it applies, the direct factor
    /// otherwise.
    pub fn new(cp: &CoupledProblem, interior: &DofSubset, k_ii: &SparseColMat<usize, f64>) -> anyhow::Result<Self> {
        // The clique's fill only costs on large parts; below this size the direct factor is
        // cheap, and it keeps the small parts' bases bit-for-bit as they were (the Friswell
        // rigid-disk Campbell benchmark lost a backward-whirl mode with a split-reduced shaft
        // whose reduced K and M give the same free-free frequencies: under investigation).
        // ROTORCMS_DIRECT_INTERIOR=1 forces the direct factor (for comparisons).
        if interior.len() < SPLIT_MIN_DOFS || std::env::var_os("ROTORCMS_DIRECT_INTERIOR").is_some() {
            return Self::direct(k_ii);
        }
        match Self::split(cp, interior, k_ii)? {
            Some(s) => Ok(s),
            None => Self::direct(k_ii),
        }
    }

    /// The pinned split when it applies and passes its residual check (`None` otherwise).
    pub fn split(cp: &CoupledProblem, interior: &DofSubset, k_ii: &SparseColMat<usize, f64>) -> anyhow::Result<Option<Self>> {
        let rows: super::pinned_interior::InteriorRows = cp
            .transform
            .rows
            .iter()
            .map(|row| {
                row.iter()
                    .filter_map(|&(c, v)| {
                        let f = cp.free.local[c];
                        if f == usize::MAX {
                            return None;
                        }
                        let i = interior.local[f];
                        (i != usize::MAX).then_some((i, v))
                    })
                    .collect()
            })
            .collect();
        let split = super::pinned_interior::PinnedInterior::new(&rows, interior.len(), &cp.k_orig, &cp.m_orig)?;
        if let Some(split) = split {
            // Woodbury forms its answer as a difference: prove it on a load that excites
            // everything (a deterministic pseudo-random vector) before trusting it.
            let n = interior.len();
            let mut state = 0x2545F4914F6CDD1Du64;
            let b = Mat::<f64>::from_fn(n, 1, |_, _| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            });
            let mut x = b.clone();
            split.solve_in_place(x.as_mut());
            let r = &b - crate::eigen::spmm::symmetric_times_block(k_ii.as_ref(), x.as_ref());
            let rel = r.norm_l2() / b.norm_l2();
            // The capacitance carries the condensed stiffness of the dependent DOFs as a
            // difference of stiffness-sized numbers, so the split solve is accurate to about
            // 1e-9 (106k tube: 1.9e-9) where the direct factor reaches 1e-13. That is ample
            // for the eigenvectors (the Sturm count is exact either way); the constraint modes
            // are refined against the assembled K_ii below.
            if rel < 1e-7 {
                if std::env::var_os("ROTORCMS_VERBOSE").is_some() {
                    eprintln!("reduce: pinned split accepted (residual {rel:.1e})");
                }
                return Ok(Some(Self::Split(split)));
            }
            if std::env::var_os("ROTORCMS_VERBOSE").is_some() {
                eprintln!("reduce: pinned split rejected (residual {rel:.1e}); direct factor");
            }
        }
        Ok(None)
    }

    /// The Cholesky factor of the assembled K_ii.
    pub fn direct(k_ii: &SparseColMat<usize, f64>) -> anyhow::Result<Self> {
        let symbolic = SymbolicFactor::analyze(k_ii.symbolic())?;
        Ok(Self::Direct(SymFactor::cholesky(&symbolic, k_ii.as_ref())?))
    }

    /// X <- K_ii^-1 X.
    pub fn solve_in_place(&self, x: faer::MatMut<'_, f64>) {
        match self {
            Self::Direct(f) => f.solve_in_place(x),
            Self::Split(s) => s.solve_in_place(x),
        }
    }

    /// One line for verbose output.
    pub fn describe(&self) -> String {
        match self {
            Self::Direct(f) => format!("direct Cholesky, {} factor entries", f.symbolic().factor_nnz()),
            Self::Split(s) => format!(
                "pinned split, {} factor entries, rank-{} coupling",
                s.factor_nnz(),
                2 * s.rank_half()
            ),
        }
    }
}

/// The intermediate full problem (couplings applied, clamps removed), kept for verification.
pub struct CoupledProblem {
    /// The transform.
    pub transform: CouplingTransform,
    /// Stiffness in the coupled numbering, clamped DOFs removed.
    pub k: SparseColMat<usize, f64>,
    /// Mass likewise.
    pub m: SparseColMat<usize, f64>,
    /// Free DOFs (coupled numbering) of the problem.
    pub free: DofSubset,
    /// Mesh mass matrix (original numbering) for mass properties.
    pub m_orig: SparseColMat<usize, f64>,
    /// Mesh stiffness matrix (original numbering), for the pinned split of the interior
    /// problem ([`super::pinned_interior`]).
    pub k_orig: SparseColMat<usize, f64>,
}

/// Build the coupled, clamped full problem of `mesh` with `interfaces`.
pub fn coupled_problem(
    mesh: &Mesh,
    interfaces: &[Interface],
    clamp_nodes: &[usize],
) -> anyhow::Result<CoupledProblem> {
    let verbose = std::env::var_os("ROTORCMS_VERBOSE").is_some();
    let t0 = std::time::Instant::now();
    let asm = crate::fe::assembly::assemble(mesh)?;
    let t_asm = t0.elapsed().as_secs_f64();
    let tr = build_transform(mesh, interfaces)?;
    let kt = tr.transform_matrix(&asm.k);
    let mt = tr.transform_matrix(&asm.m);
    if verbose {
        eprintln!("reduce: assembly {t_asm:.2} s, coupling transform {:.2} s", t0.elapsed().as_secs_f64() - t_asm);
    }
    let mut free_mask = vec![true; tr.n_new];
    for &n in clamp_nodes {
        for d in 0..3 {
            let row = &tr.rows[3 * n + d];
            if row.len() != 1 || row[0].1 != 1.0 {
                return Err(crate::InputError::Entity(format!(
                    "clamped node {} is a dependent node of a coupling; clamp the reference instead",
                    mesh.node_ids[n]
                ))
                .into());
            }
            free_mask[row[0].0] = false;
        }
    }
    // Nodes used by no element carry nothing: remove them.
    for (i, u) in mesh.used_nodes().iter().enumerate() {
        if !u {
            for d in 0..3 {
                let row = &tr.rows[3 * i + d];
                if row.len() == 1 {
                    free_mask[row[0].0] = false;
                }
            }
        }
    }
    let free = DofSubset::from_mask(&free_mask);
    let (k, m) = if free.len() == tr.n_new { (kt, mt) } else { (sub_block(&kt, &free, &free), sub_block(&mt, &free, &free)) };
    Ok(CoupledProblem { transform: tr, k, m, free, m_orig: asm.m, k_orig: asm.k })
}

fn sym_dense(a: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| 0.5 * (a[(i, j)] + a[(j, i)]))
}

/// X^T A X for sparse A and dense X.
fn project(a: &SparseColMat<usize, f64>, x: &Mat<f64>) -> Mat<f64> {
    let ax = crate::eigen::spmm::symmetric_times_block(a.as_ref(), x.as_ref());
    sym_dense(&(x.transpose() * &ax))
}

/// X^T K X for the Craig-Bampton basis X = [Psi Phi] without the dense n x nr^2 product:
/// K Psi vanishes on the interior rows (that is what makes Psi the constraint modes), so the
/// Psi-columns of X^T K X are the boundary rows of K X, and only the Phi-columns need the
/// interior rows (an n x nr x nm product).
fn project_stiffness_cb(k: &SparseColMat<usize, f64>, x: &Mat<f64>, b_rows: &[usize], i_rows: &[usize], nb: usize) -> Mat<f64> {
    let nr = x.ncols();
    let nm = nr - nb;
    let kx = crate::eigen::spmm::symmetric_times_block(k.as_ref(), x.as_ref());
    let mut kr = Mat::<f64>::zeros(nr, nr);
    for (b, &f) in b_rows.iter().enumerate() {
        for j in 0..nr {
            kr[(b, j)] += kx[(f, j)];
        }
    }
    if nm > 0 {
        let xi = Mat::from_fn(i_rows.len(), nr, |r, j| x[(i_rows[r], j)]);
        let kxi = Mat::from_fn(i_rows.len(), nm, |r, j| kx[(i_rows[r], nb + j)]);
        let add = xi.transpose() * &kxi;
        for i in 0..nr {
            for j in 0..nm {
                kr[(i, nb + j)] += add[(i, j)];
            }
        }
        // Phi^T K Psi = 0 up to round-off; use the transpose of the block just computed.
        for i in 0..nb {
            for j in 0..nm {
                kr[(nb + j, i)] = kr[(i, nb + j)];
            }
        }
    }
    sym_dense(&kr)
}

/// Static responses of the interior (interfaces held) to the requested body loads,
/// M-orthogonalized against the fixed-interface modes and among themselves, unit modal mass,
/// appended to the modes with their Rayleigh frequencies. With them the reduced model
/// reproduces the static response to those loads exactly.
#[allow(clippy::too_many_arguments)]
fn add_residual_vectors(
    mesh: &Mesh,
    cp: &CoupledProblem,
    interior: &DofSubset,
    fac: &InteriorSolver,
    k_ii: &SparseColMat<usize, f64>,
    m_ii: &SparseColMat<usize, f64>,
    mut phi: Mat<f64>,
    mut freqs: Vec<f64>,
    settings: &ReductionSettings,
) -> anyhow::Result<(Mat<f64>, Vec<f64>)> {
    let mass = MassProperties::from_rigid_mass(full_rigid_mass(mesh, &cp.m_orig));
    let (p, e) = super::rotating::spin_axis_of(&mass, settings.spin_axis)?;
    let ni = interior.len();
    for name in &settings.residual_vectors {
        let f_orig: Vec<f64> = match name.as_str() {
            "centrifugal" => {
                let w = [e[0] * e[0], e[1] * e[1], e[2] * e[2], e[0] * e[1], e[0] * e[2], e[1] * e[2]];
                let mut f = vec![0.0; 3 * mesh.node_count()];
                for (k, wk) in w.iter().enumerate() {
                    if *wk != 0.0 {
                        let fk = super::rotating::unit_centrifugal_load(mesh, &cp.m_orig, k);
                        f.iter_mut().zip(&fk).for_each(|(a, b)| *a += wk * b);
                    }
                }
                // The unit products act about the origin; the spin axis passes through p:
                // subtract the uniform part (I - e e^T) p of the acceleration field.
                let ep = e[0] * p[0] + e[1] * p[1] + e[2] * p[2];
                let ap = [p[0] - e[0] * ep, p[1] - e[1] * ep, p[2] - e[2] * ep];
                let a: Vec<f64> = (0..3 * mesh.node_count()).map(|i| ap[i % 3]).collect();
                let am = faer::MatRef::from_column_major_slice(&a, a.len(), 1);
                let fa = &cp.m_orig * am;
                f.iter_mut().enumerate().for_each(|(i, x)| *x -= fa[(i, 0)]);
                f
            }
            g @ ("gravity_x" | "gravity_y" | "gravity_z") => {
                let d = match g {
                    "gravity_x" => 0,
                    "gravity_y" => 1,
                    _ => 2,
                };
                let a: Vec<f64> = (0..3 * mesh.node_count()).map(|i| if i % 3 == d { 1.0 } else { 0.0 }).collect();
                let am = faer::MatRef::from_column_major_slice(&a, a.len(), 1);
                let f = &cp.m_orig * am;
                (0..a.len()).map(|i| f[(i, 0)]).collect()
            }
            other => anyhow::bail!("residual vector '{other}': use centrifugal, gravity_x, gravity_y or gravity_z"),
        };
        let f_new = cp.transform.reduce_load(&f_orig);
        let mut x = Mat::<f64>::from_fn(ni, 1, |i, _| f_new[cp.free.full[interior.full[i]]]);
        fac.solve_in_place(x.as_mut());
        // Two passes of M-orthogonalization against the basis so far.
        for _ in 0..2 {
            let mx = m_ii * &x;
            let c = phi.transpose() * &mx;
            x -= &phi * &c;
        }
        let mx = m_ii * &x;
        let mm: f64 = (0..ni).map(|i| x[(i, 0)] * mx[(i, 0)]).sum();
        let xx: f64 = (0..ni).map(|i| x[(i, 0)] * x[(i, 0)]).sum();
        if !(mm > 1e-24 * xx.max(1e-300)) {
            continue; // already in the span of the modes
        }
        x *= faer::Scale(1.0 / mm.sqrt());
        let kx = k_ii * &x;
        let kk: f64 = (0..ni).map(|i| x[(i, 0)] * kx[(i, 0)]).sum();
        let mut grown = Mat::<f64>::zeros(ni, phi.ncols() + 1);
        grown.subcols_mut(0, phi.ncols()).copy_from(&phi);
        grown.col_mut(phi.ncols()).copy_from(x.col(0));
        phi = grown;
        freqs.push(crate::eigen::lanczos::lambda_to_hz(kk));
    }
    Ok((phi, freqs))
}

/// Rigid-body mass matrix R^T M R of the mesh (original numbering).
pub fn full_rigid_mass(mesh: &Mesh, m: &SparseColMat<usize, f64>) -> [[f64; 6]; 6] {
    let r = rigid_fields(&mesh.coords);
    let p = project(m, &r);
    let mut out = [[0.0; 6]; 6];
    for a in 0..6 {
        for b in 0..6 {
            out[a][b] = p[(a, b)];
        }
    }
    out
}

/// Reduce `mesh` with `interfaces` to a Craig-Bampton superelement.
pub fn reduce(
    name: &str,
    mesh: &Mesh,
    interfaces: &[Interface],
    settings: &ReductionSettings,
    progress_in: &dyn Fn(&str),
) -> anyhow::Result<Superelement> {
    let t0 = std::time::Instant::now();
    let verbose = std::env::var_os("ROTORCMS_VERBOSE").is_some();
    let progress = |s: &str| {
        if verbose {
            eprintln!("reduce: {:8.2} s  {s}", t0.elapsed().as_secs_f64());
        }
        progress_in(s)
    };
    progress("assembling and coupling");
    let cp = coupled_problem(mesh, interfaces, &settings.clamp_nodes)?;
    let tr = &cp.transform;
    // Boundary DOFs in the order of the interfaces, in the free numbering.
    let mut is_boundary = vec![false; cp.free.len()];
    let mut b_order = Vec::new();
    for itf in &tr.interfaces {
        for &d in &itf.dofs {
            let f = cp.free.local[d];
            if f == usize::MAX {
                anyhow::bail!("interface '{}' is clamped; remove it from the clamp set", itf.name);
            }
            if !is_boundary[f] {
                is_boundary[f] = true;
                b_order.push(f);
            }
        }
    }
    let interior = DofSubset::from_mask(&is_boundary.iter().map(|b| !b).collect::<Vec<_>>());
    let nb = b_order.len();
    let bset = DofSubset {
        full: b_order.clone(),
        local: {
            let mut l = vec![usize::MAX; cp.free.len()];
            for (i, &f) in b_order.iter().enumerate() {
                l[f] = i;
            }
            l
        },
    };
    let k_ii = sub_block(&cp.k, &interior, &interior);
    let k_ib = sub_block(&cp.k, &interior, &bset);
    let m_ii = sub_block(&cp.m, &interior, &interior);
    progress("factoring K_ii and computing constraint modes");
    let fac = InteriorSolver::new(&cp, &interior, &k_ii).map_err(|e| {
        anyhow::anyhow!(
            "part '{name}': the interior stiffness is not positive definite ({e}); the interfaces and clamps do not hold the part"
        )
    })?;
    if verbose {
        eprintln!("reduce: interior solver: {}", fac.describe());
    }
    // Psi = -K_ii^-1 K_ib, with two steps of iterative refinement against the assembled K_ii
    // (the split solver forms its answer as a difference; the static exactness of the
    // reduction rests on these columns).
    let kib = k_ib.to_dense();
    let mut psi = kib.clone();
    fac.solve_in_place(psi.as_mut());
    for _ in 0..2 {
        let mut res = &kib - crate::eigen::spmm::symmetric_times_block(k_ii.as_ref(), psi.as_ref());
        fac.solve_in_place(res.as_mut());
        psi += res;
    }
    let psi = -psi;
    progress("fixed-interface modes");
    let opts = match settings.modes {
        ModeSelection::Count(n) => EigenOptions { n_modes: n, residuals: false, ..EigenOptions::default() },
        ModeSelection::Cutoff(f) => EigenOptions { n_modes: 0, fmax_hz: Some(f), residuals: false, ..EigenOptions::default() },
    };
    let (phi, freqs) = if matches!(settings.modes, ModeSelection::Count(0)) {
        (Mat::<f64>::zeros(interior.len(), 0), Vec::new())
    } else {
        let eo = EigenOptions { verbose, ..opts };
        let sol = match &fac {
            InteriorSolver::Direct(f) => solve_generalized_with(&k_ii, &m_ii, &eo, Some(f))?,
            InteriorSolver::Split(s) => crate::eigen::lanczos::solve_generalized_op(&k_ii, &m_ii, &eo, s)?,
        };
        let mut keep = sol.eigenvalues.len();
        if let ModeSelection::Count(n) = settings.modes {
            keep = keep.min(n);
        }
        if let ModeSelection::Cutoff(f) = settings.modes {
            keep = sol.frequencies_hz.iter().take_while(|&&x| x <= f).count();
        }
        (sol.vectors.subcols(0, keep).to_owned(), sol.frequencies_hz[..keep].to_vec())
    };
    let (phi, freqs) = if settings.residual_vectors.is_empty() {
        (phi, freqs)
    } else {
        progress("residual vectors");
        add_residual_vectors(mesh, &cp, &interior, &fac, &k_ii, &m_ii, phi, freqs, settings)?
    };
    let nm = phi.ncols();
    let nr = nb + nm;
    progress("projecting K and M");
    let nf = cp.free.len();
    let mut x = Mat::<f64>::zeros(nf, nr);
    for (b, &f) in b_order.iter().enumerate() {
        x[(f, b)] = 1.0;
    }
    for (i, &f) in interior.full.iter().enumerate() {
        for b in 0..nb {
            x[(f, b)] = psi[(i, b)];
        }
        for j in 0..nm {
            x[(f, nb + j)] = phi[(i, j)];
        }
    }
    let kr = project_stiffness_cb(&cp.k, &x, &b_order, &interior.full, nb);
    let mr = project(&cp.m, &x);
    // Recovery to mesh DOFs: u_orig = T (free -> coupled) X.
    let mut rec = Mat::<f64>::zeros(tr.n_orig, nr);
    for (o, row) in tr.rows.iter().enumerate() {
        for &(c, v) in row {
            let f = cp.free.local[c];
            if f != usize::MAX {
                for j in 0..nr {
                    rec[(o, j)] += v * x[(f, j)];
                }
            }
        }
    }
    // Interfaces renumbered to reduced coordinates.
    let mut itfs = tr.interfaces.clone();
    for itf in &mut itfs {
        for d in &mut itf.dofs {
            *d = bset.local[cp.free.local[*d]];
        }
    }
    // Mass properties: full from the mesh mass matrix, reduced from the rigid fields expressed
    // in reduced coordinates (boundary DOFs take rigid values, modal coordinates are zero).
    let mass_full = MassProperties::from_rigid_mass(full_rigid_mass(mesh, &cp.m_orig));
    let mut q_rigid = Mat::<f64>::zeros(nr, 6);
    for itf in &itfs {
        if itf.kind == super::coupling::CouplingKind::Nodes {
            for (k, &n) in itf.nodes.iter().enumerate() {
                let xn = mesh.coords[n];
                let rf = rigid_fields(&[xn]);
                for d in 0..3 {
                    for c in 0..6 {
                        q_rigid[(itf.dofs[3 * k + d], c)] = rf[(d, c)];
                    }
                }
            }
        } else {
            let rf = rigid_fields(&[itf.reference_point]);
            for d in 0..3 {
                for c in 0..6 {
                    q_rigid[(itf.dofs[d], c)] = rf[(d, c)];
                }
            }
            for d in 0..3 {
                q_rigid[(itf.dofs[3 + d], 3 + d)] = 1.0;
            }
        }
    }
    let mrig = q_rigid.transpose() * &mr * &q_rigid;
    let mut mrig_a = [[0.0; 6]; 6];
    for a in 0..6 {
        for b in 0..6 {
            mrig_a[a][b] = mrig[(a, b)];
        }
    }
    let mass_reduced = MassProperties::from_rigid_mass(mrig_a);
    let clamped_dofs: Vec<usize> =
        settings.clamp_nodes.iter().flat_map(|&n| (0..3).map(move |d| 3 * n + d)).collect();
    let mut se = Superelement {
        name: name.to_string(),
        interfaces: itfs,
        n_boundary: nb,
        n_modal: nm,
        fcut_hz: match settings.modes {
            ModeSelection::Cutoff(f) => f,
            ModeSelection::Count(_) => freqs.last().copied().unwrap_or(0.0),
        },
        modal_frequencies_hz: freqs,
        k: DenseMatrix::from_faer(kr.as_ref()),
        m: DenseMatrix::from_faer(mr.as_ref()),
        recovery: DenseMatrix::from_faer(rec.as_ref()).into(),
        mass_full,
        mass_reduced,
        clamped_dofs,
        rotating: None,
    };
    progress("rotating-body invariants");
    se.rotating = Some(super::rotating::compute_with_mass(
        &se,
        mesh,
        &cp.m_orig,
        interfaces,
        settings.frame_interface.as_deref(),
        settings.spin_axis,
    )?);
    progress("done");
    Ok(se)
}

impl Superelement {
    /// The bulk matrices stored as raw sections after the file's payload, in file order.
    pub fn sections(&self) -> Vec<&super::lazy_matrix::LazyMatrix> {
        let mut v = vec![&self.recovery];
        if let Some(r) = &self.rotating {
            v.extend(r.p.iter());
        }
        v
    }

    /// [`Superelement::sections`], mutable (same order).
    pub fn sections_mut(&mut self) -> Vec<&mut super::lazy_matrix::LazyMatrix> {
        let mut v = vec![&mut self.recovery];
        if let Some(r) = &mut self.rotating {
            v.extend(r.p.iter_mut());
        }
        v
    }

    /// Eigenfrequencies (Hz) of the reduced model with the given reduced DOFs held fixed.
    pub fn frequencies_hz(&self, fixed: &[usize]) -> anyhow::Result<Vec<f64>> {
        let nr = self.k.nrows;
        let keep: Vec<usize> = (0..nr).filter(|i| !fixed.contains(i)).collect();
        let k = Mat::from_fn(keep.len(), keep.len(), |i, j| self.k.get(keep[i], keep[j]));
        let m = Mat::from_fn(keep.len(), keep.len(), |i, j| self.m.get(keep[i], keep[j]));
        let (lam, _) = crate::eigen::dense::dense_generalized(k.as_ref(), m.as_ref())?;
        Ok(lam.iter().map(|&l| crate::eigen::lanczos::lambda_to_hz(l)).collect())
    }

    /// Mesh nodes clamped before the reduction.
    pub fn clamped_nodes(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.clamped_dofs.iter().map(|d| d / 3).collect();
        v.dedup();
        v
    }

    /// Reduced DOFs of an interface by name.
    pub fn interface_dofs(&self, name: &str) -> Option<&[usize]> {
        self.interfaces.iter().find(|i| i.name.eq_ignore_ascii_case(name)).map(|i| i.dofs.as_slice())
    }
}
