//! The withheld-effect benchmark at system level, at rest (`rotorcms diagnose-bench --system
//! SYSTEM.toml`): the truth is the machine reduced with more fixed-interface modes (cut-off
//! frequency 1.5 x every part's recipe: a model of higher fidelity than the one diagnosed)
//! with one drawn candidate effect and size, or none; its modes at rest that the sensors see
//! are "measured" with frequency noise, shape noise and a calibration error per sensor; the
//! effect is hidden and the nominal machine diagnosed; the diagnosis is scored.

use super::bench::Rng;
use super::system::{ALL_SYSTEM_EFFECTS, SystemCandidate, SystemDiagnoseOptions, candidates, diagnose_system};
use crate::error::InputError;
use crate::study::ParamValue;
use crate::study::apply::{apply, parse_path};
use crate::updating::read_measurement;
use crate::updating::sensor_map::ShapeSource;
use crate::updating::system::synthetic_measurement;
use anyhow::Context;
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

/// Noise of the measured frequencies (1 sigma, relative): what pLSCF leaves from FRFs with
/// 0.5 % noise on lightly damped modes (a damped mode adds 5 zeta).
pub const FREQUENCY_NOISE: f64 = 5e-4;
/// Shape noise per component (1 sigma, relative to the mode's largest component).
pub const SHAPE_NOISE: f64 = 5e-3;
/// Sensor calibration error (1 sigma gain error per sensor).
pub const CALIBRATION: f64 = 0.01;

/// One scored case.
#[derive(Debug, Clone, Serialize)]
pub struct SystemCase {
    /// Case number.
    pub case: usize,
    /// Truth: candidate label ("none").
    pub truth: String,
    /// Truth factor (1 for none).
    pub truth_factor: f64,
    /// Diagnosed labels joined by '+' ("none").
    pub diagnosed: String,
    /// Diagnosed factor of the right effect.
    pub diagnosed_factor: Option<f64>,
    /// Right effect and location.
    pub right: bool,
    /// Measured modes used.
    pub modes: usize,
    /// Gap before (RMS %).
    pub gap_before_rms_pct: f64,
    /// Shrink (%).
    pub shrink_pct: f64,
    /// Wall time (s).
    pub seconds: f64,
}

/// The benchmark result.
#[derive(Debug, Clone, Serialize)]
pub struct SystemBenchResult {
    /// Cases.
    pub cases: Vec<SystemCase>,
    /// Labels of the confusion matrix (truth rows, diagnosed columns): the candidates and "none".
    pub labels: Vec<String>,
    /// Counts.
    pub confusion: Vec<Vec<usize>>,
    /// Share of cases with the right effect (and location), percent.
    pub right_pct: f64,
    /// Share of no-effect cases with no effect claimed, percent.
    pub no_effect_right_pct: f64,
    /// Share of effect cases whose gap shrank by at least 80 %, percent.
    pub shrink80_pct: f64,
}

fn label_of(c: Option<&SystemCandidate>) -> String {
    c.map_or_else(|| "none".to_string(), |c| c.label())
}

