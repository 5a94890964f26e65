//! TOML part definitions (SI units): data types, parsing and validation.

use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// An isotropic material as written in `[[material]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Name referenced by the part's `material` fields.
    pub name: String,
    /// Young's modulus in Pa.
    pub youngs_modulus: f64,
    /// Poisson's ratio.
    pub poisson_ratio: f64,
    /// Density in kg/m^3.
    pub density: f64,
}

/// Which cylindrical surface a seat lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeatSurface {
    /// The outer surface.
    Outer,
    /// The inner surface (bore).
    #[serde(alias = "bore")]
    Inner,
}

/// A named seat: the part of a surface within an axial range, as node set and surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeatSpec {
    /// Set name (upper-cased in the mesh).
    pub name: String,
    /// "outer" or "inner" (alias "bore").
    pub surface: SeatSurface,
    /// Axial range [z0, z1] in m.
    pub z: [f64; 2],
}

/// Adds the common `[part]` fields (kind, name, units, refinement) to a kind struct.
macro_rules! part_struct {
    ($(#[$m:meta])* pub struct $n:ident { $($body:tt)* }) => {
        $(#[$m])*
        pub struct $n {
            /// Part kind as written (checked by the parser).
            pub kind: String,
            /// Part name.
            pub name: String,
            /// Units; only "SI".
            #[serde(default = "si")]
            pub units: String,
            /// Refinement factor given in `[part]`.
            #[serde(default)]
            pub refinement: Option<usize>,
            $($body)*
        }
        impl Common for $n {
            fn common(&self) -> (&str, &str, Option<usize>) {
                (&self.name, &self.units, self.refinement)
            }
        }
    };
}

/// Access to the common `[part]` fields.
trait Common {
    fn common(&self) -> (&str, &str, Option<usize>);
}

fn si() -> String {
    "SI".into()
}

part_struct! {
/// `kind = "tube"`: a plain circular tube along z from z = 0 to z = length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TubeSpec {
    /// Outer diameter (m).
    pub outer_diameter: f64,
    /// Wall thickness (m).
    pub wall: f64,
    /// Length (m).
    pub length: f64,
    /// Material name.
    pub material: String,
    /// Elements through the wall.
    #[serde(default = "d_two")]
    pub n_radial: usize,
    /// Elements around.
    #[serde(default = "d_24")]
    pub n_circumferential: usize,
    /// Elements along the length (distributed over seat intervals, at least 1 each).
    #[serde(default = "d_20")]
    pub n_axial: usize,
    /// Seats (axial ranges on the outer or inner surface).
    #[serde(default)]
    pub seat: Vec<SeatSpec>,
}
}

/// One segment of a stepped shaft.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    /// Element set name (default SEGMENT_n).
    #[serde(default)]
    pub name: Option<String>,
    /// Outer diameter (m).
    pub outer_diameter: f64,
    /// Inner diameter (m); 0 = solid (wedges on the axis).
    #[serde(default)]
    pub inner_diameter: f64,
    /// Length (m).
    pub length: f64,
    /// Material name.
    pub material: String,
}

part_struct! {
/// `kind = "stepped_shaft"`: segments stacked along z from z = 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShaftSpec {
    /// Segments from z = 0 upwards.
    pub segment: Vec<SegmentSpec>,
    /// Elements around.
    #[serde(default = "d_16")]
    pub n_circumferential: usize,
    /// Target radial element size (m).
    #[serde(default = "d_rad_size")]
    pub radial_element_size: f64,
    /// Target axial element size (m).
    #[serde(default = "d_ax_size")]
    pub axial_element_size: f64,
    /// Seats.
    #[serde(default)]
    pub seat: Vec<SeatSpec>,
}
}

