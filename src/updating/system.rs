//! Updating a system model (a system file such as `substructures/coring_tool.toml`) against
//! measured modes at rest: parameters are addressed by design-study paths (`study::apply`),
//! each evaluation edits the system tree, rebuilds the model (parts whose recipe is unchanged
//! are taken from the nominal model in memory, `part.NAME.mesh.*` parameters re-reduce through
//! the superelement cache), assembles it and solves the modes at rest as `rotorcms modes`
//! does. Residuals are the relative frequency errors of the paired modes (pairing by MAC at
//! the sensors when the measurement gives shapes, else by the given order, the type, or the
//! nearest frequency) and optionally the relative damping-ratio errors; the search, the
//! sensitivities and the identifiability report are those of part updating.

use super::lm;
use super::params::{ParamKind, Parameter, ParamsOptions, Scale};
use super::sensor_map::{SensorMapping, ShapeSource};
use super::{IterationRecord, PairResult, UpdateResult, max_abs, rms};
use crate::ema::MeasuredModes;
use crate::error::InputError;
use crate::study::ParamValue;
use crate::study::apply::{self, FieldPath, MeshBase};
use crate::system::SystemModel;
use crate::system::commands::{SystemOptions, solve_loaded_cached};
use crate::system::linear;
use anyhow::Context;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Is the TOML at `path` a system file (arrays `[[part]]`/`[[connector]]`/`[[rigid_body]]`)
/// rather than a part definition (a `[part]` table)?
pub fn is_system_file(path: &Path) -> anyhow::Result<bool> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
    let t: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(path, e.message().trim().to_string()))?;
    Ok(t.get("part").is_some_and(|v| v.is_array()) || t.contains_key("connector") || t.contains_key("rigid_body"))
}

/// One measured/model pair of a system update, beyond [`PairResult`].
#[derive(Debug, Clone, Serialize)]
pub struct SystemPair {
    /// Measured frequency (Hz).
    pub measured_hz: f64,
    /// 1-based index of the paired system mode at rest, before and after.
    pub mode_before: usize,
    /// After.
    pub mode_after: usize,
    /// MAC at the sensors before and after (None without measured shapes).
    pub mac_before: Option<f64>,
    /// After.
    pub mac_after: Option<f64>,
    /// Measured damping ratio.
    pub damping_measured: Option<f64>,
    /// Model damping ratio of the paired mode before and after.
    pub damping_before: f64,
    /// After.
    pub damping_after: f64,
}

/// The result of a system update: the part-update result (same JSON keys) plus the system's.
#[derive(Debug, Clone, Serialize)]
pub struct SystemUpdateResult {
    /// Frequencies, parameters, sensitivity and identifiability.
    #[serde(flatten)]
    pub base: UpdateResult,
    /// "system".
    pub model_kind: String,
    /// System name.
    pub system: String,
    /// Variant solved.
    pub variant: String,
    /// How modes were paired: "mac", "order", "type" or "frequency".
    pub pairing: String,
    /// Sensors of the measured shapes.
    pub sensors: Vec<String>,
    /// How the measured DOFs of a UFF were mapped to the sensors (None for a TOML with
    /// `sensors = [..]` or without shapes).
    pub sensor_map: Option<SensorMapping>,
    /// Weight of the damping residuals (0: not used).
    pub damping_weight: f64,
    /// Per pair: mode indices, MAC and damping.
    pub system_pairs: Vec<SystemPair>,
    /// Wall time of the update (s) and mean wall time of one evaluation (s).
    pub seconds: f64,
    /// Mean wall time of one model evaluation (s; evaluations run two or more at a time).
    pub seconds_per_evaluation: f64,
}

/// Modes at rest of one evaluation.
#[derive(Debug, Clone)]
struct Eval {
    freqs: Vec<f64>,
    zeta: Vec<f64>,
    /// Per mode: the real shape at the measurement's sensors.
    shapes: Vec<Vec<f64>>,
    /// Per mode: "lateral", ... (only when pairing by type).
    kinds: Vec<String>,
    mass_kg: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Pairing {
    Mac,
    Order,
    Type,
    Frequency,
}

struct SysProblem<'a> {
    system: &'a Path,
    cache_dir: &'a Path,
    base: toml::Table,
    meshes: Vec<MeshBase>,
    paths: Vec<(String, FieldPath, bool)>,
    /// Further fields tied to a parameter (comma-separated paths): (parameter index, field).
    tied: Vec<(usize, (String, FieldPath, bool))>,
    params: &'a [Parameter],
    nominal: SystemModel,
    sopts: SystemOptions,
    sensor_rows: Vec<Vec<(usize, f64)>>,
    measured: &'a MeasuredModes,
    pairing: Pairing,
    mac_min: f64,
    window: f64,
    damping_weight: f64,
    weights: Vec<f64>,
    x0: Vec<f64>,
    evaluations: AtomicUsize,
    eval_seconds: std::sync::Mutex<f64>,
    /// The parts' share of the assembly, made by the first evaluation (every evaluation
    /// takes its parts from `nominal`, only `part.NAME.mesh.*` parameters re-reduce one).
    assembly: linear::AssemblyCache,
}