/// The truth system: every part's recipe copied with 1.5 x its cut-off frequency.
pub(crate) fn truth_base(base: &toml::Table, system: &Path, dir: &Path) -> anyhow::Result<toml::Table> {
    let sdir = system.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut t = base.clone();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let parts = t.get_mut("part").and_then(|p| p.as_array_mut()).ok_or_else(|| InputError::in_file(system, "no [[part]] to refine"))?;
    for p in parts.iter_mut() {
        let p = p.as_table_mut().ok_or_else(|| InputError::in_file(system, "[[part]] is not a table"))?;
        let name = p.get("name").and_then(|v| v.as_str()).unwrap_or("part").to_string();
        let Some(rel) = p.get("recipe").and_then(|v| v.as_str()) else { continue };
        let rpath = sdir.join(rel);
        let text = std::fs::read_to_string(&rpath).map_err(|e| InputError::in_file(&rpath, format!("cannot read: {e}")))?;
        let mut r: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(&rpath, e.message().trim().to_string()))?;
        let rdir = rpath.parent().map(Path::to_path_buf).unwrap_or_default();
        if let Some(part) = r.get("part").and_then(|v| v.as_str()) {
            let abs = std::fs::canonicalize(rdir.join(part)).with_context(|| format!("{}: part '{part}'", rpath.display()))?;
            r.insert("part".into(), toml::Value::String(abs.display().to_string()));
        }
        let red = r.entry("reduction").or_insert_with(|| toml::Value::Table(Default::default()));
        if let Some(red) = red.as_table_mut()
            && let Some(f) = red.get("fcut_hz").and_then(|v| v.as_float())
        {
            red.insert("fcut_hz".into(), toml::Value::Float(1.5 * f));
        }
        let out = dir.join(format!("{name}.toml"));
        crate::atomic_write::write_atomic(&out, toml::to_string(&r)?.as_bytes())?;
        let out = std::fs::canonicalize(&out)?;
        p.insert("recipe".into(), toml::Value::String(out.display().to_string()));
    }
    Ok(t)
}

