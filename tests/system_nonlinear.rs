//! Nonlinear run-up of the system model (system::nonlinear) against independent references:
//! the linear analysis' Campbell frequencies (free decay at constant speed), the harmonic
//! solution of a Jeffcott rotor (steady imbalance response), the Sommerfeld speed drop of a
//! compliantly driven rotor at its critical speed, and the softening of a bearing clearance.

use rotorcms::system::commands::{solve, Solved, SystemOptions};
use rotorcms::system::linear::{self, Whirl};
use rotorcms::system::nonlinear::{self, NonlinearOptions};
use rotorcms::system::runup::{self, RunupOptions};
use std::f64::consts::TAU;
use std::path::Path;

fn load(name: &str) -> Solved {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let opts = SystemOptions { cache_dir: root.join("reductions/cache"), ..Default::default() };
    solve(&root.join("tests/data/nonlinear").join(name), &opts, &|_: &str| {}).expect("test model solves")
}

fn opts(from: f64, to: f64, duration: f64, hold: f64, dt: Option<f64>) -> NonlinearOptions {
    NonlinearOptions { runup: RunupOptions { from_rpm: Some(from), to_rpm: Some(to), duration_s: duration, hold_s: hold, dt, plots: false, ..Default::default() }, ..Default::default() }
}

/// |sum_k z_k e^{-i w t_k}| of a complex signal.
fn dft_abs(x: &[f64], y: &[f64], dt: f64, f: f64) -> f64 {
    let (mut re, mut im) = (0.0, 0.0);
    let w = TAU * f * dt;
    for k in 0..x.len() {
        let (s, c) = (w * k as f64).sin_cos();
        // (x + i y)(c - i s)
        re += x[k] * c + y[k] * s;
        im += y[k] * c - x[k] * s;
    }
    re.hypot(im)
}

/// The spectral peak of x + i y nearest to the signed frequency `f` (Hz; negative =
/// backward whirl), searched within +-3 %, refined by a parabola through the top three points;
/// None when the largest value sits at the edge of the search band (no peak there).
fn peak_near(x: &[f64], y: &[f64], dt: f64, f: f64) -> Option<f64> {
    peak_within(x, y, dt, f, 0.03)
}

/// [`peak_near`] within +-`band` (relative).
fn peak_within(x: &[f64], y: &[f64], dt: f64, f: f64, band: f64) -> Option<f64> {
    let n = 600;
    let grid: Vec<f64> = (0..=n).map(|i| f * (1.0 - band + 2.0 * band * i as f64 / n as f64)).collect();
    let a: Vec<f64> = grid.iter().map(|&g| dft_abs(x, y, dt, g)).collect();
    let i = (1..n).max_by(|&p, &q| a[p].total_cmp(&a[q])).unwrap();
    if i <= 1 || i >= n - 1 {
        return None;
    }
    let (y0, y1, y2) = (a[i - 1].ln(), a[i].ln(), a[i + 1].ln());
    let d = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2);
    Some(grid[i] + d * (grid[1] - grid[0]))
}

