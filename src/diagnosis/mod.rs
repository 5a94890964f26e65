//! Sim-to-real gap diagnosis at part level: where the model departs from the measurement,
//! which unmodelled effect causes it, and how far the gap shrinks once it is added.
//!
//! Steps (see docs/DIAGNOSIS.md): (1) pair measured and model modes and report the gap per mode
//! and family; (2) refine the generated part (refinement + 1) to estimate the discretization
//! error, correct the model for it and take what remains of it into the noise; a gap within
//! the noise is "no unmodelled effect found"; (3) fit each candidate effect alone and the
//! promising pairs with the updating engine's LM, rank by an information criterion, check the
//! winner on held-out modes; (4) report the gap before and after.

pub mod bench;
pub mod effects;
pub mod fit;
pub mod gap;
pub mod plots;
pub mod ranking;
pub mod surrogate;
pub mod system;
pub mod system_bench;

pub use effects::{ALL_EFFECTS, EffectKind, PartContext};

use crate::mesh::generators::{PartDefinition, generate, read_part_toml, with_refinement};
use crate::updating::UpdateMeasurement;
use crate::updating::pairing::targets;
use anyhow::Context;
use fit::{Fit, FitOptions, Problem};
use gap::{Evaluation, FamilyGap, GapSummary, WhereRow, evaluate, families, pair_with, where_in_words};
use serde::Serialize;
use serde_json::{Value, json};
use std::fmt::Write;
use std::path::Path;

/// Options of a diagnosis.
#[derive(Debug, Clone)]
pub struct DiagnoseOptions {
    /// Candidate effects (default: all part-level effects).
    pub effects: Vec<EffectKind>,
    /// Stated measurement noise of the frequencies (1 sigma, percent).
    pub noise_pct: f64,
    /// Stated noise of a measured mass (1 sigma, percent).
    pub mass_noise_pct: f64,
    /// Share of the refinement step taken as the remaining discretization error (1 sigma).
    pub discretization_share: f64,
    /// Pairs are formed among this many best single effects (all pairs when >= the count).
    pub pairs_from_top: usize,
    /// The discretization correction is re-measured at the fitted values of this many best
    /// single effects (refined model with the effect) before they are refitted and ranked:
    /// an effect changes the model's own discretization error (a soft band, a ring mass), and
    /// the nominal correction would leave that change to a second effect.
    pub recorrect_top: usize,
    /// Orders within a type from the MAC with the nominal model's shapes (`gap::orders_by_mac`)
    /// instead of the rank. Off by default: against the benchmark it kept a missed mode from
    /// shifting the pairing, but a 65-70 % stiffness loss changes the shapes so much that the
    /// nominal MAC chose other partners than the rank, and the fits then shrank the gap by
    /// 42-44 % instead of 96-100 %.
    pub pair_by_mac: bool,
    /// Repair the rank order within a type only where a measured mode's MAC with its rank
    /// partner is below 0.5 and with another free model mode of its type at least 0.8
    /// (`gap::orders_for_missed_modes`: a mode missing from the identification).
    pub pair_missed_by_mac: bool,
    /// Fit on a reduced-basis surrogate (`surrogate.rs`) and polish with exact evaluations
    /// (`fit::fit_corrected`); off: every evaluation is a full FE solve.
    pub surrogate: bool,
    /// Elastic modes in the surrogate's basis per elastic mode evaluated.
    pub surrogate_basis_factor: f64,
    /// Static enrichment vectors in the surrogate's basis for the local stiffness loss, in
    /// all (`surrogate::enrich`: at most 12 per axial slice, this many shared by the slices).
    pub surrogate_enrichment: usize,
    /// Fit options.
    pub fit: FitOptions,
    /// Progress to stderr.
    pub verbose: bool,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        DiagnoseOptions {
            effects: ALL_EFFECTS.to_vec(),
            noise_pct: 0.5,
            mass_noise_pct: 0.2,
            discretization_share: 0.25,
            pairs_from_top: 3,
            recorrect_top: 2,
            pair_by_mac: false,
            pair_missed_by_mac: true,
            surrogate: true,
            surrogate_basis_factor: 2.0,
            surrogate_enrichment: 180,
            fit: FitOptions::default(),
            verbose: false,
        }
    }
}

/// One effect of the diagnosis.
#[derive(Debug, Clone, Serialize)]
pub struct EffectReport {
    /// Effect name.
    pub name: String,
    /// Fitted parameters (SI; relative changes as `relative_change`).
    pub parameters: serde_json::Map<String, Value>,
    /// One-sigma uncertainties of the parameters (same keys), where estimable.
    pub uncertainty: serde_json::Map<String, Value>,
    /// Where: `{"xyz_m": [..]}`, `{"z_range_m": [a, b]}` or `{"part": name}` for global ones.
    pub location: Value,
    /// For a local effect: the mirrored position along the part when it fits about as well
    /// (chi-square within 4): frequencies of a nearly symmetric part cannot tell the two apart.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alternative_location: Option<Value>,
}

/// The chosen effects and the gap after adding them.
#[derive(Debug, Clone, Serialize)]
pub struct DiagnosisResult {
    /// Effects (empty: no unmodelled effect found).
    pub effects: Vec<EffectReport>,
    /// Gap after fitting the effects.
    pub gap_after: GapSummary,
    /// 100 (1 - rms_after / rms_before).
    pub shrink_pct: f64,
    /// Per-mode corrected errors after, percent (measured order).
    pub errors_after_pct: Vec<f64>,
    /// What remains unexplained, in words.
    pub remaining: Vec<String>,
    /// Hold-out check of the winner.
    pub holdout: Option<Holdout>,
}

