//! The study file (TOML, SI) and its design of experiments: which parameters vary, over which
//! values, and which outputs are recorded.
//!
//! ```toml
//! system = "../substructures/coring_tool.toml"   # relative to the study file
//! analyses = ["modes", "campbell"]               # also "frf", "runup", "runup_transient"
//! [[parameter]]
//! path = "connector.hand_arm.stiffness[1]"
//! values = [1.2e4, 1.8e4, 2.7e4]                 # or: range = [lo, hi], levels = n
//! [[parameter]]
//! path = "connector.shaft_bearing_front.radial_force"
//! values = [0.5, 1.0, 2.0]
//! scale = true                                    # values multiply the file's value(s)
//! [sampling]                                      # optional: Latin hypercube over the ranges
//! method = "lhs"; samples = 20; seed = 1
//! [campbell]
//! speeds_rpm = [0.0, 9000.0, 100]                 # from, to, count; default 0..1.1 x range top
//! [[output]]
//! name = "n1"; kind = "first_critical_rpm"; order = "1x shaft"
//! ```
//! Without `[sampling]` the design is the full factorial of the parameters' value lists.

use crate::error::InputError;
use std::path::{Path, PathBuf};

/// A parameter value: a number or a whole array.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// A number.
    Num(f64),
    /// A whole array (e.g. a stiffness vector or a bearing table).
    Array(Vec<f64>),
}

impl ParamValue {
    /// JSON form.
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            ParamValue::Num(x) => num_json(*x),
            ParamValue::Array(a) => serde_json::Value::Array(a.iter().map(|x| num_json(*x)).collect()),
        }
    }
    /// Read back from JSON (results.jsonl).
    pub fn from_json(v: &serde_json::Value) -> Option<ParamValue> {
        match v {
            serde_json::Value::Array(a) => a.iter().map(|x| x.as_f64()).collect::<Option<Vec<f64>>>().map(ParamValue::Array),
            x => x.as_f64().map(ParamValue::Num),
        }
    }
    /// The number plotted on a parameter axis (an array: its first entry; a scale factor is
    /// itself a number).
    pub fn axis_value(&self) -> f64 {
        match self {
            ParamValue::Num(x) => *x,
            ParamValue::Array(a) => a.first().copied().unwrap_or(f64::NAN),
        }
    }
    /// CSV cell (arrays joined with ';').
    pub fn csv(&self) -> String {
        match self {
            ParamValue::Num(x) => fmt_num(*x),
            ParamValue::Array(a) => a.iter().map(|x| fmt_num(*x)).collect::<Vec<_>>().join(";"),
        }
    }
}

/// Finite numbers as JSON numbers, others as null.
pub fn num_json(x: f64) -> serde_json::Value {
    if x.is_finite() { serde_json::json!(x) } else { serde_json::Value::Null }
}

/// Shortest round-trip text of a number (empty for NaN).
pub fn fmt_num(x: f64) -> String {
    if x.is_finite() { format!("{x:?}") } else { String::new() }
}

/// An output value for the CSV: rounded to 10 significant digits, because repeating the same
/// variant in one process was seen to move the last bits (dense kernels); the rounding makes
/// the CSV the same for any thread count. results.jsonl keeps the full value.
pub fn fmt_output(x: f64) -> String {
    if !x.is_finite() {
        return String::new();
    }
    let r: f64 = format!("{x:.9e}").parse().unwrap_or(x);
    format!("{r:?}")
}

/// One varied parameter.
#[derive(Debug, Clone)]
pub struct Parameter {
    /// Path into the system file, e.g. `connector.hand_arm.stiffness[1]`.
    pub path: String,
    /// The values of a list or factorial design (empty for LHS, which samples `range`).
    pub values: Vec<ParamValue>,
    /// Sampling range for LHS (and the source of `levels`).
    pub range: Option<[f64; 2]>,
    /// Values multiply the file's value (element-wise for arrays) instead of replacing it.
    pub scale: bool,
    /// Fields set together with this parameter, one value per level of it (`[[parameter.link]]`,
    /// lists and factorials only): e.g. the imbalance's position with the core bit's length.
    pub links: Vec<Link>,
}

/// A field that follows a parameter's level.
#[derive(Debug, Clone)]
pub struct Link {
    /// Path, as for a parameter.
    pub path: String,
    /// One value per value of the parameter.
    pub values: Vec<ParamValue>,
    /// Values multiply the file's value.
    pub scale: bool,
}

