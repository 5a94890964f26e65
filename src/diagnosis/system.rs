//! Sim-to-real gap diagnosis of a whole machine at rest: which connector or support of the
//! system model departs from the measured modes (frequencies and shapes at the sensors).
//!
//! The candidate effects are read off the system file: each ball bearing's stiffness (its
//! load tables scaled together), the bearing seats in the housing (every bearing carried by
//! the housing, scaled together: a compliant housing), the chuck (the clamp contact and the
//! disk-spring pack), and the hand-arm stiffness. Each candidate is one factor on its fields,
//! fitted by the system updating engine (`updating::system`), alone and in pairs among the
//! best; the ranking uses the same information criterion as the part-level diagnosis, and the
//! nominal model wins (no effect) when no candidate beats it.

pub mod runup;
pub mod runup_bench;

use super::gap::GapSummary;
use super::ranking::{no_effect_threshold, score};
use crate::error::InputError;
use crate::updating::params::{ParamKind, Parameter, ParamsOptions, Scale};
use crate::updating::sensor_map::ShapeSource;
use crate::updating::system::{SystemUpdateResult, update_system_with};
use crate::ema::MeasuredModes;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{Value, json};
use std::fmt::Write;
use std::path::Path;

/// A system-level candidate effect at rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SystemEffect {
    /// One ball bearing's stiffness (radial, axial and tilt tables scaled together).
    BearingStiffness,
    /// The bearing seats in the housing: every bearing carried by the housing, one factor.
    HousingFlexibility,
    /// The chuck: clamp contact stiffness and the disk-spring pack's stiffnesses, one factor.
    ChuckStiffness,
    /// The hand-arm spring (all six stiffnesses, one factor).
    HandArmStiffness,
}

/// All system effects at rest, in library order.
pub const ALL_SYSTEM_EFFECTS: [SystemEffect; 4] =
    [SystemEffect::BearingStiffness, SystemEffect::HousingFlexibility, SystemEffect::ChuckStiffness, SystemEffect::HandArmStiffness];

impl SystemEffect {
    /// Name on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            SystemEffect::BearingStiffness => "bearing_stiffness",
            SystemEffect::HousingFlexibility => "housing_flexibility",
            SystemEffect::ChuckStiffness => "chuck_stiffness",
            SystemEffect::HandArmStiffness => "hand_arm_stiffness",
        }
    }

    /// Parse a comma-separated list; the error lists the known names.
    pub fn parse_list(names: &str) -> Result<Vec<Self>, InputError> {
        crate::diagnosis::effects::parse_effect_list(names, |n| {
            let n = n.trim().to_ascii_lowercase();
            ALL_SYSTEM_EFFECTS.iter().copied().find(|e| e.name() == n).ok_or_else(|| {
                let known: Vec<&str> = ALL_SYSTEM_EFFECTS.iter().map(|e| e.name()).collect();
                InputError::Entity(format!("unknown system effect '{n}'; system effects at rest are: {}", known.join(", ")))
            })
        })
    }
}

/// One candidate: an effect at a location, as one factor on some fields of the system file.
#[derive(Debug, Clone, Serialize)]
pub struct SystemCandidate {
    /// The effect.
    pub effect: SystemEffect,
    /// Connectors it acts on.
    pub connectors: Vec<String>,
    /// Study paths (comma-separated in the parameter), each scaled by the factor.
    pub paths: Vec<String>,
    /// Prior range of the factor.
    pub range: [f64; 2],
}

impl SystemCandidate {
    /// Label: effect@connector.
    pub fn label(&self) -> String {
        if self.effect == SystemEffect::BearingStiffness || self.effect == SystemEffect::HandArmStiffness {
            format!("{}@{}", self.effect.name(), self.connectors.join("+"))
        } else {
            self.effect.name().to_string()
        }
    }

    fn parameter(&self) -> Parameter {
        Parameter {
            name: self.label(),
            kind: ParamKind::System { path: self.paths.join(", "), factor: true },
            initial: None,
            lower: Some(self.range[0]),
            upper: Some(self.range[1]),
            scale: Scale::Log,
        }
    }
}

fn str_of<'a>(t: &'a toml::Table, k: &str) -> &'a str {
    t.get(k).and_then(|v| v.as_str()).unwrap_or("")
}

