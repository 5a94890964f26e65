//! The withheld-effect benchmark of the run-up diagnosis (`rotorcms diagnose-bench --system
//! SYSTEM.toml --runup`). The truth is the machine with every part reduced at 1.5 x its
//! cut-off frequency (as the at-rest bench), one drawn effect of a drawn size (or none), run
//! up by the nonlinear free-spin run-up through its drive connector (the speed drop is
//! real); a misalignment adds its load response (integrated along the truth's own speed)
//! and the runout at the sensors on the tool. The time signals get white noise and a gain
//! error per sensor, the speed channel encoder noise; the data is written as `runup` writes
//! it, read back, diagnosed blind against the nominal machine and scored.

use super::runup::{Command, ModalMats, RunupData, RunupDiagnoseOptions, SpeedHistory, diagnose_runup, factor_paths, planes, read_runup_data, respond, scaled, solve_table, tool, unit_tilt, write_runup_data};
use crate::diagnosis::bench::Rng;
use crate::error::InputError;
use crate::system::commands::{SystemOptions, solve_loaded};
use crate::system::nonlinear::NonlinearOptions;
use crate::system::runup::{RotatingLoad, RunupOptions, rotating_loads};
use anyhow::Context;
use num_complex::Complex64 as C64;
use serde::Serialize;
use serde_json::{Value, json};
use std::fmt::Write;
use std::path::Path;

/// White noise on every sensor sample (1 sigma, relative to the channel's RMS).
pub const SENSOR_NOISE: f64 = 0.02;
/// Sensor gain (calibration) error (1 sigma).
pub const CALIBRATION: f64 = 0.01;
/// Noise of the speed channel per sample (rpm, 1 sigma).
pub const RPM_NOISE: f64 = 0.5;
/// Ramp duration of the bench run-ups (s).
pub const DURATION_S: f64 = 10.0;

/// One scored case.
#[derive(Debug, Clone, Serialize)]
pub struct RunupCase {
    /// Case number.
    pub case: usize,
    /// Truth label ("none").
    pub truth: String,
    /// Truth size.
    pub truth_size: Value,
    /// Diagnosed labels joined by '+' ("none").
    pub diagnosed: String,
    /// Diagnosed parameters of the winner.
    pub diagnosed_parameters: Value,
    /// Right effect (and rotor).
    pub right: bool,
    /// Nominal chi-square over the rows.
    pub nominal_chi2_per_row: f64,
    /// Gap before: order tracks (% RMS).
    pub gap_before_track_rms_pct: f64,
    /// Shrink of the normalized residual (%).
    pub shrink_pct: f64,
    /// Shrink of the gap beyond the noise, sqrt(max(chi2 - n, 0)) (%).
    pub excess_shrink_pct: f64,
    /// Wall time of the diagnosis (s).
    pub diagnosis_s: f64,
    /// Wall time of the case including the truth run (s).
    pub seconds: f64,
}

/// The benchmark result.
#[derive(Debug, Clone, Serialize)]
pub struct RunupBenchResult {
    /// Cases.
    pub cases: Vec<RunupCase>,
    /// Labels of the confusion matrix (truth rows, diagnosed columns; last column: other).
    pub labels: Vec<String>,
    /// Counts.
    pub confusion: Vec<Vec<usize>>,
    /// Right effect set, percent of all cases.
    pub right_pct: f64,
    /// Effect cases with the right effect, percent.
    pub effect_right_pct: f64,
    /// No-effect cases with no effect claimed, percent.
    pub no_effect_right_pct: f64,
    /// Effect cases whose normalized residual shrank by >= 80 %, percent.
    pub shrink80_pct: f64,
    /// Effect cases whose gap beyond the noise shrank by >= 80 %, percent.
    pub excess_shrink80_pct: f64,
    /// Mean wall time per case (s).
    pub mean_case_s: f64,
}

/// A drawn truth.
enum Drawn {
    None,
    Imbalance(usize, C64),
    Misalignment(f64, f64),
    Damping(f64),
    Drive(f64),
}

fn log_uniform(rng: &mut Rng, a: f64, b: f64) -> f64 {
    (a.ln() + (b.ln() - a.ln()) * rng.uniform()).exp()
}

fn factor(rng: &mut Rng) -> f64 {
    let f = log_uniform(rng, 1.4, 2.5);
    if rng.uniform() < 0.5 { 1.0 / f } else { f }
}

