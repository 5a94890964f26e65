//! The chuck's node-to-surface contact (`law = "chuck_contact"`): the pair law against its
//! analytic statics (preloaded seat: lift-off load and stiffness before/after; friction:
//! stick slope k_t, then slip at mu N), its tangents against finite differences, the
//! assembled nonlinear problem's tangent against finite differences of its residual, and the
//! lateral load-deflection virtual experiment (chuck held, tip force ramp): two kinks (pin
//! lift-off, then radial slip) and the stiffness back near its initial value.

use nalgebra::Vector3;
use rotorcms::connectors::chuck_contact::{ChuckContactParams, PairLaw};
use rotorcms::connectors::{finite_difference_tangent, Connector, RelativeState};
use rotorcms::dynamics::DynamicProblem;
use rotorcms::system::commands::{solve, Solved, SystemOptions};
use rotorcms::system::nonlinear::{NonlinearOptions, NonlinearProblem};
use rotorcms::system::runup::RunupOptions;
use std::path::Path;

fn params(k_n: f64, k_t: f64, mu: f64, c_n: f64) -> ChuckContactParams {
    ChuckContactParams {
        law: None,
        k_normal: k_n,
        k_stick: k_t,
        mu,
        c_normal: c_n,
        onset_depth: 0.0,
        clearance: None,
        max_distance: 1e-3,
        preload: 0.0,
        k_clamp: 0.0,
        seat_radius: None,
    }
}

fn at(du: Vector3<f64>) -> RelativeState {
    RelativeState { du, dtheta: Vector3::zeros(), v: Vector3::zeros(), w: Vector3::zeros() }
}

/// Force on the node (the pin): minus the load on the chuck.
fn node_force(l: &PairLaw, du: Vector3<f64>) -> Vector3<f64> {
    -l.evaluate(&at(du)).force
}

#[test]
fn preloaded_seat_lifts_off_at_the_analytic_load() {
    // Seat pair, clamp direction e = z: preload f0 = 100 N through the clip spring kc = 1e4 N/m,
    // seat penalty k_n = 1e8 N/m. An axial pull P (along -e) on the pin, solved by Newton on
    // the pair's tangent: s = e.du = -P / (k_n + kc) while the seat is closed, lift-off at
    // P = f0 (1 + kc / k_n), then s = (f0 - P) / kc.
    let (f0, kc, kn) = (100.0, 1e4, 1e8);
    let law = PairLaw::seat("seat", &params(kn, 1e7, 0.3, 0.0), Vector3::z(), f0, kc).unwrap();
    let solve = |p: f64| -> f64 {
        let mut s = 0.0;
        for _ in 0..50 {
            let r = node_force(&law, Vector3::new(0.0, 0.0, s)).z - p;
            let k = law.evaluate(&at(Vector3::new(0.0, 0.0, s))).k[(2, 2)];
            let ds = r / k;
            s += ds;
            if ds.abs() < 1e-18 {
                break;
            }
        }
        s
    };
    let p_lift = f0 * (1.0 + kc / kn);
    let mut worst: f64 = 0.0;
    for &p in &[10.0, 50.0, 99.0, 100.5, 120.0, 300.0] {
        let s = solve(p);
        let exact = if p < p_lift { -p / (kn + kc) } else { (f0 - p) / kc };
        let e = (s - exact).abs() / exact.abs();
        println!("pull {p:6.1} N: s = {s:.6e} m (analytic {exact:.6e}), seat open {}", law.gap(&Vector3::new(0.0, 0.0, s)) > 0.0);
        worst = worst.max(e);
        assert_eq!(law.gap(&Vector3::new(0.0, 0.0, s)) > 0.0, p > p_lift, "pull {p}");
    }
    // The laws are piecewise linear: round-off only.
    assert!(worst < 1e-9, "relative error {worst}");
}

