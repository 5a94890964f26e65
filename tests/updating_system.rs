//! System model updating on the default machine (issue 6, item 4): "measured" modes at rest
//! of the default coring tool with five connector fields changed, updated from the nominal
//! file with the five plus one parameter the modes cannot see; and the bad-input errors.
//!
//! The measurement is the same model solved at the true values, so an exact fit exists and
//! the identifiable parameters must come back to 1 % (what the acceptance asks; the fit gets
//! them to ~1e-6, the residual tolerance). The tie stiffness of the chuck thread (2e9 N/m, a
//! near-rigid tie) moves no frequency below 400 Hz measurably: its column of the sensitivity
//! is ~0, the smallest singular value collapses and the report must flag it (no standard
//! deviation, condition number large).

use rotorcms::study::ParamValue;
use rotorcms::study::apply::{apply, parse_path};
use rotorcms::updating::system::{synthetic_measurement, update_system_command};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("updating_system");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

const TRUTH: &[(&str, f64, bool)] = &[
    ("connector.hand_arm.stiffness[0]", 2.76e4, false),
    ("connector.hand_arm.damping[1]", 119.0, false),
    ("connector.rig_bracket.stiffness[0]", 5.5e6, false),
    ("connector.rubber_joint.k_lateral", 2.7e6, false),
    ("connector.shaft_bearing_front.radial_force", 1.1, true),
];

fn param(name: &str, path: &str, lo: f64, hi: f64, factor: bool) -> String {
    format!("[[parameter]]\nname = \"{name}\"\nkind = \"system\"\npath = \"{path}\"\nlower = {lo:e}\nupper = {hi:e}\nfactor = {factor}\n\n")
}

