//! Generalized-alpha on vector-space problems: order of accuracy, spectral radius, Duffing
//! against RK4, and the failure / step-cutting path.

use faer::{Mat, MatMut};
use nalgebra::Matrix3;
use std::f64::consts::TAU;
use rotorcms::dynamics::{
    DynamicProblem, Formulation, Integrator, LinearSystem, Options, State, Status,
};

fn sdof(omega: f64, zeta: f64, force: Option<Box<dyn FnMut(f64, &mut [f64])>>) -> LinearSystem {
    LinearSystem::new(
        Mat::from_fn(1, 1, |_, _| 1.0),
        Mat::from_fn(1, 1, |_, _| 2.0 * zeta * omega),
        Mat::from_fn(1, 1, |_, _| omega * omega),
        force,
    )
    .unwrap()
}

fn opts(rho: f64, h: f64, t_end: f64, form: Formulation) -> Options {
    let mut o = Options::new(rho, h, t_end).unwrap();
    o.formulation = form;
    o
}

/// (a) Undamped SDOF, q(0) = 1: error in q and v at t = 2 s against cos, order ~2.
#[test]
fn sdof_second_order_for_all_rho() {
    let w = 2.0 * std::f64::consts::PI;
    let t_end = 2.0;
    for form in [Formulation::ArnoldBruls, Formulation::ChungHulbert] {
        for rho in [0.0, 0.5, 0.9, 1.0] {
            let mut errs = Vec::new();
            for h in [0.02, 0.01, 0.005] {
                let mut p = sdof(w, 0.0, None);
                let mut it = Integrator::new(&mut p, opts(rho, h, t_end, form), 0.0, &[1.0], &[0.0], None).unwrap();
                let r = it.run(&mut p);
                assert!(r.status.is_completed());
                let eq = r.state.q[0] - (w * t_end).cos();
                let ev = (r.state.v[0] + w * (w * t_end).sin()) / w;
                errs.push((eq * eq + ev * ev).sqrt());
            }
            let r1 = errs[0] / errs[1];
            let r2 = errs[1] / errs[2];
            println!("SDOF {form:?} rho_inf {rho}: errors {:.3e} {:.3e} {:.3e}, ratios {r1:.3} {r2:.3}", errs[0], errs[1], errs[2]);
            assert!(r2 > 3.7 && r2 < 4.3, "{form:?} rho {rho}: ratio {r2}");
        }
    }
}

/// (a') Damped, forced SDOF against the closed-form solution (Arnold-Bruls form).
#[test]
fn forced_damped_sdof_matches_closed_form() {
    let (w, z, f0, wf) = (3.0f64, 0.05f64, 2.0f64, 2.0f64);
    // Steady state plus free part; q(0) = v(0) = 0.
    let wd = w * (1.0 - z * z).sqrt();
    let den = (w * w - wf * wf).powi(2) + (2.0 * z * w * wf).powi(2);
    let (a, b) = (f0 * (w * w - wf * wf) / den, f0 * 2.0 * z * w * wf / den); // a cos + b sin
    let c1 = -a;
    let c2 = (-(b * wf) + z * w * c1) / wd;
    let exact = |t: f64| a * (wf * t).cos() + b * (wf * t).sin() + (-z * w * t).exp() * (c1 * (wd * t).cos() + c2 * (wd * t).sin());
    let mut errs = Vec::new();
    for h in [0.02, 0.01, 0.005] {
        let mut p = sdof(w, z, Some(Box::new(move |t, f: &mut [f64]| f[0] = f0 * (wf * t).cos())));
        let mut it = Integrator::new(&mut p, opts(0.8, h, 5.0, Formulation::ArnoldBruls), 0.0, &[0.0], &[0.0], None).unwrap();
        let r = it.run(&mut p);
        let e = r.history.t.iter().zip(&r.history.q).fold(0.0f64, |m, (t, q)| m.max((q[0] - exact(*t)).abs()));
        errs.push(e);
    }
    println!("forced damped SDOF: max errors {:.3e} {:.3e} {:.3e}", errs[0], errs[1], errs[2]);
    let ratio = errs[1] / errs[2];
    assert!(ratio > 3.6 && ratio < 4.4, "ratio {ratio}");
    assert!(errs[2] < 1e-4);
}

