//! The outputs of one variant, from its solved model.

use super::spec::{Output, OutputKind, Study};
use crate::system::commands::{Solved, SystemOptions, solve_loaded};
use crate::system::linear::{self, Whirl};
use crate::system::model::SystemModel;
use crate::error::InputError;
use faer::Mat;

/// Margin (rpm) of a critical speed `c` to the range `[lo, hi]`: distance outside, minus the
/// distance to the nearer end inside.
pub fn margin(c: f64, lo: f64, hi: f64) -> f64 {
    if c < lo {
        lo - c
    } else if c > hi {
        c - hi
    } else {
        -(c - lo).min(hi - c)
    }
}

fn who(i: usize, o: &Output) -> String {
    format!("output {} ('{}')", i + 1, o.name)
}

/// `v^T X v` of a dense block.
fn quad(x: &Mat<f64>, v: &[f64]) -> f64 {
    let mut s = 0.0;
    for (j, &vj) in v.iter().enumerate() {
        if vj == 0.0 {
            continue;
        }
        let mut t = 0.0;
        for (i, &vi) in v.iter().enumerate() {
            t += x[(i, j)] * vi;
        }
        s += t * vj;
    }
    s
}

/// Per mode at rest: the part or active connector with the largest strain energy (None for a
/// rigid-body mode). The same energies and rigid test as [`linear::rest_modes`], without its
/// nodal motion classification (which recovers every node of every part: seconds per variant).
pub fn strain_leaders(model: &SystemModel, sys: &linear::LinearSystem, basis: &linear::ModalBasis) -> Vec<Option<String>> {
    let fmax = basis.frequencies_hz.iter().cloned().fold(1.0, f64::max).max(1.0);
    (0..basis.phi.ncols())
        .map(|j| {
            let f = basis.frequencies_hz[j];
            if f.abs() < 1e-3 * fmax && f.abs() < 1.0 {
                return None;
            }
            let v: Vec<f64> = (0..sys.n).map(|i| basis.phi[(i, j)]).collect();
            let mut energies: Vec<(f64, &str)> = Vec::new();
            for (p, b) in model.parts.iter().zip(&sys.blocks) {
                energies.push((quad(&b.k, &v[b.offset..b.offset + b.k.nrows()]).max(0.0), p.name.as_str()));
            }
            for c in model.connectors.iter().filter(|c| !sys.disabled.contains(&c.name)) {
                let vl: Vec<f64> = c.dofs.iter().map(|&d| v[d]).collect();
                energies.push((quad(&c.k, &vl).max(0.0), c.name.as_str()));
            }
            // First of the largest, in model order (deterministic on ties).
            let mut best: Option<(f64, &str)> = None;
            for e in energies {
                if best.is_none_or(|b| e.0 > b.0) {
                    best = Some(e);
                }
            }
            best.filter(|b| b.0 > 0.0).map(|b| b.1.to_string())
        })
        .collect()
}

/// What a variant computed besides its outputs: the Campbell diagram (for overlays).
pub struct Evaluated {
    /// Output values, study order.
    pub outputs: Vec<f64>,
    /// The Campbell diagram, when the study runs one.
    pub campbell: Option<linear::Campbell>,
    /// Seconds: load (superelements from the cache), assembly, modes at rest, analyses.
    pub seconds: [f64; 4],
}