/// What an output measures.
#[derive(Debug, Clone, PartialEq)]
pub enum OutputKind {
    /// Lowest forward-whirl crossing of `order` in the Campbell grid (rpm); with `in_range`
    /// only crossings inside the operating range count.
    FirstCriticalRpm {
        /// Order label, e.g. "1x shaft".
        order: String,
        /// Only crossings inside the operating range.
        in_range: bool,
    },
    /// Frequency (Hz) of the first elastic mode whose largest strain-energy share is in this
    /// part or connector.
    ModeHz {
        /// Part or connector name.
        body: String,
    },
    /// Distance (rpm) of the first forward critical speed of `order` to the operating range;
    /// negative inside (minus the distance to the nearer end).
    MarginToRange {
        /// Order label.
        order: String,
    },
    /// Largest steady-state amplitude (m) of one order at a sensor over the Campbell speed
    /// grid: the linear harmonic response to the rotating loads (imbalances and tumble) of
    /// that order, i.e. the order peak of a slow linear run-up.
    PeakOrder {
        /// Sensor.
        sensor: String,
        /// Order label, e.g. "1x shaft".
        order: String,
        /// Report the speed (rpm) of the peak instead of its amplitude.
        rpm: bool,
    },
    /// Largest order amplitude (m) of one order at a sensor in a short transient linear
    /// run-up (analysis "runup_transient": modal generalized-alpha integration of the ramp of
    /// `[runup_transient]`, order tracking of the sensor signal, [`crate::system::runup`]).
    TransientPeakOrder {
        /// Sensor.
        sensor: String,
        /// Order label, e.g. "1x shaft".
        order: String,
        /// Report the speed (rpm) of the peak instead of its amplitude.
        rpm: bool,
    },
    /// Largest |H| (receptance, m/N) between two sensors over a band.
    PeakFrf {
        /// Input sensor.
        input: String,
        /// Output sensor.
        output: String,
        /// Band (Hz).
        band_hz: [f64; 2],
        /// Frequency points.
        points: usize,
        /// Reference speed (rpm).
        rpm: f64,
    },
}

impl OutputKind {
    /// The analysis this output needs.
    pub fn analysis(&self) -> &'static str {
        match self {
            OutputKind::FirstCriticalRpm { .. } | OutputKind::MarginToRange { .. } => "campbell",
            OutputKind::ModeHz { .. } => "modes",
            OutputKind::PeakFrf { .. } => "frf",
            OutputKind::PeakOrder { .. } => "runup",
            OutputKind::TransientPeakOrder { .. } => "runup_transient",
        }
    }
    /// Unit of the value.
    pub fn unit(&self) -> &'static str {
        match self {
            OutputKind::FirstCriticalRpm { .. } | OutputKind::MarginToRange { .. } => "rpm",
            OutputKind::ModeHz { .. } => "Hz",
            OutputKind::PeakFrf { .. } => "m/N",
            OutputKind::PeakOrder { rpm: false, .. } => "m",
            OutputKind::PeakOrder { rpm: true, .. } => "rpm",
            OutputKind::TransientPeakOrder { rpm: false, .. } => "m",
            OutputKind::TransientPeakOrder { rpm: true, .. } => "rpm",
        }
    }
}

/// A named output.
#[derive(Debug, Clone)]
pub struct Output {
    /// Column name.
    pub name: String,
    /// What it measures.
    pub kind: OutputKind,
}

/// Sampling of the design.
#[derive(Debug, Clone, PartialEq)]
pub enum Sampling {
    /// Full factorial of the value lists.
    Factorial,
    /// Latin hypercube over the ranges.
    Lhs {
        /// Number of samples.
        samples: usize,
        /// PRNG seed.
        seed: u64,
    },
}

/// The ramp of the "runup_transient" analysis (`[runup_transient]`).
#[derive(Debug, Clone, PartialEq)]
pub struct TransientRunup {
    /// Ramp duration (s); default 1 s.
    pub duration_s: f64,
    /// Start speed of the reference rotor (rpm); default the operating range's start.
    pub from_rpm: Option<f64>,
    /// End speed (rpm); default the operating range's end.
    pub to_rpm: Option<f64>,
}

impl Default for TransientRunup {
    fn default() -> Self {
        Self { duration_s: 1.0, from_rpm: None, to_rpm: None }
    }
}

