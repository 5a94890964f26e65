//! System updating from a UFF measurement (issue 6, items 1 and 4): measured modes as
//! dataset 55 with node coordinates (dataset 15, in mm per dataset 164, one node in a rotated
//! displacement system of dataset 18) are mapped to the system's sensors by position, or by a
//! map file, and the update pairs by MAC at the mapped sensors.
//!
//! The system is a chain of three rigid bodies on springs (18 DOFs: each evaluation costs
//! milliseconds, so the test exercises the mapping and the update path, not the reduction).
//! The "measurement" is the same system with three parameters changed, solved by
//! `synthetic_measurement` at points on the bodies and written by the UFF writer; the nodes
//! sit 3.3-3.7 mm off the sensor positions (the distances are checked exactly) and one extra
//! node 1.7 m away. Since the data is exact up to the UFF's printed precision (dataset 55
//! records 8 and 10 are E13.5: 6 significant digits), the parameters must come back to that
//! order: 1e-3 relative is asserted (the fit reaches ~1e-5).

use rotorcms::ema::uff::{CoordinateSystem, CoordinateSystems, Dataset, Mode55, Node, Nodes, Units, write_uff};
use rotorcms::updating::measured::parse_measurement_toml;
use rotorcms::updating::system::{SystemUpdateResult, correlate_system_command, format_system_update, synthetic_measurement, update_system_command_mapped};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("updating_system_uff");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn write(name: &str, text: &str) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The chain: ground -c1- b1 -c2- b2 -c3- b3 along z, anisotropic so that no two modes are
/// double. `c1_kx`, `c2_ky`, `b3_mass` are the updated parameters.
fn system_text(c1_kx: f64, c2_ky: f64, b3_mass: f64, extra_sensors: &str) -> String {
    format!(
        r#"units = "SI"
name = "three rigid bodies on springs"
[operating]
speed_range_rpm = [0.0, 1000.0]
reference = "rotor"
[analysis]
modes = 18
[[frame]]
name = "rotor"
spin_axis = [0.0, 0.0, 1.0]
[[rigid_body]]
name = "b1"
frame = "rotor"
mass = 2.0
centre = [0.0, 0.0, 0.125]
inertia = [0.012, 0.010, 0.006, 0.0, 0.0, 0.0]
[[rigid_body]]
name = "b2"
frame = "rotor"
mass = 1.5
centre = [0.0, 0.0, 0.375]
inertia = [0.009, 0.008, 0.004, 0.0, 0.0, 0.0]
[[rigid_body]]
name = "b3"
frame = "rotor"
mass = {b3_mass:e}
centre = [0.0, 0.0, 0.625]
inertia = [0.007, 0.006, 0.003, 0.0, 0.0, 0.0]
[[connector]]
name = "c1"
a = "ground"
b = "b1"
at = [0.0, 0.0, 0.0]
law = "linear"
stiffness = [{c1_kx:e}, 1.6e6, 4.0e6, 3.0e4, 2.5e4, 1.0e4]
damping = [30.0, 30.0, 60.0, 0.5, 0.5, 0.2]
[[connector]]
name = "c2"
a = "b1"
b = "b2"
at = [0.0, 0.0, 0.25]
law = "linear"
stiffness = [0.9e6, {c2_ky:e}, 3.0e6, 2.0e4, 1.8e4, 0.7e4]
damping = [20.0, 20.0, 40.0, 0.4, 0.4, 0.1]
[[connector]]
name = "c3"
a = "b2"
b = "b3"
at = [0.0, 0.0, 0.5]
law = "linear"
stiffness = [0.7e6, 0.5e6, 2.0e6, 1.5e4, 1.2e4, 0.5e4]
[[sensor]]
name = "b1_x"
point = "b1"
at = [0.05, 0.0, 0.125]
direction = [1.0, 0.0, 0.0]
[[sensor]]
name = "b1_y"
point = "b1"
at = [0.05, 0.0, 0.125]
direction = [0.0, 1.0, 0.0]
[[sensor]]
name = "b2_minus_y"
point = "b2"
at = [0.0, 0.05, 0.375]
direction = [0.0, -1.0, 0.0]
[[sensor]]
name = "b2_z"
point = "b2"
at = [0.0, 0.05, 0.375]
direction = [0.0, 0.0, 1.0]
[[sensor]]
name = "b3_x"
point = "b3"
at = [0.0, 0.0, 0.7]
direction = [1.0, 0.0, 0.0]
[[sensor]]
name = "b3_y_rel"
point = "b3"
at = [0.0, 0.0, 0.7]
direction = [0.0, 1.0, 0.0]
relative_to = "b1"
[[sensor]]
name = "b3_y"
point = "b3"
at = [0.0, 0.0, 0.7]
direction = [0.0, 1.0, 0.0]
{extra_sensors}"#
    )
}

