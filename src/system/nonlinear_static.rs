//! Static virtual experiments on the nonlinear system model (`rotorcms static`): a force
//! ramped at a sensor point along its direction, optionally with attachments held to ground
//! (the chuck in a vice), solved by Newton on the reduced nonlinear model of
//! [`super::nonlinear`] at rest: K0 z + sum_c L_c^T f_c(L_c z) = row F. The load-deflection
//! curve and its tangent stiffness are written as static.json and static.png.

use super::commands::Solved;
use super::nonlinear::{NonlinearOptions, NonlinearProblem};
use super::runup::RunupOptions;
use crate::dynamics::DynamicProblem;
use crate::error::InputError;
use faer::Mat;
use serde::Serialize;
use std::path::Path;

/// Settings of a static force ramp.
#[derive(Debug, Clone)]
pub struct StaticOptions {
    /// Sensor whose point and direction take the force (and whose reading is the deflection).
    pub at: String,
    /// Largest force (N).
    pub force_n: f64,
    /// Load steps.
    pub steps: usize,
    /// Attachments held to ground.
    pub hold: Vec<String>,
    /// Connectors evaluated nonlinearly besides those marked in the file.
    pub nonlinear_connectors: Vec<String>,
    /// Write static.png.
    pub plots: bool,
}

/// The load-deflection curve.
#[derive(Debug, Clone, Serialize)]
pub struct StaticCurve {
    /// Sensor loaded and read.
    pub sensor: String,
    /// Held attachments.
    pub hold: Vec<String>,
    /// Force per load step (N), starting at 0.
    pub force_n: Vec<f64>,
    /// Reading of the sensor (m).
    pub deflection_m: Vec<f64>,
    /// Tangent stiffness dF/du between consecutive steps (N/m).
    pub stiffness_n_per_m: Vec<f64>,
    /// Newton iterations per step.
    pub iterations: Vec<usize>,
    /// Per load step (from the first), the pair states of every nonlinear contact set
    /// (`chuck_contact`): which seats are closed, which pairs slip.
    pub contacts: Vec<Vec<super::nonlinear::ContactState>>,
    /// Readings of every sensor at the last step (m).
    pub all_sensors_at_max: Vec<(String, f64)>,
    /// Files written.
    pub files: Vec<String>,
}