#[test]
fn free_decay_at_constant_speed_gives_the_campbell_frequencies() {
    let mut s = load("jeffcott.toml");
    let rpm = 3000.0;
    let camp = linear::campbell(&s.model, &s.basis, &[rpm], None, 300.0).unwrap();
    let mut o = opts(rpm, rpm, 0.0, 3.0, Some(5.0e-5));
    o.runup.imbalance = false;
    o.impulse = Some(("probe_x".into(), 0.05));
    let r = nonlinear::simulate(&mut s, &o).unwrap();
    assert!(r.failure.is_none(), "{:?}", r.failure);
    let ix = r.run.sensor_names.iter().position(|n| n == "probe_x").unwrap();
    let iy = r.run.sensor_names.iter().position(|n| n == "probe_y").unwrap();
    let (x, y, dt) = (&r.run.sensors[ix], &r.run.sensors[iy], r.run.dt_out);
    assert!(x.iter().any(|v| v.abs() > 1e-6), "the impulse must excite the rotor");
    let mut checked = 0;
    for m in &camp.modes {
        let (f, w) = (m.frequencies_hz[0], m.whirl[0]);
        // Whirling modes at their sign; a degenerate pair (the lateral modes, independent of
        // speed) is "mixed" and looked for at both signs; the axial mode, not seen by the
        // lateral probe, shows no peak.
        let signs: &[f64] = match w {
            Whirl::Forward => &[1.0],
            Whirl::Backward => &[-1.0],
            Whirl::Mixed => &[1.0, -1.0],
        };
        for &sign in signs {
            let Some(fp) = peak_near(x, y, dt, sign * f) else {
                assert_eq!(w, Whirl::Mixed, "{w:?} mode {f} Hz: no peak in the free decay");
                continue;
            };
            let fp = fp.abs();
            let err = fp / f - 1.0;
            eprintln!("Campbell {f:.3} Hz ({w:?}, {}) at {rpm} rpm; free decay {fp:.3} Hz ({:+.3} %)", if sign > 0.0 { "+" } else { "-" }, 100.0 * err);
            assert!(err.abs() < 0.005, "{w:?} mode {f} Hz: free decay gives {fp} Hz");
            checked += 1;
        }
    }
    // Lateral pair at +-50 Hz (each of the two degenerate modes), tilt backward and forward
    // (split by Jp/Id): at least four peaks, every one on its Campbell frequency.
    assert!(checked >= 4, "expected the lateral and tilt modes in {:?}", camp.modes.iter().map(|m| (m.frequencies_hz[0], m.whirl[0])).collect::<Vec<_>>());
}

#[test]
fn jeffcott_steady_imbalance_response_equals_the_harmonic_solution() {
    let mut s = load("jeffcott.toml");
    let (loads, _) = runup::rotating_loads(&s, true, true).unwrap();
    // Near the resonance the period error of the scheme shifts the phase: a finer step there.
    for (rpm, dt) in [(2500.0, None), (2950.0, Some(5.0e-5))] {
        let r = nonlinear::simulate(&mut s, &opts(0.0, rpm, 1.0, 3.0, dt)).unwrap();
        assert!(r.failure.is_none());
        let h = runup::harmonic_response(&s, &loads, rpm * TAU / 60.0).unwrap();
        let dt = r.run.dt_out;
        let n = r.run.theta_ref.len();
        let from = n - (0.5 / dt) as usize;
        for (si, name) in r.run.sensor_names.iter().enumerate() {
            // Least squares y = A cos(theta) + B sin(theta) over the last 0.5 s.
            let (mut cc, mut ss, mut cs, mut yc, mut ys) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for k in from..n {
                let (sn, c) = r.run.theta_ref[k].sin_cos();
                let yv = r.run.sensors[si][k];
                cc += c * c;
                ss += sn * sn;
                cs += c * sn;
                yc += yv * c;
                ys += yv * sn;
            }
            let det = cc * ss - cs * cs;
            let a = (yc * ss - ys * cs) / det;
            let b = (ys * cc - yc * cs) / det;
            // reading = Re(Y e^{i theta}) = Re Y cos - Im Y sin.
            let yh = h[0][si];
            let err = ((a - yh.re).powi(2) + (-b - yh.im).powi(2)).sqrt() / yh.norm();
            eprintln!("{rpm} rpm {name}: time integration {:.4e} m, harmonic {:.4e} m, complex difference {:.3} %", a.hypot(b), yh.norm(), 100.0 * err);
            assert!(err < 0.01, "{name} at {rpm} rpm: {err}");
        }
    }
}

/// Commanded minus actual speed (rpm) per sample.
fn deficit(r: &nonlinear::NonlinearResult) -> Vec<f64> {
    r.rpm_command.iter().zip(&r.run.rpm_ref).map(|(a, b)| a - b).collect()
}

