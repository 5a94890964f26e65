//! In-situ balancing (dissertation 7.2.1): the shaft's 1x resonance of a run-up comes from
//! the core bit's imbalance; a mass at the crown rim opposite to it removes that resonance,
//! while the sleeve's (tumble) resonance stays. The existing imbalance is identified as a
//! single-plane influence-coefficient problem from the forward 1x whirl phasor at the first
//! resonance, measured against the absolute rotor angle (the zebra tape's butt joint in the
//! test): run 0 as is, run 1 with a known trial mass, U0 = T A0 / (A1 - A0); the balancing
//! mass -U0 at the rim radius is then checked by a third run-up.

use super::commands::{solve_loaded, Solved, SystemOptions};
use super::model::PointMass;
use super::runup::{self, RunupOptions, RunupResult};
use crate::error::InputError;
use faer::c64;
use nalgebra::Vector3;
use serde::Serialize;
use std::f64::consts::TAU;
use std::path::Path;

/// Options of [`balance`].
#[derive(Debug, Clone)]
pub struct BalanceOptions {
    /// Run-up of each of the three runs (imbalance and tumble loads as in the file).
    pub runup: RunupOptions,
    /// Imbalance (`[[imbalance]] name`) whose plane and rim radius take the masses; default
    /// the first of the file.
    pub imbalance: Option<String>,
    /// Trial mass (kg) at the rim radius.
    pub trial_mass_kg: f64,
    /// Trial mass angle (deg) from the plane's x axis (global x projected on the plane).
    pub trial_angle_deg: f64,
    /// Secant steps after the trial run (each one run-up).
    pub iterations: usize,
    /// Write balancing.png (order amplitudes before / after) into the output directory.
    pub plots: bool,
    /// Balance on nonlinear run-ups (free spin through the drive, these connectors evaluated
    /// nonlinearly, e.g. the chuck contact) instead of the linear one; its `runup` field is
    /// replaced by `runup` above.
    pub nonlinear: Option<super::nonlinear::NonlinearOptions>,
}

impl Default for BalanceOptions {
    fn default() -> Self {
        BalanceOptions { runup: RunupOptions { plots: false, ..Default::default() }, imbalance: None, trial_mass_kg: 0.001, trial_angle_deg: 0.0, iterations: 2, plots: true, nonlinear: None }
    }
}

/// Peak of one order over a run-up (tip sensor of the orbit pair, y direction).
#[derive(Debug, Clone, Serialize)]
pub struct PeakPair {
    /// Order label ("1x shaft").
    pub label: String,
    /// Peak before balancing (m).
    pub before_m: f64,
    /// Peak after balancing (m).
    pub after_m: f64,
    /// before / after.
    pub reduction_factor: f64,
    /// Reference rpm of the peak before.
    pub rpm_before: f64,
    /// Reference rpm of the peak after.
    pub rpm_after: f64,
}

/// Result of [`balance`] (balance.json).
#[derive(Debug, Clone, Serialize)]
pub struct BalanceReport {
    /// Imbalance whose plane was used.
    pub plane: String,
    /// Rotor (frame) it spins with.
    pub rotor: String,
    /// Rim radius of the plane (m).
    pub rim_radius_m: f64,
    /// Reference rpm of the first (1x) resonance, where the phasors are taken.
    pub resonance_rpm: f64,
    /// Every run: added unbalance T (kg m, deg) and forward 1x whirl phasor A at the
    /// resonance (m, deg): the original, the trial, then each secant step.
    pub runs: Vec<[f64; 4]>,
    /// Trial mass (kg) and angle (deg).
    pub trial: [f64; 2],
    /// Identified imbalance U0: m r (kg m) and angle (deg).
    pub identified_kg_m_deg: [f64; 2],
    /// Imbalance of the file in the same plane (sum of the point masses on that rotor): kg m, deg.
    pub file_kg_m_deg: [f64; 2],
    /// Balancing mass at the rim radius: mass (kg) and angle (deg).
    pub balancing_mass_kg_deg: [f64; 2],
    /// Where the balancing mass goes (system coordinates, m), for an `[[imbalance]]` entry.
    pub balancing_at_m: [f64; 3],
    /// Order peaks of the tip (y) before and after.
    pub peaks: Vec<PeakPair>,
    /// Files written.
    pub files: Vec<String>,
}