/// Prediction of held-out modes by the winner refitted without them.
#[derive(Debug, Clone, Serialize)]
pub struct Holdout {
    /// Held-out measured frequencies (Hz).
    pub measured_hz: Vec<f64>,
    /// Their predicted errors after the refit, percent.
    pub predicted_error_pct: Vec<f64>,
    /// Their errors before any effect, percent.
    pub error_before_pct: Vec<f64>,
    /// True when every held-out prediction is within 3 sigma or halves the error before.
    pub passed: bool,
}

/// One ranked candidate set.
#[derive(Debug, Clone, Serialize)]
pub struct RankEntry {
    /// Effect names (empty: the nominal model).
    pub effects: Vec<String>,
    /// Gap after fitting them.
    pub gap_after: GapSummary,
    /// Information criterion (lower is better).
    pub score: f64,
    /// Chi-square of the normalized residuals.
    pub chi2: f64,
    /// Fitted parameters per effect.
    pub parameters: Vec<serde_json::Map<String, Value>>,
}

/// The whole diagnosis, written as JSON.
#[derive(Debug, Clone, Serialize)]
pub struct Diagnosis {
    /// Part name.
    pub part: String,
    /// Gap of the nominal model (discretization-corrected).
    pub gap_before: GapSummary,
    /// Gap of the nominal model as computed on the diagnosed mesh (no correction).
    pub gap_before_raw: GapSummary,
    /// Per paired mode.
    #[serde(rename = "where")]
    pub where_: Vec<WhereRow>,
    /// Per family.
    pub families: Vec<FamilyGap>,
    /// Where the gap lies, in words.
    pub where_text: Vec<String>,
    /// COMAC per measured node and direction (when shapes are measured), lowest first.
    pub comac: Option<Vec<(i64, f64)>>,
    /// Chi-square of the nominal model against noise + discretization, and its threshold.
    pub nominal_chi2: f64,
    /// Threshold below which no effect is claimed.
    pub no_effect_threshold: f64,
    /// Residual count (modes + mass).
    pub residuals: usize,
    /// Stated noise, percent.
    pub noise_pct: f64,
    /// Largest discretization error estimate, percent.
    pub discretization_max_pct: f64,
    /// The result.
    pub diagnosis: DiagnosisResult,
    /// All candidate sets, best first.
    pub ranking: Vec<RankEntry>,
    /// Notes (indistinguishable candidates, ...).
    pub notes: Vec<String>,
    /// Model evaluations (regenerate + modal analysis).
    pub evaluations: usize,
    /// Evaluations of the reduced-basis surrogate (0 without one).
    pub surrogate_evaluations: usize,
    /// The surrogate used: basis size, element groups, build time (None: exact only).
    pub surrogate: Option<Value>,
    /// Wall time (s).
    pub elapsed_s: f64,
}

/// The nominal model's coarse and refined evaluations (the refined one is the expensive part;
/// the benchmark computes it once).
pub struct Prepared {
    /// Context of the nominal part.
    pub ctx: PartContext,
    /// Nominal coarse evaluation with shapes.
    pub coarse: Evaluation,
    /// Nominal refined evaluation (refinement + 1).
    pub fine: Evaluation,
    /// Context of the refined part, to apply effects to it (generated parts only; a deck's
    /// subdivision is not re-solved per candidate).
    pub fine_ctx: Option<PartContext>,
    /// Mesh of the coarse nominal model.
    pub mesh: crate::mesh::Mesh,
    /// Model frequencies are computed up to here (Hz).
    pub fmax_hz: f64,
    /// How the refined model was made, and other notes for the report.
    pub notes: Vec<String>,
}

/// Prepare a nominal part for diagnosis up to `fmax_meas_hz` (the highest measured frequency).
pub fn prepare(def: &PartDefinition, fmax_meas_hz: f64) -> anyhow::Result<Prepared> {
    let ctx = PartContext::new(def)?;
    let fmax_hz = 1.3 * fmax_meas_hz;
    let mesh = generate(def)?;
    let coarse = evaluate(&mesh, fmax_hz, true).with_context(|| format!("modal analysis of part '{}'", def.name))?;
    let r = def.refinement.max(1);
    let fine_def = with_refinement(def, 1).clone();
    let mut fine_def = fine_def;
    fine_def.refinement = r + 1;
    let fine = evaluate(&generate(&fine_def)?, fmax_hz, false).with_context(|| format!("modal analysis of part '{}' at refinement {}", def.name, r + 1))?;
    let notes = vec![format!("discretization estimate: the part regenerated at refinement {}", r + 1)];
    let mut fine_ctx = PartContext::new(&fine_def)?;
    // The same physical effect on the refined part: band widths from the nominal element size.
    fine_ctx.axial_element = ctx.axial_element;
    Ok(Prepared { ctx, coarse, fine, fine_ctx: Some(fine_ctx), mesh, fmax_hz, notes })
}