/// Value at `fp` in the system tree (or, for mesh paths, in the part definition).
fn get_value(base: &toml::Table, meshes: &[MeshBase], fp: &FieldPath) -> Result<toml::Value, String> {
    let table: &toml::Table = if fp.is_mesh {
        let name = fp.entry.as_deref().unwrap_or("");
        let m = meshes.iter().find(|m| m.part == name).ok_or_else(|| format!("no part '{name}'"))?;
        let mut t = m.def.get("part").and_then(|v| v.as_table()).ok_or("the part definition has no [part] table")?;
        for k in &fp.mesh {
            let (key, idx) = match k.split_once('[') {
                Some((a, r)) => (a, r.strip_suffix(']').and_then(|x| x.trim().parse::<usize>().ok())),
                None => (k.as_str(), None),
            };
            let v = t.get(key).ok_or_else(|| format!("the part definition has no [{k}]"))?;
            t = match (v, idx) {
                (toml::Value::Table(x), None) => x,
                (toml::Value::Array(a), Some(i)) => a.get(i).and_then(|x| x.as_table()).ok_or_else(|| format!("'{k}' is not a table"))?,
                _ => return Err(format!("'{k}' is not a table")),
            };
        }
        t
    } else {
        match &fp.entry {
            None => base.get(&fp.section).and_then(|v| v.as_table()).ok_or_else(|| format!("the system file has no [{}] table", fp.section))?,
            Some(name) => {
                let arr = base.get(&fp.section).and_then(|v| v.as_array()).ok_or_else(|| format!("no {} '{name}' (the system file has no [[{}]])", fp.section, fp.section))?;
                let names: Vec<&str> = arr.iter().filter_map(|v| v.get("name").and_then(|n| n.as_str())).collect();
                arr.iter()
                    .find(|v| v.get("name").and_then(|n| n.as_str()) == Some(name.as_str()))
                    .and_then(|v| v.as_table())
                    .ok_or_else(|| format!("no {} '{name}' (the file has {names:?})", fp.section))?
            }
        }
    };
    let v = table.get(&fp.field).ok_or_else(|| format!("'{}' is not set in the file (give `initial`, or set it in the file)", fp.field))?;
    match fp.index {
        None => Ok(v.clone()),
        Some(i) => {
            let a = v.as_array().ok_or_else(|| format!("'{}' is not an array", fp.field))?;
            a.get(i).cloned().ok_or_else(|| format!("index {i} out of range: '{}' has {} entries", fp.field, a.len()))
        }
    }
}

fn as_num(v: &toml::Value) -> Option<f64> {
    v.as_float().or(v.as_integer().map(|i| i as f64))
}

/// Field names whose values are physically non-negative (stiffness, damping, mass, ...).
fn nonnegative(field: &str) -> bool {
    let f = field.to_ascii_lowercase();
    ["stiffness", "damping", "mass", "inertia", "rayleigh", "preload", "pretension", "force", "moment"].iter().any(|k| f.contains(k))
        || f.starts_with("k_")
        || f.starts_with("c_")
}

fn modal_mac(a: &[f64], b: &[f64]) -> f64 {
    let ab: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let aa: f64 = a.iter().map(|x| x * x).sum();
    let bb: f64 = b.iter().map(|x| x * x).sum();
    if aa > 0.0 && bb > 0.0 { ab * ab / (aa * bb) } else { 0.0 }
}

/// The system text with parameter values `x` on their fields and on the fields tied to them.
fn tied_text(base: &toml::Table, paths: &[(String, FieldPath, bool)], tied: &[(usize, (String, FieldPath, bool))], x: &[f64], meshes: &[MeshBase], cache_dir: &Path) -> anyhow::Result<String> {
    let mut all = paths.to_vec();
    let mut values: Vec<ParamValue> = x.iter().map(|&v| ParamValue::Num(v)).collect();
    for (k, p) in tied {
        all.push(p.clone());
        values.push(ParamValue::Num(x[*k]));
    }
    apply::variant_text(base, &all, &values, meshes, Some(&crate::study::parts_dir(cache_dir)))
}

impl SysProblem<'_> {
    fn to_x(&self, z: &[f64]) -> Vec<f64> {
        super::params::from_scaled(self.params, &self.x0, z)
    }

    fn to_z(&self, x: &[f64]) -> Vec<f64> {
        super::params::to_scaled(self.params, &self.x0, x)
    }

    /// The system text at parameter values `x`.
    fn text(&self, x: &[f64]) -> anyhow::Result<String> {
        tied_text(&self.base, &self.paths, &self.tied, x, &self.meshes, self.cache_dir)
    }

    fn load(&self, x: &[f64]) -> anyhow::Result<SystemModel> {
        let text = self.text(x)?;
        SystemModel::from_str_reusing(&text, self.system, self.cache_dir, self.sopts.variant.as_deref(), &|_| {}, Some(&self.nominal))
    }

    fn evaluate_x(&self, x: &[f64]) -> anyhow::Result<Eval> {
        let t0 = std::time::Instant::now();
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        let model = self.load(x).with_context(|| format!("system model at parameters {x:?}"))?;
        let t_load = t0.elapsed().as_secs_f64();
        let (e, [t_asm, t_modes]) = evaluate_model(&model, &self.sopts, &self.sensor_rows, self.pairing == Pairing::Type, Some(&self.assembly))?;
        let t = t0.elapsed().as_secs_f64();
        if let Ok(mut s) = self.eval_seconds.lock() {
            *s += t;
        }
        if std::env::var_os("ROTORCMS_VERBOSE").is_some() {
            eprintln!(
                "update: evaluation {t:.2} s (model {t_load:.2} s, assembly {t_asm:.2} s, modes at rest {t_modes:.2} s, damped modes and sensors {:.2} s)",
                t - t_load - t_asm - t_modes
            );
        }
        Ok(e)
    }

    /// Model mode index per measured mode, and the MAC per pair (MAC pairing only).
    fn pair(&self, e: &Eval) -> anyhow::Result<(Vec<usize>, Vec<Option<f64>>)> {
        pair_modes(self.measured, self.pairing, self.mac_min, self.window, self.system, e)
    }

    fn damped_rows(&self) -> Vec<usize> {
        if self.damping_weight > 0.0 {
            (0..self.measured.modes.len()).filter(|&i| self.measured.modes[i].damping_ratio.is_some_and(|z| z > 0.0)).collect()
        } else {
            Vec::new()
        }
    }

    fn residuals(&self, e: &Eval) -> anyhow::Result<(Vec<f64>, Vec<usize>, Vec<Option<f64>>)> {
        let (idx, macs) = self.pair(e)?;
        let meas = &self.measured.modes;
        let mut r: Vec<f64> = meas.iter().zip(&idx).zip(&self.weights).map(|((m, &j), w)| w * (e.freqs[j] - m.frequency_hz) / m.frequency_hz).collect();
        for i in self.damped_rows() {
            let zm = meas[i].damping_ratio.unwrap_or(0.0);
            r.push(self.damping_weight * (e.zeta[idx[i]] - zm) / zm);
        }
        Ok((r, idx, macs))
    }

    fn eval_z(&self, z: &[f64]) -> anyhow::Result<(Vec<f64>, Eval)> {
        let e = self.evaluate_x(&self.to_x(z))?;
        let (r, _, _) = self.residuals(&e)?;
        Ok((r, e))
    }
}