part_struct! {
/// `kind = "sleeve"`: outer cylinder on the z axis with an offset, inclined bore.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SleeveSpec {
    /// Outer diameter (m).
    pub outer_diameter: f64,
    /// Length (m), z from 0 to length.
    pub length: f64,
    /// Bore diameter (m).
    pub bore_diameter: f64,
    /// Bore axis offset e in +x at mid-length (m).
    #[serde(default)]
    pub eccentricity: f64,
    /// Bore axis inclination phi in the x-z plane (rad).
    #[serde(default)]
    pub inclination: f64,
    /// Material name.
    pub material: String,
    /// Elements through the wall.
    #[serde(default = "d_three")]
    pub n_radial: usize,
    /// Elements around.
    #[serde(default = "d_24")]
    pub n_circumferential: usize,
    /// Target axial element size (m).
    #[serde(default = "d_ax_size")]
    pub axial_element_size: f64,
    /// Seats (outer: bearing and belt seats; inner/bore: shaft bearing seats).
    #[serde(default)]
    pub seat: Vec<SeatSpec>,
}
}

/// A ring section of the core bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RingSpec {
    /// Outer diameter (m).
    pub outer_diameter: f64,
    /// Inner diameter (m); for the tube give `wall` instead.
    #[serde(default)]
    pub inner_diameter: Option<f64>,
    /// Wall thickness (m), alternative to inner_diameter.
    #[serde(default)]
    pub wall: Option<f64>,
    /// Axial length (m).
    pub length: f64,
    /// Material name.
    pub material: String,
}

impl RingSpec {
    /// Inner diameter from `inner_diameter` or `outer_diameter - 2 wall`.
    pub fn inner(&self) -> f64 {
        match (self.inner_diameter, self.wall) {
            (Some(d), _) => d,
            (None, Some(w)) => self.outer_diameter - 2.0 * w,
            (None, None) => f64::NAN,
        }
    }
}

/// The cast connecting end of a core bit (chuck side, z = 0 is its free end).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConnectingEndSpec {
    /// Outer diameter of the spigot (m).
    pub outer_diameter: f64,
    /// Bore diameter (m).
    pub inner_diameter: f64,
    /// Spigot length (m).
    pub length: f64,
    /// Axial thickness of the end plate joining spigot and tube (m); 0 if they overlap radially.
    #[serde(default)]
    pub flange_thickness: f64,
    /// Axial range of the seat in the chuck bore (m); default the whole spigot.
    #[serde(default)]
    pub seat_z: Option<[f64; 2]>,
    /// Material name (pins too).
    pub material: String,
}

/// Radial pins of the connecting end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinSpec {
    /// Number of pins, equally spaced (first at theta = 0).
    #[serde(default = "d_three")]
    pub count: usize,
    /// Width across the flat flanks (m).
    pub width: f64,
    /// Radial height above the spigot surface (m).
    pub height: f64,
    /// Axial length (m).
    pub length: f64,
    /// Axial position of the pin centre (m).
    pub z_center: f64,
    /// Element layers over the height.
    #[serde(default = "d_two")]
    pub height_layers: usize,
    /// Elements across the width.
    #[serde(default = "d_two")]
    pub width_elements: usize,
}

/// Axial slots cut into the crown from the tip, equally spaced, each one lattice column wide
/// (the column whose centre is nearest to the slot's angle, first slot half a pitch off
/// theta = 0 so that the tip sensor stays on a segment).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrownSlotSpec {
    /// Number of slots (= segments).
    pub count: usize,
    /// Axial depth from the tip (m), at most the crown length.
    pub depth: f64,
}