/// Prepare a user's mesh (any origin) for diagnosis up to `fmax_meas_hz`. The refined model is
/// the uniform subdivision of every quadratic element into 8 through its own shape functions
/// (`mesh::refine::subdivide`): same geometry, finer interpolation.
pub fn prepare_mesh(mesh: &crate::mesh::Mesh, name: &str, fmax_meas_hz: f64) -> anyhow::Result<Prepared> {
    let ctx = PartContext::from_mesh(mesh, name)?;
    let fmax_hz = 1.3 * fmax_meas_hz;
    let coarse = evaluate(mesh, fmax_hz, true).with_context(|| format!("modal analysis of mesh '{name}'"))?;
    let fine_mesh = crate::mesh::refine::subdivide(mesh).with_context(|| format!("refining mesh '{name}' for the discretization estimate"))?;
    let fine = evaluate(&fine_mesh, fmax_hz, false).with_context(|| format!("modal analysis of the subdivided mesh '{name}' ({} DOF)", fine_mesh.dof_count()))?;
    let notes = vec![
        format!(
            "discretization estimate: every element subdivided into 8 through its shape functions ({} -> {} DOF)",
            mesh.dof_count(),
            fine_mesh.dof_count()
        ),
        format!(
            "part axis from the mass distribution: [{:.4}, {:.4}, {:.4}] through [{:.4}, {:.4}, {:.4}] m; positions along it {:.4}..{:.4} m; outer diameter {:.4} m, wall about {:.4} m",
            ctx.axis[0], ctx.axis[1], ctx.axis[2], ctx.centre[0], ctx.centre[1], ctx.centre[2], ctx.z_min, ctx.z_max, ctx.outer_diameter, ctx.wall
        ),
    ];
    Ok(Prepared { ctx, coarse, fine, fine_ctx: None, mesh: mesh.clone(), fmax_hz, notes })
}

fn effect_params(ctx: &PartContext, e: EffectKind, v: &[f64], s: &[Option<f64>]) -> EffectReport {
    let mut p = serde_json::Map::new();
    let mut u = serde_json::Map::new();
    let sd = |k: usize| s.get(k).copied().flatten();
    let mut put = |k: &str, val: f64, sig: Option<f64>| {
        p.insert(k.into(), json!(val));
        if let Some(x) = sig {
            u.insert(k.into(), json!(x));
        }
    };
    let location = match e {
        EffectKind::YoungsModulus => {
            put("relative_change", v[0] - 1.0, sd(0));
            put("youngs_modulus_pa", ctx.youngs_modulus * v[0], sd(0).map(|x| x * ctx.youngs_modulus));
            json!({"part": ctx.name, "material": ctx.material_name})
        }
        EffectKind::Density => {
            put("relative_change", v[0] - 1.0, sd(0));
            put("density_kg_m3", ctx.density * v[0], sd(0).map(|x| x * ctx.density));
            json!({"part": ctx.name, "material": ctx.material_name})
        }
        EffectKind::OuterDiameter => {
            put("outer_diameter_m", v[0], sd(0));
            put("relative_change", v[0] / ctx.outer_diameter - 1.0, sd(0).map(|x| x / ctx.outer_diameter));
            put("radial_shift_m", 0.5 * (v[0] - ctx.outer_diameter), sd(0).map(|x| 0.5 * x));
            json!({"part": ctx.name, "surface": "outer"})
        }
        EffectKind::AddedMass => {
            put("mass_kg", v[0], sd(0));
            put("z_m", v[1], sd(1));
            // A ring mass: its centre lies on the part axis.
            json!({"xyz_m": ctx.point_on_axis(v[1]), "axis": ctx.axis})
        }
        EffectKind::LocalStiffnessLoss => {
            put("depth", v[0], sd(0));
            put("relative_change", -v[0], sd(0));
            put("z_centre_m", v[1], sd(1));
            let w = 0.5 * ctx.band_width();
            json!({"z_range_m": [v[1] - w, v[1] + w], "axis": ctx.axis})
        }
    };
    EffectReport { name: e.name().into(), parameters: p, uncertainty: u, location, alternative_location: None }
}

/// A problem whose discretization correction is measured at a fit's values: the effect applied
/// to the refined part and to the diagnosed one, c_i = f_refined / f_coarse per paired mode (and
/// the mass ratio); noise and sigma unchanged. Two model evaluations (one refined).
fn recorrected<'a>(prob: &Problem<'a>, fine_ctx: &PartContext, f: &Fit) -> anyhow::Result<Problem<'a>> {
    let coarse = prob.eval_exact(&f.effects, &f.values)?;
    let fine = gap::evaluate_modes(&fine_ctx.build(&f.effects, &f.values)?, prob.n_modes)?;
    let ic = pair_with(&prob.targets, &coarse)?;
    let jf = pair_with(&prob.targets, &fine)?;
    let correction = ic.iter().zip(&jf).map(|(&c, &j)| fine.modes[j].frequency_hz / coarse.modes[c].frequency_hz).collect();
    let mass = prob.mass.map(|(m, s, _)| (m, s, fine.mass_kg / coarse.mass_kg));
    Ok(Problem::new(prob.ctx, prob.targets.clone(), correction, prob.sigma.clone(), mass, prob.fmax_hz, prob.n_modes, prob.surrogate))
}

/// The surrogate of the prepared nominal part, or None (noted) when it cannot be built.
fn build_surrogate(prep: &Prepared, opts: &DiagnoseOptions, n_modes: usize, notes: &mut Vec<String>) -> Option<surrogate::Surrogate> {
    let n_basis = ((opts.surrogate_basis_factor * n_modes as f64).ceil() as usize).max(n_modes + 10);
    match surrogate::Surrogate::build(&prep.ctx, &prep.mesh, n_basis, n_modes, if opts.effects.contains(&EffectKind::LocalStiffnessLoss) { opts.surrogate_enrichment } else { 0 }) {
        Ok(s) => {
            notes.push(format!(
                "fits on a reduced-basis surrogate ({} nominal modes incl. rigid, {} element groups, built in {:.1} s), polished with exact evaluations",
                s.r,
                s.group_count(),
                s.build_s
            ));
            if opts.effects.contains(&EffectKind::OuterDiameter) {
                notes.push("outer_diameter (alone or in a pair) is fitted on the exact model: a moved surface is not in the span of the nominal modes".into());
            }
            Some(s)
        }
        Err(e) => {
            notes.push(format!("no surrogate ({e:#}): every evaluation is exact"));
            None
        }
    }
}

