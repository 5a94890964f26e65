//! The library of candidate effects at part level: each is a parametrized change of the part
//! (definition or mesh) with a physical prior (bounds), and a way to report its fitted
//! parameters and location.
//!
//! Local effects are made continuous in their position so the finite-difference Jacobian sees
//! them move: an element inside an axial band is changed in proportion to the fraction of its
//! axial extent that the band covers.

use crate::error::InputError;
use crate::mesh::Mesh;
use crate::mesh::generators::{PartDefinition, PartGeometry, generate};
use serde::Serialize;

/// A part-level candidate effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EffectKind {
    /// Young's modulus of the main material (relative factor).
    YoungsModulus,
    /// Density of the main material (relative factor).
    Density,
    /// The outer surface moved radially (wall thicker or thinner; bore unchanged).
    OuterDiameter,
    /// A ring mass at a fitted axial position.
    AddedMass,
    /// Reduced modulus in a short axial band (two elements wide): centre and depth fitted.
    LocalStiffnessLoss,
}

/// All part-level effects, in library order.
pub const ALL_EFFECTS: [EffectKind; 5] =
    [EffectKind::YoungsModulus, EffectKind::Density, EffectKind::OuterDiameter, EffectKind::AddedMass, EffectKind::LocalStiffnessLoss];

impl EffectKind {
    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            EffectKind::YoungsModulus => "youngs_modulus",
            EffectKind::Density => "density",
            EffectKind::OuterDiameter => "outer_diameter",
            EffectKind::AddedMass => "added_mass",
            EffectKind::LocalStiffnessLoss => "local_stiffness_loss",
        }
    }

    /// Parse a name; the error lists the known names.
    pub fn parse(name: &str) -> Result<Self, InputError> {
        let n = name.trim().to_ascii_lowercase();
        ALL_EFFECTS.iter().copied().find(|e| e.name() == n).ok_or_else(|| {
            let known: Vec<&str> = ALL_EFFECTS.iter().map(|e| e.name()).collect();
            let system = ["bearing_stiffness", "bearing_damping", "chuck_preload", "hand_arm_stiffness", "hand_arm_damping", "housing_flexibility", "imbalance", "misalignment", "drive_compliance", "sensor_crosstalk", "suspension", "damping"];
            let extra = if system.contains(&n.as_str()) { " (not implemented at part level yet)" } else { "" };
            InputError::Entity(format!("unknown effect '{name}'{extra}; part-level effects are: {}", known.join(", ")))
        })
    }

    /// Parse a comma-separated list of names (duplicates removed).
    pub fn parse_list(names: &str) -> Result<Vec<Self>, InputError> {
        parse_effect_list(names, Self::parse)
    }

    /// Whether the effect has a position along the part axis.
    pub fn is_local(self) -> bool {
        matches!(self, EffectKind::AddedMass | EffectKind::LocalStiffnessLoss)
    }
}

/// A comma-separated `--effects` list parsed name by name with `parse` (which gets each
/// non-blank piece as written and names the known effects in its error); duplicates removed,
/// an empty list refused. Shared by the part, at-rest and run-up effect libraries.
pub fn parse_effect_list<T: PartialEq>(names: &str, parse: impl Fn(&str) -> Result<T, InputError>) -> Result<Vec<T>, InputError> {
    let mut out = Vec::new();
    for n in names.split(',').filter(|s| !s.trim().is_empty()) {
        let e = parse(n)?;
        if !out.contains(&e) {
            out.push(e);
        }
    }
    if out.is_empty() {
        return Err(InputError::Entity(format!("--effects '{names}': no effect named")));
    }
    Ok(out)
}

/// One fitted parameter of an effect.
#[derive(Debug, Clone)]
pub struct ParamSpec {
    /// Name in reports (`mass_kg`, `z_m`, ...).
    pub name: &'static str,
    /// Start value (SI or relative factor).
    pub x0: f64,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Log scale (z = ln(x/x0)); otherwise linear with `scale` (z = (x - x0)/scale).
    pub log: bool,
    /// Linear scale.
    pub scale: f64,
}