/// Whether the connector is active in `variant` (no `variants` list: always).
fn in_variant(t: &toml::Table, variant: &str) -> bool {
    match t.get("variants").and_then(|v| v.as_array()) {
        None => true,
        Some(a) => a.iter().any(|v| v.as_str() == Some(variant)),
    }
}

/// Bearing fields scaled by a stiffness factor, by connector law (None: not a bearing).
fn bearing_fields(t: &toml::Table) -> Option<Vec<&'static str>> {
    let law = str_of(t, "law");
    let name = str_of(t, "name");
    let have = |k: &str| t.contains_key(k);
    match law {
        "table_bearing" => Some(["radial_force", "axial_force", "tilt_moment"].into_iter().filter(|k| have(k)).collect()),
        "linear" if name.contains("bearing") => Some(vec!["stiffness"]),
        _ => None,
    }
}

/// The candidates of a system file for the chosen effects and variant.
pub fn candidates(base: &toml::Table, effects: &[SystemEffect], variant: &str) -> Vec<SystemCandidate> {
    let conns: Vec<&toml::Table> = base
        .get("connector")
        .and_then(|v| v.as_array())
        .map(|a| a.iter().filter_map(|c| c.as_table()).filter(|c| in_variant(c, variant)).collect())
        .unwrap_or_default();
    let path = |c: &toml::Table, f: &str| format!("connector.{}.{f}", str_of(c, "name"));
    let mut out = Vec::new();
    for &e in effects {
        match e {
            SystemEffect::BearingStiffness => {
                for c in &conns {
                    if let Some(fields) = bearing_fields(c) {
                        out.push(SystemCandidate { effect: e, connectors: vec![str_of(c, "name").into()], paths: fields.iter().map(|f| path(c, f)).collect(), range: [0.2, 5.0] });
                    }
                }
            }
            SystemEffect::HousingFlexibility => {
                let housed: Vec<&&toml::Table> = conns.iter().filter(|c| bearing_fields(c).is_some() && (str_of(c, "a") == "housing" || str_of(c, "b") == "housing")).collect();
                if housed.len() >= 2 {
                    out.push(SystemCandidate {
                        effect: e,
                        connectors: housed.iter().map(|c| str_of(c, "name").to_string()).collect(),
                        paths: housed.iter().flat_map(|c| bearing_fields(c).unwrap_or_default().into_iter().map(|f| path(c, f))).collect(),
                        range: [0.2, 5.0],
                    });
                }
            }
            SystemEffect::ChuckStiffness => {
                let mut names = Vec::new();
                let mut paths = Vec::new();
                for c in &conns {
                    let fields: &[&str] = match str_of(c, "law") {
                        "chuck_contact" => &["k_normal", "k_stick"],
                        "disk_spring" => &["k_closed", "k_lateral", "k_tilt"],
                        _ => continue,
                    };
                    names.push(str_of(c, "name").to_string());
                    paths.extend(fields.iter().filter(|f| c.contains_key(**f)).map(|f| path(c, f)));
                }
                if !paths.is_empty() {
                    out.push(SystemCandidate { effect: e, connectors: names, paths, range: [0.05, 20.0] });
                }
            }
            SystemEffect::HandArmStiffness => {
                for c in conns.iter().filter(|c| str_of(c, "law") == "hand_arm" && c.contains_key("stiffness")) {
                    out.push(SystemCandidate { effect: e, connectors: vec![str_of(c, "name").into()], paths: vec![path(c, "stiffness")], range: [0.2, 5.0] });
                }
            }
        }
    }
    out
}

/// Relative frequency window of the MAC pairing in the diagnosis.
pub const PAIRING_WINDOW: f64 = 0.7;

/// Options of a system diagnosis.
#[derive(Debug, Clone)]
pub struct SystemDiagnoseOptions {
    /// Candidate effects.
    pub effects: Vec<SystemEffect>,
    /// Stated noise of the measured frequencies (1 sigma, percent).
    pub noise_pct: f64,
    /// Stated noise of 1 - MAC (1 sigma).
    pub mac_noise: f64,
    /// Pairs are formed among this many best single candidates.
    pub pairs_from_top: usize,
    /// Progress to stderr.
    pub verbose: bool,
}

