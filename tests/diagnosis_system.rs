//! System-level diagnosis at rest (issue 7, item 3 at system level): "measured" modes of the
//! default machine with one connector changed (the front shaft bearing at half its stiffness)
//! must be diagnosed as that bearing, with the factor back and the gap shrunk; the nominal
//! machine against its own modes must give "no unmodelled effect".

use rotorcms::diagnosis::system::{SystemDiagnoseOptions, SystemEffect, diagnose_system};
use rotorcms::study::ParamValue;
use rotorcms::study::apply::{apply, parse_path};
use rotorcms::updating::read_measurement;
use rotorcms::updating::sensor_map::ShapeSource;
use rotorcms::updating::system::synthetic_measurement;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("diagnosis_system");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

const SENSORS: [&str; 4] = ["tip_y", "tip_x", "tip_y_abs", "handle_y"];

fn measured(changes: &[(&str, f64)], name: &str) -> PathBuf {
    let system = root().join("substructures/coring_tool.toml");
    let cache = root().join("reductions/cache");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&system).unwrap()).unwrap();
    for (p, f) in changes {
        apply(&mut t, &parse_path(p).unwrap(), &ParamValue::Num(*f), true).unwrap();
    }
    let sensors: Vec<String> = SENSORS.iter().map(|s| s.to_string()).collect();
    // The modes the four sensors see well (82-400 Hz; the motor and rig modes barely move them).
    let which: Vec<usize> = vec![8, 9, 11, 16, 17, 20, 21];
    let text = synthetic_measurement(&toml::to_string(&t).unwrap(), &system, &cache, &sensors, &which, None).unwrap();
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn names_the_softened_bearing_and_nothing_on_the_nominal() {
    let system = root().join("substructures/coring_tool.toml");
    let cache = root().join("reductions/cache");
    // The bearing candidates and the housing (all housed bearings together) are the ones a
    // single softened bearing can be confused with; chuck and hand-arm are left out for time.
    let opts = SystemDiagnoseOptions { effects: vec![SystemEffect::BearingStiffness, SystemEffect::HousingFlexibility], ..Default::default() };
    let f = 0.5;
    let m = measured(
        &[("connector.shaft_bearing_front.radial_force", f), ("connector.shaft_bearing_front.axial_force", f), ("connector.shaft_bearing_front.tilt_moment", f)],
        "bearing.toml",
    );
    let meas = read_measurement(&m).unwrap();
    let src = ShapeSource::of_measured(&m, None).unwrap();
    let d = diagnose_system(&system, &meas.modes, &src, &cache, &opts).unwrap();
    println!("{}", rotorcms::diagnosis::system::format_system_diagnosis(&d));
    let eff = d.diagnosis["effects"].as_array().unwrap();
    assert_eq!(eff.len(), 1, "one effect: {eff:?}");
    assert_eq!(eff[0]["name"], "bearing_stiffness");
    assert_eq!(eff[0]["location"]["connectors"][0], "shaft_bearing_front");
    let fac = eff[0]["parameters"]["factor"].as_f64().unwrap();
    assert!((fac - f).abs() < 0.02, "factor {fac} (truth {f})");
    assert!(d.diagnosis["shrink_pct"].as_f64().unwrap() > 90.0);

    let m0 = measured(&[], "nominal.toml");
    let meas0 = read_measurement(&m0).unwrap();
    let src0 = ShapeSource::of_measured(&m0, None).unwrap();
    let d0 = diagnose_system(&system, &meas0.modes, &src0, &cache, &opts).unwrap();
    println!("{}", rotorcms::diagnosis::system::format_system_diagnosis(&d0));
    assert!(d0.diagnosis["effects"].as_array().unwrap().is_empty(), "no effect on the nominal machine");
}

#[test]
fn bad_system_effect_is_named() {
    let e = SystemEffect::parse_list("bearing_stiffness,bogus").unwrap_err().to_string();
    assert!(e.contains("bogus") && e.contains("hand_arm_stiffness"), "{e}");
    let e = format!("{:#}", rotorcms::diagnosis::system::diagnose_system_command(&root().join("substructures/coring_tool.toml"), &root().join("tests/data/no_such.toml"), None, None, None, &root().join("reductions/cache")).unwrap_err());
    assert!(e.contains("no_such.toml"), "{e}");
}
