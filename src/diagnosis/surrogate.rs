//! A reduced-basis (Rayleigh-Ritz) surrogate of the diagnosed part, so the fits' inner loop
//! costs milliseconds instead of a sparse eigen solve.
//!
//! Basis V: the nominal model's lowest modes, rigid ones included, well beyond the measured
//! band (M-orthonormal). Every element's stiffness and mass are projected once, `V_e^T K_e V_e`,
//! and summed into groups of elements that every effect changes alike: the same axial range
//! (an axial slice) and main material or not. An evaluation then only scales and sums the
//! groups' r x r blocks, exactly as `PartContext::build` scales the elements:
//! - `youngs_modulus` / `density`: the main material's groups by the factor;
//! - `local_stiffness_loss`: each group by `1 - depth * frac`, `frac` the share of the group's
//!   axial extent inside the band (continuous in the band position, as in `effects.rs`);
//! - `added_mass`: each group's mass by `1 + alpha * frac`, `alpha` making the added mass exact.
//!
//! `outer_diameter` is not on the surrogate (see [`Surrogate::supports`]): its fits stay exact.
//!
//! The reduced problem is solved densely; modes are typed from the expanded Ritz shapes `V q`
//! by the classifier the exact path uses. The surrogate is an approximation (Rayleigh-Ritz
//! frequencies lie above the exact ones; a 70 % soft band is not in the span of the nominal
//! modes): the fits correct it by the exact-minus-surrogate difference at the current point
//! (`fit::fit_corrected`) and every reported number comes from the exact model.

use super::effects::{EffectKind, PartContext, PartSource};
use super::gap::Evaluation;
use crate::mesh::Mesh;
use crate::modal::mode_type::{AxisFrame, classify};
use crate::modal::{ModeReport, family_order};
use crate::updating::pairing::collapse;
use faer::Mat;
use rayon::prelude::*;

/// Most element groups a surrogate is built with (memory: two r x r blocks each).
pub const MAX_GROUPS: usize = 400;

/// Elements projected alike by every effect.
#[derive(Debug, Clone)]
struct Group {
    /// Axial range of its elements (positions along the part axis, m).
    z0: f64,
    z1: f64,
    /// Elements of the main material.
    main: bool,
}

/// Projected blocks of all groups.
#[derive(Debug, Clone)]
struct Projected {
    /// Per group: projected stiffness (r x r, column-major).
    k: Vec<Vec<f64>>,
    /// Per group: projected mass.
    m: Vec<Vec<f64>>,
    /// Per group: mass (kg).
    mass: Vec<f64>,
}

/// The reduced model of a part (see the module doc).
pub struct Surrogate {
    /// Basis size.
    pub r: usize,
    /// Rigid-body modes in the basis (the lowest reduced eigenpairs skipped).
    n_rigid: usize,
    /// Full-length basis, row-major (3 per node x r).
    basis: Vec<f64>,
    groups: Vec<Group>,
    nominal: Projected,
    coords: Vec<[f64; 3]>,
    frame: AxisFrame,
    /// Elastic modes returned per evaluation.
    n_elastic: usize,
    axial_element: f64,
    band_half_width: f64,
    /// Seconds to build (basis solve and projections).
    pub build_s: f64,
}

/// Element-to-group assignment of a mesh.
fn group_elements(ctx: &PartContext, mesh: &Mesh) -> (Vec<Group>, Vec<usize>) {
    let len = ctx.length().max(1e-12);
    let q = 1e-7 * len;
    let mut keys: std::collections::BTreeMap<(i64, i64, bool), usize> = Default::default();
    let mut groups = Vec::new();
    let mut of = Vec::with_capacity(mesh.elements.len());
    let main_name = ctx.material_name.to_ascii_lowercase();
    for e in &mesh.elements {
        let (z0, z1) = e.nodes.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &n| {
            let z = ctx.axial(mesh.coords[n]);
            (a.min(z), b.max(z))
        });
        let main = match &ctx.source {
            PartSource::Mesh { .. } => e.material == ctx.main_material,
            PartSource::Generated { .. } => mesh.materials[e.material].name.to_ascii_lowercase() == main_name,
        };
        let key = ((z0 / q).round() as i64, (z1 / q).round() as i64, main);
        let g = *keys.entry(key).or_insert_with(|| {
            groups.push(Group { z0, z1, main });
            groups.len() - 1
        });
        of.push(g);
    }
    (groups, of)
}

