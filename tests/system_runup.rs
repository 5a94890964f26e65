//! Linear run-up of the default model (substructures/coring_tool.toml): order peaks against
//! the Campbell diagram's critical speeds, and the steady state of the time integration
//! against the harmonic solution of the same modal equations.

use rotorcms::system::commands::{solve, Solved, SystemOptions};
use rotorcms::system::linear::{self, Whirl};
use rotorcms::system::runup::{self, RunupOptions};
use std::path::{Path, PathBuf};

fn default_model() -> Solved {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let opts = SystemOptions { cache_dir: root.join("reductions/cache"), ..Default::default() };
    solve(&root.join("substructures/coring_tool.toml"), &opts, &|_: &str| {}).expect("default model solves")
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorcms_test_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Forward crossing of order `label` with the first shaft-bending branch (70..100 Hz).
fn critical(c: &linear::Campbell, label: &str) -> f64 {
    c.critical_speeds
        .iter()
        .find(|k| k.order == label && k.whirl == Whirl::Forward && (70.0..100.0).contains(&k.frequency_hz))
        .map(|k| k.rpm)
        .unwrap_or_else(|| panic!("no forward {label} crossing of the shaft bending: {:?}", c.critical_speeds))
}

#[test]
fn runup_order_peaks_at_campbell_criticals_and_steady_state_matches_harmonic() {
    let s = default_model();
    let speeds: Vec<f64> = (0..=180).map(|i| 50.0 * i as f64).collect();
    let camp = linear::campbell(&s.model, &s.basis, &speeds, None, s.model.spec.analysis.f_max_hz).unwrap();
    let (c_shaft, c_sleeve) = (critical(&camp, "1x shaft"), critical(&camp, "1x sleeve"));
    assert!(c_shaft < c_sleeve, "shaft 1x {c_shaft} must come before sleeve 1x {c_sleeve}");

    // (a) The default run-up: 1000 -> 8000 rpm in 10 s.
    let dir = out_dir("runup");
    let t0 = std::time::Instant::now();
    let sum = runup::run_runup(&s, &RunupOptions::default(), &dir).unwrap();
    let wall = t0.elapsed().as_secs_f64();
    for f in ["runup.csv", "runup.json", "orders.png", "waterfall.png", "orbit.png", "rpm.png"] {
        let p = dir.join(f);
        assert!(p.metadata().map(|m| m.len() > 100).unwrap_or(false), "{} missing or empty", p.display());
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("runup.json")).unwrap()).unwrap();
    assert_eq!(json["steps"].as_u64(), Some(80000));
    let fwd = |label: &str| {
        sum.whirl_order_peaks.iter().find(|p| p.label == label && p.sensor.ends_with("forward")).map(|p| p.peak_rpm).unwrap()
    };
    let (p_shaft, p_sleeve) = (fwd("1x shaft"), fwd("1x sleeve"));
    eprintln!(
        "Campbell: 1x shaft {c_shaft:.0} rpm, 1x sleeve {c_sleeve:.0} rpm; run-up forward peaks: 1x shaft {p_shaft:.0} rpm ({:+.2} %), 1x sleeve {p_sleeve:.0} rpm ({:+.2} %); {} steps, {:.0} steps/s, {:.2} Newton/step, run_runup {wall:.2} s",
        100.0 * (p_shaft / c_shaft - 1.0),
        100.0 * (p_sleeve / c_sleeve - 1.0),
        sum.steps,
        sum.steps_per_second,
        sum.newton_iterations_per_step
    );
    assert!((p_shaft / c_shaft - 1.0).abs() < 0.03, "1x shaft peak {p_shaft} vs Campbell {c_shaft}");
    assert!((p_sleeve / c_sleeve - 1.0).abs() < 0.03, "1x sleeve peak {p_sleeve} vs Campbell {c_sleeve}");
    assert!(p_shaft < p_sleeve);
    // The sweep delays a resonance peak: it lies above the critical speed on a run-up.
    assert!(p_shaft > c_shaft && p_sleeve > c_sleeve);
    let _ = std::fs::remove_dir_all(&dir);

    // (b) Constant speed after a smooth start (loads grow with Omega^2 from rest): the last
    // 0.5 s of a 3 s hold against the harmonic solution, one tone per rotating load.
    let (loads, _) = runup::rotating_loads(&s, true, true).unwrap();
    // At the resonance the period error of the scheme, (omega h)^2 / 12 = 4e-4 at the default
    // step, is 5 % of the damping ratio: it shifts the phase by a few percent there; half the
    // step must cut that error four-fold (second order).
    let h0 = 1.0 / (20.0 * s.model.spec.analysis.f_max_hz);
    let mut at_res = Vec::new();
    for (rpm, dt) in [(4500.0, h0), (c_shaft, h0), (c_shaft, 0.5 * h0)] {
        let o = RunupOptions { from_rpm: Some(0.0), to_rpm: Some(rpm), duration_s: 1.0, hold_s: 3.0, dt: Some(dt), plots: false, ..Default::default() };
        let r = runup::simulate(&s, &o).unwrap();
        let h = runup::harmonic_response(&s, &loads, rpm * std::f64::consts::TAU / 60.0).unwrap();
        let n = r.rpm_ref.len();
        let first = n - (0.5 / r.dt_out) as usize;
        for (si, name) in r.sensor_names.iter().enumerate() {
            // Least squares on cos/sin of every load's rotor angle and a constant.
            let nl = loads.len();
            let cols = 2 * nl + 1;
            let mut a = nalgebra::DMatrix::<f64>::zeros(cols, cols);
            let mut b = nalgebra::DVector::<f64>::zeros(cols);
            for i in first..n {
                let mut phi = vec![1.0; cols];
                for (l, ld) in loads.iter().enumerate() {
                    let (sn, cs) = (ld.ratio * r.theta_ref[i]).sin_cos();
                    phi[2 * l] = cs;
                    phi[2 * l + 1] = sn;
                }
                for p in 0..cols {
                    b[p] += phi[p] * r.sensors[si][i];
                    for q in 0..cols {
                        a[(p, q)] += phi[p] * phi[q];
                    }
                }
            }
            let x = a.lu().solve(&b).unwrap();
            for (l, ld) in loads.iter().enumerate() {
                // reading = C cos + S sin = Re((C - i S) e^{i theta}).
                let sim = num_complex::Complex64::new(x[2 * l], -x[2 * l + 1]);
                let harm = h[l][si];
                let err = (sim - harm).norm() / harm.norm();
                let amp = sim.norm() / harm.norm() - 1.0;
                eprintln!("{rpm:.0} rpm, dt {dt:.3e} s, {name}, {}: time integration {:.4e} m, harmonic {:.4e} m, amplitude {:+.3} %, complex difference {:.3} %", ld.label, sim.norm(), harm.norm(), 100.0 * amp, 100.0 * err);
                assert!(amp.abs() < 0.01, "{rpm} rpm {name} {}: steady amplitude {} vs harmonic {}", ld.label, sim.norm(), harm.norm());
                if rpm == 4500.0 || dt < h0 {
                    assert!(err < 0.01, "{rpm} rpm dt {dt} {name} {}: steady state {sim} vs harmonic {harm}", ld.label);
                }
                if rpm != 4500.0 {
                    at_res.push(err);
                }
            }
        }
    }
    // Convergence at the resonance: each (sensor, load) error at h/2 vs h.
    let half = at_res.len() / 2;
    for (e1, e2) in at_res[..half].iter().zip(&at_res[half..]) {
        if *e1 > 1e-3 {
            let ratio = e1 / e2;
            assert!((3.0..5.0).contains(&ratio), "error ratio h / (h/2) = {ratio} ({e1} vs {e2}), expected ~4");
        }
    }
}
