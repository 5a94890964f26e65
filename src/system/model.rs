//! The resolved system: frames placed, parts reduced (through the cache), rigid bodies and
//! connectors attached, all in system coordinates at the reference configuration (every spin
//! angle zero). Every error names the entity and the field.

use super::spec::{ConnectorCommon, FrameSpec, SystemFile, SystemLaw};
use crate::connectors::{ConnectorSpec, Linearization, RelativeState};
use crate::error::InputError;
use crate::mesh::Mesh;
use crate::reduction::coupling::CouplingKind;
use crate::reduction::craig_bampton::Superelement;
use nalgebra::{Matrix3, Matrix6, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A frame of the kinematic tree, resolved.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Name.
    pub name: String,
    /// Parent index (None = ground).
    pub parent: Option<usize>,
    /// Orientation: frame axes in system coordinates (columns).
    pub rot: Matrix3<f64>,
    /// Origin in system coordinates (m).
    pub origin: Vector3<f64>,
    /// Own spin axis (system coordinates), if the frame spins.
    pub spin_axis: Option<Vector3<f64>>,
    /// Speed ratio relative to the parent.
    pub speed_ratio: f64,
    /// Absolute angular velocity per unit base speed (system coordinates).
    pub omega_per_base: Vector3<f64>,
}

/// A flexible part placed in the system.
#[derive(Debug)]
pub struct PartBody {
    /// Name.
    pub name: String,
    /// Frame index.
    pub frame: Option<usize>,
    /// The superelement (shared with the model it was reused from, see
    /// [`SystemModel::from_str_reusing`]: a system update rebuilds the model per evaluation
    /// and the parts' blocks are assembled once, see [`super::linear::AssemblyCache`]).
    pub se: Arc<Superelement>,
    /// The mesh it was reduced from (for pictures and recovery; shared like `se`).
    pub mesh: Arc<Mesh>,
    /// Part axes in system coordinates.
    pub rot: Matrix3<f64>,
    /// Part origin in system coordinates.
    pub origin: Vector3<f64>,
    /// First system DOF.
    pub offset: usize,
    /// Rayleigh damping (alpha, beta).
    pub rayleigh: Option<[f64; 2]>,
    /// Modal damping ratio of the fixed-interface modes.
    pub modal_damping: Option<f64>,
    /// Cache outcome text ("hit", "built", "rebuilt").
    pub cache: String,
    /// Seconds spent reducing or loading.
    pub time_s: f64,
}

impl PartBody {
    /// System position of a point given in part coordinates.
    pub fn to_system(&self, x: [f64; 3]) -> Vector3<f64> {
        self.rot * Vector3::from(x) + self.origin
    }
}

/// A rigid body placed in the system (6 DOFs at its centre: ux, uy, uz, rx, ry, rz).
#[derive(Debug, Clone)]
pub struct RigidBody {
    /// Name.
    pub name: String,
    /// Frame index.
    pub frame: Option<usize>,
    /// Mass (kg).
    pub mass: f64,
    /// Centre (system coordinates).
    pub centre: Vector3<f64>,
    /// Inertia about the centre, system axes.
    pub inertia: Matrix3<f64>,
    /// First system DOF.
    pub offset: usize,
}

/// Which body a point belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyRef {
    /// Ground.
    Ground,
    /// Part index.
    Part(usize),
    /// Rigid body index.
    Rigid(usize),
}

/// A 6-DOF point of a body: the system DOFs of its node and the node position.
#[derive(Debug, Clone, Copy)]
pub struct Attachment {
    /// Body.
    pub body: BodyRef,
    /// System DOFs (ux, uy, uz, rx, ry, rz), None for ground.
    pub dofs: Option<[usize; 6]>,
    /// Node position (system coordinates).
    pub node: Vector3<f64>,
}

/// A linear(ized) connector as a small dense element on system DOFs.
#[derive(Debug, Clone)]
pub struct LinearElement {
    /// Connector name.
    pub name: String,
    /// Law name.
    pub law: String,
    /// System DOFs.
    pub dofs: Vec<usize>,
    /// Stiffness on those DOFs.
    pub k: faer::Mat<f64>,
    /// Damping on those DOFs.
    pub c: faer::Mat<f64>,
    /// Location (system coordinates).
    pub at: Vector3<f64>,
    /// Variants this connector belongs to (empty: all).
    pub variants: Vec<String>,
}

impl LinearElement {
    /// Whether the connector is part of `variant`.
    pub fn in_variant(&self, variant: &str) -> bool {
        self.variants.is_empty() || self.variants.iter().any(|v| v == variant)
    }
}

/// The law of a connector as evaluated in time integration.
#[derive(Debug, Clone)]
pub enum PlacedLaw {
    /// One of the connector laws of [`crate::connectors`].
    Spec(ConnectorSpec),
    /// A diagonal spring-damper in the connector frame (`linear`, `tie`).
    Diagonal {
        /// Stiffness x, y, z, rx, ry, rz.
        k: [f64; 6],
        /// Damping, same order.
        c: [f64; 6],
    },
}

/// A connector with its attachment kinematics, for evaluation on the system's motion:
/// relative state d = Rc^T [u_b(at) - u_a(at); theta_b - theta_a].
#[derive(Debug, Clone)]
pub struct ConnectorPlacement {
    /// Connector name.
    pub name: String,
    /// Law name as in the file.
    pub law_name: String,
    /// The law.
    pub law: PlacedLaw,
    /// Body A.
    pub a: Attachment,
    /// Body B.
    pub b: Attachment,
    /// Location (system coordinates).
    pub at: Vector3<f64>,
    /// Connector frame (columns x, y, z in system coordinates).
    pub rc: Matrix3<f64>,
    /// Marked `nonlinear = true` in the file.
    pub nonlinear: bool,
}

/// A sensor as a row over system DOFs.
#[derive(Debug, Clone)]
pub struct Sensor {
    /// Name.
    pub name: String,
    /// (DOF, coefficient) pairs: reading = sum c u_dof.
    pub row: Vec<(usize, f64)>,
    /// Position (system coordinates).
    pub at: Vector3<f64>,
    /// Direction (unit).
    pub direction: Vector3<f64>,
    /// Relative to another body.
    pub relative_to: Option<String>,
}

/// A point mass attached to a body.
#[derive(Debug, Clone)]
pub struct PointMass {
    /// Name.
    pub name: String,
    /// Where it sits.
    pub attach: Attachment,
    /// Position.
    pub at: Vector3<f64>,
    /// Mass (kg).
    pub mass: f64,
}

/// An excitation order line.
#[derive(Debug, Clone)]
pub struct Order {
    /// Label ("1x shaft").
    pub label: String,
    /// Frame index of the rotor.
    pub rotor: usize,
    /// Multiple of its speed.
    pub multiple: f64,
}