/// Run the ramp and write `out/static.json` (and static.png).
pub fn run_static(solved: &mut Solved, o: &StaticOptions, out: &Path) -> anyhow::Result<StaticCurve> {
    let file = solved.model.file.clone();
    if !(o.force_n.is_finite() && o.force_n != 0.0) || o.steps == 0 || o.steps > 100_000 {
        return Err(InputError::Entity(format!("static: --force {} N must be finite and non-zero, --steps {} in 1..=100000", o.force_n, o.steps)).into());
    }
    let si = solved.model.sensors.iter().position(|s| s.name == o.at).ok_or_else(|| InputError::in_file(&file, format!("static: '{}' is not a sensor of the model", o.at)))?;
    let no = NonlinearOptions {
        runup: RunupOptions { from_rpm: Some(0.0), to_rpm: Some(0.0), duration_s: 0.0, hold_s: 1.0, imbalance: false, tumble: false, plots: false, ..Default::default() },
        nonlinear_connectors: o.nonlinear_connectors.clone(),
        prescribed_speed: true,
        holds: o.hold.clone(),
        ..Default::default()
    };
    let mut prob = NonlinearProblem::build(solved, &no)?;
    let model = &solved.model;
    let m = prob.modes();
    let row = prob.sensor_row(model, si);
    let rows: Vec<Vec<f64>> = (0..model.sensors.len()).map(|i| prob.sensor_row(model, i)).collect();
    let zeros = vec![0.0; m];
    let mut z = vec![0.0; m];
    let mut r = vec![0.0; m];
    let (mut k, mut c, mut mm) = (Mat::<f64>::zeros(m, m), Mat::<f64>::zeros(m, m), Mat::<f64>::zeros(m, m));
    let read = |z: &[f64]| row.iter().zip(z).map(|(a, b)| a * b).sum::<f64>();
    let mut curve = StaticCurve { sensor: o.at.clone(), hold: o.hold.clone(), force_n: vec![0.0], deflection_m: vec![0.0], stiffness_n_per_m: Vec::new(), iterations: vec![0], contacts: Vec::new(), all_sensors_at_max: Vec::new(), files: Vec::new() };
    for step in 1..=o.steps {
        let f = o.force_n * step as f64 / o.steps as f64;
        let mut it = 0;
        loop {
            prob.residual(0.0, &z, &zeros, &zeros, &mut r);
            for j in 0..m {
                r[j] -= row[j] * f;
            }
            // Converged on the residual (relative to the applied load) or on the increment.
            let rn = r.iter().fold(0.0f64, |x, v| x.max(v.abs()));
            let fscale = row.iter().fold(0.0f64, |x, v| x.max((v * f).abs()));
            if it > 0 && rn <= 1e-10 * fscale {
                break;
            }
            k.fill(0.0);
            c.fill(0.0);
            mm.fill(0.0);
            prob.tangent(0.0, &z, &zeros, &zeros, k.as_mut(), c.as_mut(), mm.as_mut());
            let rhs = Mat::<f64>::from_fn(m, 1, |i, _| -r[i]);
            let dz = faer::linalg::solvers::Solve::solve(&k.partial_piv_lu(), rhs.as_ref());
            let mut dn = 0.0f64;
            let mut zn = 0.0f64;
            for j in 0..m {
                z[j] += dz[(j, 0)];
                dn = dn.max(dz[(j, 0)].abs());
                zn = zn.max(z[j].abs());
            }
            it += 1;
            if !dn.is_finite() {
                anyhow::bail!("static: singular tangent at load step {step} ({f} N): {}", prob.diagnose(&r));
            }
            if dn <= 1e-10 * zn.max(1e-12) {
                break;
            }
            if it >= 60 {
                anyhow::bail!("static: Newton did not converge at load step {step} ({f} N) in 60 iterations; worst residual {}", prob.diagnose(&r));
            }
        }
        prob.residual(0.0, &z, &zeros, &zeros, &mut r);
        curve.contacts.push(prob.contact_states());
        prob.commit(0.0, &z, &zeros, &zeros);
        let u = read(&z);
        let (f0, u0) = (curve.force_n[step - 1], curve.deflection_m[step - 1]);
        curve.stiffness_n_per_m.push(if u != u0 { (f - f0) / (u - u0) } else { f64::INFINITY });
        curve.force_n.push(f);
        curve.deflection_m.push(u);
        curve.iterations.push(it);
    }
    curve.all_sensors_at_max = model.sensors.iter().zip(&rows).map(|(s, rw)| (s.name.clone(), rw.iter().zip(&z).map(|(a, b)| a * b).sum())).collect();
    std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("cannot create output directory '{}': {e}", out.display()))?;
    if o.plots {
        let p = out.join("static.png");
        plot_curve(&curve, &format!("{}: load-deflection at {}{}", model.name, o.at, if o.hold.is_empty() { String::new() } else { format!(", holding {}", o.hold.join(", ")) }), &p)?;
        curve.files.push(p.display().to_string());
    }
    let p = out.join("static.json");
    curve.files.push(p.display().to_string());
    crate::atomic_write::write_atomic(&p, serde_json::to_string_pretty(&curve)?.as_bytes()).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", p.display()))?;
    Ok(curve)
}

fn plot_curve(c: &StaticCurve, title: &str, path: &Path) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let umin = c.deflection_m.iter().cloned().fold(f64::INFINITY, f64::min) * 1e6;
    let umax = c.deflection_m.iter().cloned().fold(f64::NEG_INFINITY, f64::max) * 1e6;
    let fmin = c.force_n.iter().cloned().fold(f64::INFINITY, f64::min);
    let fmax = c.force_n.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let pad = |a: f64, b: f64| 0.05 * (b - a).abs().max(1e-30);
    let (pu, pf) = (pad(umin, umax), pad(fmin, fmax));
    crate::plot::render_png(path, (1200, 800), |root| {
        let mut ch = ChartBuilder::on(&root)
            .caption(title, (crate::plot::FONT, 28))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(100)
            .build_cartesian_2d((umin - pu)..(umax + pu), (fmin - pf)..(fmax + pf))?;
        ch.configure_mesh().x_desc("deflection [um]").y_desc("force [N]").label_style((crate::plot::FONT, 20)).axis_desc_style((crate::plot::FONT, 24)).draw()?;
        let pts: Vec<(f64, f64)> = c.deflection_m.iter().zip(&c.force_n).map(|(u, f)| (u * 1e6, *f)).collect();
        ch.draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(3)))?;
        ch.draw_series(pts.iter().map(|&p| Circle::new(p, 3, BLUE.filled())))?;
        Ok(())
    })
}
