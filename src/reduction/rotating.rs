//! Rotating-body terms of a part, exact for the discretized body.
//!
//! With the recovery R (mesh DOFs = R q) and the scalar consistent mass M_s (same for every
//! direction), the invariants P_ab = R_a^T M_s R_b (a, b = x, y, z; R_a the a-rows of R),
//! s_a = R_a^T M_s 1 and q_ab = R_a^T M_s x_b determine every inertia term of the body in a frame
//! spinning with angular velocity Omega e (and, with the rigid mass matrix, for any frame motion):
//!   gyroscopic (Coriolis)   G(e) = sum_ab skew(e)_ab P_ab          (term 2 Omega G q')
//!   spin softening          S(e) = sum_ab (delta_ab - e_a e_b) P_ab (term -Omega^2 S q)
//!   centrifugal load        f(e) = sum_ab (delta_ab - e_a e_b) q_ab (term +Omega^2 f)
//! Centrifugal stress stiffening: the geometric stiffness of the full mesh under the prestress
//! of the six unit products W = omega omega^T (xx, yy, zz, xy, xz, yz), each computed by a static
//! solve with the frame condition (the frame interface's reference node held), projected on R;
//! at run time K_sigma = sum W_ab K_ab.
//!
//! The same operators on the mesh (`full_operators`) let the reduced results be checked against
//! the full model solved the same way.

use super::coupling::Interface;
use super::craig_bampton::{CoupledProblem, Superelement, coupled_problem};
use super::dense::DenseMatrix;
use crate::dof_partition::{DofSubset, sub_block};
use crate::mesh::Mesh;
use faer::Mat;
use faer::sparse::{SparseColMat, Triplet};
use serde::{Deserialize, Serialize};

/// Invariants of one superelement.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RotatingInvariants {
    /// P_ab, index 3a + b (nr x nr each; read from the file on first use).
    pub p: Vec<super::lazy_matrix::LazyMatrix>,
    /// s_a = R_a^T M_s 1 (nr each).
    pub s: Vec<Vec<f64>>,
    /// q_ab = R_a^T M_s x_b, index 3a + b (nr each).
    pub q: Vec<Vec<f64>>,
    /// Reduced geometric stiffness for unit W_xx, W_yy, W_zz, W_xy, W_xz, W_yz (empty if not computed).
    pub kg: Vec<DenseMatrix>,
    /// Interface whose reference node held the body in the prestress solves (frame condition).
    pub frame_interface: Option<String>,
    /// A point on the spin (symmetry) axis, part coordinates (m).
    pub spin_point: [f64; 3],
    /// Unit spin axis, part coordinates.
    pub spin_axis: [f64; 3],
    /// Inertial-frame gyroscopic matrix for unit spin about the spin axis (skew; term
    /// +Omega G q'), see [`crate::fe::convective`].
    pub gyro_inertial: DenseMatrix,
    /// Inertial-frame convective matrix for unit spin (term -Omega^2 B q; use together with the
    /// stress stiffening, which cancels it for rigid motion).
    pub convective: DenseMatrix,
}

/// skew(e) so that skew(e) v = e x v.
pub fn skew(e: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]]
}