impl Default for SystemDiagnoseOptions {
    fn default() -> Self {
        SystemDiagnoseOptions { effects: ALL_SYSTEM_EFFECTS.to_vec(), noise_pct: 0.2, mac_noise: 0.02, pairs_from_top: 3, verbose: false }
    }
}

/// One fitted candidate set.
#[derive(Debug, Clone, Serialize)]
pub struct SystemRankEntry {
    /// Candidate labels (empty: the nominal model).
    pub effects: Vec<String>,
    /// Fitted factors, per candidate.
    pub factors: Vec<f64>,
    /// Gap after the fit.
    pub gap_after: GapSummary,
    /// Chi-square of frequency and (1 - MAC) residuals over their noise.
    pub chi2: f64,
    /// Information criterion (lower is better).
    pub score: f64,
}

/// The system diagnosis (same top-level JSON keys as the part-level one).
#[derive(Debug, Clone, Serialize)]
pub struct SystemDiagnosis {
    /// System name.
    pub system: String,
    /// Gap of the nominal model.
    pub gap_before: GapSummary,
    /// Per measured mode: measured and model frequency, error, MAC.
    #[serde(rename = "where")]
    pub where_: Vec<Value>,
    /// Where the gap lies, in words.
    pub where_text: Vec<String>,
    /// The chosen effects (empty: none found), the gap after and the shrink.
    pub diagnosis: Value,
    /// All fitted sets, best first.
    pub ranking: Vec<SystemRankEntry>,
    /// Residual rows (frequencies + MACs).
    pub residuals: usize,
    /// Chi-square of the nominal model and the no-effect threshold.
    pub nominal_chi2: f64,
    /// Threshold below which the nominal gap is noise.
    pub no_effect_threshold: f64,
    /// What was left out or assumed.
    pub notes: Vec<String>,
    /// Model evaluations.
    pub evaluations: usize,
    /// Wall time (s).
    pub elapsed_s: f64,
}

struct FitOut {
    factors: Vec<f64>,
    errors: Vec<f64>,
    macs: Vec<Option<f64>>,
    errors_before: Vec<f64>,
    macs_before: Vec<Option<f64>>,
    model_before: Vec<f64>,
    evaluations: usize,
}

/// Frequency noise of each measured mode (1 sigma, percent): the stated noise, widened for a
/// heavily damped mode whose broad peak locates its pole less sharply (10 zeta, in percent:
/// 1 % at 10 % damping, a tenth of the half-power bandwidth).
fn frequency_sigma_pct(measured: &MeasuredModes, o: &SystemDiagnoseOptions) -> Vec<f64> {
    measured.modes.iter().map(|m| (o.noise_pct.powi(2) + (10.0 * m.damping_ratio.unwrap_or(0.0)).powi(2)).sqrt()).collect()
}

fn chi2(errors: &[f64], macs: &[Option<f64>], sigma: &[f64], o: &SystemDiagnoseOptions) -> f64 {
    let f: f64 = errors.iter().zip(sigma).map(|(e, s)| (e / s).powi(2)).sum();
    let m: f64 = macs.iter().flatten().map(|m| ((1.0 - m) / o.mac_noise).powi(2)).sum();
    f + m
}