/// Where the nominal part comes from.
#[derive(Debug, Clone)]
pub enum PartSource {
    /// A generated part (part TOML): effects regenerate it, except the outer diameter of a
    /// stepped shaft, which morphs the generated mesh (regenerating with the new diameter
    /// changes the element count through the wall, a jump of the discretization in the
    /// parameter).
    Generated {
        /// The nominal definition.
        def: PartDefinition,
        /// Per node of the generated mesh: displacement per metre of outward motion of the
        /// outer surface (as for a mesh).
        outer_morph: Vec<[f64; 3]>,
    },
    /// A user's mesh (`.inp`): geometry effects morph it.
    Mesh {
        /// The nominal mesh.
        mesh: Mesh,
        /// Per node: displacement of the node per metre of outward motion of the outer surface
        /// (radial unit vector times the node's share through the wall).
        outer_morph: Vec<[f64; 3]>,
    },
}

/// What the effects need to know about the nominal part.
#[derive(Debug, Clone)]
pub struct PartContext {
    /// Part name (reports).
    pub name: String,
    /// Nominal definition or mesh.
    pub source: PartSource,
    /// Index of the main material (largest mass share): in the definition's materials for a
    /// generated part, in the mesh's materials for a mesh.
    pub main_material: usize,
    /// Name of the main material.
    pub material_name: String,
    /// Nominal Young's modulus of the main material (Pa).
    pub youngs_modulus: f64,
    /// Nominal density of the main material (kg/m^3).
    pub density: f64,
    /// Unit vector of the part axis (principal axis of largest extent; z for generated parts).
    pub axis: [f64; 3],
    /// A point of the axis (the mass centre; the origin for generated parts).
    pub centre: [f64; 3],
    /// Axial extent of the part, as positions along the axis, `dot(x, axis)` (m).
    pub z_min: f64,
    /// Axial extent of the part (m).
    pub z_max: f64,
    /// Typical axial element size of the nominal mesh (m).
    pub axial_element: f64,
    /// Nominal mass (kg).
    pub mass_kg: f64,
    /// Nominal outer diameter of the main surface (m) and the wall there (m).
    pub outer_diameter: f64,
    /// Wall thickness at the main surface (m).
    pub wall: f64,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Volume of every element (errors name the element).
fn element_volumes(mesh: &Mesh) -> anyhow::Result<Vec<f64>> {
    mesh.elements
        .iter()
        .map(|e| {
            let x: Vec<[f64; 3]> = e.nodes.iter().map(|&n| mesh.coords[n]).collect();
            crate::fe::element::element_volume(e.kind, &x).map_err(|err| anyhow::anyhow!("element {}: {err:?}", e.id))
        })
        .collect()
}

/// Main material (largest mass share) and total mass of a mesh.
fn main_material_of(mesh: &Mesh, vol: &[f64]) -> (usize, f64) {
    let mut share = vec![0.0; mesh.materials.len()];
    let mut total = 0.0;
    for (e, v) in mesh.elements.iter().zip(vol) {
        let m = v * mesh.materials[e.material].density;
        share[e.material] += m;
        total += m;
    }
    ((0..share.len()).max_by(|&a, &b| share[a].total_cmp(&share[b])).unwrap_or(0), total)
}

impl PartContext {
    /// Context of a nominal generated part (its mesh is generated once here).
    pub fn new(def: &PartDefinition) -> anyhow::Result<Self> {
        let mesh = generate(def)?;
        let vol = element_volumes(&mesh).map_err(|e| anyhow::anyhow!("part '{}': {e}", def.name))?;
        let axis = [0.0, 0.0, 1.0];
        let (z_min, z_max) = axial_extent(&mesh, axis);
        let axial_element = median_axial_size(&mesh, axis).unwrap_or((z_max - z_min) / 10.0);
        let (best, total) = main_material_of(&mesh, &vol);
        let name = mesh.materials.get(best).map(|m| m.name.to_ascii_lowercase()).unwrap_or_default();
        let main_material = def.materials.iter().position(|m| m.name.to_ascii_lowercase() == name).unwrap_or(0);
        let (outer_diameter, wall) = main_surface(def);
        let m = &def.materials[main_material];
        Ok(PartContext {
            name: def.name.clone(),
            material_name: m.name.clone(),
            youngs_modulus: m.youngs_modulus,
            density: m.density,
            source: PartSource::Generated { def: def.clone(), outer_morph: outer_surface(&mesh, [0.0; 3], axis).morph },
            main_material,
            axis,
            centre: [0.0; 3],
            z_min,
            z_max,
            axial_element,
            mass_kg: total,
            outer_diameter,
            wall,
        })
    }

