//! Model updating against measured modes: named parameters (geometry fields, material
//! properties), residuals from paired frequencies (plus an optional mass residual), a bounded
//! Levenberg-Marquardt search with finite-difference sensitivities evaluated in parallel (each
//! evaluation regenerates the part and runs a modal analysis), and the identifiability of the
//! parameters (condition number, correlations, standard deviations from J^T J).

pub mod lm;
pub mod measured;
pub mod pairing;
pub mod params;
pub mod sensor_map;
pub mod system;

pub use measured::{UpdateMeasurement, read_measurement};
pub use params::{ParamKind, Parameter, Scale, apply, current_value, get_field, parse_params, read_params, set_field};

use crate::ema::MeasuredModes;
use crate::error::InputError;
use crate::mesh::generators::{PartDefinition, generate, read_part_toml};
use crate::modal::{ModalRequest, run_modal};
use anyhow::Context;
use pairing::{ModelMode, Target, collapse, pair, targets};
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

/// Options of [`update_part`].
#[derive(Debug, Clone)]
pub struct UpdateOptions {
    /// Maximum LM iterations (0: only evaluate sensitivities and identifiability at the start).
    pub max_iterations: usize,
    /// Stop when the relative decrease of the cost falls below this.
    pub cost_tolerance: f64,
    /// Stop when the largest step in the scaled parameters falls below this.
    pub step_tolerance: f64,
    /// Relative finite-difference step in the scaled parameters.
    pub fd_step: f64,
    /// Per measured mode weights (default 1).
    pub weights: Option<Vec<f64>>,
    /// Measured mass (kg): adds the residual w_m (m_model - m)/m.
    pub mass_kg: Option<f64>,
    /// Weight of the mass residual.
    pub mass_weight: f64,
    /// Compute model modes up to this factor times the highest measured frequency.
    pub fmax_factor: f64,
    /// |correlation| above which two parameters are flagged as not separately identifiable.
    pub correlation_limit: f64,
    /// Print progress to stderr.
    pub verbose: bool,
    /// Stop when the RMS of the residuals is at most this (0: off).
    pub residual_tolerance: f64,
    /// Broyden updates of the Jacobian between finite-difference ones.
    pub broyden: bool,
}

impl Default for UpdateOptions {
    fn default() -> Self {
        UpdateOptions {
            max_iterations: 20,
            cost_tolerance: 1e-6,
            step_tolerance: 1e-5,
            fd_step: 1e-3,
            weights: None,
            mass_kg: None,
            mass_weight: 1.0,
            fmax_factor: 1.3,
            correlation_limit: 0.95,
            verbose: false,
            residual_tolerance: 0.0,
            broyden: false,
        }
    }
}

/// One parameter in the result.
#[derive(Debug, Clone, Serialize)]
pub struct ParameterResult {
    /// Name.
    pub name: String,
    /// Start value (SI).
    pub initial: f64,
    /// Updated value (SI).
    pub r#final: f64,
    /// Standard deviation (SI) from the residual variance and (J^T J)^-1; None when it cannot
    /// be estimated (no redundancy, or the parameter lies in an unidentifiable direction).
    pub std: Option<f64>,
    /// SI unit.
    pub unit: String,
    /// Whether the final value sits on a bound.
    pub at_bound: bool,
}

/// A measured/model pair in the result.
#[derive(Debug, Clone, Serialize)]
pub struct PairResult {
    /// Measured frequency (Hz).
    pub measured_hz: f64,
    /// Paired model frequency before updating (Hz).
    pub model_hz_before: f64,
    /// Paired model frequency after updating (Hz).
    pub model_hz_after: f64,
    /// Error before, percent.
    pub error_pct_before: f64,
    /// Error after, percent.
    pub error_pct_after: f64,
    /// Mode type used for pairing ("bending", ...; "-" when the measurement gives none).
    #[serde(rename = "type")]
    pub kind: String,
    /// Order within the type.
    pub order: usize,
    /// Model wave number after updating.
    pub wave_number: usize,
}

