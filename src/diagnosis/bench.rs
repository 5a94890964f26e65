//! The withheld-effect benchmark at part level (`rotorcms diagnose-bench`): truth from a finer
//! mesh of a small core-bit-like part (a thin steel tube with a thick aluminium connecting end)
//! with a randomly drawn effect and size (or none); the effect is hidden, the nominal coarse
//! model diagnosed, and the result scored.
//!
//! Two settings. `frf` (default, the acceptance's): FRFs at 30 triaxial points for three
//! excitation DOFs are synthesized from the truth modes (modal superposition, modal damping
//! 0.05-0.5 %), with 0.5 % complex noise and a 1 % calibration gain per channel; the modes are
//! identified by the crate's pLSCF + LSFD, typed from their identified shapes, and the noise
//! the diagnosis assumes comes from the identification. `modes`: the truth frequencies with
//! 0.5 % noise and the truth's types (the older, harsher setting). Both give the mass weighed
//! with 0.2 % noise.

use super::effects::{ALL_EFFECTS, EffectKind, PartContext};
use super::{DiagnoseOptions, Diagnosis, diagnose_prepared, prepare};
use crate::ema::identify::{FrfKind, IdentifyOptions, identify};
use crate::ema::synth::{Measurement, ModalModel, synthesize};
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
    /// The generator of one bench case's measurement noise, independent of the generator
    /// that draws the cases: drawn from that one, the noise of case k would shift the draws
    /// of case k + 1 by its own count, which correlates the class sequence with the noise.
    pub fn for_case(seed: u64, case: usize) -> Self {
        Rng::new(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ (case as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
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
    /// Wall time of the case: truth, measurement and diagnosis (s).
    pub seconds: f64,
    /// The FRF path of the case (FRF setting only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frf: Option<FrfCaseInfo>,
}

/// A case whose identification or diagnosis failed: scored as wrong, no shrink.
fn failed_case(c: usize, truth: &Truth, seconds: f64, frf: Option<FrfCaseInfo>) -> CaseResult {
    CaseResult {
        case: c,
        truth: name_of(truth.effect),
        truth_values: truth.values.clone(),
        diagnosed: "failed".into(),
        right_effect: false,
        location_error_m: None,
        gap_before_rms_pct: f64::NAN,
        shrink_pct: 0.0,
        seconds,
        frf,
    }
}

/// The benchmark result.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    /// Cases.
    pub cases: Vec<CaseResult>,
    /// Row/column labels of the confusion matrix.
    pub labels: Vec<String>,
    /// confusion[truth][diagnosed] counts (last two columns: a pair of effects, a failed case).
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
    /// How the measurement was made.
    pub setting: Setting,
    /// Wall time of the whole run (s; 0 until it ends).
    pub seconds: f64,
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

/// How the benchmark's "measurement" is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Setting {
    /// FRFs synthesized from the truth modes, identified by pLSCF + LSFD, typed from shapes.
    Frf,
    /// Truth frequencies with relative noise and the truth's types.
    Modes,
}

impl Setting {
    /// Parse `frf` or `modes`.
    pub fn parse(s: &str) -> Result<Self, crate::error::InputError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "frf" => Ok(Setting::Frf),
            "modes" => Ok(Setting::Modes),
            _ => Err(crate::error::InputError::Entity(format!("--setting '{s}': expected 'frf' or 'modes'"))),
        }
    }
}

/// The benchmark's FRF test (the acceptance's setting).
#[derive(Debug, Clone)]
pub struct FrfTest {
    /// Measurement stations along the part.
    pub stations: usize,
    /// Triaxial points per station, equally spaced around (6 resolve wave numbers 0..2).
    pub around: usize,
    /// Excitation DOFs: (station, point around, direction 1..3).
    pub inputs: Vec<(usize, usize, i64)>,
    /// FRF noise, 1 sigma relative to |H| (complex).
    pub noise: f64,
    /// Calibration gain error per channel, 1 sigma.
    pub calibration_sd: f64,
    /// Modal damping ratios are drawn log-uniformly in this range.
    pub damping: (f64, f64),
    /// Line spacing (Hz).
    pub df_hz: f64,
}

