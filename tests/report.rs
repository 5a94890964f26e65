//! `rotorcms report` on SDLL141A (simply supported spinning shaft from solids) with a small
//! study and measured FRFs: every page is a PNG, index.html shows them in order with captions
//! naming the model and the date; bad input writes nothing.

use std::path::PathBuf;
use std::process::Command;

fn system() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/rotors/sdll141a/system.toml")
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("report_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn rcms(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_rotorcms")).args(args).output().unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stdout).into(), String::from_utf8_lossy(&o.stderr).into())
}

const STUDY: &str = r#"
analyses = ["modes", "campbell"]
[[parameter]]
path = "connector.pin_a.stiffness[1]"
values = [1e6, 1e12]
[campbell]
speeds_rpm = [0.0, 20000.0, 21]
[[output]]
name = "n1"
kind = "first_critical_rpm"
order = "1x shaft"
[[output]]
name = "f_shaft"
kind = "mode_hz"
part = "shaft"
"#;

#[test]
fn report_pages_and_index() {
    let d = tmp("sdll");
    std::fs::create_dir_all(&d).unwrap();
    let study = d.join("study.toml");
    std::fs::write(&study, format!("system = {:?}\n{STUDY}", system().display().to_string())).unwrap();
    let out = d.join("report");
    let cache = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_cache");
    let measured = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/uff/measurement_948513f.uff");
    let (code, stdout, err) = rcms(&[
        "report",
        system().to_str().unwrap(),
        "--study",
        study.to_str().unwrap(),
        "--measured",
        measured.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
        "--runup-duration",
        "0.5",
    ]);
    assert_eq!(code, 0, "{stdout}{err}");
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let srcs: Vec<&str> = html.split("<img src=\"").skip(1).map(|s| s.split('"').next().unwrap()).collect();
    // The pages in the order of the issue: title, model, modes, Campbell, FRF, run-up,
    // measured, study.
    let want = ["01_title.png", "02_model.png", "03_modes.png", "05_campbell.png", "06_frf.png", "runup/orders.png", "runup/waterfall.png", "07_stabilization.png", "08_measured_modes.png", "study/main_effects.png", "study/tornado.png", "study/campbell_variants.png"];
    let mut last = 0;
    for w in want {
        let i = srcs.iter().position(|s| *s == w).unwrap_or_else(|| panic!("{w} not in index.html: {srcs:?}"));
        assert!(i >= last, "{w} out of order: {srcs:?}");
        last = i;
    }
    assert!(srcs.iter().any(|s| s.starts_with("04_mode_")), "no mode shape page: {srcs:?}");
    for s in &srcs {
        let b = std::fs::read(out.join(s)).unwrap();
        assert!(b.len() > 2000 && &b[1..4] == b"PNG", "{s}");
    }
    // Every figure has a caption with the model and the date.
    let caps: Vec<&str> = html.split("<figcaption>").skip(1).collect();
    assert_eq!(caps.len(), srcs.len());
    let year = rotorcms::report::now_utc()[..4].to_string();
    for c in &caps {
        let c = c.split("</figcaption>").next().unwrap();
        assert!(c.contains("Model: SDLL141A spinning simply supported shaft") && c.contains(&format!("Date: {year}-")), "{c}");
    }
    // The Campbell caption names the critical speed (just above 60 x 122.291 Hz, SDLL141A).
    let camp = caps.iter().find(|c| c.contains("Damped natural frequencies")).unwrap();
    assert!(camp.contains("1x shaft at 73") || camp.contains("1x shaft at 74"), "{camp}");
}

#[test]
fn report_bad_input_writes_nothing() {
    let d = tmp("bad");
    std::fs::create_dir_all(&d).unwrap();
    let out = d.join("report");
    let study = d.join("study.toml");
    std::fs::write(&study, format!("system = {:?}\n{}", system().display().to_string(), STUDY.replace("pin_a", "pin_q"))).unwrap();
    let (code, _, err) = rcms(&["report", system().to_str().unwrap(), "--study", study.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no connector 'pin_q'"), "{err}");
    assert!(!out.exists());
    let (code, _, err) = rcms(&["report", system().to_str().unwrap(), "--measured", d.join("none.uff").to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("none.uff") && !out.exists(), "{err}");
}
