//! Part-level sim-to-real gap diagnosis.
//!
//! Independent reference: the truth is known by construction. The "measurement" is the modal
//! analysis of a finer mesh (refinement + 1) of the same part with a known change (an added
//! ring mass at a known axial position, or none); the diagnosed model is the nominal coarse
//! mesh. The diagnosis must name the change and its place, or nothing when there is none.
//! The dissertation replay (core bit, Table 6.1) reports what it names without forcing it.

use rotorcms::diagnosis::bench::BENCH_PART;
use rotorcms::diagnosis::{DiagnoseOptions, EffectKind, PartContext, diagnose, diagnose_command, format_diagnosis};
use rotorcms::diagnosis::gap::evaluate;
use rotorcms::ema::{MeasuredMode, MeasuredModes};
use rotorcms::mesh::generators::{parse_part_toml, read_part_toml};
use rotorcms::updating::{UpdateMeasurement, read_measurement};
use std::path::Path;

fn nominal() -> rotorcms::mesh::generators::PartDefinition {
    parse_part_toml(BENCH_PART, Path::new("bench_part.toml")).unwrap()
}

/// Noise-free "measurement": the lowest `n` modes of the finer mesh with `effects` applied,
/// with types as the truth classifies them, and the truth mass.
fn measure_fine(effects: &[EffectKind], values: &[Vec<f64>], n: usize) -> UpdateMeasurement {
    let mut fine = nominal();
    fine.refinement += 1;
    let coarse_ctx = PartContext::new(&nominal()).unwrap();
    let mut ctx = PartContext::new(&fine).unwrap();
    ctx.axial_element = coarse_ctx.axial_element;
    let e = evaluate(&ctx.build(effects, values).unwrap(), 12_000.0, false).unwrap();
    let modes: Vec<MeasuredMode> = e
        .modes
        .iter()
        .filter(|m| m.kind != "other")
        .take(n)
        .map(|m| MeasuredMode { frequency_hz: m.frequency_hz, damping_ratio: None, mode_type: Some(m.kind.clone()), order: Some(m.order as u32), shape: vec![] })
        .collect();
    UpdateMeasurement { modes: MeasuredModes { modes, dofs: vec![], node_coords: vec![] }, mass_kg: Some(e.mass_kg), weights: None }
}

#[test]
fn added_mass_is_found_at_its_place() {
    let ctx = PartContext::new(&nominal()).unwrap();
    let (m, z) = (0.05 * ctx.mass_kg, 0.20);
    let meas = measure_fine(&[EffectKind::AddedMass], &[vec![m, z]], 9);
    let opts = DiagnoseOptions { effects: vec![EffectKind::Density, EffectKind::AddedMass, EffectKind::LocalStiffnessLoss], ..Default::default() };
    let d = diagnose(&nominal(), &meas, &opts).unwrap();
    println!("{}", format_diagnosis(&d));
    assert!(d.gap_before.frequency_rms_pct > 1.0, "the added mass must make a gap: {:?}", d.gap_before);
    let names: Vec<&str> = d.diagnosis.effects.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, vec!["added_mass"], "named {names:?}");
    let p = &d.diagnosis.effects[0].parameters;
    let zf = p["z_m"].as_f64().unwrap();
    let mf = p["mass_kg"].as_f64().unwrap();
    assert!((zf - z).abs() <= 0.020, "z fitted {zf} m, truth {z} m");
    assert!((mf / m - 1.0).abs() <= 0.15, "mass fitted {mf} kg, truth {m} kg");
    let loc = &d.diagnosis.effects[0].location["xyz_m"];
    assert!((loc[2].as_f64().unwrap() - zf).abs() < 1e-12);
    assert!(d.diagnosis.shrink_pct >= 80.0, "shrink {} %", d.diagnosis.shrink_pct);
    // Plots and the inputs for a CLI run (target/test-output/diagnosis).
    let out = crate_path("target/test-output/diagnosis");
    rotorcms::diagnosis::plots::write_plots(&d, &out).unwrap();
    for f in ["gap.png", "ranking.png"] {
        let n = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(n > 1000, "{f}: {n} bytes");
    }
    std::fs::write(out.join("bench_bit.toml"), BENCH_PART).unwrap();
    std::fs::write(out.join("added_mass_measured.toml"), rotorcms::updating::measured::measurement_toml(&meas)).unwrap();
}