impl Default for FrfTest {
    fn default() -> Self {
        // Tangential at the connecting end (torsion: every torsion mode moves at a free end),
        // X at two stations of the thin tube (radial at 0 deg, half radial half tangential at
        // 60 deg: bending and ovalization, two axial positions so no mode sits on a node of
        // both), axial near the free end (longitudinal).
        FrfTest { stations: 5, around: 6, inputs: vec![(0, 0, 2), (3, 0, 1), (4, 1, 1), (4, 0, 3)], noise: 0.005, calibration_sd: 0.01, damping: (0.0005, 0.005), df_hz: 1.25 }
    }
}

/// What the FRF path saw in one case (for the report; the diagnosis never sees the truth).
#[derive(Debug, Clone, Default, Serialize)]
pub struct FrfCaseInfo {
    /// Modes identified in the band.
    pub identified: usize,
    /// Truth (collapsed) modes in the band.
    pub truth_in_band: usize,
    /// Identified modes whose type from the shapes differs from the truth mode nearest in frequency.
    pub typing_mismatches: usize,
    /// RMS of (identified - nearest truth) / truth frequency, percent.
    pub frequency_error_rms_pct: f64,
    /// Noise the diagnosis assumed (from the identification), percent.
    pub noise_pct: f64,
    /// Identified types in frequency order.
    pub types: Vec<String>,
    /// Truth modes in the band with no identified mode within 0.5 % ("kind@Hz").
    pub missed: Vec<String>,
    /// Wall time of synthesis, identification and typing (s).
    pub seconds: f64,
}

/// Sensor nodes of the truth mesh: the outer-surface node nearest to each of `stations` x
/// `around` target points (stations at the centres of equal axial shares of the part).
fn sensor_nodes(mesh: &crate::mesh::Mesh, ctx: &PartContext, t: &FrfTest) -> Vec<usize> {
    let rmax = mesh.coords.iter().map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt()).fold(0.0, f64::max);
    let mut out = Vec::new();
    for s in 0..t.stations {
        let z = ctx.z_min + ctx.length() * (s as f64 + 0.5) / t.stations as f64;
        for a in 0..t.around {
            let th = std::f64::consts::TAU * a as f64 / t.around as f64;
            let target = [2.0 * rmax * th.cos(), 2.0 * rmax * th.sin(), z];
            let d = |p: &[f64; 3]| (0..3).map(|k| (p[k] - target[k]).powi(2)).sum::<f64>();
            let n = (0..mesh.coords.len()).min_by(|&i, &j| d(&mesh.coords[i]).total_cmp(&d(&mesh.coords[j]))).unwrap_or(0);
            out.push(n);
        }
    }
    out
}

/// The modal model of a truth's modes at the measured DOFs (outputs, inputs), with a
/// log-uniform modal damping ratio in `damping` drawn per collapsed mode (the members of a
/// double mode share it).
pub fn truth_modal_model(truth: &super::gap::Evaluation, out_index: &[usize], in_index: &[usize], damping: (f64, f64), rng: &mut Rng) -> ModalModel {
    let mut zeta = vec![0.0; truth.shapes.len()];
    for m in &truth.modes {
        let z = (damping.0.ln() + (damping.1 / damping.0).ln() * rng.uniform()).exp();
        for &j in &m.members {
            if j < zeta.len() {
                zeta[j] = z;
            }
        }
    }
    ModalModel {
        frequency_hz: truth.raw_frequencies_hz.clone(),
        damping_ratio: zeta,
        at_outputs: truth.shapes.iter().map(|u| out_index.iter().map(|&i| u[i]).collect()).collect(),
        at_inputs: truth.shapes.iter().map(|u| in_index.iter().map(|&i| u[i]).collect()).collect(),
    }
}

