//! Mapping the measured DOFs of a UFF (node + direction of datasets 55/58, node coordinates of
//! datasets 15/2411 in the coordinate systems of 18/2420, lengths in the units of 164) to the
//! sensors of a system model (position + direction), so that measured shapes can be compared
//! with the model's shapes at its sensors (MAC pairing of a system update or correlation).
//!
//! By position: each translational measured DOF goes to the nearest sensor within a distance
//! tolerance whose direction is parallel (within [`ANGLE_TOLERANCE_DEG`]) to the DOF's
//! direction; the sign of the cosine carries over to the shape value; at equal distance an
//! absolute sensor wins over one measured relative to another body (accelerometers measure
//! absolute motion). A sensor takes the nearest of the DOFs that choose it. By map file: a
//! TOML `[[map]] node = 12, direction = 2, sensor = "tip_y"` (direction -2: the sensor reads
//! along -y of the node's displacement system). Unmapped DOFs are skipped with a note; if
//! nothing maps, the error names the file and the nodes.

use crate::ema::MeasuredModes;
use crate::ema::uff::{Dataset, UffFile};
use crate::error::InputError;
use crate::system::model::Sensor;
use nalgebra::{Matrix3, Vector3};
use num_complex::Complex64;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Default distance tolerance of the position mapping (m).
pub const DEFAULT_TOLERANCE_M: f64 = 0.01;

/// Largest angle between a measured direction and a sensor direction (or its opposite) for
/// the two to count as the same axis (degrees).
pub const ANGLE_TOLERANCE_DEG: f64 = 10.0;

/// Position and displacement axes of one measured node, in system coordinates (m).
#[derive(Debug, Clone, PartialEq)]
pub struct NodeGeometry {
    /// Position (m, global).
    pub position: Vector3<f64>,
    /// Displacement axes 1, 2, 3 of the node (unit vectors, global).
    pub axes: [Vector3<f64>; 3],
}

/// The geometry of a measured UFF file: node positions and displacement axes in metres and
/// global axes.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredGeometry {
    /// The file (for messages).
    pub file: PathBuf,
    /// Metres per UFF length unit.
    pub length_unit_m: f64,
    /// Where the length unit came from ("dataset 164", "map file ...", "no dataset 164: metres assumed").
    pub length_unit_source: String,
    /// Nodes by label.
    pub nodes: BTreeMap<i64, NodeGeometry>,
}

/// A cartesian or cylindrical coordinate system in global axes.
#[derive(Debug, Clone, Copy)]
struct Cs {
    /// 0 cartesian, 1 cylindrical, 2 spherical.
    kind: i64,
    origin: Vector3<f64>,
    /// Rows: local axes x, y, z in global coordinates.
    r: Matrix3<f64>,
}

impl Cs {
    fn global() -> Cs {
        Cs { kind: 0, origin: Vector3::zeros(), r: Matrix3::identity() }
    }
    /// Local coordinates (cartesian, or r/theta[deg]/z) to a global point.
    fn point(&self, c: [f64; 3]) -> Vector3<f64> {
        let l = match self.kind {
            1 => {
                let t = c[1].to_radians();
                Vector3::new(c[0] * t.cos(), c[0] * t.sin(), c[2])
            }
            _ => Vector3::new(c[0], c[1], c[2]),
        };
        self.origin + self.r.transpose() * l
    }
    /// Displacement axes (global) at the global point `p`.
    fn axes_at(&self, p: &Vector3<f64>) -> [Vector3<f64>; 3] {
        let rt = self.r.transpose();
        match self.kind {
            1 => {
                let l = self.r * (p - self.origin);
                let t = l.y.atan2(l.x);
                [rt * Vector3::new(t.cos(), t.sin(), 0.0), rt * Vector3::new(-t.sin(), t.cos(), 0.0), rt * Vector3::z()]
            }
            _ => [rt.column(0).into(), rt.column(1).into(), rt.column(2).into()],
        }
    }
}

fn unit(v: Vector3<f64>) -> Option<Vector3<f64>> {
    let n = v.norm();
    (n > 0.0 && n.is_finite()).then(|| v / n)
}