/// Amplification matrix of one step for a free undamped oscillator (omega = 1) at step h,
/// in the scaled state (q, h v, h^2 a) (a = auxiliary acceleration for Arnold-Bruls, q'' for
/// Chung-Hulbert, where q'' is a state of its own).
fn amplification(rho: f64, h: f64, form: Formulation) -> Matrix3<f64> {
    let mut p = sdof(1.0, 0.0, None);
    let mut it = Integrator::new(&mut p, opts(rho, h, 10.0 * h, form), 0.0, &[1.0], &[0.0], None).unwrap();
    let mut a = Matrix3::zeros();
    for j in 0..3 {
        let mut x = [0.0; 3];
        x[j] = 1.0;
        let (q, v, acc) = (x[0], x[1] / h, x[2] / (h * h));
        let qdd = match form {
            Formulation::ArnoldBruls => -q, // equilibrium holds at every step
            Formulation::ChungHulbert => acc,
        };
        it.set_state(State { t: 0.0, q: vec![q], v: vec![v], qdd: vec![qdd], a: vec![acc] }).unwrap();
        it.step(&mut p, h).unwrap();
        let s = it.state();
        let acc1 = match form {
            Formulation::ArnoldBruls => s.a[0],
            Formulation::ChungHulbert => s.qdd[0],
        };
        a[(0, j)] = s.q[0];
        a[(1, j)] = s.v[0] * h;
        a[(2, j)] = acc1 * h * h;
    }
    a
}

/// Closed-form one-step amplification matrix of either form for `q'' + q = 0` in the scaled
/// state (q, h v, h^2 a) (independent of the integrator code: the three update equations).
fn amplification_exact(rho: f64, h: f64) -> Matrix3<f64> {
    let am = (2.0 * rho - 1.0) / (rho + 1.0);
    let af = rho / (rho + 1.0);
    let g = 0.5 - am + af;
    let b = 0.25 * (1.0 - am + af).powi(2);
    let h2 = h * h;
    let lhs = Matrix3::new(1.0, 0.0, -b, 0.0, 1.0, -g, (1.0 - af) * h2, 0.0, 1.0 - am);
    let rhs = Matrix3::new(1.0, 1.0, 0.5 - b, 0.0, 1.0, 1.0 - g, -af * h2, 0.0, -am);
    lhs.lu().solve(&rhs).unwrap()
}

fn radius(a: &Matrix3<f64>) -> f64 {
    a.complex_eigenvalues().iter().fold(0.0f64, |m, l| m.max(l.norm()))
}

/// (b) Spectral radius at large omega h. The measured one-step amplification matrix equals
/// the closed form; its radius tends to rho_inf like (omega h)^(-2/3) (a Jordan block at
/// infinity), so at omega h = 1e4 it exceeds rho_inf by up to 1.5e-3 (rho_inf = 0.3:
/// 0.30149) and the 1e-3 agreement holds from omega h = 1e5 on.
#[test]
fn spectral_radius_at_large_step_is_rho_inf() {
    for form in [Formulation::ArnoldBruls, Formulation::ChungHulbert] {
        for rho in [0.0, 0.3, 0.5, 0.8, 0.9, 1.0] {
            for wh in [1e4, 1e5, 1e6] {
                let a = amplification(rho, wh, form);
                let ex = amplification_exact(rho, wh);
                let sr = radius(&a);
                println!("{form:?} rho_inf {rho}: spectral radius at omega h = {wh:.0e}: {sr:.6} (closed form {:.6})", radius(&ex));
                // Newton stops at rtol 1e-10 of the increment: agreement to ~1e-9.
                let dev = (a - ex).norm() / ex.norm();
                assert!(dev < 1e-4 && (sr - radius(&ex)).abs() < 1e-4, "{form:?} rho {rho} wh {wh}: amplification deviates by {dev:.2e}: {a} vs {ex}");
                let tol = if wh >= 1e5 { 1e-3 } else { 3e-3 };
                assert!((sr - rho).abs() < tol, "{form:?} rho {rho} wh {wh}: {sr}");
            }
            // Low frequencies are hardly damped.
            let sr = radius(&amplification(rho, 1e-2, form));
            assert!((1.0 - sr) < 1e-5, "{form:?} rho {rho}: low-frequency radius {sr}");
        }
    }
}

/// Duffing oscillator m x'' + c x' + k x + k3 x^3 = F cos(W t).
struct Duffing {
    m: f64,
    c: f64,
    k: f64,
    k3: f64,
    f: f64,
    w: f64,
}

