//! The public JSON contract of the system commands (`campbell`, `modes`, `frf`), checked
//! through the binary on SDLL141A (simply supported spinning shaft from solids), with
//! independent references: Code_Aster SDLL141A frequencies for the critical speed and
//! beam theory for the static mid-span receptance.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(rel)
}

/// Superelement cache shared by the tests of this file (atomic writes: concurrent builds of
/// the same entry are safe).
fn cache() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("system_cli_cache")
}

fn out_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("system_cli_out_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run rotorcms with `args` plus `--cache`, require exit 0, return stdout.
fn run_ok(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_rotorcms")).args(args).arg("--cache").arg(cache()).output().expect("run rotorcms");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "rotorcms {args:?} failed:\n{stderr}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn assert_png(p: &Path) {
    let b = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(b.len() > 1000, "{}: only {} bytes", p.display(), b.len());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}: not a PNG", p.display());
}

fn arr<'a>(v: &'a Value, key: &str) -> &'a Vec<Value> {
    v[key].as_array().unwrap_or_else(|| panic!("`{key}` is not an array in {v}"))
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

/// Code_Aster SDLL141A (analytic Timoshenko): first pair at rest 122.291 Hz, forward branch
/// 125.318 Hz at 1e4 rad/s.
const F1_REST_HZ: f64 = 122.291;
const F1_FWD_TOP_HZ: f64 = 125.318;

#[test]
fn campbell_json_contract_and_first_forward_critical_speed() {
    let dir = out_dir();
    let (json, png) = (dir.join("campbell.json"), dir.join("campbell.png"));
    let sys = data("rotors/sdll141a/system.toml");
    // Grid: 0..20000 rpm in 500 rpm steps brackets the first critical (~7350 rpm).
    let (from, to, n) = (0.0, 20000.0, 41usize);
    run_ok(&["campbell", sys.to_str().unwrap(), "--speeds", "0:20000:41", "--json", json.to_str().unwrap(), "--png", png.to_str().unwrap()]);
    let v = read_json(&json);
    let speeds: Vec<f64> = arr(&v, "speeds_rpm").iter().map(num).collect();
    assert_eq!(speeds.len(), n);
    for (i, s) in speeds.iter().enumerate() {
        let want = from + (to - from) * i as f64 / (n - 1) as f64;
        assert!((s - want).abs() < 1e-9 * to, "speeds_rpm[{i}] = {s}, want {want}");
    }
    let modes = arr(&v, "modes");
    assert!(modes.len() >= 2, "only {} branches", modes.len());
    for (j, m) in modes.iter().enumerate() {
        for key in ["frequencies_hz", "whirl", "damping_ratio"] {
            assert_eq!(arr(m, key).len(), n, "modes[{j}].{key} length");
        }
        assert!(arr(m, "whirl").iter().all(|w| w.is_string()), "modes[{j}].whirl holds non-strings");
    }
    let crit = arr(&v, "critical_speeds");
    for c in crit {
        assert!(c["order"].is_string() && c["rpm"].is_number(), "critical speed {c}");
        let m = c["mode"].as_u64().unwrap_or_else(|| panic!("critical speed {c}: mode is not an index")) as usize;
        assert!(m < modes.len(), "critical speed {c}: branch {m} of {}", modes.len());
    }
    // The 1x crossings on a forward-whirling branch.
    let step = (to - from) / (n - 1) as f64;
    let fwd: Vec<&Value> = crit
        .iter()
        .filter(|c| c["order"] == "1x shaft")
        .filter(|c| {
            let m = &modes[c["mode"].as_u64().unwrap() as usize];
            let k = ((num(&c["rpm"]) - from) / step).round() as usize;
            arr(m, "whirl").get(k.min(n - 1)).is_some_and(|w| w == "forward")
        })
        .collect();
    assert!(!fwd.is_empty(), "no 1x shaft crossing of a forward branch in {crit:?}");
    let c = fwd.iter().min_by(|a, b| num(&a["rpm"]).total_cmp(&num(&b["rpm"]))).unwrap();
    let rpm = num(&c["rpm"]);
    let f: Vec<f64> = arr(&modes[c["mode"].as_u64().unwrap() as usize], "frequencies_hz").iter().map(num).collect();
    // Independently: the grid interval where 60 f(s) - s changes sign must hold the crossing,
    // and there rpm = 60 f(rpm) to within what f changes over one grid step.
    let k = (0..n - 1).find(|&k| (60.0 * f[k] - speeds[k]) * (60.0 * f[k + 1] - speeds[k + 1]) <= 0.0).expect("the forward branch never meets the 1x line");
    assert!(rpm >= speeds[k] - 1e-6 && rpm <= speeds[k + 1] + 1e-6, "critical {rpm} rpm outside the bracketing interval [{}, {}]", speeds[k], speeds[k + 1]);
    let t = (rpm - speeds[k]) / step;
    let f_at = f[k] + t * (f[k + 1] - f[k]);
    let tol = 60.0 * (f[k + 1] - f[k]).abs() + 1e-6 * rpm;
    assert!((rpm - 60.0 * f_at).abs() <= tol, "critical {rpm} rpm vs 60 f = {} rpm (tol {tol})", 60.0 * f_at);
    // Against Code_Aster: the forward frequency is linear enough in speed between its values
    // at rest and at 1e4 rad/s, so the 1x crossing is s = 60 f0 / (1 - 60 b).
    let b = (F1_FWD_TOP_HZ - F1_REST_HZ) / (1e4 * 60.0 / std::f64::consts::TAU);
    let s_ref = 60.0 * F1_REST_HZ / (1.0 - 60.0 * b);
    let e = (rpm - s_ref) / s_ref;
    println!("first forward critical {rpm:.1} rpm, Code_Aster-based {s_ref:.1} rpm ({:+.3} %)", 100.0 * e);
    assert!(e.abs() < 0.01, "first forward critical {rpm:.1} rpm vs {s_ref:.1} rpm: {:+.2} %", 100.0 * e);
    assert_png(&png);
}

