//! Fitting a set of candidate effects with the updating engine's bounded Levenberg-Marquardt
//! (`updating::lm`): residuals are the measured-vs-model frequency errors, corrected for the
//! model's discretization error and divided by their noise, plus the mass residual when a mass
//! is measured. Local effects get a screening scan over their position first (the frequency
//! response to a position has several minima), and LM starts from the best two positions.

use super::effects::{EffectKind, ParamSpec, PartContext};
use super::gap::{Evaluation, evaluate_modes, pair_with};
use crate::updating::lm;
use crate::updating::pairing::Target;
use rayon::prelude::*;
use super::surrogate::Surrogate;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The fixed data of a diagnosis: targets, corrections and noise.
pub struct Problem<'a> {
    /// Nominal part.
    pub ctx: &'a PartContext,
    /// Measured modes as pairing targets.
    pub targets: Vec<Target>,
    /// Per target: refined / coarse nominal frequency (multiplies the model frequency).
    pub correction: Vec<f64>,
    /// Per target: relative standard deviation (noise and remaining discretization error).
    pub sigma: Vec<f64>,
    /// Measured mass (kg), relative sigma and the refined / coarse mass ratio.
    pub mass: Option<(f64, f64, f64)>,
    /// Model modes are computed up to this frequency (Hz) for the nominal model.
    pub fmax_hz: f64,
    /// Elastic modes solved per evaluation of a changed model (the nominal's count below
    /// `fmax_hz` plus a margin).
    pub n_modes: usize,
    /// Exact (full FE) model evaluations done.
    pub evaluations: AtomicUsize,
    /// The reduced-basis surrogate the fits run on (None: every evaluation is exact).
    pub surrogate: Option<&'a Surrogate>,
    /// Per target: exact / surrogate frequency at the last corrected point (multiplies the
    /// surrogate's paired frequency; 1 before any correction).
    pub offset: Mutex<Vec<f64>>,
    /// Surrogate evaluations done.
    pub surrogate_evaluations: AtomicUsize,
}

/// The result of one fit.
#[derive(Debug, Clone)]
pub struct Fit {
    /// Effects fitted.
    pub effects: Vec<EffectKind>,
    /// Their values (per effect, per parameter).
    pub values: Vec<Vec<f64>>,
    /// Standard deviations (same layout), None when not estimable.
    pub std: Vec<Vec<Option<f64>>>,
    /// Chi-square of the normalized residuals over the active rows.
    pub chi2: f64,
    /// Corrected frequency errors per target, percent.
    pub errors_pct: Vec<f64>,
    /// Model mass after the fit (kg, coarse mesh).
    pub mass_kg: f64,
    /// Parameters fitted.
    pub k: usize,
}

impl<'a> Problem<'a> {
    /// A problem with the given data, its counters at zero and no surrogate correction yet.
    #[allow(clippy::too_many_arguments)]
    pub fn new(ctx: &'a PartContext, targets: Vec<Target>, correction: Vec<f64>, sigma: Vec<f64>, mass: Option<(f64, f64, f64)>, fmax_hz: f64, n_modes: usize, surrogate: Option<&'a Surrogate>) -> Self {
        let nt = targets.len();
        Problem { ctx, targets, correction, sigma, mass, fmax_hz, n_modes, evaluations: 0.into(), surrogate, offset: Mutex::new(vec![1.0; nt]), surrogate_evaluations: 0.into() }
    }