/// The FRF measurement of a truth: synthesize, identify, type. Returns the measured modes
/// (with shapes, damping and types), the noise (percent) the identification supports, and
/// the report of the case.
fn measure_frf(tmesh: &crate::mesh::Mesh, truth: &super::gap::Evaluation, ctx: &PartContext, band: (f64, f64), test: &FrfTest, rng: &mut Rng) -> anyhow::Result<(MeasuredModes, f64, FrfCaseInfo)> {
    let t0 = std::time::Instant::now();
    let nodes = sensor_nodes(tmesh, ctx, test);
    let mut outputs = Vec::new();
    let mut out_index = Vec::new();
    for (k, &n) in nodes.iter().enumerate() {
        for d in 1..=3 {
            outputs.push(((k + 1) as i64, d as i64));
            out_index.push(3 * n + d - 1);
        }
    }
    let inputs: Vec<(i64, i64)> = test.inputs.iter().map(|&(s, a, d)| (((s * test.around + a) + 1) as i64, d)).collect();
    let in_index: Vec<usize> = test.inputs.iter().map(|&(s, a, d)| 3 * nodes[s * test.around + a] + d as usize - 1).collect();
    let model = truth_modal_model(truth, &out_index, &in_index, test.damping, rng);
    let nl = ((band.1 - band.0) / test.df_hz).floor() as usize + 1;
    let meas = Measurement {
        freq_hz: (0..nl).map(|k| band.0 + k as f64 * test.df_hz).collect(),
        outputs,
        inputs,
        kind: FrfKind::Accelerance,
        noise: test.noise,
        calibration_sd: test.calibration_sd,
        node_coords: nodes.iter().enumerate().map(|(k, &n)| ((k + 1) as u64, tmesh.coords[n])).collect(),
    };
    let (set, _gains) = synthesize(&model, &meas, &mut || rng.normal())?;
    let id = identify(&set, &IdentifyOptions { band: Some(band), ..frf_identify_options() })?;
    let mut mm = MeasuredModes {
        modes: id.modes.iter().map(|m| MeasuredMode { frequency_hz: m.frequency_hz, damping_ratio: Some(m.damping_ratio), mode_type: None, order: None, shape: m.shape.clone() }).collect(),
        dofs: id.outputs.clone(),
        node_coords: meas.node_coords.clone(),
    };
    crate::ema::typing::type_measured(&mut mm, None);
    let noise_pct = identified_noise_pct(&id);
    // Report only: compare with the truth.
    let in_band: Vec<&crate::updating::pairing::ModelMode> = truth.modes.iter().filter(|m| m.frequency_hz >= band.0 && m.frequency_hz <= band.1).collect();
    let mut info = FrfCaseInfo { identified: mm.modes.len(), truth_in_band: in_band.len(), noise_pct, ..Default::default() };
    let mut e2 = 0.0;
    for m in &mm.modes {
        if let Some(t) = in_band.iter().min_by(|a, b| (a.frequency_hz - m.frequency_hz).abs().total_cmp(&(b.frequency_hz - m.frequency_hz).abs())) {
            e2 += ((m.frequency_hz - t.frequency_hz) / t.frequency_hz).powi(2);
            if m.mode_type.as_deref() != Some(t.kind.as_str()) {
                info.typing_mismatches += 1;
            }
        }
        info.types.push(m.mode_type.clone().unwrap_or_else(|| "?".into()));
    }
    info.frequency_error_rms_pct = 100.0 * (e2 / mm.modes.len().max(1) as f64).sqrt();
    for t in &in_band {
        if !mm.modes.iter().any(|m| (m.frequency_hz - t.frequency_hz).abs() <= 0.005 * t.frequency_hz) {
            info.missed.push(format!("{}@{:.0}", t.kind, t.frequency_hz));
        }
    }
    info.seconds = t0.elapsed().as_secs_f64();
    Ok((mm, noise_pct, info))
}

/// Identification options of the FRF setting: model orders up to 24 (three references), a
/// stability tolerance of 0.5 % in frequency (so two modes 0.5 % apart stay two modes).
pub fn frf_identify_options() -> IdentifyOptions {
    IdentifyOptions { max_order: 24, tol_f: 0.005, ..Default::default() }
}