/// Run the benchmark on `system` (its cached superelements are the nominal model).
pub fn run_system_bench(system: &Path, cache_dir: &Path, cases: usize, seed: u64, log: &dyn Fn(String)) -> anyhow::Result<SystemBenchResult> {
    if cases == 0 {
        return Err(InputError::Entity("--cases 0: need at least one case".into()).into());
    }
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(system, e.message().trim().to_string()))?;
    let variant = base.get("operating").and_then(|o| o.get("variant")).and_then(|v| v.as_str()).unwrap_or("default").to_string();
    let cands = candidates(&base, &ALL_SYSTEM_EFFECTS, &variant);
    if cands.is_empty() {
        return Err(InputError::in_file(system, "no candidate effect applies to this system").into());
    }
    let sensors: Vec<String> = base
        .get("sensor")
        .and_then(|v| v.as_array())
        .map(|a| a.iter().filter_map(|s| s.get("name").and_then(|n| n.as_str()).map(str::to_string)).collect())
        .unwrap_or_default();
    if sensors.is_empty() {
        return Err(InputError::in_file(system, "no [[sensor]]: nothing to measure").into());
    }
    let n_modes = base.get("analysis").and_then(|a| a.get("modes")).and_then(|v| v.as_integer()).unwrap_or(30) as usize;
    // The band the model is built for ([analysis] f_max_hz): above it the reduction is not
    // converged and a test campaign for this model would not look.
    let f_max = base.get("analysis").and_then(|a| a.get("f_max_hz")).and_then(|v| v.as_float()).unwrap_or(f64::INFINITY);
    let work = cache_dir.join("bench_system");
    log(format!("truth model: recipes with 1.5 x cut-off in {}", work.display()));
    let truth0 = truth_base(&base, system, &work.join("recipes"))?;
    // Effect classes equally likely (none, bearing, housing, chuck, hand-arm); a bearing case
    // draws which bearing.
    let mut classes: Vec<Vec<usize>> = Vec::new();
    // The chuck is left out of the draw: at rest it is closed and sticking, and even a tenth of
    // its contact stiffness moves no mode below 400 Hz by 0.01 % (checked: factors 0.17-5.5
    // gave the nominal gap unchanged), so there is nothing for a test at rest to see.
    for e in ALL_SYSTEM_EFFECTS.into_iter().filter(|e| *e != super::system::SystemEffect::ChuckStiffness) {
        let members: Vec<usize> = cands.iter().enumerate().filter(|(_, c)| c.effect == e).map(|(i, _)| i).collect();
        if !members.is_empty() {
            classes.push(members);
        }
    }
    let mut rng = Rng::new(seed);
    let opts = SystemDiagnoseOptions { verbose: std::env::var_os("ROTORCMS_VERBOSE").is_some(), ..Default::default() };
    let mut out = Vec::new();
    for case in 0..cases {
        let k = ((rng.uniform() * (classes.len() + 1) as f64) as usize).min(classes.len());
        let truth: Option<&SystemCandidate> = (k > 0).then(|| {
            let m = &classes[k - 1];
            &cands[m[((rng.uniform() * m.len() as f64) as usize).min(m.len() - 1)]]
        });
        let factor = truth.map_or(1.0, |_| {
            // Log-uniform sizes well inside the prior: softer or stiffer by 1.4-2.5x.
            let (a, b) = (1.4f64, 2.5f64);
            let f = (a.ln() + (b.ln() - a.ln()) * rng.uniform()).exp();
            if rng.uniform() < 0.5 { 1.0 / f } else { f }
        });
        let mut t = truth0.clone();
        if let Some(c) = truth {
            for p in &c.paths {
                apply(&mut t, &parse_path(p).map_err(|m| anyhow::anyhow!("{p}: {m}"))?, &ParamValue::Num(factor), true).map_err(|m| anyhow::anyhow!("{p}: {m}"))?;
            }
        }
        // Noise and gains from the case's own generator (see `Rng::for_case`).
        let mut noise = Rng::for_case(seed, case);
        let all: Vec<usize> = (0..n_modes).collect();
        let raw = synthetic_measurement(&toml::to_string(&t)?, system, cache_dir, &sensors, &all, None)?;
        let raw_path = work.join(format!("case_{case}_all.toml"));
        crate::atomic_write::write_atomic(&raw_path, raw.as_bytes())?;
        let m = read_measurement(&raw_path)?;
        // What a test sees: elastic modes up to f_max, damped under 25 %, whose shape at the
        // sensors is at least 5 % of the best seen one; the identified frequency scatters
        // more for a heavily damped mode (0.05 % plus 5 zeta, in percent).
        let norm = |s: &[num_complex::Complex64]| s.iter().map(|v| v.norm_sqr()).sum::<f64>().sqrt();
        let best = m.modes.modes.iter().map(|md| norm(&md.shape)).fold(0.0, f64::max);
        let gains: Vec<f64> = sensors.iter().map(|_| 1.0 + CALIBRATION * noise.normal()).collect();
        let mut toml_out = format!("units = \"SI\"\nsensors = [{}]\n", sensors.iter().map(|s| format!("\"{s}\"")).collect::<Vec<_>>().join(", "));
        let mut used = 0;
        for md in &m.modes.modes {
            let z = md.damping_ratio.unwrap_or(0.0);
            if md.frequency_hz < 1.0 || md.frequency_hz > f_max || z > 0.25 || norm(&md.shape) < 0.05 * best {
                continue;
            }
            used += 1;
            let amax = md.shape.iter().map(|v| v.norm()).fold(0.0, f64::max);
            let f = md.frequency_hz * (1.0 + (FREQUENCY_NOISE + 0.05 * z) * noise.normal());
            let shape: Vec<String> = md.shape.iter().zip(&gains).map(|(v, g)| format!("{:e}", v.re * g + SHAPE_NOISE * amax * noise.normal())).collect();
            let _ = write!(toml_out, "\n[[mode]]\nfrequency_hz = {f:e}\ndamping_ratio = {z:e}\nshape = [{}]\n", shape.join(", "));
        }
        let meas_path = work.join(format!("case_{case}.toml"));
        crate::atomic_write::write_atomic(&meas_path, toml_out.as_bytes())?;
        let meas = read_measurement(&meas_path)?;
        let src = ShapeSource::of_measured(&meas_path, None)?;
        let t0 = std::time::Instant::now();
        let d = diagnose_system(system, &meas.modes, &src, cache_dir, &opts).with_context(|| format!("case {case}"))?;
        let eff = d.diagnosis["effects"].as_array().cloned().unwrap_or_default();
        let diagnosed: Vec<String> = d.ranking.first().filter(|_| !eff.is_empty()).map(|r| r.effects.clone()).unwrap_or_default();
        let diagnosed = if eff.is_empty() { "none".to_string() } else { diagnosed.join("+") };
        let truth_label = label_of(truth);
        let right = diagnosed == truth_label;
        let diagnosed_factor = if right && truth.is_some() { eff.first().and_then(|e| e["parameters"]["factor"].as_f64()) } else { None };
        let c = SystemCase {
            case,
            truth: truth_label,
            truth_factor: factor,
            diagnosed,
            diagnosed_factor,
            right,
            modes: used,
            gap_before_rms_pct: d.gap_before.frequency_rms_pct,
            shrink_pct: d.diagnosis["shrink_pct"].as_f64().unwrap_or(0.0),
            seconds: t0.elapsed().as_secs_f64(),
        };
        log(format!(
            "case {case}: truth {} x{:.3}, diagnosed {} ({}), gap {:.3} % RMS, shrink {:.1} %, {} modes, {:.1} s",
            c.truth, c.truth_factor, c.diagnosed, if c.right { "right" } else { "WRONG" }, c.gap_before_rms_pct, c.shrink_pct, c.modes, c.seconds
        ));
        out.push(c);
    }
    let mut labels: Vec<String> = cands.iter().map(|c| c.label()).collect();
    labels.push("none".into());
    let mut confusion = vec![vec![0usize; labels.len() + 1]; labels.len()];
    for c in &out {
        let i = labels.iter().position(|l| l == &c.truth).unwrap_or(labels.len() - 1);
        let j = labels.iter().position(|l| l == &c.diagnosed).unwrap_or(labels.len());
        confusion[i][j] += 1;
    }
    let pct = |a: usize, b: usize| if b > 0 { 100.0 * a as f64 / b as f64 } else { f64::NAN };
    let none: Vec<&SystemCase> = out.iter().filter(|c| c.truth == "none").collect();
    let effect: Vec<&SystemCase> = out.iter().filter(|c| c.truth != "none").collect();
    Ok(SystemBenchResult {
        right_pct: pct(out.iter().filter(|c| c.right).count(), out.len()),
        no_effect_right_pct: pct(none.iter().filter(|c| c.diagnosed == "none").count(), none.len()),
        shrink80_pct: pct(effect.iter().filter(|c| c.shrink_pct >= 80.0).count(), effect.len()),
        cases: out,
        labels,
        confusion,
    })
}

/// Text report: cases, confusion matrix, scores.
pub fn format_system_bench(b: &SystemBenchResult) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "system-level diagnosis benchmark at rest: {} cases", b.cases.len());
    let _ = writeln!(s, "confusion (rows truth, columns diagnosed; last column: other):");
    for (i, row) in b.confusion.iter().enumerate() {
        let _ = writeln!(s, "  {:<44} {}", b.labels[i], row.iter().map(|v| format!("{v:>3}")).collect::<Vec<_>>().join(""));
    }
    let _ = writeln!(s, "right effect and location: {:.1} %; no effect claimed on no-effect cases: {:.1} %; gap shrunk >= 80 %: {:.1} % of effect cases", b.right_pct, b.no_effect_right_pct, b.shrink80_pct);
    s
}

/// `rotorcms diagnose-bench --system SYSTEM.toml`.
pub fn system_bench_command(system: &Path, cache_dir: &Path, cases: usize, seed: u64, json: Option<&Path>) -> anyhow::Result<SystemBenchResult> {
    let b = run_system_bench(system, cache_dir, cases, seed, &|l| eprintln!("{l}"))?;
    if let Some(j) = json {
        crate::atomic_write::write_atomic(j, serde_json::to_string_pretty(&b)?.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(b)
}