    /// Context of a user's mesh. Nothing about how it was made is assumed: the axis is the
    /// principal axis of largest extent of the mass distribution (element volumes times
    /// density at the element centroids); the outer surface is the set of boundary faces whose
    /// outward normal points away from the axis (normal . e_r > 0.5), the bore the faces whose
    /// normal points towards it; the outer diameter is the area-weighted median diameter of the
    /// outer surface and the wall the volume over the outer area (exact for a thin tube).
    pub fn from_mesh(mesh: &Mesh, name: &str) -> anyhow::Result<Self> {
        if mesh.elements.is_empty() {
            anyhow::bail!("mesh '{name}' has no elements");
        }
        let vol = element_volumes(mesh).map_err(|e| anyhow::anyhow!("mesh '{name}': {e}"))?;
        let (main_material, total) = main_material_of(mesh, &vol);
        // Mass centre and second moment of the element masses.
        let mut c = [0.0; 3];
        let mut cents = Vec::with_capacity(mesh.elements.len());
        let mut masses = Vec::with_capacity(mesh.elements.len());
        for (e, v) in mesh.elements.iter().zip(&vol) {
            let n = e.nodes.len() as f64;
            let mut x = [0.0; 3];
            for &i in &e.nodes {
                for d in 0..3 {
                    x[d] += mesh.coords[i][d] / n;
                }
            }
            let m = v * mesh.materials[e.material].density;
            for d in 0..3 {
                c[d] += m * x[d] / total;
            }
            cents.push(x);
            masses.push(m);
        }
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        for (x, &m) in cents.iter().zip(&masses) {
            let v = nalgebra::Vector3::new(x[0] - c[0], x[1] - c[1], x[2] - c[2]);
            cov += m * v * v.transpose();
        }
        let eig = nalgebra::SymmetricEigen::new(cov);
        let imax = (0..3).max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b])).unwrap_or(2);
        let col = eig.eigenvectors.column(imax);
        let mut axis = [col[0], col[1], col[2]];
        let nrm = dot(axis, axis).sqrt();
        axis = [axis[0] / nrm, axis[1] / nrm, axis[2] / nrm];
        let dom = (0..3).max_by(|&i, &j| axis[i].abs().total_cmp(&axis[j].abs())).unwrap_or(2);
        if axis[dom] < 0.0 {
            axis = [-axis[0], -axis[1], -axis[2]];
        }
        // Snap an axis that is a coordinate axis up to round-off (reports read better).
        for d in 0..3 {
            if (axis[d].abs() - 1.0).abs() < 1e-9 {
                axis = [0.0; 3];
                axis[d] = 1.0;
            }
        }
        let (z_min, z_max) = axial_extent(mesh, axis);
        let axial_element = median_axial_size(mesh, axis).unwrap_or((z_max - z_min) / 10.0);
        let surf = outer_surface(mesh, c, axis);
        let vol_total: f64 = vol.iter().sum();
        let (outer_diameter, wall) = if surf.outer_area > 0.0 { (surf.outer_diameter, vol_total / surf.outer_area) } else { (0.0, 0.0) };
        let m = &mesh.materials[main_material];
        Ok(PartContext {
            name: name.to_string(),
            material_name: m.name.clone(),
            youngs_modulus: m.youngs_modulus,
            density: m.density,
            source: PartSource::Mesh { mesh: mesh.clone(), outer_morph: surf.morph },
            main_material,
            axis,
            centre: c,
            z_min,
            z_max,
            axial_element,
            mass_kg: total,
            outer_diameter,
            wall,
        })
    }

    /// Position of a point along the part axis (m).
    pub fn axial(&self, x: [f64; 3]) -> f64 {
        dot(x, self.axis)
    }

    /// The point of the axis at axial position `z`.
    pub fn point_on_axis(&self, z: f64) -> [f64; 3] {
        let t = z - dot(self.centre, self.axis);
        [self.centre[0] + t * self.axis[0], self.centre[1] + t * self.axis[1], self.centre[2] + t * self.axis[2]]
    }

    /// Length along the axis.
    pub fn length(&self) -> f64 {
        self.z_max - self.z_min
    }

    /// Width of the local-stiffness-loss band (two axial elements).
    pub fn band_width(&self) -> f64 {
        2.0 * self.axial_element
    }

    /// Parameters of an effect with their priors.
    pub fn params(&self, e: EffectKind) -> Vec<ParamSpec> {
        let l = self.length();
        match e {
            EffectKind::YoungsModulus => vec![ParamSpec { name: "factor", x0: 1.0, lo: 0.7, hi: 1.3, log: true, scale: 1.0 }],
            EffectKind::Density => vec![ParamSpec { name: "factor", x0: 1.0, lo: 0.7, hi: 1.3, log: true, scale: 1.0 }],
            EffectKind::OuterDiameter => {
                // Prior: the outer surface moves by at most half the wall (or 5 % of the diameter).
                let d = (0.5 * self.wall).min(0.05 * self.outer_diameter) * 2.0;
                vec![ParamSpec { name: "outer_diameter_m", x0: self.outer_diameter, lo: self.outer_diameter - d, hi: self.outer_diameter + d, log: false, scale: self.wall }]
            }
            EffectKind::AddedMass => vec![
                ParamSpec { name: "mass_kg", x0: 0.02 * self.mass_kg, lo: 1e-4 * self.mass_kg, hi: 0.3 * self.mass_kg, log: true, scale: 1.0 },
                ParamSpec { name: "z_m", x0: 0.5 * (self.z_min + self.z_max), lo: self.z_min, hi: self.z_max, log: false, scale: l },
            ],
            EffectKind::LocalStiffnessLoss => {
                let w = 0.5 * self.band_width();
                vec![
                    ParamSpec { name: "depth", x0: 0.2, lo: 0.0, hi: 0.9, log: false, scale: 1.0 },
                    ParamSpec { name: "z_centre_m", x0: 0.5 * (self.z_min + self.z_max), lo: self.z_min + w, hi: self.z_max - w, log: false, scale: l },
                ]
            }
        }
    }

    /// The mesh of the part with the effects applied (`values[i]` for `effects[i]`).
    pub fn build(&self, effects: &[EffectKind], values: &[Vec<f64>]) -> anyhow::Result<Mesh> {
        let mut mesh = match &self.source {
            PartSource::Generated { def: def0, outer_morph } => {
                let mut def = def0.clone();
                let mut dr = None;
                for (e, v) in effects.iter().zip(values) {
                    match e {
                        EffectKind::YoungsModulus => def.materials[self.main_material].youngs_modulus *= v[0],
                        EffectKind::Density => def.materials[self.main_material].density *= v[0],
                        // A stepped shaft moves every segment's outer surface: the morph of the
                        // nominal mesh does exactly that, with the nominal element layout (its
                        // radial counts come from the element size and would jump). A tube keeps
                        // its radial count when regenerated; a core bit moves only its tube.
                        EffectKind::OuterDiameter if matches!(def.geometry, PartGeometry::SteppedShaft(_)) => dr = Some(0.5 * (v[0] - self.outer_diameter)),
                        EffectKind::OuterDiameter => def = move_outer_surface(&def, 0.5 * (v[0] - self.outer_diameter))?,
                        _ => {}
                    }
                }
                let mut mesh = generate(&def)?;
                if let Some(dr) = dr {
                    if mesh.coords.len() != outer_morph.len() {
                        anyhow::bail!("part '{}': the regenerated mesh has {} nodes, the nominal {}", self.name, mesh.coords.len(), outer_morph.len());
                    }
                    for (x, u) in mesh.coords.iter_mut().zip(outer_morph) {
                        for d in 0..3 {
                            x[d] += dr * u[d];
                        }
                    }
                }
                mesh
            }
            PartSource::Mesh { mesh: m0, outer_morph } => {
                let mut mesh = m0.clone();
                for (e, v) in effects.iter().zip(values) {
                    match e {
                        EffectKind::YoungsModulus => mesh.materials[self.main_material].youngs_modulus *= v[0],
                        EffectKind::Density => mesh.materials[self.main_material].density *= v[0],
                        EffectKind::OuterDiameter => {
                            if self.outer_diameter <= 0.0 {
                                anyhow::bail!("part '{}': no outer cylindrical surface found (no boundary face faces away from the axis)", self.name);
                            }
                            let dr = 0.5 * (v[0] - self.outer_diameter);
                            for (x, u) in mesh.coords.iter_mut().zip(outer_morph) {
                                for d in 0..3 {
                                    x[d] += dr * u[d];
                                }
                            }
                        }
                        _ => {}
                    }
                }
                mesh
            }
        };
        for (e, v) in effects.iter().zip(values) {
            match e {
                EffectKind::LocalStiffnessLoss => {
                    let w = 0.5 * self.band_width();
                    let (depth, zc) = (v[0], v[1]);
                    modify_band(&mut mesh, self.axis, zc - w, zc + w, |m, f| m.youngs_modulus *= 1.0 - depth * f);
                }
                EffectKind::AddedMass => add_ring_mass(&mut mesh, self.axis, v[1], self.axial_element, v[0])?,
                _ => {}
            }
        }
        Ok(mesh)
    }
}