#[test]
fn seat_friction_sticks_with_k_stick_then_slips_at_mu_times_the_preload() {
    // Displacement-controlled tangential ramp on a preloaded seat (N = f0 at s = 0): the
    // friction force is k_t x while k_t x < mu N, then mu N (committed after every step).
    let (f0, kt, mu) = (200.0, 1e7, 0.25);
    let mut law = PairLaw::seat("seat", &params(1e9, kt, mu, 0.0), Vector3::z(), f0, 0.0).unwrap();
    let mut worst_stick: f64 = 0.0;
    let mut worst_slip: f64 = 0.0;
    let mut first_slip = None;
    for i in 1..=100 {
        let x = i as f64 * 1e-7; // up to 10 um; slip at mu f0 / kt = 5 um
        let du = Vector3::new(x, 0.0, 0.0);
        let t = node_force(&law, du).x;
        if kt * x < mu * f0 * (1.0 - 1e-9) {
            worst_stick = worst_stick.max((t + kt * x).abs() / (kt * x));
        } else {
            worst_slip = worst_slip.max((t.abs() - mu * f0).abs() / (mu * f0));
            if first_slip.is_none() {
                first_slip = Some(x);
            }
        }
        law.commit(&at(du));
    }
    println!("stick: friction = -k_t x within {worst_stick:.1e}; slip from x = {:?} m at |t| = mu N within {worst_slip:.1e}", first_slip);
    assert!(worst_stick < 1e-9 && worst_slip < 1e-9);
    assert!(law.committed_slipping());
}

#[test]
fn pair_tangents_match_finite_differences() {
    let p = params(1e9, 5e8, 0.2, 40.0);
    let n = Vector3::new(0.3, -0.5, 0.8).normalize();
    let v = Vector3::new(1e-3, -2e-3, 5e-4);
    let mut cases = Vec::new();
    // Surface pair, gap 0.1 mm, pressed in by 1 um (stick at the initial anchor).
    let sp = PairLaw::surface("bore", &p, n, 1e-4).unwrap();
    cases.push(("surface stick", sp.clone(), -n * 1.01e-4 + Vector3::new(2e-7, 1e-7, 0.0)));
    // The same after a committed state far away in the tangent plane: slipping.
    let mut sl = sp;
    let t = n.cross(&Vector3::x()).normalize();
    sl.commit(&at(-n * 1.01e-4 + t * 3e-5));
    cases.push(("surface slip", sl, -n * 1.01e-4));
    // Seat pair with its clip spring, sticking and lifted off.
    let seat = PairLaw::seat("seat", &p, Vector3::z(), 80.0, 3e4).unwrap();
    cases.push(("seat stick", seat.clone(), Vector3::new(1e-8, -0.5e-8, 1e-8)));
    cases.push(("seat lifted", seat, Vector3::new(0.0, 0.0, -1e-6)));
    for (label, law, du) in cases {
        let s = RelativeState { du, dtheta: Vector3::zeros(), v, w: Vector3::zeros() };
        let out = law.evaluate(&s);
        let (kfd, _) = finite_difference_tangent(&law, &s, 1e-12);
        let (_, cfd) = finite_difference_tangent(&law, &s, 1e-8);
        let ek = (out.k - kfd).norm() / out.k.norm();
        let ec = (out.c - cfd).norm() / out.c.norm().max(1e-300);
        println!("{label}: slipping {}, lifted {}, |K-K_fd|/|K| = {ek:.2e}, |C-C_fd|/|C| = {ec:.2e}", out.state.slipping, out.state.lifted_off);
        assert!(ek < 1e-6, "{label}: K error {ek}");
        assert!(out.c.norm() == 0.0 || ec < 1e-6, "{label}: C error {ec}");
    }
}

fn load_small() -> Solved {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let opts = SystemOptions { cache_dir: root.join("reductions/cache"), ..Default::default() };
    solve(&root.join("tests/data/chuck/chuck_bit.toml"), &opts, &|_: &str| {}).expect("chuck model solves")
}

