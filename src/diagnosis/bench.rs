//! The withheld-effect benchmark at part level (`rotorcms diagnose-bench`): truth from a finer
//! mesh (refinement + 1) of a small core-bit-like part (a thin steel tube with a thick aluminium
//! connecting end) with a randomly drawn effect and size (or none), 0.5 % noise on the
//! frequencies, the mass weighed with 0.2 % noise, the lowest modes only; the effect is hidden,
//! the nominal coarse model diagnosed, and the result scored.

use super::effects::{ALL_EFFECTS, EffectKind, PartContext};
use super::{DiagnoseOptions, Diagnosis, diagnose_prepared, prepare};
use crate::ema::{MeasuredMode, MeasuredModes};
use crate::mesh::generators::{PartDefinition, parse_part_toml};
use crate::updating::UpdateMeasurement;
use anyhow::Context;
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

/// The benchmark part (coarse nominal model).
pub const BENCH_PART: &str = r#"
[part]
kind = "stepped_shaft"
name = "bench_bit"
n_circumferential = 12
radial_element_size = 0.004
axial_element_size = 0.02

[[part.segment]]
name = "CONNECTING_END"
outer_diameter = 0.048
inner_diameter = 0.032
length = 0.06
material = "aluminium"

[[part.segment]]
name = "TUBE"
outer_diameter = 0.040
inner_diameter = 0.032
length = 0.24
material = "steel"

[[material]]
name = "steel"
youngs_modulus = 210e9
poisson_ratio = 0.3
density = 7850.0

[[material]]
name = "aluminium"
youngs_modulus = 70e9
poisson_ratio = 0.33
density = 2700.0
"#;

/// Measured modes used: the lowest this many (collapsed) modes of the truth.
pub const BENCH_MODES: usize = 9;

/// Small deterministic generator (splitmix64) so a seed reproduces a run without a new crate.
pub struct Rng(u64);

impl Rng {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    /// +1 or -1.
    pub fn sign(&mut self) -> f64 {
        if self.uniform() < 0.5 { -1.0 } else { 1.0 }
    }
}

/// A drawn truth.
#[derive(Debug, Clone, Serialize)]
pub struct Truth {
    /// The effect (None: no effect).
    pub effect: Option<EffectKind>,
    /// Its parameter values (as in `PartContext::params`).
    pub values: Vec<f64>,
}

/// Draw an effect and its size from the library priors (each class, none included, equally likely).
pub fn draw(rng: &mut Rng, ctx: &PartContext) -> Truth {
    let k = ((rng.uniform() * 6.0) as usize).min(5);
    let l = ctx.length();
    let (effect, values) = match k {
        0 => (None, vec![]),
        1 => (Some(EffectKind::YoungsModulus), vec![1.0 + rng.sign() * rng.range(0.02, 0.06)]),
        2 => (Some(EffectKind::Density), vec![1.0 + rng.sign() * rng.range(0.02, 0.06)]),
        3 => (Some(EffectKind::OuterDiameter), vec![ctx.outer_diameter + rng.sign() * rng.range(0.0003, 0.001)]),
        4 => (Some(EffectKind::AddedMass), vec![ctx.mass_kg * rng.range(0.02, 0.06), ctx.z_min + l * rng.range(0.1, 0.9)]),
        _ => (Some(EffectKind::LocalStiffnessLoss), vec![rng.range(0.3, 0.7), ctx.z_min + l * rng.range(0.15, 0.85)]),
    };
    Truth { effect, values }
}

/// One scored case.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Case number.
    pub case: usize,
    /// Truth effect name ("none").
    pub truth: String,
    /// Truth parameter values.
    pub truth_values: Vec<f64>,
    /// Diagnosed effect names joined by '+' ("none").
    pub diagnosed: String,
    /// Right effect set.
    pub right_effect: bool,
    /// For local effects diagnosed right: |z_fit - z_true| (m).
    pub location_error_m: Option<f64>,
    /// Gap before (RMS %, corrected) and shrink (%).
    pub gap_before_rms_pct: f64,
    /// Shrink percent.
    pub shrink_pct: f64,
    /// Wall time of the diagnosis (s).
    pub seconds: f64,
}

