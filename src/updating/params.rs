//! Updating parameters: the `PARAMS.toml` file, and applying parameter values to a part
//! definition (field paths into the definition, material properties).

use crate::error::InputError;
use crate::mesh::generators::PartDefinition;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

/// What a parameter changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ParamKind {
    /// A numeric field of the part definition, by dotted path ("tube.outer_diameter",
    /// "segment[2].length", 1-based indices); the part is regenerated. Several fields tied to
    /// one value are given comma-separated ("tube.inner_diameter, crown.inner_diameter": one
    /// bore through all pieces); the first field's value is the start.
    Geometry {
        /// Field path, relative to the kind table (`[part]`) or to the definition root.
        path: String,
    },
    /// Young's modulus of a named material (Pa).
    YoungsModulus {
        /// Material name.
        material: String,
    },
    /// Density of a named material (kg/m^3).
    Density {
        /// Material name.
        material: String,
    },
    /// A numeric field of a system file, by the design-study path (`connector.NAME.FIELD[i]`,
    /// `rigid_body.NAME.mass`, `part.NAME.rayleigh[1]`, `part.NAME.mesh.KEY...`; see
    /// `study::apply`). With `factor = true` the parameter is a dimensionless factor on the
    /// field's value in the file (a whole array, e.g. a bearing's force table), start 1.
    System {
        /// Study path.
        path: String,
        /// The value is a factor on the file's value.
        #[serde(default)]
        factor: bool,
    },
}

/// How the optimizer sees a parameter: log scale keeps it positive and makes steps relative.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    /// z = ln(x / x0).
    #[default]
    Log,
    /// z = (x - x0) / |x0|.
    Linear,
}

/// One updating parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// Name used in reports.
    pub name: String,
    /// What it changes.
    #[serde(flatten)]
    pub kind: ParamKind,
    /// Start value (SI); None = the model's value.
    #[serde(default)]
    pub initial: Option<f64>,
    /// Lower bound (SI); None = unbounded (0 for log scale).
    #[serde(default)]
    pub lower: Option<f64>,
    /// Upper bound (SI); None = unbounded.
    #[serde(default)]
    pub upper: Option<f64>,
    /// Optimizer scale.
    #[serde(default)]
    pub scale: Scale,
}

impl Parameter {
    /// Bounds (lower, upper) around the start value `x`: the given ones, else six decades
    /// either side on log scale and none on linear scale.
    pub fn bounds(&self, x: f64) -> (f64, f64) {
        let l = self.lower.unwrap_or(if self.scale == Scale::Log { x * 1e-6 } else { f64::NEG_INFINITY });
        let u = self.upper.unwrap_or(if self.scale == Scale::Log { x * 1e6 } else { f64::INFINITY });
        (l, u)
    }

    /// SI unit of the parameter value.
    pub fn unit(&self) -> &'static str {
        match self.kind {
            ParamKind::Geometry { .. } => "m",
            ParamKind::YoungsModulus { .. } => "Pa",
            ParamKind::Density { .. } => "kg/m^3",
            ParamKind::System { factor: true, .. } => "1",
            ParamKind::System { .. } => "SI",
        }
    }
}

/// The optional `[options]` table of `PARAMS.toml` (system updating; part updates take the
/// defaults of `UpdateOptions` and reject the table's system-only keys silently unused).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamsOptions {
    /// Maximum LM iterations.
    pub max_iterations: Option<usize>,
    /// Relative finite-difference step in the scaled parameters.
    pub fd_step: Option<f64>,
    /// |correlation| above which two parameters are flagged.
    pub correlation_limit: Option<f64>,
    /// Weight of the damping residuals (zeta_model - zeta_meas)/zeta_meas; 0 or absent: the
    /// measured damping ratios are not used.
    pub damping_weight: Option<f64>,
    /// Stop when the RMS of the residuals is at most this (default 1e-6, i.e. 1e-4 % in
    /// frequency: far below any measurement's precision).
    pub residual_tolerance: Option<f64>,
    /// Broyden updates of the Jacobian between finite-difference ones (default true; see
    /// `lm::LmOptions::broyden`).
    pub broyden: Option<bool>,
    /// Smallest MAC (at the sensors) accepted for a pair (default 0.6).
    pub mac_min: Option<f64>,
    /// Relative frequency window of MAC pairing (default 0.3: model modes within +-30 %).
    pub frequency_window: Option<f64>,
    /// System variant (default: the file's `operating.variant`).
    pub variant: Option<String>,
    /// Connectors to leave out.
    #[serde(default)]
    pub without: Vec<String>,
    /// Number of system modes at rest (default: the file's `analysis.modes`).
    pub modes: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamsFile {
    #[serde(default)]
    units: Option<String>,
    #[serde(default)]
    options: ParamsOptions,
    #[serde(default)]
    parameter: Vec<Parameter>,
}