#[test]
fn recovers_connector_parameters_of_the_default_machine() {
    let system = root().join("substructures/coring_tool.toml");
    let cache = root().join("reductions/cache");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&system).unwrap()).unwrap();
    for (p, v, scale) in TRUTH {
        apply(&mut t, &parse_path(p).unwrap(), &ParamValue::Num(*v), *scale).unwrap();
    }
    let sensors: Vec<String> = ["tip_y", "tip_x", "tip_y_abs", "handle_y"].iter().map(|s| s.to_string()).collect();
    // Modes 1-16 and 20-22 (3-400 Hz); 17-19 mix under the perturbation (see benches/system_update).
    let which: Vec<usize> = (0..16).chain(19..22).collect();
    let meas = synthetic_measurement(&toml::to_string(&t).unwrap(), &system, &cache, &sensors, &which, None).unwrap();
    let meas_path = tmp("measured.toml");
    std::fs::write(&meas_path, meas).unwrap();
    let mut params = String::from("units = \"SI\"\n[options]\ndamping_weight = 1.0\n\n");
    params += &param("hand k_x", "connector.hand_arm.stiffness[0]", 1.2e4, 4.8e4, false);
    params += &param("hand c_y", "connector.hand_arm.damping[1]", 70.0, 280.0, false);
    params += &param("rig k_x", "connector.rig_bracket.stiffness[0]", 2.5e6, 1e7, false);
    params += &param("rubber k_lateral", "connector.rubber_joint.k_lateral", 1.5e6, 6e6, false);
    params += &param("front shaft bearing", "connector.shaft_bearing_front.radial_force", 0.5, 2.0, true);
    params += &param("thread tie", "connector.thread.stiffness", 1e9, 4e9, false);
    let params_path = tmp("params.toml");
    std::fs::write(&params_path, &params).unwrap();
    let json = tmp("result.json");
    let _ = std::fs::remove_file(&json);
    let r = update_system_command(&system, &meas_path, &params_path, Some(&json), &cache).unwrap();
    let text = rotorcms::updating::system::format_system_update(&r);
    println!("{text}");
    assert_eq!(r.pairing, "mac");
    for (k, (_, v, _)) in TRUTH.iter().enumerate() {
        let p = &r.base.parameters[k];
        let err = (p.r#final / v - 1.0).abs();
        assert!(err < 0.01, "{}: {} vs truth {v} ({:.3} %)\n{text}", p.name, p.r#final, 100.0 * err);
        assert!(p.std.is_some(), "{} is identifiable: it needs a standard deviation\n{text}", p.name);
    }
    // Exact synthetic data: the fit ends at the solver's step tolerance (measured 0.002 %
    // RMS; the unidentifiable thread tie wanders along its flat direction).
    assert!(r.base.rms_error_pct_after < 5e-3, "{text}");
    // The thread tie: the smallest singular value is its direction, and at a 0.1 %
    // frequency/damping scatter its scaled standard deviation sigma sqrt((J^T J)^-1_kk)
    // stands far above the others' (which stay below 5 %): the data cannot identify it (with
    // this exact synthetic data the residual, hence the reported std, is ~0, so the noise
    // level is put in by hand here).
    let j = &r.base.sensitivity;
    let (m, n) = (j.len(), j[0].len());
    let jm = nalgebra::DMatrix::from_fn(m, n, |a, b| j[a][b]);
    let ainv = (jm.transpose() * &jm).try_inverse().expect("J^T J invertible");
    let std_z: Vec<f64> = (0..n).map(|k| 1e-3 * ainv[(k, k)].sqrt()).collect();
    println!("scaled std at 0.1 % scatter: {std_z:?}");
    // The tie's frequency sensitivity is near the eigen solver's round-off, so its exact size
    // varies between builds of the superelements (measured: std 0.07-0.75, smallest singular
    // value 1/8-1/85 of the next); what is robust is that it stands far apart from the others.
    let worst_identified = std_z[..5].iter().cloned().fold(0.0f64, f64::max);
    assert!(std_z[5] > 5.0 * worst_identified, "{std_z:?}\n{text}");
    assert!(std_z[..5].iter().all(|&s| s < 0.05), "{std_z:?}\n{text}");
    let s = &r.base.singular_values;
    assert!(s[n - 1] < 0.2 * s[n - 2], "{s:?}\n{text}");
    // The JSON keeps the part-update keys and adds the system's.
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for k in ["parameters", "rms_error_pct_before", "rms_error_pct_after", "pairs", "sensitivity", "condition", "correlation", "correlated", "history", "system_pairs", "model_kind"] {
        assert!(v.get(k).is_some(), "JSON key {k} missing");
    }
}

fn write(name: &str, text: &str) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_system_update_input_names_file_and_parameter() {
    let system = root().join("substructures/coring_tool.toml");
    let cache = root().join("reductions/cache");
    let meas = write("m_ok.toml", "units = \"SI\"\n[[mode]]\nfrequency_hz = 3.3\n");
    let run = |params: &str, meas: &Path| -> String {
        let p = write("p_bad.toml", params);
        let json = tmp("bad.json");
        let _ = std::fs::remove_file(&json);
        let e = update_system_command(&system, meas, &p, Some(&json), &cache).err().expect("must fail");
        assert!(!json.exists(), "nothing is written on error");
        format!("{e:#}")
    };
    let e = run(&param("k", "connector.no_such.stiffness[0]", 1.0, 2.0, false), &meas);
    assert!(e.contains("p_bad.toml") && e.contains("parameter 1 'k'") && e.contains("no connector 'no_such'"), "{e}");
    let e = run(&format!("[[parameter]]\nname = \"k\"\nkind = \"system\"\npath = \"connector.hand_arm.stiffness[0]\"\nscale = \"linear\"\nlower = -1e4\nupper = 5e4\n"), &meas);
    assert!(e.contains("parameter 1 'k'") && e.contains("lower bound") && e.contains("negative"), "{e}");
    let e = run(&param("od", "tube.outer_diameter", 0.01, 0.1, false).replace("kind = \"system\"\n", "kind = \"geometry\"\n").replace("factor = false\n", ""), &meas);
    assert!(e.contains("kind = \"system\""), "{e}");
    let empty = write("m_empty.toml", "units = \"SI\"\n");
    let e = run(&param("k", "connector.hand_arm.stiffness[0]", 1.2e4, 4.8e4, false), &empty);
    assert!(e.contains("m_empty.toml") && e.contains("no [[mode]]"), "{e}");
    let badshape = write("m_shape.toml", "units = \"SI\"\nsensors = [\"tip_y\"]\n[[mode]]\nfrequency_hz = 3.3\nshape = [1.0, 2.0]\n");
    let e = run(&param("k", "connector.hand_arm.stiffness[0]", 1.2e4, 4.8e4, false), &badshape);
    assert!(e.contains("m_shape.toml") && e.contains("mode 1") && e.contains("sensors"), "{e}");
}