part_struct! {
/// `kind = "core_bit"`: connecting end (z = 0), tube, crown (tip at max z).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoreBitSpec {
    /// Drill tube (give `wall`).
    pub tube: RingSpec,
    /// Crown ring at the tip.
    pub crown: RingSpec,
    /// Cast connecting end.
    pub connecting_end: ConnectingEndSpec,
    /// Pins on the connecting end.
    pub pins: PinSpec,
    /// Slots between the diamond segments of the crown (none if absent): a real crown is a
    /// row of brazed segments, so its tip carries mass without hoop continuity.
    #[serde(default)]
    pub crown_slots: Option<CrownSlotSpec>,
    /// Elements around (adjusted to fit the pins).
    #[serde(default = "d_36")]
    pub n_circumferential: usize,
    /// Minimum elements through the tube wall.
    #[serde(default = "d_one")]
    pub tube_wall_layers: usize,
    /// Target radial element size (m).
    #[serde(default = "d_cb_rad")]
    pub radial_element_size: f64,
    /// Target axial element size (m).
    #[serde(default = "d_cb_ax")]
    pub axial_element_size: f64,
}
}

/// Sockets of the inner chuck.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SocketSpec {
    /// Number of sockets, equally spaced (first at theta = 0).
    #[serde(default = "d_three")]
    pub count: usize,
    /// Width between the flat flanks (m).
    pub width: f64,
    /// Axial depth from the front face z = 0 (m).
    pub depth: f64,
    /// Chamfer size at the mouth (m), 0 = none; the first axial element row has this length.
    #[serde(default)]
    pub chamfer: f64,
    /// Elements across the socket width (in the closed part behind the socket).
    #[serde(default = "d_two")]
    pub width_elements: usize,
}

part_struct! {
/// `kind = "chuck_inner"`: front ring with sockets (front face z = 0), bottom plate, rear hub.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChuckInnerSpec {
    /// Outer diameter of the bit's connecting end (m).
    pub connecting_end_diameter: f64,
    /// Radial clearance between bore and connecting end (m).
    pub clearance: f64,
    /// Outer diameter of the ring (m).
    pub outer_diameter: f64,
    /// Length of the front ring (m).
    pub front_length: f64,
    /// Axial thickness of the bottom plate (m).
    pub bottom_thickness: f64,
    /// Hub outer diameter (m).
    pub hub_outer_diameter: f64,
    /// Hub length behind the bottom plate (m).
    pub hub_length: f64,
    /// Threaded bore diameter of hub and plate (m).
    pub thread_diameter: f64,
    /// Sockets.
    pub sockets: SocketSpec,
    /// Material name.
    pub material: String,
    /// Elements around (adjusted to fit the sockets).
    #[serde(default = "d_36")]
    pub n_circumferential: usize,
    /// Target radial element size (m).
    #[serde(default = "d_rad_size")]
    pub radial_element_size: f64,
    /// Target axial element size (m).
    #[serde(default = "d_ax_size")]
    pub axial_element_size: f64,
}
}

part_struct! {
/// `kind = "chuck_outer"`: ring (rear face z = 0 = spring seat) with axial clips to the front.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChuckOuterSpec {
    /// Inner diameter (m).
    pub inner_diameter: f64,
    /// Outer diameter (m).
    pub outer_diameter: f64,
    /// Ring length (m).
    pub ring_length: f64,
    /// Number of clips, equally spaced (first at theta = 0).
    #[serde(default = "d_three")]
    pub clip_count: usize,
    /// Clip length beyond the ring (m).
    pub clip_length: f64,
    /// Clip width (arc length at the mean radius, m).
    pub clip_width: f64,
    /// Elements across a clip.
    #[serde(default = "d_two")]
    pub clip_width_elements: usize,
    /// Material name.
    pub material: String,
    /// Elements around (adjusted to fit the clips).
    #[serde(default = "d_36")]
    pub n_circumferential: usize,
    /// Elements through the wall.
    #[serde(default = "d_two")]
    pub n_radial: usize,
    /// Target axial element size (m).
    #[serde(default = "d_ax_size")]
    pub axial_element_size: f64,
}
}