#[test]
fn assembled_contact_tangent_matches_finite_differences_of_the_residual() {
    let mut s = load_small();
    let no = NonlinearOptions {
        runup: RunupOptions { from_rpm: Some(0.0), to_rpm: Some(0.0), duration_s: 0.0, hold_s: 1.0, imbalance: false, tumble: false, plots: false, ..Default::default() },
        prescribed_speed: true,
        ..Default::default()
    };
    let mut prob = NonlinearProblem::build(&mut s, &no).unwrap();
    let m = prob.modes();
    let row = prob.sensor_row(&s.model, 0);
    // A state past the pin lift-off: the initial tangent's response to 150 N at the tip; the
    // friction history committed at half of it so that pairs slip.
    let zeros = vec![0.0; m];
    let (mut k, mut c, mut mm) = (faer::Mat::<f64>::zeros(m, m), faer::Mat::<f64>::zeros(m, m), faer::Mat::<f64>::zeros(m, m));
    prob.tangent(0.0, &zeros, &zeros, &zeros, k.as_mut(), c.as_mut(), mm.as_mut());
    let rhs = faer::Mat::<f64>::from_fn(m, 1, |i, _| 150.0 * row[i]);
    let z1 = faer::linalg::solvers::Solve::solve(&k.partial_piv_lu(), rhs.as_ref());
    let z: Vec<f64> = (0..m).map(|i| z1[(i, 0)]).collect();
    let half: Vec<f64> = z.iter().map(|x| 0.5 * x).collect();
    prob.commit(0.0, &half, &zeros, &zeros);
    let vel: Vec<f64> = z.iter().map(|x| 30.0 * x).collect();
    let mut r = vec![0.0; m];
    prob.residual(0.0, &z, &vel, &zeros, &mut r);
    let st = prob.contact_states();
    println!("{st:?}");
    assert!(st[0].seats_closed < st[0].seat_pairs && st[0].seats_closed > 0, "some seats open, some closed: {st:?}");
    assert!(st[0].seats_slipping + st[0].surface_slipping > 0, "some pairs slip: {st:?}");
    k.fill(0.0);
    c.fill(0.0);
    mm.fill(0.0);
    prob.tangent(0.0, &z, &vel, &zeros, k.as_mut(), c.as_mut(), mm.as_mut());
    let zn = z.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let vn = vel.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let states = |prob: &mut NonlinearProblem, q: &[f64], v: &[f64]| {
        let mut r = vec![0.0; q.len()];
        prob.residual(0.0, q, v, &vec![0.0; q.len()], &mut r);
        format!("{:?}", prob.contact_states())
    };
    let s0 = states(&mut prob, &z, &vel);
    // Central differences of the residual column by column (columns across which a pair
    // changes state -- stick/slip, open/closed -- are skipped: the law is only piecewise
    // smooth; their number is reported).
    let mut worst = [0.0f64; 2];
    let mut skipped = 0;
    let (mut rp, mut rm) = (vec![0.0; m], vec![0.0; m]);
    let (mut nk, mut nc) = (0.0f64, 0.0f64);
    for j in 0..m {
        for i in 0..m {
            nk = nk.max(k[(i, j)].abs());
            nc = nc.max(c[(i, j)].abs());
        }
    }
    for j in 0..m {
        for (w, h, on_v) in [(0usize, 1e-8 * zn, false), (1, 1e-8 * vn, true)] {
            let (mut a, mut b) = (z.clone(), z.clone());
            let (mut va, mut vb) = (vel.clone(), vel.clone());
            if on_v {
                va[j] += h;
                vb[j] -= h;
            } else {
                a[j] += h;
                b[j] -= h;
            }
            if states(&mut prob, &a, &va) != s0 || states(&mut prob, &b, &vb) != s0 {
                skipped += 1;
                continue;
            }
            prob.residual(0.0, &a, &va, &zeros, &mut rp);
            prob.residual(0.0, &b, &vb, &zeros, &mut rm);
            let mat = if on_v { &c } else { &k };
            let nrm = if on_v { nc } else { nk };
            for i in 0..m {
                let fd = (rp[i] - rm[i]) / (2.0 * h);
                worst[w] = worst[w].max((fd - mat[(i, j)]).abs() / nrm);
            }
        }
    }
    println!("assembled tangent vs central differences ({m} coordinates, {skipped} columns skipped for a state change): K max error {:.2e} of max |K| {nk:.3e}; C {:.2e} of {nc:.3e}", worst[0], worst[1]);
    assert!(skipped < m / 4, "too many state changes: {skipped}");
    assert!(worst[0] < 1e-6, "K: {}", worst[0]);
    assert!(worst[1] < 1e-6, "C: {}", worst[1]);
}

