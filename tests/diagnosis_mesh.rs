//! Part-level diagnosis of a user's mesh (`.inp`), with nothing assumed about how it was made.
//!
//! The diagnosed deck is a coarse tube mesh turned to a skew axis and moved off the origin, then
//! written as `.inp` (materials and sections included) and read back by `rotorcms diagnose`'s
//! entry point. The "measurement" comes from a different, finer mesh of the same tube (other
//! element counts around, along and through the wall) with a hidden ring mass. Independent
//! reference: the truth is known by construction; for the outer-diameter morph, the tube
//! regenerated with the new diameter (same topology) is the reference.

use rotorcms::diagnosis::gap::evaluate;
use rotorcms::diagnosis::{EffectKind, PartContext, diagnose_command, format_diagnosis};
use rotorcms::ema::{MeasuredMode, MeasuredModes};
use rotorcms::mesh::Mesh;
use rotorcms::mesh::generators::{generate, parse_part_toml};
use rotorcms::updating::UpdateMeasurement;
use std::path::Path;

fn tube(n_radial: usize, n_circ: usize, n_axial: usize, od: f64) -> String {
    tube_w(n_radial, n_circ, n_axial, od, 0.004)
}

fn tube_w(n_radial: usize, n_circ: usize, n_axial: usize, od: f64, wall: f64) -> String {
    format!(
        r#"
[part]
kind = "tube"
name = "t"
outer_diameter = {od}
wall = {wall}
length = 0.200
material = "steel"
n_radial = {n_radial}
n_circumferential = {n_circ}
n_axial = {n_axial}

[[material]]
name = "steel"
youngs_modulus = 210e9
poisson_ratio = 0.3
density = 7850.0
"#
    )
}

/// Rotation taking z to the unit vector (1, 1, 1)/sqrt(3) (Rodrigues), then a shift.
fn place(x: [f64; 3]) -> [f64; 3] {
    let a = [1.0 / 3f64.sqrt(); 3];
    // Axis of rotation k = z x a (normalized), angle acos(a_z).
    let k = [-a[1], a[0], 0.0];
    let kn = (k[0] * k[0] + k[1] * k[1]).sqrt();
    let k = [k[0] / kn, k[1] / kn, 0.0];
    let (c, s) = (a[2], (1.0 - a[2] * a[2]).sqrt());
    let kx = [k[1] * x[2] - k[2] * x[1], k[2] * x[0] - k[0] * x[2], k[0] * x[1] - k[1] * x[0]];
    let kd = k[0] * x[0] + k[1] * x[1] + k[2] * x[2];
    let r: Vec<f64> = (0..3).map(|d| x[d] * c + kx[d] * s + k[d] * kd * (1.0 - c)).collect();
    [r[0] + 0.3, r[1] - 0.1, r[2] + 0.05]
}

fn placed(mut m: Mesh) -> Mesh {
    for x in &mut m.coords {
        *x = place(*x);
    }
    m
}

fn out_dir() -> std::path::PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-output/diagnosis_mesh");
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn outer_diameter_morph_matches_the_regenerated_tube() {
    // The morph of the skewed deck (found axis, found outer surface) against the generator's
    // own tube with a 0.4 mm larger diameter: same topology, so the frequencies must agree to
    // round-off level (1e-6) if the morph moved exactly the outer surface and stretched the wall
    // evenly.
    let def = parse_part_toml(&tube(1, 12, 10, 0.040), Path::new("t.toml")).unwrap();
    let mesh = placed(generate(&def).unwrap());
    let ctx = PartContext::from_mesh(&mesh, "t").unwrap();
    let axis_err = ctx.axis.iter().map(|a| (a - 1.0 / 3f64.sqrt()).abs()).fold(0.0, f64::max);
    assert!(axis_err < 1e-9, "axis {:?}", ctx.axis);
    assert!((ctx.outer_diameter - 0.040).abs() < 1e-9, "outer diameter {}", ctx.outer_diameter);
    assert!((ctx.wall / 0.004 - 1.0).abs() < 0.1, "wall {}", ctx.wall);
    assert!((ctx.length() - 0.200).abs() < 1e-9, "length {}", ctx.length());
    let morphed = ctx.build(&[EffectKind::OuterDiameter], &[vec![0.0404]]).unwrap();
    let regen = placed(generate(&parse_part_toml(&tube_w(1, 12, 10, 0.0404, 0.0042), Path::new("t.toml")).unwrap()).unwrap());
    let (a, b) = (evaluate(&morphed, 9000.0, false).unwrap(), evaluate(&regen, 9000.0, false).unwrap());
    assert!(a.modes.len() >= 4 && a.modes.len() == b.modes.len(), "{} vs {} modes", a.modes.len(), b.modes.len());
    for (x, y) in a.modes.iter().zip(&b.modes) {
        assert!((x.frequency_hz / y.frequency_hz - 1.0).abs() < 1e-6, "{} #{}: morph {} Hz, regenerated {} Hz", x.kind, x.order, x.frequency_hz, y.frequency_hz);
    }
    assert!((a.mass_kg / b.mass_kg - 1.0).abs() < 1e-6);
}