impl Duffing {
    fn accel(&self, t: f64, x: f64, v: f64) -> f64 {
        (self.f * (self.w * t).cos() - self.c * v - self.k * x - self.k3 * x * x * x) / self.m
    }
}

impl DynamicProblem for Duffing {
    fn ndof(&self) -> usize {
        1
    }
    fn residual(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], r: &mut [f64]) {
        r[0] = self.m * a[0] + self.c * v[0] + self.k * q[0] + self.k3 * q[0].powi(3) - self.f * (self.w * t).cos();
    }
    fn tangent(&mut self, _t: f64, q: &[f64], _v: &[f64], _a: &[f64], mut k: MatMut<'_, f64>, mut c: MatMut<'_, f64>, mut m: MatMut<'_, f64>) {
        k[(0, 0)] = self.k + 3.0 * self.k3 * q[0] * q[0];
        c[(0, 0)] = self.c;
        m[(0, 0)] = self.m;
    }
}

fn rk4(p: &Duffing, x0: f64, v0: f64, t_end: f64, n: usize) -> (f64, f64) {
    let h = t_end / n as f64;
    let (mut x, mut v) = (x0, v0);
    for i in 0..n {
        let t = i as f64 * h;
        let (k1x, k1v) = (v, p.accel(t, x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, p.accel(t + 0.5 * h, x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, p.accel(t + 0.5 * h, x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, p.accel(t + h, x + h * k3x, v + h * k3v));
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    (x, v)
}

/// (f) Strongly nonlinear Duffing oscillator against fine-step RK4: order 2, Newton path,
/// full and modified Newton agree.
#[test]
fn duffing_matches_rk4() {
    let mk = || Duffing { m: 1.0, c: 0.1, k: 1.0, k3: 5.0, f: 2.0, w: 1.2 };
    let t_end = 10.0;
    let (xr, vr) = rk4(&mk(), 1.0, 0.0, t_end, 200_000);
    let (xr2, _) = rk4(&mk(), 1.0, 0.0, t_end, 100_000);
    assert!((xr - xr2).abs() < 1e-10, "RK4 reference not converged: {xr} vs {xr2}");
    for form in [Formulation::ArnoldBruls, Formulation::ChungHulbert] {
        let mut errs = Vec::new();
        for h in [0.004, 0.002, 0.001] {
            let mut results = Vec::new();
            for reuse in [true, false] {
                let mut p = mk();
                let mut o = opts(0.8, h, t_end, form);
                o.newton.reuse_factorization = reuse;
                let mut it = Integrator::new(&mut p, o, 0.0, &[1.0], &[0.0], None).unwrap();
                let r = it.run(&mut p);
                assert!(r.status.is_completed());
                println!("Duffing {form:?} h {h} reuse {reuse}: x = {:.10} (RK4 {xr:.10}); {}", r.state.q[0], r.stats);
                results.push((r.state.q[0], r.state.v[0]));
            }
            assert!((results[0].0 - results[1].0).abs() < 1e-8, "modified vs full Newton differ");
            errs.push(((results[1].0 - xr).powi(2) + (results[1].1 - vr).powi(2)).sqrt());
        }
        let ratio = errs[1] / errs[2];
        println!("Duffing {form:?}: errors {:.3e} {:.3e} {:.3e}, ratio {ratio:.3}", errs[0], errs[1], errs[2]);
        assert!(ratio > 3.5 && ratio < 4.5, "ratio {ratio}");
        assert!(errs[2] < 1e-3);
    }
}

/// Two-DOF chain whose "connector" residual turns NaN after `t_fail` (permanently, or only on
/// the first attempt when `transient`).
struct Breaking {
    inner: LinearSystem,
    t_fail: f64,
    transient: bool,
    tripped: bool,
    commits: usize,
}

impl DynamicProblem for Breaking {
    fn ndof(&self) -> usize {
        2
    }
    fn residual(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], r: &mut [f64]) {
        self.inner.residual(t, q, v, a, r);
        if t > self.t_fail && !(self.transient && self.tripped) {
            r[1] = f64::NAN;
            self.tripped = true;
        }
    }
    fn tangent(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], k: MatMut<'_, f64>, c: MatMut<'_, f64>, m: MatMut<'_, f64>) {
        self.inner.tangent(t, q, v, a, k, c, m);
    }
    fn commit(&mut self, _t: f64, _q: &[f64], _v: &[f64], _a: &[f64]) {
        self.commits += 1;
    }
    fn diagnose(&self, r: &[f64]) -> String {
        let i = r.iter().position(|x| !x.is_finite()).unwrap_or(0);
        format!("connector 'bearing {}' (DOF {i})", i + 1)
    }
}

fn chain() -> LinearSystem {
    let k = Mat::from_fn(2, 2, |i, j| if i == j { 2.0e4 } else { -1.0e4 });
    LinearSystem::new(Mat::identity(2, 2), Mat::zeros(2, 2), k, None).unwrap()
}

/// (e) Permanent failure: stops with a report naming time and location; earlier results kept.
#[test]
fn failure_reports_time_and_location_and_keeps_results() {
    let mut p = Breaking { inner: chain(), t_fail: 0.5, transient: false, tripped: false, commits: 0 };
    let h = 1e-3;
    let mut it = Integrator::new(&mut p, opts(0.8, h, 1.0, Formulation::ArnoldBruls), 0.0, &[0.01, 0.0], &[0.0, 0.0], None).unwrap();
    let r = it.run(&mut p);
    let Status::Failed(f) = &r.status else { panic!("expected failure, got {:?}", r.status) };
    let msg = f.to_string();
    println!("{msg}\n{}", r.stats);
    assert!(f.time <= 0.5 + 1e-12 && f.time > 0.5 - h, "failure time {}", f.time);
    assert!(msg.contains("t = 4.99") || msg.contains("t = 5.00"), "{msg}");
    assert!(msg.contains("bearing 2") && msg.contains("not finite"), "{msg}");
    assert_eq!(r.stats.step_cuts, 10); // h / 1024 = h_min
    let t_last = *r.history.t.last().unwrap();
    assert!((t_last - f.time).abs() < 1e-12, "history ends at {t_last}");
    assert_eq!(r.history.t.len(), r.stats.steps + 1);
    assert_eq!(p.commits, r.stats.steps);
    assert!(r.history.q.iter().all(|q| q.iter().all(|x| x.is_finite())));
}

/// Transient failure: one NaN attempt near t = 0.3 is absorbed by a step cut; the step grows
/// back and the result still matches the undisturbed run.
#[test]
fn transient_failure_is_absorbed_by_step_cut() {
    let h = 1e-3;
    let run = |t_fail: f64| {
        let mut p = Breaking { inner: chain(), t_fail, transient: true, tripped: false, commits: 0 };
        let mut it = Integrator::new(&mut p, opts(0.8, h, 1.0, Formulation::ArnoldBruls), 0.0, &[0.01, 0.0], &[0.0, 0.0], None).unwrap();
        it.run(&mut p)
    };
    let r = run(0.3);
    let clean = run(f64::INFINITY);
    println!("transient failure: {}", r.stats);
    assert!(r.status.is_completed(), "{:?}", r.status);
    assert_eq!(r.stats.step_cuts, 1);
    assert!((r.stats.h_min_used - h / 2.0).abs() < 1e-15);
    assert!(r.stats.steps > clean.stats.steps && r.stats.steps < clean.stats.steps + 10, "step did not grow back");
    let d = (r.state.q[0] - clean.state.q[0]).abs();
    assert!(d < 1e-4 * 0.01, "disturbed run differs by {d}");
}

/// Bad input is an error, not a panic.
#[test]
fn bad_options_are_errors() {
    let mut p = sdof(1.0, 0.0, None);
    assert!(Options::new(1.2, 1e-3, 1.0).is_err());
    let mut o = opts(0.5, 1e-3, 1.0, Formulation::ArnoldBruls);
    o.h = -1.0;
    assert!(Integrator::new(&mut p, o, 0.0, &[0.0], &[0.0], None).is_err());
    let o = opts(0.5, 1e-3, 1.0, Formulation::ArnoldBruls);
    assert!(Integrator::new(&mut p, o, 0.0, &[0.0, 1.0], &[0.0], None).is_err());
}

/// Forced oscillator with a steep saturating spring F tanh(x / eps) (a regularized Coulomb
/// friction or contact force): F / eps is 250x the iteration matrix's mass term, so a full
/// Newton step from the flat side of the tanh jumps across the steep zone to the other flat
/// side and back (the cycling of the chuck contact's run-up).
struct Saturating {
    w: f64,
    zeta: f64,
    f: f64,
    eps: f64,
    p: f64,
    wf: f64,
}

impl Saturating {
    fn accel(&self, t: f64, x: f64, v: f64) -> f64 {
        self.p * (self.wf * t).sin() - 2.0 * self.zeta * self.w * v - self.w * self.w * x - self.f * (x / self.eps).tanh()
    }
}

impl DynamicProblem for Saturating {
    fn ndof(&self) -> usize {
        1
    }
    fn residual(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], r: &mut [f64]) {
        r[0] = a[0] - self.accel(t, q[0], v[0]);
    }
    fn tangent(&mut self, _t: f64, q: &[f64], _v: &[f64], _a: &[f64], mut k: MatMut<'_, f64>, mut c: MatMut<'_, f64>, mut m: MatMut<'_, f64>) {
        let th = (q[0] / self.eps).tanh();
        k[(0, 0)] = self.w * self.w + self.f / self.eps * (1.0 - th * th);
        c[(0, 0)] = 2.0 * self.zeta * self.w;
        m[(0, 0)] = 1.0;
    }
}

/// (g) Damped Newton (`NewtonOptions::line_search`) on the saturating spring: without it the
/// steps through the steep zone fail and are cut; with it none is cut, and the history
/// follows a fine-step RK4 reference.
#[test]
fn line_search_passes_a_steep_saturating_force_without_step_cuts() {
    let mk = || Saturating { w: TAU, zeta: 0.05, f: 100.0, eps: 1e-5, p: 150.0, wf: TAU * 1.3 };
    let (h, t_end) = (0.01, 3.0);
    // RK4 reference on a step that resolves the steep zone (F / eps = 1e7: period 2 ms).
    let n_ref = 3_000_000;
    let mut reference = Vec::new();
    {
        let p = mk();
        let hr = t_end / n_ref as f64;
        let (mut x, mut v) = (0.0, 0.0);
        for i in 0..n_ref {
            if i % (n_ref / 300) == 0 {
                reference.push(x);
            }
            let t = i as f64 * hr;
            let (k1x, k1v) = (v, p.accel(t, x, v));
            let (k2x, k2v) = (v + 0.5 * hr * k1v, p.accel(t + 0.5 * hr, x + 0.5 * hr * k1x, v + 0.5 * hr * k1v));
            let (k3x, k3v) = (v + 0.5 * hr * k2v, p.accel(t + 0.5 * hr, x + 0.5 * hr * k2x, v + 0.5 * hr * k2v));
            let (k4x, k4v) = (v + hr * k3v, p.accel(t + hr, x + hr * k3x, v + hr * k3v));
            x += hr / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            v += hr / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        }
        reference.push(x);
    }
    let amp = reference.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut cuts = Vec::new();
    for ls in [false, true] {
        let mut p = mk();
        let mut o = opts(0.8, h, t_end, Formulation::ArnoldBruls);
        o.newton.line_search = ls;
        o.record_every = 1;
        let mut it = Integrator::new(&mut p, o, 0.0, &[0.0], &[0.0], None).unwrap();
        let r = it.run(&mut p);
        assert!(r.status.is_completed(), "line search {ls}: {:?}", r.status);
        // Deviation from the reference at the 300 sample times (every 10 ms).
        let mut worst = 0.0f64;
        for (k, xr) in reference.iter().enumerate() {
            let ts = k as f64 * 0.01;
            let j = r.history.t.iter().position(|t| (t - ts).abs() < 1e-9);
            if let Some(j) = j {
                worst = worst.max((r.history.q[j][0] - xr).abs());
            }
        }
        println!("line search {ls}: {}, {} halvings; max deviation from RK4 {:.3e} of amplitude {amp:.3e}", r.stats, r.stats.line_search_cuts, worst);
        // The saturating force is a smoothed jump of 2F at x = 0; generalized-alpha at
        // h = 0.01 s (omega h = 0.06) follows the reference to a few per cent of the amplitude.
        assert!(worst < 0.05 * amp, "line search {ls}: deviation {worst} vs amplitude {amp}");
        cuts.push(r.stats.step_cuts);
    }
    assert!(cuts[0] > 0, "full Newton should need step cuts on this problem (else the test shows nothing)");
    assert_eq!(cuts[1], 0, "damped Newton: no step cuts");
}
