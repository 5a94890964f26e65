//! The gap between a model and a measurement, and where it lies: frequency error per paired
//! mode and per mode family (ovalization split by wave number), MAC per mode and COMAC per
//! measured point when shapes are measured, damping, mass; a summary and a report in words.

use crate::ema::MeasuredModes;
use crate::mesh::Mesh;
use crate::modal::{ModalRequest, run_modal};
use crate::updating::pairing::{ModelMode, Target, collapse, pair};
use num_complex::Complex64;
use serde::Serialize;

/// Model modes of one evaluation (double modes collapsed), its mass and (optionally) the
/// shapes of the collapsed modes' members.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Collapsed modes.
    pub modes: Vec<ModelMode>,
    /// Model mass (kg).
    pub mass_kg: f64,
    /// Elastic mode shapes (full length, 3 per node, mass-normalized), only when asked for.
    pub shapes: Vec<Vec<f64>>,
    /// Frequencies of the elastic modes before collapsing (Hz), in the order of `shapes`.
    pub raw_frequencies_hz: Vec<f64>,
    /// From the reduced-basis surrogate (`surrogate.rs`), not the full FE model: residuals
    /// then apply the exact-minus-surrogate correction of `fit::Problem::offset`.
    pub surrogate: bool,
}

impl Evaluation {
    /// Number of elastic modes before collapsing double modes.
    pub fn raw_mode_count(&self) -> usize {
        self.modes.iter().map(|m| m.members.len().max(1)).sum()
    }
}

/// Free-free modes of a mesh up to `fmax_hz` (the full modal analysis, with its Sturm check).
pub fn evaluate(mesh: &Mesh, fmax_hz: f64, keep_shapes: bool) -> anyhow::Result<Evaluation> {
    let (rep, sh) = run_modal(mesh, &[], &ModalRequest { modes: None, fmax_hz: Some(fmax_hz) }, &|_| {})?;
    Ok(Evaluation { modes: collapse(&rep.modes), mass_kg: rep.mass_kg, shapes: if keep_shapes { sh.shapes } else { Vec::new() }, raw_frequencies_hz: rep.modes.iter().map(|m| m.frequency_hz).collect(), surrogate: false })
}

/// Stiffness and mass of a mesh on the DOFs of the nodes its elements use (a deck may carry
/// nodes no element references), with that DOF subset and the total mass.
pub(crate) fn assemble_used(mesh: &Mesh) -> anyhow::Result<(crate::dof_partition::DofSubset, faer::sparse::SparseColMat<usize, f64>, faer::sparse::SparseColMat<usize, f64>, f64)> {
    let asm = crate::fe::assembly::assemble(mesh)?;
    let used = mesh.used_nodes();
    let keep: Vec<bool> = (0..mesh.dof_count()).map(|i| used[i / 3]).collect();
    let free = crate::dof_partition::DofSubset::from_mask(&keep);
    let (k, m) = if free.len() == mesh.dof_count() {
        (asm.k, asm.m)
    } else {
        (crate::dof_partition::sub_block(&asm.k, &free, &free), crate::dof_partition::sub_block(&asm.m, &free, &free))
    };
    Ok((free, k, m, asm.total_mass))
}

/// The lowest `n_elastic` free-free modes of a mesh that differs from a checked nominal one
/// only by the size of an effect (the fits' inner loop). The nominal was solved by [`evaluate`]
/// with the Sturm check; here the count is fixed (the nominal's count below the frequency limit
/// plus a margin), so neither the Sturm count at the limit nor the final Sturm check is
/// needed: one factorization instead of three. The Lanczos tolerance 1e-8 (Ritz residual)
/// puts the frequency error near 1e-16, far below the 1e-3 finite-difference steps.
pub fn evaluate_modes(mesh: &Mesh, n_elastic: usize) -> anyhow::Result<Evaluation> {
    use crate::modal::{family_order, mode_type::{AxisFrame, classify}};
    let (free, k, m, total_mass) = assemble_used(mesh)?;
    let opts = crate::eigen::EigenOptions { n_modes: n_elastic + 6, fmax_hz: None, sturm_check: false, tol: 1e-8, verbose: std::env::var_os("ROTORCMS_EIGEN_VERBOSE").is_some(), ..Default::default() };
    let sol = crate::eigen::solve_generalized(&k, &m, &opts)?;
    let frame = AxisFrame::from_points(&mesh.coords);
    let mut reps = Vec::new();
    for j in sol.rigid_body_modes..sol.eigenvalues.len() {
        let col: Vec<f64> = (0..free.len()).map(|i| sol.vectors[(i, j)]).collect();
        let u = free.expand(&col);
        let t = classify(&mesh.coords, &u, &frame);
        reps.push(crate::modal::ModeReport {
            order: family_order(&t, false),
            index: reps.len() + 1,
            frequency_hz: sol.frequencies_hz[j],
            kind: t.family.name().to_string(),
            residual: sol.residuals[j],
            wave_number: t.wave_number,
            axial_nodes: t.axial_nodes,
            type_share: t.share,
        });
    }
    Ok(Evaluation { modes: collapse(&reps), mass_kg: total_mass, shapes: Vec::new(), raw_frequencies_hz: reps.iter().map(|m| m.frequency_hz).collect(), surrogate: false })
}