/// Run the study's analyses on a loaded variant model and evaluate every output (NaN when a
/// quantity does not exist, e.g. no crossing in the speed grid).
pub fn evaluate(study: &Study, model: SystemModel, cache_dir: &std::path::Path) -> anyhow::Result<Evaluated> {
    let t0 = std::time::Instant::now();
    let opts = SystemOptions { cache_dir: cache_dir.to_path_buf(), ..Default::default() };
    let (sys, basis, [t_asm, t_modes]) = solve_loaded(&model, &opts, &|_| {})?;
    let t1 = t0.elapsed().as_secs_f64();
    let solved = Solved { model, sys, basis, timing_s: [0.0; 3] };
    let (model, sys, basis) = (&solved.model, &solved.sys, &solved.basis);
    let has = |a: &str| study.analyses.iter().any(|x| x == a);
    let leaders = if has("modes") { Some(strain_leaders(model, sys, basis)) } else { None };
    let speeds: Vec<f64> = {
        let (a, b, n) = study.campbell_speeds.unwrap_or((0.0, 1.1 * model.spec.operating.speed_range_rpm[1], 100));
        (0..n).map(|i| a + (b - a) * i as f64 / (n - 1) as f64).collect()
    };
    let campbell = if has("campbell") { Some(linear::campbell(model, basis, &speeds, None, model.spec.analysis.f_max_hz)?) } else { None };
    // Steady-state order responses over the speed grid: per speed, per load, per sensor.
    let harmonic = if has("runup") {
        let (loads, _) = crate::system::runup::rotating_loads(&solved, true, true)?;
        let mut h = Vec::with_capacity(speeds.len());
        for &rpm in &speeds {
            let om = rpm * std::f64::consts::TAU / 60.0;
            h.push(crate::system::runup::harmonic_response(&solved, &loads, om)?);
        }
        Some((loads, h))
    } else {
        None
    };
    let mut out = Vec::with_capacity(study.outputs.len());
    for (i, o) in study.outputs.iter().enumerate() {
        let v = match &o.kind {
            OutputKind::FirstCriticalRpm { order, in_range } => {
                let c = campbell.as_ref().ok_or_else(|| anyhow::anyhow!("{}: no Campbell analysis", who(i, o)))?;
                first_critical(c, order, *in_range).map_err(|m| InputError::Entity(format!("{}: {m}", who(i, o))))?
            }
            OutputKind::MarginToRange { order } => {
                let c = campbell.as_ref().ok_or_else(|| anyhow::anyhow!("{}: no Campbell analysis", who(i, o)))?;
                let k = first_critical(c, order, false).map_err(|m| InputError::Entity(format!("{}: {m}", who(i, o))))?;
                margin(k, c.speed_range_rpm[0], c.speed_range_rpm[1])
            }
            OutputKind::ModeHz { body } => {
                let ls = leaders.as_ref().ok_or_else(|| anyhow::anyhow!("{}: no modes analysis", who(i, o)))?;
                let known = model.parts.iter().any(|p| &p.name == body) || model.connectors.iter().any(|c| &c.name == body && !sys.disabled.contains(&c.name));
                if !known {
                    let parts: Vec<&str> = model.parts.iter().map(|p| p.name.as_str()).collect();
                    let cons: Vec<&str> = model.connectors.iter().filter(|c| !sys.disabled.contains(&c.name)).map(|c| c.name.as_str()).collect();
                    return Err(InputError::Entity(format!("{}: part '{body}' is neither a part {parts:?} nor an active connector {cons:?}", who(i, o))).into());
                }
                ls.iter().position(|l| l.as_deref() == Some(body.as_str())).map(|j| basis.frequencies_hz[j]).unwrap_or(f64::NAN)
            }
            OutputKind::PeakFrf { input, output, band_hz, points, rpm } => {
                let [lo, hi] = *band_hz;
                let freqs: Vec<f64> = (0..*points).map(|k| lo + (hi - lo) * k as f64 / (*points - 1) as f64).collect();
                let omega = rpm * std::f64::consts::TAU / 60.0 / model.rotor_speed(model.reference, 1.0).max(1e-300);
                let h = linear::frf(model, basis, input, output, &freqs, omega, linear::FrfKind::Receptance).map_err(|e| InputError::Entity(format!("{}: {e}", who(i, o))))?;
                h.iter().map(|z| z.norm()).filter(|x| x.is_finite()).fold(f64::NAN, f64::max)
            }
            OutputKind::PeakOrder { sensor, order, rpm } => {
                let (loads, h) = harmonic.as_ref().ok_or_else(|| anyhow::anyhow!("{}: no runup analysis", who(i, o)))?;
                let si = model.sensors.iter().position(|s| &s.name == sensor).ok_or_else(|| {
                    let names: Vec<&str> = model.sensors.iter().map(|s| s.name.as_str()).collect();
                    InputError::Entity(format!("{}: no sensor '{sensor}' (the model has {names:?})", who(i, o)))
                })?;
                let orders = crate::system::runup::orders_per_reference(model);
                let k = orders.iter().find(|(l, _)| l == order).map(|x| x.1).ok_or_else(|| {
                    let known: Vec<&str> = orders.iter().map(|(l, _)| l.as_str()).collect();
                    InputError::Entity(format!("{}: order '{order}' is not an order of the model (it has {known:?})", who(i, o)))
                })?;
                // Loads turning at this order add coherently (same rotor angle).
                let of: Vec<usize> = (0..loads.len()).filter(|&l| (loads[l].ratio.abs() - k.abs()).abs() <= 1e-9 * k.abs().max(1.0)).collect();
                let mut best = (f64::NAN, f64::NAN);
                for (si_speed, per_load) in h.iter().enumerate() {
                    let z: faer::c64 = of.iter().map(|&l| per_load[l][si]).sum();
                    let a = z.norm();
                    if a.is_finite() && !(a <= best.0) {
                        best = (a, speeds[si_speed]);
                    }
                }
                if *rpm { best.1 } else { best.0 }
            }
        };
        out.push(v);
    }
    Ok(Evaluated { outputs: out, campbell, seconds: [0.0, t_asm, t_modes, t0.elapsed().as_secs_f64() - t1] })
}

/// Lowest forward-whirl crossing of `order` (optionally inside the operating range); NaN if
/// there is none, an error if the order does not exist.
pub fn first_critical(c: &linear::Campbell, order: &str, in_range: bool) -> Result<f64, String> {
    if !c.orders.iter().any(|(l, _)| l == order) {
        let known: Vec<&str> = c.orders.iter().map(|(l, _)| l.as_str()).collect();
        return Err(format!("order '{order}' is not an order of the model (it has {known:?})"));
    }
    Ok(c
        .critical_speeds
        .iter()
        .filter(|k| k.order == order && k.whirl == Whirl::Forward && (!in_range || k.in_speed_range))
        .map(|k| k.rpm)
        .fold(f64::NAN, f64::min))
}