fn d_one() -> usize {
    1
}
fn d_two() -> usize {
    2
}
fn d_three() -> usize {
    3
}
fn d_16() -> usize {
    16
}
fn d_20() -> usize {
    20
}
fn d_24() -> usize {
    24
}
fn d_36() -> usize {
    36
}
fn d_rad_size() -> f64 {
    0.003
}
fn d_ax_size() -> f64 {
    0.006
}
fn d_cb_rad() -> f64 {
    0.003
}
fn d_cb_ax() -> f64 {
    0.018
}

/// Kind-specific geometry of a part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PartGeometry {
    /// A tube.
    Tube(TubeSpec),
    /// A stepped (hollow or solid) shaft.
    SteppedShaft(ShaftSpec),
    /// An eccentric sleeve.
    Sleeve(SleeveSpec),
    /// A core bit.
    CoreBit(CoreBitSpec),
    /// The inner chuck ring.
    ChuckInner(ChuckInnerSpec),
    /// The outer chuck ring.
    ChuckOuter(ChuckOuterSpec),
}

/// A complete part definition, as read from TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartDefinition {
    /// Part name.
    pub name: String,
    /// Integer factor on all element counts (1 = as specified).
    pub refinement: usize,
    /// Materials.
    pub materials: Vec<MaterialSpec>,
    /// Geometry.
    pub geometry: PartGeometry,
    /// File it was read from, for messages.
    pub source: Option<PathBuf>,
    /// Interfaces declared with the part (`[[interface]]`), for its reduction.
    #[serde(default)]
    pub interfaces: Vec<crate::reduction::recipe::InterfaceSpec>,
    /// Reduction settings declared with the part (`[reduction]`).
    #[serde(default)]
    pub reduction: Option<crate::reduction::recipe::ReductionSpec>,
}

/// Top-level file layout, generic over the kind-specific `[part]` table.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PartFile<P> {
    part: P,
    #[serde(default)]
    material: Vec<MaterialSpec>,
    #[serde(default)]
    refinement: Option<usize>,
    #[serde(default)]
    interface: Vec<crate::reduction::recipe::InterfaceSpec>,
    #[serde(default)]
    reduction: Option<crate::reduction::recipe::ReductionSpec>,
}

#[derive(Deserialize)]
struct KindOnly {
    part: KindTable,
}
#[derive(Deserialize)]
struct KindTable {
    kind: String,
}

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes().iter().take(offset).filter(|&&b| b == b'\n').count() + 1
}

fn toml_err(path: &Path, text: &str, e: toml::de::Error) -> InputError {
    match e.span() {
        Some(s) => InputError::at_line(path, line_of(text, s.start), e.message().trim().to_string()),
        None => InputError::in_file(path, e.message().trim().to_string()),
    }
}

fn parse_as<P: for<'de> Deserialize<'de> + Common>(
    text: &str,
    path: &Path,
    wrap: fn(P) -> PartGeometry,
) -> Result<PartDefinition, InputError> {
    let f: PartFile<P> = toml::from_str(text).map_err(|e| toml_err(path, text, e))?;
    let (name, units, part_refinement) = f.part.common();
    let name = name.to_string();
    if !units.eq_ignore_ascii_case("SI") {
        return Err(InputError::in_file(
            path,
            format!("part '{name}': units '{units}' unsupported, only \"SI\""),
        ));
    }
    let refinement = match (f.refinement, part_refinement) {
        (Some(_), Some(_)) => {
            return Err(InputError::in_file(
                path,
                format!("part '{name}': refinement given both at top level and in [part]"),
            ));
        }
        (a, b) => a.or(b).unwrap_or(1),
    };
    Ok(PartDefinition {
        name,
        refinement,
        materials: f.material,
        geometry: wrap(f.part),
        source: Some(path.to_path_buf()),
        interfaces: f.interface,
        reduction: f.reduction,
    })
}

