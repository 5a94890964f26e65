//! Torque-free spinning flexible rotor: a free floating superelement body (a short thick tube,
//! Craig-Bampton reduced with an RBE3 hub interface on its bore as the frame), spun about its
//! axis of largest inertia with a small transverse perturbation, trapezoidal setting
//! rho_inf = 1, no damping.
//!
//! Reference: the exact solution conserves the total energy (kinetic + strain) and the linear
//! and angular momentum (no external forces); the checks are 1e-4 relative over 1000
//! revolutions (as the rigid torque-free body of tests/dynamics_rigid.rs). Also: the analytic
//! mass matrix and the Lie-group tangent (K T(delta)) against finite differences of the
//! residual through `compose`.

use faer::Mat;
use nalgebra::{Matrix3, Vector3};
use rotorcms::dynamics::{DynamicProblem, Integrator, Options};
use rotorcms::mesh::generators::{generate, parse_part_toml};
use rotorcms::multibody::{FloatingBody, FrameMotion};
use rotorcms::reduction::coupling::{CouplingKind, Interface};
use rotorcms::reduction::craig_bampton::{ModeSelection, ReductionSettings, Superelement, reduce};

/// A short thick tube (OD 0.3 m, ID 0.1 m, length 0.05 m) of a soft material
/// (E = 20 MPa, rubber-like) so the elastic modes (45-220 Hz) are within an order of
/// magnitude of the spin (8 Hz) and the elastic motion carries a visible share of the energy.
fn rotor(modes: usize) -> Superelement {
    let t = r#"
[part]
kind = "tube"
name = "rotor"
units = "SI"
outer_diameter = 0.3
wall = 0.1
length = 0.05
material = "m"
n_radial = 2
n_circumferential = 12
n_axial = 1
[[material]]
name = "m"
youngs_modulus = 2.0e7
poisson_ratio = 0.3
density = 1200.0
"#;
    let mesh = generate(&parse_part_toml(t, std::path::Path::new("rotor.toml")).unwrap()).unwrap();
    let itf = vec![Interface { name: "hub".into(), kind: CouplingKind::Rbe3, nodes: mesh.node_set("INNER").unwrap().clone() }];
    let settings = ReductionSettings {
        modes: ModeSelection::Count(modes),
        clamp_nodes: vec![],
        frame_interface: Some("hub".into()),
        spin_axis: Some(([0.0; 3], [0.0, 0.0, 1.0])),
        residual_vectors: vec!["centrifugal".into()],
    };
    reduce("rotor", &mesh, &itf, &settings, &|_| {}).unwrap()
}

/// Initial state: frame rotation `a0`, body angular velocity `w0`, frame origin velocity such
/// that the centre of mass is at rest, elastic coordinates at rest and undeformed.
fn initial(body: &FloatingBody, se: &Superelement, a0: &Matrix3<f64>, w0: [f64; 3]) -> (Vec<f64>, Vec<f64>) {
    let ne = body.n_elastic();
    let q0 = body.configuration([0.0; 3], a0, &vec![0.0; ne]);
    let c = Vector3::from(se.mass_full.centre_of_mass);
    let w = Vector3::from(w0);
    let rd = -(a0 * w.cross(&c));
    let mut v0 = vec![rd.x, rd.y, rd.z, w.x, w.y, w.z];
    v0.extend(std::iter::repeat_n(0.0, ne));
    (q0, v0)
}

