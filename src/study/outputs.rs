//! The outputs of one variant, from its solved model.

use super::spec::{Output, OutputKind, Study};
use crate::system::commands::{SystemOptions, solve_loaded};
use crate::system::linear::{self, Whirl};
use crate::system::model::SystemModel;
use crate::error::InputError;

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

/// Run the study's analyses on a loaded variant model and evaluate every output (NaN when a
/// quantity does not exist, e.g. no crossing in the speed grid).
pub fn evaluate(study: &Study, model: &SystemModel, cache_dir: &std::path::Path) -> anyhow::Result<Vec<f64>> {
    let opts = SystemOptions { cache_dir: cache_dir.to_path_buf(), ..Default::default() };
    let (sys, basis, _) = solve_loaded(model, &opts, &|_| {})?;
    let has = |a: &str| study.analyses.iter().any(|x| x == a);
    let modes = if has("modes") { Some(linear::rest_modes(model, &sys, &basis)?) } else { None };
    let campbell = if has("campbell") {
        let (a, b, n) = study.campbell_speeds.unwrap_or((0.0, 1.1 * model.spec.operating.speed_range_rpm[1], 100));
        let speeds: Vec<f64> = (0..n).map(|i| a + (b - a) * i as f64 / (n - 1) as f64).collect();
        Some(linear::campbell(model, &basis, &speeds, None, model.spec.analysis.f_max_hz)?)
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
                let ms = modes.as_ref().ok_or_else(|| anyhow::anyhow!("{}: no modes analysis", who(i, o)))?;
                let known = model.parts.iter().any(|p| &p.name == body) || model.connectors.iter().any(|c| &c.name == body && !sys.disabled.contains(&c.name));
                if !known {
                    let parts: Vec<&str> = model.parts.iter().map(|p| p.name.as_str()).collect();
                    let cons: Vec<&str> = model.connectors.iter().filter(|c| !sys.disabled.contains(&c.name)).map(|c| c.name.as_str()).collect();
                    return Err(InputError::Entity(format!("{}: part '{body}' is neither a part {parts:?} nor an active connector {cons:?}", who(i, o))).into());
                }
                ms.iter().filter(|m| m.kind != "rigid").find(|m| m.strain_energy.first().map(|s| &s.0 == body).unwrap_or(false)).map(|m| m.frequency_hz).unwrap_or(f64::NAN)
            }
            OutputKind::PeakFrf { input, output, band_hz, points, rpm } => {
                let [lo, hi] = *band_hz;
                let freqs: Vec<f64> = (0..*points).map(|k| lo + (hi - lo) * k as f64 / (*points - 1) as f64).collect();
                let omega = rpm * std::f64::consts::TAU / 60.0 / model.rotor_speed(model.reference, 1.0).max(1e-300);
                let h = linear::frf(model, &basis, input, output, &freqs, omega, linear::FrfKind::Receptance).map_err(|e| InputError::Entity(format!("{}: {e}", who(i, o))))?;
                h.iter().map(|z| z.norm()).filter(|x| x.is_finite()).fold(f64::NAN, f64::max)
            }
        };
        out.push(v);
    }
    Ok(out)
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