/// Project every element of `mesh` onto the basis and sum per group.
fn project(mesh: &Mesh, basis: &[f64], r: usize, of: &[usize], ng: usize) -> anyhow::Result<Projected> {
    let rr = r * r;
    let zero = || (vec![vec![0.0; rr]; ng], vec![vec![0.0; rr]; ng], vec![0.0; ng]);
    let res: anyhow::Result<(Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>)> = mesh
        .elements
        .par_iter()
        .enumerate()
        .with_min_len(64)
        .try_fold(zero, |(mut ks, mut ms, mut mass), (ei, e)| {
            let x: Vec<[f64; 3]> = e.nodes.iter().map(|&n| mesh.coords[n]).collect();
            let nd = 3 * e.nodes.len();
            let mut ke = vec![0.0; nd * nd];
            let mut me = vec![0.0; nd * nd];
            let rule = crate::fe::quadrature::mass_rule_for(e.kind, mesh.c3d20r_mass);
            let mat = &mesh.materials[e.material];
            crate::fe::element::element_matrices_into_with_mass_rule(e.kind, &x, mat, &mut ke, Some(&mut me), rule).map_err(|err| anyhow::anyhow!("element {}: {err:?}", e.id))?;
            let vol = crate::fe::element::element_volume(e.kind, &x).map_err(|err| anyhow::anyhow!("element {}: {err:?}", e.id))?;
            // Ve: nd x r (rows of the basis at the element's DOFs).
            let ve = Mat::<f64>::from_fn(nd, r, |i, j| basis[(3 * e.nodes[i / 3] + i % 3) * r + j]);
            let kmat = Mat::<f64>::from_fn(nd, nd, |i, j| ke[i * nd + j]);
            let mmat = Mat::<f64>::from_fn(nd, nd, |i, j| me[i * nd + j]);
            let pk = ve.transpose() * (&kmat * &ve);
            let pm = ve.transpose() * (&mmat * &ve);
            let g = of[ei];
            for j in 0..r {
                for i in 0..r {
                    ks[g][j * r + i] += pk[(i, j)];
                    ms[g][j * r + i] += pm[(i, j)];
                }
            }
            mass[g] += vol * mat.density;
            Ok((ks, ms, mass))
        })
        .try_reduce(zero, |(mut a, mut b, mut c), (x, y, z)| {
            for g in 0..ng {
                for (p, q) in a[g].iter_mut().zip(&x[g]) {
                    *p += q;
                }
                for (p, q) in b[g].iter_mut().zip(&y[g]) {
                    *p += q;
                }
                c[g] += z[g];
            }
            Ok((a, b, c))
        });
    let (k, m, mass) = res?;
    Ok(Projected { k, m, mass })
}

/// Share of [z0, z1] inside [a, b] (as `effects::overlap`).
fn frac(z0: f64, z1: f64, a: f64, b: f64) -> f64 {
    if z1 <= z0 {
        return 0.0;
    }
    ((z1.min(b) - z0.max(a)).max(0.0)) / (z1 - z0)
}