/// One LM iteration.
#[derive(Debug, Clone, Serialize)]
pub struct IterationRecord {
    /// Iteration number (0 = start).
    pub iteration: usize,
    /// Cost 0.5 |r|^2.
    pub cost: f64,
    /// RMS frequency error in percent.
    pub rms_error_pct: f64,
    /// Parameter values (SI).
    pub parameters: Vec<f64>,
    /// Damping factor used for the accepted step.
    pub lambda: f64,
    /// Model evaluations so far.
    pub evaluations: usize,
}

/// The result of an update.
#[derive(Debug, Clone, Serialize)]
pub struct UpdateResult {
    /// Parameters.
    pub parameters: Vec<ParameterResult>,
    /// RMS of the frequency errors before, percent.
    pub rms_error_pct_before: f64,
    /// RMS of the frequency errors after, percent.
    pub rms_error_pct_after: f64,
    /// Largest |frequency error| before, percent.
    pub max_error_pct_before: f64,
    /// Largest |frequency error| after, percent.
    pub max_error_pct_after: f64,
    /// Model mass before and after (kg).
    pub mass_kg_before: f64,
    /// Model mass after (kg).
    pub mass_kg_after: f64,
    /// Measured mass (kg), when given.
    pub mass_kg_measured: Option<f64>,
    /// Pairs, in measured order.
    pub pairs: Vec<PairResult>,
    /// LM iterations done.
    pub iterations: usize,
    /// Model evaluations (regenerate + modal analysis).
    pub evaluations: usize,
    /// Why the iteration stopped.
    pub stop_reason: String,
    /// Per-iteration history.
    pub history: Vec<IterationRecord>,
    /// Sensitivity at the final point: d r_i / d z_j, r_i = (f_model - f_meas)/f_meas (then the
    /// mass residual when given), z_j = ln x_j (log scale) or x_j/|x0_j| (linear), so entries
    /// are relative changes per relative parameter change.
    pub sensitivity: Vec<Vec<f64>>,
    /// Row labels of `sensitivity`.
    pub sensitivity_rows: Vec<String>,
    /// Condition number of the scaled sensitivity matrix.
    pub condition: f64,
    /// Singular values of the scaled sensitivity matrix, descending.
    pub singular_values: Vec<f64>,
    /// Parameter correlation matrix (from (J^T J)^+).
    pub correlation: Vec<Vec<f64>>,
    /// Pairs of parameters with |correlation| above the limit: not separately identifiable.
    pub correlated: Vec<CorrelatedPair>,
}

/// Two parameters that the data cannot tell apart.
#[derive(Debug, Clone, Serialize)]
pub struct CorrelatedPair {
    /// First parameter.
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// Their correlation.
    pub correlation: f64,
}

/// Model modes and mass of one evaluation.
#[derive(Debug, Clone)]
struct Evaluation {
    modes: Vec<ModelMode>,
    mass_kg: f64,
}

struct Problem<'a> {
    def: &'a PartDefinition,
    params: &'a [Parameter],
    x0: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    targets: Vec<Target>,
    weights: Vec<f64>,
    opts: &'a UpdateOptions,
    fmax_hz: f64,
    evaluations: std::sync::atomic::AtomicUsize,
}