    /// Normalized residuals of an evaluation over the rows in `active` (None = all), and the
    /// corrected frequency errors (percent) of all targets.
    pub fn residuals(&self, e: &Evaluation, active: Option<&[bool]>) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
        let idx = pair_with(&self.targets, e)?;
        let off = if e.surrogate { self.offset.lock().map(|o| o.clone()).unwrap_or_else(|_| vec![1.0; self.targets.len()]) } else { vec![1.0; self.targets.len()] };
        let mut r = Vec::new();
        let mut err = Vec::new();
        for (i, (t, &j)) in self.targets.iter().zip(&idx).enumerate() {
            let rel = (self.correction[i] * off[i] * e.modes[j].frequency_hz - t.frequency_hz) / t.frequency_hz;
            err.push(100.0 * rel);
            if active.is_none_or(|a| a[i]) {
                r.push(rel / self.sigma[i]);
            }
        }
        if let Some((m, s, c)) = self.mass {
            r.push((c * e.mass_kg - m) / m / s);
        }
        Ok((r, err))
    }

    /// Evaluate the part with effects at values: on the surrogate when there is one that
    /// supports the effects, else exactly.
    pub fn eval(&self, effects: &[EffectKind], values: &[Vec<f64>]) -> anyhow::Result<Evaluation> {
        if let Some(s) = self.surrogate
            && s.supports(effects)
        {
            self.surrogate_evaluations.fetch_add(1, Ordering::Relaxed);
            return s.eval(effects, values);
        }
        self.eval_exact(effects, values)
    }

    /// Evaluate the part with effects at values on the full FE model.
    pub fn eval_exact(&self, effects: &[EffectKind], values: &[Vec<f64>]) -> anyhow::Result<Evaluation> {
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        let mesh = self.ctx.build(effects, values)?;
        evaluate_modes(&mesh, self.n_modes)
    }
}

fn chi2(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

struct Layout {
    specs: Vec<ParamSpec>,
    counts: Vec<usize>,
}

impl Layout {
    fn new(ctx: &PartContext, effects: &[EffectKind]) -> Self {
        let mut specs = Vec::new();
        let mut counts = Vec::new();
        for &e in effects {
            let p = ctx.params(e);
            counts.push(p.len());
            specs.extend(p);
        }
        Layout { specs, counts }
    }
    fn split(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        let mut k = 0;
        for &c in &self.counts {
            out.push(x[k..k + c].to_vec());
            k += c;
        }
        out
    }
    fn to_x(&self, z: &[f64], x0: &[f64]) -> Vec<f64> {
        z.iter().zip(&self.specs).zip(x0).map(|((&z, s), &x0)| if s.log { x0 * z.exp() } else { x0 + z * s.scale }).collect()
    }
    fn to_z(&self, x: &[f64], x0: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.specs).zip(x0).map(|((&x, s), &x0)| if s.log { (x / x0).ln() } else { (x - x0) / s.scale }).collect()
    }
}

/// Options of a fit.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// LM iterations.
    pub max_iterations: usize,
    /// Screening positions for a local effect.
    pub scan_points: usize,
    /// A start whose fit reaches this chi-square ends the search over further starts.
    pub good_enough_chi2: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { max_iterations: 8, scan_points: 9, good_enough_chi2: 0.0 }
    }
}

/// Fit `effects` (optionally from `start` values) on the rows in `active`.
pub fn fit(p: &Problem, effects: &[EffectKind], start: Option<&[Vec<f64>]>, active: Option<&[bool]>, opts: &FitOptions) -> anyhow::Result<Fit> {
    let layout = Layout::new(p.ctx, effects);
    let mut starts: Vec<Vec<f64>> = Vec::new();
    match start {
        Some(s) => starts.push(s.concat()),
        None => {
            let base: Vec<f64> = layout.specs.iter().map(|s| s.x0).collect();
            // Local effects: scan the position with the size at its start value, pick the best two.
            match effects.iter().position(|e| e.is_local()) {
                Some(li) if opts.scan_points > 1 => {
                    let off: usize = layout.counts[..li].iter().sum();
                    let (size_i, pos_i) = (off, off + 1);
                    let spec = &layout.specs[pos_i];
                    let n = opts.scan_points;
                    let positions: Vec<f64> = (0..n).map(|k| spec.lo + (spec.hi - spec.lo) * (k as f64 + 0.5) / n as f64).collect();
                    let scores: Vec<(f64, f64)> = positions
                        .par_iter()
                        .map(|&zpos| {
                            let mut x = base.clone();
                            x[pos_i] = zpos;
                            let s = p.eval(effects, &layout.split(&x)).and_then(|e| p.residuals(&e, active)).map(|(r, _)| chi2(&r)).unwrap_or(f64::INFINITY);
                            (zpos, s)
                        })
                        .collect();
                    let mut order: Vec<usize> = (0..n).collect();
                    order.sort_by(|&a, &b| scores[a].1.total_cmp(&scores[b].1));
                    let mut picked: Vec<usize> = Vec::new();
                    for &k in &order {
                        if picked.len() >= 2 {
                            break;
                        }
                        if picked.iter().all(|&q: &usize| q.abs_diff(k) > 1) {
                            picked.push(k);
                        }
                    }
                    for k in picked {
                        let mut x = base.clone();
                        x[pos_i] = scores[k].0;
                        let _ = size_i;
                        starts.push(x);
                    }
                }
                _ => starts.push(base),
            }
        }
    }
    let mut best: Option<Fit> = None;
    let mut last_err = None;
    for x0 in starts {
        match fit_from(p, effects, &layout, &x0, active, opts) {
            Ok(f) => {
                let done = f.chi2 <= opts.good_enough_chi2;
                if best.as_ref().is_none_or(|b| f.chi2 < b.chi2) {
                    best = Some(f);
                }
                if done {
                    break;
                }
            }
            Err(e) => last_err = Some(e),
        }
    }
    best.ok_or_else(|| last_err.unwrap_or_else(|| anyhow::anyhow!("no start point")))
}