/// Static enrichment of an M-orthonormal basis `b` (free DOFs x r) for the local stiffness
/// loss: for every axial slice s (elements with the same axial range, any material), the
/// static responses `(K + lambda_1 M)^-1 K_s phi_i` of the evaluated modes `phi_i` to the
/// slice's own stiffness: the first-order change of mode i when the slice softens, which the
/// nominal modes do not span (a 70 % soft band put the surrogate 6 % high without them).
/// They are M-orthogonalized against the basis (twice) and compressed to the `per_slice`
/// strongest directions (eigenvectors of their M-Gram matrix), then appended.
#[allow(clippy::too_many_arguments)]
fn enrich(
    mesh: &Mesh,
    groups: &[Group],
    of: &[usize],
    k: &faer::sparse::SparseColMat<usize, f64>,
    m: &faer::sparse::SparseColMat<usize, f64>,
    free: &crate::dof_partition::DofSubset,
    b: Mat<f64>,
    modes: &[usize],
    per_slice: usize,
    lam1: f64,
) -> anyhow::Result<Mat<f64>> {
    use crate::eigen::spmm::symmetric_times_block;
    let nf = b.nrows();
    let ne = modes.len();
    if ne == 0 {
        return Ok(b);
    }
    // Full DOF -> free index.
    let mut pos = vec![usize::MAX; mesh.dof_count()];
    {
        let probe: Vec<f64> = (0..nf).map(|i| i as f64 + 1.0).collect();
        for (d, v) in free.expand(&probe).iter().enumerate() {
            if *v > 0.0 {
                pos[d] = *v as usize - 1;
            }
        }
    }
    let an = crate::eigen::factor::Analysis::new(k.as_ref(), m.as_ref())?;
    let a = an.pattern.shifted(k.as_ref(), m.as_ref(), -lam1)?;
    let fac = crate::eigen::SymFactor::cholesky(&an.symbolic, a.as_ref())?;
    // Slices: groups of the same axial range.
    let mut slice_of_group = vec![0usize; groups.len()];
    let mut slices: Vec<(f64, f64)> = Vec::new();
    for (g, gr) in groups.iter().enumerate() {
        let tol = 1e-9 * (gr.z1 - gr.z0).abs().max(1e-12);
        slice_of_group[g] = match slices.iter().position(|&(a, b)| (a - gr.z0).abs() <= tol && (b - gr.z1).abs() <= tol) {
            Some(i) => i,
            None => {
                slices.push((gr.z0, gr.z1));
                slices.len() - 1
            }
        };
    }
    let mut elements_of: Vec<Vec<usize>> = vec![Vec::new(); slices.len()];
    for (ei, &g) in of.iter().enumerate() {
        elements_of[slice_of_group[g]].push(ei);
    }
    let phi = Mat::<f64>::from_fn(nf, ne, |i, j| b[(i, modes[j])]);
    let mut basis = b;
    for els in &elements_of {
        // W = K_s Phi.
        let parts: Vec<anyhow::Result<Vec<(usize, Vec<f64>)>>> = els
            .par_iter()
            .map(|&ei| {
                let e = &mesh.elements[ei];
                let x: Vec<[f64; 3]> = e.nodes.iter().map(|&n| mesh.coords[n]).collect();
                let nd = 3 * e.nodes.len();
                let mut ke = vec![0.0; nd * nd];
                let rule = crate::fe::quadrature::mass_rule_for(e.kind, mesh.c3d20r_mass);
                crate::fe::element::element_matrices_into_with_mass_rule(e.kind, &x, &mesh.materials[e.material], &mut ke, None, rule).map_err(|err| anyhow::anyhow!("element {}: {err:?}", e.id))?;
                let dofs: Vec<usize> = (0..nd).map(|i| pos[3 * e.nodes[i / 3] + i % 3]).collect();
                let mut out = Vec::with_capacity(nd);
                for a in 0..nd {
                    if dofs[a] == usize::MAX {
                        continue;
                    }
                    let mut row = vec![0.0; ne];
                    for bb in 0..nd {
                        if dofs[bb] == usize::MAX {
                            continue;
                        }
                        let kab = ke[a * nd + bb];
                        for j in 0..ne {
                            row[j] += kab * phi[(dofs[bb], j)];
                        }
                    }
                    out.push((dofs[a], row));
                }
                Ok(out)
            })
            .collect();
        let mut w = Mat::<f64>::zeros(nf, ne);
        for p in parts {
            for (i, row) in p? {
                for j in 0..ne {
                    w[(i, j)] += row[j];
                }
            }
        }
        fac.solve_in_place(w.as_mut());
        // M-orthogonalize against the basis (classical Gram-Schmidt, twice).
        for _ in 0..2 {
            let mw = symmetric_times_block(m.as_ref(), w.as_ref());
            let c = basis.transpose() * &mw;
            w -= &basis * &c;
        }
        let mw = symmetric_times_block(m.as_ref(), w.as_ref());
        let g = w.transpose() * &mw;
        let (vals, u) = crate::eigen::dense::symmetric_eigen(g.as_ref())?;
        let vmax = vals.iter().copied().fold(0.0f64, f64::max);
        let mut keep: Vec<usize> = (0..vals.len()).filter(|&i| vals[i] > 1e-10 * vmax && vals[i] > 0.0).collect();
        keep.sort_by(|&a, &b| vals[b].total_cmp(&vals[a]));
        keep.truncate(per_slice);
        if keep.is_empty() {
            continue;
        }
        let uk = Mat::<f64>::from_fn(ne, keep.len(), |i, j| u[(i, keep[j])] / vals[keep[j]].sqrt());
        let y = &w * &uk;
        // Append.
        let r0 = basis.ncols();
        let mut nb = Mat::<f64>::zeros(nf, r0 + y.ncols());
        nb.as_mut().submatrix_mut(0, 0, nf, r0).copy_from(basis.as_ref());
        nb.as_mut().submatrix_mut(0, r0, nf, y.ncols()).copy_from(y.as_ref());
        basis = nb;
    }
    Ok(basis)
}