#[test]
fn free_body_mass_matrix_and_tangent_are_consistent() {
    let se = rotor(4);
    let mut b = FloatingBody::new(&se, "hub", FrameMotion::Free).unwrap().with_stress_stiffening(true).unwrap();
    let n = b.ndof();
    let ne = b.n_elastic();
    let a0 = rotorcms::dynamics::so3::exp(&Vector3::new(0.3, -0.8, 1.2));
    let qe: Vec<f64> = (0..ne).map(|i| 1e-3 * (1.0 + i as f64).sin()).collect();
    let qn = b.configuration([0.5, -0.1, 0.2], &a0, &qe);
    let delta: Vec<f64> = (0..n).map(|i| 0.01 * (0.1 + 0.13 * i as f64)).collect();
    let v: Vec<f64> = (0..n).map(|i| 1.0 - 0.7 * i as f64).collect();
    let a: Vec<f64> = (0..n).map(|i| -2.0 + 0.9 * i as f64).collect();
    let mut q = vec![0.0; b.nq()];
    b.compose(&qn, &delta, &mut q);
    let (mut k, mut c, mut m) = (Mat::zeros(n, n), Mat::zeros(n, n), Mat::zeros(n, n));
    b.tangent(0.0, &q, &v, &a, k.as_mut(), c.as_mut(), m.as_mut());
    b.apply_tangent_operator(&delta, k.as_mut());
    let res = |b: &mut FloatingBody, d: &[f64], v: &[f64], a: &[f64]| {
        let mut q = vec![0.0; b.nq()];
        b.compose(&qn, d, &mut q);
        let mut r = vec![0.0; n];
        b.residual(0.0, &q, v, a, &mut r);
        r
    };
    let mut worst = [0.0f64; 3];
    for j in 0..n {
        let eps = 1e-5;
        let mut dp = delta.clone();
        dp[j] += eps;
        let mut dm = delta.clone();
        dm[j] -= eps;
        let (rp, rm) = (res(&mut b, &dp, &v, &a), res(&mut b, &dm, &v, &a));
        let mut ap = a.clone();
        ap[j] += 1.0;
        let (mp, m0) = (res(&mut b, &delta, &v, &ap), res(&mut b, &delta, &v, &a));
        for i in 0..n {
            let fk = (rp[i] - rm[i]) / (2.0 * eps);
            let fm = mp[i] - m0[i]; // the residual is linear in the accelerations
            let scale_k = 1.0 + (0..n).map(|jj| k[(i, jj)].abs()).fold(0.0, f64::max);
            let scale_m = 1.0 + (0..n).map(|jj| m[(i, jj)].abs()).fold(0.0, f64::max);
            worst[0] = worst[0].max((fk - k[(i, j)]).abs() / scale_k);
            worst[1] = worst[1].max((fm - m[(i, j)]).abs() / scale_m);
            worst[2] = worst[2].max((m[(i, j)] - m[(j, i)]).abs() / scale_m);
        }
    }
    // The one-pass iteration matrix against m M + c C + k K T(delta) from the tangent.
    let coefs = rotorcms::dynamics::IterCoefs { m: 2.5e5, c: 1.3e3, k: 1.0 };
    let mut s = Mat::zeros(n, n);
    assert!(b.iteration_matrix(0.0, &q, &v, &a, &delta, coefs, &mut s));
    let s_ref = &m * faer::Scale(coefs.m) + &c * faer::Scale(coefs.c) + &k;
    let es = (&s - &s_ref).norm_max() / s_ref.norm_max();
    println!("iteration matrix (one pass) vs m M + c C + k K T(delta): {es:.2e}");
    assert!(es < 1e-8, "iteration matrix {es:.2e}");
    println!("free floating body ({n} DOF): tangent K T(delta) vs FD {:.2e}, mass matrix vs residual {:.2e}, mass asymmetry {:.2e}", worst[0], worst[1], worst[2]);
    assert!(worst[0] < 1e-6, "K T(delta) vs finite differences {:.2e}", worst[0]);
    assert!(worst[1] < 1e-8 && worst[2] < 1e-12, "mass matrix {:.2e} {:.2e}", worst[1], worst[2]);
}