#[test]
fn chuck_lateral_load_deflection_has_two_kinks_and_recovers() {
    use rotorcms::system::nonlinear_static::{run_static, StaticOptions};
    let dir = std::env::temp_dir().join(format!("rotorcms_test_chuck_static_{}", std::process::id()));
    let o = StaticOptions { at: "tip_y".into(), force_n: 600.0, steps: 120, hold: vec![], nonlinear_connectors: vec![], plots: false };
    let c = run_static(&mut load_small(), &o, &dir).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let k = &c.stiffness_n_per_m;
    let k0 = k[0];
    let st = |i: usize| &c.contacts[i][0];
    for (i, kk) in k.iter().enumerate().step_by(5) {
        let s = st(i);
        println!("{:6.1} N  {:9.3} um  k {:10.4e}  seats closed {:2}/{} slipping {:2}  surface closed {:2}/{} slipping {:2}", c.force_n[i + 1], c.deflection_m[i + 1] * 1e6, kk, s.seats_closed, s.seat_pairs, s.seats_slipping, s.surface_closed, s.surface_pairs, s.surface_slipping);
    }
    // Soft zones: steps whose secant stiffness is below 30 % of the initial one.
    let soft: Vec<bool> = k.iter().map(|x| *x < 0.3 * k0).collect();
    let mut zones = Vec::new();
    let mut i = 0;
    while i < soft.len() {
        if soft[i] {
            let j0 = i;
            while i < soft.len() && soft[i] {
                i += 1;
            }
            zones.push((j0, i - 1));
        }
        i += 1;
    }
    println!("initial stiffness {k0:.4e} N/m; soft zones (steps): {zones:?}; last {:.4e} N/m", k.last().unwrap());
    assert!(zones.len() >= 2, "two kinks expected: {zones:?}");
    let (a, b) = (zones[0], zones[1]);
    // First kink: pin lift-off (seat pairs open), at about the rigid tripod's lift-off load:
    // preload F0 pressing three pins at radius r; the moment F L about the seat plane unloads
    // the pin farthest from the neutral axis, M = F0 r / sqrt(3) (pins at 0, 120, 240 deg,
    // load along y) with r = 32.5 mm (mid-height of the pins) and L = 0.494 m (tip to seats).
    let f_lift = 2500.0 * 0.0325 / 3f64.sqrt() / 0.494;
    // Onset of the first kink: the first step softer than 80 % of the initial stiffness.
    let onset = k.iter().position(|x| *x < 0.8 * k0).unwrap();
    let f_a = c.force_n[onset + 1];
    println!("first kink from {f_a:.1} N, rigid tripod estimate {f_lift:.1} N");
    assert!((f_a / f_lift - 1.0).abs() < 0.15, "lift-off at {f_a} N vs {f_lift} N");
    assert!(st(a.1).seats_closed < st(0).seats_closed, "seats open at the first kink");
    // Between the kinks the stiffness is back up (a contact closes), and the second kink slips.
    assert!(k[a.1 + 1..b.0].iter().any(|x| *x > 0.7 * k0), "stiff stretch between the kinks");
    assert!((b.0..=b.1).any(|i| st(i).seats_slipping + st(i).surface_slipping > 0), "slip at the second kink");
    // After them: back near the initial stiffness.
    let last = *k.last().unwrap();
    assert!((last / k0 - 1.0).abs() < 0.15, "final stiffness {last} vs initial {k0}");
}