impl Surrogate {
    /// Build the surrogate of the nominal part `mesh` (the mesh of `ctx` without effects):
    /// a basis of `n_basis` elastic modes plus the rigid ones; `n_elastic` modes are returned
    /// per evaluation.
    ///
    /// About `n_enrich` static enrichment vectors (at most 12 per axial slice) are added for
    /// the local stiffness loss (see [`enrich`]; 0: nominal modes only).
    pub fn build(ctx: &PartContext, mesh: &Mesh, n_basis: usize, n_elastic: usize, n_enrich: usize) -> anyhow::Result<Self> {
        let t0 = std::time::Instant::now();
        let (groups, of) = group_elements(ctx, mesh);
        if groups.len() > MAX_GROUPS {
            // Each group holds two r x r blocks: a mesh whose elements all have their own axial
            // range (a skewed or free mesh) would need gigabytes.
            anyhow::bail!("{} distinct element groups (axial ranges x material) exceed the surrogate's limit of {MAX_GROUPS}", groups.len());
        }
        let (free, k, m, _) = super::gap::assemble_used(mesh)?;
        let n_want = (n_basis + 6).min(free.len().saturating_sub(1));
        let opts = crate::eigen::EigenOptions { n_modes: n_want, fmax_hz: None, sturm_check: false, tol: 1e-8, residuals: false, ..Default::default() };
        let sol = crate::eigen::solve_generalized(&k, &m, &opts)?;
        let n_rigid = sol.rigid_body_modes;
        let mut b = sol.vectors.clone();
        let n_slices = {
            let mut z: Vec<(i64, i64)> = groups.iter().map(|g| ((g.z0 * 1e9).round() as i64, (g.z1 * 1e9).round() as i64)).collect();
            z.sort_unstable();
            z.dedup();
            z.len().max(1)
        };
        let per_slice = (n_enrich / n_slices).min(12);
        if per_slice > 0 {
            let lam1 = sol.eigenvalues.get(n_rigid).copied().unwrap_or(1.0).max(1e-30);
            let modes: Vec<usize> = (n_rigid..(n_rigid + n_elastic).min(sol.eigenvalues.len())).collect();
            b = enrich(mesh, &groups, &of, &k, &m, &free, b, &modes, per_slice, lam1)?;
        }
        let r = b.ncols();
        let nfull = mesh.dof_count();
        let mut basis = vec![0.0; nfull * r];
        for j in 0..r {
            let col: Vec<f64> = (0..free.len()).map(|i| b[(i, j)]).collect();
            let u = free.expand(&col);
            for (i, v) in u.iter().enumerate() {
                basis[i * r + j] = *v;
            }
        }
        let ng = groups.len();
        let nominal = project(mesh, &basis, r, &of, ng)?;
        Ok(Surrogate {
            r,
            n_rigid,
            basis,
            groups,
            nominal,
            coords: mesh.coords.clone(),
            frame: AxisFrame::from_points(&mesh.coords),
            n_elastic,
            axial_element: ctx.axial_element,
            band_half_width: 0.5 * ctx.band_width(),
            build_s: t0.elapsed().as_secs_f64(),
        })
    }

    /// Whether every effect of the set can be evaluated on the surrogate: all but the outer
    /// diameter. A moved surface needs other basis vectors, not only other matrices: the
    /// nominal modes' nodal values at moved nodes no longer describe the same displacement
    /// field (plane sections warp, a rigid rotation gains strain energy). Projected at a 2 mm
    /// thicker wall they gave the first bending mode 35 % high (single, not double).
    pub fn supports(&self, effects: &[EffectKind]) -> bool {
        !effects.contains(&EffectKind::OuterDiameter)
    }

    /// Number of element groups (axial slices x main material or not).
    pub fn group_count(&self) -> usize {
        self.groups.len()
    }