/// Model mode index per measured mode (the mode of `e` paired with it), and the MAC per pair
/// (MAC pairing only).
fn pair_modes(measured: &MeasuredModes, pairing: Pairing, mac_min: f64, window: f64, system: &Path, e: &Eval) -> anyhow::Result<(Vec<usize>, Vec<Option<f64>>)> {
    let meas = &measured.modes;
    let fmax = e.freqs.iter().cloned().fold(0.0, f64::max);
    // Rigid-body modes of a free system never pair.
    let elastic: Vec<usize> = (0..e.freqs.len()).filter(|&j| e.freqs[j] > 1e-3 * fmax.max(1.0) && e.freqs[j] > 0.01).collect();
    let who = |i: usize| format!("measured mode {} ({:.3} Hz)", i + 1, meas[i].frequency_hz);
    match pairing {
        Pairing::Mac => {
            let (out, macs) = mac_assign(measured, mac_min, window, &elastic, e);
            if let Some(i) = out.iter().position(|&j| j == usize::MAX) {
                anyhow::bail!(
                    "{}: no model mode within {:.0} % in frequency has MAC >= {} at the sensors (the {} system modes reach {:.1} Hz; raise [options] modes, frequency_window or lower mac_min)",
                    who(i),
                    100.0 * window,
                    mac_min,
                    e.freqs.len(),
                    fmax
                );
            }
            Ok((out, macs))
        }
        Pairing::Order => {
            let mut out = Vec::new();
            for (i, m) in meas.iter().enumerate() {
                let o = m.order.unwrap_or(0) as usize;
                let j = *elastic.get(o.wrapping_sub(1)).ok_or_else(|| anyhow::anyhow!("{}: order {o}, the model has {} elastic modes at rest (raise [options] modes)", who(i), elastic.len()))?;
                out.push(j);
            }
            Ok((out, vec![None; meas.len()]))
        }
        Pairing::Type | Pairing::Frequency => {
            let mut counts = std::collections::BTreeMap::<String, usize>::new();
            let model: Vec<super::pairing::ModelMode> = elastic
                .iter()
                .map(|&j| {
                    let kind = e.kinds.get(j).cloned().unwrap_or_else(|| "-".into());
                    let c = counts.entry(kind.clone()).or_default();
                    *c += 1;
                    super::pairing::ModelMode { frequency_hz: e.freqs[j], kind, wave_number: 0, order: *c, members: vec![j] }
                })
                .collect();
            let idx = super::pairing::pair(&super::pairing::targets(measured), &model).map_err(|m| anyhow::anyhow!("{}: {m}", system.display()))?;
            Ok((idx.iter().map(|&k| elastic[k]).collect(), vec![None; meas.len()]))
        }
    }
}

/// Greedy MAC pairing: best (1 - MAC) + |df| / window first; `usize::MAX` where a measured
/// mode finds no model mode with MAC >= `mac_min` within the window.
fn mac_assign(measured: &MeasuredModes, mac_min: f64, window: f64, elastic: &[usize], e: &Eval) -> (Vec<usize>, Vec<Option<f64>>) {
    let meas = &measured.modes;
    let mut cand = Vec::new();
    for (i, m) in meas.iter().enumerate() {
        let s: Vec<f64> = m.shape.iter().map(|z| z.re).collect();
        for &j in elastic {
            let df = (e.freqs[j] / m.frequency_hz - 1.0).abs();
            let mac = modal_mac(&s, &e.shapes[j]);
            if df <= window && mac >= mac_min {
                // Shape and frequency both count: (1 - MAC) + |df| / window.
                cand.push(((1.0 - mac) + df / window, mac, i, j));
            }
        }
    }
    cand.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = vec![usize::MAX; meas.len()];
    let mut macs = vec![None; meas.len()];
    let mut used = vec![false; e.freqs.len()];
    for (_, mac, i, j) in cand {
        if out[i] != usize::MAX || used[j] {
            continue;
        }
        out[i] = j;
        macs[i] = Some(mac);
        used[j] = true;
    }
    (out, macs)
}