/// Parse part TOML text; `path` is used in messages only.
pub fn parse_part_toml(text: &str, path: &Path) -> Result<PartDefinition, InputError> {
    let k: KindOnly = toml::from_str(text).map_err(|e| toml_err(path, text, e))?;
    let def = match k.part.kind.as_str() {
        "tube" => parse_as(text, path, PartGeometry::Tube)?,
        "stepped_shaft" => parse_as(text, path, PartGeometry::SteppedShaft)?,
        "sleeve" => parse_as(text, path, PartGeometry::Sleeve)?,
        "core_bit" => parse_as(text, path, PartGeometry::CoreBit)?,
        "chuck_inner" => parse_as(text, path, PartGeometry::ChuckInner)?,
        "chuck_outer" => parse_as(text, path, PartGeometry::ChuckOuter)?,
        other => {
            let line = text.find("kind").map(|o| line_of(text, o)).unwrap_or(1);
            return Err(InputError::at_line(
                path,
                line,
                format!(
                    "unknown part kind '{other}' (tube, stepped_shaft, sleeve, core_bit, chuck_inner, chuck_outer)"
                ),
            ));
        }
    };
    validate_located(&def).map_err(|(m, field)| match field.and_then(|f| field_line(text, &f)) {
        Some(line) => InputError::at_line(path, line, m),
        None => InputError::in_file(path, m),
    })?;
    Ok(def)
}

/// Read and validate a part definition file.
pub fn read_part_toml(path: &Path) -> Result<PartDefinition, InputError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| InputError::in_file(path, format!("cannot read part file: {e}")))?;
    parse_part_toml(&text, path)
}

/// Field check helper: collects the first failure as "part 'name': field value must be ...".
pub(crate) struct Checker<'a> {
    part: &'a str,
    pub err: Option<String>,
    /// Field path of the first failure ("wall", "tube.wall", "segment[2].length").
    pub field: Option<String>,
}

impl<'a> Checker<'a> {
    pub fn new(part: &'a str) -> Self {
        Checker { part, err: None, field: None }
    }
    pub fn fail(&mut self, msg: String) {
        if self.err.is_none() {
            self.err = Some(format!("part '{}': {msg}", self.part));
        }
    }
    fn at(&mut self, field: &str) {
        if self.err.is_none() {
            self.field = Some(field.to_string());
        }
    }
    pub fn pos(&mut self, field: &str, v: f64) {
        if !(v.is_finite() && v > 0.0) {
            self.at(field);
            self.fail(format!("{field} {v} must be > 0"));
        }
    }
    pub fn nonneg(&mut self, field: &str, v: f64) {
        if !(v.is_finite() && v >= 0.0) {
            self.at(field);
            self.fail(format!("{field} {v} must be >= 0"));
        }
    }
    pub fn count(&mut self, field: &str, v: usize, min: usize) {
        if v < min || v > 10_000 {
            self.at(field);
            self.fail(format!("{field} {v} must be in {min}..=10000"));
        }
    }
    pub fn less(&mut self, a_name: &str, a: f64, b_name: &str, b: f64) {
        if !(a < b) {
            self.at(a_name);
            self.fail(format!("{a_name} {a} must be < {b_name} {b}"));
        }
    }
    pub fn result(self) -> Result<(), (String, Option<String>)> {
        match self.err {
            Some(e) => Err((e, self.field)),
            None => Ok(()),
        }
    }
}

fn check_seats(c: &mut Checker, seats: &[SeatSpec], z_max: f64) {
    for (n, s) in seats.iter().enumerate() {
        if s.name.trim().is_empty() {
            c.fail(format!("seat[{n}]: empty name"));
        }
        let [a, b] = s.z;
        if !(a.is_finite() && b.is_finite() && a >= -1e-12 && a < b && b <= z_max + 1e-12) {
            c.fail(format!("seat '{}': z [{a}, {b}] must satisfy 0 <= z0 < z1 <= {z_max}", s.name));
        }
    }
}

/// Validate a part definition; the message names part and field.
pub fn validate(def: &PartDefinition) -> Result<(), String> {
    validate_located(def).map_err(|(m, _)| m)
}