/// Max relative energy and angular-momentum errors over `revs` revolutions, and the run line.
fn spin(se: &Superelement, stiffening: bool, omega: f64, h: f64, revs: f64) -> (f64, f64, f64, String) {
    let mut b = FloatingBody::new(se, "hub", FrameMotion::Free).unwrap().with_stress_stiffening(stiffening).unwrap();
    let a0 = Matrix3::identity();
    let (q0, v0) = initial(&b, se, &a0, [0.01 * omega, -0.005 * omega, omega]);
    let t_end = revs * std::f64::consts::TAU / omega;
    let mut opts = Options::new(1.0, h, t_end).unwrap();
    opts.record_every = 100;
    opts.record_states = false;
    // The iteration matrix turns with the frame (the translation rows carry A): keep an old
    // factorization through slower contraction rather than refactor every step.
    opts.newton.theta_max = 0.5;
    opts.newton.slow_step_iterations = 8;
    opts.newton.max_iter_per_factor = 30;
    opts.newton.max_iter = 40;
    let mut it = Integrator::new(&mut b, opts, 0.0, &q0, &v0, None).unwrap();
    let t0 = std::time::Instant::now();
    let mut qmax = 0.0f64;
    let ne = b.n_elastic();
    let res = it.run_with_observer(&mut b, &mut |s| {
        qmax = s.q[12..12 + ne].iter().fold(qmax, |m, x| m.max(x.abs()));
        true
    });
    assert!(res.status.is_completed(), "{:?}", res.status);
    let e0 = res.history.energy[0].unwrap();
    let m0 = res.history.momentum[0].clone().unwrap();
    let l0 = Vector3::new(m0[3], m0[4], m0[5]);
    let p0 = Vector3::new(m0[0], m0[1], m0[2]);
    // Linear momentum change relative to the momentum of the frame origin's whirl about the
    // centre of mass, m |omega x c| (the origin is the end face's centre, on the axis 25 mm
    // from the centre of mass; the transverse omega makes it whirl).
    let c = Vector3::from(se.mass_full.centre_of_mass);
    let p_scale = se.mass_full.mass * Vector3::from([v0[3], v0[4], v0[5]]).cross(&c).norm();
    let (mut de, mut dl, mut dp) = (0.0f64, 0.0f64, 0.0f64);
    for (e, m) in res.history.energy.iter().zip(&res.history.momentum) {
        let (e, m) = (e.unwrap(), m.clone().unwrap());
        de = de.max((e.total() - e0.total()).abs() / e0.total());
        dl = dl.max((Vector3::new(m[3], m[4], m[5]) - l0).norm() / l0.norm());
        dp = dp.max((Vector3::new(m[0], m[1], m[2]) - p0).norm() / p_scale);
    }
    let ef = res.history.energy.last().unwrap().unwrap();
    let line = format!(
        "stress stiffening {stiffening}, Omega {omega} rad/s, h {h:.1e} (Omega h {:.3}), {revs} revolutions: max rel energy error {de:.2e}, max rel angular momentum error {dl:.2e}, max linear momentum change {dp:.2e} of m |omega x c|; strain energy {:.3e} of {:.3e} J, max |q_e| {qmax:.2e}; {}; {:.1} s",
        omega * h,
        ef.potential,
        ef.total(),
        res.stats,
        t0.elapsed().as_secs_f64()
    );
    (de, dl, dp, line)
}