/// Which measured modes (shapes at the named `sensors`) pair by MAC (>= 0.6, the update's
/// default, within the relative frequency `window`) with a mode at rest of the system file as it is: a mode
/// the sensors barely see may find none, and a diagnosis then leaves it out.
pub fn mac_pairable(system: &Path, cache_dir: &Path, measured: &MeasuredModes, sensors: &[String], variant: Option<&str>, window: f64) -> anyhow::Result<Vec<bool>> {
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let model = SystemModel::from_str(&text, system, cache_dir, variant, &|_| {})?;
    let rows: Vec<Vec<(usize, f64)>> = sensors
        .iter()
        .map(|s| model.sensors.iter().find(|x| &x.name == s).map(|x| x.row.clone()).ok_or_else(|| InputError::Entity(format!("sensor '{s}' is not a sensor of {}", system.display()))))
        .collect::<Result<_, _>>()?;
    let sopts = SystemOptions { cache_dir: cache_dir.to_path_buf(), variant: variant.map(str::to_string), modes: Some(model.spec.analysis.modes), ..Default::default() };
    let (e, _) = evaluate_model(&model, &sopts, &rows, false, None)?;
    let fmax = e.freqs.iter().cloned().fold(0.0, f64::max);
    let elastic: Vec<usize> = (0..e.freqs.len()).filter(|&j| e.freqs[j] > 1e-3 * fmax.max(1.0) && e.freqs[j] > 0.01).collect();
    let (out, _) = mac_assign(measured, 0.6, window, &elastic, &e);
    Ok(out.iter().map(|&j| j != usize::MAX).collect())
}

/// How measured modes are paired with system modes: by MAC when every mode has a shape
/// (which then needs the sensors named), else by type, by order, or by nearest frequency.
fn choose_pairing(measured: &MeasuredModes, have_sensors: bool) -> Result<Pairing, String> {
    let n = measured.modes.len();
    let with_shapes = measured.modes.iter().filter(|m| !m.shape.is_empty()).count();
    if with_shapes != 0 && with_shapes != n {
        return Err(format!("shapes: {with_shapes} of {n} modes have a shape; give one for every mode or none"));
    }
    if with_shapes > 0 && !have_sensors {
        return Err("shapes are given without `sensors = [..]` naming the system sensors".into());
    }
    Ok(if with_shapes > 0 {
        Pairing::Mac
    } else if measured.modes.iter().any(|m| m.mode_type.is_some()) {
        Pairing::Type
    } else if measured.modes.iter().all(|m| m.order.is_some()) {
        Pairing::Order
    } else {
        Pairing::Frequency
    })
}


/// Modes at rest of a loaded model: frequencies, damping ratios (of the damped mode at speed
/// zero with the largest share of each undamped mode), shapes at the sensor rows, types.
/// Also returns the seconds of the assembly and of the modes at rest.
fn evaluate_model(model: &SystemModel, sopts: &SystemOptions, sensor_rows: &[Vec<(usize, f64)>], kinds: bool, cache: Option<&linear::AssemblyCache>) -> anyhow::Result<(Eval, [f64; 2])> {
    let (sys, basis, times) = solve_loaded_cached(model, sopts, cache, &|_| {})?;
    let cm = linear::modes_at_speed(&basis, 0.0)?;
    let nm = basis.frequencies_hz.len();
    let zeta: Vec<f64> = (0..nm)
        .map(|j| {
            cm.iter()
                .filter(|c| c.shape.len() > j)
                .max_by(|a, b| a.shape[j].norm_sqr().total_cmp(&b.shape[j].norm_sqr()))
                .map_or(0.0, |c| c.damping_ratio)
        })
        .collect();
    let per_sensor: Vec<Vec<f64>> = sensor_rows.iter().map(|row| linear::row_on_basis(&basis.phi, row)).collect();
    let shapes: Vec<Vec<f64>> = (0..nm).map(|j| per_sensor.iter().map(|s| s[j]).collect()).collect();
    let kinds = if kinds { linear::rest_modes(model, &sys, &basis)?.into_iter().map(|m| m.kind).collect() } else { Vec::new() };
    // Total mass: a unit rigid translation's kinetic energy.
    let rx = &linear::rigid_motions(model)[0];
    let mut mass_kg = 0.0;
    let mq = faer::col::Col::from_fn(sys.n, |i| rx[i]);
    let y = sys.m.as_ref() * &mq;
    for i in 0..sys.n {
        mass_kg += rx[i] * y[i];
    }
    Ok((Eval { freqs: basis.frequencies_hz.clone(), zeta, shapes, kinds, mass_kg }, times))
}

/// Update the parameters of the system file `system` against `measured` (with shapes at the
/// system sensors `sensors`, when given).
pub fn update_system(system: &Path, measured: &MeasuredModes, sensors: &[String], weights: Option<Vec<f64>>, params: &[Parameter], popts: &ParamsOptions, params_file: &Path, cache_dir: &Path) -> anyhow::Result<SystemUpdateResult> {
    update_system_with(system, measured, &ShapeSource::Sensors(sensors.to_vec()), weights, params, popts, params_file, cache_dir)
}

