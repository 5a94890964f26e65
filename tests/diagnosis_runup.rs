//! Run-up diagnosis (issue 7, system level in a run-up): a linear run-up of the default
//! machine with a withheld added imbalance on the reference rotor must be diagnosed as that
//! imbalance (amount and angle back), and the run-up of the nominal machine as "no
//! unmodelled effect". The "measurement" comes from `system::runup::simulate` (the
//! generalized-alpha run-up of `rotorcms runup`), the diagnosis integrates its own Newmark
//! scheme along the measured angle, so the check is independent of the diagnosis' own
//! integrator. Imbalance and misalignment are the candidates (both 1x loads on the shaft:
//! the confusable pair). Nothing depends on the file's current imbalance, damping or tumble
//! values: the withheld imbalance is defined relative to the file's own.

use num_complex::Complex64 as C64;
use rotorcms::diagnosis::bench::Rng;
use rotorcms::diagnosis::system::runup::{Command, RunupData, RunupDiagnoseOptions, RunupEffect, diagnose_runup, planes, read_runup_data, write_runup_data};
use rotorcms::system::commands::{SystemOptions, solve, solve_loaded};
use rotorcms::system::runup::{RunupOptions, simulate};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("diagnosis_runup").join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run-up data of a run as `rotorcms runup` writes it, with 2 % white noise on the sensors
/// and a 1 % gain error per sensor.
fn measure(r: &rotorcms::system::runup::RunupResult, names: &[String], reference: &str, seed: u64, dir: &std::path::Path) -> RunupData {
    let mut rng = Rng::new(seed);
    let sensors = names
        .iter()
        .cloned()
        .zip(r.sensors.iter().map(|s| {
            let rms = (s.iter().map(|v| v * v).sum::<f64>() / s.len() as f64).sqrt();
            let g = 1.0 + 0.01 * rng.normal();
            s.iter().map(|v| g * v + 0.02 * rms * rng.normal()).collect()
        }))
        .collect();
    let c = Command { from_rpm: r.summary.rpm_range[0], to_rpm: r.summary.rpm_range[1], duration_s: r.summary.duration_s, hold_s: 0.0 };
    let d = RunupData { source: dir.join("runup.csv"), dt: r.dt_out, rpm: r.rpm_ref.clone(), angle: r.theta_ref.clone(), sensors, command: c, free_spin: false };
    write_runup_data(&d, reference, dir).unwrap();
    read_runup_data(dir, reference, names).unwrap()
}

#[test]
fn names_a_withheld_imbalance_and_nothing_on_the_nominal() {
    let system = root().join("substructures/coring_tool.toml");
    let cache = root().join("reductions/cache");
    let so = SystemOptions { cache_dir: cache.clone(), ..Default::default() };
    let mut s = solve(&system, &so, &|_: &str| {}).unwrap();
    let reference = s.model.frames[s.model.reference].name.clone();
    let names: Vec<String> = s.model.sensors.iter().map(|x| x.name.clone()).collect();
    let ro = RunupOptions { duration_s: 6.0, plots: false, ..Default::default() };
    let opts = RunupDiagnoseOptions { effects: vec![RunupEffect::Imbalance, RunupEffect::Misalignment], ..Default::default() };

    // Nominal: no effect.
    let r0 = simulate(&s, &ro).unwrap();
    let m0 = measure(&r0, &names, &reference, 1, &tmp("nominal"));
    let d0 = diagnose_runup(&system, &m0, &cache, &opts).unwrap();
    println!("{}", rotorcms::diagnosis::system::runup::format_runup_diagnosis(&d0));
    assert!(d0.diagnosis["effects"].as_array().unwrap().is_empty(), "nominal run-up: no effect expected, got {}", d0.diagnosis["effects"]);

    // Withheld: an added imbalance on the reference rotor's plane, 0.6 x the file's own
    // there (or 5e-5 kg m without one), turned by 100 degrees from it.
    let pl = planes(&s.model).into_iter().find(|p| p.name == reference).expect("a plane on the reference rotor");
    let u0: C64 = s.model.point_masses.iter().filter(|p| p.attach.body == pl.attach.body).map(|p| {
        let d = p.at - pl.centre;
        C64::new(p.mass * d.dot(&pl.ex), p.mass * d.dot(&pl.ey))
    }).sum();
    let u = if u0.norm() > 0.0 { u0 * C64::from_polar(0.6, 100f64.to_radians()) } else { C64::from_polar(5e-5, 1.0) };
    s.model.point_masses.push(pl.mass(u, "withheld"));
    let (sys, basis, _) = solve_loaded(&s.model, &so, &|_: &str| {}).unwrap();
    s.sys = sys;
    s.basis = basis;
    let r1 = simulate(&s, &ro).unwrap();
    let m1 = measure(&r1, &names, &reference, 2, &tmp("imbalance"));
    let d1 = diagnose_runup(&system, &m1, &cache, &opts).unwrap();
    println!("{}", rotorcms::diagnosis::system::runup::format_runup_diagnosis(&d1));
    let eff = d1.diagnosis["effects"].as_array().unwrap();
    assert_eq!(eff.len(), 1, "one effect: {eff:?}");
    assert_eq!(eff[0]["name"], "imbalance");
    assert_eq!(eff[0]["location"]["rotor"], reference.as_str());
    let amount = eff[0]["parameters"]["amount_kg_m"].as_f64().unwrap();
    let angle = eff[0]["parameters"]["angle_deg"].as_f64().unwrap();
    // Tolerances: the 1 % gain errors and the 2 % sample noise leave about 1 % on the fitted
    // unbalance; the added mass's own inertia (not in the diagnosed model) detunes the
    // resonance slightly. 5 % and 3 degrees are several times that.
    assert!((amount / u.norm() - 1.0).abs() < 0.05, "amount {amount:.4e} vs withheld {:.4e} kg m", u.norm());
    let da = (angle - u.arg().to_degrees() + 540.0).rem_euclid(360.0) - 180.0;
    assert!(da.abs() < 3.0, "angle {angle:.2} vs withheld {:.2} deg", u.arg().to_degrees());
    let shrink = d1.diagnosis["shrink_pct"].as_f64().unwrap();
    assert!(shrink > 80.0, "normalized residual shrank by {shrink:.1} %");
}