#[test]
fn compliant_drive_speed_drops_at_the_critical_speed() {
    let mut s = load("jeffcott_drive.toml");
    let speeds: Vec<f64> = (0..=120).map(|i| 50.0 * i as f64).collect();
    let camp = linear::campbell(&s.model, &s.basis, &speeds, None, 300.0).unwrap();
    let crit = camp
        .critical_speeds
        .iter()
        .find(|c| c.order == "1x rotor" && c.frequency_hz > 10.0 && c.frequency_hz < 100.0)
        .map(|c| c.rpm)
        .expect("a 1x crossing of the lateral mode");
    let dir = std::env::temp_dir().join(format!("rotorcms_test_nonlinear_{}", std::process::id()));
    let o = opts(0.0, 6000.0, 10.0, 0.0, None);
    let (_, with) = nonlinear::run_nonlinear_runup(&mut s, &NonlinearOptions { runup: RunupOptions { plots: true, ..o.runup.clone() }, ..o.clone() }, &dir).unwrap();
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("runup.json")).unwrap()).unwrap();
    for key in ["steps_per_second", "newton_per_step"] {
        assert!(json[key].as_f64().is_some_and(|v| v > 0.0), "runup.json lacks {key}");
    }
    assert!(json["speed_drop"]["max_deficit_rpm"].as_f64().is_some());
    for f in ["runup.csv", "orders.png", "waterfall.png", "orbit.png", "rpm.png", "speed.png", "speed_drop.png"] {
        assert!(dir.join(f).metadata().map(|m| m.len() > 100).unwrap_or(false), "{f} missing");
    }
    let _ = std::fs::remove_dir_all(&dir);
    let mut o2 = o.clone();
    o2.runup.imbalance = false;
    let without = nonlinear::simulate(&mut s, &o2).unwrap();
    assert!(with.failure.is_none() && without.failure.is_none());
    let (dw, d0) = (deficit(&with), deficit(&without));
    let extra: Vec<f64> = dw.iter().zip(&d0).map(|(a, b)| a - b).collect();
    let (imax, emax) = extra.iter().enumerate().fold((0, f64::MIN), |a, (i, &e)| if e > a.1 { (i, e) } else { a });
    let at = with.rpm_command[imax];
    let near = |rpm: f64| {
        let i = with.rpm_command.iter().position(|&c| c >= rpm).unwrap();
        extra[i]
    };
    eprintln!(
        "critical {crit:.0} rpm; speed deficit from the imbalance: peak {emax:.1} rpm at {at:.0} rpm commanded; {:.2} rpm at 0.5 x critical, {:.2} rpm at 1.7 x critical; {} steps at {:.0} steps/s, {:.2} Newton/step",
        near(0.5 * crit),
        near(1.7 * crit),
        with.stats.steps,
        with.stats.steps_per_second(),
        with.stats.newton_per_step()
    );
    assert!(emax > 20.0, "the resonance must pull the speed down noticeably (peak extra deficit {emax} rpm)");
    assert!(at > 0.95 * crit && at < 1.3 * crit, "the speed drop peaks at {at} rpm, not near the critical speed {crit}");
    assert!(near(0.5 * crit).abs() < 0.1 * emax, "below the critical the imbalance must barely load the drive");
    assert!(near(1.7 * crit).abs() < 0.2 * emax, "above the critical the speed must recover");
}

#[test]
fn bearing_clearance_lowers_the_resonance_speed() {
    let peak = |name: &str| -> (f64, f64) {
        let mut s = load(name);
        let r = nonlinear::simulate(&mut s, &opts(0.0, 6000.0, 10.0, 0.0, None)).unwrap();
        assert!(r.failure.is_none());
        let i = r.run.sensor_names.iter().position(|n| n == "disk_x").unwrap();
        let (_, p) = runup::order_peaks(&r.run.sensors[i], r.run.dt_out, &r.run.rpm_ref, &[("1x".into(), 1.0)]).unwrap();
        let speeds: Vec<f64> = (0..=120).map(|i| 50.0 * i as f64).collect();
        let camp = linear::campbell(&s.model, &s.basis, &speeds, None, 300.0).unwrap();
        let crit = camp.critical_speeds.iter().filter(|c| c.order == "1x rotor" && c.frequency_hz < 100.0).map(|c| c.rpm).fold(f64::NAN, f64::max);
        (p[0].1, crit)
    };
    let (p_lin, c_lin) = peak("jeffcott_bearing.toml");
    let (p_gap, _) = peak("jeffcott_clearance.toml");
    eprintln!("1x peak: bearing without clearance {p_lin:.0} rpm (Campbell {c_lin:.0} rpm), with 40 um clearance {p_gap:.0} rpm ({:+.2} %)", 100.0 * (p_gap / p_lin - 1.0));
    // The sweep delays the peak a little above the critical speed of the linear bearing.
    assert!(p_lin > c_lin && p_lin < 1.05 * c_lin, "no-clearance peak {p_lin} vs Campbell {c_lin}");
    assert!(p_gap < 0.97 * p_lin, "clearance must soften: {p_gap} vs {p_lin} rpm");
}