fn comb(p: &[super::lazy_matrix::LazyMatrix], w: &[[f64; 3]; 3]) -> anyhow::Result<Mat<f64>> {
    let nr = p.first().map(|m| m.nrows()).unwrap_or(0);
    let mut out = Mat::<f64>::zeros(nr, nr);
    for a in 0..3 {
        for b in 0..3 {
            let c = w[a][b];
            if c != 0.0 {
                let pm = p.get(3 * a + b).ok_or_else(|| anyhow::anyhow!("rotating invariants lack P_ab"))?.get()?;
                for j in 0..nr {
                    for i in 0..nr {
                        out[(i, j)] += c * pm.get(i, j);
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Weights of the unit products for a spin axis e: W = e e^T.
fn product_weights(e: [f64; 3]) -> [f64; 6] {
    [e[0] * e[0], e[1] * e[1], e[2] * e[2], e[0] * e[1], e[0] * e[2], e[1] * e[2]]
}

impl RotatingInvariants {
    /// Gyroscopic matrix G(e) (skew-symmetric); reads P_ab from the file on first use.
    pub fn gyroscopic(&self, e: [f64; 3]) -> anyhow::Result<Mat<f64>> {
        comb(&self.p, &skew(e))
    }

    /// Spin-softening matrix S(e) (symmetric, enters as -Omega^2 S); reads P_ab on first use.
    pub fn spin_softening(&self, e: [f64; 3]) -> anyhow::Result<Mat<f64>> {
        let mut w = [[0.0; 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                w[a][b] = (if a == b { 1.0 } else { 0.0 }) - e[a] * e[b];
            }
        }
        comb(&self.p, &w)
    }

    /// Stress stiffening per Omega^2 about e (zero matrix when not computed).
    pub fn stress_stiffening(&self, e: [f64; 3]) -> Option<Mat<f64>> {
        if self.kg.len() != 6 {
            return None;
        }
        let w = product_weights(e);
        let nr = self.kg[0].nrows;
        let mut out = Mat::<f64>::zeros(nr, nr);
        for (c, k) in w.iter().zip(&self.kg) {
            if *c != 0.0 {
                for j in 0..nr {
                    for i in 0..nr {
                        out[(i, j)] += c * k.get(i, j);
                    }
                }
            }
        }
        Some(out)
    }
}

/// The scalar consistent mass M_s (nodes x nodes) from the assembled M.
pub fn scalar_mass(m: &SparseColMat<usize, f64>) -> SparseColMat<usize, f64> {
    let n = m.nrows() / 3;
    let cp = m.symbolic().col_ptr();
    let ri = m.symbolic().row_idx();
    let v = m.val();
    let mut t = Vec::new();
    for j in (0..m.ncols()).step_by(3) {
        for p in cp[j]..cp[j + 1] {
            if ri[p] % 3 == 0 {
                t.push(Triplet::new(ri[p] / 3, j / 3, v[p]));
            }
        }
    }
    SparseColMat::try_new_from_triplets(n, n, &t).expect("indices in range")
}

/// Mesh-level operators (original numbering, 3 per node) for spin about e:
/// gyroscopic M_s (x) skew(e) and spin softening M_s (x) (I - e e^T).
pub fn full_operators(ms: &SparseColMat<usize, f64>, e: [f64; 3]) -> (SparseColMat<usize, f64>, SparseColMat<usize, f64>) {
    let n = ms.nrows();
    let cp = ms.symbolic().col_ptr();
    let ri = ms.symbolic().row_idx();
    let v = ms.val();
    let sk = skew(e);
    let mut g = Vec::new();
    let mut s = Vec::new();
    for j in 0..n {
        for p in cp[j]..cp[j + 1] {
            let i = ri[p];
            for a in 0..3 {
                for b in 0..3 {
                    if sk[a][b] != 0.0 {
                        g.push(Triplet::new(3 * i + a, 3 * j + b, v[p] * sk[a][b]));
                    }
                    let w = (if a == b { 1.0 } else { 0.0 }) - e[a] * e[b];
                    if w != 0.0 {
                        s.push(Triplet::new(3 * i + a, 3 * j + b, v[p] * w));
                    }
                }
            }
        }
    }
    (
        SparseColMat::try_new_from_triplets(3 * n, 3 * n, &g).expect("in range"),
        SparseColMat::try_new_from_triplets(3 * n, 3 * n, &s).expect("in range"),
    )
}

/// Centrifugal load (mesh DOFs) of unit product `k` (xx, yy, zz, xy, xz, yz):
/// f = M (W x - tr(W) x) ... sign: the inertial force -rho omega x (omega x x) = rho (|w|^2 x - w (w.x)).
pub(crate) fn unit_centrifugal_load(mesh: &Mesh, m: &SparseColMat<usize, f64>, k: usize) -> Vec<f64> {
    let (a, b) = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)][k];
    let mut w = [[0.0; 3]; 3];
    w[a][b] = 1.0;
    w[b][a] = 1.0;
    let tr = w[0][0] + w[1][1] + w[2][2];
    // Acceleration field per unit density: tr(W) x - W x.
    let mut acc = vec![0.0; 3 * mesh.node_count()];
    for (i, x) in mesh.coords.iter().enumerate() {
        for d in 0..3 {
            acc[3 * i + d] = tr * x[d] - (w[d][0] * x[0] + w[d][1] * x[1] + w[d][2] * x[2]);
        }
    }
    let am = faer::MatRef::from_column_major_slice(&acc, acc.len(), 1);
    let f = m * am;
    (0..acc.len()).map(|i| f[(i, 0)]).collect()
}

/// Compute the invariants of a superelement. With `frame_interface` given (a coupling
/// interface), the six prestress solves hold its reference node and the reduced geometric
/// stiffness matrices are formed; otherwise only the inertia invariants are.
pub fn compute(
    se: &Superelement,
    mesh: &Mesh,
    interfaces: &[Interface],
    frame_interface: Option<&str>,
) -> anyhow::Result<RotatingInvariants> {
    let asm = crate::fe::assembly::assemble(mesh)?;
    compute_with_mass(se, mesh, &asm.m, interfaces, frame_interface, None)
}

/// The spin axis of a body: the given one (a NaN point means the centre of mass), else the
/// principal axis whose moment differs most from the other two, through the centre of mass.
pub fn spin_axis_of(mass: &super::craig_bampton::MassProperties, given: Option<([f64; 3], [f64; 3])>) -> anyhow::Result<([f64; 3], [f64; 3])> {
    let c = mass.centre_of_mass;
    if let Some((p, a)) = given {
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        anyhow::ensure!(n.is_finite() && n > 0.0, "spin_axis {a:?} must be a non-zero vector");
        let p = if p.iter().all(|v| v.is_finite()) { p } else { c };
        return Ok((p, [a[0] / n, a[1] / n, a[2] / n]));
    }
    let j = nalgebra::Matrix3::from_fn(|a, b| mass.inertia_com[a][b]);
    let eig = nalgebra::SymmetricEigen::new(j);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let l: Vec<f64> = idx.iter().map(|&i| eig.eigenvalues[i]).collect();
    let pick = if l[1] - l[0] > l[2] - l[1] { idx[0] } else { idx[2] };
    let v = eig.eigenvectors.column(pick);
    // A reproducible sign: the largest component positive.
    let s = if v.iter().fold(0.0f64, |m, x| if x.abs() > m.abs() { *x } else { m }) < 0.0 { -1.0 } else { 1.0 };
    Ok((c, [s * v[0], s * v[1], s * v[2]]))
}

/// [`compute`] with the mesh's assembled mass matrix `m` (original numbering) already at hand,
/// so the reduction does not assemble the mesh a second time.
pub fn compute_with_mass(
    se: &Superelement,
    mesh: &Mesh,
    m: &SparseColMat<usize, f64>,
    interfaces: &[Interface],
    frame_interface: Option<&str>,
    spin: Option<([f64; 3], [f64; 3])>,
) -> anyhow::Result<RotatingInvariants> {
    let ms = scalar_mass(m);
    let r = se.recovery.get()?.to_faer();
    let nn = mesh.node_count();
    let nr = r.ncols();
    let ra: Vec<Mat<f64>> = (0..3).map(|a| Mat::from_fn(nn, nr, |i, j| r[(3 * i + a, j)])).collect();
    let msr: Vec<Mat<f64>> = ra.iter().map(|x| crate::eigen::spmm::symmetric_times_block(ms.as_ref(), x.as_ref())).collect();
    // P_ba = P_ab^T: six products instead of nine.
    let mut p: Vec<super::lazy_matrix::LazyMatrix> = vec![Default::default(); 9];
    for a in 0..3 {
        for b in a..3 {
            let pab = ra[a].transpose() * &msr[b];
            if a != b {
                p[3 * b + a] = DenseMatrix::from_faer(pab.transpose()).into();
            }
            p[3 * a + b] = DenseMatrix::from_faer(pab.as_ref()).into();
        }
    }
    let ones = Mat::from_fn(nn, 1, |_, _| 1.0);
    let mones = &ms * &ones;
    let s: Vec<Vec<f64>> = (0..3).map(|a| (ra[a].transpose() * &mones).col(0).iter().copied().collect()).collect();
    let mut q = Vec::with_capacity(9);
    for a in 0..3 {
        for b in 0..3 {
            let xb = Mat::from_fn(nn, 1, |i, _| mesh.coords[i][b]);
            let mx = &ms * &xb;
            q.push((ra[a].transpose() * &mx).col(0).iter().copied().collect());
        }
    }
    // Inertial-frame operators about the spin axis: sum_a R_a^T X_s R_a for X = G, B.
    let (spin_point, spin_axis) = spin_axis_of(&se.mass_full, spin)?;
    let (gs, bs) = crate::fe::convective::assemble_convective(mesh, spin_point, spin_axis)?;
    let gsc = scalar_mass(&gs);
    let bsc = scalar_mass(&bs);
    let mut gr = Mat::<f64>::zeros(nr, nr);
    let mut br = Mat::<f64>::zeros(nr, nr);
    for a in 0..3 {
        gr += ra[a].transpose() * (&gsc * &ra[a]);
        br += ra[a].transpose() * (&bsc * &ra[a]);
    }
    let gr = Mat::from_fn(nr, nr, |i, j| 0.5 * (gr[(i, j)] - gr[(j, i)]));
    let br = Mat::from_fn(nr, nr, |i, j| 0.5 * (br[(i, j)] + br[(j, i)]));
    let mut kg = Vec::new();
    if let Some(fi) = frame_interface {
        let ops = prestress_operators(mesh, interfaces, &se.clamped_nodes(), fi)?;
        for kgf in &ops {
            let kr = &r.transpose() * &(kgf * &r);
            let kr = Mat::from_fn(nr, nr, |i, j| 0.5 * (kr[(i, j)] + kr[(j, i)]));
            kg.push(DenseMatrix::from_faer(kr.as_ref()));
        }
    }
    Ok(RotatingInvariants {
        p,
        s,
        q,
        kg,
        frame_interface: frame_interface.map(|s| s.to_string()),
        spin_point,
        spin_axis,
        gyro_inertial: DenseMatrix::from_faer(gr.as_ref()),
        convective: DenseMatrix::from_faer(br.as_ref()),
    })
}

/// The six mesh-level geometric stiffness matrices (original numbering) under the prestress
/// of the unit products W_xx, W_yy, W_zz, W_xy, W_xz, W_yz, with the reference node of
/// `frame_interface` held (and the part's clamps).
pub fn prestress_operators(
    mesh: &Mesh,
    interfaces: &[Interface],
    clamp_nodes: &[usize],
    frame_interface: &str,
) -> anyhow::Result<Vec<SparseColMat<usize, f64>>> {
    let cp: CoupledProblem = coupled_problem(mesh, interfaces, clamp_nodes)?;
    let fi = cp
        .transform
        .interfaces
        .iter()
        .find(|i| i.name.eq_ignore_ascii_case(frame_interface))
        .ok_or_else(|| anyhow::anyhow!("frame interface '{frame_interface}' is not an interface of the part"))?;
    let held: Vec<usize> = fi.dofs.iter().map(|&d| cp.free.local[d]).filter(|&d| d != usize::MAX).collect();
    let keep: Vec<bool> = (0..cp.free.len()).map(|i| !held.contains(&i)).collect();
    let sub = DofSubset::from_mask(&keep);
    let kff = sub_block(&cp.k, &sub, &sub);
    let sym = crate::eigen::factor::SymbolicFactor::analyze(kff.symbolic())?;
    let fac = crate::eigen::factor::SymFactor::cholesky(&sym, kff.as_ref())
        .map_err(|e| anyhow::anyhow!("prestress solve: stiffness not positive definite with '{frame_interface}' held: {e}"))?;
    let mut out = Vec::with_capacity(6);
    for k in 0..6 {
        let f_orig = unit_centrifugal_load(mesh, &cp.m_orig, k);
        let f_new = cp.transform.reduce_load(&f_orig);
        let mut rhs = Mat::from_fn(sub.len(), 1, |i, _| f_new[cp.free.full[sub.full[i]]]);
        fac.solve_in_place(rhs.as_mut());
        let mut u_new = vec![0.0; cp.transform.n_new];
        for i in 0..sub.len() {
            u_new[cp.free.full[sub.full[i]]] = rhs[(i, 0)];
        }
        let u = cp.transform.expand(&u_new);
        let st = crate::fe::assembly::element_stresses(mesh, &u)?;
        out.push(crate::fe::assembly::assemble_geometric(mesh, &st)?);
    }
    Ok(out)
}
