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

/// Per mode at rest: the part or active connector with the largest strain energy (None for a
/// rigid-body mode). The same energies and rigid test as [`linear::rest_modes`], without its
/// nodal motion classification (which recovers every node of every part: seconds per variant).
pub fn strain_leaders(model: &SystemModel, sys: &linear::LinearSystem, basis: &linear::ModalBasis) -> Vec<Option<String>> {
    let fmax = basis.frequencies_hz.iter().cloned().fold(1.0, f64::max).max(1.0);
    let nm = basis.phi.ncols();
    // Strain energies of every mode at once: per part diag(Phi_b^T K_b Phi_b) by one dense
    // product per block (the same energies as a quadratic form per mode, to round-off).
    let mut per_body: Vec<(Vec<f64>, &str)> = Vec::new();
    for (p, b) in model.parts.iter().zip(&sys.blocks) {
        let ph = basis.phi.subrows(b.offset, b.k.nrows());
        let kp = &*b.k * ph;
        let e: Vec<f64> = (0..nm).map(|j| (0..ph.nrows()).map(|i| ph[(i, j)] * kp[(i, j)]).sum::<f64>()).collect();
        per_body.push((e, p.name.as_str()));
    }
    for c in model.connectors.iter().filter(|c| !sys.disabled.contains(&c.name)) {
        let ph = Mat::<f64>::from_fn(c.dofs.len(), nm, |i, j| basis.phi[(c.dofs[i], j)]);
        let kp = &c.k * &ph;
        let e: Vec<f64> = (0..nm).map(|j| (0..ph.nrows()).map(|i| ph[(i, j)] * kp[(i, j)]).sum::<f64>()).collect();
        per_body.push((e, c.name.as_str()));
    }
    (0..nm)
        .map(|j| {
            let f = basis.frequencies_hz[j];
            if f.abs() < 1e-3 * fmax && f.abs() < 1.0 {
                return None;
            }
            // First of the largest, in model order (deterministic on ties).
            let mut best: Option<(f64, &str)> = None;
            for (e, name) in &per_body {
                let x = e[j].max(0.0);
                if best.is_none_or(|b| x > b.0) {
                    best = Some((x, name));
                }
            }
            best.filter(|b| b.0 > 0.0).map(|b| b.1.to_string())
        })
        .collect()
}

/// CPU time (s) the calling thread has used so far (`/proc/thread-self/schedstat`, Linux);
/// NaN where unavailable. A variant runs on one thread, so differences of this clock are its
/// cost even when other processes share the cores (wall time then overstates it).
pub fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse::<f64>().ok()))
        .map(|ns| ns * 1e-9)
        .unwrap_or(f64::NAN)
}

/// What a variant computed besides its outputs: the Campbell diagram (for overlays).
pub struct Evaluated {
    /// Output values, study order.
    pub outputs: Vec<f64>,
    /// The Campbell diagram, when the study runs one.
    pub campbell: Option<linear::Campbell>,
    /// Seconds: load (superelements from the cache), assembly, modes at rest, linear
    /// analyses (Campbell, harmonic responses, FRFs, outputs), transient run-up.
    pub seconds: [f64; 5],
    /// The same stages in CPU time of the variant's thread ([`thread_cpu_seconds`]).
    pub cpu_seconds: [f64; 5],
}

/// Run the study's analyses on a loaded variant model and evaluate every output (NaN when a
/// quantity does not exist, e.g. no crossing in the speed grid).
pub fn evaluate(study: &Study, model: SystemModel, cache_dir: &std::path::Path) -> anyhow::Result<Evaluated> {
    let t0 = std::time::Instant::now();
    let c0 = thread_cpu_seconds();
    let c_asm = std::cell::Cell::new(f64::NAN);
    let opts = SystemOptions { cache_dir: cache_dir.to_path_buf(), ..Default::default() };
    let (sys, basis, [t_asm, t_modes]) = solve_loaded(&model, &opts, &|stage: &str| {
        if stage == "modes at rest" {
            c_asm.set(thread_cpu_seconds());
        }
    })?;
    let c1 = thread_cpu_seconds();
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
    let t_lin = t0.elapsed().as_secs_f64();
    let c_lin = thread_cpu_seconds();
    // Short transient linear run-up: per sensor that an output reads, the order peaks of its
    // signal (computed once per sensor).
    let mut transient: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
    let orders = crate::system::runup::orders_per_reference(model);
    if has("runup_transient") {
        let rt = &study.runup_transient;
        let ro = crate::system::runup::RunupOptions { from_rpm: rt.from_rpm, to_rpm: rt.to_rpm, duration_s: rt.duration_s, plots: false, ..Default::default() };
        let res = crate::system::runup::simulate(&solved, &ro)?;
        for (i, o) in study.outputs.iter().enumerate() {
            if let OutputKind::TransientPeakOrder { sensor, .. } = &o.kind {
                let si = model.sensors.iter().position(|s| &s.name == sensor).ok_or_else(|| {
                    let names: Vec<&str> = model.sensors.iter().map(|s| s.name.as_str()).collect();
                    InputError::Entity(format!("{}: no sensor '{sensor}' (the model has {names:?})", who(i, o)))
                })?;
                if !transient.iter().any(|t| t.0 == si) {
                    // Blocks of about 1/16 of the ramp (>= 64 samples): the default 0.3 s
                    // would span a large part of a short run-up's speed range.
                    let block = 2usize.pow(((rt.duration_s / 16.0 / res.dt_out).max(64.0)).log2().round() as u32);
                    let (_, peaks) = crate::system::runup::order_peaks_block(&res.sensors[si], res.dt_out, &res.rpm_ref, &orders, block)?;
                    transient.push((si, peaks));
                }
            }
        }
    }
    let t_tr = t0.elapsed().as_secs_f64() - t_lin;
    let c_tr = thread_cpu_seconds();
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
            OutputKind::TransientPeakOrder { sensor, order, rpm } => {
                let k = orders.iter().position(|(l, _)| l == order).ok_or_else(|| {
                    let known: Vec<&str> = orders.iter().map(|(l, _)| l.as_str()).collect();
                    InputError::Entity(format!("{}: order '{order}' is not an order of the model (it has {known:?})", who(i, o)))
                })?;
                let si = model.sensors.iter().position(|s| &s.name == sensor).unwrap_or(usize::MAX);
                let peaks = &transient.iter().find(|t| t.0 == si).ok_or_else(|| anyhow::anyhow!("{}: no runup_transient analysis", who(i, o)))?.1;
                if *rpm { peaks[k].1 } else { peaks[k].0 }
            }
        };
        out.push(v);
    }
    let t_out = t0.elapsed().as_secs_f64() - t_lin - t_tr;
    let c_out = thread_cpu_seconds() - c_tr;
    let cpu_seconds = [f64::NAN, c_asm.get() - c0, c1 - c_asm.get(), c_lin - c1 + c_out, c_tr - c_lin];
    Ok(Evaluated { outputs: out, campbell, seconds: [0.0, t_asm, t_modes, t_lin - t1 + t_out, t_tr], cpu_seconds })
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