fn fit_from(p: &Problem, effects: &[EffectKind], layout: &Layout, x0: &[f64], active: Option<&[bool]>, opts: &FitOptions) -> anyhow::Result<Fit> {
    let x_nom: Vec<f64> = layout.specs.iter().map(|s| s.x0).collect();
    let lo: Vec<f64> = layout.specs.iter().map(|s| s.lo).collect();
    let hi: Vec<f64> = layout.specs.iter().map(|s| s.hi).collect();
    let zl = layout.to_z(&lo, &x_nom);
    let zu = layout.to_z(&hi, &x_nom);
    let z0: Vec<f64> = layout.to_z(x0, &x_nom).iter().zip(zl.iter().zip(&zu)).map(|(&z, (&a, &b))| z.clamp(a, b)).collect();
    let f = |z: &[f64]| -> anyhow::Result<Vec<f64>> {
        let x = layout.to_x(z, &x_nom);
        let e = p.eval(effects, &layout.split(&x))?;
        Ok(p.residuals(&e, active)?.0)
    };
    let r0 = f(&z0)?;
    let h = 1e-3;
    let jac = |z: &[f64], r: &[f64]| -> anyhow::Result<Vec<Vec<f64>>> {
        let cols: Vec<anyhow::Result<Vec<f64>>> = (0..z.len())
            .into_par_iter()
            .map(|j| {
                let mut step = h;
                if z[j] + step > zu[j] {
                    step = -h;
                }
                let mut zp = z.to_vec();
                zp[j] += step;
                let rp = f(&zp)?;
                Ok(rp.iter().zip(r).map(|(a, b)| (a - b) / step).collect())
            })
            .collect();
        let cols: Vec<Vec<f64>> = cols.into_iter().collect::<anyhow::Result<_>>()?;
        Ok((0..r.len()).map(|i| cols.iter().map(|c| c[i]).collect()).collect())
    };
    let out = lm::minimize(
        &z0,
        &r0,
        &zl,
        &zu,
        &lm::LmOptions { max_iterations: opts.max_iterations, cost_tolerance: 1e-4, step_tolerance: 1e-4, residual_tolerance: 0.0, broyden: false },
        f,
        jac,
        |_, _, _, _, _| {},
    )?;
    let x = layout.to_x(&out.z, &x_nom);
    let jf = match out.jacobian_at_final {
        Some(j) => j,
        None => jac(&out.z, &out.r)?,
    };
    // Residuals are already divided by their sigma: the covariance is (J^T J)^-1, inflated by the
    // residual variance only when the fit is worse than the stated noise (model-form error).
    let ident = lm::identifiability(&jf, &out.r, 0.95);
    let dof = (out.r.len() as f64 - x.len() as f64).max(1.0);
    let s2 = (chi2(&out.r) / dof).max(1e-300);
    let std: Vec<Option<f64>> = ident
        .std_z
        .iter()
        .zip(&layout.specs)
        .zip(&x)
        .map(|((s, spec), &xv)| s.map(|s| s * (s2.max(1.0) / s2).sqrt() * if spec.log { xv } else { spec.scale }))
        .collect();
    let e = p.eval(effects, &layout.split(&x))?;
    let (_, errors_pct) = p.residuals(&e, None)?;
    Ok(Fit {
        effects: effects.to_vec(),
        values: layout.split(&x),
        std: layout.split(&std.iter().map(|s| s.unwrap_or(f64::NAN)).collect::<Vec<_>>())
            .into_iter()
            .map(|v| v.into_iter().map(|s| s.is_finite().then_some(s)).collect())
            .collect(),
        chi2: chi2(&out.r),
        errors_pct,
        mass_kg: e.mass_kg,
        k: x.len(),
    })
}