impl Problem<'_> {
    fn to_x(&self, z: &[f64]) -> Vec<f64> {
        params::from_scaled(self.params, &self.x0, z)
    }

    fn to_z(&self, x: &[f64]) -> Vec<f64> {
        params::to_scaled(self.params, &self.x0, x)
    }

    fn z_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (self.to_z(&self.lo), self.to_z(&self.hi))
    }

    fn evaluate_x(&self, x: &[f64]) -> anyhow::Result<Evaluation> {
        self.evaluations.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let d = apply(self.def, self.params, x)?;
        let mesh = generate(&d)?;
        let (rep, _) = run_modal(&mesh, &[], &ModalRequest { modes: None, fmax_hz: Some(self.fmax_hz) }, &|_| {})
            .with_context(|| format!("modal analysis of part '{}' at parameters {x:?}", d.name))?;
        Ok(Evaluation { modes: collapse(&rep.modes), mass_kg: rep.mass_kg })
    }

    /// Residuals of an evaluation, and the paired model modes.
    fn residuals(&self, e: &Evaluation) -> anyhow::Result<(Vec<f64>, Vec<usize>)> {
        let idx = pair(&self.targets, &e.modes).map_err(|m| anyhow::anyhow!("part '{}': {m}", self.def.name))?;
        let mut r: Vec<f64> = self
            .targets
            .iter()
            .zip(&idx)
            .zip(&self.weights)
            .map(|((t, &j), w)| w * (e.modes[j].frequency_hz - t.frequency_hz) / t.frequency_hz)
            .collect();
        if let Some(m) = self.opts.mass_kg {
            r.push(self.opts.mass_weight * (e.mass_kg - m) / m);
        }
        Ok((r, idx))
    }

    fn eval_z(&self, z: &[f64]) -> anyhow::Result<(Vec<f64>, Evaluation)> {
        let e = self.evaluate_x(&self.to_x(z))?;
        let (r, _) = self.residuals(&e)?;
        Ok((r, e))
    }
}