/// [`update_system`] with the measured shapes given by `source`: at named sensors, or at the
/// DOFs of a UFF that are mapped to the system's sensors (by position or a map file) once the
/// nominal model is loaded.
#[allow(clippy::too_many_arguments)]
pub fn update_system_with(system: &Path, measured: &MeasuredModes, source: &ShapeSource, weights: Option<Vec<f64>>, params: &[Parameter], popts: &ParamsOptions, params_file: &Path, cache_dir: &Path) -> anyhow::Result<SystemUpdateResult> {
    let t_start = std::time::Instant::now();
    let verbose = std::env::var_os("ROTORCMS_VERBOSE").is_some();
    let log = |s: String| {
        if verbose {
            eprintln!("update: {s}");
        }
    };
    if measured.modes.is_empty() {
        anyhow::bail!("no measured modes to update against");
    }
    if params.is_empty() {
        anyhow::bail!("no parameters to update");
    }
    let n_meas = measured.modes.len();
    let weights = match weights {
        Some(w) if w.len() != n_meas => anyhow::bail!("{} weights given for {n_meas} measured modes", w.len()),
        Some(w) => w,
        None => vec![1.0; n_meas],
    };
    let pfile = |k: usize, p: &Parameter, m: String| -> anyhow::Error { InputError::in_file(params_file, format!("parameter {} '{}': {m}", k + 1, p.name)).into() };
    // Paths.
    let mut paths = Vec::new();
    let mut tied = Vec::new();
    for (k, p) in params.iter().enumerate() {
        let ParamKind::System { path, factor } = &p.kind else {
            return Err(pfile(k, p, format!("{}: a system file takes kind = \"system\" with a study path (e.g. path = \"connector.hand_arm.stiffness[0]\", or \"part.NAME.mesh.KEY\" for a part's geometry)", system.display())));
        };
        // Comma-separated paths: one value on several fields (e.g. all tables of a bearing).
        let pieces: Vec<&str> = path.split(',').map(str::trim).collect();
        if pieces.iter().any(|q| q.is_empty()) {
            return Err(pfile(k, p, format!("path '{path}': an empty field in the comma-separated list")));
        }
        for (q, piece) in pieces.iter().enumerate() {
            let fp = apply::parse_path(piece).map_err(|m| pfile(k, p, format!("path '{piece}': {m}")))?;
            if pieces.len() > 1 && fp.is_mesh {
                return Err(pfile(k, p, format!("path '{piece}': part geometry (part.NAME.mesh.*) cannot be tied to other fields")));
            }
            if q == 0 {
                paths.push((piece.to_string(), fp, *factor));
            } else {
                tied.push((k, (piece.to_string(), fp, *factor)));
            }
        }
    }
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(system, e.message().trim().to_string()))?;
    let system_dir = system.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut meshes: Vec<MeshBase> = Vec::new();
    for (k, (path, fp, _)) in paths.iter().enumerate() {
        let name = fp.entry.clone().unwrap_or_default();
        if fp.is_mesh && !meshes.iter().any(|m| m.part == name) {
            meshes.push(apply::read_mesh_base(&base, &system_dir, &name).map_err(|m| pfile(k, &params[k], format!("path '{path}': {m}")))?);
        }
    }
    // Start values and bounds.
    let (mut x0, mut lo, mut hi) = (Vec::new(), Vec::new(), Vec::new());
    for (k, (p, (path, fp, factor))) in params.iter().zip(&paths).enumerate() {
        let x = match (p.initial, factor) {
            (Some(v), _) => v,
            (None, true) => 1.0,
            (None, false) => {
                let v = get_value(&base, &meshes, fp).map_err(|m| pfile(k, p, format!("path '{path}': {m}")))?;
                as_num(&v).ok_or_else(|| pfile(k, p, format!("path '{path}' is not a number (an array field needs an index FIELD[i], or factor = true)")))?
            }
        };
        let (l, u) = p.bounds(x);
        if x == 0.0 {
            return Err(pfile(k, p, "start value 0 cannot be scaled: give a nonzero `initial`".into()));
        }
        if p.scale == Scale::Log && x <= 0.0 {
            return Err(pfile(k, p, format!("start value {x} must be > 0 on log scale")));
        }
        if !(x >= l && x <= u) {
            return Err(pfile(k, p, format!("start value {x} outside [{l}, {u}]")));
        }
        if (*factor || nonnegative(&fp.field)) && l < 0.0 {
            return Err(pfile(k, p, format!("lower bound {l} is negative: '{path}' is physically >= 0")));
        }
        if fp.field == "modal_damping" && u >= 1.0 {
            return Err(pfile(k, p, format!("upper bound {u}: a modal damping ratio must be < 1")));
        }
        x0.push(x);
        lo.push(l);
        hi.push(u);
    }
    let mut sopts = SystemOptions { cache_dir: cache_dir.to_path_buf(), variant: popts.variant.clone(), without: popts.without.clone(), stress_stiffening: None, modes: popts.modes, set: Vec::new() };
    // The nominal model (parts from the cache) and the sensors of the measured shapes.
    let nominal_text = {
        tied_text(&base, &paths, &tied, &x0, &meshes, cache_dir).map_err(|e| InputError::in_file(params_file, format!("{e:#}")))?
    };
    log("loading the nominal system".into());
    let nominal = SystemModel::from_str(&nominal_text, system, cache_dir, sopts.variant.as_deref(), &|_| {})?;
    for w in &sopts.without {
        if !nominal.connectors.iter().any(|c| &c.name == w) {
            return Err(InputError::in_file(params_file, format!("options: without '{w}' is not a connector of {}", system.display())).into());
        }
    }
    if sopts.modes.is_none() {
        sopts.modes = Some(nominal.spec.analysis.modes);
    }
    let (mapped_measured, sensors, sensor_map) = source.resolve(measured, &nominal.sensors, system)?;
    if let Some(m) = &sensor_map {
        log(super::sensor_map::format_mapping(m));
    }
    let measured = &mapped_measured;
    let sensors = &sensors[..];
    let mut sensor_rows = Vec::new();
    for s in sensors {
        let row = nominal.sensors.iter().find(|x| &x.name == s).map(|x| x.row.clone()).ok_or_else(|| {
            let have: Vec<&str> = nominal.sensors.iter().map(|x| x.name.as_str()).collect();
            InputError::Entity(format!("measured shapes: sensor '{s}' is not a sensor of {} (it has {have:?})", system.display()))
        })?;
        sensor_rows.push(row);
    }
    let pairing = choose_pairing(measured, !sensors.is_empty()).map_err(|m| anyhow::anyhow!("measured {m}"))?;
    let damping_weight = popts.damping_weight.unwrap_or(0.0);
    let prob = SysProblem {
        system,
        cache_dir,
        base,
        meshes,
        paths,
        tied,
        params,
        nominal,
        sopts,
        sensor_rows,
        measured,
        pairing,
        mac_min: popts.mac_min.unwrap_or(0.6),
        window: popts.frequency_window.unwrap_or(0.3),
        damping_weight,
        weights,
        x0: x0.clone(),
        evaluations: AtomicUsize::new(0),
        eval_seconds: std::sync::Mutex::new(0.0),
        assembly: linear::AssemblyCache::new(),
    };
    // Bounds: the model must load at each bound (connector laws check their own ranges);
    // mesh parameters are checked on the edited part definition only (no reduction).
    let checks: Vec<(usize, &str, f64)> = (0..params.len()).flat_map(|k| [(k, "lower", lo[k]), (k, "upper", hi[k])]).filter(|c| c.2.is_finite()).collect();
    let checked: Vec<anyhow::Result<()>> = checks
        .par_iter()
        .map(|&(k, what, b)| -> anyhow::Result<()> {
            let p = &params[k];
            let mut x = x0.clone();
            x[k] = b;
            let fp = &prob.paths[k].1;
            let res = if fp.is_mesh {
                let m = prob.meshes.iter().find(|m| Some(&m.part) == fp.entry.as_ref()).ok_or_else(|| anyhow::anyhow!("no such part"))?;
                let mut d = m.def.clone();
                apply::apply_mesh(&mut d, fp, &ParamValue::Num(b), prob.paths[k].2).map_err(|e| anyhow::anyhow!(e))?;
                crate::mesh::generators::parse_part_toml(&toml::to_string(&d)?, &m.recipe_path).map(|_| ()).map_err(anyhow::Error::from)
            } else {
                prob.load(&x).map(|_| ())
            };
            res.map_err(|e| pfile(k, p, format!("{what} bound {b}: the model is invalid there: {e:#}")))
        })
        .collect();
    for c in checked {
        c?;
    }
    let z_start = vec![0.0; params.len()];
    let (zl, zu) = (prob.to_z(&lo), prob.to_z(&hi));
    log(format!("pairing by {:?}; evaluating the start", pairing));
    let (r0, e0) = prob.eval_z(&z_start)?;
    let opts_fd = popts.fd_step.unwrap_or(1e-3);
    let names: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
    let jac = |z: &[f64], r: &[f64]| lm::fd_jacobian(z, r, &zl, &zu, opts_fd, &names, |zp| prob.eval_z(zp).map(|(r, _)| r));
    let mut history = Vec::new();
    let outcome = lm::minimize(
        &z_start,
        &r0,
        &zl,
        &zu,
        &lm::LmOptions { max_iterations: popts.max_iterations.unwrap_or(20), cost_tolerance: 1e-8, step_tolerance: 1e-6, residual_tolerance: 0.5 * r0.len() as f64 * popts.residual_tolerance.unwrap_or(1e-6).powi(2), broyden: popts.broyden.unwrap_or(true) },
        |z| prob.eval_z(z).map(|(r, _)| r),
        jac,
        |it, z, cost, r, lambda| {
            let x = prob.to_x(z);
            let rec = IterationRecord { iteration: it, cost, rms_error_pct: 100.0 * rms(&r[..n_meas.min(r.len())]), parameters: x.clone(), lambda, evaluations: prob.evaluations.load(Ordering::Relaxed) };
            log(format!("iteration {it}: rms {:.4} % (weighted), parameters {x:?}, lambda {lambda:.2e}", rec.rms_error_pct));
            history.push(rec);
        },
    )?;
    let x_final = prob.to_x(&outcome.z);
    let e_final = if outcome.z == z_start { e0.clone() } else { prob.evaluate_x(&x_final)? };
    let (r_final, idx_after, mac_after) = prob.residuals(&e_final)?;
    let (_, idx_before, mac_before) = prob.residuals(&e0)?;
    let j_final = match outcome.jacobian_at_final {
        Some(j) => j,
        None => jac(&outcome.z, &r_final)?,
    };
    let ident = lm::identifiability(&j_final, &r_final, popts.correlation_limit.unwrap_or(0.95));
    let meas = &measured.modes;
    let err = |e: &Eval, idx: &[usize]| -> Vec<f64> { meas.iter().zip(idx).map(|(m, &j)| 100.0 * (e.freqs[j] - m.frequency_hz) / m.frequency_hz).collect() };
    let (eb, ea) = (err(&e0, &idx_before), err(&e_final, &idx_after));
    let parameters = super::parameter_results(params, &x0, &x_final, &lo, &hi, &ident);
    let pairs = meas
        .iter()
        .enumerate()
        .map(|(i, m)| PairResult {
            measured_hz: m.frequency_hz,
            model_hz_before: e0.freqs[idx_before[i]],
            model_hz_after: e_final.freqs[idx_after[i]],
            error_pct_before: eb[i],
            error_pct_after: ea[i],
            kind: m.mode_type.clone().or_else(|| e_final.kinds.get(idx_after[i]).cloned()).unwrap_or_else(|| "-".into()),
            order: idx_after[i] + 1,
            wave_number: 0,
        })
        .collect();
    let system_pairs = meas
        .iter()
        .enumerate()
        .map(|(i, m)| SystemPair {
            measured_hz: m.frequency_hz,
            mode_before: idx_before[i] + 1,
            mode_after: idx_after[i] + 1,
            mac_before: mac_before[i],
            mac_after: mac_after[i],
            damping_measured: m.damping_ratio,
            damping_before: e0.zeta[idx_before[i]],
            damping_after: e_final.zeta[idx_after[i]],
        })
        .collect();
    let mut rows: Vec<String> = meas.iter().map(|m| format!("f {:.3} Hz", m.frequency_hz)).collect();
    rows.extend(prob.damped_rows().into_iter().map(|i| format!("zeta at {:.3} Hz", meas[i].frequency_hz)));
    let correlated = super::correlated_pairs(params, &ident);
    let evaluations = prob.evaluations.load(Ordering::Relaxed);
    let eval_s = prob.eval_seconds.lock().map(|s| *s).unwrap_or(f64::NAN);
    let base = UpdateResult {
        parameters,
        rms_error_pct_before: rms(&eb),
        rms_error_pct_after: rms(&ea),
        max_error_pct_before: max_abs(&eb),
        max_error_pct_after: max_abs(&ea),
        mass_kg_before: e0.mass_kg,
        mass_kg_after: e_final.mass_kg,
        mass_kg_measured: None,
        pairs,
        iterations: outcome.iterations,
        evaluations,
        stop_reason: outcome.stop_reason,
        history,
        sensitivity: j_final,
        sensitivity_rows: rows,
        condition: ident.condition,
        singular_values: ident.singular_values,
        correlation: ident.correlation,
        correlated,
    };
    Ok(SystemUpdateResult {
        base,
        model_kind: "system".into(),
        system: prob.nominal.name.clone(),
        variant: prob.nominal.variant.clone(),
        pairing: format!("{pairing:?}").to_lowercase(),
        sensors: sensors.to_vec(),
        sensor_map,
        damping_weight,
        system_pairs,
        seconds: t_start.elapsed().as_secs_f64(),
        seconds_per_evaluation: if evaluations > 0 { eval_s / evaluations as f64 } else { 0.0 },
    })
}