/// Read the node geometry of a UFF: datasets 15/2411 (positions in their definition systems),
/// 18/2420 (cartesian and cylindrical systems; spherical ones are refused), 164 (length unit;
/// `length_unit_m` overrides it, default metres when the file has no 164).
pub fn measured_geometry(u: &UffFile, file: &Path, length_unit_m: Option<f64>) -> Result<MeasuredGeometry, InputError> {
    let err = |m: String| InputError::in_file(file, m);
    // Length unit.
    let units = u.datasets.iter().find_map(|d| if let Dataset::Units(x) = d { Some(x) } else { None });
    let (unit_m, source) = match (length_unit_m, units) {
        (Some(l), _) => (l, "map file (uff_length_unit)".to_string()),
        (None, Some(x)) => {
            if !(x.length.is_finite() && x.length > 0.0) {
                return Err(err(format!("dataset 164: length unit factor {} must be positive", x.length)));
            }
            // Dataset 164 gives file units per SI unit (1000 for mm).
            (1.0 / x.length, "dataset 164".to_string())
        }
        (None, None) => (1.0, "no dataset 164: metres assumed".to_string()),
    };
    if !(unit_m.is_finite() && unit_m > 0.0) {
        return Err(err(format!("length unit {unit_m} m must be positive")));
    }
    // Coordinate systems: raw definitions first, then resolved (dataset 18 may refer to others).
    let mut raw: BTreeMap<i64, (u32, i64, i64, Vec<f64>)> = BTreeMap::new();
    for d in &u.datasets {
        if let Dataset::CoordinateSystems(c) = d {
            for s in &c.systems {
                raw.insert(s.id, (c.format, s.kind, s.ref_cs, s.data.clone()));
            }
        }
    }
    let mut resolved: BTreeMap<i64, Cs> = BTreeMap::new();
    fn resolve(id: i64, raw: &BTreeMap<i64, (u32, i64, i64, Vec<f64>)>, done: &mut BTreeMap<i64, Cs>, depth: usize, unit_m: f64) -> Result<Cs, String> {
        if let Some(c) = done.get(&id) {
            return Ok(*c);
        }
        let Some((format, kind, ref_cs, data)) = raw.get(&id) else {
            return if id == 0 || id == 1 { Ok(Cs::global()) } else { Err(format!("coordinate system {id} is not defined (datasets 18/2420)")) };
        };
        if depth > 16 {
            return Err(format!("coordinate system {id}: reference chain too deep (a cycle?)"));
        }
        if *kind == 2 {
            return Err(format!("coordinate system {id} is spherical: only cartesian and cylindrical systems are supported"));
        }
        if *kind != 0 && *kind != 1 {
            return Err(format!("coordinate system {id} has unknown type {kind}"));
        }
        let cs = if *format == 2420 {
            if data.len() < 12 {
                return Err(format!("coordinate system {id}: {} values, expected 12", data.len()));
            }
            let r = Matrix3::new(data[0], data[1], data[2], data[3], data[4], data[5], data[6], data[7], data[8]);
            let o = Vector3::new(data[9], data[10], data[11]) * unit_m;
            Cs { kind: *kind, origin: o, r }
        } else {
            if data.len() < 9 {
                return Err(format!("coordinate system {id}: {} values, expected 9", data.len()));
            }
            let parent = if *ref_cs == id { Cs::global() } else { resolve(*ref_cs, raw, done, depth + 1, unit_m)? };
            if parent.kind != 0 {
                return Err(format!("coordinate system {id} is defined in the non-cartesian system {ref_cs}"));
            }
            let p = |k: usize| parent.point([data[k] * unit_m, data[k + 1] * unit_m, data[k + 2] * unit_m]);
            let (o, px, pxz) = (p(0), p(3), p(6));
            let x = unit(px - o).ok_or_else(|| format!("coordinate system {id}: the point on the x axis is the origin"))?;
            // w = a x + b z with b > 0 (the point is on the +z side): w x x = b y.
            let y = unit((pxz - o).cross(&x)).ok_or_else(|| format!("coordinate system {id}: the xz-plane point lies on the x axis"))?;
            let z = x.cross(&y);
            Cs { kind: *kind, origin: o, r: Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]) }
        };
        if *format == 2420 {
            // Rows must be orthonormal axes.
            let e = (cs.r * cs.r.transpose() - Matrix3::identity()).abs().max();
            if e.is_nan() || e >= 1e-4 {
                return Err(format!("coordinate system {id}: the transformation matrix is not orthonormal (|R R^T - I| = {e:.2e})"));
            }
        }
        done.insert(id, cs);
        Ok(cs)
    }
    let mut nodes = BTreeMap::new();
    for d in &u.datasets {
        let Dataset::Nodes(n) = d else { continue };
        for p in &n.nodes {
            let who = |m: String| err(format!("node {} (dataset {}): {m}", p.id, n.format));
            let def = resolve(p.def_cs, &raw, &mut resolved, 0, unit_m).map_err(&who)?;
            let disp = resolve(p.disp_cs, &raw, &mut resolved, 0, unit_m).map_err(&who)?;
            if p.xyz.iter().any(|x| !x.is_finite()) {
                return Err(who("coordinates are not finite".into()));
            }
            let c = if def.kind == 1 { [p.xyz[0] * unit_m, p.xyz[1], p.xyz[2] * unit_m] } else { p.xyz.map(|x| x * unit_m) };
            let position = def.point(c);
            let axes = disp.axes_at(&position);
            nodes.insert(p.id as i64, NodeGeometry { position, axes });
        }
    }
    Ok(MeasuredGeometry { file: file.to_path_buf(), length_unit_m: unit_m, length_unit_source: source, nodes })
}