/// Corrected-surrogate iterations at most (each one exact evaluation).
pub const MAX_CORRECTIONS: usize = 8;

/// Fit `effects` on the problem's surrogate and polish with exact evaluations: fit on the
/// surrogate, evaluate the fitted point exactly, offset the surrogate by exact / surrogate per
/// paired mode at that point, refit from there, until the exact chi-square stops improving
/// (by less than 1 % or 0.05). The returned chi-square, errors and mass are the exact model's
/// at the best exactly evaluated point; the uncertainties come from the (corrected)
/// surrogate's Jacobian. Without a surrogate (or one that does not support an effect of the
/// set) this is [`fit`] on the exact model.
pub fn fit_corrected(p: &Problem, effects: &[EffectKind], start: Option<&[Vec<f64>]>, active: Option<&[bool]>, opts: &FitOptions) -> anyhow::Result<Fit> {
    let Some(s) = p.surrogate.filter(|s| s.supports(effects)) else {
        return fit(p, effects, start, active, opts);
    };
    let set_offset = |o: Vec<f64>| {
        if let Ok(mut g) = p.offset.lock() {
            *g = o;
        }
    };
    set_offset(vec![1.0; p.targets.len()]);
    // Surrogate evaluations are cheap: a finer position scan, both starts, more LM iterations.
    let sopts = FitOptions { max_iterations: 2 * opts.max_iterations.max(1), scan_points: 3 * opts.scan_points, good_enough_chi2: 0.0 };
    let mut f = fit(p, effects, start, active, &sopts)?;
    let mut best: Option<Fit> = None;
    for _ in 0..MAX_CORRECTIONS {
        let ex = match p.eval_exact(&f.effects, &f.values) {
            Ok(e) => e,
            Err(e) if best.is_some() => {
                let _ = e;
                break;
            }
            Err(e) => return Err(e),
        };
        let (r, err_all) = match (p.residuals(&ex, active), p.residuals(&ex, None)) {
            (Ok((r, _)), Ok((_, e))) => (r, e),
            (Err(e), _) | (_, Err(e)) => {
                if best.is_some() {
                    break;
                }
                return Err(e);
            }
        };
        let c = chi2(&r);
        let prev = best.as_ref().map(|b| b.chi2);
        if std::env::var_os("ROTORCMS_DIAG_VERBOSE").is_some() {
            eprintln!("diagnose:   {:?} at {:?}: surrogate chi2 {:.3}, exact {:.3}", effects, f.values, f.chi2, c);
        }
        if prev.is_none_or(|b| c < b) {
            best = Some(Fit { chi2: c, errors_pct: err_all, mass_kg: ex.mass_kg, ..f.clone() });
        }
        if let Some(b) = prev
            && c > b - (0.01 * b).max(0.05)
        {
            break;
        }
        // Offset the surrogate to the exact model at this point and refit from it.
        p.surrogate_evaluations.fetch_add(1, Ordering::Relaxed);
        let se = s.eval(&f.effects, &f.values)?;
        let (Ok(ie), Ok(is)) = (pair_with(&p.targets, &ex), pair_with(&p.targets, &se)) else { break };
        set_offset(ie.iter().zip(&is).map(|(&a, &b)| ex.modes[a].frequency_hz / se.modes[b].frequency_hz).collect());
        let values = f.values.clone();
        match fit(p, effects, Some(&values), active, &sopts) {
            // The corrected surrogate does not move: the exact value there is known already.
            Ok(g) if g.values == values => break,
            Ok(g) => f = g,
            Err(_) => break,
        }
    }
    set_offset(vec![1.0; p.targets.len()]);
    best.ok_or_else(|| anyhow::anyhow!("no exact evaluation of the fit"))
}