fn freq_errors_pct(p: &Problem, e: &Evaluation) -> anyhow::Result<Vec<f64>> {
    let (_, idx) = p.residuals(e)?;
    Ok(p.targets.iter().zip(&idx).map(|(t, &j)| 100.0 * (e.modes[j].frequency_hz - t.frequency_hz) / t.frequency_hz).collect())
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt() }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// Update the parameters of a part definition against measured modes.
///
/// Measured modes with a type are paired with the model mode of the same type and order
/// (double modes collapsed to their mean); modes without a type with the nearest free model
/// mode. Each evaluation regenerates the part and solves its free-free modes.
pub fn update_part(def: &PartDefinition, measured: &MeasuredModes, params: &[Parameter], opts: &UpdateOptions) -> anyhow::Result<UpdateResult> {
    if measured.modes.is_empty() {
        anyhow::bail!("no measured modes to update against");
    }
    if params.is_empty() {
        anyhow::bail!("no parameters to update");
    }
    let n_meas = measured.modes.len();
    let weights = match &opts.weights {
        Some(w) if w.len() != n_meas => anyhow::bail!("{} weights given for {n_meas} measured modes", w.len()),
        Some(w) => w.clone(),
        None => vec![1.0; n_meas],
    };
    if let Some(m) = opts.mass_kg
        && !(m.is_finite() && m > 0.0)
    {
        anyhow::bail!("measured mass {m} kg must be positive");
    }
    let mut x0 = Vec::new();
    let (mut lo, mut hi) = (Vec::new(), Vec::new());
    for p in params {
        let x = match p.initial {
            Some(v) => v,
            None => current_value(def, p)?,
        };
        let (l, u) = p.bounds(x);
        if !(x >= l && x <= u) {
            anyhow::bail!("parameter '{}': initial value {x} outside [{l}, {u}]", p.name);
        }
        if p.scale == Scale::Log && x <= 0.0 {
            anyhow::bail!("parameter '{}': initial value {x} must be > 0 on log scale", p.name);
        }
        if x == 0.0 {
            anyhow::bail!("parameter '{}': initial value 0 cannot be scaled; give `initial`", p.name);
        }
        x0.push(x);
        lo.push(l);
        hi.push(u);
    }
    let fmax_meas = measured.modes.iter().map(|m| m.frequency_hz).fold(0.0, f64::max);
    let prob = Problem {
        def,
        params,
        x0: x0.clone(),
        lo,
        hi,
        targets: targets(measured),
        weights,
        opts,
        fmax_hz: opts.fmax_factor.max(1.01) * fmax_meas,
        evaluations: 0.into(),
    };
    let (zl, zu) = prob.z_bounds();
    let verbose = opts.verbose;
    let log = |s: String| {
        if verbose {
            eprintln!("update: {s}");
        }
    };

    let z_start = vec![0.0; params.len()];
    let (r0, e0) = prob.eval_z(&z_start)?;
    let err_before = freq_errors_pct(&prob, &e0)?;
    log(format!("start: rms {:.3} %, max {:.3} %", rms(&err_before), max_abs(&err_before)));

    let names: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
    let jac = |z: &[f64], r: &[f64]| lm::fd_jacobian(z, r, &zl, &zu, opts.fd_step, &names, |zp| prob.eval_z(zp).map(|(r, _)| r));

    let mut history = Vec::new();
    let outcome = lm::minimize(
        &z_start,
        &r0,
        &zl,
        &zu,
        &lm::LmOptions { max_iterations: opts.max_iterations, cost_tolerance: opts.cost_tolerance, step_tolerance: opts.step_tolerance, residual_tolerance: opts.residual_tolerance, broyden: opts.broyden },
        |z| prob.eval_z(z).map(|(r, _)| r),
        jac,
        |it, z, cost, r, lambda| {
            let x = prob.to_x(z);
            let n = prob.targets.len();
            let rec = IterationRecord {
                iteration: it,
                cost,
                rms_error_pct: 100.0 * rms(&r[..n.min(r.len())]),
                parameters: x.clone(),
                lambda,
                evaluations: prob.evaluations.load(std::sync::atomic::Ordering::Relaxed),
            };
            log(format!("iteration {it}: rms {:.4} % (weighted), parameters {x:?}, lambda {lambda:.2e}", rec.rms_error_pct));
            history.push(rec);
        },
    )?;
    let x_final = prob.to_x(&outcome.z);
    let e_final = if outcome.z == z_start { e0.clone() } else { prob.evaluate_x(&x_final)? };
    let err_after = freq_errors_pct(&prob, &e_final)?;
    let (r_final, idx_final) = prob.residuals(&e_final)?;
    let idx_before = prob.residuals(&e0)?.1;
    // Sensitivities at the final point (reuse the last Jacobian when it was taken there).
    let j_final = match outcome.jacobian_at_final {
        Some(j) => j,
        None => jac(&outcome.z, &r_final)?,
    };
    let ident = lm::identifiability(&j_final, &r_final, opts.correlation_limit);

    let parameters = parameter_results(params, &x0, &x_final, &prob.lo, &prob.hi, &ident);
    let correlated = correlated_pairs(params, &ident);
    let pairs = prob
        .targets
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let (mb, ma) = (&e0.modes[idx_before[i]], &e_final.modes[idx_final[i]]);
            PairResult {
                measured_hz: t.frequency_hz,
                model_hz_before: mb.frequency_hz,
                model_hz_after: ma.frequency_hz,
                error_pct_before: err_before[i],
                error_pct_after: err_after[i],
                kind: t.kind.clone().unwrap_or_else(|| "-".into()),
                order: t.order,
                wave_number: ma.wave_number,
            }
        })
        .collect();
    let mut rows: Vec<String> = prob
        .targets
        .iter()
        .map(|t| format!("{} Hz {} #{}", t.frequency_hz, t.kind.as_deref().unwrap_or("-"), t.order))
        .collect();
    if opts.mass_kg.is_some() {
        rows.push("mass".into());
    }
    Ok(UpdateResult {
        parameters,
        rms_error_pct_before: rms(&err_before),
        rms_error_pct_after: rms(&err_after),
        max_error_pct_before: max_abs(&err_before),
        max_error_pct_after: max_abs(&err_after),
        mass_kg_before: e0.mass_kg,
        mass_kg_after: e_final.mass_kg,
        mass_kg_measured: opts.mass_kg,
        pairs,
        iterations: outcome.iterations,
        evaluations: prob.evaluations.load(std::sync::atomic::Ordering::Relaxed),
        stop_reason: outcome.stop_reason,
        history,
        sensitivity: j_final,
        sensitivity_rows: rows,
        condition: ident.condition,
        singular_values: ident.singular_values,
        correlation: ident.correlation,
        correlated,
    })
}