/// One `[[map]]` entry of a map file.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapEntry {
    /// Measured node label.
    pub node: i64,
    /// Measured direction (+-1..3 in the node's displacement system).
    pub direction: i64,
    /// System sensor name.
    pub sensor: String,
}

/// A map file: explicit entries, or (without entries) the tolerance of the position mapping.
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapFile {
    /// Distance tolerance of the position mapping (m; default [`DEFAULT_TOLERANCE_M`]).
    pub tolerance: Option<f64>,
    /// Metres per UFF length unit (overrides dataset 164; e.g. 0.001 for a file in mm without 164).
    pub uff_length_unit: Option<f64>,
    /// Explicit entries (when given, only these are mapped).
    #[serde(default)]
    pub map: Vec<MapEntry>,
    /// The file (for messages).
    #[serde(skip)]
    pub path: Option<PathBuf>,
}

/// Read a map file (TOML).
pub fn read_map_file(path: &Path) -> Result<MapFile, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
    let mut m: MapFile = toml::from_str(&text).map_err(|e| match crate::error::toml_error_line(&text, &e) {
        Some(l) => InputError::at_line(path, l, format!("map file: {}", e.message().trim())),
        None => InputError::in_file(path, format!("map file: {}", e.message().trim())),
    })?;
    if let Some(t) = m.tolerance
        && !(t.is_finite() && t > 0.0)
    {
        return Err(InputError::in_file(path, format!("tolerance {t} m must be positive")));
    }
    if let Some(t) = m.uff_length_unit
        && !(t.is_finite() && t > 0.0)
    {
        return Err(InputError::in_file(path, format!("uff_length_unit {t} m must be positive")));
    }
    for (k, e) in m.map.iter().enumerate() {
        if !(1..=3).contains(&e.direction.abs()) {
            return Err(InputError::in_file(path, format!("map entry {} (node {}): direction {} must be +-1, +-2 or +-3 (translations)", k + 1, e.node, e.direction)));
        }
    }
    m.path = Some(path.to_path_buf());
    Ok(m)
}

/// One measured DOF mapped to a sensor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MappedDof {
    /// Measured node label.
    pub node: i64,
    /// Measured direction (signed, in the node's displacement system).
    pub direction: i64,
    /// The system sensor.
    pub sensor: String,
    /// +1 or -1: sensor reading = sign x measured value.
    pub sign: f64,
    /// Distance node-sensor position (m), when the node has coordinates.
    pub distance_m: Option<f64>,
    /// |cos| of the angle between the measured and the sensor direction, when known.
    pub alignment: Option<f64>,
}

/// How the measured DOFs were mapped, for the report and the JSON (`sensor_map`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorMapping {
    /// "position" or "map file".
    pub method: String,
    /// The map file, when one was given.
    pub map_file: Option<String>,
    /// Distance tolerance (m) of the position mapping.
    pub tolerance_m: Option<f64>,
    /// Metres per UFF length unit, and where it came from.
    pub length_unit_m: f64,
    /// Source of the length unit.
    pub length_unit_source: String,
    /// Mapped DOFs, in the order of the measured shapes' new components.
    pub mapped: Vec<MappedDof>,
    /// Measured DOFs left out, and other remarks.
    pub notes: Vec<String>,
}

fn dir_label(d: i64) -> String {
    format!("{}{}", if d < 0 { "-" } else { "+" }, d.abs())
}

fn fmt_mm(d: f64) -> String {
    if d < 1.0 { format!("{:.2} mm", 1e3 * d) } else { format!("{d:.3} m") }
}