/// Run the run-up benchmark on `system`.
pub fn run_runup_bench(system: &Path, cache_dir: &Path, cases: usize, seed: u64, log: &dyn Fn(String)) -> anyhow::Result<RunupBenchResult> {
    if cases == 0 {
        return Err(InputError::Entity("--cases 0: need at least one case".into()).into());
    }
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(system, e.message().trim().to_string()))?;
    let so = SystemOptions { cache_dir: cache_dir.to_path_buf(), ..Default::default() };
    let nominal = crate::system::commands::solve(system, &so, &|_: &str| {})?;
    let variant = nominal.model.variant.clone();
    let reference = nominal.model.frames[nominal.model.reference].name.clone();
    let sensors: Vec<String> = nominal.model.sensors.iter().map(|s| s.name.clone()).collect();
    let [lo, hi] = nominal.model.spec.operating.speed_range_rpm;
    let command = Command { from_rpm: lo, to_rpm: hi, duration_s: DURATION_S, hold_s: 0.0 };
    let pls = planes(&nominal.model);
    let (_, _, drive) = factor_paths(&base, &variant);
    let (damp_paths, _, _) = factor_paths(&base, &variant);
    let drive_paths: Vec<String> = drive.iter().cloned().collect();
    // Size scale of an added imbalance per rotor: the rotating loads it already carries.
    let (_, info) = rotating_loads(&nominal, true, true)?;
    let scale: Vec<f64> = pls.iter().map(|p| info.iter().filter(|l| l.rotor == p.name).map(|l| l.mass_radius_kg_m).fold(0.0, f64::max).max(1e-5)).collect();
    let has_tool = tool(&nominal).is_some();
    drop(nominal);
    let work = cache_dir.join("bench_runup");
    log(format!("truth model: recipes with 1.5 x cut-off in {}", work.display()));
    let truth0 = crate::diagnosis::system_bench::truth_base(&base, system, &work.join("recipes"))?;
    let truth_ref = solve_table(&truth0, system, cache_dir, &variant, None)?;
    // Classes: none, imbalance (rotor drawn), misalignment, bearing damping, drive compliance.
    let mut classes: Vec<&str> = vec!["none", "imbalance"];
    if has_tool {
        classes.push("misalignment");
    }
    if !damp_paths.is_empty() {
        classes.push("bearing_damping");
    }
    if !drive_paths.is_empty() {
        classes.push("drive_compliance");
    }
    // Classes and sizes: their own generator (a few draws per case).
    let mut rng = Rng::new(seed);
    let opts = RunupDiagnoseOptions { verbose: std::env::var_os("ROTORCMS_VERBOSE").is_some(), ..Default::default() };
    let mut out = Vec::new();
    for case in 0..cases {
        let tc = std::time::Instant::now();
        let k = ((rng.uniform() * classes.len() as f64) as usize).min(classes.len() - 1);
        let drawn = match classes[k] {
            "imbalance" => {
                let i = ((rng.uniform() * pls.len() as f64) as usize).min(pls.len() - 1);
                let a = log_uniform(&mut rng, 0.3, 1.0) * scale[i];
                Drawn::Imbalance(i, C64::from_polar(a, std::f64::consts::TAU * rng.uniform()))
            }
            "misalignment" => Drawn::Misalignment(log_uniform(&mut rng, 5e-5, 3e-4), std::f64::consts::TAU * rng.uniform()),
            "bearing_damping" => Drawn::Damping(factor(&mut rng)),
            "drive_compliance" => Drawn::Drive(factor(&mut rng)),
            _ => Drawn::None,
        };
        let (truth_label, truth_size) = match &drawn {
            Drawn::None => ("none".to_string(), Value::Null),
            Drawn::Imbalance(i, u) => (format!("imbalance@{}", pls[*i].name), json!({"amount_kg_m": u.norm(), "angle_deg": u.arg().to_degrees()})),
            Drawn::Misalignment(t, a) => ("misalignment".into(), json!({"tilt_rad": t, "angle_deg": a.to_degrees()})),
            Drawn::Damping(f) => ("bearing_damping".into(), json!({"factor": f})),
            Drawn::Drive(f) => ("drive_compliance".into(), json!({"factor": f})),
        };
        let table = match &drawn {
            Drawn::Damping(f) => scaled(&truth0, &damp_paths, *f)?,
            Drawn::Drive(f) => scaled(&truth0, &drive_paths, *f)?,
            _ => truth0.clone(),
        };
        let mut truth = solve_table(&table, system, cache_dir, &variant, Some(&truth_ref.model))?;
        if let Drawn::Imbalance(i, u) = &drawn {
            let tp = planes(&truth.model);
            let p = tp.iter().find(|p| p.name == pls[*i].name).ok_or_else(|| anyhow::anyhow!("truth has no plane on rotor '{}'", pls[*i].name))?;
            truth.model.point_masses.push(p.mass(*u, "withheld imbalance"));
            let (sys, basis, _) = solve_loaded(&truth.model, &so, &|_: &str| {})?;
            truth.sys = sys;
            truth.basis = basis;
        }
        let no = NonlinearOptions { runup: RunupOptions { from_rpm: Some(command.from_rpm), to_rpm: Some(command.to_rpm), duration_s: command.duration_s, hold_s: 0.0, plots: false, ..Default::default() }, ..Default::default() };
        let r = crate::system::nonlinear::simulate(&mut truth, &no).with_context(|| format!("case {case}: truth run-up"))?;
        if let Some(f) = r.failure {
            anyhow::bail!("case {case}: truth run-up: {f}");
        }
        let dt = r.run.dt_out;
        let mut sig = r.run.sensors.clone();
        if let Drawn::Misalignment(t, a) = &drawn {
            let tl = tool(&truth).ok_or_else(|| anyhow::anyhow!("truth has no tool part"))?;
            let ([lx, ly], [yx, yy]) = unit_tilt(&truth, &tl);
            let (cx, cy) = (t * a.cos(), t * a.sin());
            let comb = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(p, q)| cx * p + cy * q).collect::<Vec<f64>>();
            let load = RotatingLoad { label: "withheld tilt".into(), rotor: lx.rotor, ratio: lx.ratio, u: comb(&lx.u, &ly.u), w: comb(&lx.w, &ly.w), mass_radius: 0.0 };
            let hist = SpeedHistory::from_angle(&r.run.theta_ref, dt);
            let resp = respond(&ModalMats::of(&truth), &hist, &[vec![&load]], sig[0].len(), truth.model.spec.analysis.f_max_hz);
            for (si, s) in sig.iter_mut().enumerate() {
                let y = yx[si] * cx + yy[si] * cy;
                for (i, v) in s.iter_mut().enumerate() {
                    *v += resp[0][si][i] + (y * C64::from_polar(1.0, lx.ratio * r.run.theta_ref[i])).re;
                }
            }
        }
        // Measurement: noise and gains on the sensors, encoder noise on the speed. A generator
        // of its own per case: the ~10^5 noise draws per case would otherwise space the next
        // case's draws by a fixed stride of the splitmix sequence, which correlates them
        // (the first runs drew bearing damping in 12 of 26 cases).
        let mut rng = Rng::for_case(seed, case);
        for s in sig.iter_mut() {
            let rms = (s.iter().map(|v| v * v).sum::<f64>() / s.len().max(1) as f64).sqrt();
            let g = 1.0 + CALIBRATION * rng.normal();
            for v in s.iter_mut() {
                *v = g * *v + SENSOR_NOISE * rms * rng.normal();
            }
        }
        let rpm: Vec<f64> = r.run.rpm_ref.iter().map(|v| v + RPM_NOISE * rng.normal()).collect();
        let data = RunupData { source: work.join(format!("case_{case}")), dt, rpm, angle: r.run.theta_ref.clone(), sensors: sensors.iter().cloned().zip(sig).collect(), command, free_spin: true };
        drop(truth);
        let dir = work.join(format!("case_{case}"));
        write_runup_data(&data, &reference, &dir)?;
        let blind = read_runup_data(&dir, &reference, &sensors)?;
        let td = std::time::Instant::now();
        let d = diagnose_runup(system, &blind, cache_dir, &opts).with_context(|| format!("case {case}"))?;
        let diagnosis_s = td.elapsed().as_secs_f64();
        let eff = d.diagnosis["effects"].as_array().cloned().unwrap_or_default();
        let diagnosed = if eff.is_empty() { "none".to_string() } else { d.ranking[0].effects.join("+") };
        let right = diagnosed == truth_label;
        let c = RunupCase {
            case,
            truth: truth_label,
            truth_size,
            diagnosed,
            diagnosed_parameters: if eff.is_empty() { Value::Null } else { json!(d.ranking[0].parameters) },
            right,
            nominal_chi2_per_row: d.nominal_chi2 / d.residuals.max(1) as f64,
            gap_before_track_rms_pct: d.gap_before.track_rms_pct,
            shrink_pct: d.diagnosis["shrink_pct"].as_f64().unwrap_or(0.0),
            excess_shrink_pct: d.diagnosis["excess_shrink_pct"].as_f64().unwrap_or(0.0),
            diagnosis_s,
            seconds: tc.elapsed().as_secs_f64(),
        };
        log(format!(
            "case {case}: truth {} {}, diagnosed {} ({}) {}, chi2/row {:.2}, tracks {:.2} % RMS, shrink {:.1} % (beyond noise {:.1} %), diagnosis {:.0} s, case {:.0} s",
            c.truth, c.truth_size, c.diagnosed, if c.right { "right" } else { "WRONG" }, c.diagnosed_parameters, c.nominal_chi2_per_row, c.gap_before_track_rms_pct, c.shrink_pct, c.excess_shrink_pct, c.diagnosis_s, c.seconds
        ));
        crate::atomic_write::write_atomic(&dir.join("diagnosis.json"), serde_json::to_string_pretty(&d)?.as_bytes())?;
        out.push(c);
    }
    let mut labels: Vec<String> = pls.iter().map(|p| format!("imbalance@{}", p.name)).collect();
    for l in &classes[2..] {
        labels.push(l.to_string());
    }
    labels.push("none".into());
    let mut confusion = vec![vec![0usize; labels.len() + 1]; labels.len()];
    for c in &out {
        let i = labels.iter().position(|l| l == &c.truth).unwrap_or(labels.len() - 1);
        let j = labels.iter().position(|l| l == &c.diagnosed).unwrap_or(labels.len());
        confusion[i][j] += 1;
    }
    let pct = |a: usize, b: usize| if b > 0 { 100.0 * a as f64 / b as f64 } else { f64::NAN };
    let none: Vec<&RunupCase> = out.iter().filter(|c| c.truth == "none").collect();
    let effect: Vec<&RunupCase> = out.iter().filter(|c| c.truth != "none").collect();
    Ok(RunupBenchResult {
        right_pct: pct(out.iter().filter(|c| c.right).count(), out.len()),
        effect_right_pct: pct(effect.iter().filter(|c| c.right).count(), effect.len()),
        no_effect_right_pct: pct(none.iter().filter(|c| c.diagnosed == "none").count(), none.len()),
        shrink80_pct: pct(effect.iter().filter(|c| c.shrink_pct >= 80.0).count(), effect.len()),
        excess_shrink80_pct: pct(effect.iter().filter(|c| c.excess_shrink_pct >= 80.0).count(), effect.len()),
        mean_case_s: out.iter().map(|c| c.seconds).sum::<f64>() / out.len() as f64,
        cases: out,
        labels,
        confusion,
    })
}