/// Extent of the mesh along `axis`.
fn axial_extent(mesh: &Mesh, axis: [f64; 3]) -> (f64, f64) {
    mesh.coords.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(dot(x, axis)), b.max(dot(x, axis))))
}

/// Median axial extent of the elements.
fn median_axial_size(mesh: &Mesh, axis: [f64; 3]) -> Option<f64> {
    let mut ext: Vec<f64> = mesh.elements.iter().map(|e| axial_range(mesh, axis, e)).map(|(a, b)| b - a).filter(|d| *d > 0.0).collect();
    ext.sort_by(f64::total_cmp);
    ext.get(ext.len() / 2).copied()
}

/// The outer surface of a mesh and how to move it.
struct OuterSurface {
    /// Area-weighted median diameter of the outer faces (m).
    outer_diameter: f64,
    /// Area of the outer faces (m^2).
    outer_area: f64,
    /// Per node: displacement per metre of outward motion of the outer surface.
    morph: Vec<[f64; 3]>,
}

/// Find the outer (normal away from the axis) and bore (normal towards it) boundary faces and
/// build the morph that moves the outer surface radially: outer-surface nodes move fully, bore
/// nodes stay, corner nodes in between by a discrete harmonic interpolation over the element
/// edges (so the wall is stretched evenly and elements stay valid), mid-side nodes by the mean
/// of their edge's corners (a mid-side node on an arc stays on the moved arc). Without a bore
/// (a solid part) the nodes nearest the axis stay.
fn outer_surface(mesh: &Mesh, centre: [f64; 3], axis: [f64; 3]) -> OuterSurface {
    use crate::mesh::faces::{face_corners, face_nodes};
    let nn = mesh.coords.len();
    let radial = |x: [f64; 3]| -> ([f64; 3], f64) {
        let d = [x[0] - centre[0], x[1] - centre[1], x[2] - centre[2]];
        let t = dot(d, axis);
        let r = [d[0] - t * axis[0], d[1] - t * axis[1], d[2] - t * axis[2]];
        let rn = dot(r, r).sqrt();
        if rn > 0.0 { ([r[0] / rn, r[1] / rn, r[2] / rn], rn) } else { ([0.0; 3], 0.0) }
    };
    // Boundary faces: corner sets that occur once.
    let mut count: std::collections::HashMap<Vec<usize>, (usize, usize, usize)> = Default::default();
    for (ei, e) in mesh.elements.iter().enumerate() {
        for (fi, c) in face_corners(e.kind).iter().enumerate() {
            let mut key: Vec<usize> = c.iter().map(|&i| e.nodes[i]).collect();
            key.sort_unstable();
            count.entry(key).and_modify(|x| x.0 += 1).or_insert((1, ei, fi));
        }
    }
    let mut fixed: Vec<Option<f64>> = vec![None; nn];
    let mut outer: Vec<(f64, f64)> = Vec::new(); // (radius, area)
    let mut bore = false;
    let mut inner_nodes = Vec::new();
    for (_, &(c, ei, fi)) in count.iter() {
        if c != 1 {
            continue;
        }
        let e = &mesh.elements[ei];
        let fc = face_corners(e.kind)[fi];
        let p: Vec<[f64; 3]> = fc.iter().map(|&i| mesh.coords[e.nodes[i]]).collect();
        let k = p.len() as f64;
        let fcen = [p.iter().map(|x| x[0]).sum::<f64>() / k, p.iter().map(|x| x[1]).sum::<f64>() / k, p.iter().map(|x| x[2]).sum::<f64>() / k];
        // Area vector of the corner polygon (fan from the first corner).
        let mut av = [0.0; 3];
        for j in 1..p.len() - 1 {
            let a = [p[j][0] - p[0][0], p[j][1] - p[0][1], p[j][2] - p[0][2]];
            let b = [p[j + 1][0] - p[0][0], p[j + 1][1] - p[0][1], p[j + 1][2] - p[0][2]];
            av[0] += 0.5 * (a[1] * b[2] - a[2] * b[1]);
            av[1] += 0.5 * (a[2] * b[0] - a[0] * b[2]);
            av[2] += 0.5 * (a[0] * b[1] - a[1] * b[0]);
        }
        let area = dot(av, av).sqrt();
        if area <= 0.0 {
            continue;
        }
        // Outward: away from the element centroid.
        let ne = e.nodes.len() as f64;
        let ecen = [0, 1, 2].map(|d| e.nodes.iter().map(|&i| mesh.coords[i][d]).sum::<f64>() / ne);
        let out = [fcen[0] - ecen[0], fcen[1] - ecen[1], fcen[2] - ecen[2]];
        let s = if dot(av, out) < 0.0 { -1.0 } else { 1.0 };
        let n = [s * av[0] / area, s * av[1] / area, s * av[2] / area];
        let (er, r) = radial(fcen);
        let cosr = dot(n, er);
        let all: Vec<usize> = face_nodes(e.kind)[fi].iter().map(|&i| e.nodes[i]).collect();
        if cosr > 0.5 {
            let rm = p.iter().map(|&x| radial(x).1).sum::<f64>() / k;
            outer.push((if r > 0.0 { rm } else { 0.0 }, area));
            for &i in &all {
                fixed[i] = Some(1.0);
            }
        } else if cosr < -0.5 {
            bore = true;
            inner_nodes.extend(all);
        }
    }
    for i in inner_nodes {
        if fixed[i].is_none() {
            fixed[i] = Some(0.0);
        }
    }
    let used = mesh.used_nodes();
    if !bore {
        // A solid part: the nodes nearest the axis stay (within 5 % of the largest radius).
        let rs: Vec<f64> = (0..nn).map(|i| radial(mesh.coords[i]).1).collect();
        let rmax = rs.iter().copied().fold(0.0, f64::max);
        let rmin = (0..nn).filter(|&i| used[i]).map(|i| rs[i]).fold(f64::INFINITY, f64::min);
        for i in 0..nn {
            if used[i] && fixed[i].is_none() && rs[i] <= rmin + 0.05 * rmax {
                fixed[i] = Some(0.0);
            }
        }
    }
    // Corner-node graph from the element edges.
    let mut corner = vec![false; nn];
    let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); nn];
    let mut mids: Vec<(usize, usize, usize)> = Vec::new();
    for e in &mesh.elements {
        let (nc, ed): (usize, &[[usize; 2]]) = match e.kind {
            crate::mesh::ElementType::C3D4 => (4, &[[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]]),
            crate::mesh::ElementType::C3D10 => (4, &[[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]]),
            crate::mesh::ElementType::C3D6 | crate::mesh::ElementType::C3D15 => (6, &[[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3], [0, 3], [1, 4], [2, 5]]),
            _ => (8, &[[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]]),
        };
        for &i in &e.nodes[..nc] {
            corner[i] = true;
        }
        for (k, &[a, b]) in ed.iter().enumerate() {
            let (a, b) = (e.nodes[a], e.nodes[b]);
            nbr[a].push(b);
            nbr[b].push(a);
            if e.nodes.len() > nc {
                mids.push((e.nodes[nc + k], a, b));
            }
        }
    }
    for l in &mut nbr {
        l.sort_unstable();
        l.dedup();
    }
    // Gauss-Seidel on the free corner nodes (the wall is a few elements thick: fast).
    let mut w: Vec<f64> = (0..nn).map(|i| fixed[i].unwrap_or(0.5)).collect();
    for _ in 0..5000 {
        let mut change = 0.0f64;
        for i in 0..nn {
            if !corner[i] || fixed[i].is_some() || nbr[i].is_empty() {
                continue;
            }
            let v = nbr[i].iter().map(|&j| w[j]).sum::<f64>() / nbr[i].len() as f64;
            change = change.max((v - w[i]).abs());
            w[i] = v;
        }
        if change < 1e-10 {
            break;
        }
    }
    for &(m, a, b) in &mids {
        if fixed[m].is_none() {
            w[m] = 0.5 * (w[a] + w[b]);
        }
    }
    let morph = (0..nn)
        .map(|i| {
            if !used[i] {
                return [0.0; 3];
            }
            let (er, _) = radial(mesh.coords[i]);
            [w[i] * er[0], w[i] * er[1], w[i] * er[2]]
        })
        .collect();
    // Area-weighted median radius of the outer faces.
    outer.sort_by(|a, b| a.0.total_cmp(&b.0));
    let area: f64 = outer.iter().map(|x| x.1).sum();
    let mut acc = 0.0;
    let mut rmed = 0.0;
    for &(r, a) in &outer {
        acc += a;
        rmed = r;
        if acc >= 0.5 * area {
            break;
        }
    }
    OuterSurface { outer_diameter: 2.0 * rmed, outer_area: area, morph }
}