/// Parse `PARAMS.toml` text; `path` is used in messages.
pub fn parse_params(text: &str, path: &Path) -> Result<Vec<Parameter>, InputError> {
    parse_params_with_options(text, path).map(|p| p.0)
}

/// Parse `PARAMS.toml` text with its `[options]` table.
pub fn parse_params_with_options(text: &str, path: &Path) -> Result<(Vec<Parameter>, ParamsOptions), InputError> {
    let line_at = |off: usize| text[..off.min(text.len())].matches('\n').count() + 1;
    let f: ParamsFile = toml::from_str(text).map_err(|e| match e.span() {
        Some(s) => InputError::at_line(path, line_at(s.start), e.message().trim().to_string()),
        None => InputError::in_file(path, e.message().trim().to_string()),
    })?;
    if let Some(u) = &f.units
        && !u.eq_ignore_ascii_case("SI")
    {
        return Err(InputError::in_file(path, format!("units = \"{u}\": only \"SI\" is supported")));
    }
    if f.parameter.is_empty() {
        return Err(InputError::in_file(path, "no [[parameter]] given"));
    }
    for (k, p) in f.parameter.iter().enumerate() {
        let who = format!("parameter {} '{}'", k + 1, p.name);
        if p.name.trim().is_empty() {
            return Err(InputError::in_file(path, format!("parameter {}: empty name", k + 1)));
        }
        if f.parameter[..k].iter().any(|q| q.name == p.name) {
            return Err(InputError::in_file(path, format!("{who}: duplicate name")));
        }
        for (what, v) in [("initial", p.initial), ("lower", p.lower), ("upper", p.upper)] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return Err(InputError::in_file(path, format!("{who}: {what} {v} must be finite")));
                }
                if p.scale == Scale::Log && v <= 0.0 {
                    return Err(InputError::in_file(path, format!("{who}: {what} {v} must be > 0 on log scale")));
                }
            }
        }
        if let (Some(l), Some(u)) = (p.lower, p.upper)
            && !(l < u)
        {
            return Err(InputError::in_file(path, format!("{who}: lower {l} must be < upper {u}")));
        }
    }
    let o = &f.options;
    for (what, v, ok) in [
        ("fd_step", o.fd_step, o.fd_step.is_none_or(|x| x.is_finite() && x > 0.0 && x < 0.5)),
        ("correlation_limit", o.correlation_limit, o.correlation_limit.is_none_or(|x| x > 0.0 && x < 1.0)),
        ("damping_weight", o.damping_weight, o.damping_weight.is_none_or(|x| x.is_finite() && x >= 0.0)),
        ("residual_tolerance", o.residual_tolerance, o.residual_tolerance.is_none_or(|x| x.is_finite() && x >= 0.0)),
        ("mac_min", o.mac_min, o.mac_min.is_none_or(|x| (0.0..=1.0).contains(&x))),
        ("frequency_window", o.frequency_window, o.frequency_window.is_none_or(|x| x.is_finite() && x > 0.0)),
    ] {
        if !ok {
            return Err(InputError::in_file(path, format!("options: {what} = {} is out of range", v.unwrap_or(f64::NAN))));
        }
    }
    if o.modes == Some(0) {
        return Err(InputError::in_file(path, "options: modes must be >= 1"));
    }
    Ok((f.parameter, f.options))
}

/// Read a `PARAMS.toml` file.
pub fn read_params(path: &Path) -> Result<Vec<Parameter>, InputError> {
    read_params_with_options(path).map(|p| p.0)
}

/// Read a `PARAMS.toml` file with its `[options]` table.
pub fn read_params_with_options(path: &Path) -> Result<(Vec<Parameter>, ParamsOptions), InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
    parse_params_with_options(&text, path)
}

fn system_kind_error(def: &PartDefinition, p: &Parameter) -> InputError {
    InputError::Entity(format!("part '{}': parameter '{}' has kind = \"system\", which applies to a system file, not to a part definition", def.name, p.name))
}

/// One step of a dotted path: a key with an optional 1-based index ("segment[2]").
fn split_step(step: &str) -> Option<(&str, Option<usize>)> {
    match step.split_once('[') {
        None => Some((step, None)),
        Some((k, rest)) => {
            let n: usize = rest.strip_suffix(']')?.trim().parse().ok()?;
            if n == 0 { None } else { Some((k, Some(n - 1))) }
        }
    }
}