/// Text report.
pub fn format_runup_bench(b: &RunupBenchResult) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "run-up diagnosis benchmark: {} cases, {:.0} s per case", b.cases.len(), b.mean_case_s);
    let _ = writeln!(s, "confusion (rows truth, columns diagnosed in the same order; last column: other):");
    for (i, row) in b.confusion.iter().enumerate() {
        let _ = writeln!(s, "  {:<24} {}", b.labels[i], row.iter().map(|v| format!("{v:>3}")).collect::<Vec<_>>().join(""));
    }
    let _ = writeln!(s, "right effect set: {:.1} % of all cases, {:.1} % of effect cases; no effect claimed on no-effect cases: {:.1} %; residual shrunk >= 80 %: {:.1} % of effect cases (gap beyond the noise: {:.1} %)", b.right_pct, b.effect_right_pct, b.no_effect_right_pct, b.shrink80_pct, b.excess_shrink80_pct);
    s
}

/// `rotorcms diagnose-bench --system SYSTEM.toml --runup`.
pub fn runup_bench_command(system: &Path, cache_dir: &Path, cases: usize, seed: u64, json: Option<&Path>) -> anyhow::Result<RunupBenchResult> {
    let b = run_runup_bench(system, cache_dir, cases, seed, &|l| eprintln!("{l}"))?;
    if let Some(j) = json {
        crate::atomic_write::write_atomic(j, serde_json::to_string_pretty(&b)?.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(b)
}