/// The parameters' results: final values, standard deviations back from the scaled
/// parameters (d x / d z of the scale), and whether a bound holds them.
pub(crate) fn parameter_results(params: &[Parameter], x0: &[f64], x_final: &[f64], lo: &[f64], hi: &[f64], ident: &lm::Identifiability) -> Vec<ParameterResult> {
    params
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let x = x_final[k];
            let dxdz = match p.scale {
                Scale::Log => x,
                Scale::Linear => x0[k].abs(),
            };
            let tol = 1e-9 * x.abs().max(1e-300);
            ParameterResult {
                name: p.name.clone(),
                initial: x0[k],
                r#final: x,
                std: ident.std_z[k].map(|s| s * dxdz),
                unit: p.unit().to_string(),
                at_bound: (x - lo[k]).abs() <= tol || (x - hi[k]).abs() <= tol,
            }
        })
        .collect()
}

/// The parameter pairs the identifiability analysis flagged, by name.
pub(crate) fn correlated_pairs(params: &[Parameter], ident: &lm::Identifiability) -> Vec<CorrelatedPair> {
    ident.correlated.iter().map(|&(a, b, c)| CorrelatedPair { a: params[a].name.clone(), b: params[b].name.clone(), correlation: c }).collect()
}

/// Human-readable summary of an update.
pub fn format_update(r: &UpdateResult) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "parameter            initial          final            std              unit");
    for p in &r.parameters {
        let std = p.std.map(|v| format!("{v:.6e}")).unwrap_or_else(|| "-".into());
        let _ = writeln!(
            s,
            "{:<20} {:<16.9e} {:<16.9e} {:<16} {}{}",
            p.name,
            p.initial,
            p.r#final,
            std,
            p.unit,
            if p.at_bound { "  (at bound)" } else { "" }
        );
    }
    let _ = writeln!(s, "  measured [Hz]   before [Hz]  err %    after [Hz]  err %   type");
    for p in &r.pairs {
        let _ = writeln!(
            s,
            "  {:>12.3}  {:>12.3}  {:>6.2}  {:>12.3}  {:>6.2}   {} #{}",
            p.measured_hz, p.model_hz_before, p.error_pct_before, p.model_hz_after, p.error_pct_after, p.kind, p.order
        );
    }
    let _ = writeln!(
        s,
        "RMS error {:.3} % -> {:.3} %, max {:.3} % -> {:.3} %; {} iterations, {} model evaluations ({})",
        r.rms_error_pct_before, r.rms_error_pct_after, r.max_error_pct_before, r.max_error_pct_after, r.iterations, r.evaluations, r.stop_reason
    );
    if let Some(m) = r.mass_kg_measured {
        let _ = writeln!(s, "mass {:.6} kg -> {:.6} kg (measured {m:.6} kg)", r.mass_kg_before, r.mass_kg_after);
    }
    let _ = writeln!(s, "condition number of the scaled sensitivity matrix: {:.3e}", r.condition);
    for c in &r.correlated {
        let _ = writeln!(s, "not separately identifiable: {} and {} (correlation {:.4})", c.a, c.b, c.correlation);
    }
    s
}