#[test]
fn bad_chuck_contact_input_names_the_connector_and_field() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("tests/data/chuck/chuck_bit.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for (from, to, what) in [
        ("seat_radius = 0.0305\n", "", "seat_radius"),
        ("mu = 0.2\n", "mu = -0.2\n", "mu"),
        ("k_normal = 1.0e9\n", "k_normal = 1.0e9\nk_bogus = 3.0\n", "k_bogus"),
        ("seat_radius = 0.0305\n", "seat_radius = 0.5\n", "seat_radius"),
    ] {
        let bad = text.replacen(from, to, 1);
        let e = rotorcms::system::model::SystemModel::from_str(&bad, &path, &root.join("reductions/cache"), None, &|_: &str| {}).err().expect("bad input must fail");
        let msg = format!("{e:#}");
        println!("{msg}");
        assert!(msg.contains("chuck_clamp") && msg.contains(what), "{msg}");
    }
}

#[test]
fn contact_runup_of_the_default_model_passes_both_resonances() {
    // The 10 s run-up 1000 -> 8000 rpm of the default model with the chuck contact evaluated
    // pair by pair (free spin through the drive). Before the damped Newton and rho_inf = 0 for
    // contact runs, Newton cycled between contact states through the resonances (13 462 step
    // cuts on 0.5 s of the ramp); now the run must get through with few cuts, and show the
    // dissertation's result (a): the shaft's 1x resonance first, the sleeve's second.
    use rotorcms::system::{nonlinear, runup};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let so = SystemOptions { cache_dir: root.join("reductions/cache"), ..Default::default() };
    let mut s = solve(&root.join("substructures/coring_tool.toml"), &so, &|_: &str| {}).unwrap();
    let ro = RunupOptions { plots: false, ..Default::default() };
    let dir = std::env::temp_dir().join(format!("rotorcms_test_contact_runup_{}", std::process::id()));
    let lin = runup::run_runup(&s, &ro, &dir.join("linear")).unwrap();
    let no = NonlinearOptions { runup: ro, nonlinear_connectors: vec!["chuck_clamp".into()], ..Default::default() };
    let (nl, r) = nonlinear::run_nonlinear_runup(&mut s, &no, &dir.join("nonlinear")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(r.failure.is_none());
    let nominal = (10.0 / 1.25e-4) as usize;
    eprintln!("{}; contact {:?}", r.stats, r.contact);
    assert!(r.stats.steps >= nominal && r.stats.step_cuts < nominal / 50, "{} steps, {} step cuts", r.stats.steps, r.stats.step_cuts);
    assert!(r.stats.newton_per_step() < 8.0, "{:.2} Newton iterations per step", r.stats.newton_per_step());
    let fwd = |sum: &runup::RunupSummary, label: &str| sum.whirl_order_peaks.iter().find(|p| p.label == label && p.sensor.ends_with("forward")).unwrap().peak_rpm;
    let (shaft, sleeve) = (fwd(&nl, "1x shaft"), fwd(&nl, "1x sleeve"));
    let (shaft_lin, sleeve_lin) = (fwd(&lin, "1x shaft"), fwd(&lin, "1x sleeve"));
    eprintln!("forward 1x peaks with contact: shaft {shaft:.0} rpm, sleeve {sleeve:.0} rpm; linear run-up (all pairs tied) {shaft_lin:.0} / {sleeve_lin:.0} rpm");
    assert!(shaft < sleeve, "shaft 1x first: {shaft} vs {sleeve} rpm");
    // Only the closed pairs carry (the linear analysis ties all 273 with k_normal in every
    // direction), so the resonances can only move down (+0.5 %: the free-spin/drive parity
    // of the nonlinear run-up with linear connectors); measured -3.1 % / -1.8 %, the bound
    // of 6 % allows about twice that.
    for (n, l) in [(shaft, shaft_lin), (sleeve, sleeve_lin)] {
        assert!(n < 1.005 * l && n > 0.94 * l, "{n} vs linear {l} rpm");
    }
    // Normal clamping (the serial product, dissertation 7.3): the preloaded pins hold the bit
    // through both resonances. A seat node may unload at the resonance peaks (the pressure
    // moves across the pin face) but no pin lifts off as a whole and the bit never touches
    // the bore: it does not tilt in the chuck.
    let c = &r.contact[0];
    assert_eq!(c.steps, r.stats.steps);
    assert_eq!(c.pins, 3, "{c:?}");
    assert_eq!(c.max_pins_lifted, 0, "a pin lifted off in normal operation: {c:?}");
    assert_eq!(c.max_surface_closed, 0, "the bit touched the bore: {c:?}");
    assert!(c.min_seats_closed as f64 >= 0.75 * c.seat_pairs as f64, "{c:?}");
}

#[test]
fn reduced_preload_and_added_imbalance_tilt_the_bit_with_a_jump() {
    // Dissertation 7.4.3 (Fig. 7.12, 7.14): the chuck's preload cut to a quarter, an added
    // imbalance mass at the crown (8 g instead of 2 g) and the chuck's radial play at 0.3 mm.
    // Below the critical speed the imbalance moment exceeds the clamp, a pin lifts off and the
    // bit tilts in the chuck until the play is used up: the tip amplitude jumps within a few
    // revolutions (measured 3.2x in 7 revolutions at 4280 rpm; the thesis: about 4x in two
    // revolutions) and the drive loses speed.
    use rotorcms::system::{chuck_events, nonlinear};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let set = ["connector.chuck_clamp.preload=2500", "connector.disk_spring_pack.preload=2500", "imbalance.crown.mass=0.008", "connector.chuck_clamp.clearance=3e-4"];
    let so = SystemOptions { cache_dir: root.join("reductions/cache"), set: set.iter().map(|x| x.to_string()).collect(), ..Default::default() };
    let mut s = solve(&root.join("substructures/coring_tool.toml"), &so, &|_: &str| {}).unwrap();
    let ro = RunupOptions { plots: false, from_rpm: Some(3000.0), to_rpm: Some(6000.0), duration_s: 5.0, ..Default::default() };
    let no = NonlinearOptions { runup: ro, nonlinear_connectors: vec!["chuck_clamp".into()], ..Default::default() };
    let r = nonlinear::simulate(&mut s, &no).unwrap();
    assert!(r.failure.is_none(), "{:?}", r.failure);
    let ev = chuck_events::chuck_events(&s.model, &r);
    eprintln!("{}; {:?}", r.stats, ev);
    let e = &ev[0];
    let crit = 4900.0; // forward 1x peak of the linear run-up with this imbalance (rpm)
    let rpm = e.first_lift_rpm.expect("a pin must lift off");
    assert!(rpm < 0.95 * crit, "lift-off at {rpm} rpm, not below the critical speed");
    let jump = e.jump_ratio.unwrap();
    assert!(jump > 2.5, "tip amplitude jump {jump:.2}x");
    assert!(e.jump_revolutions.unwrap() <= 10.0, "{:?} revolutions", e.jump_revolutions);
    assert!(r.contact[0].max_surface_closed > 0, "the tilted bit must reach the bore (play used up)");
}

#[test]
fn contact_rho_inf_out_of_range_is_an_input_error_naming_the_file() {
    let mut s = load_small();
    s.model.spec.nonlinear.contact_rho_inf = 1.5;
    let no = NonlinearOptions {
        runup: RunupOptions { from_rpm: Some(0.0), to_rpm: Some(0.0), duration_s: 0.0, hold_s: 1e-3, imbalance: false, tumble: false, plots: false, ..Default::default() },
        prescribed_speed: true,
        ..Default::default()
    };
    let e = rotorcms::system::nonlinear::simulate(&mut s, &no).err().expect("rho_inf 1.5 must be refused");
    let msg = format!("{e:#}");
    println!("{msg}");
    assert!(msg.contains("contact_rho_inf") && msg.contains("chuck_bit.toml"), "{msg}");
}