fn label(effects: &[EffectKind]) -> String {
    if effects.is_empty() { "none".into() } else { effects.iter().map(|e| e.name()).collect::<Vec<_>>().join(" + ") }
}

/// Diagnose a prepared part against a measurement.
///
/// With `pair_missed_by_mac`, when the MAC repair (`gap::orders_for_missed_modes`) changes the
/// pairing, the diagnosis is run with both pairings and the one whose best candidate has the
/// lower chi-square is reported (the other's is noted): the pairing is part of the model
/// selection. Seen on the FRF bench: the repair fixed a missed ovalization mode (shrink 50 ->
/// 92 %) but, alone, re-paired modes of a 70 % soft band whose shapes had changed (shrink
/// 98 -> 63 %); the rank pairing explains those to the noise, the repaired one does not.
pub fn diagnose_prepared(prep: &Prepared, meas: &UpdateMeasurement, opts: &DiagnoseOptions) -> anyhow::Result<Diagnosis> {
    let t0 = std::time::Instant::now();
    if meas.modes.modes.is_empty() {
        anyhow::bail!("no measured modes to diagnose against");
    }
    let map = gap::shape_map(&meas.modes, &prep.mesh);
    let rank = targets(&meas.modes);
    let mut tg = rank.clone();
    let reordered = match (&map, opts.pair_by_mac, opts.pair_missed_by_mac) {
        (Some(m), true, _) => gap::orders_by_mac(&mut tg, &meas.modes, &prep.coarse, m),
        (Some(m), false, true) => gap::orders_for_missed_modes(&mut tg, &meas.modes, &prep.coarse, m, 0.5, 0.8),
        _ => 0,
    };
    if reordered == 0 || opts.pair_by_mac {
        return diagnose_targets(prep, meas, opts, tg, reordered, map.as_ref(), t0);
    }
    let by_rank = diagnose_targets(prep, meas, opts, rank, 0, map.as_ref(), t0);
    let by_mac = diagnose_targets(prep, meas, opts, tg, reordered, map.as_ref(), t0);
    let best_chi2 = |d: &Diagnosis| d.ranking.first().map(|r| r.chi2).unwrap_or(f64::INFINITY);
    match (by_rank, by_mac) {
        (Ok(a), Ok(b)) => {
            let (mut win, lose, which) = if best_chi2(&b) < best_chi2(&a) { (b, a, "MAC-repaired") } else { (a, b, "rank") };
            win.notes.push(format!(
                "pairing: the {which} pairing is reported (best candidate chi2 {:.2}; the other pairing's best: '{}' chi2 {:.2})",
                best_chi2(&win),
                lose.ranking.first().map(|r| if r.effects.is_empty() { "none".to_string() } else { r.effects.join(" + ") }).unwrap_or_default(),
                best_chi2(&lose)
            ));
            win.evaluations += lose.evaluations;
            win.surrogate_evaluations += lose.surrogate_evaluations;
            win.elapsed_s = t0.elapsed().as_secs_f64();
            Ok(win)
        }
        (Ok(a), Err(_)) => Ok(a),
        (Err(_), Ok(b)) => Ok(b),
        (Err(e), Err(_)) => Err(e),
    }
}