/// Complex forward whirl phasor of order `k` of x + i y against the rotor angle at `rpm0`:
/// <(x + i y) e^{-i k theta}> with a Hann window of `block` samples centred at the crossing.
pub fn whirl_phasor(x: &[f64], y: &[f64], theta: &[f64], rpm: &[f64], dt: f64, k: f64, rpm0: f64, block: usize) -> Option<c64> {
    let n = x.len().min(y.len()).min(theta.len()).min(rpm.len());
    let t = crate::signal::order::track_instants(&rpm[..n], dt, &[rpm0]).into_iter().next()??;
    let c = (t / dt).round() as i64 - (block / 2) as i64;
    if c < 0 || c as usize + block > n {
        return None;
    }
    let c = c as usize;
    let (mut acc, mut ws) = (c64::new(0.0, 0.0), 0.0);
    for i in 0..block {
        let w = 0.5 - 0.5 * (TAU * (i as f64 + 0.5) / block as f64).cos();
        let (sn, cs) = (-k * theta[c + i]).sin_cos();
        acc += c64::new(x[c + i], y[c + i]) * c64::new(cs, sn) * w;
        ws += w;
    }
    Some(acc / ws)
}

fn deg(z: c64) -> f64 {
    z.im.atan2(z.re).to_degrees()
}

/// Balancing plane: axis point, unit axis, in-plane x and y, rim radius.
struct Plane {
    centre: Vector3<f64>,
    ex: Vector3<f64>,
    ey: Vector3<f64>,
    radius: f64,
}

impl Plane {
    fn point(&self, angle_rad: f64) -> Vector3<f64> {
        self.centre + self.radius * (angle_rad.cos() * self.ex + angle_rad.sin() * self.ey)
    }
    fn phasor(&self, p: Vector3<f64>, m: f64) -> c64 {
        let d = p - self.centre;
        c64::new(m * d.dot(&self.ex), m * d.dot(&self.ey))
    }
}

/// Re-assemble after a change of the point masses (their inertia enters the mass matrix).
fn resolve(s: &mut Solved, sys_opts: &SystemOptions) -> anyhow::Result<()> {
    let (sys, basis, _) = solve_loaded(&s.model, sys_opts, &|_: &str| {})?;
    s.sys = sys;
    s.basis = basis;
    Ok(())
}