/// Axial extent of an element.
fn axial_range(mesh: &Mesh, axis: [f64; 3], e: &crate::mesh::Element) -> (f64, f64) {
    e.nodes.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &n| (a.min(dot(mesh.coords[n], axis)), b.max(dot(mesh.coords[n], axis))))
}

/// Fraction of the element's axial extent inside [a, b].
fn overlap(mesh: &Mesh, axis: [f64; 3], e: &crate::mesh::Element, a: f64, b: f64) -> f64 {
    let (z0, z1) = axial_range(mesh, axis, e);
    if z1 <= z0 {
        return 0.0;
    }
    ((z1.min(b) - z0.max(a)).max(0.0)) / (z1 - z0)
}

/// Give each element overlapping [a, b] its own material, changed by `f(material, fraction)`.
fn modify_band(mesh: &mut Mesh, axis: [f64; 3], a: f64, b: f64, f: impl Fn(&mut crate::mesh::Material, f64)) {
    for i in 0..mesh.elements.len() {
        let frac = overlap(mesh, axis, &mesh.elements[i], a, b);
        if frac > 0.0 {
            let mut m = mesh.materials[mesh.elements[i].material].clone();
            f(&mut m, frac);
            m.name = format!("{}_DIAG{}", m.name, i);
            mesh.materials.push(m);
            mesh.elements[i].material = mesh.materials.len() - 1;
        }
    }
}

