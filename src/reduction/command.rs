//! The `reduce` job: resolve inputs and interfaces, reduce through the cache, optionally verify
//! against the full model, report as JSON.

use super::cache::{CacheOutcome, cached_reduce, key_hex, content_key, write_file};
use super::coupling::Interface;
use super::craig_bampton::{ModeSelection, ReductionSettings, Superelement, coupled_problem};
use super::recipe::{InterfaceSpec, ReductionSpec, is_recipe, read_recipe, resolve};
use crate::error::InputError;
use crate::mesh::Mesh;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Command-line options of `reduce` that apply to every input.
#[derive(Debug, Clone, Default)]
pub struct ReduceOptions {
    /// Interfaces from the command line (added to those of the part or recipe).
    pub interfaces: Vec<InterfaceSpec>,
    /// Fixed-interface mode count.
    pub modes: Option<usize>,
    /// Or a cutoff (Hz).
    pub fcut_hz: Option<f64>,
    /// Node set clamped before reduction.
    pub clamp: Option<String>,
    /// Material for meshes without one.
    pub material: Option<String>,
    /// Compare with the full model.
    pub verify: bool,
    /// Cache directory.
    pub cache_dir: PathBuf,
    /// Frame interface (overrides the recipe's `frame`).
    pub frame: Option<String>,
}

/// One reduced-vs-full frequency pair.
#[derive(Debug, Clone, Serialize)]
pub struct CheckPair {
    /// Full model (Hz).
    pub full_hz: f64,
    /// Reduced model (Hz).
    pub reduced_hz: f64,
    /// (reduced - full) / full.
    pub rel_error: f64,
}

/// JSON report of one reduction.
#[derive(Debug, Clone, Serialize)]
pub struct ReduceReport {
    /// Part name.
    pub part: String,
    /// Boundary DOFs.
    pub boundary_dofs: usize,
    /// Fixed-interface modes.
    pub modal_dofs: usize,
    /// Cutoff (Hz).
    pub fcut_hz: f64,
    /// Mass of the part (kg, from the consistent mass of the full mesh).
    pub mass_kg: f64,
    /// Rigid-body mass of the reduced model (kg); absent when the part is clamped.
    pub mass_reduced_kg: Option<f64>,
    /// Mass of the full mesh (kg).
    pub mass_full_kg: f64,
    /// Fixed-interface (interfaces held) natural frequencies of the retained modes (Hz).
    pub fixed_interface_hz: Vec<f64>,
    /// Interfaces: name, kind, boundary DOF count.
    pub interfaces: Vec<serde_json::Value>,
    /// Full vs reduced frequencies (free-free, or clamped), with `--verify`.
    pub check: Vec<CheckPair>,
    /// "free-free" or "clamped at SET".
    pub check_condition: String,
    /// Cache outcome: hit, built, rebuilt.
    pub cache: String,
    /// Superelement file.
    pub file: String,
    /// Content key (hex).
    pub key: String,
    /// Wall time (s).
    pub time_s: f64,
}

/// Inputs resolved from one command-line argument.
pub struct ResolvedInput {
    /// Part name.
    pub name: String,
    /// Mesh.
    pub mesh: Mesh,
    /// Interfaces.
    pub interfaces: Vec<Interface>,
    /// Settings.
    pub settings: ReductionSettings,
    /// Clamp set name (for the report).
    pub clamp_name: Option<String>,
}

/// Resolve a mesh, part TOML or recipe with the command-line options.
pub fn resolve_input(path: &Path, opts: &ReduceOptions) -> anyhow::Result<ResolvedInput> {
    let mut specs: Vec<InterfaceSpec> = Vec::new();
    let mut red = ReductionSpec::default();
    let mut material = opts.material.clone();
    let (mesh_path, mut name) = if path.extension().map(|e| e == "toml").unwrap_or(false) && is_recipe(path) {
        let r = read_recipe(path)?;
        specs.extend(r.interface.clone());
        red = r.reduction.clone();
        if material.is_none() {
            material = r.material.clone();
        }
        let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        (r.part.clone(), r.name.clone().unwrap_or(stem))
    } else {
        (path.to_path_buf(), path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default())
    };
    if mesh_path.extension().map(|e| e == "toml").unwrap_or(false) {
        let def = crate::mesh::generators::read_part_toml(&mesh_path)?;
        specs.extend(def.interfaces.clone());
        if let Some(r) = &def.reduction {
            if red == ReductionSpec::default() {
                red = r.clone();
            }
        }
        name = def.name.clone();
    }
    let mat = match &material {
        Some(m) => Some(crate::mesh::load::parse_material(m)?),
        None => None,
    };
    let loaded = crate::mesh::load::load_mesh(&mesh_path, mat.as_ref())?;
    specs.extend(opts.interfaces.iter().cloned());
    if specs.is_empty() {
        return Err(InputError::in_file(path, "no interfaces: declare [[interface]] or give --interface NAME=KIND:SET").into());
    }
    let mut seen = std::collections::HashSet::new();
    for s in &specs {
        if !seen.insert(s.name.to_ascii_lowercase()) {
            return Err(InputError::in_file(path, format!("interface '{}' declared twice", s.name)).into());
        }
    }
    let interfaces: Vec<Interface> = specs
        .iter()
        .map(|s| resolve(&loaded.mesh, s).map_err(|e| InputError::in_file(path, e.to_string())))
        .collect::<Result<_, _>>()?;
    let modes = match (opts.modes.or(red.modes), opts.fcut_hz.or(red.fcut_hz)) {
        (Some(_), Some(_)) if opts.modes.is_some() && opts.fcut_hz.is_some() => {
            return Err(InputError::Entity("give either --modes or --fcut, not both".into()).into());
        }
        (_, Some(f)) if opts.modes.is_none() => {
            if !(f > 0.0) {
                return Err(InputError::Entity(format!("--fcut {f}: must be > 0 Hz")).into());
            }
            ModeSelection::Cutoff(f)
        }
        (Some(n), _) => ModeSelection::Count(n),
        (None, None) => ModeSelection::Count(20),
        (None, Some(f)) => ModeSelection::Cutoff(f),
    };
    let clamp_name = opts.clamp.clone().or(red.clamp.clone());
    let clamp_nodes = match &clamp_name {
        Some(s) => {
            // Same selectors as interfaces: a set name, cylinder(...) or plane(...).
            let spec = super::recipe::parse_cli_interface(&format!("clamp=nodes:{s}"))
                .map_err(|e| InputError::in_file(path, e.to_string()))?;
            resolve(&loaded.mesh, &spec).map_err(|e| InputError::in_file(path, e.to_string()))?.nodes
        }
        None => loaded.fixed_dofs.iter().map(|&(n, _)| n).collect::<std::collections::BTreeSet<_>>().into_iter().collect(),
    };
    let frame_interface = opts.frame.clone().or(red.frame.clone());
    if let Some(f) = &frame_interface {
        if !interfaces.iter().any(|i| i.name.eq_ignore_ascii_case(f) && i.kind != super::coupling::CouplingKind::Nodes) {
            return Err(InputError::in_file(path, format!("frame interface '{f}' must be an rbe3 or rbe2 interface of the part")).into());
        }
    }
    Ok(ResolvedInput { name, mesh: loaded.mesh, interfaces, settings: ReductionSettings { modes, clamp_nodes, frame_interface, spin_axis: red.spin(), residual_vectors: red.residual_vectors.clone() }, clamp_name })
}