fn walk_mut<'a>(root: &'a mut Value, path: &str) -> Option<&'a mut Value> {
    let mut cur = root;
    for step in path.split('.') {
        let (key, idx) = split_step(step)?;
        cur = cur.as_object_mut()?.get_mut(key)?;
        if let Some(i) = idx {
            cur = cur.as_array_mut()?.get_mut(i)?;
        }
    }
    Some(cur)
}

/// The JSON object of the kind-specific geometry (the `[part]` table), inside the definition.
fn kind_table(root: &mut Value) -> Option<&mut Value> {
    root.get_mut("geometry")?.as_object_mut()?.values_mut().next()
}

/// Resolve `path` to a numeric (or unset optional) field: first relative to `[part]`,
/// then from the definition root ("materials[1].density").
fn field_mut<'a>(root: &'a mut Value, path: &str) -> Option<&'a mut Value> {
    let in_kind = kind_table(root).and_then(|k| walk_mut(k, path)).is_some_and(|v| v.is_number() || v.is_null());
    let v = if in_kind { kind_table(root).and_then(|k| walk_mut(k, path)) } else { walk_mut(root, path) }?;
    if v.is_number() || v.is_null() { Some(v) } else { None }
}

fn path_error(def: &PartDefinition, path: &str) -> InputError {
    InputError::Entity(format!(
        "part '{}': parameter path '{path}' is not a numeric field of the part definition (paths are relative to [part], e.g. \"tube.outer_diameter\", \"segment[2].length\")",
        def.name
    ))
}

/// Value of the numeric field at `path`; None for an unset optional field.
pub fn get_field(def: &PartDefinition, path: &str) -> Result<Option<f64>, InputError> {
    let mut v = serde_json::to_value(def).map_err(|e| InputError::Entity(format!("part '{}': {e}", def.name)))?;
    let f = field_mut(&mut v, path).ok_or_else(|| path_error(def, path))?;
    Ok(f.as_f64())
}

/// A copy of `def` with the numeric field at `path` set to `value` (serde round trip).
pub fn set_field(def: &PartDefinition, path: &str, value: f64) -> Result<PartDefinition, InputError> {
    let mut v = serde_json::to_value(def).map_err(|e| InputError::Entity(format!("part '{}': {e}", def.name)))?;
    let f = field_mut(&mut v, path).ok_or_else(|| path_error(def, path))?;
    let num = serde_json::Number::from_f64(value)
        .ok_or_else(|| InputError::Entity(format!("part '{}': value {value} for '{path}' is not finite", def.name)))?;
    *f = Value::Number(num);
    serde_json::from_value(v).map_err(|e| InputError::Entity(format!("part '{}': setting '{path}' = {value}: {e}", def.name)))
}

fn material_index(def: &PartDefinition, name: &str) -> Result<usize, InputError> {
    def.materials.iter().position(|m| m.name == name).ok_or_else(|| {
        let have: Vec<&str> = def.materials.iter().map(|m| m.name.as_str()).collect();
        InputError::Entity(format!("part '{}': material '{name}' not defined (have: {})", def.name, have.join(", ")))
    })
}

/// The model's current value of a parameter.
pub fn current_value(def: &PartDefinition, p: &Parameter) -> Result<f64, InputError> {
    let v = match &p.kind {
        ParamKind::Geometry { path } => {
            // Several fields tied to one value ("tube.inner_diameter, crown.inner_diameter"):
            // the first one's value is the parameter's.
            let fields: Vec<&str> = path.split(',').map(str::trim).collect();
            let v = get_field(def, fields[0])?;
            for f in &fields[1..] {
                get_field(def, f)?;
            }
            v
        }
        ParamKind::YoungsModulus { material } => Some(def.materials[material_index(def, material)?].youngs_modulus),
        ParamKind::Density { material } => Some(def.materials[material_index(def, material)?].density),
        ParamKind::System { .. } => return Err(system_kind_error(def, p)),
    };
    v.ok_or_else(|| {
        InputError::Entity(format!("part '{}': parameter '{}' refers to an unset field: give `initial`", def.name, p.name))
    })
}

