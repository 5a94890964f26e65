//! Parameter studies on SDLL141A (simply supported spinning shaft from solids): design,
//! physics of the outputs, thread independence, resume, LHS reproducibility, bad files.
//!
//! References: Code_Aster SDLL141A first pair at rest 122.291 Hz (so the first forward
//! critical speed of the 1x order is just above 60 x 122.291 rpm); an independent complex
//! eigen-solution at the reported critical speed must hold a mode at rpm / 60 Hz.

use rotorcms::study::{self, Study, StudyOptions};
use std::path::{Path, PathBuf};

fn system() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/rotors/sdll141a/system.toml")
}

/// Superelement cache. Per test thread: the cache's temporary file names are per process, so
/// two tests of this binary must not reduce the same part at the same moment.
fn cache() -> PathBuf {
    let t = std::thread::current().name().unwrap_or("main").replace(':', "_");
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("study_cache_{t}"))
}

fn out(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("study_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A study file beside the test outputs, pointing at the SDLL141A system by absolute path.
fn study_text(body: &str) -> String {
    format!("system = {:?}\n{body}", system().display().to_string())
}

fn load(body: &str) -> anyhow::Result<Study> {
    Study::from_str(&study_text(body), Path::new("/tmp/test_study.toml"))
}

fn opts(dir: &Path, threads: usize) -> StudyOptions {
    StudyOptions { out_dir: dir.to_path_buf(), threads, cache_dir: cache(), progress: false, plots: true, shard: None }
}

const FACTORIAL: &str = r#"
analyses = ["modes", "campbell"]
[[parameter]]
path = "connector.pin_a.stiffness[0]"
values = [1e6, 1e12]
[[parameter]]
path = "connector.pin_a.stiffness[1]"
values = [1e6, 1e12]
[[parameter]]
path = "frame.shaft.speed_ratio"
values = [1.0, 2.0]
[campbell]
speeds_rpm = [0.0, 20000.0, 41]
[[output]]
name = "n1"
kind = "first_critical_rpm"
order = "1x shaft"
[[output]]
name = "margin"
kind = "margin_to_range"
order = "1x shaft"
[[output]]
name = "f_shaft"
kind = "mode_hz"
part = "shaft"
"#;

fn csv_of(dir: &Path) -> String {
    std::fs::read_to_string(dir.join(study::CSV)).unwrap()
}

#[test]
fn factorial_physics_threads_and_resume() {
    let prep = study::prepare(load(FACTORIAL).unwrap()).unwrap();
    assert_eq!(prep.variants.len(), 8);
    // Last parameter fastest.
    assert_eq!(prep.variants[1].values[2], study::ParamValue::Num(2.0));
    assert_eq!(prep.variants[4].values[0], study::ParamValue::Num(1e12));

    let d1 = out("t1");
    let s1 = study::run(&prep, &opts(&d1, 1)).unwrap();
    assert_eq!((s1.computed, s1.resumed, s1.failed.len()), (8, 0, 0));
    let by = |k0: f64, k1: f64, r: f64| s1.results.iter().find(|x| x.values == vec![study::ParamValue::Num(k0), study::ParamValue::Num(k1), study::ParamValue::Num(r)]).unwrap();
    let stiff = by(1e12, 1e12, 1.0);
    let soft = by(1e6, 1e6, 1.0);
    let n1 = stiff.outputs[0];
    // Just above 60 x the Code_Aster rest frequency (the forward branch rises with speed).
    let n_rest = 60.0 * 122.291;
    assert!(n1 > n_rest * 0.995 && n1 < n_rest * 1.02, "first critical {n1} rpm vs 60 x 122.291 Hz = {n_rest}");
    // A much softer support at one end lowers it.
    assert!(soft.outputs[0] < 0.7 * n1, "soft support: {} rpm, stiff {n1} rpm", soft.outputs[0]);
    // Inside the operating range [0, 95493] rpm: margin is minus the distance to the nearer end.
    assert!((stiff.outputs[1] + n1).abs() < 1e-9 * n1, "margin {} for n1 {n1}", stiff.outputs[1]);
    // The reference frame's speed ratio scales the spin per reference speed and the order
    // line alike: the critical speed in the rotor's own rpm does not move.
    let stiff2 = by(1e12, 1e12, 2.0);
    assert!((stiff2.outputs[0] - n1).abs() < 1e-6 * n1, "speed ratio 2: {} vs {n1}", stiff2.outputs[0]);
    // The first shaft mode at rest is the SDLL141A pair.
    assert!((stiff.outputs[2] - 122.291).abs() < 0.01 * 122.291, "f_shaft {}", stiff.outputs[2]);

    // Independent check of the crossing: complex modes at n1 hold one at n1 / 60 Hz.
    let text = prep.text(&prep.variants[6], &cache()).unwrap();
    assert_eq!(prep.variants[6].values, stiff.values);
    let model = rotorcms::system::model::SystemModel::from_str(&text, &system(), &cache(), None, &|_| {}).unwrap();
    let (_, basis, _) = rotorcms::system::commands::solve_loaded(&model, &Default::default(), &|_| {}).unwrap();
    let modes = rotorcms::system::linear::modes_at_speed(&basis, n1 * std::f64::consts::TAU / 60.0).unwrap();
    let f = n1 / 60.0;
    let near = modes.iter().map(|m| m.frequency_hz).min_by(|a, b| (a - f).abs().total_cmp(&(b - f).abs())).unwrap();
    assert!((near - f).abs() < 2e-3 * f, "at {n1} rpm: nearest mode {near} Hz, order line {f} Hz");

    // Two threads: the same CSV byte for byte.
    let d2 = out("t2");
    let s2 = study::run(&prep, &opts(&d2, 2)).unwrap();
    assert_eq!(s2.computed, 8);
    assert_eq!(csv_of(&d1), csv_of(&d2));
    for p in ["main_effects.png", "scatter_n1.png", "scatter_margin.png", "scatter_f_shaft.png"] {
        let b = std::fs::read(d2.join(p)).unwrap();
        assert!(b.len() > 1000 && &b[..4] == b"\x89PNG", "{p}");
    }

    // Resume: drop one finished line, rerun: only that variant is computed.
    let jl = d2.join(study::JSONL);
    let text = std::fs::read_to_string(&jl).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 8);
    let dropped: serde_json::Value = serde_json::from_str(lines[3]).unwrap();
    let kept: Vec<&str> = lines.iter().enumerate().filter(|(i, _)| *i != 3).map(|(_, l)| *l).collect();
    // Also a torn last line, as an interrupted write leaves it.
    std::fs::write(&jl, kept.join("\n") + "\n{\"index\": 2, \"param").unwrap();
    let s3 = study::run(&prep, &opts(&d2, 2)).unwrap();
    assert_eq!((s3.computed, s3.resumed), (1, 7));
    assert_eq!(s3.results.iter().map(|r| r.index).collect::<Vec<_>>(), (0..8).collect::<Vec<_>>());
    assert_eq!(csv_of(&d1), csv_of(&d2));
    let again: Vec<serde_json::Value> = std::fs::read_to_string(&jl).unwrap().lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    assert_eq!(again.last().unwrap()["index"], dropped["index"]);
    // Everything done: nothing recomputed.
    let s4 = study::run(&prep, &opts(&d2, 1)).unwrap();
    assert_eq!((s4.computed, s4.resumed), (0, 8));
}

#[test]
fn lhs_is_reproducible_and_thread_independent() {
    let body = |seed: u64| {
        format!(
            r#"
analyses = ["campbell"]
[[parameter]]
path = "connector.pin_a.stiffness"
range = [0.5, 2.0]
scale = true
[[parameter]]
path = "connector.pin_b.stiffness[1]"
range = [1e7, 1e9]
[sampling]
method = "lhs"
samples = 4
seed = {seed}
[campbell]
speeds_rpm = [0.0, 20000.0, 21]
[[output]]
name = "n1"
kind = "first_critical_rpm"
order = "1x shaft"
"#
        )
    };
    let a = load(&body(11)).unwrap().variants();
    assert_eq!(a, load(&body(11)).unwrap().variants());
    assert_ne!(a, load(&body(12)).unwrap().variants());
    let prep = study::prepare(load(&body(11)).unwrap()).unwrap();
    let (d1, d2) = (out("lhs1"), out("lhs2"));
    study::run(&prep, &StudyOptions { plots: false, ..opts(&d1, 1) }).unwrap();
    study::run(&prep, &StudyOptions { plots: false, ..opts(&d2, 2) }).unwrap();
    assert_eq!(csv_of(&d1), csv_of(&d2));
    // Scaling the whole stiffness array is applied to every entry.
    let t: toml::Table = toml::from_str(&prep.text(&prep.variants[0], &cache()).unwrap()).unwrap();
    let s = prep.variants[0].values[0].axis_value();
    let k: Vec<f64> = t["connector"][0]["stiffness"].as_array().unwrap().iter().map(|v| v.as_float().unwrap()).collect();
    assert_eq!(k, vec![1e12 * s, 1e12 * s, 1e12 * s, 0.0, 0.0, 0.0]);
}

fn err_of(body: &str) -> String {
    match load(body).and_then(study::prepare) {
        Ok(_) => panic!("accepted:\n{body}"),
        Err(e) => {
            assert!(e.downcast_ref::<rotorcms::InputError>().is_some(), "not an input error: {e:#}");
            format!("{e:#}")
        }
    }
}

const OUT: &str = "[[output]]\nkind = \"first_critical_rpm\"\norder = \"1x shaft\"\n";

#[test]
fn bad_study_files_name_the_culprit() {
    let cases: &[(&str, &[&str])] = &[
        ("[[parameter]]\npath = \"connector.handarm.stiffness\"\nvalues = [1.0]\n", &["parameter 1", "no connector 'handarm'", "pin_a"]),
        ("[[parameter]]\npath = \"connector.pin_a.stiffness[9]\"\nvalues = [1.0]\n", &["parameter 1", "index 9", "6 entries"]),
        ("[[parameter]]\npath = \"connector.pin_a.stiffness\"\nvalues = [1.0]\n", &["parameter 1", "is an array"]),
        ("[[parameter]]\npath = \"frame.shaft.speed_ratoi\"\nvalues = [1.0]\n", &["parameter 1", "speed_ratoi"]),
        ("[[parameter]]\npath = \"gizmo.x.y\"\nvalues = [1.0]\n", &["parameter 1", "unknown section 'gizmo'"]),
        ("[[parameter]]\npath = \"rigid_body.hub.mass\"\nvalues = [1.0]\n", &["parameter 1", "no rigid_body 'hub'"]),
        ("[[parameter]]\npath = \"connector.pin_a.stiffness[0]\"\nrange = [1.0, 2.0]\n", &["parameter 1", "levels"]),
        ("[[parameter]]\npath = \"connector.pin_a.stiffness[0]\"\nvalues = []\n", &["parameter 1", "non-empty"]),
        ("[[parameter]]\npath = \"connector.pin_a.stiffness[0]\"\nvalues = [1.0]\nvalue = 3\n", &["parameter 1", "unknown key 'value'"]),
    ];
    for (p, want) in cases {
        let e = err_of(&format!("analyses = [\"campbell\"]\n{p}{OUT}"));
        for w in *want {
            assert!(e.contains(w), "error for\n{p}\nlacks '{w}':\n{e}");
        }
    }
    let p = "[[parameter]]\npath = \"connector.pin_a.stiffness[0]\"\nvalues = [1.0]\n";
    let e = err_of(&format!("analyses = [\"modes\"]\n{p}{OUT}"));
    assert!(e.contains("output 1") && e.contains("'campbell' analysis"), "{e}");
    let e = err_of(&format!("analyses = [\"campbell\"]\n{p}[[output]]\nkind = \"peak\"\n"));
    assert!(e.contains("output 1") && e.contains("unknown kind 'peak'"), "{e}");
    let e = err_of(&format!("analyses = [\"campbell\"]\n{p}"));
    assert!(e.contains("no [[output]]"), "{e}");
    // An order that does not exist fails on the first variant, naming the output.
    let prep = study::prepare(load(&format!("analyses = [\"campbell\"]\n{p}[campbell]\nspeeds_rpm = [0.0, 1000.0, 3]\n[[output]]\nname = \"x\"\nkind = \"first_critical_rpm\"\norder = \"1x shft\"\n")).unwrap()).unwrap();
    let e = study::run(&prep, &opts(&out("badorder"), 1)).unwrap_err();
    let m = format!("{e:#}");
    assert!(m.contains("output 1 ('x')") && m.contains("order '1x shft'") && m.contains("1x shaft"), "{m}");
    assert!(e.downcast_ref::<rotorcms::InputError>().is_some());
}

#[test]
fn cli_bad_study_exits_2() {
    let d = out("cli");
    std::fs::create_dir_all(&d).unwrap();
    let f = d.join("bad.toml");
    std::fs::write(&f, study_text("[[parameter]]\npath = \"connector.handarm.stiffness\"\nvalues = [1.0]\n[[output]]\nkind = \"first_critical_rpm\"\norder = \"1x shaft\"\n")).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_rotorcms")).args(["study", f.to_str().unwrap(), "--out", d.join("o").to_str().unwrap(), "--cache", cache().to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("bad.toml") && err.contains("no connector 'handarm'"), "{err}");
}

/// The short transient run-up of a study ("runup_transient") against the steady-state order
/// response ("runup") on SDLL141A with 1 % modal damping and an imbalance at mid-span: an
/// accelerating linear run-up peaks later and lower than the steady state (the response has
/// no time to build up at resonance), and its peak is linear in the imbalance.
#[test]
fn transient_runup_peaks_later_and_lower_than_the_steady_state() {
    let dir = out("transient");
    std::fs::create_dir_all(&dir).unwrap();
    let src = std::fs::read_to_string(system()).unwrap();
    let recipe = system().parent().unwrap().join("recipe.toml");
    let text = src.replace("recipe = \"recipe.toml\"", &format!("recipe = {:?}\nmodal_damping = 0.01", recipe.display().to_string()))
        + "\n[[imbalance]]\nname = \"u\"\nbody = \"shaft.end_a\"\nat = [0.01, 0.0, 0.45]\nmass = 0.001\n";
    let sys_path = dir.join("system.toml");
    std::fs::write(&sys_path, text).unwrap();
    let body = format!(
        "system = {:?}\nanalyses = [\"campbell\", \"runup\", \"runup_transient\"]\n[campbell]\nspeeds_rpm = [0.0, 15000.0, 301]\n[runup_transient]\nduration_s = 0.5\nfrom_rpm = 0.0\nto_rpm = 15000.0\n\
         [[parameter]]\npath = \"imbalance.u.mass\"\nvalues = [0.001, 0.002]\n\
         [[output]]\nname = \"ss\"\nkind = \"peak_order\"\nsensor = \"mid_y\"\norder = \"1x shaft\"\n\
         [[output]]\nname = \"ss_rpm\"\nkind = \"peak_order_rpm\"\nsensor = \"mid_y\"\norder = \"1x shaft\"\n\
         [[output]]\nname = \"tr\"\nkind = \"transient_peak_order\"\nsensor = \"mid_y\"\norder = \"1x shaft\"\n\
         [[output]]\nname = \"tr_rpm\"\nkind = \"transient_peak_order_rpm\"\nsensor = \"mid_y\"\norder = \"1x shaft\"\n",
        sys_path.display().to_string()
    );
    let st = Study::from_str(&body, &dir.join("study.toml")).unwrap();
    let prep = study::prepare(st).unwrap();
    let s = study::run(&prep, &StudyOptions { plots: false, ..opts(&dir.join("out"), 1) }).unwrap();
    assert_eq!(s.computed, 2);
    let (a, b) = (&s.results[0].outputs, &s.results[1].outputs);
    let (ss, ss_rpm, tr, tr_rpm) = (a[0], a[1], a[2], a[3]);
    assert!(ss.is_finite() && tr.is_finite() && tr > 0.0, "{a:?}");
    // The steady-state peak sits at the first critical speed (just above 60 x 122.291 Hz).
    assert!(ss_rpm > 60.0 * 122.291 * 0.99 && ss_rpm < 60.0 * 122.291 * 1.03, "steady-state peak at {ss_rpm} rpm");
    assert!(tr < ss, "transient peak {tr} m vs steady state {ss} m");
    assert!(tr_rpm > ss_rpm && tr_rpm < 1.2 * ss_rpm, "transient peak at {tr_rpm} rpm, steady state at {ss_rpm} rpm");
    // Linear in the imbalance (its 1 g hardly changes the shaft's modes).
    assert!((b[2] / tr - 2.0).abs() < 0.02, "2 g / 1 g: {}", b[2] / tr);
    assert!(s.cpu_per_variant[4] > 0.0 || s.cpu_per_variant[4].is_nan());
}