/// Identify the imbalance from two run-ups, add the balancing mass, run again, write
/// `out/before`, `out/after` (run-up outputs), balance.json and balancing.png.
/// `solved` is left with the balancing mass added.
pub fn balance(solved: &mut Solved, sys_opts: &SystemOptions, opts: &BalanceOptions, out: &Path) -> anyhow::Result<BalanceReport> {
    let file = solved.model.file.clone();
    let pms = &solved.model.point_masses;
    let pi = match &opts.imbalance {
        Some(n) => pms.iter().position(|p| &p.name == n).ok_or_else(|| InputError::in_file(&file, format!("balance: no [[imbalance]] named '{n}'")))?,
        None => {
            if pms.is_empty() {
                return Err(InputError::in_file(&file, "balance: the system has no [[imbalance]] (it gives the balancing plane and rim)".to_string()).into());
            }
            0
        }
    };
    if !(opts.trial_mass_kg.is_finite() && opts.trial_mass_kg > 0.0) || !opts.trial_angle_deg.is_finite() {
        return Err(InputError::Entity(format!("balance: trial mass {} kg must be > 0 and its angle finite", opts.trial_mass_kg)).into());
    }
    let base = pms[pi].clone();
    let model = &solved.model;
    let f = runup::body_frame(model, base.attach.body)
    .ok_or_else(|| InputError::in_file(&file, format!("balance: imbalance '{}' is not on a spinning body", base.name)))?;
    let fr = &model.frames[f];
    let e = fr.spin_axis.ok_or_else(|| InputError::in_file(&file, format!("balance: frame '{}' does not spin", fr.name)))?;
    let centre = fr.origin + e * e.dot(&(base.at - fr.origin));
    let (ex, ey) = runup::plane_axes(e);
    let plane = Plane { centre, ex, ey, radius: (base.at - centre).norm() };
    if plane.radius <= 0.0 {
        return Err(InputError::in_file(&file, format!("balance: imbalance '{}' sits on the spin axis (no rim radius)", base.name)).into());
    }
    let k = model.rotor_speed(f, 1.0);
    let rotor = fr.name.clone();
    // The file's imbalance in this plane: every point mass of the same rotor, projected.
    let file_u: c64 = pms.iter().filter(|p| p.attach.body == base.attach.body).map(|p| plane.phasor(p.at, p.mass)).sum();
    let (ix, iy) = super::runup::orbit_pair(&solved.model).ok_or_else(|| InputError::in_file(&file, "balance: needs an orthogonal lateral sensor pair at one point (x, y)".to_string()))?;

    let run = |s: &mut Solved| -> anyhow::Result<RunupResult> {
        match &opts.nonlinear {
            None => runup::simulate(s, &opts.runup),
            Some(no) => {
                let no = super::nonlinear::NonlinearOptions { runup: opts.runup.clone(), ..no.clone() };
                let r = super::nonlinear::simulate(s, &no)?;
                if let Some(f) = r.failure {
                    anyhow::bail!("balance: nonlinear run-up failed: {f}");
                }
                Ok(r.run)
            }
        }
    };
    let n_ramp = |r: &RunupResult| ((r.summary.duration_s / r.dt_out).floor() as usize + 1).min(r.rpm_ref.len());
    // Run 0 and its resonance (peak of the forward 1x whirl over a grid).
    let r0 = run(solved)?;
    let block = phasor_block(r0.dt_out);
    let nr = n_ramp(&r0);
    let (a, b) = (r0.rpm_ref[0], r0.rpm_ref[nr - 1]);
    let grid = crate::signal::order::rpm_grid(a, b, ((b - a).abs() / 280.0).max(1.0))?;
    let ph = |r: &RunupResult, rpm0: f64| whirl_phasor(&r.sensors[ix][..nr], &r.sensors[iy][..nr], &r.theta_ref[..nr], &r.rpm_ref[..nr], r.dt_out, k, rpm0, block);
    let res_rpm = grid
        .iter()
        .filter_map(|&g| ph(&r0, g).map(|z| (g, z.norm())))
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .map(|x| x.0)
        .ok_or_else(|| anyhow::anyhow!("balance: run-up too short for the order analysis"))?;
    let a0 = ph(&r0, res_rpm).expect("phasor on the grid");
    // Run 1 with the trial mass, then secant steps on the complex balancing unbalance T
    // (the added masses detune the resonance slightly, so A(T) is not exactly affine and one
    // influence-coefficient step leaves a residual; the test adds weights the same way).
    let ta = opts.trial_angle_deg.to_radians();
    let with_mass = |s: &mut Solved, t: c64| -> anyhow::Result<(c64, RunupResult)> {
        let ang = t.im.atan2(t.re);
        s.model.point_masses.push(PointMass { name: "balance".into(), attach: base.attach, at: plane.point(ang), mass: t.norm() / plane.radius });
        resolve(s, sys_opts)?;
        let r = run(s)?;
        s.model.point_masses.pop();
        let a = ph(&r, res_rpm).expect("same grid");
        Ok((a, r))
    };
    let t1 = c64::new(ta.cos(), ta.sin()) * (opts.trial_mass_kg * plane.radius);
    let (a1, _) = with_mass(solved, t1)?;
    let mut hist = vec![(c64::new(0.0, 0.0), a0), (t1, a1)];
    let mut last = None;
    for _ in 0..opts.iterations.max(1) {
        let (tp, ap) = hist[hist.len() - 2];
        let (tk, ak) = hist[hist.len() - 1];
        if (ak - ap).norm() < 1e-9 * a0.norm().max(1e-30) {
            anyhow::bail!("balance: the added mass changed the 1x response at {res_rpm:.0} rpm by nothing; use a larger --trial-mass");
        }
        let alpha = (ak - ap) / (tk - tp);
        let tn = tk - ak / alpha;
        let (an, r) = with_mass(solved, tn)?;
        hist.push((tn, an));
        last = Some(r);
    }
    let r2 = last.expect("at least one step");
    let (corr, _) = *hist.last().expect("runs");
    let u0 = -corr;
    let c_ang = corr.im.atan2(corr.re);
    let c_mass = corr.norm() / plane.radius;
    let bal = PointMass { name: "balance".into(), attach: base.attach, at: plane.point(c_ang), mass: c_mass };
    let bal_at = bal.at;
    solved.model.point_masses.push(bal);
    resolve(solved, sys_opts)?;

    // Outputs: run-up files of before / after, order peaks of the tip.
    std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("cannot create output directory '{}': {e}", out.display()))?;
    let mut files = Vec::new();
    let orders = runup::orders_per_reference(&solved.model);
    let primary = iy;
    let tables: Vec<_> = [&r0, &r2].iter().map(|r| runup::order_peaks(&r.sensors[primary][..nr], r.dt_out, &r.rpm_ref[..nr], &orders)).collect::<anyhow::Result<_>>()?;
    let mut peaks = Vec::new();
    for (j, (label, _)) in orders.iter().enumerate() {
        let (p0, q0) = tables[0].1[j];
        let (p2, q2) = tables[1].1[j];
        peaks.push(PeakPair { label: label.clone(), before_m: p0, after_m: p2, reduction_factor: p0 / p2, rpm_before: q0, rpm_after: q2 });
    }
    // Forward 1x whirl of the tip (the part the imbalance drives) over the whole ramp.
    let fwd = |r: &RunupResult| grid.iter().filter_map(|&g| ph(r, g).map(|z| (g, z.norm()))).max_by(|x, y| x.1.total_cmp(&y.1)).unwrap_or((f64::NAN, f64::NAN));
    let ((q0, p0), (q2, p2)) = (fwd(&r0), fwd(&r2));
    peaks.push(PeakPair { label: format!("1x {} forward whirl", solved.model.frames[f].name), before_m: p0, after_m: p2, reduction_factor: p0 / p2, rpm_before: q0, rpm_after: q2 });
    if opts.plots {
        let p = out.join("balancing.png");
        let mut series = Vec::new();
        for (j, (label, _)) in orders.iter().enumerate().filter(|(_, o)| o.0.starts_with("1x")) {
            for (w, (t, _)) in ["before", "after"].iter().zip(&tables) {
                let pts: Vec<(f64, f64)> = t.rpm.iter().zip(t.column(j)).filter(|(_, v)| v.is_finite()).map(|(&r, v)| (r, v)).collect();
                series.push((format!("{label} {w}"), pts));
            }
        }
        let title = format!("{}: in-situ balancing, orders of {}", solved.model.name, r0.sensor_names[primary]);
        crate::plot::signal_plots::plot_curves(&series, "rotational speed [1/min]", "order amplitude (peak) [m]", &title, &p)?;
        files.push(p.display().to_string());
    }
    let pol = |z: c64| [z.norm(), deg(z)];
    let mut report = BalanceReport {
        plane: base.name.clone(),
        rotor,
        rim_radius_m: plane.radius,
        resonance_rpm: res_rpm,
        runs: hist.iter().map(|(t, a)| [t.norm(), deg(*t), a.norm(), deg(*a)]).collect(),
        trial: [opts.trial_mass_kg, opts.trial_angle_deg],
        identified_kg_m_deg: pol(u0),
        file_kg_m_deg: pol(file_u),
        balancing_mass_kg_deg: [c_mass, c_ang.to_degrees()],
        balancing_at_m: [bal_at.x, bal_at.y, bal_at.z],
        peaks,
        files,
    };
    let p = out.join("balance.json");
    report.files.push(p.display().to_string());
    crate::atomic_write::write_atomic(&p, serde_json::to_string_pretty(&report)?.as_bytes()).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", p.display()))?;
    Ok(report)
}