/// Text report of a system update: the part report plus MAC and damping per pair.
pub fn format_system_update(r: &SystemUpdateResult) -> String {
    let mut s = format!("system '{}' (variant {}), pairing by {}\n", r.system, r.variant, r.pairing);
    if let Some(m) = &r.sensor_map {
        s += &super::sensor_map::format_mapping(m);
    }
    s += &super::format_update(&r.base);
    let _ = writeln!(s, "  measured [Hz]  mode  MAC before -> after   damping measured  model before -> after");
    let f = |x: Option<f64>, p: usize| x.map_or("-".to_string(), |v| format!("{v:.p$}"));
    for p in &r.system_pairs {
        let _ = writeln!(
            s,
            "  {:>12.3}  {:>4}  {:>10} -> {:<6}   {:>16}  {:>12.4} -> {:.4}",
            p.measured_hz,
            p.mode_after,
            f(p.mac_before, 4),
            f(p.mac_after, 4),
            f(p.damping_measured, 4),
            p.damping_before,
            p.damping_after
        );
    }
    let _ = writeln!(s, "singular values of the scaled sensitivity: {}", r.base.singular_values.iter().map(|v| format!("{v:.3e}")).collect::<Vec<_>>().join(" "));
    let _ = writeln!(s, "{:.1} s, {:.2} s per model evaluation", r.seconds, r.seconds_per_evaluation);
    s
}