/// 1-based line of field `path` ("wall", "tube.wall", "segment[2].length") in the TOML text,
/// found by tracking table headers; None if not written in the file.
fn field_line(text: &str, path: &str) -> Option<usize> {
    let (table, key) = match path.rsplit_once('.') {
        Some((t, k)) => (format!("part.{t}"), k),
        None => ("part".to_string(), path),
    };
    let key = key.split_whitespace().next()?;
    let (table, nth) = match table.split_once('[') {
        Some((t, n)) => (t.to_string(), n.trim_end_matches(']').parse::<usize>().ok()?),
        None => (table, 1),
    };
    let mut current = String::new();
    let mut seen = 0usize;
    for (n, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.starts_with('[') {
            current = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if current == table {
                seen += 1;
            }
            continue;
        }
        if current == table && seen == nth
            && let Some((k, _)) = l.split_once('=')
            && k.trim() == key
        {
            return Some(n + 1);
        }
    }
    None
}

fn validate_located(def: &PartDefinition) -> Result<(), (String, Option<String>)> {
    let mut c = Checker::new(&def.name);
    if def.refinement == 0 || def.refinement > 64 {
        c.fail(format!("refinement {} must be in 1..=64", def.refinement));
    }
    for m in &def.materials {
        c.pos(&format!("material '{}': youngs_modulus", m.name), m.youngs_modulus);
        c.pos(&format!("material '{}': density", m.name), m.density);
        if !(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
            c.fail(format!("material '{}': poisson_ratio {} must be in (-1, 0.5)", m.name, m.poisson_ratio));
        }
    }
    let mat = |c: &mut Checker, field: &str, name: &str| {
        if !def.materials.iter().any(|m| m.name == name) {
            c.fail(format!("{field}: material '{name}' is not defined in [[material]]"));
        }
    };
    match &def.geometry {
        PartGeometry::Tube(t) => {
            c.pos("outer_diameter", t.outer_diameter);
            c.pos("wall", t.wall);
            c.pos("length", t.length);
            c.less("2*wall", 2.0 * t.wall, "outer_diameter", t.outer_diameter);
            c.count("n_radial", t.n_radial, 1);
            c.count("n_circumferential", t.n_circumferential, 3);
            c.count("n_axial", t.n_axial, 1);
            mat(&mut c, "material", &t.material);
            check_seats(&mut c, &t.seat, t.length);
        }
        PartGeometry::SteppedShaft(s) => {
            if s.segment.is_empty() {
                c.fail("no [[part.segment]] given".into());
            }
            for (n, g) in s.segment.iter().enumerate() {
                let f = |x: &str| format!("segment[{}].{x}", n + 1);
                c.pos(&f("outer_diameter"), g.outer_diameter);
                c.nonneg(&f("inner_diameter"), g.inner_diameter);
                c.pos(&f("length"), g.length);
                c.less(&f("inner_diameter"), g.inner_diameter, "outer_diameter", g.outer_diameter);
                mat(&mut c, &f("material"), &g.material);
            }
            for w in s.segment.windows(2) {
                if w[0].inner_diameter.max(w[1].inner_diameter) >= w[0].outer_diameter.min(w[1].outer_diameter) {
                    c.fail("adjacent segments do not overlap radially (no common annulus)".into());
                }
            }
            c.count("n_circumferential", s.n_circumferential, 3);
            c.pos("radial_element_size", s.radial_element_size);
            c.pos("axial_element_size", s.axial_element_size);
            check_seats(&mut c, &s.seat, s.segment.iter().map(|g| g.length).sum());
        }
        PartGeometry::Sleeve(s) => {
            c.pos("outer_diameter", s.outer_diameter);
            c.pos("length", s.length);
            c.pos("bore_diameter", s.bore_diameter);
            c.count("n_radial", s.n_radial, 1);
            c.count("n_circumferential", s.n_circumferential, 3);
            c.pos("axial_element_size", s.axial_element_size);
            mat(&mut c, "material", &s.material);
            if !(s.inclination.abs() < 0.5 && s.eccentricity.is_finite()) {
                c.fail(format!("inclination {} rad must be below 0.5 in magnitude", s.inclination));
            } else {
                // The bore ellipse in every z-plane must stay inside the outer circle.
                let reach = s.eccentricity.abs()
                    + 0.5 * s.length * s.inclination.tan().abs()
                    + 0.5 * s.bore_diameter / s.inclination.cos();
                if reach >= 0.5 * s.outer_diameter * 0.98 {
                    c.fail(format!(
                        "bore (diameter {}, eccentricity {}, inclination {}) reaches r = {reach:.6} m, beyond the wall (outer radius {})",
                        s.bore_diameter, s.eccentricity, s.inclination, 0.5 * s.outer_diameter
                    ));
                }
            }
            check_seats(&mut c, &s.seat, s.length);
        }
        PartGeometry::CoreBit(b) => {
            for (nm, r) in [("tube", &b.tube), ("crown", &b.crown)] {
                c.pos(&format!("{nm}.outer_diameter"), r.outer_diameter);
                c.pos(&format!("{nm}.length"), r.length);
                let id = r.inner();
                if let Some(w) = r.wall {
                    c.pos(&format!("{nm}.wall"), w);
                }
                c.pos(&format!("{nm}.inner_diameter"), id);
                c.less(&format!("{nm}.inner_diameter"), id, "outer_diameter", r.outer_diameter);
                mat(&mut c, &format!("{nm}.material"), &r.material);
            }
            let ce = &b.connecting_end;
            c.pos("connecting_end.outer_diameter", ce.outer_diameter);
            c.pos("connecting_end.inner_diameter", ce.inner_diameter);
            c.pos("connecting_end.length", ce.length);
            c.nonneg("connecting_end.flange_thickness", ce.flange_thickness);
            c.less("connecting_end.inner_diameter", ce.inner_diameter, "outer_diameter", ce.outer_diameter);
            mat(&mut c, "connecting_end.material", &ce.material);
            let ti = b.tube.inner();
            if ce.flange_thickness == 0.0 && ce.inner_diameter.max(ti) >= ce.outer_diameter.min(b.tube.outer_diameter) {
                c.fail("connecting_end and tube do not overlap radially: set connecting_end.flange_thickness > 0".into());
            }
            if b.crown.inner().max(ti) >= b.crown.outer_diameter.min(b.tube.outer_diameter) {
                c.fail("crown and tube do not overlap radially".into());
            }
            if let Some([a, z1]) = ce.seat_z
                && !(a >= 0.0 && a < z1 && z1 <= ce.length + 1e-12)
            {
                c.fail(format!("connecting_end.seat_z [{a}, {z1}] must lie within [0, {}]", ce.length));
            }
            let p = &b.pins;
            c.count("pins.count", p.count, 1);
            c.pos("pins.width", p.width);
            c.pos("pins.height", p.height);
            c.pos("pins.length", p.length);
            c.count("pins.height_layers", p.height_layers, 1);
            c.count("pins.width_elements", p.width_elements, 1);
            let half = 0.5 * p.width / (0.5 * ce.outer_diameter);
            if !(half < 0.9 * std::f64::consts::PI / p.count.max(1) as f64 && half < 0.9) {
                c.fail(format!("pins.width {} too large for {} pins", p.width, p.count));
            }
            let (z0, z1) = (p.z_center - 0.5 * p.length, p.z_center + 0.5 * p.length);
            if !(z0 > 1e-9 && z1 < ce.length - 1e-9) {
                c.fail(format!(
                    "pins axial range [{z0}, {z1}] must lie strictly inside the spigot (0, {})",
                    ce.length
                ));
            }
            if let Some(sl) = &b.crown_slots {
                c.count("crown_slots.count", sl.count, 2);
                c.pos("crown_slots.depth", sl.depth);
                if sl.depth > b.crown.length + 1e-12 {
                    c.fail(format!("crown_slots.depth {} exceeds crown.length {}", sl.depth, b.crown.length));
                }
                if 2 * sl.count > b.n_circumferential {
                    c.fail(format!(
                        "crown_slots.count {} needs n_circumferential >= {} (a segment between slots)",
                        sl.count,
                        2 * sl.count
                    ));
                }
            }
            c.count("n_circumferential", b.n_circumferential, 6);
            c.count("tube_wall_layers", b.tube_wall_layers, 1);
            c.pos("radial_element_size", b.radial_element_size);
            c.pos("axial_element_size", b.axial_element_size);
        }
        PartGeometry::ChuckInner(s) => {
            for (f, v) in [
                ("connecting_end_diameter", s.connecting_end_diameter),
                ("outer_diameter", s.outer_diameter),
                ("front_length", s.front_length),
                ("bottom_thickness", s.bottom_thickness),
                ("hub_outer_diameter", s.hub_outer_diameter),
                ("hub_length", s.hub_length),
                ("thread_diameter", s.thread_diameter),
                ("sockets.width", s.sockets.width),
                ("sockets.depth", s.sockets.depth),
                ("radial_element_size", s.radial_element_size),
                ("axial_element_size", s.axial_element_size),
            ] {
                c.pos(f, v);
            }
            c.nonneg("clearance", s.clearance);
            c.nonneg("sockets.chamfer", s.sockets.chamfer);
            let bore = s.connecting_end_diameter + 2.0 * s.clearance;
            c.less("bore diameter (connecting_end_diameter + 2 clearance)", bore, "outer_diameter", s.outer_diameter);
            c.less("thread_diameter", s.thread_diameter, "hub_outer_diameter", s.hub_outer_diameter);
            c.less("hub_outer_diameter", s.hub_outer_diameter, "outer_diameter", s.outer_diameter);
            c.less("thread_diameter", s.thread_diameter, "bore diameter", bore);
            c.less("sockets.depth", s.sockets.depth, "front_length", s.front_length);
            c.less("sockets.chamfer", s.sockets.chamfer, "sockets.depth", s.sockets.depth);
            c.count("sockets.count", s.sockets.count, 1);
            c.count("sockets.width_elements", s.sockets.width_elements, 1);
            c.count("n_circumferential", s.n_circumferential, 6);
            if s.sockets.width >= 0.9 * bore * (std::f64::consts::PI / s.sockets.count.max(1) as f64).sin().min(1.0) {
                c.fail(format!("sockets.width {} too large for {} sockets", s.sockets.width, s.sockets.count));
            }
            mat(&mut c, "material", &s.material);
        }
        PartGeometry::ChuckOuter(s) => {
            c.pos("inner_diameter", s.inner_diameter);
            c.pos("ring_length", s.ring_length);
            c.pos("clip_length", s.clip_length);
            c.pos("clip_width", s.clip_width);
            c.pos("axial_element_size", s.axial_element_size);
            c.less("inner_diameter", s.inner_diameter, "outer_diameter", s.outer_diameter);
            c.count("clip_count", s.clip_count, 1);
            c.count("clip_width_elements", s.clip_width_elements, 1);
            c.count("n_circumferential", s.n_circumferential, 6);
            c.count("n_radial", s.n_radial, 1);
            let rm = 0.25 * (s.inner_diameter + s.outer_diameter);
            if s.clip_width / rm >= 0.9 * std::f64::consts::TAU / s.clip_count.max(1) as f64 {
                c.fail(format!("clip_width {} too large for {} clips", s.clip_width, s.clip_count));
            }
            mat(&mut c, "material", &s.material);
        }
    }
    c.result()
}
