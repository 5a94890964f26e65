//! Reduction recipes: which part, which interfaces (named sets or geometric selectors), how many
//! modes. Interfaces may be declared in the part TOML (`[[interface]]`), in a recipe TOML under
//! `reductions/`, or on the command line as `NAME=KIND:SELECTOR`.
//!
//! Selectors: a node-set name, `cylinder(r=R,z=A..B[,axis=x|y|z][,tol=T])` (nodes at radius R
//! from the axis through the origin, axial coordinate in [A, B]), `plane(x=V[,tol=T])`.

use super::coupling::{CouplingKind, Interface};
use crate::error::InputError;
use crate::mesh::Mesh;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A cylinder selector (SI units: m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderSelector {
    /// Radius from the axis (m).
    pub radius: f64,
    /// Axial range [a, b] (m).
    pub z: [f64; 2],
    /// Axis: "x", "y" or "z" (through the origin). Default "z".
    #[serde(default = "default_axis")]
    pub axis: String,
    /// Tolerance on radius and range (m). Default 1e-6 of the radius, at least 1e-9 m.
    #[serde(default)]
    pub tol: Option<f64>,
}

fn default_axis() -> String {
    "z".into()
}

/// A plane selector: nodes whose coordinate `axis` equals `value` (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSelector {
    /// "x", "y" or "z".
    pub axis: String,
    /// Coordinate value (m).
    pub value: f64,
    /// Tolerance (m), default 1e-9 m.
    #[serde(default)]
    pub tol: Option<f64>,
}

/// One interface declaration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InterfaceSpec {
    /// Interface name.
    pub name: String,
    /// `rbe3`, `rbe2` or `nodes`.
    pub kind: String,
    /// A node set of the mesh.
    #[serde(default)]
    pub set: Option<String>,
    /// Or a cylinder selector.
    #[serde(default)]
    pub cylinder: Option<CylinderSelector>,
    /// Or a plane selector.
    #[serde(default)]
    pub plane: Option<PlaneSelector>,
}

/// Reduction settings as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ReductionSpec {
    /// Number of fixed-interface modes.
    #[serde(default)]
    pub modes: Option<usize>,
    /// Or the cutoff frequency (Hz).
    #[serde(default)]
    pub fcut_hz: Option<f64>,
    /// Node set clamped before reduction.
    #[serde(default)]
    pub clamp: Option<String>,
    /// Interface defining the floating frame (stress stiffening is computed with it held).
    #[serde(default)]
    pub frame: Option<String>,
    /// Spin axis direction in part coordinates (default: the symmetry axis from the inertia).
    #[serde(default)]
    pub spin_axis: Option<[f64; 3]>,
    /// A point on the spin axis, m (default: the centre of mass).
    #[serde(default)]
    pub spin_point: Option<[f64; 3]>,
    /// Residual vectors for interior loads: "centrifugal", "gravity_x", "gravity_y", "gravity_z".
    #[serde(default)]
    pub residual_vectors: Vec<String>,
}

impl ReductionSpec {
    /// The (point, direction) of the spin axis when given; a point alone is ignored.
    pub fn spin(&self) -> Option<([f64; 3], [f64; 3])> {
        self.spin_axis.map(|a| (self.spin_point.unwrap_or([f64::NAN; 3]), a))
    }
}

/// A recipe file: `units = "SI"`, `part = "path"` (mesh or part TOML, relative to the recipe),
/// optional `name`, `material = "E,nu,rho"`, `[reduction]`, `[[interface]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecipeFile {
    /// Must be "SI".
    pub units: String,
    /// Part name (default: file stem).
    #[serde(default)]
    pub name: Option<String>,
    /// Mesh or part file, relative to the recipe.
    pub part: PathBuf,
    /// Material for meshes without one: "E,nu,rho".
    #[serde(default)]
    pub material: Option<String>,
    /// Reduction settings.
    #[serde(default)]
    pub reduction: ReductionSpec,
    /// Interfaces.
    #[serde(default)]
    pub interface: Vec<InterfaceSpec>,
}

fn axis_index(a: &str, what: &str) -> Result<usize, InputError> {
    match a.trim().to_ascii_lowercase().as_str() {
        "x" => Ok(0),
        "y" => Ok(1),
        "z" => Ok(2),
        _ => Err(InputError::Entity(format!("{what}: axis '{a}' must be x, y or z"))),
    }
}

/// Resolve one interface declaration on a mesh. Errors name the interface and what is missing.
pub fn resolve(mesh: &Mesh, spec: &InterfaceSpec) -> Result<Interface, InputError> {
    let what = format!("interface '{}'", spec.name);
    let kind = CouplingKind::parse(&spec.kind).ok_or_else(|| {
        InputError::Entity(format!("{what}: kind '{}' must be rbe3, rbe2 or nodes", spec.kind))
    })?;
    let given = [spec.set.is_some(), spec.cylinder.is_some(), spec.plane.is_some()].iter().filter(|b| **b).count();
    if given != 1 {
        return Err(InputError::Entity(format!("{what}: give exactly one of set, cylinder, plane")));
    }
    let nodes: Vec<usize> = if let Some(s) = &spec.set {
        mesh.node_set(s)
            .cloned()
            .ok_or_else(|| {
                let names: Vec<&String> = mesh.node_sets.keys().collect();
                InputError::Entity(format!("{what}: unknown node set '{s}' (the mesh has {names:?})"))
            })?
    } else if let Some(c) = &spec.cylinder {
        let ax = axis_index(&c.axis, &what)?;
        if !(c.radius > 0.0) || !(c.z[1] >= c.z[0]) {
            return Err(InputError::Entity(format!("{what}: cylinder needs radius > 0 and z = [a, b] with a <= b")));
        }
        let tol = c.tol.unwrap_or((1e-6 * c.radius).max(1e-9));
        let (p, q) = ((ax + 1) % 3, (ax + 2) % 3);
        (0..mesh.node_count())
            .filter(|&i| {
                let x = mesh.coords[i];
                let r = (x[p] * x[p] + x[q] * x[q]).sqrt();
                (r - c.radius).abs() <= tol && x[ax] >= c.z[0] - tol && x[ax] <= c.z[1] + tol
            })
            .collect()
    } else if let Some(pl) = &spec.plane {
        let ax = axis_index(&pl.axis, &what)?;
        let tol = pl.tol.unwrap_or(1e-9);
        (0..mesh.node_count()).filter(|&i| (mesh.coords[i][ax] - pl.value).abs() <= tol).collect()
    } else {
        Vec::new()
    };
    let used = mesh.used_nodes();
    let nodes: Vec<usize> = nodes.into_iter().filter(|&n| used[n]).collect();
    if nodes.is_empty() {
        return Err(InputError::Entity(format!("{what}: selects no nodes of the mesh")));
    }
    Ok(Interface { name: spec.name.clone(), kind, nodes })
}