/// Map the measured DOFs to sensors by position (nearest parallel sensor within `tolerance_m`).
pub fn map_by_position(dofs: &[(i64, i64)], geom: &MeasuredGeometry, sensors: &[Sensor], tolerance_m: f64, system: &Path) -> Result<SensorMapping, InputError> {
    let cos_min = ANGLE_TOLERANCE_DEG.to_radians().cos();
    let mut notes = Vec::new();
    if geom.nodes.is_empty() {
        return Err(InputError::in_file(&geom.file, "no node coordinates (dataset 15 or 2411) to map the measured DOFs to sensors by position: add them, or give a map file (--map) with [[map]] node, direction, sensor"));
    }
    if sensors.is_empty() {
        return Err(InputError::in_file(system, "the system has no [[sensor]] to map the measured DOFs to"));
    }
    // Best sensor per DOF.
    struct Cand {
        dof: usize,
        sensor: usize,
        d: f64,
        cos: f64,
    }
    let mut cands: Vec<Cand> = Vec::new();
    // Per node without a mapped DOF: position and nearest sensor on any of its axes.
    type Miss = (Option<Vector3<f64>>, Option<(usize, f64)>);
    let mut misses: BTreeMap<i64, Miss> = BTreeMap::new();
    for (k, &(node, dir)) in dofs.iter().enumerate() {
        let who = format!("node {node} {}", dir_label(dir));
        let a = dir.abs();
        if !(1..=3).contains(&a) {
            notes.push(format!("{who}: {} DOF skipped (sensors measure translations)", if (4..=6).contains(&a) { "rotational" } else { "scalar" }));
            continue;
        }
        let Some(g) = geom.nodes.get(&node) else {
            notes.push(format!("{who}: node has no coordinates in the file, skipped"));
            misses.insert(node, (None, None));
            continue;
        };
        let v = g.axes[(a - 1) as usize] * dir.signum() as f64;
        let mut best: Option<(usize, f64, f64)> = None;
        let mut nearest: Option<(usize, f64)> = None;
        for (j, s) in sensors.iter().enumerate() {
            let d = (s.at - g.position).norm();
            let c = v.dot(&s.direction);
            if c.abs() >= cos_min && nearest.is_none_or(|(_, b)| d < b) {
                nearest = Some((j, d));
            }
            if c.abs() < cos_min || d > tolerance_m {
                continue;
            }
            let better = match best {
                None => true,
                Some((b, bd, _)) => {
                    // Nearer wins; at equal distance (1 um) an absolute sensor wins.
                    d < bd - 1e-6 || ((d - bd).abs() <= 1e-6 && s.relative_to.is_none() && sensors[b].relative_to.is_some())
                }
            };
            if better {
                best = Some((j, d, c));
            }
        }
        match best {
            Some((j, d, c)) => {
                for (i, s) in sensors.iter().enumerate() {
                    if i != j && ((s.at - g.position).norm() - d).abs() <= 1e-6 && v.dot(&s.direction).abs() >= cos_min {
                        notes.push(format!(
                            "{who}: sensor '{}'{} sits at the same place and axis; '{}' taken (give a map file to choose)",
                            s.name,
                            s.relative_to.as_ref().map(|r| format!(" (relative to {r})")).unwrap_or_default(),
                            sensors[j].name
                        ));
                    }
                }
                if let Some(rel) = &sensors[j].relative_to {
                    notes.push(format!("{who}: sensor '{}' measures relative to {rel}, while a UFF DOF is usually absolute motion: check, or give a map file", sensors[j].name));
                }
                cands.push(Cand { dof: k, sensor: j, d, cos: c })
            }
            None => {
                let p = g.position;
                let near = nearest.map(|(j, d)| format!("nearest sensor on this axis: '{}' at {}", sensors[j].name, fmt_mm(d))).unwrap_or_else(|| "no sensor on this axis".into());
                notes.push(format!("{who} at [{:.4}, {:.4}, {:.4}] m: no sensor within {} on this axis ({near}), skipped", p.x, p.y, p.z, fmt_mm(tolerance_m)));
                let e = misses.entry(node).or_insert((Some(p), None));
                if let Some((j, d)) = nearest
                    && e.1.is_none_or(|(_, b)| d < b)
                {
                    e.1 = Some((j, d));
                }
            }
        }
    }
    // One DOF per sensor: the nearest.
    let mut taken: BTreeMap<usize, usize> = BTreeMap::new();
    for (c_i, c) in cands.iter().enumerate() {
        match taken.get(&c.sensor) {
            Some(&o) if cands[o].d <= c.d => {}
            _ => {
                taken.insert(c.sensor, c_i);
            }
        }
    }
    let mut mapped = Vec::new();
    for (c_i, c) in cands.iter().enumerate() {
        let (node, dir) = dofs[c.dof];
        if taken.get(&c.sensor) != Some(&c_i) {
            let o = &cands[taken[&c.sensor]];
            notes.push(format!(
                "node {node} {}: sensor '{}' is nearer to node {} {} ({} vs {}), skipped",
                dir_label(dir),
                sensors[c.sensor].name,
                dofs[o.dof].0,
                dir_label(dofs[o.dof].1),
                fmt_mm(o.d),
                fmt_mm(c.d)
            ));
            continue;
        }
        mapped.push(MappedDof { node, direction: dir, sensor: sensors[c.sensor].name.clone(), sign: c.cos.signum(), distance_m: Some(c.d), alignment: Some(c.cos.abs()) });
    }
    if mapped.is_empty() {
        let list = if misses.is_empty() {
            notes.join("; ")
        } else {
            misses
                .iter()
                .map(|(n, (p, near))| match p {
                    None => format!("node {n} (no coordinates)"),
                    Some(p) => format!(
                        "node {n} at [{:.4}, {:.4}, {:.4}] m ({})",
                        p.x,
                        p.y,
                        p.z,
                        near.map_or("no sensor on its axes".to_string(), |(j, d)| format!("nearest sensor '{}' at {}", sensors[j].name, fmt_mm(d)))
                    ),
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        return Err(InputError::in_file(
            &geom.file,
            format!("no measured DOF maps to a sensor of {} within {} on a parallel axis: {list} (check the units, or give a map file --map)", system.display(), fmt_mm(tolerance_m)),
        ));
    }
    Ok(SensorMapping { method: "position".into(), map_file: None, tolerance_m: Some(tolerance_m), length_unit_m: geom.length_unit_m, length_unit_source: geom.length_unit_source.clone(), mapped, notes })
}

/// Map the measured DOFs to sensors by the entries of a map file.
pub fn map_explicit(dofs: &[(i64, i64)], geom: Option<&MeasuredGeometry>, sensors: &[Sensor], map: &MapFile, measured_file: &Path, system: &Path) -> Result<SensorMapping, InputError> {
    let mfile = map.path.clone().unwrap_or_default();
    let mut notes = Vec::new();
    let mut mapped: Vec<MappedDof> = Vec::new();
    let mut used = vec![false; dofs.len()];
    for (k, e) in map.map.iter().enumerate() {
        let who = format!("map entry {} (node {}, direction {}, sensor '{}')", k + 1, e.node, e.direction, e.sensor);
        let s = sensors.iter().find(|s| s.name == e.sensor).ok_or_else(|| {
            let have: Vec<&str> = sensors.iter().map(|s| s.name.as_str()).collect();
            InputError::in_file(&mfile, format!("{who}: '{}' is not a sensor of {} (it has {have:?})", e.sensor, system.display()))
        })?;
        let i = dofs.iter().position(|&(n, d)| n == e.node && d.abs() == e.direction.abs()).ok_or_else(|| {
            let nodes: std::collections::BTreeSet<i64> = dofs.iter().map(|d| d.0).collect();
            InputError::in_file(&mfile, format!("{who}: {} has no measured DOF at node {} direction {} (measured nodes: {nodes:?})", measured_file.display(), e.node, e.direction.abs()))
        })?;
        if used[i] {
            return Err(InputError::in_file(&mfile, format!("{who}: node {} direction {} is mapped twice", e.node, e.direction.abs())));
        }
        if mapped.iter().any(|m| m.sensor == e.sensor) {
            return Err(InputError::in_file(&mfile, format!("{who}: sensor '{}' is mapped twice", e.sensor)));
        }
        used[i] = true;
        let (node, dir) = dofs[i];
        let sign = (dir.signum() * e.direction.signum()) as f64;
        let (mut distance_m, mut alignment) = (None, None);
        if let Some(g) = geom.and_then(|g| g.nodes.get(&node)) {
            let d = (s.at - g.position).norm();
            let v = g.axes[(dir.abs() - 1) as usize] * dir.signum() as f64;
            // The sensor reads sign x (value along v): it should point along sign x v.
            let c = v.dot(&s.direction) * sign;
            distance_m = Some(d);
            alignment = Some(c.abs());
            if c < ANGLE_TOLERANCE_DEG.to_radians().cos() {
                notes.push(format!("{who}: the measured direction and the sensor direction differ (cos {c:.3}); mapped as given"));
            }
        }
        mapped.push(MappedDof { node, direction: dir, sensor: e.sensor.clone(), sign, distance_m, alignment });
    }
    for (i, &(n, d)) in dofs.iter().enumerate() {
        if !used[i] {
            notes.push(format!("node {n} {}: not in the map file, skipped", dir_label(d)));
        }
    }
    if mapped.is_empty() {
        return Err(InputError::in_file(&mfile, format!("no [[map]] entries: give entries `[[map]] node = .., direction = .., sensor = \"..\"` (or only `tolerance` to map {} by position)", measured_file.display())));
    }
    Ok(SensorMapping {
        method: "map file".into(),
        map_file: Some(mfile.display().to_string()),
        tolerance_m: None,
        length_unit_m: geom.map_or(1.0, |g| g.length_unit_m),
        length_unit_source: geom.map_or("-".into(), |g| g.length_unit_source.clone()),
        mapped,
        notes,
    })
}

/// The measured modes at the mapped sensors (shape component k = sign_k x value at DOF k),
/// with complex shapes turned real by the phase that makes them most real
/// (theta = arg(sum phi_i^2) / 2, the best real approximation in least squares); returns the
/// modes and the sensor names in shape order.
pub fn apply_mapping(measured: &MeasuredModes, mapping: &SensorMapping) -> (MeasuredModes, Vec<String>) {
    let idx: Vec<usize> = mapping.mapped.iter().map(|m| measured.dofs.iter().position(|&d| d == (m.node, m.direction)).unwrap_or(usize::MAX)).collect();
    let modes = measured
        .modes
        .iter()
        .map(|md| {
            let mut m = md.clone();
            let v: Vec<Complex64> = idx.iter().zip(&mapping.mapped).map(|(&i, mm)| md.shape.get(i).copied().unwrap_or_default() * mm.sign).collect();
            let s: Complex64 = v.iter().map(|z| z * z).sum();
            let rot = Complex64::from_polar(1.0, -0.5 * s.arg());
            m.shape = v.into_iter().map(|z| z * rot).collect();
            m
        })
        .collect();
    let dofs = mapping.mapped.iter().map(|m| (m.node, m.direction)).collect();
    (MeasuredModes { modes, dofs, node_coords: measured.node_coords.clone() }, mapping.mapped.iter().map(|m| m.sensor.clone()).collect())
}

/// Text of a mapping for the reports.
pub fn format_mapping(m: &SensorMapping) -> String {
    let mut s = String::new();
    let how = match (&m.map_file, m.tolerance_m) {
        (Some(f), _) => format!("by map file {f}"),
        (None, Some(t)) => format!("by position (tolerance {}, axes within {ANGLE_TOLERANCE_DEG} deg)", fmt_mm(t)),
        _ => m.method.clone(),
    };
    let _ = writeln!(s, "measured DOFs -> system sensors {how}; UFF length unit {} m ({})", m.length_unit_m, m.length_unit_source);
    for d in &m.mapped {
        let dist = d.distance_m.map_or("-".to_string(), fmt_mm);
        let _ = writeln!(s, "  node {:>6} {:>3} -> {:<16} sign {:+.0}  distance {dist}", d.node, dir_label(d.direction), d.sensor, d.sign);
    }
    for n in &m.notes {
        let _ = writeln!(s, "  note: {n}");
    }
    s
}

/// How the measured shapes of a system update or correlation reach the system's sensors.
#[derive(Debug, Clone)]
pub enum ShapeSource {
    /// Shapes given at these sensors, in order (measured-modes TOML `sensors = [..]`).
    Sensors(Vec<String>),
    /// Shapes at measured DOFs of a UFF, mapped by position or by a map file.
    Uff {
        /// Geometry of the UFF (node positions and axes).
        geometry: MeasuredGeometry,
        /// The map file, when given.
        map: Option<MapFile>,
    },
}

impl ShapeSource {
    /// The shape source of a measured file: a TOML's `sensors` list, or for a UFF its
    /// geometry (and the map file when given). A map file is refused for TOML measurements.
    pub fn of_measured(measured_path: &Path, map_path: Option<&Path>) -> anyhow::Result<ShapeSource> {
        let is_toml = measured_path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        let map = map_path.map(read_map_file).transpose()?;
        if is_toml {
            if let Some(p) = map_path {
                return Err(InputError::in_file(p, format!("a map file maps UFF nodes; {} is a TOML measurement with `sensors = [..]` names", measured_path.display())).into());
            }
            return Ok(ShapeSource::Sensors(super::measured::read_sensor_names(measured_path)?));
        }
        let u = crate::ema::uff::read_uff(measured_path)?;
        let geometry = measured_geometry(&u, measured_path, map.as_ref().and_then(|m| m.uff_length_unit))?;
        Ok(ShapeSource::Uff { geometry, map })
    }

    /// Resolve against the system's sensors: the modes with shapes at the sensors, the sensor
    /// names in shape order, and the mapping (None for named sensors). Measured modes without
    /// shapes pass through unchanged.
    pub fn resolve(&self, measured: &MeasuredModes, sensors: &[Sensor], system: &Path) -> anyhow::Result<(MeasuredModes, Vec<String>, Option<SensorMapping>)> {
        match self {
            ShapeSource::Sensors(names) => Ok((measured.clone(), names.clone(), None)),
            ShapeSource::Uff { geometry, map } => {
                if measured.modes.iter().all(|m| m.shape.is_empty()) || measured.dofs.is_empty() {
                    return Ok((measured.clone(), Vec::new(), None));
                }
                let mapping = match map {
                    Some(m) if !m.map.is_empty() => map_explicit(&measured.dofs, Some(geometry), sensors, m, &geometry.file, system)?,
                    m => map_by_position(&measured.dofs, geometry, sensors, m.as_ref().and_then(|m| m.tolerance).unwrap_or(DEFAULT_TOLERANCE_M), system)?,
                };
                let mut mapping = mapping;
                if mapping.mapped.len() < 3 {
                    mapping.notes.push(format!("only {} sensor(s) mapped: the MAC cannot tell modes apart well (pairing leans on the frequency window)", mapping.mapped.len()));
                }
                let (modes, names) = apply_mapping(measured, &mapping);
                Ok((modes, names, Some(mapping)))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ema::uff::{CoordinateSystem, CoordinateSystems, Node, Nodes, Units};

    fn sensor(name: &str, at: [f64; 3], dir: [f64; 3], rel: bool) -> Sensor {
        Sensor { name: name.into(), row: Vec::new(), at: Vector3::from(at), direction: Vector3::from(dir), relative_to: rel.then(|| "housing".into()) }
    }

    fn node(id: u64, xyz: [f64; 3], disp_cs: i64) -> Node {
        Node { id, def_cs: 1, disp_cs, color: 1, xyz }
    }

    #[test]
    fn millimetres_rotated_system_and_sign() {
        // Node 1 in mm at (100, 0, 3) -> 0.1 m, 3 mm off the sensors; node 2 with displacement
        // system 5 whose x axis is global y (rotation 90 deg about z).
        let u = UffFile {
            datasets: vec![
                Dataset::Units(Units { code: 5, description: b"mm".to_vec(), temperature_mode: 2, length: 1000.0, force: 1000.0, temperature: 1.0, temperature_offset: 273.15 }),
                Dataset::CoordinateSystems(CoordinateSystems {
                    format: 2420,
                    part_uid: 1,
                    part_name: Vec::new(),
                    systems: vec![CoordinateSystem { id: 5, kind: 0, ref_cs: 0, color: 0, method: 0, name: b"rot".to_vec(), data: vec![0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] }],
                }),
                Dataset::Nodes(Nodes { format: 2411, nodes: vec![node(1, [100.0, 0.0, 3.0], 1), node(2, [0.0, 200.0, 0.0], 5), node(3, [5000.0, 0.0, 0.0], 1)] }),
            ],
            notes: Vec::new(),
        };
        let mut u18 = u.clone();
        // The same rotation as dataset 18 (origin, point on x, point in the xz plane, in mm),
        // and a cylindrical system 6 for node 3 (r = 5000 mm, theta = 90 deg).
        u18.datasets[1] = Dataset::CoordinateSystems(CoordinateSystems {
            format: 18,
            part_uid: 0,
            part_name: Vec::new(),
            systems: vec![
                CoordinateSystem { id: 5, kind: 0, ref_cs: 0, color: 0, method: 1, name: b"rot".to_vec(), data: vec![0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 10.0] },
                CoordinateSystem { id: 6, kind: 1, ref_cs: 0, color: 0, method: 1, name: b"cyl".to_vec(), data: vec![0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 10.0] },
            ],
        });
        if let Dataset::Nodes(n) = &mut u18.datasets[2] {
            n.nodes[2] = Node { id: 3, def_cs: 6, disp_cs: 6, color: 1, xyz: [5000.0, 90.0, 0.0] };
        }
        let g18 = measured_geometry(&u18, Path::new("m.uff"), None).unwrap();
        assert!((g18.nodes[&2].axes[0] - Vector3::y()).norm() < 1e-15 && (g18.nodes[&2].axes[1] + Vector3::x()).norm() < 1e-15 && (g18.nodes[&2].axes[2] - Vector3::z()).norm() < 1e-15, "{:?}", g18.nodes[&2]);
        assert!((g18.nodes[&3].position - Vector3::new(0.0, 5.0, 0.0)).norm() < 1e-12 && (g18.nodes[&3].axes[0] - Vector3::y()).norm() < 1e-12, "{:?}", g18.nodes[&3]);
        let g = measured_geometry(&u, Path::new("m.uff"), None).unwrap();
        assert!((0..3).all(|k| (g.nodes[&2].axes[k] - g18.nodes[&2].axes[k]).norm() < 1e-15));
        assert!((g.nodes[&1].position - Vector3::new(0.1, 0.0, 0.003)).norm() < 1e-15);
        assert!((g.nodes[&2].axes[0] - Vector3::y()).norm() < 1e-15);
        let sensors = vec![
            sensor("a_y_rel", [0.1, 0.0, 0.0], [0.0, 1.0, 0.0], true),
            sensor("a_y", [0.1, 0.0, 0.0], [0.0, 1.0, 0.0], false),
            sensor("a_x", [0.1, 0.0, 0.0], [-1.0, 0.0, 0.0], false),
            sensor("b_y", [0.0, 0.2, 0.001], [0.0, 1.0, 0.0], false),
        ];
        let dofs = vec![(1, 1), (1, 2), (1, 3), (2, 1), (2, 2), (3, 1)];
        let m = map_by_position(&dofs, &g, &sensors, 0.01, Path::new("sys.toml")).unwrap();
        let got: Vec<(i64, i64, &str, f64)> = m.mapped.iter().map(|d| (d.node, d.direction, d.sensor.as_str(), d.sign)).collect();
        assert_eq!(got, vec![(1, 1, "a_x", -1.0), (1, 2, "a_y", 1.0), (2, 1, "b_y", 1.0)]);
        assert!((m.mapped[0].distance_m.unwrap() - 0.003).abs() < 1e-12);
        assert!((m.mapped[2].distance_m.unwrap() - 0.001).abs() < 1e-12);
        let notes = m.notes.join("\n");
        assert!(notes.contains("node 3 +1") && notes.contains("a_y_rel") && notes.contains("node 1 +3"), "{notes}");
        // Nothing maps at 1 mm tolerance except node 2: at 0.1 mm nothing does.
        let e = map_by_position(&dofs, &g, &sensors, 1e-4, Path::new("sys.toml")).unwrap_err().to_string();
        assert!(e.starts_with("m.uff:") && e.contains("node 1 at [0.1000, 0.0000, 0.0030] m (nearest sensor 'a_x' at 3.00 mm)") && e.contains("node 3 at"), "{e}");
    }

    #[test]
    fn explicit_map_and_phase() {
        let g = MeasuredGeometry { file: "m.uff".into(), length_unit_m: 1.0, length_unit_source: "-".into(), nodes: BTreeMap::new() };
        let sensors = vec![sensor("tip_y", [0.0; 3], [0.0, 1.0, 0.0], true), sensor("tip_x", [0.0; 3], [1.0, 0.0, 0.0], true)];
        let map = MapFile { map: vec![MapEntry { node: 12, direction: -2, sensor: "tip_y".into() }, MapEntry { node: 12, direction: 1, sensor: "tip_x".into() }], path: Some("map.toml".into()), ..Default::default() };
        let dofs = vec![(12, 1), (12, 2), (13, 1)];
        let m = map_explicit(&dofs, Some(&g), &sensors, &map, Path::new("m.uff"), Path::new("s.toml")).unwrap();
        assert_eq!(m.mapped[0].sign, -1.0);
        assert_eq!(m.mapped[1].sign, 1.0);
        assert!(m.notes.iter().any(|n| n.contains("node 13 +1")));
        let rot = Complex64::from_polar(1.0, 0.7);
        let mm = MeasuredModes {
            modes: vec![crate::ema::MeasuredMode { frequency_hz: 1.0, damping_ratio: None, mode_type: None, order: None, shape: vec![rot * 2.0, rot * -3.0, rot] }],
            dofs: dofs.clone(),
            node_coords: Vec::new(),
        };
        let (out, names) = apply_mapping(&mm, &m);
        assert_eq!(names, vec!["tip_y", "tip_x"]);
        let s = &out.modes[0].shape;
        // tip_y = -(-3), tip_x = 2, up to one common sign; imaginary parts gone.
        assert!((s[0].re.abs() - 3.0).abs() < 1e-12 && (s[1].re.abs() - 2.0).abs() < 1e-12 && s[0].re * s[1].re > 0.0, "{s:?}");
        assert!(s.iter().all(|z| z.im.abs() < 1e-12));
        let bad = MapFile { map: vec![MapEntry { node: 99, direction: 1, sensor: "tip_x".into() }], path: Some("map.toml".into()), ..Default::default() };
        let e = map_explicit(&dofs, None, &sensors, &bad, Path::new("m.uff"), Path::new("s.toml")).unwrap_err().to_string();
        assert!(e.starts_with("map.toml:") && e.contains("node 99") && e.contains("m.uff"), "{e}");
    }
}