/// The diagnosis with the given pairing targets (`reordered` of them re-paired by MAC).
fn diagnose_targets(prep: &Prepared, meas: &UpdateMeasurement, opts: &DiagnoseOptions, tg: Vec<crate::updating::pairing::Target>, reordered: usize, map: Option<&gap::ShapeMap>, t0: std::time::Instant) -> anyhow::Result<Diagnosis> {
    if !(opts.noise_pct > 0.0) {
        anyhow::bail!("noise {} % must be positive", opts.noise_pct);
    }
    let ctx = &prep.ctx;
    let idx_c = pair_with(&tg, &prep.coarse).context("pairing the measured modes with the nominal model")?;
    let idx_f = pair_with(&tg, &prep.fine).context("pairing the measured modes with the refined nominal model")?;
    let sig_n = opts.noise_pct / 100.0;
    let mut correction = Vec::new();
    let mut sigma = Vec::new();
    let mut disc = Vec::new();
    for (&jc, &jf) in idx_c.iter().zip(&idx_f) {
        let fc = prep.coarse.modes[jc].frequency_hz;
        let ff = prep.fine.modes[jf].frequency_hz;
        let d = (fc - ff) / ff;
        disc.push(100.0 * d);
        correction.push(ff / fc);
        sigma.push((sig_n * sig_n + (opts.discretization_share * d).powi(2)).sqrt());
    }
    let mass = meas.mass_kg.map(|m| {
        let c = prep.fine.mass_kg / prep.coarse.mass_kg;
        let dm = (prep.coarse.mass_kg - prep.fine.mass_kg) / prep.fine.mass_kg;
        let s = ((opts.mass_noise_pct / 100.0).powi(2) + (opts.discretization_share * dm).powi(2)).sqrt();
        (m, s, c)
    });
    // Modes solved per evaluation: up to the highest nominal mode paired with a measured one,
    // plus a margin of four for modes that change order under an effect.
    let mut sur_notes = Vec::new();
    let n_modes = idx_c.iter().flat_map(|&j| prep.coarse.modes[j].members.iter().copied()).max().map(|m| m + 1).unwrap_or(0).max(idx_c.len()) + 4;
    let (r0, err0) = Problem::new(ctx, tg.clone(), correction.clone(), sigma.clone(), mass, prep.fmax_hz, n_modes, None).residuals(&prep.coarse, None)?;
    let n = r0.len();
    let chi0: f64 = r0.iter().map(|x| x * x).sum();
    // The surrogate is only worth building when there is a gap to explain.
    let sur = if opts.surrogate && chi0 > ranking::no_effect_threshold(n) { build_surrogate(prep, opts, n_modes, &mut sur_notes) } else { None };
    let prob = Problem::new(ctx, tg.clone(), correction, sigma, mass, prep.fmax_hz, n_modes, sur.as_ref());
    let (macs0, comac) = gap::shape_correlation(&meas.modes, &tg, &idx_c, &prep.coarse, map);
    let mut rows = Vec::new();
    let mut raw = Vec::new();
    for (i, (t, &j)) in tg.iter().zip(&idx_c).enumerate() {
        let m = &prep.coarse.modes[j];
        let e_raw = 100.0 * (m.frequency_hz - t.frequency_hz) / t.frequency_hz;
        raw.push(e_raw);
        rows.push(WhereRow {
            measured_hz: t.frequency_hz,
            model_hz: m.frequency_hz * prob.correction[i],
            error_pct: err0[i],
            mac: macs0[i],
            kind: t.kind.clone().unwrap_or_else(|| m.kind.clone()),
            order: t.order,
            wave_number: m.wave_number,
            discretization_pct: disc[i],
            corrected_error_pct: err0[i],
            damping_ratio_measured: meas.modes.modes[t.measured].damping_ratio,
        });
    }
    let gap_before = GapSummary::of(&err0, &macs0);
    let gap_before_raw = GapSummary::of(&raw, &macs0);
    let fams = families(&rows);
    let mut where_text = where_in_words(&rows, &fams, opts.noise_pct, meas.mass_kg.map(|m| (prep.fine.mass_kg, m)));
    if let Some(c) = &comac {
        let mut c = c.clone();
        c.sort_by(|a, b| a.1.total_cmp(&b.1));
        if let Some(w) = c.first() {
            where_text.push(format!("lowest COMAC {:.3} at measured node {}", w.1, w.0));
        }
    }
    let threshold = ranking::no_effect_threshold(n);
    let log = |s: String| {
        if opts.verbose {
            eprintln!("diagnose: {s}");
        }
    };
    log(format!("nominal chi2 {chi0:.2} for {n} residuals (threshold {threshold:.2})"));

    let mut fits: Vec<Fit> = Vec::new();
    // Problems with a correction re-measured at a candidate's fitted values, and which fit uses one.
    let mut extra: Vec<Problem> = Vec::new();
    let mut fit_prob: Vec<Option<usize>> = Vec::new();
    let mut notes = prep.notes.clone();
    notes.extend(sur_notes);
    if reordered > 0 {
        notes.push(format!("{reordered} measured mode(s) paired by MAC within their type instead of by rank (a mode of that type is missing from the measurement or out of order)"));
    }
    let none_entry = RankEntry { effects: vec![], gap_after: gap_before, score: ranking::score(chi0, n, 0), chi2: chi0, parameters: vec![] };
    let mut ranking_list = vec![(none_entry, None::<usize>)];
    let fit_opts = FitOptions { good_enough_chi2: threshold, ..opts.fit.clone() };
    if chi0 > threshold {
        for &e in &opts.effects {
            match fit::fit_corrected(&prob, &[e], None, None, &fit_opts) {
                Ok(f) => {
                    log(format!("{}: chi2 {:.2}", e.name(), f.chi2));
                    fits.push(f);
                    fit_prob.push(None);
                }
                Err(err) => notes.push(format!("{} could not be fitted: {err:#}", e.name())),
            }
        }
        let mut singles: Vec<usize> = (0..fits.len()).collect();
        singles.sort_by(|&a, &b| fits[a].chi2.total_cmp(&fits[b].chi2));
        if let Some(fctx) = prep.fine_ctx.as_ref()
            && opts.recorrect_top > 0
            && singles.first().is_some_and(|&i| fits[i].chi2 > threshold)
        {
            for &i in singles.iter().take(opts.recorrect_top) {
                let f = fits[i].clone();
                match recorrected(&prob, fctx, &f) {
                    Ok(p2) => {
                        let g = fit::fit_corrected(&p2, &f.effects, Some(&f.values), None, &FitOptions { max_iterations: 4, ..fit_opts.clone() });
                        match g {
                            Ok(g) => {
                                log(format!("{}: chi2 {:.2} -> {:.2} with the discretization correction at the fitted model", label(&f.effects), f.chi2, g.chi2));
                                fits[i] = g;
                                extra.push(p2);
                                fit_prob[i] = Some(extra.len() - 1);
                            }
                            Err(err) => notes.push(format!("{}: refit with the correction at the fitted model failed: {err:#}", label(&f.effects))),
                        }
                    }
                    Err(err) => notes.push(format!("{}: discretization at the fitted model not estimated: {err:#}", label(&f.effects))),
                }
            }
            singles.sort_by(|&a, &b| fits[a].chi2.total_cmp(&fits[b].chi2));
        }
        // A pair can only beat a single effect that reaches the noise by a hair (it pays ln n
        // per extra parameter): pairs are tried only when no single effect explains the gap.
        let best_single = singles.first().map(|&i| fits[i].chi2).unwrap_or(f64::INFINITY);
        let n_top = if best_single <= threshold { 0 } else { opts.pairs_from_top.max(2) };
        let top: Vec<usize> = singles.iter().copied().take(n_top).collect();
        let mut pair_sets = Vec::new();
        for a in 0..top.len() {
            for b in a + 1..top.len() {
                let (fa, fb) = (&fits[top[a]], &fits[top[b]]);
                let mut set = vec![(fa.effects[0], fa.values[0].clone()), (fb.effects[0], fb.values[0].clone())];
                set.sort_by_key(|x| x.0);
                // Two local effects of the same kind are not a pair here.
                pair_sets.push(set);
            }
        }
        for set in pair_sets {
            let effs: Vec<EffectKind> = set.iter().map(|x| x.0).collect();
            let start: Vec<Vec<f64>> = set.iter().map(|x| x.1.clone()).collect();
            match fit::fit_corrected(&prob, &effs, Some(&start), None, &fit_opts) {
                Ok(f) => {
                    log(format!("{}: chi2 {:.2}", label(&effs), f.chi2));
                    fits.push(f);
                    fit_prob.push(None);
                }
                Err(err) => notes.push(format!("{} could not be fitted: {err:#}", label(&effs))),
            }
        }
        for (i, f) in fits.iter().enumerate() {
            let params = f.effects.iter().zip(&f.values).zip(&f.std).map(|((&e, v), s)| effect_params(ctx, e, v, s).parameters).collect();
            ranking_list.push((
                RankEntry {
                    effects: f.effects.iter().map(|e| e.name().to_string()).collect(),
                    gap_after: GapSummary::of(&f.errors_pct, &vec![None; f.errors_pct.len()]),
                    score: ranking::score(f.chi2, n, f.k),
                    chi2: f.chi2,
                    parameters: params,
                },
                Some(i),
            ));
        }
    }
    ranking_list.sort_by(|a, b| a.0.score.total_cmp(&b.0.score));
    if ranking_list.len() > 1 && (ranking_list[1].0.score - ranking_list[0].0.score).abs() < 1.0 {
        notes.push(format!(
            "'{}' and '{}' explain the data about equally well (scores {:.2} and {:.2}): the data cannot tell them apart{}",
            if ranking_list[0].0.effects.is_empty() { "none".into() } else { ranking_list[0].0.effects.join(" + ") },
            if ranking_list[1].0.effects.is_empty() { "none".into() } else { ranking_list[1].0.effects.join(" + ") },
            ranking_list[0].0.score,
            ranking_list[1].0.score,
            if meas.mass_kg.is_none() { " (a measured mass would separate stiffness from mass effects)" } else { "" }
        ));
    }

    // The winner, checked on held-out modes.
    let mut winner = ranking_list.first().and_then(|x| x.1);
    let mut holdout = None;
    if let Some(w) = winner {
        let freqs: Vec<f64> = tg.iter().map(|t| t.frequency_hz).collect();
        let pr = |i: usize| -> &Problem { fit_prob[i].map(|k| &extra[k]).unwrap_or(&prob) };
        let check = |f: &Fit, prob: &Problem| -> Option<Holdout> {
            let rows_out = ranking::holdout_rows(&freqs, f.k);
            if rows_out.is_empty() {
                return None;
            }
            let active: Vec<bool> = (0..tg.len()).map(|i| !rows_out.contains(&i)).collect();
            let g = fit::fit_corrected(&prob, &f.effects, Some(&f.values), Some(&active), &FitOptions { max_iterations: 4, ..opts.fit.clone() }).ok()?;
            let pred: Vec<f64> = rows_out.iter().map(|&i| g.errors_pct[i]).collect();
            let before: Vec<f64> = rows_out.iter().map(|&i| err0[i]).collect();
            let passed = rows_out.iter().zip(&pred).zip(&before).all(|((&i, &p), &b)| p.abs() <= 3.0 * 100.0 * prob.sigma[i] || p.abs() <= 0.5 * b.abs());
            Some(Holdout { measured_hz: rows_out.iter().map(|&i| freqs[i]).collect(), predicted_error_pct: pred, error_before_pct: before, passed })
        };
        holdout = check(&fits[w], pr(w));
        if fits[w].effects.len() > 1 && holdout.as_ref().is_some_and(|h| !h.passed) {
            // The pair predicts held-out modes badly: fall back to the best single that passes.
            if let Some((_, Some(s))) = ranking_list.iter().find(|x| x.1.is_some_and(|i| fits[i].effects.len() == 1)) {
                let hs = check(&fits[*s], pr(*s));
                if hs.as_ref().is_none_or(|h| h.passed) {
                    notes.push(format!("the best pair '{}' failed the hold-out check; the best single effect is reported", label(&fits[w].effects)));
                    winner = Some(*s);
                    holdout = hs;
                }
            }
        }
    }
    // Mirror check of a local winner: refit from the position mirrored about the part centre.
    let mut alternative: Option<(usize, Vec<f64>)> = None;
    if let Some(w) = winner
        && let Some(li) = fits[w].effects.iter().position(|e| e.is_local())
    {
        let mut start = fits[w].values.clone();
        let z = start[li][1];
        let zm = ctx.z_min + ctx.z_max - z;
        if (zm - z).abs() > ctx.band_width() {
            start[li][1] = zm;
            let wp = fit_prob[w].map(|k| &extra[k]).unwrap_or(&prob);
            if let Ok(g) = fit::fit_corrected(wp, &fits[w].effects, Some(&start), None, &fit_opts)
                && (g.values[li][1] - z).abs() > ctx.band_width()
            {
                if g.chi2 < fits[w].chi2 {
                    notes.push(format!("the mirrored position z = {:.4} m fits better than the first (chi2 {:.2} < {:.2})", g.values[li][1], g.chi2, fits[w].chi2));
                    let old = fits[w].values[li].clone();
                    let old_chi = fits[w].chi2;
                    let gchi = g.chi2;
                    fits[w] = g;
                    if old_chi < gchi + 4.0 {
                        alternative = Some((li, old));
                    }
                } else if g.chi2 < fits[w].chi2 + 4.0 {
                    alternative = Some((li, g.values[li].clone()));
                }
            }
        }
    }
    let (effects, gap_after, errors_after) = match winner {
        Some(w) => {
            let f = &fits[w];
            let mut eff: Vec<EffectReport> = f.effects.iter().zip(&f.values).zip(&f.std).map(|((&e, v), s)| effect_params(ctx, e, v, s)).collect();
            if let Some((li, v)) = &alternative {
                let alt = effect_params(ctx, f.effects[*li], v, &[]);
                notes.push(format!("{}: the mirrored location {} fits about as well (frequencies of a nearly symmetric part cannot tell them apart)", f.effects[*li].name(), alt.location));
                eff[*li].alternative_location = Some(alt.location);
            }
            (eff, GapSummary::of(&f.errors_pct, &vec![None; f.errors_pct.len()]), f.errors_pct.clone())
        }
        None => (Vec::new(), gap_before, err0.clone()),
    };
    let shrink_pct = if gap_before.frequency_rms_pct > 0.0 { 100.0 * (1.0 - gap_after.frequency_rms_pct / gap_before.frequency_rms_pct) } else { 0.0 };
    let mut remaining = Vec::new();
    if effects.is_empty() {
        remaining.push(format!(
            "no unmodelled effect found: chi2 {chi0:.1} of {n} residuals is within noise ({} %) and discretization (threshold {threshold:.1})",
            opts.noise_pct
        ));
    } else {
        for (i, (t, e)) in tg.iter().zip(&errors_after).enumerate() {
            if e.abs() > 3.0 * 100.0 * prob.sigma[i] {
                remaining.push(format!("{} #{} at {:.1} Hz still {:+.2} % off (> 3 sigma)", t.kind.as_deref().unwrap_or("mode"), t.order, t.frequency_hz, e));
            }
        }
        if remaining.is_empty() {
            remaining.push("every paired mode within 3 sigma of the measurement after the fit".into());
        }
    }
    let ranking_out: Vec<RankEntry> = ranking_list.into_iter().map(|x| x.0).collect();
    Ok(Diagnosis {
        part: ctx.name.clone(),
        gap_before,
        gap_before_raw,
        where_: rows,
        families: fams,
        where_text,
        comac,
        nominal_chi2: chi0,
        no_effect_threshold: threshold,
        residuals: n,
        noise_pct: opts.noise_pct,
        discretization_max_pct: disc.iter().fold(0.0f64, |a, d| a.max(d.abs())),
        diagnosis: DiagnosisResult { effects, gap_after, shrink_pct, errors_after_pct: errors_after, remaining, holdout },
        ranking: ranking_out,
        notes,
        evaluations: prob.evaluations.load(std::sync::atomic::Ordering::Relaxed) + extra.iter().map(|p| p.evaluations.load(std::sync::atomic::Ordering::Relaxed)).sum::<usize>(),
        surrogate_evaluations: prob.surrogate_evaluations.load(std::sync::atomic::Ordering::Relaxed) + extra.iter().map(|p| p.surrogate_evaluations.load(std::sync::atomic::Ordering::Relaxed)).sum::<usize>(),
        surrogate: sur.as_ref().map(|s| json!({"basis": s.r, "element_groups": s.group_count(), "build_s": s.build_s})),
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}

/// Diagnose a part definition against a measurement.
pub fn diagnose(def: &PartDefinition, meas: &UpdateMeasurement, opts: &DiagnoseOptions) -> anyhow::Result<Diagnosis> {
    let fmax = meas.modes.modes.iter().map(|m| m.frequency_hz).fold(0.0, f64::max);
    if fmax <= 0.0 {
        anyhow::bail!("no measured modes to diagnose against");
    }
    let prep = prepare(def, fmax)?;
    diagnose_prepared(&prep, meas, opts)
}

/// The short report printed by `rotorcms diagnose`.
pub fn format_diagnosis(d: &Diagnosis) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "Diagnosis of part '{}' ({} residuals, noise {} %, discretization up to {:.2} %)", d.part, d.residuals, d.noise_pct, d.discretization_max_pct);
    let _ = writeln!(s, "  measured [Hz]  model [Hz]  error %  disc. %  type");
    for r in &d.where_ {
        let mac = r.mac.map(|m| format!("  MAC {m:.3}")).unwrap_or_default();
        let _ = writeln!(s, "  {:>12.2}  {:>10.2}  {:>7.2}  {:>7.2}  {} #{}{}", r.measured_hz, r.model_hz, r.error_pct, r.discretization_pct, r.kind, r.order, mac);
    }
    let _ = writeln!(s, "gap before: RMS {:.3} %, max {:.3} %", d.gap_before.frequency_rms_pct, d.gap_before.frequency_max_pct);
    for w in &d.where_text {
        let _ = writeln!(s, "  where: {w}");
    }
    if d.diagnosis.effects.is_empty() {
        let _ = writeln!(s, "diagnosis: no unmodelled effect found");
    } else {
        for e in &d.diagnosis.effects {
            let p: Vec<String> = e
                .parameters
                .iter()
                .map(|(k, v)| match (v.as_f64(), e.uncertainty.get(k).and_then(|u| u.as_f64())) {
                    (Some(x), Some(u)) => format!("{k} = {x:.5e} +- {u:.1e}"),
                    (Some(x), None) => format!("{k} = {x:.5e}"),
                    _ => format!("{k} = {v}"),
                })
                .collect();
            let _ = writeln!(s, "diagnosis: {} ({}) at {}", e.name, p.join(", "), e.location);
        }
    }
    let _ = writeln!(s, "gap after: RMS {:.3} %, max {:.3} % (shrunk {:.1} %)", d.diagnosis.gap_after.frequency_rms_pct, d.diagnosis.gap_after.frequency_max_pct, d.diagnosis.shrink_pct);
    for r in &d.diagnosis.remaining {
        let _ = writeln!(s, "  remains: {r}");
    }
    if let Some(h) = &d.diagnosis.holdout {
        let _ = writeln!(s, "  hold-out: {} (predicted errors {:?} %)", if h.passed { "passed" } else { "FAILED" }, h.predicted_error_pct.iter().map(|x| (x * 1000.0).round() / 1000.0).collect::<Vec<_>>());
    }
    let _ = writeln!(s, "ranking (score, lower is better):");
    for r in d.ranking.iter().take(8) {
        let name = if r.effects.is_empty() { "none".to_string() } else { r.effects.join(" + ") };
        let _ = writeln!(s, "  {:>9.2}  {:<40} RMS after {:.3} %", r.score, name, r.gap_after.frequency_rms_pct);
    }
    for n in &d.notes {
        let _ = writeln!(s, "note: {n}");
    }
    let _ = writeln!(s, "{} model evaluations, {:.1} s", d.evaluations, d.elapsed_s);
    s
}