/// `rotorcms update MODEL --measured FILE --params PARAMS.toml [--json OUT]`: update a part
/// TOML against measured modes (TOML table, optionally with `mass_kg`, or UFF); prints nothing,
/// returns the result (the caller prints [`format_update`]) and writes the JSON when asked.
pub fn update_command(model_path: &Path, measured_path: &Path, params_path: &Path, json: Option<&Path>) -> anyhow::Result<UpdateResult> {
    let def = read_part_toml(model_path)?;
    let meas = read_measurement(measured_path)?;
    let (params, popts) = params::read_params_with_options(params_path)?;
    // The `[options]` keys that only make sense for a system update are refused here rather
    // than silently ignored.
    for (key, set) in [
        ("mac_min", popts.mac_min.is_some()),
        ("frequency_window", popts.frequency_window.is_some()),
        ("variant", popts.variant.is_some()),
        ("without", !popts.without.is_empty()),
        ("modes", popts.modes.is_some()),
        ("damping_weight", popts.damping_weight.is_some()),
    ] {
        if set {
            return Err(InputError::in_file(params_path, format!("options: `{key}` applies to system updates only (the model {} is a part)", model_path.display())).into());
        }
    }
    let d = UpdateOptions::default();
    let opts = UpdateOptions {
        mass_kg: meas.mass_kg,
        weights: meas.weights.clone(),
        verbose: std::env::var_os("ROTORCMS_VERBOSE").is_some(),
        max_iterations: popts.max_iterations.unwrap_or(d.max_iterations),
        fd_step: popts.fd_step.unwrap_or(d.fd_step),
        correlation_limit: popts.correlation_limit.unwrap_or(d.correlation_limit),
        residual_tolerance: popts.residual_tolerance.unwrap_or(d.residual_tolerance),
        broyden: popts.broyden.unwrap_or(d.broyden),
        ..d
    };
    let r = update_part(&def, &meas.modes, &params, &opts)?;
    if let Some(j) = json {
        let text = serde_json::to_string_pretty(&r)?;
        crate::atomic_write::write_atomic(j, text.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(r)
}

/// `rotorcms correlate MODEL --measured FILE`: table of measured vs paired model frequencies
/// (error %, type). MAC needs shapes on both sides mapped to common DOFs, which this command
/// does not do yet (the MAC column shows "-").
pub fn correlate_command(model_path: &Path, measured_path: &Path) -> anyhow::Result<String> {
    let def = read_part_toml(model_path)?;
    let meas = read_measurement(measured_path)?;
    let fmax = meas.modes.modes.iter().map(|m| m.frequency_hz).fold(0.0, f64::max);
    if fmax <= 0.0 {
        anyhow::bail!("{}: no measured modes", measured_path.display());
    }
    let mesh = generate(&def)?;
    let (rep, _) = run_modal(&mesh, &[], &ModalRequest { modes: None, fmax_hz: Some(1.3 * fmax) }, &|_| {})?;
    let model = collapse(&rep.modes);
    let t = targets(&meas.modes);
    let idx = pair(&t, &model).map_err(|m| anyhow::anyhow!("{}: {m}", measured_path.display()))?;
    let mut s = String::new();
    writeln!(s, "  measured [Hz]   model [Hz]   error %   type               MAC")?;
    let mut errs = Vec::new();
    for (t, &j) in t.iter().zip(&idx) {
        let m = &model[j];
        let e = 100.0 * (m.frequency_hz - t.frequency_hz) / t.frequency_hz;
        errs.push(e);
        let label = format!("{} #{}", t.kind.as_deref().unwrap_or(&m.kind), t.order);
        writeln!(s, "  {:>12.3}  {:>11.3}  {:>8.3}   {:<18} -", t.frequency_hz, m.frequency_hz, e, label)?;
    }
    writeln!(s, "RMS error {:.3} %, max {:.3} %; model mass {:.6} kg", rms(&errs), max_abs(&errs), rep.mass_kg)?;
    if let Some(mk) = meas.mass_kg {
        writeln!(s, "measured mass {mk:.6} kg ({:+.3} %)", 100.0 * (rep.mass_kg - mk) / mk)?;
    }
    Ok(s)
}