/// A parsed, validated study file.
#[derive(Debug, Clone)]
pub struct Study {
    /// The study file.
    pub file: PathBuf,
    /// The system file (resolved against the study file's folder).
    pub system: PathBuf,
    /// Analyses to run: "modes", "campbell", "frf".
    pub analyses: Vec<String>,
    /// Varied parameters.
    pub parameters: Vec<Parameter>,
    /// Design.
    pub sampling: Sampling,
    /// Campbell grid (rpm): from, to, count; None = 0..1.1 x the top of the operating range, 100.
    pub campbell_speeds: Option<(f64, f64, usize)>,
    /// Outputs.
    pub outputs: Vec<Output>,
    /// Variants whose Campbell diagrams are overlaid (`[plots] campbell_variants`; default
    /// the first and the last).
    pub campbell_variants: Option<Vec<usize>>,
    /// The ramp of the "runup_transient" analysis.
    pub runup_transient: TransientRunup,
}

/// One variant: its index in the design and one value per parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// 0-based index.
    pub index: usize,
    /// Values, parameter order.
    pub values: Vec<ParamValue>,
}

const TOP_KEYS: &[&str] = &["system", "analyses", "parameter", "sampling", "campbell", "runup_transient", "output", "description", "name", "plots"];

fn e(file: &Path, msg: String) -> anyhow::Error {
    InputError::in_file(file, msg).into()
}