#[test]
fn torque_free_flexible_rotor_conserves_energy_and_momentum() {
    let se = rotor(6);
    println!(
        "rotor: mass {:.3} kg, inertia about the centre of mass {:.5?} kg m^2, {} coordinates, fixed-interface modes {:.1?} Hz",
        se.mass_full.mass,
        se.mass_full.inertia_com,
        se.k.nrows,
        se.modal_frequencies_hz
    );
    let omega = 50.0;
    let (de, dl, dp, line) = spin(&se, false, omega, 2e-3, 1000.0);
    println!("{line}");
    assert!(de < 1e-4 && dl < 1e-4, "energy {de:.2e} angular momentum {dl:.2e}");
    // The Lie-group scheme conserves linear momentum only to O(h^2) when translation and
    // rotation are coupled in the mass matrix (frame origin off the centre of mass): a phase
    // error of the whirling momentum A (omega x S) against m r' that accumulates slowly
    // (2.9e-2 of that small whirl momentum, 0.053 kg m/s, after 1000 revolutions at h = 2e-3,
    // i.e. a centre-of-mass velocity of 4e-4 m/s). Checked: it is a discretization error.
    let (_, _, dp2, line) = spin(&se, false, omega, 1e-3, 100.0);
    println!("{line}");
    let (_, _, dp1, _) = spin(&se, false, omega, 2e-3, 100.0);
    let order = (dp1 / dp2).log2();
    println!("linear momentum change: {dp1:.2e} (h = 2e-3, 100 revolutions), {dp:.2e} (1000 revolutions), {dp2:.2e} (h = 1e-3); order {order:.2}");
    assert!(order > 1.5 && order < 2.5, "linear momentum change order {order}");
    // With stress stiffening the elastic force depends on omega without a matching term in
    // the rotation equation: not conservative in general; reported, loosely bounded.
    let (de, dl, _, line) = spin(&se, true, omega, 2e-3, 1000.0);
    println!("{line}");
    assert!(de < 1e-3 && dl < 1e-3, "with stress stiffening: energy {de:.2e} angular momentum {dl:.2e}");
}

/// With a prescribed constant spin Omega about z the elastic equations are the rotating-frame
/// equations of `RotatingInvariants` (verified against the full mesh in
/// tests/rotating_superelement.rs): M_t = M_ee, C_t = 2 Omega G(e), K_t = K_ee + Omega^2
/// (K_sigma(e) - S(e)), and the residual at rest is -Omega^2 f(e) (the centrifugal load).
#[test]
fn prescribed_spin_matches_rotating_frame_operators() {
    let se = rotor(4);
    let omega = 40.0;
    let motion = FrameMotion::Prescribed { axis: [0.0, 0.0, 1.0], angle: Box::new(move |t| (omega * t, omega, 0.0)) };
    let mut b = FloatingBody::new(&se, "hub", motion).unwrap().with_stress_stiffening(true).unwrap();
    let n = b.ndof();
    let keep = b.elastic_dofs().to_vec();
    let inv = se.rotating.as_ref().unwrap();
    let e = [0.0, 0.0, 1.0];
    let sub = |m: &Mat<f64>| Mat::from_fn(n, n, |i, j| m[(keep[i], keep[j])]);
    let (g, s, ks) = (sub(&inv.gyroscopic(e).unwrap()), sub(&inv.spin_softening(e).unwrap()), sub(&inv.stress_stiffening(e).unwrap()));
    let (kk, mm) = (sub(&se.k.to_faer()), sub(&se.m.to_faer()));
    let zeros = vec![0.0; n];
    let (mut kt, mut ct, mut mt) = (Mat::zeros(n, n), Mat::zeros(n, n), Mat::zeros(n, n));
    b.tangent(0.3, &zeros, &zeros, &zeros, kt.as_mut(), ct.as_mut(), mt.as_mut());
    let w2 = omega * omega;
    let k_ref = &kk + &((&ks - &s) * faer::Scale(w2));
    let c_ref = &g * faer::Scale(2.0 * omega);
    let rel = |a: &Mat<f64>, b: &Mat<f64>| (a - b).norm_max() / b.norm_max();
    let (ek, ec, em) = (rel(&kt, &k_ref), rel(&ct, &c_ref), rel(&mt, &mm));
    // Centrifugal load f(e) = sum (delta_ab - e_a e_b) q_ab.
    let f: Vec<f64> = keep.iter().map(|&i| inv.q[0][i] + inv.q[4][i]).collect();
    let mut r = vec![0.0; n];
    b.residual(0.3, &zeros, &zeros, &zeros, &mut r);
    let fmax = f.iter().fold(0.0f64, |m, x| m.max(x.abs())) * w2;
    let ef = r.iter().zip(&f).fold(0.0f64, |m, (ri, fi)| m.max((ri + w2 * fi).abs())) / fmax;
    println!("prescribed spin {omega} rad/s: K_t {ek:.2e}, C_t {ec:.2e}, M_t {em:.2e}, centrifugal load {ef:.2e} (relative max-norm differences)");
    assert!(ek < 1e-8 && ec < 1e-8 && em < 1e-12 && ef < 1e-12, "K {ek:.2e} C {ec:.2e} M {em:.2e} f {ef:.2e}");
}

