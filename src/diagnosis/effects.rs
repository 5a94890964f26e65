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
        let mut out = Vec::new();
        for n in names.split(',').filter(|s| !s.trim().is_empty()) {
            let e = Self::parse(n)?;
            if !out.contains(&e) {
                out.push(e);
            }
        }
        if out.is_empty() {
            return Err(InputError::Entity(format!("--effects '{names}': no effect named")));
        }
        Ok(out)
    }

    /// Whether the effect has a position along the part axis.
    pub fn is_local(self) -> bool {
        matches!(self, EffectKind::AddedMass | EffectKind::LocalStiffnessLoss)
    }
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

/// What the effects need to know about the nominal part.
#[derive(Debug, Clone)]
pub struct PartContext {
    /// Nominal definition.
    pub def: PartDefinition,
    /// Index of the main material (largest mass share) in `def.materials`.
    pub main_material: usize,
    /// Axial extent of the part (m).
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

impl PartContext {
    /// Context of a nominal part (its mesh is generated once here).
    pub fn new(def: &PartDefinition) -> anyhow::Result<Self> {
        let mesh = generate(def)?;
        let (lo, hi) = mesh.bounding_box();
        let mut ext: Vec<f64> = mesh.elements.iter().map(|e| axial_range(&mesh, e).1 - axial_range(&mesh, e).0).filter(|d| *d > 0.0).collect();
        ext.sort_by(f64::total_cmp);
        let axial_element = ext.get(ext.len() / 2).copied().unwrap_or((hi[2] - lo[2]) / 10.0);
        let mut share = vec![0.0; mesh.materials.len()];
        let mut total = 0.0;
        for e in &mesh.elements {
            let x: Vec<[f64; 3]> = e.nodes.iter().map(|&n| mesh.coords[n]).collect();
            let v = crate::fe::element::element_volume(e.kind, &x).map_err(|err| anyhow::anyhow!("part '{}': element {}: {err:?}", def.name, e.id))?;
            let m = v * mesh.materials[e.material].density;
            share[e.material] += m;
            total += m;
        }
        let best = (0..share.len()).max_by(|&a, &b| share[a].total_cmp(&share[b])).unwrap_or(0);
        let name = mesh.materials.get(best).map(|m| m.name.to_ascii_lowercase()).unwrap_or_default();
        let main_material = def.materials.iter().position(|m| m.name.to_ascii_lowercase() == name).unwrap_or(0);
        let (outer_diameter, wall) = main_surface(def);
        Ok(PartContext { def: def.clone(), main_material, z_min: lo[2], z_max: hi[2], axial_element, mass_kg: total, outer_diameter, wall })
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
        let mut def = self.def.clone();
        for (e, v) in effects.iter().zip(values) {
            match e {
                EffectKind::YoungsModulus => def.materials[self.main_material].youngs_modulus *= v[0],
                EffectKind::Density => def.materials[self.main_material].density *= v[0],
                EffectKind::OuterDiameter => def = move_outer_surface(&def, 0.5 * (v[0] - self.outer_diameter))?,
                _ => {}
            }
        }
        let mut mesh = generate(&def)?;
        for (e, v) in effects.iter().zip(values) {
            match e {
                EffectKind::LocalStiffnessLoss => {
                    let w = 0.5 * self.band_width();
                    let (depth, zc) = (v[0], v[1]);
                    modify_band(&mut mesh, zc - w, zc + w, |m, f| m.youngs_modulus *= 1.0 - depth * f);
                }
                EffectKind::AddedMass => add_ring_mass(&mut mesh, v[1], self.axial_element, v[0])?,
                _ => {}
            }
        }
        Ok(mesh)
    }
}

/// Axial extent of an element.
fn axial_range(mesh: &Mesh, e: &crate::mesh::Element) -> (f64, f64) {
    e.nodes.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &n| (a.min(mesh.coords[n][2]), b.max(mesh.coords[n][2])))
}

/// Fraction of the element's axial extent inside [a, b].
fn overlap(mesh: &Mesh, e: &crate::mesh::Element, a: f64, b: f64) -> f64 {
    let (z0, z1) = axial_range(mesh, e);
    if z1 <= z0 {
        return 0.0;
    }
    ((z1.min(b) - z0.max(a)).max(0.0)) / (z1 - z0)
}

/// Give each element overlapping [a, b] its own material, changed by `f(material, fraction)`.
fn modify_band(mesh: &mut Mesh, a: f64, b: f64, f: impl Fn(&mut crate::mesh::Material, f64)) {
    for i in 0..mesh.elements.len() {
        let frac = overlap(mesh, &mesh.elements[i], a, b);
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
fn add_ring_mass(mesh: &mut Mesh, z: f64, h: f64, mass: f64) -> anyhow::Result<()> {
    let (a, b) = (z - 0.5 * h, z + 0.5 * h);
    let mut band_mass = 0.0;
    for e in &mesh.elements {
        let frac = overlap(mesh, e, a, b);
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
    modify_band(mesh, a, b, |m, f| m.density *= 1.0 + alpha * f);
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