/// Phasor block: about 0.3 s of output samples, a power of two (as the run-up's order analysis).
fn phasor_block(dt_out: f64) -> usize {
    let n = (0.3 / dt_out).max(64.0);
    2usize.pow(n.log2().round() as u32)
}

/// Terminal summary.
pub fn format_report(r: &BalanceReport) -> String {
    let mut t = format!(
        "in-situ balancing in the plane of '{}' ({}), rim radius {:.4} m; first resonance at {:.0} rpm\n  identified imbalance {:.4e} kg m at {:.1} deg (file: {:.4e} kg m at {:.1} deg)\n  balancing mass {:.4e} kg at {:.1} deg, at [{:.5}, {:.5}, {:.5}] m\n",
        r.plane, r.rotor, r.rim_radius_m, r.resonance_rpm, r.identified_kg_m_deg[0], r.identified_kg_m_deg[1], r.file_kg_m_deg[0], r.file_kg_m_deg[1], r.balancing_mass_kg_deg[0], r.balancing_mass_kg_deg[1], r.balancing_at_m[0], r.balancing_at_m[1], r.balancing_at_m[2]
    );
    for (i, x) in r.runs.iter().enumerate() {
        t += &format!("  run {i}: added {:.4e} kg m at {:.1} deg -> 1x phasor {:.3e} m at {:.1} deg\n", x[0], x[1], x[2], x[3]);
    }
    for p in &r.peaks {
        t += &format!("  {:<10} peak before {:.3e} m at {:.0} rpm, after {:.3e} m at {:.0} rpm: factor {:.3}\n", p.label, p.before_m, p.rpm_before, p.after_m, p.rpm_after, p.reduction_factor);
    }
    for f in &r.files {
        t += &format!("  wrote {f}\n");
    }
    t
}