/// The benchmark result.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    /// Cases.
    pub cases: Vec<CaseResult>,
    /// Row/column labels of the confusion matrix.
    pub labels: Vec<String>,
    /// confusion[truth][diagnosed] counts (last column: a pair of effects).
    pub confusion: Vec<Vec<usize>>,
    /// Share of cases with the right effect set.
    pub right_effect_rate: f64,
    /// Share of local-effect cases (right effect) located within 20 mm.
    pub location_rate: Option<f64>,
    /// Share of effect cases whose gap shrank by at least 80 %.
    pub shrink_rate: Option<f64>,
    /// Share of no-effect cases with no effect claimed.
    pub no_effect_rate: Option<f64>,
    /// Seed.
    pub seed: u64,
}

fn name_of(e: Option<EffectKind>) -> String {
    e.map(|e| e.name().to_string()).unwrap_or_else(|| "none".into())
}

/// The measured modes of a truth mesh: the lowest `BENCH_MODES`, frequencies with relative noise
/// `noise` (1 sigma), types from the truth's classification, mass weighed with 0.2 % noise.
fn measure(truth: &super::gap::Evaluation, rng: &mut Rng, noise: f64) -> UpdateMeasurement {
    let modes: Vec<MeasuredMode> = truth
        .modes
        .iter()
        .filter(|m| m.kind != "other")
        .take(BENCH_MODES)
        .map(|m| MeasuredMode {
            frequency_hz: m.frequency_hz * (1.0 + noise * rng.normal()),
            damping_ratio: None,
            mode_type: Some(m.kind.clone()),
            order: Some(m.order as u32),
            shape: Vec::new(),
        })
        .collect();
    let mut modes = modes;
    modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    UpdateMeasurement { modes: MeasuredModes { modes, dofs: Vec::new(), node_coords: Vec::new() }, mass_kg: Some(truth.mass_kg * (1.0 + 0.002 * rng.normal())), weights: None }
}