/// `rotorcms update SYSTEM.toml --measured FILE --params PARAMS.toml [--json OUT]`.
pub fn update_system_command(model_path: &Path, measured_path: &Path, params_path: &Path, json: Option<&Path>, cache_dir: &Path) -> anyhow::Result<SystemUpdateResult> {
    update_system_command_mapped(model_path, measured_path, params_path, None, json, cache_dir)
}

/// `rotorcms update SYSTEM.toml --measured FILE --params PARAMS.toml [--map MAP.toml] [--json
/// OUT]`: a UFF's measured DOFs are mapped to the system's sensors by position, or by the
/// map file (`[[map]] node, direction, sensor`; or only `tolerance`, `uff_length_unit`).
pub fn update_system_command_mapped(model_path: &Path, measured_path: &Path, params_path: &Path, map: Option<&Path>, json: Option<&Path>, cache_dir: &Path) -> anyhow::Result<SystemUpdateResult> {
    let meas = super::read_measurement(measured_path)?;
    if meas.modes.modes.is_empty() {
        return Err(InputError::in_file(measured_path, "no measured modes").into());
    }
    let source = ShapeSource::of_measured(measured_path, map)?;
    let (params, popts) = super::params::read_params_with_options(params_path)?;
    let r = update_system_with(model_path, &meas.modes, &source, meas.weights.clone(), &params, &popts, params_path, cache_dir)?;
    if let Some(j) = json {
        let text = serde_json::to_string_pretty(&r)?;
        crate::atomic_write::write_atomic(j, text.as_bytes()).with_context(|| format!("writing {}", j.display()))?;
    }
    Ok(r)
}