/// Reduced vs full frequencies: elastic modes below fcut/2 (at least 6, at most 30).
pub fn verify(input: &ResolvedInput, se: &Superelement) -> anyhow::Result<Vec<CheckPair>> {
    let red = se.frequencies_hz(&[])?;
    let free = input.settings.clamp_nodes.is_empty();
    let rigid = if free { 6 } else { 0 };
    let elastic_red: Vec<f64> = red.iter().skip(rigid).copied().collect();
    let n_cmp = elastic_red.iter().filter(|&&f| f <= 0.5 * se.fcut_hz).count().clamp(6.min(elastic_red.len()), 30);
    let cp = coupled_problem(&input.mesh, &input.interfaces, &input.settings.clamp_nodes)?;
    let full = crate::eigen::lanczos::solve_generalized(
        &cp.k,
        &cp.m,
        &crate::eigen::lanczos::EigenOptions { n_modes: n_cmp + rigid, ..Default::default() },
    )?;
    let fr = full.rigid_body_modes;
    Ok(full
        .frequencies_hz
        .iter()
        .skip(fr)
        .zip(elastic_red.iter())
        .take(n_cmp)
        .map(|(&f, &r)| CheckPair { full_hz: f, reduced_hz: r, rel_error: (r - f) / f })
        .collect())
}

/// Reduce one input through the cache and build its report.
pub fn reduce_one(
    path: &Path,
    opts: &ReduceOptions,
    out: Option<&Path>,
    warn: &dyn Fn(&str),
    progress: &dyn Fn(&str),
) -> anyhow::Result<(Superelement, ReduceReport)> {
    let t0 = std::time::Instant::now();
    let input = resolve_input(path, opts)?;
    let (se, outcome, file) =
        cached_reduce(&opts.cache_dir, &input.name, &input.mesh, &input.interfaces, &input.settings, warn, progress)
            .map_err(|e| e.context(format!("reducing part '{}' ({})", input.name, path.display())))?;
    if let Some(o) = out {
        let key = content_key(&input.mesh, &input.interfaces, &input.settings);
        write_file(o, &se, &key)?;
    }
    let check = if opts.verify {
        progress("verifying against the full model");
        verify(&input, &se)?
    } else {
        Vec::new()
    };
    let key = content_key(&input.mesh, &input.interfaces, &input.settings);
    let report = ReduceReport {
        part: input.name.clone(),
        boundary_dofs: se.n_boundary,
        modal_dofs: se.n_modal,
        fcut_hz: se.fcut_hz,
        mass_kg: se.mass_full.mass,
        mass_reduced_kg: if input.settings.clamp_nodes.is_empty() { Some(se.mass_reduced.mass) } else { None },
        mass_full_kg: se.mass_full.mass,
        fixed_interface_hz: se.modal_frequencies_hz.clone(),
        interfaces: se
            .interfaces
            .iter()
            .map(|i| serde_json::json!({"name": i.name, "kind": i.kind, "boundary_dofs": i.dofs.len(), "reference_point_m": i.reference_point, "area_m2": i.area}))
            .collect(),
        check,
        check_condition: match &input.clamp_name {
            Some(s) => format!("clamped at {s}"),
            None if input.settings.clamp_nodes.is_empty() => "free-free".into(),
            None => "clamped at the deck's *BOUNDARY nodes".into(),
        },
        cache: match outcome {
            CacheOutcome::Hit => "hit",
            CacheOutcome::Built => "built",
            CacheOutcome::Rebuilt => "rebuilt",
        }
        .into(),
        file: out.map(|p| p.display().to_string()).unwrap_or_else(|| file.display().to_string()),
        key: key_hex(&key),
        time_s: t0.elapsed().as_secs_f64(),
    };
    Ok((se, report))
}