/// The resolved system.
#[derive(Debug)]
pub struct SystemModel {
    /// Name.
    pub name: String,
    /// The file it came from.
    pub file: PathBuf,
    /// Parsed file.
    pub spec: SystemFile,
    /// Frames.
    pub frames: Vec<Frame>,
    /// Parts.
    pub parts: Vec<PartBody>,
    /// Rigid bodies.
    pub rigid: Vec<RigidBody>,
    /// Connectors.
    pub connectors: Vec<LinearElement>,
    /// Laws and attachment kinematics of the connectors that have them (all but
    /// `surface_tie` and `belt`), for the nonlinear time integration.
    pub placements: Vec<ConnectorPlacement>,
    /// Node-to-surface contacts between retained interface nodes (`chuck_contact`), for the
    /// nonlinear analyses (their linearization is in `connectors`).
    pub contacts: Vec<NodeContactSet>,
    /// Sensors.
    pub sensors: Vec<Sensor>,
    /// Point masses.
    pub point_masses: Vec<PointMass>,
    /// Reference rotor (frame index).
    pub reference: usize,
    /// Orders (1x of every rotor, then the file's).
    pub orders: Vec<Order>,
    /// Number of system DOFs.
    pub ndof: usize,
    /// Active variant: connectors tagged with other variants are left out of the assembly.
    pub variant: String,
}

/// The table enclosing 1-based `line` of a TOML text, as "part 'shaft'" (its `name`) or
/// "[analysis]", so parse errors name the entity as well as the line.
fn table_context(text: &str, line: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let is_header = |l: &str| -> Option<String> {
        let inner = l.trim().strip_prefix('[')?.trim_start_matches('[');
        let key = inner.split(']').next()?.trim();
        // Not a header: an array value continued on its own line, e.g. `[1.0, 2.0],`.
        let ok = key.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && key.chars().all(|c| c.is_ascii_alphanumeric() || "_-.\"".contains(c));
        ok.then(|| key.to_string())
    };
    let last = line.checked_sub(1)?.min(lines.len().checked_sub(1)?);
    let (hi, key) = (0..=last).rev().find_map(|i| is_header(lines[i]).map(|k| (i, k)))?;
    let name = lines[hi + 1..].iter().take_while(|l| is_header(l).is_none()).find_map(|l| {
        let v = l.trim().strip_prefix("name")?.trim_start().strip_prefix('=')?.trim().strip_prefix('"')?;
        v.split('"').next().map(str::to_string)
    });
    Some(match name {
        Some(n) => format!("{key} '{n}'"),
        None => format!("[{key}]"),
    })
}

fn err(file: &Path, msg: String) -> anyhow::Error {
    InputError::in_file(file, msg).into()
}

fn unit(v: [f64; 3], file: &Path, what: &str) -> anyhow::Result<Vector3<f64>> {
    let x = Vector3::from(v);
    let n = x.norm();
    if !(n.is_finite() && n > 0.0) {
        return Err(err(file, format!("{what} must be a non-zero finite vector (got {v:?})")));
    }
    Ok(x / n)
}

fn finite3(v: [f64; 3], file: &Path, what: &str) -> anyhow::Result<Vector3<f64>> {
    if !v.iter().all(|x| x.is_finite()) {
        return Err(err(file, format!("{what} must be finite (got {v:?})")));
    }
    Ok(Vector3::from(v))
}

/// Skew matrix: skew(a) b = a x b.
/// Relative kinematics L (6 x n entries as (dof, column)) of a placement: d = Rc^T [u_b(at) -
/// u_a(at); theta_b - theta_a], u(at) = u - (at - node) x theta.
pub(crate) fn relative_rows(a: &Attachment, b: &Attachment, at: Vector3<f64>, rc: &Matrix3<f64>) -> Vec<(usize, [f64; 6])> {
    let mut out = Vec::new();
    for (att, sign) in [(a, -1.0), (b, 1.0)] {
        let Some(d) = att.dofs else { continue };
        let r = at - att.node;
        let mut e = Matrix6::<f64>::identity();
        let sk = -skew(&r);
        for i in 0..3 {
            for j in 0..3 {
                e[(i, 3 + j)] = sk[(i, j)];
            }
        }
        let mut rt = Matrix6::<f64>::zeros();
        for i in 0..3 {
            for j in 0..3 {
                rt[(i, j)] = rc[(j, i)];
                rt[(3 + i, 3 + j)] = rc[(j, i)];
            }
        }
        let l = rt * e * sign;
        for j in 0..6 {
            out.push((d[j], [l[(0, j)], l[(1, j)], l[(2, j)], l[(3, j)], l[(4, j)], l[(5, j)]]));
        }
    }
    out
}

pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Orthonormal frame with z along `z` and x close to `xhint`.
pub fn frame_from_axis(z: Vector3<f64>, xhint: Option<Vector3<f64>>) -> Matrix3<f64> {
    let z = z.normalize();
    let mut x = xhint.unwrap_or_else(|| if z.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() });
    x -= z * z.dot(&x);
    if x.norm() < 1e-9 {
        x = if z.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        x -= z * z.dot(&x);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    Matrix3::from_columns(&[x, y, z])
}

fn resolve_frames(specs: &[FrameSpec], file: &Path) -> anyhow::Result<Vec<Frame>> {
    let mut index: HashMap<String, usize> = HashMap::new();
    for (i, f) in specs.iter().enumerate() {
        if f.name == "ground" {
            return Err(err(file, "frame 'ground' is predefined; do not declare it".into()));
        }
        if index.insert(f.name.clone(), i).is_some() {
            return Err(err(file, format!("frame '{}' is declared twice", f.name)));
        }
    }
    let parent: Vec<Option<usize>> = specs
        .iter()
        .map(|f| {
            if f.parent == "ground" {
                Ok(None)
            } else {
                index.get(&f.parent).copied().map(Some).ok_or_else(|| err(file, format!("frame '{}': parent '{}' is not a frame", f.name, f.parent)))
            }
        })
        .collect::<anyhow::Result<_>>()?;
    // Topological order; a cycle never reaches ground.
    let mut order = Vec::new();
    let mut state = vec![0u8; specs.len()];
    fn visit(i: usize, parent: &[Option<usize>], state: &mut [u8], order: &mut Vec<usize>, specs: &[FrameSpec], file: &Path) -> anyhow::Result<()> {
        match state[i] {
            2 => return Ok(()),
            1 => return Err(err(file, format!("frame '{}': the kinematic tree is cyclic (it is its own ancestor)", specs[i].name))),
            _ => {}
        }
        state[i] = 1;
        if let Some(p) = parent[i] {
            visit(p, parent, state, order, specs, file)?;
        }
        state[i] = 2;
        order.push(i);
        Ok(())
    }
    for i in 0..specs.len() {
        visit(i, &parent, &mut state, &mut order, specs, file)?;
    }
    let mut frames: Vec<Option<Frame>> = vec![None; specs.len()];
    for &i in &order {
        let f = &specs[i];
        let o = finite3(f.origin, file, &format!("frame '{}': origin", f.name))?;
        let r = finite3(f.rotation, file, &format!("frame '{}': rotation", f.name))?;
        let local = crate::connectors::rotation_from_vector(&r);
        let (prot, porg, pomega) = match parent[i] {
            None => (Matrix3::identity(), Vector3::zeros(), Vector3::zeros()),
            Some(p) => {
                let pf = frames[p].as_ref().ok_or_else(|| err(file, format!("frame '{}': parent not resolved", f.name)))?;
                (pf.rot, pf.origin, pf.omega_per_base)
            }
        };
        let rot = prot * local;
        let origin = porg + prot * o;
        let spin_axis = match f.spin_axis {
            Some(a) => Some(rot * unit(a, file, &format!("frame '{}': spin_axis", f.name))?),
            None => None,
        };
        if !f.speed_ratio.is_finite() {
            return Err(err(file, format!("frame '{}': speed_ratio must be finite", f.name)));
        }
        let omega = pomega + spin_axis.map(|a| a * f.speed_ratio).unwrap_or_else(Vector3::zeros);
        frames[i] = Some(Frame { name: f.name.clone(), parent: parent[i], rot, origin, spin_axis, speed_ratio: f.speed_ratio, omega_per_base: omega });
    }
    frames.into_iter().map(|f| f.ok_or_else(|| err(file, "frame not resolved".into()))).collect()
}