/// Noise floor of identified frequencies assumed by the diagnosis, percent: the RMS over the
/// identified modes of the relative scatter of each mode's stable poles over the model orders
/// (`IdentifiedMode::frequency_scatter`), not below [`FRF_NOISE_FLOOR_PCT`].
pub fn identified_noise_pct(id: &crate::ema::identify::Identification) -> f64 {
    let n = id.modes.len().max(1) as f64;
    let rms = (id.modes.iter().map(|m| m.frequency_scatter.powi(2)).sum::<f64>() / n).sqrt();
    (100.0 * rms).max(FRF_NOISE_FLOOR_PCT)
}

/// Lowest frequency noise (percent) the diagnosis assumes for identified modes.
pub const FRF_NOISE_FLOOR_PCT: f64 = 0.01;

/// Options of a benchmark run.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Cases.
    pub cases: usize,
    /// Seed.
    pub seed: u64,
    /// How the measurement is made.
    pub setting: Setting,
    /// Truth refinement (None: the nominal's refinement + 1).
    pub truth_refinement: Option<usize>,
    /// The FRF test.
    pub frf: FrfTest,
    /// Candidate effects the diagnosis may name (default: the whole part-level library).
    pub effects: Vec<EffectKind>,
    /// Diagnose only these case numbers (None: all). The other cases are still drawn and
    /// measured, so that a listed case gets the same truth and noise as in a full run.
    pub only: Option<Vec<usize>>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions { cases: 12, seed: 1, setting: Setting::Frf, truth_refinement: None, frf: FrfTest::default(), effects: ALL_EFFECTS.to_vec(), only: None }
    }
}

/// What every case of a run shares: the nominal and truth contexts, the band and the prepared
/// nominal model (its refined solve is the expensive part).
pub struct BenchSetup {
    /// Nominal (diagnosed) part context.
    pub nominal: PartContext,
    /// Truth part context (finer mesh; band widths from the nominal element size).
    pub truth: PartContext,
    /// FRF band (Hz).
    pub band: (f64, f64),
    /// Highest frequency measured (Hz).
    pub fmax_meas: f64,
    /// Prepared nominal model.
    pub prep: super::Prepared,
    /// The options.
    pub options: BenchOptions,
}

impl BenchSetup {
    /// Set a run up.
    pub fn new(bo: &BenchOptions) -> anyhow::Result<Self> {
        let def: PartDefinition = parse_part_toml(BENCH_PART, Path::new("bench_part.toml"))?;
        let mut fine_def = def.clone();
        fine_def.refinement = bo.truth_refinement.unwrap_or(def.refinement + 1);
        if fine_def.refinement <= def.refinement {
            return Err(crate::error::InputError::Entity(format!("--truth-refinement {}: must be finer than the diagnosed refinement {}", fine_def.refinement, def.refinement)).into());
        }
        let nominal = PartContext::new(&def)?;
        let mut truth = PartContext::new(&fine_def)?;
        // The same physical effect in the truth: band widths from the nominal element size.
        truth.axial_element = nominal.axial_element;
        // The frequency range: the truth's lowest modes (nominal fine model).
        let probe = super::gap::evaluate(&truth.build(&[], &[])?, 40_000.0, false)?;
        let typed: Vec<f64> = probe.modes.iter().filter(|m| m.kind != "other").map(|m| m.frequency_hz).collect();
        let mut fmax_meas = typed.iter().take(BENCH_MODES).copied().fold(0.0, f64::max);
        // The FRF band: from 0.7 f1 to midway between the last measured mode and the next one
        // of the nominal truth (the same band for every case; what an effect moves out is lost).
        let band = (0.7 * typed.first().copied().unwrap_or(100.0), 0.5 * (fmax_meas + typed.get(BENCH_MODES).copied().unwrap_or(1.1 * fmax_meas)));
        if bo.setting == Setting::Frf {
            fmax_meas = band.1;
        }
        let prep = prepare(&def, 1.1 * fmax_meas)?;
        Ok(BenchSetup { nominal, truth, band, fmax_meas, prep, options: bo.clone() })
    }

    /// Run one case: truth, measurement, diagnosis, score. A failed identification or
    /// diagnosis is a wrong case (reported through `progress`).
    pub fn case(&self, c: usize, truth: &Truth, rng: &mut Rng, progress: &dyn Fn(&str)) -> anyhow::Result<CaseResult> {
        self.case_if(c, truth, rng, progress, true).map(|r| r.unwrap_or_else(|| failed_case(c, truth, 0.0, None)))
    }