#[test]
fn run_up_data_without_the_angle_is_a_clear_error() {
    let dir = tmp("bad");
    let p = dir.join("runup.csv");
    std::fs::write(&p, "time [s],rpm_shaft [1/min],tip_y [m]\n0,1000,0\n0.001,1001,0\n0.002,1002,0\n0.003,1003,0\n0.004,1004,0\n0.005,1005,0\n0.006,1006,0\n0.007,1007,0\n0.008,1008,0\n0.009,1009,0\n0.010,1010,0\n0.011,1011,0\n0.012,1012,0\n0.013,1013,0\n0.014,1014,0\n0.015,1015,0\n0.016,1016,0\n").unwrap();
    let e = read_runup_data(&p, "shaft", &["tip_y".to_string()]).unwrap_err().to_string();
    assert!(e.contains("angle_shaft") && e.contains("runup.csv"), "{e}");
}

/// Bearing damping: the bearings carry a few percent of the crossed modes' damping, so
/// halving it moves the order tracks by about 1 %, the size of a sensor's calibration
/// error. The diagnosis fits one gain per sensor (1 % prior) and measures the tracks' noise
/// floor on orders no rotor excites; then a halved damping must be named with its factor.
#[test]
fn names_a_withheld_bearing_damping_change_beside_gain_errors() {
    let system = root().join("substructures/coring_tool.toml");
    let cache = root().join("reductions/cache");
    let text = std::fs::read_to_string(&system).unwrap();
    let base: toml::Table = toml::from_str(&text).unwrap();
    let (paths, _, _) = rotorcms::diagnosis::system::runup::factor_paths(&base, "hand");
    assert!(!paths.is_empty(), "the default machine has bearing damping fields");
    // Halve every bearing damping value through the file's own paths.
    let set: Vec<String> = paths
        .iter()
        .map(|p| {
            let mut it = p.split('.');
            let (_, name, field) = (it.next().unwrap(), it.next().unwrap(), it.next().unwrap());
            let c = base["connector"].as_array().unwrap().iter().find(|c| c["name"].as_str() == Some(name)).unwrap();
            let v = c[field].as_float().or_else(|| c[field].as_integer().map(|i| i as f64));
            match v {
                Some(v) => format!("{p}={}", 0.5 * v),
                None => {
                    let a: Vec<String> = c[field].as_array().unwrap().iter().map(|x| format!("{}", 0.5 * x.as_float().or(x.as_integer().map(|i| i as f64)).unwrap())).collect();
                    format!("{p}=[{}]", a.join(","))
                }
            }
        })
        .collect();
    let so = SystemOptions { cache_dir: cache.clone(), set, ..Default::default() };
    let s = solve(&system, &so, &|_: &str| {}).unwrap();
    let reference = s.model.frames[s.model.reference].name.clone();
    let names: Vec<String> = s.model.sensors.iter().map(|x| x.name.clone()).collect();
    let ro = RunupOptions { duration_s: 6.0, plots: false, ..Default::default() };
    let r = simulate(&s, &ro).unwrap();
    let m = measure(&r, &names, &reference, 3, &tmp("bearing_damping"));
    let opts = RunupDiagnoseOptions { effects: vec![RunupEffect::Imbalance, RunupEffect::BearingDamping], ..Default::default() };
    let d = diagnose_runup(&system, &m, &cache, &opts).unwrap();
    println!("{}", rotorcms::diagnosis::system::runup::format_runup_diagnosis(&d));
    let eff = d.diagnosis["effects"].as_array().unwrap();
    assert_eq!(eff.len(), 1, "one effect: {eff:?}");
    assert_eq!(eff[0]["name"], "bearing_damping");
    let f = eff[0]["parameters"]["factor"].as_f64().unwrap();
    // The bench's fits on this effect land within 1 % of the withheld factor; 5 % allows
    // for the 6 s ramp (fewer rows than the bench's 10 s).
    assert!((f / 0.5 - 1.0).abs() < 0.05, "factor {f:.4} vs withheld 0.5");
}