fn fit(system: &Path, measured: &MeasuredModes, source: &ShapeSource, cache_dir: &Path, cands: &[&SystemCandidate], variant: &str, iterations: usize, start: Option<&[f64]>) -> anyhow::Result<FitOut> {
    let mut params: Vec<Parameter> = cands.iter().map(|c| c.parameter()).collect();
    if let Some(x0) = start {
        for (p, &x) in params.iter_mut().zip(x0) {
            p.initial = Some(x);
        }
    }
    // A loose residual tolerance: the fit is ranked against the measurement noise, so
    // iterating below a hundredth of it buys nothing.
    // A wide frequency window: a support mode of the hand moves by the square root of a
    // 2.5x stiffness change (58 %); the MAC at the sensors keeps the pairs apart.
    let popts = ParamsOptions { max_iterations: Some(iterations), residual_tolerance: Some(1e-4), frequency_window: Some(PAIRING_WINDOW), variant: Some(variant.to_string()), ..Default::default() };
    let r: SystemUpdateResult = update_system_with(system, measured, source, None, &params, &popts, system, cache_dir)?;
    Ok(FitOut {
        factors: r.base.parameters.iter().map(|p| p.r#final).collect(),
        errors: r.base.pairs.iter().map(|p| p.error_pct_after).collect(),
        macs: r.system_pairs.iter().map(|p| p.mac_after).collect(),
        errors_before: r.base.pairs.iter().map(|p| p.error_pct_before).collect(),
        macs_before: r.system_pairs.iter().map(|p| p.mac_before).collect(),
        model_before: r.base.pairs.iter().map(|p| p.model_hz_before).collect(),
        evaluations: r.base.evaluations,
    })
}

/// Start factors scanned before a single candidate's fit.
const START_SCAN: [f64; 4] = [0.4, 0.63, 1.6, 2.5];

/// Diagnose a system at rest against measured modes (with shapes at its sensors).
pub fn diagnose_system(system: &Path, measured: &MeasuredModes, source: &ShapeSource, cache_dir: &Path, opts: &SystemDiagnoseOptions) -> anyhow::Result<SystemDiagnosis> {
    let t0 = std::time::Instant::now();
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(system, e.message().trim().to_string()))?;
    let variant = base.get("operating").and_then(|o| o.get("variant")).and_then(|v| v.as_str()).unwrap_or("default").to_string();
    let cands = candidates(&base, &opts.effects, &variant);
    if cands.is_empty() {
        return Err(InputError::in_file(system, "no candidate effect applies to this system (no bearings, chuck or hand-arm connectors for the chosen effects)").into());
    }
    let log = |s: String| {
        if opts.verbose {
            eprintln!("diagnose: {s}");
        }
    };
    // Measured modes that pair with no mode of the nominal machine (a mode the sensors barely
    // see) are left out with a note instead of stopping the diagnosis.
    let mut notes = Vec::new();
    let kept_measured;
    let measured = match source {
        ShapeSource::Sensors(sensors) if !sensors.is_empty() && measured.modes.iter().all(|m| !m.shape.is_empty()) => {
            let ok = crate::updating::system::mac_pairable(system, cache_dir, measured, sensors, Some(&variant), PAIRING_WINDOW)?;
            let dropped: Vec<String> = measured.modes.iter().zip(&ok).filter(|(_, k)| !**k).map(|(m, _)| format!("{:.3} Hz", m.frequency_hz)).collect();
            if !dropped.is_empty() {
                notes.push(format!("measured modes left out (no nominal mode within the pairing window has MAC >= 0.6 at the sensors): {}", dropped.join(", ")));
            }
            kept_measured = MeasuredModes { modes: measured.modes.iter().zip(&ok).filter(|(_, k)| **k).map(|(m, _)| m.clone()).collect(), ..measured.clone() };
            if kept_measured.modes.is_empty() {
                return Err(anyhow::anyhow!("no measured mode pairs with a mode of {} at rest", system.display()));
            }
            &kept_measured
        }
        _ => measured,
    };
    // The nominal gap first (no iteration): a gap within the noise needs no candidate fits.
    let sigma = frequency_sigma_pct(measured, opts);
    let nominal = fit(system, measured, source, cache_dir, &[&cands[0]], &variant, 0, None)?;
    let mut evaluations = nominal.evaluations;
    let n = measured.modes.len() + nominal.macs_before.iter().flatten().count();
    let chi_nom = chi2(&nominal.errors_before, &nominal.macs_before, &sigma, opts);
    let threshold = no_effect_threshold(n);
    let mut entries: Vec<(Vec<usize>, FitOut)> = Vec::new();
    if chi_nom > threshold {
        // Single candidates are independent: two fits at a time (each evaluates serially).
        let singles: Vec<FitOut> = cands
            .par_iter()
            .map(|c| {
                log(format!("fitting {}", c.label()));
                // A coarse log scan of the factor first, the Levenberg-Marquardt fit from its
                // best point: from 1 the fit can stall on the way to a factor of 2 or more
                // (a stiffer housing swaps which mode pairs with which, and the first steps
                // go the wrong way).
                let mut best = (1.0, chi_nom);
                let mut scanned = 0;
                for f in START_SCAN {
                    if f < c.range[0] || f > c.range[1] {
                        continue;
                    }
                    // A scan point where a measured mode finds no partner (the factor moved
                    // a mode out of the pairing window) is no start: skipped.
                    let Ok(e) = fit(system, measured, source, cache_dir, &[c], &variant, 0, Some(&[f])) else { continue };
                    scanned += e.evaluations;
                    let x = chi2(&e.errors, &e.macs, &sigma, opts);
                    if x < best.1 {
                        best = (f, x);
                    }
                }
                let mut out = fit(system, measured, source, cache_dir, &[c], &variant, 8, Some(&[best.0]))?;
                out.evaluations += scanned;
                // The gap before is the nominal one whatever the start.
                out.errors_before = nominal.errors_before.clone();
                out.macs_before = nominal.macs_before.clone();
                out.model_before = nominal.model_before.clone();
                Ok(out)
            })
            .collect::<anyhow::Result<_>>()?;
        evaluations += singles.iter().map(|f| f.evaluations).sum::<usize>();
        let mut ranked: Vec<(usize, f64)> = singles.iter().enumerate().map(|(i, f)| (i, chi2(&f.errors, &f.macs, &sigma, opts))).collect();
        ranked.sort_by(|a, b| a.1.total_cmp(&b.1));
        // A single effect down to the noise (chi-square <= n) cannot be beaten by a pair
        // under the criterion's floor: pairs are fitted only when none gets there.
        if ranked[0].1 > n as f64 {
            let top: Vec<usize> = ranked.iter().take(opts.pairs_from_top).map(|r| r.0).collect();
            for (a, &i) in top.iter().enumerate() {
                for &j in &top[a + 1..] {
                    log(format!("fitting {} + {}", cands[i].label(), cands[j].label()));
                    let start = [singles[i].factors[0], 1.0];
                    let f = fit(system, measured, source, cache_dir, &[&cands[i], &cands[j]], &variant, 10, Some(&start))?;
                    evaluations += f.evaluations;
                    entries.push((vec![i, j], f));
                }
            }
        }
        for (i, f) in singles.into_iter().enumerate() {
            entries.push((vec![i], f));
        }
    }
    let nominal_errors = nominal.errors_before.clone();
    let nominal_macs = nominal.macs_before.clone();
    let model_before = nominal.model_before.clone();
    let mut ranking: Vec<SystemRankEntry> = vec![SystemRankEntry { effects: vec![], factors: vec![], gap_after: GapSummary::of(&nominal_errors, &nominal_macs), chi2: chi_nom, score: score(chi_nom, n, 0) }];
    for (set, f) in &entries {
        let c = chi2(&f.errors, &f.macs, &sigma, opts);
        ranking.push(SystemRankEntry { effects: set.iter().map(|&i| cands[i].label()).collect(), factors: f.factors.clone(), gap_after: GapSummary::of(&f.errors, &f.macs), chi2: c, score: score(c, n, set.len()) });
    }
    ranking.sort_by(|a, b| a.score.total_cmp(&b.score));
    let gap_before = GapSummary::of(&nominal_errors, &nominal_macs);
    // The nominal model is kept when its gap is noise, or when nothing scores better.
    let winner = if chi_nom <= threshold { ranking.iter().find(|r| r.effects.is_empty()).unwrap_or(&ranking[0]).clone() } else { ranking[0].clone() };
    let effects: Vec<Value> = winner
        .effects
        .iter()
        .zip(&winner.factors)
        .map(|(label, &fac)| {
            let c = cands.iter().find(|c| &c.label() == label).expect("ranked label is a candidate");
            json!({
                "name": c.effect.name(),
                "parameters": {"relative_change": fac - 1.0, "factor": fac},
                "location": {"connectors": c.connectors},
            })
        })
        .collect();
    let shrink = if gap_before.frequency_rms_pct > 0.0 { 100.0 * (1.0 - winner.gap_after.frequency_rms_pct / gap_before.frequency_rms_pct) } else { 0.0 };
    let where_: Vec<Value> = measured
        .modes
        .iter()
        .zip(&model_before)
        .zip(nominal_errors.iter().zip(&nominal_macs))
        .map(|((m, &g), (&e, mac))| json!({"measured_hz": m.frequency_hz, "model_hz": g, "error_pct": e, "mac": mac, "type": m.mode_type.clone().unwrap_or_else(|| "system".into())}))
        .collect();
    let mut where_text = Vec::new();
    if let Some((k, e)) = nominal_errors.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())) {
        where_text.push(format!("largest frequency gap {e:+.2} % at the measured mode {:.2} Hz", measured.modes[k].frequency_hz));
    }
    if let Some((k, m)) = nominal_macs.iter().enumerate().filter_map(|(k, m)| m.map(|v| (k, v))).min_by(|a, b| a.1.total_cmp(&b.1)) {
        where_text.push(format!("lowest MAC {m:.3} at the measured mode {:.2} Hz", measured.modes[k].frequency_hz));
    }
    let diagnosis = json!({
        "effects": effects,
        "gap_after": winner.gap_after,
        "shrink_pct": shrink,
    });
    Ok(SystemDiagnosis {
        system: system.display().to_string(),
        gap_before,
        where_,
        where_text,
        diagnosis,
        ranking,
        residuals: n,
        nominal_chi2: chi_nom,
        no_effect_threshold: threshold,
        notes,
        evaluations,
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}

/// Text report of a system diagnosis.
pub fn format_system_diagnosis(d: &SystemDiagnosis) -> String {
    let mut s = String::new();
    let g = &d.gap_before;
    let _ = writeln!(s, "system {}: gap before {:.3} % RMS, {:.3} % max, mean MAC {}", d.system, g.frequency_rms_pct, g.frequency_max_pct, g.mac_mean.map_or("-".into(), |m| format!("{m:.4}")));
    for w in &d.where_text {
        let _ = writeln!(s, "  {w}");
    }
    let _ = writeln!(s, "  nominal chi-square {:.1} over {} residuals (no-effect threshold {:.1})", d.nominal_chi2, d.residuals, d.no_effect_threshold);
    let eff = d.diagnosis["effects"].as_array().cloned().unwrap_or_default();
    if eff.is_empty() {
        let _ = writeln!(s, "diagnosis: no unmodelled effect found");
    } else {
        for e in &eff {
            let _ = writeln!(s, "diagnosis: {} at {}, factor {:.4}", e["name"].as_str().unwrap_or(""), e["location"]["connectors"], e["parameters"]["factor"].as_f64().unwrap_or(f64::NAN));
        }
    }
    let _ = writeln!(s, "  gap after {:.3} % RMS (shrink {:.1} %)", d.diagnosis["gap_after"]["frequency_rms_pct"].as_f64().unwrap_or(f64::NAN), d.diagnosis["shrink_pct"].as_f64().unwrap_or(f64::NAN));
    let _ = writeln!(s, "ranking (score, chi-square, RMS after):");
    for r in d.ranking.iter().take(8) {
        let name = if r.effects.is_empty() { "(nominal)".to_string() } else { r.effects.join(" + ") };
        let _ = writeln!(s, "  {:>10.2}  {:>10.1}  {:>7.3} %  {name}", r.score, r.chi2, r.gap_after.frequency_rms_pct);
    }
    for n in &d.notes {
        let _ = writeln!(s, "note: {n}");
    }
    let _ = writeln!(s, "{} evaluations, {:.1} s", d.evaluations, d.elapsed_s);
    s
}

/// `rotorcms diagnose SYSTEM.toml --measured FILE`: the at-rest diagnosis of a system file.
pub fn diagnose_system_command(system: &Path, measured_path: &Path, effects: Option<&str>, noise_pct: Option<f64>, json_out: Option<&Path>, cache_dir: &Path) -> anyhow::Result<SystemDiagnosis> {
    let mut opts = SystemDiagnoseOptions { verbose: std::env::var_os("ROTORCMS_VERBOSE").is_some(), ..Default::default() };
    if let Some(e) = effects {
        opts.effects = SystemEffect::parse_list(e)?;
    }
    if let Some(n) = noise_pct {
        opts.noise_pct = n;
    }
    let meas = crate::updating::read_measurement(measured_path)?;
    if meas.modes.modes.is_empty() {
        return Err(InputError::in_file(measured_path, "no measured modes to diagnose against").into());
    }
    let source = ShapeSource::of_measured(measured_path, None)?;
    let d = diagnose_system(system, &meas.modes, &source, cache_dir, &opts)?;
    if let Some(j) = json_out {
        let text = serde_json::to_string_pretty(&d)?;
        crate::atomic_write::write_atomic(j, text.as_bytes())?;
    }
    Ok(d)
}
