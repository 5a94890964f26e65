//! Parametric structured meshes of the rotating parts of a hand-held diamond core drill.
//!
//! Parts are defined in TOML (SI units): `[part] kind = "tube" | "stepped_shaft" | "sleeve" |
//! "core_bit" | "chuck_inner" | "chuck_outer"`, `name`, `units = "SI"`, kind-specific fields,
//! `[[material]]` tables and an integer `refinement` factor on all element counts (top level or
//! in `[part]`). Meshes are quadratic hexahedra (C3D20, Abaqus node order) with C3D15 wedges only
//! on the axis of solid sections; nodes of neighbouring cells and sections are shared by
//! construction (see `lattice`). Each part gets one element set per material section, named node
//! sets and element-face surfaces (same name) for its seats and contact faces. The files in
//! `substructures/` are the defaults, embedded via [`default_parts`].

mod lattice;
mod parts;
mod spec;

pub use spec::{
    ChuckInnerSpec, ChuckOuterSpec, ConnectingEndSpec, CoreBitSpec, CrownSlotSpec, MaterialSpec, PartDefinition,
    PartGeometry, PinSpec, RingSpec, SeatSpec, SeatSurface, SegmentSpec, ShaftSpec, SleeveSpec,
    SocketSpec, TubeSpec, parse_part_toml, read_part_toml, validate,
};

use crate::error::InputError;
use crate::mesh::Mesh;

/// Generate the mesh of a part definition.
pub fn generate(def: &PartDefinition) -> Result<Mesh, InputError> {
    let wrap = |m: String| {
        let msg = if m.starts_with("part '") { m } else { format!("part '{}': {m}", def.name) };
        match &def.source {
            Some(p) => InputError::in_file(p, msg),
            None => InputError::Entity(msg),
        }
    };
    validate(def).map_err(wrap)?;
    match &def.geometry {
        PartGeometry::Tube(t) => parts::tube(def, t),
        PartGeometry::SteppedShaft(s) => parts::stepped_shaft(def, s),
        PartGeometry::Sleeve(s) => parts::sleeve(def, s),
        PartGeometry::CoreBit(c) => parts::core_bit(def, c),
        PartGeometry::ChuckInner(c) => parts::chuck_inner(def, c),
        PartGeometry::ChuckOuter(c) => parts::chuck_outer(def, c),
    }
    .map_err(wrap)
}

/// The same part with all element counts multiplied by `factor` (on top of its own refinement).
pub fn with_refinement(def: &PartDefinition, factor: usize) -> PartDefinition {
    let mut d = def.clone();
    d.refinement = def.refinement.saturating_mul(factor.max(1));
    d
}

/// Default parts: (file name, TOML text) of the files in `substructures/`.
pub fn default_parts() -> Vec<(&'static str, &'static str)> {
    vec![
        ("tube.toml", include_str!("../../../substructures/tube.toml")),
        ("drive_shaft.toml", include_str!("../../../substructures/drive_shaft.toml")),
        ("sleeve.toml", include_str!("../../../substructures/sleeve.toml")),
        ("core_bit.toml", include_str!("../../../substructures/core_bit.toml")),
        ("chuck_inner.toml", include_str!("../../../substructures/chuck_inner.toml")),
        ("chuck_outer.toml", include_str!("../../../substructures/chuck_outer.toml")),
    ]
}