    /// The reduced stiffness and mass (r x r) and the mass (kg) with the effects applied.
    fn matrices(&self, effects: &[EffectKind], values: &[Vec<f64>]) -> anyhow::Result<(Mat<f64>, Mat<f64>, f64)> {
        let ng = self.groups.len();
        let mut kf = vec![1.0; ng];
        let mut mf = vec![1.0; ng];
        for (e, v) in effects.iter().zip(values) {
            match e {
                EffectKind::YoungsModulus => (0..ng).filter(|&g| self.groups[g].main).for_each(|g| kf[g] *= v[0]),
                EffectKind::Density => (0..ng).filter(|&g| self.groups[g].main).for_each(|g| mf[g] *= v[0]),
                EffectKind::OuterDiameter => anyhow::bail!("outer_diameter is not on the surrogate (see Surrogate::supports)"),
                _ => {}
            }
        }
        let gmass = &self.nominal.mass;
        for (e, v) in effects.iter().zip(values) {
            match e {
                EffectKind::LocalStiffnessLoss => {
                    let (depth, zc) = (v[0], v[1]);
                    let (a, b) = (zc - self.band_half_width, zc + self.band_half_width);
                    for g in 0..ng {
                        let f = frac(self.groups[g].z0, self.groups[g].z1, a, b);
                        kf[g] *= 1.0 - depth * f;
                    }
                }
                EffectKind::AddedMass => {
                    let (mass, z) = (v[0], v[1]);
                    let (a, b) = (z - 0.5 * self.axial_element, z + 0.5 * self.axial_element);
                    let fr: Vec<f64> = (0..ng).map(|g| frac(self.groups[g].z0, self.groups[g].z1, a, b)).collect();
                    let band: f64 = (0..ng).map(|g| fr[g] * mf[g] * gmass[g]).sum();
                    if band <= 0.0 {
                        anyhow::bail!("added mass at z = {z} m: no element there");
                    }
                    let alpha = mass / band;
                    for g in 0..ng {
                        mf[g] *= 1.0 + alpha * fr[g];
                    }
                }
                _ => {}
            }
        }
        let r = self.r;
        let mut kr = vec![0.0; r * r];
        let mut mr = vec![0.0; r * r];
        let s = &self.nominal;
        for g in 0..ng {
            for (p, q) in kr.iter_mut().zip(&s.k[g]) {
                *p += kf[g] * q;
            }
            for (p, q) in mr.iter_mut().zip(&s.m[g]) {
                *p += mf[g] * q;
            }
        }
        let mass: f64 = (0..ng).map(|g| mf[g] * gmass[g]).sum();
        Ok((Mat::from_fn(r, r, |i, j| kr[j * r + i]), Mat::from_fn(r, r, |i, j| mr[j * r + i]), mass))
    }

    /// The lowest elastic modes of the part with the effects applied, typed from the expanded
    /// Ritz shapes (the same classifier as `gap::evaluate_modes`).
    pub fn eval(&self, effects: &[EffectKind], values: &[Vec<f64>]) -> anyhow::Result<Evaluation> {
        let (k, m, mass) = self.matrices(effects, values)?;
        let (lam, q) = crate::eigen::dense_generalized(k.as_ref(), m.as_ref())?;
        let r = self.r;
        let n = self.n_elastic.min(r - self.n_rigid);
        let cols: Vec<usize> = (self.n_rigid..self.n_rigid + n).collect();
        let nfull = self.basis.len() / r;
        let reps: Vec<ModeReport> = cols
            .par_iter()
            .enumerate()
            .map(|(idx, &j)| {
                let qj: Vec<f64> = (0..r).map(|i| q[(i, j)]).collect();
                let u: Vec<f64> = (0..nfull).map(|i| self.basis[i * r..(i + 1) * r].iter().zip(&qj).map(|(a, b)| a * b).sum()).collect();
                let t = classify(&self.coords, &u, &self.frame);
                ModeReport {
                    order: family_order(&t, false),
                    index: idx + 1,
                    frequency_hz: lam[j].max(0.0).sqrt() / std::f64::consts::TAU,
                    kind: t.family.name().to_string(),
                    residual: f64::NAN,
                    wave_number: t.wave_number,
                    axial_nodes: t.axial_nodes,
                    type_share: t.share,
                }
            })
            .collect();
        let raw = reps.iter().map(|m| m.frequency_hz).collect();
        Ok(Evaluation { modes: collapse(&reps), mass_kg: mass, shapes: Vec::new(), raw_frequencies_hz: raw, surrogate: true })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_share() {
        assert_eq!(frac(0.0, 1.0, 0.5, 2.0), 0.5);
        assert_eq!(frac(0.0, 1.0, 2.0, 3.0), 0.0);
    }
}