fn num(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn check_keys(t: &toml::Table, allowed: &[&str], who: &str, file: &Path) -> anyhow::Result<()> {
    for k in t.keys() {
        if !allowed.contains(&k.as_str()) {
            return Err(e(file, format!("{who}: unknown key '{k}' (expected one of {allowed:?})")));
        }
    }
    Ok(())
}

fn get_str(t: &toml::Table, key: &str, who: &str, file: &Path) -> anyhow::Result<String> {
    match t.get(key) {
        Some(toml::Value::String(s)) => Ok(s.clone()),
        Some(_) => Err(e(file, format!("{who}: '{key}' must be a string"))),
        None => Err(e(file, format!("{who}: missing '{key}'"))),
    }
}

impl Study {
    /// Read and validate a study file.
    pub fn load(path: &Path) -> anyhow::Result<Study> {
        let text = std::fs::read_to_string(path).map_err(|err| e(path, format!("cannot read: {err}")))?;
        Self::from_str(&text, path)
    }

    /// [`Study::load`] from text; `path` names the file and anchors the system path.
    pub fn from_str(text: &str, path: &Path) -> anyhow::Result<Study> {
        let root: toml::Table = toml::from_str(text).map_err(|err| {
            let line = crate::error::toml_error_line(text, &err).unwrap_or(0);
            if line > 0 { anyhow::Error::from(InputError::at_line(path, line, err.message().to_string())) } else { e(path, err.message().to_string()) }
        })?;
        check_keys(&root, TOP_KEYS, "study", path)?;
        let system = get_str(&root, "system", "study", path)?;
        let system = path.parent().map(|d| d.join(&system)).unwrap_or_else(|| PathBuf::from(&system));
        let analyses: Vec<String> = match root.get("analyses") {
            None => vec!["modes".into(), "campbell".into()],
            Some(toml::Value::Array(a)) => a
                .iter()
                .map(|v| v.as_str().map(str::to_string).ok_or_else(|| e(path, "analyses: entries must be strings".into())))
                .collect::<anyhow::Result<_>>()?,
            Some(_) => return Err(e(path, "analyses: must be a list of strings, e.g. [\"modes\", \"campbell\"]".into())),
        };
        for a in &analyses {
            if !["modes", "campbell", "frf", "runup", "runup_transient"].contains(&a.as_str()) {
                return Err(e(path, format!("analyses: unknown analysis '{a}' (use modes, campbell, frf, runup, runup_transient)")));
            }
        }
        let sampling = match root.get("sampling") {
            None => Sampling::Factorial,
            Some(toml::Value::Table(t)) => {
                check_keys(t, &["method", "samples", "seed"], "sampling", path)?;
                match get_str(t, "method", "sampling", path)?.as_str() {
                    "factorial" => Sampling::Factorial,
                    "lhs" => {
                        let samples = match t.get("samples") {
                            Some(toml::Value::Integer(n)) if *n >= 1 => *n as usize,
                            _ => return Err(e(path, "sampling: 'samples' must be an integer >= 1".into())),
                        };
                        let seed = match t.get("seed") {
                            None => 0,
                            Some(toml::Value::Integer(n)) if *n >= 0 => *n as u64,
                            _ => return Err(e(path, "sampling: 'seed' must be an integer >= 0".into())),
                        };
                        Sampling::Lhs { samples, seed }
                    }
                    m => return Err(e(path, format!("sampling: method '{m}': use \"lhs\" or \"factorial\""))),
                }
            }
            Some(_) => return Err(e(path, "sampling: must be a table".into())),
        };
        let campbell_speeds = match root.get("campbell") {
            None => None,
            Some(toml::Value::Table(t)) => {
                check_keys(t, &["speeds_rpm"], "campbell", path)?;
                let bad = || e(path, "campbell: speeds_rpm must be [from, to, count] with 0 <= from < to and count >= 2".into());
                let a = t.get("speeds_rpm").and_then(|v| v.as_array()).ok_or_else(bad)?;
                let [f, to, n] = a.as_slice() else { return Err(bad()) };
                let (f, to) = (num(f).ok_or_else(bad)?, num(to).ok_or_else(bad)?);
                let n = n.as_integer().filter(|&n| n >= 2).ok_or_else(bad)? as usize;
                if !(f.is_finite() && to.is_finite() && f >= 0.0 && to > f) {
                    return Err(bad());
                }
                Some((f, to, n))
            }
            Some(_) => return Err(e(path, "campbell: must be a table".into())),
        };
        let runup_transient = match root.get("runup_transient") {
            None => TransientRunup::default(),
            Some(toml::Value::Table(t)) => {
                check_keys(t, &["duration_s", "from_rpm", "to_rpm"], "runup_transient", path)?;
                let field = |k: &str| -> anyhow::Result<Option<f64>> {
                    match t.get(k) {
                        None => Ok(None),
                        Some(v) => num(v).filter(|x| x.is_finite() && *x >= 0.0).map(Some).ok_or_else(|| e(path, format!("runup_transient: {k} must be a number >= 0"))),
                    }
                };
                let duration_s = field("duration_s")?.unwrap_or(1.0);
                if !(duration_s > 0.0 && duration_s <= 60.0) {
                    return Err(e(path, format!("runup_transient: duration_s {duration_s} must lie in (0, 60] s")));
                }
                TransientRunup { duration_s, from_rpm: field("from_rpm")?, to_rpm: field("to_rpm")? }
            }
            Some(_) => return Err(e(path, "runup_transient: must be a table".into())),
        };
        let params = match root.get("parameter") {
            Some(toml::Value::Array(a)) if !a.is_empty() => a.clone(),
            Some(toml::Value::Array(_)) | None => return Err(e(path, "study: no [[parameter]] given".into())),
            Some(_) => return Err(e(path, "parameter: must be [[parameter]] tables".into())),
        };
        let mut parameters = Vec::new();
        for (i, p) in params.iter().enumerate() {
            let who = format!("parameter {}", i + 1);
            let t = p.as_table().ok_or_else(|| e(path, format!("{who}: must be a table")))?;
            check_keys(t, &["path", "values", "range", "levels", "scale", "link"], &who, path)?;
            let ppath = get_str(t, "path", &who, path)?;
            let who = format!("{who} ('{ppath}')");
            let scale = match t.get("scale") {
                None => false,
                Some(toml::Value::Boolean(b)) => *b,
                Some(_) => return Err(e(path, format!("{who}: scale must be true or false"))),
            };
            let range = match t.get("range") {
                None => None,
                Some(v) => {
                    let bad = || e(path, format!("{who}: range must be [lo, hi] with finite lo < hi"));
                    let a = v.as_array().ok_or_else(bad)?;
                    let [lo, hi] = a.as_slice() else { return Err(bad()) };
                    let (lo, hi) = (num(lo).ok_or_else(bad)?, num(hi).ok_or_else(bad)?);
                    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                        return Err(bad());
                    }
                    Some([lo, hi])
                }
            };
            let mut values = Vec::new();
            match (t.get("values"), range, t.get("levels")) {
                (Some(_), Some(_), _) => return Err(e(path, format!("{who}: give either values or range, not both"))),
                (Some(_), _, Some(_)) => return Err(e(path, format!("{who}: levels belongs to range, not values"))),
                (Some(v), None, None) => {
                    let a = v.as_array().filter(|a| !a.is_empty()).ok_or_else(|| e(path, format!("{who}: values must be a non-empty list")))?;
                    for (j, x) in a.iter().enumerate() {
                        let pv = match x {
                            toml::Value::Array(inner) => ParamValue::Array(
                                inner.iter().map(num).collect::<Option<Vec<f64>>>().ok_or_else(|| e(path, format!("{who}: values[{j}] must hold numbers")))?,
                            ),
                            x => ParamValue::Num(num(x).ok_or_else(|| e(path, format!("{who}: values[{j}] must be a number or a list of numbers")))?),
                        };
                        let finite = match &pv {
                            ParamValue::Num(x) => x.is_finite(),
                            ParamValue::Array(a) => a.iter().all(|x| x.is_finite()),
                        };
                        if !finite {
                            return Err(e(path, format!("{who}: values[{j}] is not finite")));
                        }
                        values.push(pv);
                    }
                }
                (None, Some([lo, hi]), levels) => {
                    if sampling == Sampling::Factorial {
                        let n = match levels {
                            Some(toml::Value::Integer(n)) if *n >= 2 => *n as usize,
                            Some(_) => return Err(e(path, format!("{who}: levels must be an integer >= 2"))),
                            None => return Err(e(path, format!("{who}: range needs levels = n (or a [sampling] method = \"lhs\")"))),
                        };
                        values = (0..n).map(|k| ParamValue::Num(lo + (hi - lo) * k as f64 / (n - 1) as f64)).collect();
                    }
                }
                (None, None, _) => return Err(e(path, format!("{who}: give values = [...] or range = [lo, hi]"))),
            }
            if matches!(sampling, Sampling::Lhs { .. }) && range.is_none() {
                return Err(e(path, format!("{who}: LHS sampling needs range = [lo, hi]")));
            }
            let mut links = Vec::new();
            match t.get("link") {
                None => {}
                Some(toml::Value::Array(ls)) => {
                    if values.is_empty() {
                        return Err(e(path, format!("{who}: link needs values (a list or a factorial range), not sampling")));
                    }
                    for (li, l) in ls.iter().enumerate() {
                        let lw = format!("{who}: link {}", li + 1);
                        let lt = l.as_table().ok_or_else(|| e(path, format!("{lw}: must be a table")))?;
                        check_keys(lt, &["path", "values", "scale"], &lw, path)?;
                        let lpath = get_str(lt, "path", &lw, path)?;
                        let lscale = match lt.get("scale") {
                            None => false,
                            Some(toml::Value::Boolean(b)) => *b,
                            Some(_) => return Err(e(path, format!("{lw}: scale must be true or false"))),
                        };
                        let a = lt.get("values").and_then(|v| v.as_array()).ok_or_else(|| e(path, format!("{lw}: values must be a list, one per value of the parameter")))?;
                        if a.len() != values.len() {
                            return Err(e(path, format!("{lw}: {} values for the parameter's {} values", a.len(), values.len())));
                        }
                        let mut lv = Vec::new();
                        for (j, x) in a.iter().enumerate() {
                            lv.push(match x {
                                toml::Value::Array(inner) => ParamValue::Array(inner.iter().map(num).collect::<Option<Vec<f64>>>().ok_or_else(|| e(path, format!("{lw}: values[{j}] must hold numbers")))?),
                                x => ParamValue::Num(num(x).filter(|v| v.is_finite()).ok_or_else(|| e(path, format!("{lw}: values[{j}] must be a finite number or a list")))?),
                            });
                        }
                        links.push(Link { path: lpath, values: lv, scale: lscale });
                    }
                }
                Some(_) => return Err(e(path, format!("{who}: link must be [[parameter.link]] tables"))),
            }
            parameters.push(Parameter { path: ppath, values, range, scale, links });
        }
        let outs = match root.get("output") {
            Some(toml::Value::Array(a)) if !a.is_empty() => a.clone(),
            Some(toml::Value::Array(_)) | None => return Err(e(path, "study: no [[output]] given".into())),
            Some(_) => return Err(e(path, "output: must be [[output]] tables".into())),
        };
        let mut outputs: Vec<Output> = Vec::new();
        for (i, o) in outs.iter().enumerate() {
            let who = format!("output {}", i + 1);
            let t = o.as_table().ok_or_else(|| e(path, format!("{who}: must be a table")))?;
            let kind_s = get_str(t, "kind", &who, path)?;
            let name = match t.get("name") {
                None => kind_s.clone(),
                Some(toml::Value::String(s)) if !s.is_empty() && !s.contains([',', '"', '\n']) => s.clone(),
                Some(_) => return Err(e(path, format!("{who}: name must be a non-empty string without commas or quotes"))),
            };
            let who = format!("{who} ('{name}')");
            if outputs.iter().any(|x| x.name == name) {
                return Err(e(path, format!("{who}: name is used twice")));
            }
            let kind = match kind_s.as_str() {
                "first_critical_rpm" => {
                    check_keys(t, &["name", "kind", "order", "in_range"], &who, path)?;
                    let in_range = match t.get("in_range") {
                        None => false,
                        Some(toml::Value::Boolean(b)) => *b,
                        Some(_) => return Err(e(path, format!("{who}: in_range must be true or false"))),
                    };
                    OutputKind::FirstCriticalRpm { order: get_str(t, "order", &who, path)?, in_range }
                }
                "margin_to_range" => {
                    check_keys(t, &["name", "kind", "order"], &who, path)?;
                    OutputKind::MarginToRange { order: get_str(t, "order", &who, path)? }
                }
                "mode_hz" => {
                    check_keys(t, &["name", "kind", "part"], &who, path)?;
                    OutputKind::ModeHz { body: get_str(t, "part", &who, path)? }
                }
                "peak_frf" => {
                    check_keys(t, &["name", "kind", "input", "output", "band_hz", "points", "rpm"], &who, path)?;
                    let bad = || e(path, format!("{who}: band_hz must be [lo, hi] Hz with 0 <= lo < hi"));
                    let band = t.get("band_hz").and_then(|v| v.as_array()).ok_or_else(bad)?;
                    let [lo, hi] = band.as_slice() else { return Err(bad()) };
                    let (lo, hi) = (num(lo).ok_or_else(bad)?, num(hi).ok_or_else(bad)?);
                    if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo) {
                        return Err(bad());
                    }
                    let points = match t.get("points") {
                        None => 400,
                        Some(toml::Value::Integer(n)) if *n >= 2 => *n as usize,
                        Some(_) => return Err(e(path, format!("{who}: points must be an integer >= 2"))),
                    };
                    let rpm = match t.get("rpm") {
                        None => 0.0,
                        Some(v) => num(v).filter(|r| r.is_finite() && *r >= 0.0).ok_or_else(|| e(path, format!("{who}: rpm must be a number >= 0")))?,
                    };
                    OutputKind::PeakFrf { input: get_str(t, "input", &who, path)?, output: get_str(t, "output", &who, path)?, band_hz: [lo, hi], points, rpm }
                }
                "peak_order" | "peak_order_rpm" => {
                    check_keys(t, &["name", "kind", "sensor", "order"], &who, path)?;
                    OutputKind::PeakOrder { sensor: get_str(t, "sensor", &who, path)?, order: get_str(t, "order", &who, path)?, rpm: kind_s == "peak_order_rpm" }
                }
                "transient_peak_order" | "transient_peak_order_rpm" => {
                    check_keys(t, &["name", "kind", "sensor", "order"], &who, path)?;
                    OutputKind::TransientPeakOrder { sensor: get_str(t, "sensor", &who, path)?, order: get_str(t, "order", &who, path)?, rpm: kind_s == "transient_peak_order_rpm" }
                }
                k => return Err(e(path, format!("{who}: unknown kind '{k}' (use first_critical_rpm, mode_hz, margin_to_range, peak_frf, peak_order, peak_order_rpm, transient_peak_order, transient_peak_order_rpm)"))),
            };
            if !analyses.iter().any(|a| a == kind.analysis()) {
                return Err(e(path, format!("{who}: needs the '{}' analysis; add it to analyses", kind.analysis())));
            }
            outputs.push(Output { name, kind });
        }
        if outputs.iter().any(|o| o.kind.analysis() == "runup") && !analyses.iter().any(|a| a == "campbell") {
            return Err(e(path, "analyses: \"runup\" uses the Campbell speed grid; add \"campbell\"".into()));
        }
        let campbell_variants = match root.get("plots") {
            None => None,
            Some(toml::Value::Table(t)) => {
                check_keys(t, &["campbell_variants"], "plots", path)?;
                match t.get("campbell_variants") {
                    None => None,
                    Some(toml::Value::Array(a)) => Some(
                        a.iter()
                            .map(|v| v.as_integer().filter(|&i| i >= 0).map(|i| i as usize).ok_or_else(|| e(path, "plots: campbell_variants must be variant indices (integers >= 0)".into())))
                            .collect::<anyhow::Result<Vec<usize>>>()?,
                    ),
                    Some(_) => return Err(e(path, "plots: campbell_variants must be a list of variant indices".into())),
                }
            }
            Some(_) => return Err(e(path, "plots: must be a table".into())),
        };
        let study = Study { file: path.to_path_buf(), system, analyses, parameters, sampling, campbell_speeds, outputs, campbell_variants, runup_transient };
        if let Some(cv) = &study.campbell_variants {
            let n = study.variant_count();
            if let Some(bad) = cv.iter().find(|&&i| i >= n) {
                return Err(e(path, format!("plots: campbell_variants: variant {bad} is not in the design (indices 0..{})", n.saturating_sub(1))));
            }
        }
        Ok(study)
    }

    /// Number of variants of the design.
    pub fn variant_count(&self) -> usize {
        match self.sampling {
            Sampling::Factorial => self.parameters.iter().map(|p| p.values.len()).product(),
            Sampling::Lhs { samples, .. } => samples,
        }
    }

    /// The design: every variant with its parameter values, in index order (deterministic).
    pub fn variants(&self) -> Vec<Variant> {
        match self.sampling {
            Sampling::Factorial => {
                // Last parameter varies fastest.
                let total: usize = self.parameters.iter().map(|p| p.values.len()).product();
                (0..total)
                    .map(|index| {
                        let mut rest = index;
                        let mut vals = vec![ParamValue::Num(0.0); self.parameters.len()];
                        for (k, p) in self.parameters.iter().enumerate().rev() {
                            let n = p.values.len();
                            vals[k] = p.values[rest % n].clone();
                            rest /= n;
                        }
                        Variant { index, values: vals }
                    })
                    .collect()
            }
            Sampling::Lhs { samples, seed } => {
                let mut rng = SplitMix64(seed);
                let cols: Vec<Vec<f64>> = self
                    .parameters
                    .iter()
                    .map(|p| {
                        let [lo, hi] = p.range.unwrap_or([0.0, 1.0]);
                        let mut strata: Vec<usize> = (0..samples).collect();
                        // Fisher-Yates with the study's own PRNG: reproducible across platforms.
                        for i in (1..samples).rev() {
                            let j = (rng.next() % (i as u64 + 1)) as usize;
                            strata.swap(i, j);
                        }
                        strata.iter().map(|&s| lo + (hi - lo) * (s as f64 + rng.unit()) / samples as f64).collect()
                    })
                    .collect();
                (0..samples).map(|index| Variant { index, values: cols.iter().map(|c| ParamValue::Num(c[index])).collect() }).collect()
            }
        }
    }
}