impl SystemModel {
    /// Read, validate and resolve a system file; parts are reduced through the cache in
    /// `cache_dir`. `variant` overrides the file's `operating.variant`.
    pub fn load(path: &Path, cache_dir: &Path, variant: Option<&str>, progress: &dyn Fn(&str)) -> anyhow::Result<SystemModel> {
        let text = std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
        Self::from_str(&text, path, cache_dir, variant, progress)
    }

    /// [`SystemModel::load`] from text; `path` names the file in errors and anchors relative paths.
    pub fn from_str(text: &str, path: &Path, cache_dir: &Path, variant: Option<&str>, progress: &dyn Fn(&str)) -> anyhow::Result<SystemModel> {
        Self::from_str_reusing(text, path, cache_dir, variant, progress, None)
    }

    /// [`SystemModel::from_str`], taking the superelement and mesh of every part whose name
    /// and recipe (as written in the file) are the same as in `reuse` from there instead of
    /// the cache (model updating: connector parameters do not re-read parts).
    pub fn from_str_reusing(text: &str, path: &Path, cache_dir: &Path, variant: Option<&str>, progress: &dyn Fn(&str), reuse: Option<&SystemModel>) -> anyhow::Result<SystemModel> {
        let spec: SystemFile = toml::from_str(text).map_err(|e| {
            let line = crate::error::toml_error_line(text, &e).unwrap_or(0);
            let msg = match table_context(text, line) {
                Some(who) => format!("{who}: {}", e.message()),
                None => e.message().to_string(),
            };
            if line > 0 { anyhow::Error::from(InputError::at_line(path, line, msg)) } else { err(path, msg) }
        })?;
        if spec.units != "SI" {
            return Err(err(path, format!("units = \"{}\": only \"SI\" is supported (m, kg, s, N, rad)", spec.units)));
        }
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let frames = resolve_frames(&spec.frames, path)?;
        let frame_index = |name: &str, who: &str| -> anyhow::Result<Option<usize>> {
            if name == "ground" {
                return Ok(None);
            }
            frames.iter().position(|f| f.name == name).map(Some).ok_or_else(|| err(path, format!("{who}: frame '{name}' is not a frame of the model")))
        };
        let [lo, hi] = spec.operating.speed_range_rpm;
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo) {
            return Err(err(path, format!("operating: speed_range_rpm [{lo}, {hi}] must satisfy 0 <= from < to")));
        }
        let reference = frame_index(&spec.operating.reference, "operating: reference")?
            .ok_or_else(|| err(path, "operating: reference must be a spinning frame, not ground".into()))?;
        if frames[reference].spin_axis.is_none() {
            return Err(err(path, format!("operating: reference '{}' has no spin_axis", frames[reference].name)));
        }
        let variant = variant.map(str::to_string).unwrap_or_else(|| spec.operating.variant.clone());
        let mut names: HashMap<String, BodyRef> = HashMap::new();
        let mut ndof = 0usize;
        // Parts: validated in order, then reduced or loaded from the cache in parallel (each
        // part its own cache file; writes are atomic).
        struct PartJob {
            frame: Option<usize>,
            recipe: PathBuf,
            rot: Matrix3<f64>,
            origin: Vector3<f64>,
        }
        let mut jobs = Vec::new();
        for (pi, p) in spec.parts.iter().enumerate() {
            if p.name == "ground" || names.insert(p.name.clone(), BodyRef::Part(pi)).is_some() {
                return Err(err(path, format!("part '{}': name is used twice (or is 'ground')", p.name)));
            }
            let frame = frame_index(&p.frame, &format!("part '{}': frame", p.name))?;
            let recipe = dir.join(&p.recipe);
            if !recipe.exists() {
                return Err(err(path, format!("part '{}': recipe '{}' does not exist", p.name, recipe.display())));
            }
            if let Some([a, b]) = p.rayleigh {
                if !(a.is_finite() && b.is_finite() && a >= 0.0 && b >= 0.0) {
                    return Err(err(path, format!("part '{}': rayleigh [{a}, {b}] must be >= 0", p.name)));
                }
            }
            if let Some(z) = p.modal_damping {
                if !(z.is_finite() && (0.0..1.0).contains(&z)) {
                    return Err(err(path, format!("part '{}': modal_damping {z} must lie in [0, 1)", p.name)));
                }
            }
            let (prot, porg) = match frame {
                None => (Matrix3::identity(), Vector3::zeros()),
                Some(f) => (frames[f].rot, frames[f].origin),
            };
            let o = finite3(p.origin, path, &format!("part '{}': origin", p.name))?;
            let r = finite3(p.rotation, path, &format!("part '{}': rotation", p.name))?;
            jobs.push(PartJob { frame, recipe, rot: prot * crate::connectors::rotation_from_vector(&r), origin: porg + prot * o });
        }
        if !jobs.is_empty() {
            progress(&format!("reducing or loading {} parts from the cache", jobs.len()));
        }
        use rayon::prelude::*;
        let built: Vec<anyhow::Result<PartBody>> = spec
            .parts
            .par_iter()
            .zip(jobs.into_par_iter())
            .map(|(p, job)| {
                let t0 = std::time::Instant::now();
                let same = reuse.and_then(|r| {
                    let i = r.spec.parts.iter().position(|q| q.name == p.name && q.recipe == p.recipe)?;
                    (r.file.parent() == path.parent()).then(|| &r.parts[i])
                });
                if let Some(old) = same {
                    return Ok(PartBody {
                        name: p.name.clone(),
                        frame: job.frame,
                        se: old.se.clone(),
                        mesh: old.mesh.clone(),
                        rot: job.rot,
                        origin: job.origin,
                        offset: 0,
                        rayleigh: p.rayleigh,
                        modal_damping: p.modal_damping,
                        cache: "reused".into(),
                        time_s: t0.elapsed().as_secs_f64(),
                    });
                }
                let opts = crate::reduction::command::ReduceOptions { cache_dir: cache_dir.to_path_buf(), ..Default::default() };
                let input = crate::reduction::command::resolve_input(&job.recipe, &opts).map_err(|e| e.context(format!("part '{}' of {}", p.name, path.display())))?;
                let warn = |w: &str| eprintln!("warning: part '{}': {w}", p.name);
                let (se, outcome, _) = crate::reduction::cache::cached_reduce(cache_dir, &input.name, &input.mesh, &input.interfaces, &input.settings, &warn, &|_| {})
                    .map_err(|e| e.context(format!("reducing part '{}' ({})", p.name, job.recipe.display())))?;
                Ok(PartBody {
                    name: p.name.clone(),
                    frame: job.frame,
                    se: Arc::new(se),
                    mesh: Arc::new(input.mesh),
                    rot: job.rot,
                    origin: job.origin,
                    offset: 0,
                    rayleigh: p.rayleigh,
                    modal_damping: p.modal_damping,
                    cache: format!("{outcome:?}").to_lowercase(),
                    time_s: t0.elapsed().as_secs_f64(),
                })
            })
            .collect();
        let mut parts = Vec::with_capacity(built.len());
        for b in built {
            let mut part = b?;
            part.offset = ndof;
            ndof += part.se.k.nrows;
            parts.push(part);
        }
        // Rigid bodies.
        let mut rigid = Vec::new();
        for (ri, b) in spec.rigid_bodies.iter().enumerate() {
            if b.name == "ground" || names.insert(b.name.clone(), BodyRef::Rigid(ri)).is_some() {
                return Err(err(path, format!("rigid_body '{}': name is used twice (or is 'ground')", b.name)));
            }
            let frame = frame_index(&b.frame, &format!("rigid_body '{}': frame", b.name))?;
            if !(b.mass.is_finite() && b.mass > 0.0) {
                return Err(err(path, format!("rigid_body '{}': mass {} must be > 0 kg", b.name, b.mass)));
            }
            let [ixx, iyy, izz, ixy, ixz, iyz] = b.inertia;
            let jl = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
            let ev = jl.symmetric_eigenvalues();
            if !(b.inertia.iter().all(|v| v.is_finite()) && ev.iter().all(|&l| l >= 0.0)) {
                return Err(err(path, format!("rigid_body '{}': inertia {:?} must be positive semi-definite (kg m^2)", b.name, b.inertia)));
            }
            let (prot, porg) = match frame {
                None => (Matrix3::identity(), Vector3::zeros()),
                Some(f) => (frames[f].rot, frames[f].origin),
            };
            let c = finite3(b.centre, path, &format!("rigid_body '{}': centre", b.name))?;
            rigid.push(RigidBody { name: b.name.clone(), frame, mass: b.mass, centre: porg + prot * c, inertia: prot * jl * prot.transpose(), offset: ndof });
            ndof += 6;
        }
        let mut model = SystemModel {
            name: spec.name.clone(),
            file: path.to_path_buf(),
            spec: spec.clone(),
            frames,
            parts,
            rigid,
            connectors: Vec::new(),
            placements: Vec::new(),
            contacts: Vec::new(),
            sensors: Vec::new(),
            point_masses: Vec::new(),
            reference,
            orders: Vec::new(),
            ndof,
            variant: variant.clone(),
        };
        let mut placed = Vec::new();
        let mut contacts = Vec::new();
        for t in &spec.connectors {
            if let Some(mut c) = model.build_connector(t, &names, &mut placed, &mut contacts)? {
                c.variants = t.get("variants").and_then(|v| v.as_array()).map(|a| a.iter().filter_map(|x| x.as_str().map(str::to_string)).collect()).unwrap_or_default();
                model.connectors.push(c);
            }
        }
        model.placements = placed;
        model.contacts = contacts;
        {
            let mut seen = std::collections::HashSet::new();
            for t in &spec.connectors {
                if let Some(n) = t.get("name").and_then(|v| v.as_str()) {
                    if !seen.insert(n.to_string()) {
                        return Err(err(path, format!("connector '{n}' is declared twice")));
                    }
                }
            }
        }
        for s in &spec.sensors {
            let who = format!("sensor '{}'", s.name);
            let at_opt = match s.at {
                Some(a) => Some(finite3(a, path, &format!("{who}: at"))?),
                None => None,
            };
            let a = model.attachment(&s.point, &names, &who, "point")?;
            let at = at_opt.unwrap_or(a.node);
            let d = unit(s.direction, path, &format!("{who}: direction"))?;
            let mut row = point_row(&a, at, d, 1.0);
            if let Some(rel) = &s.relative_to {
                let b = model.attachment(rel, &names, &who, "relative_to")?;
                row.extend(point_row(&b, at, d, -1.0));
            }
            model.sensors.push(Sensor { name: s.name.clone(), row, at, direction: d, relative_to: s.relative_to.clone() });
        }
        for m in &spec.imbalances {
            let who = format!("imbalance '{}'", m.name);
            if !(m.mass.is_finite() && m.mass >= 0.0) {
                return Err(err(path, format!("{who}: mass {} must be >= 0 kg", m.mass)));
            }
            let a = model.attachment(&m.body, &names, &who, "body")?;
            if a.body == BodyRef::Ground {
                return Err(err(path, format!("{who}: body must not be ground")));
            }
            let at = finite3(m.at, path, &format!("{who}: at"))?;
            model.point_masses.push(PointMass { name: m.name.clone(), attach: a, at, mass: m.mass });
        }
        for (i, f) in model.frames.iter().enumerate() {
            if f.spin_axis.is_some() {
                model.orders.push(Order { label: format!("1x {}", f.name), rotor: i, multiple: 1.0 });
            }
        }
        for o in &spec.orders {
            let r = model.frames.iter().position(|f| f.name == o.rotor).ok_or_else(|| err(path, format!("order '{}': rotor '{}' is not a frame", o.name, o.rotor)))?;
            if model.frames[r].spin_axis.is_none() {
                return Err(err(path, format!("order '{}': frame '{}' does not spin", o.name, o.rotor)));
            }
            if !(o.multiple.is_finite() && o.multiple > 0.0) {
                return Err(err(path, format!("order '{}': multiple must be > 0", o.name)));
            }
            model.orders.push(Order { label: o.name.clone(), rotor: r, multiple: o.multiple });
        }
        Ok(model)
    }

    fn file_err(&self, msg: String) -> anyhow::Error {
        err(&self.file, msg)
    }

    /// The 6-DOF attachment named `s`: "ground", a rigid body, or "part.interface".
    pub fn attachment(&self, s: &str, names: &HashMap<String, BodyRef>, who: &str, field: &str) -> anyhow::Result<Attachment> {
        if s == "ground" {
            return Ok(Attachment { body: BodyRef::Ground, dofs: None, node: Vector3::zeros() });
        }
        let (body, itf) = match s.split_once('.') {
            Some((b, i)) => (b, Some(i)),
            None => (s, None),
        };
        match names.get(body) {
            None => Err(self.file_err(format!("{who}: {field} '{s}' refers to unknown body '{body}'"))),
            Some(BodyRef::Rigid(r)) => {
                if itf.is_some() {
                    return Err(self.file_err(format!("{who}: {field} '{s}': rigid body '{body}' has no interfaces")));
                }
                let rb = &self.rigid[*r];
                let o = rb.offset;
                Ok(Attachment { body: BodyRef::Rigid(*r), dofs: Some([o, o + 1, o + 2, o + 3, o + 4, o + 5]), node: rb.centre })
            }
            Some(BodyRef::Part(p)) => {
                let part = &self.parts[*p];
                let Some(iname) = itf else {
                    return Err(self.file_err(format!("{who}: {field} '{s}': name an interface of part '{body}' as '{body}.INTERFACE'")));
                };
                let i = part.se.interfaces.iter().find(|i| i.name.eq_ignore_ascii_case(iname)).ok_or_else(|| {
                    let known: Vec<&str> = part.se.interfaces.iter().map(|i| i.name.as_str()).collect();
                    self.file_err(format!("{who}: {field} refers to unknown interface '{iname}' of part '{body}' (it has {known:?})"))
                })?;
                if i.kind == CouplingKind::Nodes {
                    return Err(self.file_err(format!("{who}: {field} '{s}' is a `nodes` interface; only `surface_tie` and `chuck_contact` connect those")));
                }
                let o = part.offset;
                let d = &i.dofs;
                Ok(Attachment { body: BodyRef::Part(*p), dofs: Some([o + d[0], o + d[1], o + d[2], o + d[3], o + d[4], o + d[5]]), node: part.to_system(i.reference_point) })
            }
            Some(BodyRef::Ground) => Err(self.file_err(format!("{who}: {field} '{s}' is ground"))),
        }
    }

    /// The spinning frame a body is (transitively) fixed to, and its absolute angular
    /// velocity per unit base speed.
    pub fn body_omega(&self, body: BodyRef) -> Vector3<f64> {
        let f = match body {
            BodyRef::Ground => None,
            BodyRef::Part(p) => self.parts[p].frame,
            BodyRef::Rigid(r) => self.rigid[r].frame,
        };
        f.map(|f| self.frames[f].omega_per_base).unwrap_or_else(Vector3::zeros)
    }

    /// Reference rotor's spin speed per unit base speed.
    pub fn reference_ratio(&self) -> f64 {
        let f = &self.frames[self.reference];
        f.spin_axis.map(|a| f.omega_per_base.dot(&a)).unwrap_or(1.0)
    }

    /// Spin speed (rad/s) of rotor frame `i` about its own axis at reference speed `omega_ref`.
    pub fn rotor_speed(&self, i: usize, omega_ref: f64) -> f64 {
        let f = &self.frames[i];
        let r = self.reference_ratio();
        match f.spin_axis {
            Some(a) if r != 0.0 => f.omega_per_base.dot(&a) / r * omega_ref,
            _ => 0.0,
        }
    }

    fn build_connector(&self, t: &toml::Table, names: &HashMap<String, BodyRef>, placed: &mut Vec<ConnectorPlacement>, contacts: &mut Vec<NodeContactSet>) -> anyhow::Result<Option<LinearElement>> {
        const COMMON: [&str; 15] = ["name", "a", "b", "at", "axis", "x_axis", "variants", "linearize", "amplitude", "working_du", "working_dtheta", "static_load", "b_more", "law", "nonlinear"];
        let name = t.get("name").and_then(|v| v.as_str()).unwrap_or("?").to_string();
        let who = format!("connector '{name}'");
        let mut common_t = toml::Table::new();
        let mut law_t = toml::Table::new();
        for (k, v) in t {
            if COMMON.contains(&k.as_str()) && k != "law" {
                common_t.insert(k.clone(), v.clone());
            } else {
                law_t.insert(k.clone(), v.clone());
            }
        }
        let common: ConnectorCommon = common_t.try_into().map_err(|e: toml::de::Error| self.file_err(format!("{who}: {}", e.message())))?;
        let law = law_t.get("law").and_then(|v| v.as_str()).ok_or_else(|| self.file_err(format!("{who}: missing field `law`")))?.to_string();
        let on_nodes = law == "surface_tie" || law == "chuck_contact";
        let a = self.attachment(&common.a, names, &who, "a").or_else(|e| if on_nodes { Ok(Attachment { body: BodyRef::Ground, dofs: None, node: Vector3::zeros() }) } else { Err(e) })?;
        let b = self.attachment(&common.b, names, &who, "b").or_else(|e| if on_nodes { Ok(Attachment { body: BodyRef::Ground, dofs: None, node: Vector3::zeros() }) } else { Err(e) })?;
        if law == "surface_tie" {
            return self.surface_tie(&common, &law_t, names, &who).map(Some);
        }
        if common.a == common.b {
            return Err(self.file_err(format!("{who}: a and b are the same point '{}'", common.a)));
        }
        let at = match common.at {
            Some(x) => finite3(x, &self.file, &format!("{who}: at"))?,
            None => if b.body != BodyRef::Ground { b.node } else { a.node },
        };
        let axis = match common.axis {
            Some(x) => unit(x, &self.file, &format!("{who}: axis"))?,
            None => {
                // A contact on node interfaces: the frame of b's part.
                let bb = if on_nodes { common.b.split_once('.').and_then(|(p, _)| names.get(p).copied()).unwrap_or(BodyRef::Ground) } else { b.body };
                let fr = match bb {
                    BodyRef::Part(p) => self.parts[p].frame,
                    BodyRef::Rigid(r) => self.rigid[r].frame,
                    BodyRef::Ground => None,
                };
                // The nearest spinning frame up the tree.
                let mut f = fr;
                let mut ax = None;
                while let Some(i) = f {
                    if let Some(s) = self.frames[i].spin_axis {
                        ax = Some(s);
                        break;
                    }
                    f = self.frames[i].parent;
                }
                ax.unwrap_or_else(Vector3::z)
            }
        };
        let xh = match common.x_axis {
            Some(x) => Some(unit(x, &self.file, &format!("{who}: x_axis"))?),
            None => None,
        };
        let rc = frame_from_axis(axis, xh);
        if law == "chuck_contact" {
            let (el, set) = self.chuck_contact(&common, &law_t, names, &who, &rc)?;
            contacts.push(set);
            return Ok(Some(el));
        }
        let place = |l: PlacedLaw| ConnectorPlacement { name: name.clone(), law_name: law.clone(), law: l, a, b, at, rc, nonlinear: common.nonlinear };
        let (k6, c6) = match law.as_str() {
            "linear" | "tie" => {
                let sl: SystemLaw = law_t.clone().try_into().map_err(|e: toml::de::Error| self.file_err(format!("{who}: {}", e.message())))?;
                match sl {
                    SystemLaw::Linear { stiffness, damping } => {
                        for (i, v) in stiffness.iter().enumerate() {
                            if !(v.is_finite() && *v >= 0.0) {
                                return Err(self.file_err(format!("{who}: stiffness[{i}] = {v} must be >= 0 (N/m, N m/rad)")));
                            }
                        }
                        for (i, v) in damping.iter().enumerate() {
                            if !(v.is_finite() && *v >= 0.0) {
                                return Err(self.file_err(format!("{who}: damping[{i}] = {v} must be >= 0")));
                            }
                        }
                        placed.push(place(PlacedLaw::Diagonal { k: stiffness, c: damping }));
                        (Matrix6::from_diagonal(&nalgebra::Vector6::from(stiffness)), Matrix6::from_diagonal(&nalgebra::Vector6::from(damping)))
                    }
                    SystemLaw::Tie { stiffness, rotational_stiffness } => {
                        if !(stiffness.is_finite() && stiffness > 0.0) {
                            return Err(self.file_err(format!("{who}: stiffness {stiffness} must be > 0 N/m")));
                        }
                        let kr = rotational_stiffness.unwrap_or(stiffness);
                        if !(kr.is_finite() && kr > 0.0) {
                            return Err(self.file_err(format!("{who}: rotational_stiffness {kr} must be > 0 N m/rad")));
                        }
                        placed.push(place(PlacedLaw::Diagonal { k: [stiffness, stiffness, stiffness, kr, kr, kr], c: [0.0; 6] }));
                        (Matrix6::from_diagonal(&nalgebra::Vector6::new(stiffness, stiffness, stiffness, kr, kr, kr)), Matrix6::zeros())
                    }
                    SystemLaw::SurfaceTie { .. } => unreachable!("handled above"),
                }
            }
            _ => {
                let cs: ConnectorSpec = law_t.clone().try_into().map_err(|e: toml::de::Error| {
                    // The nonlinear laws' list lacks the system-level ones: name them too.
                    if e.message().contains("unknown variant") {
                        self.file_err(format!("{who}: law: {}, or `linear`, `tie`, `surface_tie`, `chuck_contact`", e.message()))
                    } else {
                        self.file_err(format!("{who}: {}", e.message()))
                    }
                })?;
                let conn = cs.build(&name).map_err(|e| self.file_err(e))?;
                if !matches!(cs, ConnectorSpec::Belt(_)) {
                    placed.push(place(PlacedLaw::Spec(cs.clone())));
                }
                let mode = match common.linearize.as_deref() {
                    None | Some("tangent") => Linearization::Tangent,
                    Some("secant") => Linearization::Secant {
                        amplitude: common.amplitude.ok_or_else(|| self.file_err(format!("{who}: linearize = \"secant\" needs `amplitude` (m)")))?,
                    },
                    Some(o) => return Err(self.file_err(format!("{who}: linearize = \"{o}\": use \"tangent\" or \"secant\""))),
                };
                let mut at_state = RelativeState::at(Vector3::from(common.working_du.unwrap_or([0.0; 3])), Vector3::from(common.working_dtheta.unwrap_or([0.0; 3])));
                if let Some(p) = common.static_load {
                    at_state.du = solve_preload(conn.as_ref(), Vector3::from(p), at_state.du).map_err(|e| self.file_err(format!("{who}: static_load {p:?} N: {e}")))?;
                }
                let (k, c) = match &cs {
                    ConnectorSpec::Drive(p) => {
                        // Linearized, the commanded end is still: a torsional spring to it.
                        let mut k = Matrix6::zeros();
                        let mut c = Matrix6::zeros();
                        k[(5, 5)] = p.k_torsion;
                        c[(5, 5)] = p.c_torsion;
                        (k, c)
                    }
                    ConnectorSpec::Contact(_) => return Err(self.file_err(format!("{who}: law 'contact' acts on single nodes; between node interfaces use law = \"chuck_contact\" (or \"surface_tie\" for a linear tie)"))),
                    _ => conn.linearize(&at_state, mode),
                };
                if let ConnectorSpec::Belt(p) = &cs {
                    // Torsional coupling of the disks (spin about the connector z axis).
                    let bt = crate::connectors::linear::Belt::new(&name, *p).map_err(|e| self.file_err(e))?;
                    let tor = bt.torsion(0.0, 0.0, 0.0, 0.0);
                    let mut el = self.element(&name, &law, &a, &b, at, &rc, &k, &Matrix6::zeros());
                    // Torque on A = k_aa th_a + k_ab th_b: stiffness = -tangent.
                    let ia = a.dofs.map(|d| d[3..6].to_vec());
                    let ib = b.dofs.map(|d| d[3..6].to_vec());
                    let z = rc.column(2).into_owned();
                    let pos = |dof: usize| el.dofs.iter().position(|&x| x == dof);
                    for (sa, da) in [(0usize, &ia), (1, &ib)] {
                        for (sb, db) in [(0usize, &ia), (1, &ib)] {
                            if let (Some(da), Some(db)) = (da, db) {
                                for i in 0..3 {
                                    for j in 0..3 {
                                        if let (Some(pi), Some(pj)) = (pos(da[i]), pos(db[j])) {
                                            el.k[(pi, pj)] += -tor.k[(sa, sb)] * z[i] * z[j];
                                            el.c[(pi, pj)] += -tor.c[(sa, sb)] * z[i] * z[j];
                                        }
                                    }
                                }
                            }
                        }
                    }
                    return Ok(Some(el));
                }
                (k, c)
            }
        };
        for i in 0..6 {
            if k6[(i, i)] < -1e-9 * k6.abs().max() {
                return Err(self.file_err(format!("{who}: linearized stiffness has a negative diagonal entry {} at DOF {i}", k6[(i, i)])));
            }
        }
        Ok(Some(self.element(&name, &law, &a, &b, at, &rc, &k6, &c6)))
    }

    /// Element of a 6x6 law between two attachments at `at`, law frame `rc`.
    #[allow(clippy::too_many_arguments)]
    fn element(&self, name: &str, law: &str, a: &Attachment, b: &Attachment, at: Vector3<f64>, rc: &Matrix3<f64>, k: &Matrix6<f64>, c: &Matrix6<f64>) -> LinearElement {
        // d = Rc^T [u_b(at) - u_a(at)] (6), u(at) = E u_node.
        let (dofs, cols): (Vec<usize>, Vec<[f64; 6]>) = relative_rows(a, b, at, rc).into_iter().unzip();
        let n = dofs.len();
        let lm = faer::Mat::from_fn(6, n, |i, j| cols[j][i]);
        let km = faer::Mat::from_fn(6, 6, |i, j| k[(i, j)]);
        let cm = faer::Mat::from_fn(6, 6, |i, j| c[(i, j)]);
        let kk = lm.transpose() * &km * &lm;
        let cc = lm.transpose() * &cm * &lm;
        LinearElement { name: name.into(), law: law.into(), dofs, k: kk, c: cc, at, variants: Vec::new() }
    }

    fn surface_tie(&self, common: &ConnectorCommon, law_t: &toml::Table, names: &HashMap<String, BodyRef>, who: &str) -> anyhow::Result<LinearElement> {
        let sl: SystemLaw = law_t.clone().try_into().map_err(|e: toml::de::Error| self.file_err(format!("{who}: {}", e.message())))?;
        let SystemLaw::SurfaceTie { stiffness, max_distance } = sl else { unreachable!("law is surface_tie") };
        if !(stiffness.is_finite() && stiffness > 0.0) {
            return Err(self.file_err(format!("{who}: stiffness {stiffness} must be > 0 N/m")));
        }
        if !(max_distance.is_finite() && max_distance > 0.0) {
            return Err(self.file_err(format!("{who}: max_distance {max_distance} must be > 0 m")));
        }
        let (pairs, _) = self.surface_pairs(common, names, who, max_distance)?;
        Ok(self.tie_element(&common.name, "surface_tie", &pairs, stiffness))
    }

    /// The `nodes` interface named `s` ("part.interface"): per node its system position and
    /// the system DOFs of its translations.
    fn node_interface(&self, s: &str, names: &HashMap<String, BodyRef>, who: &str, field: &str) -> anyhow::Result<(usize, Vec<(Vector3<f64>, [usize; 3])>)> {
        let (body, iname) = s.split_once('.').ok_or_else(|| self.file_err(format!("{who}: {field} '{s}' must be 'part.interface'")))?;
        let Some(BodyRef::Part(p)) = names.get(body) else {
            return Err(self.file_err(format!("{who}: {field} '{s}' refers to unknown part '{body}'")));
        };
        let part = &self.parts[*p];
        let i = part.se.interfaces.iter().find(|i| i.name.eq_ignore_ascii_case(iname)).ok_or_else(|| self.file_err(format!("{who}: {field} refers to unknown interface '{iname}' of part '{body}'")))?;
        if i.kind != CouplingKind::Nodes {
            return Err(self.file_err(format!("{who}: {field} '{s}' must be a `nodes` interface")));
        }
        Ok((*p, i.nodes.iter().enumerate().map(|(k, &n)| {
            let o = part.offset;
            (part.to_system(part.mesh.coords[n]), [o + i.dofs[3 * k], o + i.dofs[3 * k + 1], o + i.dofs[3 * k + 2]])
        }).collect()))
    }

    /// Pairs each node of `a` with the point of `b`'s (and `b_more`'s) surface nearest to it,
    /// interpolated from the closest nodes of b with weights that reproduce constant and
    /// linear fields in the local tangent plane, plus the patch's least-squares rotation times
    /// the gap, so the relative displacement r = u_a - sum_i B_i u_i is zero for any rigid
    /// motion (a node-to-node spring across a gap is not: it would resist rigid rotation of the
    /// whole machine). Nodes farther than `max_distance` from b get no pair. Returns the pairs
    /// and the number of nodes of a.
    fn surface_pairs(&self, common: &ConnectorCommon, names: &HashMap<String, BodyRef>, who: &str, max_distance: f64) -> anyhow::Result<(Vec<SurfacePair>, usize)> {
        let (_, a) = self.node_interface(&common.a, names, who, "a")?;
        let (pb, mut b) = self.node_interface(&common.b, names, who, "b")?;
        for s in &common.b_more {
            b.extend(self.node_interface(s, names, who, "b_more")?.1);
        }
        let b_centroid = self.parts[pb].mesh.coords.iter().map(|x| self.parts[pb].to_system(*x)).sum::<Vector3<f64>>() / self.parts[pb].mesh.coords.len().max(1) as f64;
        const NEAR: usize = 6;
        let mut pairs = Vec::new();
        for (xa, da) in &a {
            let mut near: Vec<(f64, usize)> = b.iter().enumerate().map(|(i, (xb, _))| ((xb - xa).norm(), i)).collect();
            near.sort_by(|x, y| x.0.total_cmp(&y.0));
            near.truncate(NEAR);
            if near.is_empty() || near[0].0 > max_distance {
                continue;
            }
            let pts: Vec<Vector3<f64>> = near.iter().map(|&(_, i)| b[i].0).collect();
            let Some((w, _, normal)) = surface_weights(xa, &pts) else { continue };
            // The point the weights actually interpolate (exactly, also on a curved patch).
            let xp: Vector3<f64> = pts.iter().zip(&w).map(|(p, wi)| p * *wi).sum();
            // Rotation of the patch from its nodes (least squares), so the gap g = x_a - x_p
            // is carried rigidly: r is then zero for any rigid motion.
            let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
            let mut am = Matrix3::zeros();
            for q in &pts {
                let d = q - c;
                am += Matrix3::identity() * d.norm_squared() - d * d.transpose();
            }
            let Some(ainv) = am.try_inverse() else { continue };
            let g = xa - xp;
            let sg = skew(&g);
            let mut blocks = vec![(*da, Matrix3::identity())];
            for (j, &(_, i)) in near.iter().enumerate() {
                let ci = ainv * skew(&(pts[j] - c));
                let bi = Matrix3::identity() * w[j] - sg * ci;
                blocks.push((b[i].1, -bi));
            }
            // Normal towards the node (towards the interior side of a zero gap: away from b's
            // part centroid).
            let mut n = normal;
            let side = n.dot(&g);
            if side < 0.0 || (side.abs() < 1e-9 && n.dot(&(xp - b_centroid)) < 0.0) {
                n = -n;
            }
            // The node faces the patch when its in-plane offset from the nearest b node is
            // within the patch's extent (not beyond the rim of the surface).
            let d0 = xa - pts[0];
            let inplane = (d0 - n * n.dot(&d0)).norm();
            let extent = pts.iter().map(|p| (p - pts[0]).norm()).fold(0.0f64, f64::max);
            pairs.push(SurfacePair { xa: *xa, blocks, xp, normal: n, gap: n.dot(&g), faces_patch: inplane <= 0.6 * extent });
        }
        if pairs.is_empty() {
            return Err(self.file_err(format!("{who}: no node of '{}' lies within max_distance {max_distance} m of '{}'", common.a, common.b)));
        }
        Ok((pairs, a.len()))
    }

    /// Linear element tying every pair with `stiffness` in all three directions.
    fn tie_element(&self, name: &str, law: &str, pairs: &[SurfacePair], stiffness: f64) -> LinearElement {
        let mut idx: HashMap<usize, usize> = HashMap::new();
        let mut dofs: Vec<usize> = Vec::new();
        let mut slot3 = |d: [usize; 3], dofs: &mut Vec<usize>| -> usize {
            *idx.entry(d[0]).or_insert_with(|| {
                dofs.extend_from_slice(&d);
                dofs.len() - 3
            })
        };
        let rows: Vec<Vec<(usize, Matrix3<f64>)>> = pairs.iter().map(|p| p.blocks.iter().map(|(d, m)| (slot3(*d, &mut dofs), *m)).collect()).collect();
        let n = dofs.len();
        let mut k = faer::Mat::<f64>::zeros(n, n);
        for row in &rows {
            for &(i, ref pi) in row {
                for &(j, ref pj) in row {
                    let blk = pi.transpose() * pj * stiffness;
                    for r in 0..3 {
                        for c in 0..3 {
                            k[(i + r, j + c)] += blk[(r, c)];
                        }
                    }
                }
            }
        }
        let at = pairs.iter().map(|p| p.xa).sum::<Vector3<f64>>() / pairs.len().max(1) as f64;
        LinearElement { name: name.into(), law: format!("{law} ({} node pairs)", pairs.len()), dofs, k, c: faer::Mat::zeros(n, n), at, variants: Vec::new() }
    }

    /// `law = "chuck_contact"`: the surface pairs of [`Self::surface_pairs`] as node-to-surface
    /// friction contacts (those facing the chuck surface), plus the preloaded seat pairs of the
    /// pins; linearized (closed, sticking) as the `surface_tie` of all pairs with `k_normal`.
    fn chuck_contact(&self, common: &ConnectorCommon, law_t: &toml::Table, names: &HashMap<String, BodyRef>, who: &str, rc: &Matrix3<f64>) -> anyhow::Result<(LinearElement, NodeContactSet)> {
        use crate::connectors::chuck_contact::{ChuckContactParams, PairLaw};
        let p: ChuckContactParams = law_t.clone().try_into().map_err(|e: toml::de::Error| self.file_err(format!("{who}: {}", e.message())))?;
        p.validate(&common.name).map_err(|e| self.file_err(e))?;
        let (pairs, n_a) = self.surface_pairs(common, names, who, p.max_distance)?;
        let el = self.tie_element(&common.name, "chuck_contact, linearized closed and sticking", &pairs, p.k_normal);
        let e = rc.column(2).into_owned();
        let mut placed = Vec::new();
        for sp in pairs.iter().filter(|s| s.faces_patch) {
            let g0 = p.clearance.unwrap_or(sp.gap);
            let law = PairLaw::surface(&common.name, &p, sp.normal, g0).map_err(|e| self.file_err(e))?;
            placed.push(ContactPair { blocks: sp.blocks.clone(), law, node: sp.xa });
        }
        // Seat pairs: pin nodes (farther than seat_radius from the axis through the pairs'
        // centroid) at the seat end (largest coordinate along e).
        let mut seats = 0;
        if let Some(rs) = p.seat_radius {
            let c = pairs.iter().map(|s| s.xa).sum::<Vector3<f64>>() / pairs.len() as f64;
            let radial = |x: &Vector3<f64>| {
                let d = x - c;
                (d - e * e.dot(&d)).norm()
            };
            let pins: Vec<&SurfacePair> = pairs.iter().filter(|s| radial(&s.xa) > rs).collect();
            if pins.is_empty() {
                return Err(self.file_err(format!("{who}: seat_radius {rs} m: no node of '{}' lies farther than that from the axis", common.a)));
            }
            let zmax = pins.iter().map(|s| e.dot(&s.xa)).fold(f64::NEG_INFINITY, f64::max);
            let seat: Vec<&&SurfacePair> = pins.iter().filter(|s| e.dot(&s.xa) > zmax - 1e-6).collect();
            seats = seat.len();
            let (f0, kc) = (p.preload / seats as f64, p.k_clamp / seats as f64);
            for sp in seat {
                let law = PairLaw::seat(&common.name, &p, e, f0, kc).map_err(|e| self.file_err(e))?;
                placed.push(ContactPair { blocks: sp.blocks.clone(), law, node: sp.xa });
            }
        }
        Ok((el, NodeContactSet { name: common.name.clone(), params: p, pairs: placed, seat_pairs: seats, a_nodes: n_a, nonlinear: common.nonlinear }))
    }
}