#[test]
fn modes_json_contract() {
    let dir = out_dir();
    let (json, pngs) = (dir.join("modes.json"), dir.join("modes_png"));
    let sys = data("rotors/sdll141a/system.toml");
    run_ok(&["modes", sys.to_str().unwrap(), "--json", json.to_str().unwrap(), "--png", pngs.to_str().unwrap()]);
    let v = read_json(&json);
    let modes = arr(&v, "modes");
    assert!(!modes.is_empty());
    for (j, m) in modes.iter().enumerate() {
        assert!(m["frequency_hz"].is_number(), "modes[{j}].frequency_hz");
        let ty = m["type"].as_str().unwrap_or_else(|| panic!("modes[{j}].type"));
        assert!(["lateral", "axial", "torsional", "rigid"].contains(&ty), "modes[{j}].type = {ty}");
        for key in ["strain_energy", "kinetic_energy"] {
            let shares = arr(m, key);
            // [name, share] pairs, largest first; shares below 0.5 % are left out, so they
            // sum to 1 less what was left out.
            let vals: Vec<f64> = shares
                .iter()
                .map(|p| {
                    let p = p.as_array().unwrap_or_else(|| panic!("modes[{j}].{key}: {p} is not a pair"));
                    assert!(p.len() == 2 && p[0].is_string(), "modes[{j}].{key}: {p:?}");
                    num(&p[1])
                })
                .collect();
            assert!(!vals.is_empty(), "modes[{j}].{key} is empty");
            assert!(vals.windows(2).all(|w| w[0] >= w[1]) && vals.iter().all(|&x| x >= 0.005 && x <= 1.0 + 1e-9), "modes[{j}].{key}: {vals:?}");
            let sum: f64 = vals.iter().sum();
            assert!(sum <= 1.0 + 1e-9 && sum > 0.95, "modes[{j}].{key} shares sum to {sum}");
        }
    }
    // First bending pair at rest against Code_Aster (1 %, as the rotor benchmarks).
    let lat: Vec<f64> = modes.iter().filter(|m| m["type"] == "lateral").map(|m| num(&m["frequency_hz"])).collect();
    assert!(lat.len() >= 2, "fewer than 2 lateral modes");
    for f in &lat[..2] {
        assert!((f - F1_REST_HZ).abs() / F1_REST_HZ < 0.01, "first lateral pair {f} Hz vs {F1_REST_HZ} Hz");
    }
    let written: Vec<PathBuf> = std::fs::read_dir(&pngs).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "png")).collect();
    assert!(!written.is_empty(), "no mode PNG in {}", pngs.display());
    for p in &written {
        assert_png(p);
    }
}