    /// `case`, or only its measurement (the draws it takes from `rng`) when `diagnose` is false.
    fn case_if(&self, c: usize, truth: &Truth, rng: &mut Rng, progress: &dyn Fn(&str), diagnose: bool) -> anyhow::Result<Option<CaseResult>> {
        let bo = &self.options;
        let (effs, vals): (Vec<EffectKind>, Vec<Vec<f64>>) = match truth.effect {
            Some(e) => (vec![e], vec![truth.values.clone()]),
            None => (vec![], vec![]),
        };
        let t0 = std::time::Instant::now();
        let tmesh = self.truth.build(&effs, &vals).with_context(|| format!("case {c}: truth mesh"))?;
        let tev = super::gap::evaluate(&tmesh, 1.3 * 1.1 * self.fmax_meas, bo.setting == Setting::Frf).with_context(|| format!("case {c}: truth modal analysis"))?;
        let mut opts = DiagnoseOptions { effects: bo.effects.clone(), surrogate: std::env::var_os("ROTORCMS_DIAG_EXACT").is_none(), verbose: std::env::var_os("ROTORCMS_DIAG_VERBOSE").is_some(), ..Default::default() };
        let mut frf_info = None;
        let meas = match bo.setting {
            Setting::Modes => measure(&tev, rng, opts.noise_pct / 100.0),
            Setting::Frf => {
                let measured = measure_frf(&tmesh, &tev, &self.truth, self.band, &bo.frf, rng);
                let mass = Some(tev.mass_kg * (1.0 + 0.002 * rng.normal()));
                match measured {
                    Ok((mm, noise_pct, info)) => {
                        opts.noise_pct = noise_pct;
                        frf_info = Some(info);
                        UpdateMeasurement { modes: mm, mass_kg: mass, weights: None }
                    }
                    Err(e) => {
                        progress(&format!("case {c}: identification failed: {e:#}"));
                        return Ok(diagnose.then(|| failed_case(c, truth, t0.elapsed().as_secs_f64(), None)));
                    }
                }
            }
        };
        if let Some(i) = &frf_info {
            progress(&format!(
                "case {c:>3}: identified {}/{} in band{}, types {} ({} differ from the truth), frequency error RMS {:.4} %, noise assumed {:.4} % ({:.1} s)",
                i.identified,
                i.truth_in_band,
                if i.missed.is_empty() { String::new() } else { format!(" (missed {})", i.missed.join(" ")) },
                i.types.join(","),
                i.typing_mismatches,
                i.frequency_error_rms_pct,
                i.noise_pct,
                i.seconds
            ));
        }
        if !diagnose {
            return Ok(None);
        }
        let d: Diagnosis = match diagnose_prepared(&self.prep, &meas, &opts) {
            Ok(d) => d,
            Err(e) => {
                progress(&format!("case {c}: diagnosis failed: {e:#}"));
                return Ok(Some(failed_case(c, truth, t0.elapsed().as_secs_f64(), frf_info)));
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
            frf: frf_info,
        };
        progress(&format!(
            "case {c:>3}: truth {:<22} diagnosed {:<34} {} gap {:.2} % shrink {:.0} %{} ({:.1} s, {} evaluations, {} on the surrogate)",
            r.truth,
            r.diagnosed,
            if r.right_effect { "RIGHT" } else { "wrong" },
            r.gap_before_rms_pct,
            r.shrink_pct,
            r.location_error_m.map(|z| format!(" dz {:.1} mm", 1e3 * z)).unwrap_or_default(),
            r.seconds,
            d.evaluations,
            d.surrogate_evaluations
        ));
        Ok(Some(r))
    }
}

/// Run the benchmark; `progress` receives a line per case; the JSON (when asked) is rewritten
/// after every case so an interrupted run keeps its cases.
pub fn run_bench(bo: &BenchOptions, progress: &dyn Fn(&str), json: Option<&Path>) -> anyhow::Result<BenchResult> {
    let setup = BenchSetup::new(bo)?;
    let mut rng = Rng::new(bo.seed);
    let mut out = Vec::new();
    for c in 0..bo.cases {
        let truth = draw(&mut rng, &setup.nominal);
        let wanted = bo.only.as_ref().is_none_or(|o| o.contains(&c));
        match setup.case_if(c, &truth, &mut rng, progress, wanted)? {
            Some(r) => out.push(r),
            None => continue,
        }
        if let Some(j) = json {
            let text = serde_json::to_string_pretty(&score(out.clone(), bo.seed, bo.setting))?;
            crate::atomic_write::write_atomic(j, text.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
        }
    }
    Ok(score(out, bo.seed, bo.setting))
}

/// Confusion matrix and rates of scored cases.
pub fn score(cases: Vec<CaseResult>, seed: u64, setting: Setting) -> BenchResult {
    let mut labels: Vec<String> = vec!["none".into()];
    labels.extend(ALL_EFFECTS.iter().map(|e| e.name().to_string()));
    let ncol = labels.len() + 2;
    let mut confusion = vec![vec![0usize; ncol]; labels.len()];
    for c in &cases {
        let row = labels.iter().position(|l| *l == c.truth).unwrap_or(0);
        let col = if c.diagnosed == "failed" { ncol - 1 } else { labels.iter().position(|l| *l == c.diagnosed).unwrap_or(ncol - 2) };
        confusion[row][col] += 1;
    }
    let rate = |v: Vec<bool>| (!v.is_empty()).then(|| v.iter().filter(|&&b| b).count() as f64 / v.len() as f64);
    let right_effect_rate = rate(cases.iter().map(|c| c.right_effect).collect()).unwrap_or(0.0);
    let location_rate = rate(cases.iter().filter_map(|c| c.location_error_m).map(|z| z <= 0.020).collect());
    let shrink_rate = rate(cases.iter().filter(|c| c.truth != "none").map(|c| c.shrink_pct >= 80.0).collect());
    let no_effect_rate = rate(cases.iter().filter(|c| c.truth == "none").map(|c| c.diagnosed == "none").collect());
    BenchResult { cases, labels, confusion, right_effect_rate, location_rate, shrink_rate, no_effect_rate, seed, setting, seconds: 0.0 }
}

/// Text of the confusion matrix and the rates.
pub fn format_bench(b: &BenchResult) -> String {
    let mut s = String::new();
    let mut cols = b.labels.clone();
    cols.push("pair".into());
    cols.push("failed".into());
    let _ = writeln!(s, "confusion matrix ({} cases, seed {}, setting {:?}): rows truth, columns diagnosed", b.cases.len(), b.seed, b.setting);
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
    if b.seconds > 0.0 {
        let _ = writeln!(s, "wall time {:.0} s ({:.1} s per case)", b.seconds, b.seconds / b.cases.len().max(1) as f64);
    }
    s
}

/// `rotorcms diagnose-bench [--cases N] [--seed S] [--setting frf|modes] [--truth-refinement R] [--only K,L] [--json OUT]`.
pub fn bench_command(cases: usize, seed: u64, setting: &str, truth_refinement: Option<usize>, only: Option<Vec<usize>>, json: Option<&Path>) -> anyhow::Result<BenchResult> {
    if cases == 0 {
        return Err(crate::error::InputError::Entity("--cases 0: need at least one case".into()).into());
    }
    if let Some(k) = only.as_ref().and_then(|o| o.iter().find(|&&k| k >= cases)) {
        return Err(crate::error::InputError::Entity(format!("--only {k}: case numbers run from 0 to --cases - 1 = {}", cases - 1)).into());
    }
    let bo = BenchOptions { cases, seed, setting: Setting::parse(setting)?, truth_refinement, only, ..Default::default() };
    let t0 = std::time::Instant::now();
    let mut b = run_bench(&bo, &|l| eprintln!("{l}"), json)?;
    b.seconds = t0.elapsed().as_secs_f64();
    if let Some(j) = json {
        let text = serde_json::to_string_pretty(&b)?;
        crate::atomic_write::write_atomic(j, text.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(b)
}