/// A node of one interface paired with the nearest point of another's surface.
#[derive(Debug, Clone)]
struct SurfacePair {
    /// Node position (system coordinates).
    xa: Vector3<f64>,
    /// (first system DOF of a translation triple, coefficient): r = sum C u; the node first.
    blocks: Vec<([usize; 3], Matrix3<f64>)>,
    /// The surface point (unused beyond the gap; kept for diagnosis).
    #[allow(dead_code)]
    xp: Vector3<f64>,
    /// Unit normal of the surface patch, towards the node.
    normal: Vector3<f64>,
    /// Gap n . (x_a - x_p) (m).
    gap: f64,
    /// The node faces the patch (not beyond the rim of the surface).
    faces_patch: bool,
}

/// One node pair of a [`NodeContactSet`].
#[derive(Debug, Clone)]
pub struct ContactPair {
    /// Relative displacement du = u_node - u_surface = sum_k C_k u[dofs_k] (system axes).
    pub blocks: Vec<([usize; 3], Matrix3<f64>)>,
    /// Its law.
    pub law: crate::connectors::chuck_contact::PairLaw,
    /// Node position (system coordinates).
    pub node: Vector3<f64>,
}

/// A node-to-surface contact between retained interface nodes (`law = "chuck_contact"`),
/// evaluated pair by pair in the nonlinear analyses.
#[derive(Debug, Clone)]
pub struct NodeContactSet {
    /// Connector name.
    pub name: String,
    /// Parameters.
    pub params: crate::connectors::chuck_contact::ChuckContactParams,
    /// The pairs (surface pairs, then seat pairs).
    pub pairs: Vec<ContactPair>,
    /// Number of seat pairs.
    pub seat_pairs: usize,
    /// Nodes of the `a` interface.
    pub a_nodes: usize,
    /// Marked `nonlinear = true`.
    pub nonlinear: bool,
}