/// A ring mass `mass` (kg) centred at axial position `z`, spread over one element length `h`:
/// the density of the elements in the band is raised in proportion to their overlap so that
/// the added mass is exactly `mass`.
fn add_ring_mass(mesh: &mut Mesh, axis: [f64; 3], z: f64, h: f64, mass: f64) -> anyhow::Result<()> {
    let (a, b) = (z - 0.5 * h, z + 0.5 * h);
    let mut band_mass = 0.0;
    for e in &mesh.elements {
        let frac = overlap(mesh, axis, e, a, b);
        if frac > 0.0 {
            let x: Vec<[f64; 3]> = e.nodes.iter().map(|&n| mesh.coords[n]).collect();
            let v = crate::fe::element::element_volume(e.kind, &x).map_err(|err| anyhow::anyhow!("element {}: {err:?}", e.id))?;
            band_mass += frac * v * mesh.materials[e.material].density;
        }
    }
    if band_mass <= 0.0 {
        anyhow::bail!("added mass at z = {z} m: no element there");
    }
    let alpha = mass / band_mass;
    modify_band(mesh, axis, a, b, |m, f| m.density *= 1.0 + alpha * f);
    Ok(())
}

/// Outer diameter and wall of the main cylindrical surface of a generated part.
fn main_surface(def: &PartDefinition) -> (f64, f64) {
    match &def.geometry {
        PartGeometry::Tube(t) => (t.outer_diameter, t.wall),
        PartGeometry::CoreBit(c) => (c.tube.outer_diameter, 0.5 * (c.tube.outer_diameter - c.tube.inner())),
        PartGeometry::SteppedShaft(s) => {
            let seg = s.segment.iter().max_by(|a, b| a.length.total_cmp(&b.length));
            seg.map(|g| (g.outer_diameter, 0.5 * (g.outer_diameter - g.inner_diameter))).unwrap_or((0.0, 0.0))
        }
        PartGeometry::Sleeve(s) => (s.outer_diameter, 0.5 * (s.outer_diameter - s.bore_diameter)),
        PartGeometry::ChuckInner(_) | PartGeometry::ChuckOuter(_) => (0.0, 0.0),
    }
}

/// The part with its outer surface moved outwards by `dr` (m), bore unchanged.
fn move_outer_surface(def: &PartDefinition, dr: f64) -> anyhow::Result<PartDefinition> {
    let mut d = def.clone();
    match &mut d.geometry {
        PartGeometry::Tube(t) => {
            t.outer_diameter += 2.0 * dr;
            t.wall += dr;
        }
        PartGeometry::CoreBit(c) => {
            c.tube.outer_diameter += 2.0 * dr;
            if let Some(w) = c.tube.wall.as_mut() {
                *w += dr;
            }
        }
        PartGeometry::SteppedShaft(s) => {
            for g in &mut s.segment {
                g.outer_diameter += 2.0 * dr;
            }
        }
        PartGeometry::Sleeve(s) => s.outer_diameter += 2.0 * dr,
        PartGeometry::ChuckInner(_) | PartGeometry::ChuckOuter(_) => {
            anyhow::bail!("part '{}': the outer_diameter effect is not defined for chuck rings", def.name)
        }
    }
    Ok(d)
}