/// Under uniform gravity the free flexible rotor's linear momentum grows as m g t exactly in
/// continuous time and its energy (with the gravity potential -g . m x_c) is conserved.
#[test]
fn free_rotor_under_gravity() {
    let se = rotor(4);
    let g = [0.0, -9.81, 0.0];
    let mut b = FloatingBody::new(&se, "hub", FrameMotion::Free).unwrap().with_gravity(g).unwrap();
    let omega = 50.0;
    let (q0, v0) = initial(&b, &se, &Matrix3::identity(), [0.01 * omega, -0.005 * omega, omega]);
    let t_end = 20.0 * std::f64::consts::TAU / omega;
    let mut opts = Options::new(1.0, 1e-3, t_end).unwrap();
    opts.record_every = 50;
    opts.record_states = false;
    opts.newton.theta_max = 0.5;
    opts.newton.slow_step_iterations = 8;
    opts.newton.max_iter_per_factor = 30;
    opts.newton.max_iter = 40;
    let mut it = Integrator::new(&mut b, opts, 0.0, &q0, &v0, None).unwrap();
    let res = it.run(&mut b);
    assert!(res.status.is_completed(), "{:?}", res.status);
    let m = b.mass();
    let e0 = res.history.energy[0].unwrap().total();
    let p0 = res.history.momentum[0].clone().unwrap();
    let (mut de, mut dp) = (0.0f64, 0.0f64);
    let scale = m * 9.81 * t_end;
    for ((t, e), p) in res.history.t.iter().zip(&res.history.energy).zip(&res.history.momentum) {
        let (e, p) = (e.unwrap().total(), p.clone().unwrap());
        de = de.max((e - e0).abs() / e0);
        for d in 0..3 {
            dp = dp.max((p[d] - p0[d] - m * g[d] * t).abs() / scale);
        }
    }
    println!("gravity, 20 revolutions (fall {:.2} m): max rel energy error {de:.2e}, max |p - p0 - m g t| / (m g t_end) {dp:.2e}; {}", 0.5 * 9.81 * t_end * t_end, res.stats);
    assert!(de < 1e-4 && dp < 1e-4, "energy {de:.2e} momentum {dp:.2e}");
}

/// Bad input is reported with the body and the entity, not a panic.
#[test]
fn floating_body_bad_input() {
    let se = rotor(2);
    let e = FloatingBody::new(&se, "nope", FrameMotion::Free).err().expect("unknown interface");
    assert!(e.to_string().contains("'nope'") && e.to_string().contains("rotor"), "{e}");
    let motion = FrameMotion::Prescribed { axis: [0.0, 0.0, 2.0], angle: Box::new(|_| (0.0, 0.0, 0.0)) };
    let e = FloatingBody::new(&se, "hub", motion).err().expect("non-unit axis");
    assert!(e.to_string().contains("unit vector"), "{e}");
    let e = FloatingBody::new(&se, "hub", FrameMotion::Free).unwrap().with_gravity([0.0, f64::NAN, 0.0]).err().expect("NaN gravity");
    assert!(e.to_string().contains("gravity"), "{e}");
    // Invariants without the geometric stiffness: stress stiffening is refused.
    let mut se2 = se.clone();
    if let Some(r) = se2.rotating.as_mut() {
        r.kg.clear();
    }
    let e = FloatingBody::new(&se2, "hub", FrameMotion::Free).unwrap().with_stress_stiffening(true).err().expect("no kg");
    assert!(e.to_string().contains("stress stiffening"), "{e}");
    se2.rotating = None;
    let e = FloatingBody::new(&se2, "hub", FrameMotion::Free).err().expect("no invariants");
    assert!(e.to_string().contains("rotating invariants"), "{e}");
}