/// splitmix64 (Steele, Lea, Flood 2014): tiny, fast, and the same numbers everywhere.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64-bit value.
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) (53 bits).
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // First outputs for seed 1234567 from the reference C implementation.
        let mut r = SplitMix64(1234567);
        assert_eq!(r.next(), 6457827717110365317);
        assert_eq!(r.next(), 3203168211198807973);
    }

    #[test]
    fn lhs_one_sample_per_stratum() {
        let text = "system = \"s.toml\"\nanalyses = [\"modes\"]\n[[parameter]]\npath = \"a.b\"\nrange = [0.0, 10.0]\n[[parameter]]\npath = \"c.d\"\nrange = [-1.0, 1.0]\n[sampling]\nmethod = \"lhs\"\nsamples = 5\nseed = 7\n[[output]]\nkind = \"mode_hz\"\npart = \"x\"\n";
        let s = Study::from_str(text, Path::new("study.toml")).unwrap();
        let v = s.variants();
        assert_eq!(v.len(), 5);
        for (k, p) in s.parameters.iter().enumerate() {
            let [lo, hi] = p.range.unwrap();
            let mut strata: Vec<usize> = v.iter().map(|x| ((x.values[k].axis_value() - lo) / (hi - lo) * 5.0).floor() as usize).collect();
            strata.sort();
            assert_eq!(strata, vec![0, 1, 2, 3, 4]);
        }
        assert_eq!(s.variants(), v);
    }
}