const NOMINAL: (f64, f64, f64) = (1.2e6, 0.6e6, 1.0);
const TRUTH: (f64, f64, f64) = (1.38e6, 0.54e6, 1.08);

/// A measured point: (node, body, exact point, node offset in mm, displacement system).
type Point = (u64, &'static str, [f64; 3], [f64; 3], i64);

const POINTS: &[Point] = &[
    (101, "b1", [0.05, 0.0, 0.125], [3.0, -2.0, 1.0], 1),
    (102, "b2", [0.0, 0.05, 0.375], [-2.0, 2.0, 2.0], 5),
    (103, "b3", [0.0, 0.0, 0.7], [1.0, 1.0, -3.0], 1),
    (999, "b3", [0.0, 0.0, 0.7], [1000.0, 1000.0, 1000.0], 1),
];

/// The truth system's modes `which` with shapes at every measured point in x, y, z (in the
/// order of POINTS), then at the hammer point (last value).
fn truth_modes(name: &str, which: &[usize]) -> rotorcms::updating::UpdateMeasurement {
    let mut extra = String::new();
    let mut names = Vec::new();
    for (node, body, p, _, _) in POINTS {
        for (c, d) in ["x", "y", "z"].iter().zip(["[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]", "[0.0, 0.0, 1.0]"]) {
            let n = format!("u{node}_{c}");
            extra += &format!("[[sensor]]\nname = \"{n}\"\npoint = \"{body}\"\nat = [{}, {}, {}]\ndirection = {d}\n", p[0], p[1], p[2]);
            names.push(n);
        }
    }
    // An impact point off the axis, hit obliquely: every mode (torsion and axial included) moves it.
    extra += "[[sensor]]\nname = \"hammer\"\npoint = \"b3\"\nat = [0.03, 0.02, 0.7]\ndirection = [0.57735, 0.57735, 0.57735]\n";
    names.push("hammer".into());
    let truth = system_text(TRUTH.0, TRUTH.1, TRUTH.2, &extra);
    let sys_path = write(&format!("truth_{name}.toml"), &truth);
    let meas = synthetic_measurement(&truth, &sys_path, &tmp("cache"), &names, which, None).unwrap();
    parse_measurement_toml(&meas, Path::new("synthetic.toml")).unwrap()
}

/// Components of mode `m` at point `i` in the node's displacement system (system 5 has axes
/// (y, -x, z)).
fn local(m: &rotorcms::ema::MeasuredMode, i: usize) -> [f64; 3] {
    let u: Vec<f64> = (0..3).map(|c| m.shape[3 * i + c].re).collect();
    if POINTS[i].4 == 5 { [u[1], -u[0], u[2]] } else { [u[0], u[1], u[2]] }
}

/// Datasets 164 (mm; left out when `mm_units` is false: a file in mm read as metres), 18
/// (system 5 = rotated 90 deg about z: local x = global y) and 15 (the nodes, in mm).
fn geometry_datasets(mm_units: bool) -> Vec<Dataset> {
    let mut ds = Vec::new();
    if mm_units {
        ds.push(Dataset::Units(Units { code: 5, description: b"mm (milli-newton)".to_vec(), temperature_mode: 2, length: 1000.0, force: 1000.0, temperature: 1.0, temperature_offset: 273.15 }));
    }
    ds.push(Dataset::CoordinateSystems(CoordinateSystems {
        format: 18,
        part_uid: 0,
        part_name: Vec::new(),
        systems: vec![CoordinateSystem { id: 5, kind: 0, ref_cs: 1, color: 8, method: 1, name: b"rotated 90 deg about z".to_vec(), data: vec![0.0, 0.0, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0, 100.0] }],
    }));
    ds.push(Dataset::Nodes(Nodes {
        format: 15,
        nodes: POINTS.iter().map(|(id, _, p, o, cs)| Node { id: *id, def_cs: 1, disp_cs: *cs, color: 1, xyz: [0, 1, 2].map(|k| 1e3 * p[k] + o[k]) }).collect(),
    }));
    ds
}

/// Write the "measured" UFF: modes `which` of the truth system as dataset 55 (x, y, z per node
/// in its displacement system) after the geometry datasets. Returns the path.
fn write_measured_uff(name: &str, which: &[usize], mm_units: bool) -> PathBuf {
    let meas = truth_modes(name, which);
    let mut ds = geometry_datasets(mm_units);
    for (k, m) in meas.modes.modes.iter().enumerate() {
        let values = (0..POINTS.len()).map(|i| local(m, i).iter().map(|&x| num_complex::Complex64::new(x, 0.0)).collect()).collect();
        ds.push(Dataset::Modes55(Mode55 {
            id_lines: [b"synthetic modes".to_vec(), b"three rigid bodies".to_vec(), b"".to_vec(), b"".to_vec(), b"".to_vec()],
            model_type: 1,
            analysis_type: 2,
            data_characteristic: 2,
            specific_data_type: 8,
            data_type: 2,
            ndv: 3,
            int_data: vec![1, k as i64 + 1],
            real_data: vec![m.frequency_hz, 1.0, m.damping_ratio.unwrap_or(0.0), 0.0],
            nodes: POINTS.iter().map(|p| p.0).collect(),
            values,
        }));
    }
    let p = tmp(name);
    write_uff(&p, &ds, false).unwrap();
    p
}

fn params_file(name: &str) -> PathBuf {
    let mut s = String::from("units = \"SI\"\n[options]\nmac_min = 0.8\n\n");
    for (name, path, lo, hi) in [("c1 k_x", "connector.c1.stiffness[0]", 0.6e6, 2.4e6), ("c2 k_y", "connector.c2.stiffness[1]", 0.3e6, 1.2e6), ("b3 mass", "rigid_body.b3.mass", 0.5, 2.0)] {
        s += &format!("[[parameter]]\nname = \"{name}\"\nkind = \"system\"\npath = \"{path}\"\nlower = {lo:e}\nupper = {hi:e}\n\n");
    }
    write(name, &s)
}

fn check_recovered(r: &SystemUpdateResult, text: &str) {
    assert_eq!(r.pairing, "mac", "{text}");
    for (p, truth) in r.base.parameters.iter().zip([TRUTH.0, TRUTH.1, TRUTH.2]) {
        let e = (p.r#final / truth - 1.0).abs();
        assert!(e < 1e-3, "{}: {} vs truth {truth} ({:.4} %)\n{text}", p.name, p.r#final, 100.0 * e);
    }
    assert!(r.base.rms_error_pct_before > 1.0, "the start must be off: {text}");
    assert!(r.base.rms_error_pct_after < 1e-3, "{text}");
    for p in &r.system_pairs {
        assert!(p.mac_after.unwrap() > 0.9999, "{text}");
    }
}

#[test]
fn uff_modes_mapped_by_position_and_by_map_file_recover_the_parameters() {
    let cache = tmp("cache");
    let system = write("nominal.toml", &system_text(NOMINAL.0, NOMINAL.1, NOMINAL.2, ""));
    let which: Vec<usize> = (0..10).collect();
    let uff = write_measured_uff("measured.uff", &which, true);
    let params = params_file("params.toml");
    let json = tmp("result.json");
    let _ = std::fs::remove_file(&json);

    // By position (default tolerance 10 mm).
    let r = update_system_command_mapped(&system, &uff, &params, None, Some(&json), &cache).unwrap();
    let text = format_system_update(&r);
    println!("{text}");
    check_recovered(&r, &text);
    let m = r.sensor_map.as_ref().expect("a UFF measurement reports its mapping");
    assert_eq!(m.method, "position");
    assert!((m.length_unit_m - 1e-3).abs() < 1e-18, "{text}");
    let got: Vec<(i64, i64, &str, f64)> = m.mapped.iter().map(|d| (d.node, d.direction, d.sensor.as_str(), d.sign)).collect();
    let want = vec![(101, 1, "b1_x", 1.0), (101, 2, "b1_y", 1.0), (102, 1, "b2_minus_y", -1.0), (102, 3, "b2_z", 1.0), (103, 1, "b3_x", 1.0), (103, 2, "b3_y", 1.0)];
    assert_eq!(got, want, "{text}");
    // Distances: the node offsets (mm) exactly (dataset 15 is written at full precision).
    let dist = |o: [f64; 3]| 1e-3 * (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
    let expect = [dist(POINTS[0].3), dist(POINTS[0].3), dist(POINTS[1].3), dist(POINTS[1].3), dist(POINTS[2].3), dist(POINTS[2].3)];
    for (d, e) in m.mapped.iter().zip(expect) {
        assert!((d.distance_m.unwrap() - e).abs() < 1e-12, "node {} {}: {:?} vs {e}\n{text}", d.node, d.direction, d.distance_m);
    }
    assert!(text.contains("distance 3.74 mm") && text.contains("distance 3.46 mm") && text.contains("distance 3.32 mm"), "{text}");
    // Skipped: the far node's three DOFs, the z of nodes 101/103, node 102's local y
    // (global -x, no sensor on that axis there); the relative twin of b3_y is noted.
    let notes = m.notes.join("\n");
    for n in ["node 999 +1", "node 999 +2", "node 999 +3", "node 101 +3", "node 103 +3", "node 102 +2", "b3_y_rel"] {
        assert!(notes.contains(n), "note on {n} missing:\n{notes}");
    }
    assert_eq!(r.sensors, vec!["b1_x", "b1_y", "b2_minus_y", "b2_z", "b3_x", "b3_y"]);
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["sensor_map"]["mapped"].as_array().map(|a| a.len()), Some(6));
    assert!(v["sensor_map"]["mapped"][0]["distance_m"].as_f64().is_some());

    // By map file: the same DOFs named explicitly (node 102 direction -1: b2_minus_y reads
    // along -y = minus the node's local x), in the file's order. (Leaving b2_z out fails the
    // MAC pairing of the axial mode at 113 Hz: no mapped sensor sees it.)
    let map = write(
        "map.toml",
        "[[map]]\nnode = 103\ndirection = 2\nsensor = \"b3_y\"\n[[map]]\nnode = 102\ndirection = -1\nsensor = \"b2_minus_y\"\n[[map]]\nnode = 101\ndirection = 1\nsensor = \"b1_x\"\n[[map]]\nnode = 101\ndirection = 2\nsensor = \"b1_y\"\n[[map]]\nnode = 103\ndirection = 1\nsensor = \"b3_x\"\n[[map]]\nnode = 102\ndirection = 3\nsensor = \"b2_z\"\n",
    );
    let r2 = update_system_command_mapped(&system, &uff, &params, Some(&map), None, &cache).unwrap();
    let text2 = format_system_update(&r2);
    println!("{text2}");
    check_recovered(&r2, &text2);
    let m2 = r2.sensor_map.as_ref().unwrap();
    assert_eq!(m2.method, "map file");
    assert_eq!(m2.mapped[1].sign, -1.0);
    assert_eq!(r2.sensors, vec!["b3_y", "b2_minus_y", "b1_x", "b1_y", "b3_x", "b2_z"]);
    assert!((m2.mapped[0].distance_m.unwrap() - dist(POINTS[2].3)).abs() < 1e-12);
    assert!(m2.notes.iter().any(|n| n.contains("node 999 +1") && n.contains("not in the map file")), "{:?}", m2.notes);

    // Correlation of the nominal system with the same file: MAC pairing at the mapped sensors.
    let c = correlate_system_command(&system, &uff, None, &cache).unwrap();
    println!("{c}");
    assert!(c.contains("pairing by mac") && c.contains("b2_minus_y") && c.contains("distance 3.46 mm"), "{c}");
    assert_eq!(c.lines().filter(|l| l.trim_start().starts_with(|ch: char| ch.is_ascii_digit())).count(), which.len(), "{c}");
}

#[test]
fn uff_nodes_that_map_to_no_sensor_are_an_error_naming_file_and_nodes() {
    let cache = tmp("cache");
    let system = write("nominal_bad.toml", &system_text(NOMINAL.0, NOMINAL.1, NOMINAL.2, ""));
    // Coordinates in mm without dataset 164: read as metres, every node is metres away.
    let uff = write_measured_uff("measured_no_units.uff", &[0, 1, 2], false);
    let params = params_file("params_bad.toml");
    let json = tmp("bad.json");
    let _ = std::fs::remove_file(&json);
    let e = format!("{:#}", update_system_command_mapped(&system, &uff, &params, None, Some(&json), &cache).unwrap_err());
    assert!(e.contains("measured_no_units.uff") && e.contains("no measured DOF maps") && e.contains("node 101 at [53.0000, -2.0000, 126.0000] m (nearest sensor 'b3_x' at 136.063 m)") && e.contains("node 999"), "{e}");
    assert!(!json.exists(), "nothing is written on error");
    // The CLI: non-zero exit, the same message, no panic.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rotorcms"))
        .args(["update".as_ref(), system.as_os_str(), "--measured".as_ref(), uff.as_os_str(), "--params".as_ref(), params.as_os_str(), "--cache".as_ref(), cache.as_os_str()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && out.status.code() != Some(101), "{stderr}");
    assert!(stderr.contains("measured_no_units.uff") && stderr.contains("node 101 at") && !stderr.contains("panicked"), "{stderr}");
    let e = format!("{:#}", correlate_system_command(&system, &uff, None, &cache).unwrap_err());
    assert!(e.contains("measured_no_units.uff") && e.contains("node 101"), "{e}");
    // The map file fixes the unit; a map naming an unknown sensor or DOF names the map file.
    let units = write("units_map.toml", "uff_length_unit = 0.001\ntolerance = 0.005\n");
    let c = correlate_system_command(&system, &uff, Some(&units), &cache).unwrap();
    assert!(c.contains("tolerance 5.00 mm") && c.contains("b3_x"), "{c}");
    let bad = write("bad_map.toml", "[[map]]\nnode = 101\ndirection = 1\nsensor = \"no_such\"\n");
    let e = format!("{:#}", correlate_system_command(&system, &uff, Some(&bad), &cache).unwrap_err());
    assert!(e.contains("bad_map.toml") && e.contains("map entry 1") && e.contains("no_such") && e.contains("b1_x"), "{e}");
    let bad = write("bad_map2.toml", "[[map]]\nnode = 55\ndirection = 1\nsensor = \"b1_x\"\n");
    let e = format!("{:#}", correlate_system_command(&system, &uff, Some(&bad), &cache).unwrap_err());
    assert!(e.contains("bad_map2.toml") && e.contains("node 55") && e.contains("measured_no_units.uff"), "{e}");
    let bad = write("bad_map3.toml", "[[map]]\nnode = 101\ndirection = 4\nsensor = \"b1_x\"\n");
    let e = format!("{:#}", correlate_system_command(&system, &uff, Some(&bad), &cache).unwrap_err());
    assert!(e.contains("bad_map3.toml") && e.contains("direction 4"), "{e}");
    let bad = write("bad_map4.toml", "[[map]]\nnode = 101\ndirection = 1\nsensr = \"b1_x\"\n");
    let e = format!("{:#}", correlate_system_command(&system, &uff, Some(&bad), &cache).unwrap_err());
    assert!(e.contains("bad_map4.toml:4"), "{e}");
}

/// Receptance FRFs (dataset 58, 5-300 Hz at 0.01 Hz) of the truth system's ten modes from
/// the hammer point to seven responses, one of them along -x (node 103 direction -1) and one at
/// the far node: identified by pLSCF (`read_measured`), mapped by position, updated.
#[test]
fn uff_frfs_identified_mapped_and_updated() {
    let cache = tmp("cache");
    let system = write("nominal_frf.toml", &system_text(NOMINAL.0, NOMINAL.1, NOMINAL.2, ""));
    let which: Vec<usize> = (0..10).collect();
    let meas = truth_modes("frf", &which);
    let outputs: [(usize, i64, i64); 7] = [(0, 1, 1), (0, 2, 1), (1, 1, 1), (1, 3, 1), (2, 1, -1), (2, 2, 1), (3, 1, 1)];
    let (f0, df, n) = (5.0, 0.01, 29501);
    let mut ds = geometry_datasets(true);
    for &(i, c, sign) in &outputs {
        let data: Vec<num_complex::Complex64> = (0..n)
            .map(|k| {
                let w = 2.0 * std::f64::consts::PI * (f0 + k as f64 * df);
                meas.modes
                    .modes
                    .iter()
                    .map(|m| {
                        let wr = 2.0 * std::f64::consts::PI * m.frequency_hz;
                        let z = m.damping_ratio.unwrap();
                        let psi_o = sign as f64 * local(m, i)[(c - 1) as usize];
                        let psi_h = m.shape.last().unwrap().re;
                        num_complex::Complex64::new(psi_o * psi_h, 0.0) / num_complex::Complex64::new(wr * wr - w * w, 2.0 * z * wr * w)
                    })
                    .sum()
            })
            .collect();
        let mut f = rotorcms::ema::uff::Function58::new_even(f0, df, data, true);
        f.rsp_node = POINTS[i].0 as i64;
        f.rsp_dir = sign * c;
        f.ref_node = 900;
        f.ref_dir = 1;
        f.axes[1].data_type = 8;
        ds.push(Dataset::Function58(f));
    }
    let uff = tmp("frf.uff");
    write_uff(&uff, &ds, true).unwrap();
    let params = params_file("params_frf.toml");
    let r = update_system_command_mapped(&system, &uff, &params, None, None, &cache).unwrap();
    let text = format_system_update(&r);
    println!("{text}");
    let m = r.sensor_map.as_ref().unwrap();
    let got: Vec<(i64, i64, &str, f64)> = m.mapped.iter().map(|d| (d.node, d.direction, d.sensor.as_str(), d.sign)).collect();
    assert_eq!(got, vec![(101, 1, "b1_x", 1.0), (101, 2, "b1_y", 1.0), (102, 1, "b2_minus_y", -1.0), (102, 3, "b2_z", 1.0), (103, -1, "b3_x", -1.0), (103, 2, "b3_y", 1.0)], "{text}");
    assert!(m.notes.iter().any(|n| n.contains("node 999 +1")), "{text}");
    assert_eq!(r.base.pairs.len(), which.len(), "all ten modes identified: {text}");
    for (p, truth) in r.base.parameters.iter().zip([TRUTH.0, TRUTH.1, TRUTH.2]) {
        let e = (p.r#final / truth - 1.0).abs();
        assert!(e < 1e-3, "{}: {} vs truth {truth} ({:.4} %)\n{text}", p.name, p.r#final, 100.0 * e);
    }
    for p in &r.system_pairs {
        assert!(p.mac_after.unwrap() > 0.999, "{text}");
    }
}