/// Static receptance at mid-span of the simply supported shaft against beam theory.
///
/// Euler-Bernoulli: L^3 / (48 E I). The solid model is also compliant in shear, so it must
/// lie slightly above that, close to Timoshenko: + L / (4 kappa G A), kappa = 6(1+nu)/(7+6nu)
/// (Cowper, solid circle), +0.7 % here. The remaining difference is 3D: the load is spread
/// over the mid-span section and the supports act on the end-face centres through
/// distributing couplings.
#[test]
fn frf_json_contract_and_static_receptance() {
    let dir = out_dir();
    let (json, png) = (dir.join("frf.json"), dir.join("frf.png"));
    let sys = data("system_bad/midspan_system.toml");
    let points = 10usize;
    // 0.25..4.75 Hz, far below the first mode (122 Hz): dynamic amplification (f/f1)^2 < 2e-3.
    run_ok(&[
        "frf", sys.to_str().unwrap(), "--in", "mid_y", "--out", "mid_y", "--fmax", "5", "--points", "10", "--compare-without", "pin_b",
        "--json", json.to_str().unwrap(), "--png", png.to_str().unwrap(),
    ]);
    let v = read_json(&json);
    let freqs: Vec<f64> = arr(&v, "frequencies_hz").iter().map(num).collect();
    assert_eq!(freqs.len(), points);
    assert!((freqs[0] - 0.25).abs() < 1e-12 && freqs.windows(2).all(|w| w[1] > w[0]), "{freqs:?}");
    let curves = arr(&v, "curves");
    assert_eq!(curves.len(), 2, "as modelled + without pin_b");
    for c in curves {
        assert_eq!(arr(c, "re").len(), points);
        assert_eq!(arr(c, "im").len(), points);
    }
    let re0 = num(&arr(&curves[0], "re")[0]);
    let im0 = num(&arr(&curves[0], "im")[0]);
    let (e, nu, d, l): (f64, f64, f64, f64) = (2e11, 0.3, 0.05, 0.9);
    let i = std::f64::consts::PI * d.powi(4) / 64.0;
    let a = std::f64::consts::PI * d * d / 4.0;
    let kappa = 6.0 * (1.0 + nu) / (7.0 + 6.0 * nu);
    let euler = l.powi(3) / (48.0 * e * i);
    let timo = euler + l / (4.0 * kappa * e / (2.0 * (1.0 + nu)) * a);
    let (ee, et) = ((re0 - euler) / euler, (re0 - timo) / timo);
    println!("static receptance {re0:.5e} m/N: Euler {euler:.5e} ({:+.3} %), Timoshenko {timo:.5e} ({:+.3} %)", 100.0 * ee, 100.0 * et);
    assert!(ee > 0.0 && ee < 0.02, "vs Euler-Bernoulli: {:+.3} % (want 0..2 %, shear adds compliance)", 100.0 * ee);
    assert!(et.abs() < 0.01, "vs Timoshenko: {:+.3} %", 100.0 * et);
    assert!(im0.abs() < 1e-6 * re0.abs(), "undamped model: im {im0:e} at {} Hz", freqs[0]);
    assert_png(&png);

    // Mobility is i w times the receptance.
    let jm = dir.join("frf_mobility.json");
    run_ok(&["frf", sys.to_str().unwrap(), "--in", "mid_y", "--out", "mid_y", "--fmax", "5", "--points", "10", "--kind", "mobility", "--json", jm.to_str().unwrap()]);
    let vm = read_json(&jm);
    let w0 = std::f64::consts::TAU * freqs[0];
    let mim = num(&arr(&arr(&vm, "curves")[0], "im")[0]);
    assert!((mim - w0 * re0).abs() < 1e-9 * (w0 * re0).abs(), "mobility im {mim:e} vs w H = {:e}", w0 * re0);
}