#[test]
fn hidden_ring_mass_found_on_a_foreign_skewed_deck() {
    // Truth: another, finer mesh of the tube (2 through the wall, 24 around, 30 along) with a ring mass
    // of 4 % of the part at z = 0.06 m; the 9 lowest typed modes and the mass, noise-free.
    let fine = parse_part_toml(&tube(2, 24, 30, 0.040), Path::new("fine.toml")).unwrap();
    let fctx = PartContext::new(&fine).unwrap();
    let (m_add, z_true) = (0.04 * fctx.mass_kg, 0.06);
    let truth = evaluate(&fctx.build(&[EffectKind::AddedMass], &[vec![m_add, z_true]]).unwrap(), 25_000.0, false).unwrap();
    let modes: Vec<MeasuredMode> = truth
        .modes
        .iter()
        .filter(|m| m.kind != "other")
        .take(9)
        .map(|m| MeasuredMode { frequency_hz: m.frequency_hz, damping_ratio: None, mode_type: Some(m.kind.clone()), order: Some(m.order as u32), shape: vec![] })
        .collect();
    assert_eq!(modes.len(), 9);
    let meas = UpdateMeasurement { modes: MeasuredModes { modes, dofs: vec![], node_coords: vec![] }, mass_kg: Some(truth.mass_kg), weights: None };
    let dir = out_dir();
    let meas_path = dir.join("ring_mass_measured.toml");
    std::fs::write(&meas_path, rotorcms::updating::measured::measurement_toml(&meas)).unwrap();
    // The diagnosed deck: coarse (1 x 12 x 10), skewed, written as .inp.
    let coarse = parse_part_toml(&tube(1, 12, 10, 0.040), Path::new("t.toml")).unwrap();
    let deck = dir.join("tube_skewed.inp");
    rotorcms::mesh::inp::write_inp(&placed(generate(&coarse).unwrap()), &deck).unwrap();
    let json = dir.join("diagnosis.json");
    let d = diagnose_command(&deck, &meas_path, None, None, Some(&json), None).unwrap();
    println!("{}", format_diagnosis(&d));
    assert!(d.gap_before.frequency_rms_pct > 1.0, "the ring mass must make a gap: {:?}", d.gap_before);
    let names: Vec<&str> = d.diagnosis.effects.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, vec!["added_mass"], "named {names:?}");
    let e = &d.diagnosis.effects[0];
    let xyz: Vec<f64> = e.location["xyz_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let p_true = place([0.0, 0.0, z_true]);
    let mirrored = place([0.0, 0.0, 0.200 - z_true]);
    let dist = |p: [f64; 3]| ((xyz[0] - p[0]).powi(2) + (xyz[1] - p[1]).powi(2) + (xyz[2] - p[2]).powi(2)).sqrt();
    // A plain tube is symmetric: its frequencies cannot tell z from L - z; the report must then
    // give the other one as the alternative location.
    let d_true = dist(p_true);
    if d_true > 0.020 {
        assert!(dist(mirrored) <= 0.020, "located at {xyz:?}, truth {p_true:?} (or mirrored {mirrored:?})");
        let alt: Vec<f64> = e.alternative_location.as_ref().expect("mirror alternative")["xyz_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let da = ((alt[0] - p_true[0]).powi(2) + (alt[1] - p_true[1]).powi(2) + (alt[2] - p_true[2]).powi(2)).sqrt();
        assert!(da <= 0.020, "alternative {alt:?}, truth {p_true:?}");
    }
    let mf = e.parameters["mass_kg"].as_f64().unwrap();
    assert!((mf / m_add - 1.0).abs() <= 0.2, "mass fitted {mf} kg, truth {m_add} kg");
    assert!(d.diagnosis.shrink_pct >= 80.0, "shrink {} %", d.diagnosis.shrink_pct);
    assert!(std::fs::metadata(&json).map(|m| m.len()).unwrap_or(0) > 500);
}

#[test]
fn bad_deck_is_named() {
    let dir = out_dir();
    let meas = dir.join("bad_deck_measured.toml");
    std::fs::write(&meas, "units = \"SI\"\n[[mode]]\nfrequency_hz = 1000.0\ntype = \"bending\"\norder = 1\n").unwrap();
    let deck = dir.join("linear.inp");
    // Linear hexahedra cannot be subdivided through a quadratic map: a clear error, no panic.
    let mut m = generate(&parse_part_toml(&tube(1, 8, 4, 0.040), Path::new("t.toml")).unwrap()).unwrap();
    for e in &mut m.elements {
        e.kind = rotorcms::mesh::ElementType::C3D8;
        e.nodes.truncate(8);
    }
    rotorcms::mesh::inp::write_inp(&m, &deck).unwrap();
    let e = format!("{:#}", diagnose_command(&deck, &meas, None, None, None, None).unwrap_err());
    assert!(e.contains("linear.inp") && e.contains("C3D8"), "{e}");
}

// Uniform subdivision (mesh::refine), the discretization estimate of a deck.
use rotorcms::mesh::{Element, ElementType, Material};

fn one(kind: ElementType) -> Mesh {
    let nat = rotorcms::fe::shape::natural_nodes(kind);
    // A curved parent: bend the natural coordinates a little.
    let coords: Vec<[f64; 3]> = nat.iter().map(|p| [p[0] + 0.1 * p[1] * p[1], p[1], p[2] + 0.05 * p[0] * p[0]]).collect();
    Mesh {
        node_ids: (1..=coords.len() as u64).collect(),
        coords,
        elements: vec![Element { id: 1, kind, nodes: (0..nat.len()).collect(), material: 0 }],
        materials: vec![Material { name: "M".into(), youngs_modulus: 1.0, poisson_ratio: 0.3, density: 1.0 }],
        ..Default::default()
    }
}

fn volume(m: &Mesh) -> f64 {
    m.elements
        .iter()
        .map(|e| {
            let x: Vec<[f64; 3]> = e.nodes.iter().map(|&i| m.coords[i]).collect();
            rotorcms::fe::element::element_volume(e.kind, &x).unwrap()
        })
        .sum()
}

#[test]
fn children_fill_the_parent_exactly() {
    // Volume is preserved (the children lie on the parent's map) and every child is valid
    // (element_volume fails on a non-positive Jacobian); the node count is the structured
    // one of a 2x2x2 / 4x2 / 8 split.
    for (kind, nodes) in [(ElementType::C3D20, 81), (ElementType::C3D15, 57), (ElementType::C3D10, 35)] {
        let m = one(kind);
        let r = rotorcms::mesh::refine::subdivide(&m).unwrap();
        assert_eq!(r.elements.len(), 8);
        let (v0, v1) = (volume(&m), volume(&r));
        assert!((v1 - v0).abs() < 1e-12 * v0.abs().max(1.0), "{kind:?}: {v0} vs {v1}");
        assert_eq!(r.coords.len(), nodes, "{kind:?}");
    }
    let mut lin = one(ElementType::C3D20);
    lin.elements[0].kind = ElementType::C3D8;
    lin.elements[0].nodes.truncate(8);
    assert!(rotorcms::mesh::refine::subdivide(&lin).is_err());
}