#[test]
fn default_model_with_linear_connectors_reproduces_the_linear_runup() {
    // Only the drive and the free spin are nonlinear: the run-up must match the linear one
    // (prescribed speed, same basis up to the static modes) while the speed follows the
    // command closely (the drive is stiff against the small imbalance and tumble reactions).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let so = SystemOptions { cache_dir: root.join("reductions/cache"), ..Default::default() };
    let mut s = solve(&root.join("substructures/coring_tool.toml"), &so, &|_: &str| {}).unwrap();
    let ro = RunupOptions { plots: false, ..Default::default() };
    let dir = std::env::temp_dir().join(format!("rotorcms_test_nonlinear_default_{}", std::process::id()));
    let lin = runup::run_runup(&s, &ro, &dir.join("linear")).unwrap();
    let (nl, r) = nonlinear::run_nonlinear_runup(&mut s, &NonlinearOptions { runup: ro, ..Default::default() }, &dir.join("nonlinear")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(r.info["free_spin"], serde_json::Value::Bool(true));
    let fwd = |sum: &runup::RunupSummary, label: &str| {
        let p = sum.whirl_order_peaks.iter().find(|p| p.label == label && p.sensor.ends_with("forward")).unwrap();
        (p.peak_rpm, p.peak_amplitude)
    };
    for label in ["1x shaft", "1x sleeve"] {
        let ((rl, al), (rn, an)) = (fwd(&lin, label), fwd(&nl, label));
        eprintln!("{label}: linear run-up peak {al:.4e} m at {rl:.0} rpm, nonlinear (free spin, drive) {an:.4e} m at {rn:.0} rpm ({:+.2} %, amplitude {:+.2} %)", 100.0 * (rn / rl - 1.0), 100.0 * (an / al - 1.0));
        assert!((rn / rl - 1.0).abs() < 0.005, "{label}: {rn} vs {rl} rpm");
        assert!((an / al - 1.0).abs() < 0.03, "{label}: {an} vs {al} m");
    }
    eprintln!("speed drop {:?}; {} steps, {:.0} steps/s, {:.2} Newton/step", r.speed_drop, r.stats.steps, r.stats.steps_per_second(), r.stats.newton_per_step());
    assert!(r.speed_drop.max_deficit_rpm < 30.0);
}

#[test]
fn hammer_frf_by_time_integration_equals_the_linear_frf_and_shifts_with_clearance() {
    // Linear Jeffcott rotor: the H1 of a simulated hit (6 s record, decayed, no window)
    // against the modal FRF of the linear analysis.
    let mut s = load("jeffcott.toml");
    let dir = std::env::temp_dir().join(format!("rotorcms_test_hammer_{}", std::process::id()));
    let o = nonlinear::HammerOptions { at: "disk_x".into(), forces_n: vec![10.0], width_s: None, rpm: 0.0, duration_s: 6.0, dt: None, nonlinear_connectors: vec![], exp_tau_s: None, plots: true };
    let (peaks, _) = nonlinear::run_hammer(&mut s, &o, &dir).unwrap();
    assert!(dir.join("hammer.json").exists() && dir.join("hammer_frf_disk_x.png").exists());
    let p = peaks.iter().find(|p| p.sensor == "disk_x").unwrap();
    let fr: Vec<f64> = (0..4001).map(|i| 45.0 + 10.0 * i as f64 / 4000.0).collect();
    let h = linear::frf(&s.model, &s.basis, "disk_x", "disk_x", &fr, 0.0, linear::FrfKind::Receptance).unwrap();
    let (i, hm) = h.iter().enumerate().map(|(i, z)| (i, z.norm())).max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    eprintln!("hammer H1 peak {:.3e} m/N at {:.3} Hz; linear FRF peak {hm:.3e} m/N at {:.3} Hz", p.peak_m_per_n, p.peak_hz, fr[i]);
    assert!((p.peak_hz / fr[i] - 1.0).abs() < 0.005, "peak frequency {} vs {}", p.peak_hz, fr[i]);
    assert!((p.peak_m_per_n / hm - 1.0).abs() < 0.05, "peak magnitude {} vs {hm}", p.peak_m_per_n);
    // With 40 um radial play the lateral peak depends on the force: a hit that stays mostly
    // inside the play rings at a lower frequency than one that drives the rotor far beyond it.
    let mut s = load("jeffcott_clearance.toml");
    let o = nonlinear::HammerOptions { forces_n: vec![30.0, 3000.0], exp_tau_s: Some(0.5), duration_s: 2.0, plots: false, ..o };
    let (peaks, _) = nonlinear::run_hammer(&mut s, &o, &dir).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let f: Vec<f64> = peaks.iter().filter(|p| p.sensor == "disk_x").map(|p| p.peak_hz).collect();
    eprintln!("clearance: H1 peak at {:.2} Hz (30 N), {:.2} Hz (3000 N)", f[0], f[1]);
    assert!(f[0] < 0.9 * f[1], "the peak must rise with the force through the play: {f:?}");
}

#[test]
fn static_load_deflection_through_the_bearing_clearance() {
    use rotorcms::system::nonlinear_static::{run_static, StaticOptions};
    let dir = std::env::temp_dir().join(format!("rotorcms_test_static_{}", std::process::id()));
    let o = StaticOptions { at: "disk_x".into(), force_n: 500.0, steps: 40, hold: vec![], nonlinear_connectors: vec![], plots: true };
    let lin = run_static(&mut load("jeffcott_bearing.toml"), &o, &dir).unwrap();
    let gap = run_static(&mut load("jeffcott_clearance.toml"), &o, &dir).unwrap();
    assert!(dir.join("static.png").exists() && dir.join("static.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
    // Table slope 1e6 N/m plus the soft spring 1e3 N/m across the play: u = F / 1.001e6 without
    // play; with 40 um play the same line shifted by 40 um * 1e6 / 1.001e6 once it is closed.
    let (ul, ug) = (*lin.deflection_m.last().unwrap(), *gap.deflection_m.last().unwrap());
    let k = 1.001e6;
    eprintln!("500 N: {ul:.5e} m without play (analytic {:.5e}), {ug:.5e} m with 40 um play (shift {:.3} um); stiffness first/last {:.3e}/{:.3e} N/m", 500.0 / k, (ug - ul) * 1e6, gap.stiffness_n_per_m[0], gap.stiffness_n_per_m.last().unwrap());
    assert!((ul * k / 500.0 - 1.0).abs() < 1e-6, "linear bearing: {ul}");
    assert!(((ug - ul) / (40e-6 * 1e6 / k) - 1.0).abs() < 1e-3, "shift by the play: {}", ug - ul);
    // Soft at first (the play), then the bearing's stiffness.
    assert!(gap.stiffness_n_per_m[0] < 0.5e6 && (gap.stiffness_n_per_m.last().unwrap() / k - 1.0).abs() < 1e-3);
}

#[test]
fn bad_nonlinear_inputs_name_the_file_and_the_entity() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let f = root.join("tests/data/nonlinear/jeffcott.toml");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_rotorcms")).args(args).current_dir(std::env::temp_dir()).output().unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stderr).to_string())
    };
    let fs = f.to_str().unwrap();
    let out = std::env::temp_dir().join(format!("rotorcms_test_bad_nl_{}", std::process::id()));
    let os = out.to_str().unwrap();
    for (args, what) in [
        (vec!["runup", fs, "--nonlinear", "--nonlinear-connectors", "nosuch", "--out", os], "nosuch"),
        (vec!["hammer", fs, "--at", "nosuch", "--force", "1", "--out", os], "nosuch"),
        (vec!["static", fs, "--at", "disk_x", "--force", "1", "--hold", "nobody", "--out", os], "nobody"),
        (vec!["runup", fs, "--prescribed-speed", "--out", os], "--nonlinear"),
        (vec!["runup", fs, "--set", "connector.nosuch.stiffness=1", "--out", os], "nosuch"),
        (vec!["runup", fs, "--set", "connector.shaft.stiffness", "--out", os], "PATH=VALUE"),
        (vec!["runup", fs, "--set", "connector.shaft.stiffness=abc", "--out", os], "abc"),
    ] {
        let (ok, err) = run(&args);
        assert!(!ok, "{args:?} must fail");
        assert!(err.contains(what), "{args:?}: error must name '{what}': {err}");
        assert!(err.contains("jeffcott.toml") || what == "--nonlinear", "{args:?}: error must name the file: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn default_model_free_decay_with_static_modes_gives_the_campbell_frequencies() {
    // The flexible machine, its linear connectors evaluated through the nonlinear path (static
    // modes in the basis), at a constant 3000 rpm after an impulse at the tip: the spectral
    // peaks of the tip orbit against the linear Campbell diagram. The hands' rocking damping
    // is set light (1.5 N m s/rad, a quarter of the default's, which gives the first bending
    // pair ~3 %) so that the backward and forward members of the pair stay separate peaks in
    // a 4 s record.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let set = vec!["connector.hand_arm.damping=[180, 140, 90, 1.5, 1.5, 1.0]".to_string()];
    let so = SystemOptions { cache_dir: root.join("reductions/cache"), set, ..Default::default() };
    let mut s = solve(&root.join("substructures/coring_tool.toml"), &so, &|_: &str| {}).unwrap();
    let rpm = 3000.0;
    let camp = linear::campbell(&s.model, &s.basis, &[rpm], None, 400.0).unwrap();
    let mut o = opts(rpm, rpm, 0.0, 4.0, Some(1.0e-4));
    o.runup.imbalance = false;
    o.runup.tumble = false;
    o.prescribed_speed = true;
    o.nonlinear_connectors = ["rig_bracket", "motor_bearings", "hand_arm", "clutch_hub", "rubber_joint"].map(String::from).to_vec();
    o.impulse = Some(("tip_x".into(), 0.01));
    let r = nonlinear::simulate(&mut s, &o).unwrap();
    assert!(r.failure.is_none());
    assert!(r.info["static_modes"].as_u64() == Some(30), "{}", r.info);
    let name = |n: &str| r.run.sensor_names.iter().position(|x| x == n).unwrap();
    let (x, y, dt) = (&r.run.sensors[name("tip_x")], &r.run.sensors[name("tip_y")], r.run.dt_out);
    let fs: Vec<(f64, Whirl)> = camp.modes.iter().map(|m| (m.frequencies_hz[0], m.whirl[0])).collect();
    let mut checked = Vec::new();
    for &(f, w) in &fs {
        // Whirling modes between 20 and 150 Hz, at least 3 % from any other mode that shows at
        // the same sign of the orbit's spectrum (forward +f, backward -f, mixed both).
        let clash = |g: f64, v: Whirl| g != f && (g / f - 1.0).abs() < 0.03 && (v == w || v == Whirl::Mixed);
        if !(20.0..150.0).contains(&f) || w == Whirl::Mixed || fs.iter().any(|&(g, v)| clash(g, v)) {
            continue;
        }
        let sign = if w == Whirl::Forward { 1.0 } else { -1.0 };
        let Some(fp) = peak_within(x, y, dt, sign * f, 0.015) else { continue };
        let err = fp.abs() / f - 1.0;
        eprintln!("default model at {rpm} rpm: Campbell {f:.3} Hz ({w:?}); free decay {:.3} Hz ({:+.3} %)", fp.abs(), 100.0 * err);
        assert!(err.abs() < 0.005, "{w:?} mode {f} Hz: free decay {fp}");
        checked.push(f);
    }
    eprintln!("{} steps at {:.0} steps/s", r.stats.steps, r.stats.steps_per_second());
    assert!(checked.len() >= 2, "too few separated whirling modes seen: {fs:?}");
}