/// The measured-modes TOML of a system evaluation (frequencies, damping ratios, shapes at
/// `sensors`) for synthetic checks and benchmarks: the modes `which` (0-based) of the model
/// at the system file `system`.
pub fn synthetic_measurement(system_text: &str, system: &Path, cache_dir: &Path, sensors: &[String], which: &[usize], variant: Option<&str>) -> anyhow::Result<String> {
    let model = SystemModel::from_str(system_text, system, cache_dir, variant, &|_| {})?;
    let rows: Vec<Vec<(usize, f64)>> = sensors
        .iter()
        .map(|s| model.sensors.iter().find(|x| &x.name == s).map(|x| x.row.clone()).ok_or_else(|| anyhow::anyhow!("no sensor '{s}'")))
        .collect::<anyhow::Result<_>>()?;
    let sopts = SystemOptions { cache_dir: cache_dir.to_path_buf(), variant: variant.map(str::to_string), modes: Some(model.spec.analysis.modes), ..Default::default() };
    let (e, _) = evaluate_model(&model, &sopts, &rows, false, None)?;
    let mut s = String::from("units = \"SI\"\n");
    s += &format!("sensors = [{}]\n", sensors.iter().map(|x| format!("\"{x}\"")).collect::<Vec<_>>().join(", "));
    for &j in which {
        anyhow::ensure!(j < e.freqs.len(), "mode {} not computed ({} modes)", j + 1, e.freqs.len());
        // An undamped system's damping ratios are round-off (+-1e-15): written as 0.
        s += &format!("\n[[mode]]\nfrequency_hz = {:e}\ndamping_ratio = {:e}\n", e.freqs[j], e.zeta[j].max(0.0));
        s += &format!("shape = [{}]\n", e.shapes[j].iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(", "));
    }
    Ok(s)
}

/// `rotorcms correlate SYSTEM.toml --measured FILE [--map MAP.toml]`: the nominal system's
/// modes at rest paired with the measured modes (by MAC at the sensors when the measurement
/// has shapes, mapped from a UFF's DOFs by position or the map file; else by type, order or
/// frequency), with the frequency errors, the MAC per pair and the mapping report.
pub fn correlate_system_command(system: &Path, measured_path: &Path, map: Option<&Path>, cache_dir: &Path) -> anyhow::Result<String> {
    let meas = super::read_measurement(measured_path)?;
    if meas.modes.modes.is_empty() {
        return Err(InputError::in_file(measured_path, "no measured modes").into());
    }
    let source = ShapeSource::of_measured(measured_path, map)?;
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let model = SystemModel::from_str(&text, system, cache_dir, None, &|_| {})?;
    let (measured, sensors, mapping) = source.resolve(&meas.modes, &model.sensors, system)?;
    let mut rows = Vec::new();
    for s in &sensors {
        let have: Vec<&str> = model.sensors.iter().map(|x| x.name.as_str()).collect();
        rows.push(model.sensors.iter().find(|x| &x.name == s).map(|x| x.row.clone()).ok_or_else(|| InputError::in_file(measured_path, format!("sensor '{s}' is not a sensor of {} (it has {have:?})", system.display())))?);
    }
    let pairing = choose_pairing(&measured, !sensors.is_empty()).map_err(|m| InputError::in_file(measured_path, m))?;
    let sopts = SystemOptions { cache_dir: cache_dir.to_path_buf(), modes: Some(model.spec.analysis.modes), ..Default::default() };
    let e = evaluate_model(&model, &sopts, &rows, pairing == Pairing::Type, None)?.0;
    let (idx, macs) = pair_modes(&measured, pairing, 0.6, 0.3, system, &e)?;
    let mut s = format!("system '{}' (variant {}), pairing by {}\n", model.name, model.variant, format!("{pairing:?}").to_lowercase());
    if let Some(m) = &mapping {
        s += &super::sensor_map::format_mapping(m);
    }
    writeln!(s, "  measured [Hz]   model [Hz]  mode   error %     MAC   damping measured / model")?;
    let mut errs = Vec::new();
    for ((m, &j), mac) in measured.modes.iter().zip(&idx).zip(&macs) {
        let err = 100.0 * (e.freqs[j] - m.frequency_hz) / m.frequency_hz;
        errs.push(err);
        let zm = m.damping_ratio.map_or("-".to_string(), |z| format!("{z:.4}"));
        writeln!(s, "  {:>12.3}  {:>11.3}  {:>4}  {:>8.3}  {:>6}   {zm} / {:.4}", m.frequency_hz, e.freqs[j], j + 1, err, mac.map_or("-".to_string(), |v| format!("{v:.4}")), e.zeta[j])?;
    }
    writeln!(s, "RMS error {:.3} %, max {:.3} %; model mass {:.6} kg", rms(&errs), max_abs(&errs), e.mass_kg)?;
    Ok(s)
}