/// Parse a command-line interface `NAME=KIND:SELECTOR`.
pub fn parse_cli_interface(text: &str) -> Result<InterfaceSpec, InputError> {
    let bad = |m: &str| InputError::Entity(format!("--interface '{text}': {m} (expected NAME=KIND:SET, e.g. seat=rbe3:SEAT_A or tip=nodes:plane(x=4))"));
    let (name, rest) = text.split_once('=').ok_or_else(|| bad("missing '='"))?;
    let (kind, sel) = rest.split_once(':').ok_or_else(|| bad("missing ':'"))?;
    if name.trim().is_empty() || sel.trim().is_empty() {
        return Err(bad("empty name or selector"));
    }
    let mut spec = InterfaceSpec { name: name.trim().into(), kind: kind.trim().into(), set: None, cylinder: None, plane: None };
    let sel = sel.trim();
    let args = |s: &str, head: &str| -> Option<Vec<(String, String)>> {
        let inner = s.strip_prefix(head)?.strip_prefix('(')?.strip_suffix(')')?;
        Some(inner.split(',').filter_map(|kv| kv.split_once('=').map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))).collect())
    };
    let num = |v: &str| v.parse::<f64>().map_err(|_| bad(&format!("'{v}' is not a number")));
    if let Some(kv) = args(sel, "cylinder") {
        let mut c = CylinderSelector { radius: f64::NAN, z: [f64::NEG_INFINITY, f64::INFINITY], axis: "z".into(), tol: None };
        for (k, v) in kv {
            match k.as_str() {
                "r" | "radius" => c.radius = num(&v)?,
                "z" => {
                    let (a, b) = v.split_once("..").ok_or_else(|| bad("z range must be A..B"))?;
                    c.z = [num(a)?, num(b)?];
                }
                "axis" => c.axis = v,
                "tol" => c.tol = Some(num(&v)?),
                _ => return Err(bad(&format!("unknown cylinder argument '{k}'"))),
            }
        }
        spec.cylinder = Some(c);
    } else if let Some(kv) = args(sel, "plane") {
        let mut p = PlaneSelector { axis: String::new(), value: f64::NAN, tol: None };
        for (k, v) in kv {
            match k.as_str() {
                "x" | "y" | "z" => {
                    p.axis = k.clone();
                    p.value = num(&v)?;
                }
                "tol" => p.tol = Some(num(&v)?),
                _ => return Err(bad(&format!("unknown plane argument '{k}'"))),
            }
        }
        if p.axis.is_empty() {
            return Err(bad("plane needs x=, y= or z="));
        }
        spec.plane = Some(p);
    } else {
        spec.set = Some(sel.to_string());
    }
    Ok(spec)
}

/// The default reduction recipes (file name, TOML text) of `reductions/`, embedded.
pub fn default_recipes() -> Vec<(&'static str, &'static str)> {
    vec![
        ("drive_shaft.toml", include_str!("../../reductions/drive_shaft.toml")),
        ("sleeve.toml", include_str!("../../reductions/sleeve.toml")),
        ("core_bit.toml", include_str!("../../reductions/core_bit.toml")),
        ("chuck_inner.toml", include_str!("../../reductions/chuck_inner.toml")),
        ("chuck_outer.toml", include_str!("../../reductions/chuck_outer.toml")),
    ]
}

/// Parse recipe text (`path` for messages; the part path is left as written).
pub fn parse_recipe(text: &str, path: &Path) -> Result<RecipeFile, InputError> {
    let r: RecipeFile = toml::from_str(text).map_err(|e| match e.span() {
        Some(s) => InputError::at_line(path, text[..s.start].matches('\n').count() + 1, e.message().trim().to_string()),
        None => InputError::in_file(path, e.message().trim().to_string()),
    })?;
    if !r.units.eq_ignore_ascii_case("SI") {
        return Err(InputError::in_file(path, format!("units '{}' unsupported, only \"SI\"", r.units)));
    }
    Ok(r)
}

/// Read a recipe file; the part path is resolved relative to the recipe.
pub fn read_recipe(path: &Path) -> Result<RecipeFile, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
    let mut r = parse_recipe(&text, path)?;
    if r.part.is_relative() {
        r.part = path.parent().unwrap_or(Path::new(".")).join(&r.part);
    }
    Ok(r)
}

/// True when a TOML file is a recipe (has a top-level `part = "..."` string) rather than a part.
pub fn is_recipe(path: &Path) -> bool {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .map(|t| matches!(t.get("part"), Some(toml::Value::String(_))))
        .unwrap_or(false)
}