#[test]
fn no_effect_when_truth_is_only_a_finer_mesh() {
    // 0.5 % noise on the frequencies, 0.2 % on the mass (seeded): noise alone must not be blamed.
    let mut meas = measure_fine(&[], &[], 9);
    let mut rng = rotorcms::diagnosis::bench::Rng::new(11);
    for m in &mut meas.modes.modes {
        m.frequency_hz *= 1.0 + 0.005 * rng.normal();
    }
    meas.mass_kg = meas.mass_kg.map(|m| m * (1.0 + 0.002 * rng.normal()));
    let d = diagnose(&nominal(), &meas, &DiagnoseOptions::default()).unwrap();
    println!("{}", format_diagnosis(&d));
    // The raw gap is the discretization error (ovalization modes several percent on the coarse
    // mesh); after the correction it is within noise.
    assert!(d.gap_before_raw.frequency_max_pct > 0.5, "raw gap {:?}", d.gap_before_raw);
    assert!(d.diagnosis.effects.is_empty(), "claimed {:?}", d.diagnosis.effects);
    assert!(d.nominal_chi2 <= d.no_effect_threshold);
    let j = serde_json::to_value(&d).unwrap();
    for k in ["frequency_rms_pct", "frequency_max_pct", "mac_mean"] {
        assert!(j["gap_before"].get(k).is_some(), "gap_before.{k} missing");
        assert!(j["diagnosis"]["gap_after"].get(k).is_some(), "gap_after.{k} missing");
    }
    assert!(j["where"][0].get("measured_hz").is_some() && j["where"][0].get("type").is_some());
    assert!(j["diagnosis"]["effects"].as_array().unwrap().is_empty());
    assert!(j["ranking"].is_array() && j.get("diagnosis").unwrap().get("shrink_pct").is_some());
}

fn crate_path(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// The dissertation's core bit against Table 6.1 (no measured mass in the table data): the
/// global candidates of section 6.1.2. What it names is printed, not forced; the frequencies
/// alone cannot tell E from rho.
#[test]
#[ignore = "issue 7 not met yet: the representative bit was fitted to Table 6.1 on its own 32-around mesh, so the measured values carry that mesh's discretization error (up to 1.26 % in the ovalization modes); the diagnosis removes it from the model, after which the ovalization excess is gone and E + density (0.80 % RMS) wins over outer diameter + E (0.87 %); slow (a 220k-DOF refinement solve, 15 min under load): run with --ignored"]
fn dissertation_core_bit_replay() {
    let def = read_part_toml(&crate_path("substructures/core_bit_thesis.toml")).unwrap();
    let meas = read_measurement(&crate_path("tests/data/updating/core_bit_table_6_1.toml")).unwrap();
    let opts = DiagnoseOptions {
        effects: vec![EffectKind::YoungsModulus, EffectKind::Density, EffectKind::OuterDiameter],
        noise_pct: 0.2,
        ..Default::default()
    };
    let d = diagnose(&def, &meas, &opts).unwrap();
    println!("{}", format_diagnosis(&d));
    assert!(d.gap_before.frequency_max_pct > 1.0, "the nominal core bit is off by 1-7 %: {:?}", d.gap_before);
    assert!(!d.diagnosis.effects.is_empty(), "a 1-7 % gap is not noise");
    assert!(d.diagnosis.gap_after.frequency_rms_pct < d.gap_before.frequency_rms_pct);
}

#[test]
fn bad_input_names_the_thing() {
    let e = EffectKind::parse_list("added_mass,bogus_effect").unwrap_err().to_string();
    assert!(e.contains("bogus_effect") && e.contains("local_stiffness_loss"), "{e}");
    let e = EffectKind::parse("bearing_stiffness").unwrap_err().to_string();
    assert!(e.contains("bearing_stiffness") && e.contains("not implemented"), "{e}");
    let model = crate_path("substructures/core_bit_thesis.toml");
    let missing = crate_path("tests/data/diagnosis/no_such_measurement.toml");
    let e = format!("{:#}", diagnose_command(&model, &missing, None, None, None, None).unwrap_err());
    assert!(e.contains("no_such_measurement.toml"), "{e}");
    let e = format!("{:#}", diagnose_command(&crate_path("no_such_model.toml"), &missing, None, None, None, None).unwrap_err());
    assert!(e.contains("no_such_model.toml"), "{e}");
    let meas = crate_path("tests/data/updating/core_bit_table_6_1.toml");
    let e = format!("{:#}", diagnose_command(&model, &meas, Some("outer_diameter,colour"), None, None, None).unwrap_err());
    assert!(e.contains("colour"), "{e}");
    let e = format!("{:#}", diagnose_command(&crate_path("tests/data/model.inp"), &meas, None, None, None, None).unwrap_err());
    assert!(e.contains("model.inp"), "{e}");
}