/// The three numbers of a gap.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct GapSummary {
    /// RMS of the frequency errors, percent.
    pub frequency_rms_pct: f64,
    /// Largest |frequency error|, percent.
    pub frequency_max_pct: f64,
    /// Mean MAC of the pairs (None without measured shapes).
    pub mac_mean: Option<f64>,
}

impl GapSummary {
    /// Summary of per-mode errors (percent) and MACs.
    pub fn of(errors_pct: &[f64], macs: &[Option<f64>]) -> Self {
        let n = errors_pct.len().max(1) as f64;
        let m: Vec<f64> = macs.iter().flatten().copied().collect();
        GapSummary {
            frequency_rms_pct: (errors_pct.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
            frequency_max_pct: errors_pct.iter().fold(0.0f64, |a, e| a.max(e.abs())),
            mac_mean: (!m.is_empty()).then(|| m.iter().sum::<f64>() / m.len() as f64),
        }
    }
}

/// One paired mode in the "where" table.
#[derive(Debug, Clone, Serialize)]
pub struct WhereRow {
    /// Measured frequency (Hz).
    pub measured_hz: f64,
    /// Paired model frequency (Hz), corrected for the discretization error (the diagnosed
    /// mesh's own value is `model_hz (1 + discretization_pct / 100)`).
    pub model_hz: f64,
    /// (model - measured)/measured, percent.
    pub error_pct: f64,
    /// MAC with the paired model mode (None without measured shapes).
    pub mac: Option<f64>,
    /// Family used for pairing.
    #[serde(rename = "type")]
    pub kind: String,
    /// Order within the family.
    pub order: usize,
    /// Circumferential wave number of the model mode.
    pub wave_number: usize,
    /// Discretization error estimate of the model frequency, percent (coarse vs refined).
    pub discretization_pct: f64,
    /// Error after correcting the model for discretization, percent.
    pub corrected_error_pct: f64,
    /// Measured damping ratio (the part model is undamped: this is the damping error).
    pub damping_ratio_measured: Option<f64>,
}

/// Frequency gap of one mode family.
#[derive(Debug, Clone, Serialize)]
pub struct FamilyGap {
    /// "bending", "ovalization n=2", "torsion", ...
    pub family: String,
    /// Modes in the family.
    pub modes: usize,
    /// Mean corrected error, percent.
    pub mean_error_pct: f64,
    /// Smallest and largest corrected error, percent.
    pub range_pct: [f64; 2],
}

/// Per-family gaps of a where table.
pub fn families(rows: &[WhereRow]) -> Vec<FamilyGap> {
    let mut map: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    for r in rows {
        let f = if r.kind == "ovalization" { format!("ovalization n={}", r.wave_number) } else { r.kind.clone() };
        map.entry(f).or_default().push(r.corrected_error_pct);
    }
    map.into_iter()
        .map(|(family, e)| FamilyGap {
            family,
            modes: e.len(),
            mean_error_pct: e.iter().sum::<f64>() / e.len() as f64,
            range_pct: [e.iter().copied().fold(f64::INFINITY, f64::min), e.iter().copied().fold(f64::NEG_INFINITY, f64::max)],
        })
        .collect()
}

/// Measured shapes mapped to model DOFs: for each measured DOF the model DOF index (nearest
/// model node, direction) and its sign.
#[derive(Debug, Clone)]
pub struct ShapeMap {
    /// (model DOF, sign) per measured DOF.
    pub dofs: Vec<(usize, f64)>,
    /// Measured node id per measured DOF, for COMAC reporting.
    pub nodes: Vec<i64>,
}

/// Map measured DOFs to the nearest model nodes; None when the measurement carries no shapes or
/// no coordinates (measured coordinates are taken in metres).
pub fn shape_map(meas: &MeasuredModes, mesh: &Mesh) -> Option<ShapeMap> {
    if meas.dofs.is_empty() || meas.node_coords.is_empty() || meas.modes.iter().all(|m| m.shape.is_empty()) {
        return None;
    }
    let coords: std::collections::HashMap<u64, [f64; 3]> = meas.node_coords.iter().copied().collect();
    let mut dofs = Vec::new();
    let mut nodes = Vec::new();
    for &(node, dir) in &meas.dofs {
        let p = coords.get(&(node.max(0) as u64))?;
        let d = dir.unsigned_abs() as usize;
        if !(1..=3).contains(&d) {
            return None;
        }
        let nearest = (0..mesh.coords.len()).min_by(|&a, &b| {
            let da: f64 = (0..3).map(|k| (mesh.coords[a][k] - p[k]).powi(2)).sum();
            let db: f64 = (0..3).map(|k| (mesh.coords[b][k] - p[k]).powi(2)).sum();
            da.total_cmp(&db)
        })?;
        dofs.push((3 * nearest + d - 1, if dir < 0 { -1.0 } else { 1.0 }));
        nodes.push(node);
    }
    Some(ShapeMap { dofs, nodes })
}

/// Model shape of member `member` at the measured DOFs.
fn model_at(map: &ShapeMap, shape: &[f64]) -> Vec<Complex64> {
    map.dofs.iter().map(|&(i, s)| Complex64::new(s * shape.get(i).copied().unwrap_or(0.0), 0.0)).collect()
}

/// MAC of each pair (best over the members of a collapsed double mode) and COMAC per measured
/// DOF; None when there are no shapes.
pub fn shape_correlation(meas: &MeasuredModes, targets: &[Target], idx: &[usize], e: &Evaluation, map: Option<&ShapeMap>) -> (Vec<Option<f64>>, Option<Vec<(i64, f64)>>) {
    let Some(map) = map else { return (vec![None; targets.len()], None) };
    if e.shapes.is_empty() {
        return (vec![None; targets.len()], None);
    }
    let mut macs = Vec::new();
    let mut pairs: Vec<(Vec<Complex64>, Vec<Complex64>)> = Vec::new();
    for (t, &j) in targets.iter().zip(idx) {
        let phi = &meas.modes[t.measured].shape;
        if phi.len() != map.dofs.len() {
            macs.push(None);
            continue;
        }
        let best = e.modes[j]
            .members
            .iter()
            .filter_map(|&k| e.shapes.get(k))
            .map(|s| {
                let b = model_at(map, s);
                (crate::ema::correlation::mac(phi, &b), b)
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        match best {
            Some((m, b)) => {
                macs.push(Some(m));
                pairs.push((phi.clone(), b));
            }
            None => macs.push(None),
        }
    }
    let refs: Vec<(&[Complex64], &[Complex64])> = pairs.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
    let comac = (!refs.is_empty()).then(|| crate::ema::correlation::comac(&refs).into_iter().zip(&map.nodes).map(|(c, &n)| (n, c)).collect());
    (macs, comac)
}

/// MAC of a measured shape with the span of real model shapes (a double mode's members): the
/// share of |phi|^2 that the least-squares combination of the basis reproduces, so a double
/// mode measured at any orientation scores as its plane does (a single member: the MAC).
pub fn subspace_mac(phi: &[Complex64], basis: &[Vec<f64>]) -> f64 {
    let k = basis.len();
    let pp: f64 = phi.iter().map(|z| z.norm_sqr()).sum();
    if k == 0 || pp <= 0.0 {
        return 0.0;
    }
    let g = nalgebra::DMatrix::<f64>::from_fn(k, k, |a, b| basis[a].iter().zip(&basis[b]).map(|(x, y)| x * y).sum());
    let r: Vec<Complex64> = basis.iter().map(|b| b.iter().zip(phi).map(|(x, z)| z * *x).sum()).collect();
    let Some(chol) = g.cholesky() else { return 0.0 };
    let re = chol.solve(&nalgebra::DVector::from_iterator(k, r.iter().map(|z| z.re)));
    let im = chol.solve(&nalgebra::DVector::from_iterator(k, r.iter().map(|z| z.im)));
    // Fitted energy r^H G^-1 r (G real).
    let fit: f64 = (0..k).map(|a| r[a].re * re[a] + r[a].im * im[a]).sum();
    (fit / pp).clamp(0.0, 1.0)
}

/// Orders of typed targets from their shapes: within each type, measured and model modes
/// (`e` with shapes) are matched greedily by MAC (best member of a double mode), highest
/// first, when the MAC is at least 0.5; a matched target takes its model mode's order, so a
/// mode missing from the measurement does not shift the pairing of the later ones. Unmatched
/// targets keep their rank when that order is free, else take the free model mode of their
/// type nearest in frequency. Returns the number of targets whose order changed.
pub fn orders_by_mac(targets: &mut [Target], meas: &MeasuredModes, e: &Evaluation, map: &ShapeMap) -> usize {
    if e.shapes.is_empty() {
        return 0;
    }
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    for (ti, t) in targets.iter().enumerate() {
        let Some(k) = &t.kind else { continue };
        let phi = &meas.modes[t.measured].shape;
        if phi.len() != map.dofs.len() {
            continue;
        }
        for (j, m) in e.modes.iter().enumerate().filter(|(_, m)| m.kind == *k) {
            let basis: Vec<Vec<f64>> = m.members.iter().filter_map(|&q| e.shapes.get(q)).map(|sh| model_at(map, sh).iter().map(|z| z.re).collect()).collect();
            let best = subspace_mac(phi, &basis);
            if best >= 0.5 {
                cand.push((best, ti, j));
            }
        }
    }
    cand.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut new_order: Vec<Option<usize>> = vec![None; targets.len()];
    let mut used = vec![false; e.modes.len()];
    for (_, ti, j) in cand {
        if new_order[ti].is_none() && !used[j] {
            new_order[ti] = Some(j);
            used[j] = true;
        }
    }
    let mut changed = 0;
    for ti in 0..targets.len() {
        let Some(k) = targets[ti].kind.clone() else { continue };
        let j = match new_order[ti] {
            Some(j) => Some(j),
            None => {
                let by_rank = e.modes.iter().position(|m| m.kind == k && m.order == targets[ti].order).filter(|&j| !used[j]);
                let f = targets[ti].frequency_hz;
                let j = by_rank.or_else(|| (0..e.modes.len()).filter(|&j| !used[j] && e.modes[j].kind == k).min_by(|&a, &b| (e.modes[a].frequency_hz - f).abs().total_cmp(&(e.modes[b].frequency_hz - f).abs())));
                if let Some(j) = j {
                    used[j] = true;
                }
                j
            }
        };
        if let Some(j) = j
            && e.modes[j].order != targets[ti].order
        {
            targets[ti].order = e.modes[j].order;
            changed += 1;
        }
    }
    changed
}

/// Orders of typed targets repaired where a mode of their type is provably missing from the
/// measurement (the conservative form of [`orders_by_mac`]): a target keeps its rank order
/// when its MAC with the model mode of that order is at least `keep_mac` (0.5); only a target
/// below that whose best MAC with another model mode of its type, not kept by another target,
/// is at least `move_mac` (0.8) takes that mode's order (greedy, highest MAC first). A missed
/// mode makes the next measured mode of its type meet a rank partner of another shape (low
/// MAC) while its own partner is one order up (high MAC); a large stiffness loss changes the
/// shapes but keeps a measured mode closest to its own rank partner, which the 0.5 keeps.
/// Returns the number of targets whose order changed.
pub fn orders_for_missed_modes(targets: &mut [Target], meas: &MeasuredModes, e: &Evaluation, map: &ShapeMap, keep_mac: f64, move_mac: f64) -> usize {
    if e.shapes.is_empty() {
        return 0;
    }
    let basis_of = |j: usize| -> Vec<Vec<f64>> { e.modes[j].members.iter().filter_map(|&q| e.shapes.get(q)).map(|sh| model_at(map, sh).iter().map(|z| z.re).collect()).collect() };
    let mut used = vec![false; e.modes.len()];
    let mut weak: Vec<usize> = Vec::new();
    for (ti, t) in targets.iter().enumerate() {
        let Some(k) = &t.kind else { continue };
        let phi = &meas.modes[t.measured].shape;
        if phi.len() != map.dofs.len() {
            continue;
        }
        match e.modes.iter().position(|m| m.kind == *k && m.order == t.order) {
            Some(j) if subspace_mac(phi, &basis_of(j)) >= keep_mac => used[j] = true,
            _ => weak.push(ti),
        }
    }
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    for &ti in &weak {
        let t = &targets[ti];
        let Some(k) = &t.kind else { continue };
        let phi = &meas.modes[t.measured].shape;
        for (j, _) in e.modes.iter().enumerate().filter(|(j, m)| m.kind == *k && !used[*j]) {
            let mac = subspace_mac(phi, &basis_of(j));
            if mac >= move_mac {
                cand.push((mac, ti, j));
            }
        }
    }
    cand.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut done = vec![false; targets.len()];
    let mut changed = 0;
    for (_, ti, j) in cand {
        if done[ti] || used[j] {
            continue;
        }
        done[ti] = true;
        used[j] = true;
        if e.modes[j].order != targets[ti].order {
            targets[ti].order = e.modes[j].order;
            changed += 1;
        }
    }
    changed
}

/// Pair the targets with an evaluation (error names the measured mode the model cannot supply).
pub fn pair_with(targets: &[Target], e: &Evaluation) -> anyhow::Result<Vec<usize>> {
    pair(targets, &e.modes).map_err(|m| anyhow::anyhow!("{m}"))
}

/// The report in words: where the gap lies.
pub fn where_in_words(rows: &[WhereRow], fams: &[FamilyGap], noise_pct: f64, mass: Option<(f64, f64)>) -> Vec<String> {
    let mut s = Vec::new();
    if rows.is_empty() {
        return s;
    }
    let high = rows.iter().filter(|r| r.corrected_error_pct > 0.0).count();
    let sign = if rows.iter().all(|r| r.corrected_error_pct.abs() <= 2.0 * noise_pct) {
        format!("every paired mode is within twice the stated noise ({noise_pct} %) of the measurement")
    } else if high == rows.len() {
        "every paired mode is high in the model (too stiff or too light: a global parameter is suspect)".to_string()
    } else if high == 0 {
        "every paired mode is low in the model (too soft or too heavy: a global parameter is suspect)".to_string()
    } else {
        format!("{high} of {} paired modes are high, the rest low (a local or shape-dependent cause is likelier than a global one)", rows.len())
    };
    s.push(sign);
    if let Some(worst) = rows.iter().max_by(|a, b| a.corrected_error_pct.abs().total_cmp(&b.corrected_error_pct.abs())) {
        s.push(format!(
            "largest gap: {} #{} at {:.1} Hz, {:+.2} % after the discretization correction ({:+.2} % raw)",
            worst.kind,
            worst.order,
            worst.measured_hz,
            worst.corrected_error_pct,
            // Raw: the diagnosed mesh's own frequency, (1 + d)(1 + e) - 1.
            100.0 * ((1.0 + worst.discretization_pct / 100.0) * (1.0 + worst.corrected_error_pct / 100.0) - 1.0)
        ));
    }
    if fams.len() > 1 {
        let mut f: Vec<&FamilyGap> = fams.iter().collect();
        f.sort_by(|a, b| b.mean_error_pct.abs().total_cmp(&a.mean_error_pct.abs()));
        let parts: Vec<String> = f.iter().map(|g| format!("{} {:+.2} % ({} mode{})", g.family, g.mean_error_pct, g.modes, if g.modes == 1 { "" } else { "s" })).collect();
        s.push(format!("by family (mean): {}", parts.join(", ")));
        let spread = f.first().map(|g| g.mean_error_pct).unwrap_or(0.0) - f.last().map(|g| g.mean_error_pct).unwrap_or(0.0);
        if spread.abs() > 2.0 * noise_pct {
            s.push(format!(
                "the families disagree by {:.2} % (more than twice the {noise_pct} % noise): more than one uniform scaling of E/rho is at work (geometry, mass or a local change)",
                spread.abs()
            ));
        }
    }
    let disc = rows.iter().fold(0.0f64, |a, r| a.max(r.discretization_pct.abs()));
    s.push(format!("discretization error of the model (refined mesh): up to {disc:.2} %; stated measurement noise {noise_pct} %"));
    if let Some((model, meas)) = mass {
        s.push(format!("mass: model {model:.5} kg, measured {meas:.5} kg ({:+.2} %)", 100.0 * (model - meas) / meas));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subspace_mac_sees_a_rotated_double_mode() {
        // cos and sin members; a measured 45-degree combination with a complex phase.
        let th: Vec<f64> = (0..8).map(|k| k as f64 * std::f64::consts::TAU / 8.0).collect();
        let c: Vec<f64> = th.iter().map(|t| t.cos()).collect();
        let s: Vec<f64> = th.iter().map(|t| t.sin()).collect();
        let phi: Vec<Complex64> = th.iter().map(|t| Complex64::from_polar(1.0, 0.4) * (t - 0.785).cos()).collect();
        assert!((subspace_mac(&phi, &[c.clone(), s]) - 1.0).abs() < 1e-12);
        let single = subspace_mac(&phi, &[c.clone()]);
        let plain = crate::ema::correlation::mac(&phi, &c.iter().map(|x| Complex64::new(*x, 0.0)).collect::<Vec<_>>());
        assert!((single - plain).abs() < 1e-12 && single < 0.6, "{single} {plain}");
    }
}