/// `rotorcms diagnose MODEL --measured FILE [--effects NAMES] [--json OUT] [--plots DIR]`.
pub fn diagnose_command(model: &Path, measured: &Path, effects: Option<&str>, noise_pct: Option<f64>, json_out: Option<&Path>, plots: Option<&Path>) -> anyhow::Result<Diagnosis> {
    let mut opts = DiagnoseOptions { verbose: std::env::var_os("ROTORCMS_VERBOSE").is_some(), ..Default::default() };
    if let Some(e) = effects {
        opts.effects = EffectKind::parse_list(e)?;
    }
    if let Some(n) = noise_pct {
        if !(n.is_finite() && n > 0.0) {
            return Err(crate::error::InputError::Entity(format!("--noise-pct {n}: must be positive")).into());
        }
        opts.noise_pct = n;
    }
    let ext = model.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    // The model is named first when both files are wrong: it is the command's main argument.
    if !model.is_file() {
        return Err(crate::error::InputError::in_file(model, "cannot read: no such file").into());
    }
    let mut meas = crate::updating::read_measurement(measured)?;
    // Identified modes (UFF 58 or 55) carry shapes but no types: type them from the shapes at
    // the measured points, as the model's modes are typed, so pairing is by type and order.
    let typed = if meas.modes.modes.iter().any(|m| m.mode_type.is_none() && !m.shape.is_empty()) { crate::ema::typing::type_measured(&mut meas.modes, None) } else { 0 };
    let mut d = match ext.as_str() {
        "toml" if crate::updating::system::is_system_file(model)? => {
            return Err(crate::error::InputError::in_file(model, "a system file is diagnosed by `diagnose_system_command` (the CLI dispatches it)").into());
        }
        "toml" => {
            let def = read_part_toml(model)?;
            diagnose(&def, &meas, &opts)?
        }
        "inp" => {
            let loaded = crate::mesh::load::load_mesh(model, None)?;
            let name = model.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "mesh".into());
            let fmax = meas.modes.modes.iter().map(|m| m.frequency_hz).fold(0.0, f64::max);
            if fmax <= 0.0 {
                return Err(crate::error::InputError::in_file(measured, "no measured modes to diagnose against").into());
            }
            let mut prep = prepare_mesh(&loaded.mesh, &name, fmax).with_context(|| format!("preparing {}", model.display()))?;
            if !loaded.fixed_dofs.is_empty() {
                prep.notes.push(format!("{} *BOUNDARY DOFs of the deck are ignored: the part is diagnosed free-free, as it is measured", loaded.fixed_dofs.len()));
            }
            prep.notes.extend(loaded.warnings.iter().map(|w| format!("{}: {w}", model.display())));
            diagnose_prepared(&prep, &meas, &opts)?
        }
        _ => {
            return Err(crate::error::InputError::in_file(model, format!("diagnose needs a part TOML or a mesh .inp (with *MATERIAL), got '.{ext}'; system TOMLs are not supported yet")).into());
        }
    };
    if typed > 0 {
        let kinds: Vec<&str> = meas.modes.modes.iter().map(|m| m.mode_type.as_deref().unwrap_or("?")).collect();
        d.notes.push(format!("{typed} measured modes typed from their shapes at the measured points: {}", kinds.join(", ")));
    }
    if let Some(j) = json_out {
        let text = serde_json::to_string_pretty(&d)?;
        crate::atomic_write::write_atomic(j, text.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
    }
    if let Some(dir) = plots {
        plots::write_plots(&d, dir)?;
    }
    Ok(d)
}