/// Run `cases` cases from `seed`; `progress` receives a line per case; the JSON (when asked)
/// is rewritten after every case so an interrupted run keeps its cases.
pub fn run_bench(cases: usize, seed: u64, progress: &dyn Fn(&str), json: Option<&Path>) -> anyhow::Result<BenchResult> {
    let def: PartDefinition = parse_part_toml(BENCH_PART, Path::new("bench_part.toml"))?;
    let mut fine_def = def.clone();
    fine_def.refinement = def.refinement + 1;
    let nominal_ctx = PartContext::new(&def)?;
    let mut fine_ctx = PartContext::new(&fine_def)?;
    // The same physical effect in the truth: band widths from the nominal element size.
    fine_ctx.axial_element = nominal_ctx.axial_element;
    let mut rng = Rng::new(seed);
    // The frequency range: the truth's lowest modes (nominal fine model, with margin for effects).
    let probe = super::gap::evaluate(&fine_ctx.build(&[], &[])?, 40_000.0, false)?;
    let fmax_meas = probe.modes.iter().filter(|m| m.kind != "other").take(BENCH_MODES).map(|m| m.frequency_hz).fold(0.0, f64::max);
    let prep = prepare(&def, 1.1 * fmax_meas)?;
    let opts = DiagnoseOptions::default();
    let mut out = Vec::new();
    for c in 0..cases {
        let truth = draw(&mut rng, &nominal_ctx);
        let (effs, vals): (Vec<EffectKind>, Vec<Vec<f64>>) = match truth.effect {
            Some(e) => (vec![e], vec![truth.values.clone()]),
            None => (vec![], vec![]),
        };
        let t0 = std::time::Instant::now();
        let tmesh = fine_ctx.build(&effs, &vals).with_context(|| format!("case {c}: truth mesh"))?;
        let tev = super::gap::evaluate(&tmesh, 1.3 * 1.1 * fmax_meas, false).with_context(|| format!("case {c}: truth modal analysis"))?;
        let meas = measure(&tev, &mut rng, opts.noise_pct / 100.0);
        let d: Diagnosis = match diagnose_prepared(&prep, &meas, &opts) {
            Ok(d) => d,
            Err(e) => {
                progress(&format!("case {c}: diagnosis failed: {e:#}"));
                continue;
            }
        };
        let diagnosed: Vec<String> = d.diagnosis.effects.iter().map(|e| e.name.clone()).collect();
        let dname = if diagnosed.is_empty() { "none".to_string() } else { diagnosed.join("+") };
        let tname = name_of(truth.effect);
        let right = dname == tname;
        let location_error_m = match (truth.effect, right) {
            (Some(e), true) if e.is_local() => {
                let key = if e == EffectKind::AddedMass { "z_m" } else { "z_centre_m" };
                d.diagnosis.effects[0].parameters.get(key).and_then(|v| v.as_f64()).map(|z| (z - truth.values[1]).abs())
            }
            _ => None,
        };
        let r = CaseResult {
            case: c,
            truth: tname,
            truth_values: truth.values.clone(),
            diagnosed: dname,
            right_effect: right,
            location_error_m,
            gap_before_rms_pct: d.gap_before.frequency_rms_pct,
            shrink_pct: d.diagnosis.shrink_pct,
            seconds: t0.elapsed().as_secs_f64(),
        };
        progress(&format!(
            "case {c:>3}: truth {:<22} diagnosed {:<34} {} gap {:.2} % shrink {:.0} %{} ({:.1} s, {} evaluations)",
            r.truth,
            r.diagnosed,
            if r.right_effect { "RIGHT" } else { "wrong" },
            r.gap_before_rms_pct,
            r.shrink_pct,
            r.location_error_m.map(|z| format!(" dz {:.1} mm", 1e3 * z)).unwrap_or_default(),
            r.seconds,
            d.evaluations
        ));
        out.push(r);
        if let Some(j) = json {
            let text = serde_json::to_string_pretty(&score(out.clone(), seed))?;
            crate::atomic_write::write_atomic(j, text.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
        }
    }
    Ok(score(out, seed))
}

/// Confusion matrix and rates of scored cases.
pub fn score(cases: Vec<CaseResult>, seed: u64) -> BenchResult {
    let mut labels: Vec<String> = vec!["none".into()];
    labels.extend(ALL_EFFECTS.iter().map(|e| e.name().to_string()));
    let ncol = labels.len() + 1;
    let mut confusion = vec![vec![0usize; ncol]; labels.len()];
    for c in &cases {
        let row = labels.iter().position(|l| *l == c.truth).unwrap_or(0);
        let col = labels.iter().position(|l| *l == c.diagnosed).unwrap_or(ncol - 1);
        confusion[row][col] += 1;
    }
    let rate = |v: Vec<bool>| (!v.is_empty()).then(|| v.iter().filter(|&&b| b).count() as f64 / v.len() as f64);
    let right_effect_rate = rate(cases.iter().map(|c| c.right_effect).collect()).unwrap_or(0.0);
    let location_rate = rate(cases.iter().filter_map(|c| c.location_error_m).map(|z| z <= 0.020).collect());
    let shrink_rate = rate(cases.iter().filter(|c| c.truth != "none").map(|c| c.shrink_pct >= 80.0).collect());
    let no_effect_rate = rate(cases.iter().filter(|c| c.truth == "none").map(|c| c.diagnosed == "none").collect());
    BenchResult { cases, labels, confusion, right_effect_rate, location_rate, shrink_rate, no_effect_rate, seed }
}

/// Text of the confusion matrix and the rates.
pub fn format_bench(b: &BenchResult) -> String {
    let mut s = String::new();
    let mut cols = b.labels.clone();
    cols.push("pair".into());
    let _ = writeln!(s, "confusion matrix ({} cases, seed {}): rows truth, columns diagnosed", b.cases.len(), b.seed);
    let _ = write!(s, "{:<22}", "");
    for c in &cols {
        let _ = write!(s, " {:>8}", &c[..c.len().min(8)]);
    }
    let _ = writeln!(s);
    for (l, row) in b.labels.iter().zip(&b.confusion) {
        let _ = write!(s, "{l:<22}");
        for v in row {
            let _ = write!(s, " {v:>8}");
        }
        let _ = writeln!(s);
    }
    let pct = |x: Option<f64>| x.map(|v| format!("{:.0} %", 100.0 * v)).unwrap_or_else(|| "-".into());
    let _ = writeln!(s, "right effect set: {}", pct(Some(b.right_effect_rate)));
    let _ = writeln!(s, "local effects located within 20 mm (of those named right): {}", pct(b.location_rate));
    let _ = writeln!(s, "gap shrunk >= 80 % (effect cases): {}", pct(b.shrink_rate));
    let _ = writeln!(s, "no effect claimed (no-effect cases): {}", pct(b.no_effect_rate));
    s
}

/// `rotorcms diagnose-bench [--cases N] [--seed S] [--json OUT]`.
pub fn bench_command(cases: usize, seed: u64, json: Option<&Path>) -> anyhow::Result<BenchResult> {
    if cases == 0 {
        return Err(crate::error::InputError::Entity("--cases 0: need at least one case".into()).into());
    }
    run_bench(cases, seed, &|l| eprintln!("{l}"), json)
}
