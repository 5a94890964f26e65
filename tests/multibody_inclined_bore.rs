//! A stiff shaft spinning at Omega1 in the inclined bore of a sleeve spinning at Omega2: the
//! bore axis is tilted by beta to the sleeve axis, so the shaft tumbles. The shaft is a
//! floating superelement body (steel tube, RBE3 seat on its outer surface as the frame, the
//! frame origin at the centre of mass) whose frame rotation is prescribed,
//! A(t) = Rz(Omega2 t) Rx(beta) Rz(Omega1 t); its elastic coordinates are integrated. The
//! bearing (constraint) moment is the frame equation's inertia moment along that motion
//! (`FloatingBody::frame_reactions`).
//!
//! Reference (analytic, rigid symmetric rotor): in the sleeve frame the motion is steady, so
//! the angular momentum L = A J omega is constant there and d/dt L = Omega2 e_z x L, with the
//! inertia of the hollow cylinder J_a = m (ro^2 + ri^2) / 2, J_t = m (3 (ro^2 + ri^2) + L^2) / 12
//! (equivalently omega x (J omega) in body axes). Tolerance 0.5 %: the discretized section's
//! inertia is within 3e-4 of the analytic one and the shaft's elastic deflection is ~1e-6.

use nalgebra::{Matrix3, Vector3};
use rotorcms::dynamics::{DynamicProblem, Integrator, Options};
use rotorcms::mesh::generators::{generate, parse_part_toml};
use rotorcms::multibody::{FloatingBody, FrameMotion};
use rotorcms::reduction::coupling::{CouplingKind, Interface};
use rotorcms::reduction::craig_bampton::{ModeSelection, ReductionSettings, reduce};

fn rz(a: f64) -> Matrix3<f64> {
    Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0)
}
fn rx(a: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, a.cos(), -a.sin(), 0.0, a.sin(), a.cos())
}

#[test]
fn tumbling_shaft_bearing_moment_matches_analytic() {
    let (od, id, len, rho) = (0.05, 0.03, 0.2, 7850.0);
    let t = format!(
        r#"
[part]
kind = "tube"
name = "shaft"
units = "SI"
outer_diameter = {od}
wall = {}
length = {len}
material = "steel"
n_radial = 1
n_circumferential = 12
n_axial = 4
[[material]]
name = "steel"
youngs_modulus = 2.1e11
poisson_ratio = 0.3
density = {rho}
"#,
        0.5 * (od - id)
    );
    let mut mesh = generate(&parse_part_toml(&t, std::path::Path::new("shaft.toml")).unwrap()).unwrap();
    // Frame origin (part origin) at the centre of mass, on the axis of both rotations.
    for x in &mut mesh.coords {
        x[2] -= 0.5 * len;
    }
    let itf = vec![Interface { name: "seat".into(), kind: CouplingKind::Rbe3, nodes: mesh.node_set("OUTER").unwrap().clone() }];
    let settings = ReductionSettings {
        modes: ModeSelection::Count(6),
        clamp_nodes: vec![],
        frame_interface: Some("seat".into()),
        spin_axis: Some(([0.0; 3], [0.0, 0.0, 1.0])),
        residual_vectors: vec!["centrifugal".into()],
    };
    let se = reduce("shaft", &mesh, &itf, &settings, &|_| {}).unwrap();
    let (ro, ri) = (0.5 * od, 0.5 * id);
    let m_an = rho * std::f64::consts::PI * (ro * ro - ri * ri) * len;
    let ja = 0.5 * m_an * (ro * ro + ri * ri);
    let jt = m_an * (3.0 * (ro * ro + ri * ri) + len * len) / 12.0;
    let j_an = Matrix3::from_diagonal(&Vector3::new(jt, jt, ja));
    println!(
        "shaft: mass {:.6} kg (analytic {m_an:.6}), inertia {:.4e} {:.4e} {:.4e} (analytic {jt:.4e} {jt:.4e} {ja:.4e}), modes {:.0?} Hz",
        se.mass_full.mass,
        se.mass_full.inertia_com[0][0],
        se.mass_full.inertia_com[1][1],
        se.mass_full.inertia_com[2][2],
        se.modal_frequencies_hz
    );
    let (w1, w2, beta) = (300.0, 100.0, 0.05);
    let law = move |t: f64| {
        let a = rz(w2 * t) * rx(beta) * rz(w1 * t);
        let e = Vector3::z();
        let tilt = (rx(beta) * rz(w1 * t)).transpose();
        let w = e * w1 + tilt * e * w2;
        let wd = -e.cross(&(tilt * e)) * (w1 * w2);
        (a, w, wd)
    };
    let mut body = FloatingBody::new(&se, "seat", FrameMotion::PrescribedRotation(Box::new(law)))
        .unwrap()
        .with_stress_stiffening(true)
        .unwrap();
    let n = body.ndof();
    let t_end = 5.0 * std::f64::consts::TAU / w2;
    let mut opts = Options::new(0.8, 2e-4, t_end).unwrap();
    opts.record_every = 0;
    opts.record_states = false;
    let zeros = vec![0.0; n];
    let mut it = Integrator::new(&mut body, opts, 0.0, &zeros, &zeros, None).unwrap();
    let mut samples = Vec::new();
    let res = it.run_with_observer(&mut body, &mut |s| {
        samples.push((s.t, s.q.clone(), s.v.clone(), s.qdd.clone()));
        true
    });
    assert!(res.status.is_completed(), "{:?}", res.status);
    let (mut worst, mut worst_rigid, mut fmax, mut mref) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut qmax = 0.0f64;
    for (t, q, v, a) in samples.iter().filter(|s| s.0 > 0.2 * t_end) {
        let (a_t, w, _) = law(*t);
        // Analytic: L = A J omega (inertial), M = Omega2 e_z x L.
        let l = a_t * (j_an * w);
        let m_ref = Vector3::z().cross(&l) * w2;
        let (f, m_frame) = body.frame_reactions(*t, q, v, a);
        let m = a_t * m_frame;
        worst = worst.max((m - m_ref).norm() / m_ref.norm());
        let (_, m_rigid) = body.frame_reactions(*t, &zeros, &zeros, &zeros);
        worst_rigid = worst_rigid.max((a_t * m_rigid - m_ref).norm() / m_ref.norm());
        fmax = fmax.max(f.norm());
        mref = mref.max(m_ref.norm());
        qmax = q.iter().fold(qmax, |x, y| x.max(y.abs()));
    }
    println!(
        "Omega1 {w1} rad/s, Omega2 {w2} rad/s, beta {beta} rad: bearing moment {mref:.4e} N m; max relative error vs Omega2 e_z x L: {worst:.2e} (elastic shaft), {worst_rigid:.2e} (elastic coordinates at rest); max bearing force {fmax:.2e} N (m Omega2^2 x 1 mm = {:.2e} N); max |q_e| {qmax:.2e}; {}",
        m_an * w2 * w2 * 1e-3,
        res.stats
    );
    assert!(worst < 5e-3 && worst_rigid < 5e-3, "bearing moment error {worst:.2e} / {worst_rigid:.2e}");
    assert!(fmax < 1e-3 * m_an * w2 * w2 * 1e-3, "the frame origin is the centre of mass: force {fmax:.2e}");
}