/// A copy of `def` with all parameters set to `values`.
pub fn apply(def: &PartDefinition, params: &[Parameter], values: &[f64]) -> Result<PartDefinition, InputError> {
    let mut d = def.clone();
    for (p, &x) in params.iter().zip(values) {
        match &p.kind {
            ParamKind::Geometry { path } => {
                for f in path.split(',').map(str::trim) {
                    d = set_field(&d, f, x)?;
                }
            }
            ParamKind::YoungsModulus { material } => {
                let i = material_index(&d, material)?;
                d.materials[i].youngs_modulus = x;
            }
            ParamKind::Density { material } => {
                let i = material_index(&d, material)?;
                d.materials[i].density = x;
            }
            ParamKind::System { .. } => return Err(system_kind_error(def, p)),
        }
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generators::{PartGeometry, parse_part_toml};

    const TUBE: &str = r#"
[part]
kind = "tube"
name = "t"
outer_diameter = 0.05
wall = 0.003
length = 0.5
material = "steel"
[[material]]
name = "steel"
youngs_modulus = 210e9
poisson_ratio = 0.3
density = 7850.0
"#;

    #[test]
    fn path_setter_and_errors() {
        let d = parse_part_toml(TUBE, Path::new("t.toml")).unwrap();
        assert_eq!(get_field(&d, "outer_diameter").unwrap(), Some(0.05));
        let d2 = set_field(&d, "wall", 0.004).unwrap();
        let PartGeometry::Tube(t) = &d2.geometry else { panic!() };
        assert_eq!(t.wall, 0.004);
        assert_eq!(get_field(&d, "materials[1].density").unwrap(), Some(7850.0));
        let e = set_field(&d, "tube.outer_diameter", 1.0).unwrap_err().to_string();
        assert!(e.contains("tube.outer_diameter") && e.contains("'t'"), "{e}");
        assert!(set_field(&d, "material", 1.0).is_err(), "string field is not numeric");
        let p = Parameter {
            name: "E".into(),
            kind: ParamKind::YoungsModulus { material: "alu".into() },
            initial: None,
            lower: None,
            upper: None,
            scale: Scale::Log,
        };
        let e = current_value(&d, &p).unwrap_err().to_string();
        assert!(e.contains("alu") && e.contains("steel"), "{e}");
    }

    #[test]
    fn tied_fields_move_together() {
        let d = parse_part_toml(TUBE, Path::new("t.toml")).unwrap();
        let p = |path: &str| Parameter {
            name: "tied".into(),
            kind: ParamKind::Geometry { path: path.into() },
            initial: None,
            lower: None,
            upper: None,
            scale: Scale::Log,
        };
        let tied = p("outer_diameter, materials[1].density");
        assert_eq!(current_value(&d, &tied).unwrap(), 0.05, "the first field gives the value");
        let d2 = apply(&d, std::slice::from_ref(&tied), &[0.052]).unwrap();
        assert_eq!(get_field(&d2, "outer_diameter").unwrap(), Some(0.052));
        assert_eq!(d2.materials[0].density, 0.052);
        let e = current_value(&d, &p("outer_diameter, tube.bogus")).unwrap_err().to_string();
        assert!(e.contains("tube.bogus"), "{e}");
    }

    #[test]
    fn params_file() {
        let t = r#"
units = "SI"
[[parameter]]
name = "od"
kind = "geometry"
path = "outer_diameter"
lower = 0.04
upper = 0.06
scale = "linear"
[[parameter]]
name = "E"
kind = "youngs_modulus"
material = "steel"
"#;
        let p = parse_params(t, Path::new("p.toml")).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].scale, Scale::Linear);
        assert_eq!(p[1].kind, ParamKind::YoungsModulus { material: "steel".into() });
        let bad = t.replace("upper = 0.06", "upper = 0.03");
        assert!(parse_params(&bad, Path::new("p.toml")).unwrap_err().to_string().contains("lower"));
        let bad = t.replace("kind = \"geometry\"", "kind = \"color\"");
        let e = parse_params(&bad, Path::new("p.toml")).unwrap_err().to_string();
        assert!(e.starts_with("p.toml:"), "{e}");
    }
}

/// Physical values from scaled ones: log scaling z = ln(x / x0), linear z = (x - x0) / |x0|.
pub fn from_scaled(params: &[Parameter], x0: &[f64], z: &[f64]) -> Vec<f64> {
    z.iter()
        .zip(params)
        .zip(x0)
        .map(|((&z, p), &x0)| match p.scale {
            Scale::Log => x0 * z.exp(),
            Scale::Linear => x0 + z * x0.abs().max(1e-300),
        })
        .collect()
}

/// Scaled values of physical ones (the inverse of [`from_scaled`]).
pub fn to_scaled(params: &[Parameter], x0: &[f64], x: &[f64]) -> Vec<f64> {
    x.iter()
        .zip(params)
        .zip(x0)
        .map(|((&x, p), &x0)| match p.scale {
            Scale::Log => (x / x0).ln(),
            Scale::Linear => (x - x0) / x0.abs().max(1e-300),
        })
        .collect()
}