/// Weights w (sum 1) of the points `p` whose combination is the projection x_p of `x` on
/// their best-fit plane, with the smallest weighted norm sum w_i^2 d_i^2 (near points
/// dominate); returns (w, x_p, unit normal of the plane).
fn surface_weights(x: &Vector3<f64>, p: &[Vector3<f64>]) -> Option<(Vec<f64>, Vector3<f64>, Vector3<f64>)> {
    let m = p.len();
    if m < 3 {
        return None;
    }
    let c = p.iter().sum::<Vector3<f64>>() / m as f64;
    let mut cov = Matrix3::zeros();
    for q in p {
        let d = q - c;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let (t1, t2) = (eig.eigenvectors.column(order[0]).into_owned(), eig.eigenvectors.column(order[1]).into_owned());
    if eig.eigenvalues[order[1]] <= 1e-12 * eig.eigenvalues[order[0]].max(1e-300) {
        return None;
    }
    // Constraints A w = b: sum w = 1, sum w (p - c).t = (x - c).t for t = t1, t2.
    let a = nalgebra::DMatrix::from_fn(3, m, |r, j| match r {
        0 => 1.0,
        1 => (p[j] - c).dot(&t1),
        _ => (p[j] - c).dot(&t2),
    });
    let bvec = nalgebra::DVector::from_vec(vec![1.0, (x - c).dot(&t1), (x - c).dot(&t2)]);
    let s = nalgebra::DVector::from_fn(m, |j, _| 1.0 / ((p[j] - x).norm_squared().max(1e-18)));
    let as_ = nalgebra::DMatrix::from_fn(3, m, |r, j| a[(r, j)] * s[j]);
    let g = &as_ * a.transpose();
    let y = g.lu().solve(&bvec)?;
    let w = as_.transpose() * y;
    let xp = c + t1 * (x - c).dot(&t1) + t2 * (x - c).dot(&t2);
    Some((w.iter().copied().collect(), xp, t1.cross(&t2).normalize()))
}

/// Working point of a connector under a static preload on body A: Newton on du.
fn solve_preload(conn: &dyn crate::connectors::Connector, target: Vector3<f64>, du0: Vector3<f64>) -> Result<Vector3<f64>, String> {
    let mut du = du0;
    for _ in 0..100 {
        let out = conn.evaluate(&RelativeState::at(du, Vector3::zeros()));
        let r = out.force - target;
        if r.norm() <= 1e-9 * target.norm().max(1.0) {
            return Ok(du);
        }
        let kt = out.k.fixed_view::<3, 3>(0, 0).into_owned();
        let step = kt.lu().solve(&r).ok_or("tangent is singular at the working point")?;
        // Limit the step (clearance regions are soft).
        let s = step.norm();
        du -= if s > 1e-4 { step * (1e-4 / s) } else { step };
    }
    Err("no working point found in 100 Newton steps".into())
}

/// Row of a point reading d . u(at) on an attachment, scaled by `sign`.
fn point_row(a: &Attachment, at: Vector3<f64>, d: Vector3<f64>, sign: f64) -> Vec<(usize, f64)> {
    let Some(dofs) = a.dofs else { return Vec::new() };
    // u(at) = u + theta x r = u - r x theta
    let r = at - a.node;
    let rot = -skew(&r).transpose() * d; // d . (-skew(r) theta) = (-skew(r)^T d) . theta
    let mut out = Vec::with_capacity(6);
    for i in 0..3 {
        out.push((dofs[i], sign * d[i]));
        out.push((dofs[3 + i], sign * rot[i]));
    }
    out
}
