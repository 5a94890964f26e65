//! Spin-up beam: a 3D solid hex20 beam, Craig-Bampton reduced with its root face as an RBE2
//! interface that is the floating frame, driven by the prescribed root angle theta(t).
//!
//! References (tests/reference/README.md, "Multibody and time-integration references"):
//! * Simo & Vu-Quoc (1986) / Kane data: L = 10 m, E 7e10, A 4e-4, I 2e-7, rho 3000, ws = 6 rad/s,
//!   T = 15 s; minimum transverse tip deflection -0.5738 m at t = 6.76 s, and the table values.
//!   ws exceeds the first bending frequency 3.798 rad/s, so without centrifugal stress
//!   stiffening the reduced body goes unstable.
//! * Wu & Haug data: L = 8 m, EA = 5.03e6, EI = 566.6, rho A = 0.2019, ws = 4 rad/s, T = 15 s;
//!   the whole history in spinup_wuhaug_history.txt (t, axial u, transverse v).

mod common;
use std::collections::BTreeMap;
use std::path::PathBuf;

use rotorcms::dynamics::{DynamicProblem, Integrator, Options, Status};
use rotorcms::mesh::{Element, ElementType, Material, Mesh};
use rotorcms::multibody::{FloatingBody, FrameMotion};
use rotorcms::reduction::coupling::{CouplingKind, Interface};
use rotorcms::reduction::craig_bampton::{ModeSelection, ReductionSettings, Superelement, reduce};

/// Reference directory: the committed fixtures if they hold the file, else ../shared/reference
/// relative to the crate, else /work/shared/reference.
fn reference_file(name: &str) -> PathBuf {
    let committed = common::reference_dir().join(name);
    if committed.exists() {
        return committed;
    }
    let rel = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference").join(name);
    if rel.exists() {
        return rel;
    }
    PathBuf::from("/work/shared/reference").join(name)
}

/// A structured C3D20 beam along x in [0, len], section y in [-h/2, h/2], z in [-b/2, b/2],
/// with node sets ROOT (x = 0) and TIP (x = len).
pub fn hex20_beam(len: f64, h: f64, b: f64, e: f64, nu: f64, rho: f64, n: [usize; 3]) -> Mesh {
    let [nx, ny, nz] = n;
    let (gx, gy, gz) = (2 * nx + 1, 2 * ny + 1, 2 * nz + 1);
    let mut index = vec![usize::MAX; gx * gy * gz];
    let mut mesh = Mesh::default();
    for i in 0..gx {
        for j in 0..gy {
            for k in 0..gz {
                if (i % 2) + (j % 2) + (k % 2) > 1 {
                    continue;
                }
                index[(i * gy + j) * gz + k] = mesh.coords.len();
                mesh.node_ids.push(mesh.coords.len() as u64 + 1);
                mesh.coords.push([
                    len * i as f64 / (gx - 1) as f64,
                    -0.5 * h + h * j as f64 / (gy - 1) as f64,
                    -0.5 * b + b * k as f64 / (gz - 1) as f64,
                ]);
            }
        }
    }
    // Abaqus C3D20 node order in lattice offsets (0, 1, 2 = -, mid, +) per (x, y, z).
    const ORDER: [[usize; 3]; 20] = [
        [0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [0, 0, 2], [2, 0, 2], [2, 2, 2], [0, 2, 2],
        [1, 0, 0], [2, 1, 0], [1, 2, 0], [0, 1, 0], [1, 0, 2], [2, 1, 2], [1, 2, 2], [0, 1, 2],
        [0, 0, 1], [2, 0, 1], [2, 2, 1], [0, 2, 1],
    ];
    for ex in 0..nx {
        for ey in 0..ny {
            for ez in 0..nz {
                let nodes = ORDER
                    .iter()
                    .map(|o| index[((2 * ex + o[0]) * gy + 2 * ey + o[1]) * gz + 2 * ez + o[2]])
                    .collect();
                let id = mesh.elements.len() as u64 + 1;
                mesh.elements.push(Element { id, kind: ElementType::C3D20, nodes, material: 0 });
            }
        }
    }
    mesh.materials.push(Material { name: "BEAM".into(), youngs_modulus: e, poisson_ratio: nu, density: rho });
    let mut sets = BTreeMap::new();
    let tol = 1e-9 * len;
    sets.insert("ROOT".to_string(), (0..mesh.coords.len()).filter(|&i| mesh.coords[i][0].abs() < tol).collect());
    sets.insert("TIP".to_string(), (0..mesh.coords.len()).filter(|&i| (mesh.coords[i][0] - len).abs() < tol).collect());
    mesh.node_sets = sets;
    mesh
}

/// Beam data of one benchmark.
struct Case {
    len: f64,
    e: f64,
    area: f64,
    inertia: f64,
    rho: f64,
    ws: f64,
    t_ramp: f64,
}

const SIMO: Case = Case { len: 10.0, e: 7e10, area: 4e-4, inertia: 2e-7, rho: 3000.0, ws: 6.0, t_ramp: 15.0 };

/// Wu & Haug: EA, EI and rho A given, which fix h = sqrt(12 EI / EA) = 36.8 mm; E = 7e9 is
/// chosen (A = EA/E, I = EI/E, rho = rho A / A) so that b = 19.5 mm: with E = 7e10 the 2 mm
/// strip's out-of-plane modes crowd the low spectrum (the Lanczos run did not converge).
fn wu_haug() -> Case {
    let e = 7e9;
    let area = 5.03e6 / e;
    Case { len: 8.0, e, area, inertia: 566.6 / e, rho: 0.2019 / area, ws: 4.0, t_ramp: 15.0 }
}

/// The reduced beam: root face an RBE2 interface that is the frame, `modes` fixed-interface
/// modes plus the centrifugal residual vector (static stretch under spin about z).
fn reduced_beam(c: &Case, modes: usize) -> (Superelement, Vec<usize>) {
    // Rectangular section: I = b h^3 / 12 about z (bending in the rotation plane x-y).
    let h = (12.0 * c.inertia / c.area).sqrt();
    let b = c.area / h;
    let mesh = hex20_beam(c.len, h, b, c.e, 0.0, c.rho, [24, 1, 1]);
    let root = mesh.node_set("ROOT").unwrap().clone();
    let tip = mesh.node_set("TIP").unwrap().clone();
    let itf = vec![Interface { name: "root".into(), kind: CouplingKind::Rbe2, nodes: root }];
    let settings = ReductionSettings {
        modes: ModeSelection::Count(modes),
        clamp_nodes: vec![],
        frame_interface: Some("root".into()),
        spin_axis: Some(([0.0; 3], [0.0, 0.0, 1.0])),
        residual_vectors: vec!["centrifugal".into()],
    };
    let se = reduce("spin-up beam", &mesh, &itf, &settings, &|_| {}).unwrap();
    (se, tip)
}

/// The root angle law theta(t) of the spin-up manoeuvre and its two derivatives.
fn angle_law(ws: f64, tr: f64) -> impl Fn(f64) -> (f64, f64, f64) + Send + Sync {
    move |t: f64| {
        let w = std::f64::consts::TAU / tr;
        if t < tr {
            (
                ws / tr * (0.5 * t * t + (cos_m1(w * t)) / (w * w)),
                ws / tr * (t - (w * t).sin() / w),
                ws / tr * (1.0 - (w * t).cos()),
            )
        } else {
            (ws * (t - 0.5 * tr), ws, 0.0)
        }
    }
}

fn cos_m1(x: f64) -> f64 {
    -2.0 * (0.5 * x).sin().powi(2)
}

/// Tip displacement history (t, axial u, transverse v) in the rotating frame, and the status.
fn run(c: &Case, se: &Superelement, tip: &[usize], stiffening: bool, h: f64, t_end: f64) -> (Vec<[f64; 3]>, Status, String) {
    let motion = FrameMotion::Prescribed { axis: [0.0, 0.0, 1.0], angle: Box::new(angle_law(c.ws, c.t_ramp)) };
    let mut body = FloatingBody::new(se, "root", motion).unwrap().with_stress_stiffening(stiffening).unwrap();
    let d = body.displacement_operator(se, tip).unwrap();
    let n = body.ndof();
    let q0 = vec![0.0; n];
    let mut opts = Options::new(0.9, h, t_end).unwrap();
    opts.record_every = 0;
    opts.record_states = false;
    let mut it = Integrator::new(&mut body, opts, 0.0, &q0, &q0, None).unwrap();
    let mut hist = vec![[0.0, 0.0, 0.0]];
    let res = it.run_with_observer(&mut body, &mut |s| {
        let q = nalgebra::DVector::from_column_slice(&s.q);
        let u = &d * q;
        hist.push([s.t, u[0], u[1]]);
        u[1].abs() < 1e3
    });
    (hist, res.status, res.stats.to_string())
}

/// Tip deflection interpolated at time t.
fn at(hist: &[[f64; 3]], t: f64, col: usize) -> f64 {
    let i = hist.partition_point(|r| r[0] < t).clamp(1, hist.len() - 1);
    let (a, b) = (hist[i - 1], hist[i]);
    a[col] + (b[col] - a[col]) * (t - a[0]) / (b[0] - a[0])
}

fn minimum(hist: &[[f64; 3]]) -> (f64, f64) {
    let mut m = (0.0, f64::INFINITY);
    for r in hist {
        if r[2] < m.1 {
            m = (r[0], r[2]);
        }
    }
    // Parabola through the three samples around the minimum.
    let i = hist.iter().position(|r| r[0] == m.0).unwrap_or(0);
    if i > 0 && i + 1 < hist.len() {
        let (t0, t1, t2) = (hist[i - 1][0], hist[i][0], hist[i + 1][0]);
        let (y0, y1, y2) = (hist[i - 1][2], hist[i][2], hist[i + 1][2]);
        let hh = t1 - t0;
        let den = y0 - 2.0 * y1 + y2;
        if den > 0.0 && (t2 - t1 - hh).abs() < 1e-9 {
            let s = 0.5 * (y0 - y2) / den;
            return (t1 + s * hh, y1 - 0.25 * (y0 - y2) * s);
        }
    }
    m
}

#[test]
fn spinup_beam_simo_vu_quoc() {
    let (se, tip) = reduced_beam(&SIMO, 8);
    println!(
        "Simo-Vu-Quoc beam: {} boundary + {} modal coordinates, fixed-interface modes {:.4?} Hz (first bending reference 3.798 rad/s = {:.4} Hz), mass {:.4} kg",
        se.n_boundary,
        se.n_modal,
        se.modal_frequencies_hz,
        3.798 / std::f64::consts::TAU,
        se.mass_full.mass
    );
    let t0 = std::time::Instant::now();
    let (hist, status, stats) = run(&SIMO, &se, &tip, true, 0.01, 15.0);
    println!("with stress stiffening: {status:?}; {stats}; {:.2} s", t0.elapsed().as_secs_f64());
    assert!(status.is_completed(), "{status:?}");
    let (tmin, vmin) = minimum(&hist);
    println!("minimum tip deflection {vmin:.5} m at t = {tmin:.3} s (reference -0.5738 m at 6.76 s), error {:.2} %", 100.0 * (vmin / -0.5738 - 1.0));
    let table = [(2.0, -0.10237), (4.0, -0.34225), (6.0, -0.54358), (7.0, -0.57131), (8.0, -0.54288), (10.0, -0.36288), (12.0, -0.15094), (14.0, -0.02030)];
    for (t, r) in table {
        println!("t = {t:4.1} s: v = {:.5} m, reference {r:.5} m, axial u = {:.3e} m", at(&hist, t, 2), at(&hist, t, 1));
    }
    assert!((vmin / -0.5738 - 1.0).abs() < 0.03, "minimum {vmin} vs -0.5738");
    assert!((tmin - 6.76).abs() < 0.3, "time of the minimum {tmin} vs 6.76 s");
    // Steady axial elongation 5.14e-4 m (reference README) once the speed is constant.
    let u_end = at(&hist, 15.0, 1);
    println!("axial tip displacement at 15 s: {u_end:.4e} m (reference steady elongation 5.14e-4 m)");
    assert!((u_end / 5.14e-4 - 1.0).abs() < 0.02, "axial elongation {u_end}");
    for (t, r) in table {
        // The table values, within 3 % of the peak deflection.
        assert!((at(&hist, t, 2) - r).abs() < 0.03 * 0.5738, "t = {t}: {} vs {r}", at(&hist, t, 2));
    }

    // Without stress stiffening: the spin softening overcomes the bending stiffness once the
    // speed passes the first bending frequency 3.798 rad/s (at t_c = 8.51 s). Before it the
    // deflection is large but bounded (quasi-static 1/(w1^2 - Omega^2) growth); after it, it
    // grows exponentially: the observer stops the run at |v| = 1000 m.
    let law = angle_law(SIMO.ws, SIMO.t_ramp);
    let (mut lo, mut hi) = (0.0, SIMO.t_ramp);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if law(mid).1 < 3.798 { lo = mid } else { hi = mid }
    }
    let t_c = lo;
    let (hist, status, stats) = run(&SIMO, &se, &tip, false, 0.01, 15.0);
    let last = hist.last().copied().unwrap_or([0.0; 3]);
    let vmax_before = hist.iter().filter(|r| r[0] < t_c).fold(0.0f64, |m, r| m.max(r[2].abs()));
    let t_5m = hist.iter().find(|r| r[2].abs() > 5.0).map(|r| r[0]).unwrap_or(f64::INFINITY);
    println!(
        "without stress stiffening: {status:?}; {stats}; speed passes 3.798 rad/s at t = {t_c:.3} s; |v| <= {vmax_before:.3} m before it; |v| > 5 m from t = {t_5m:.2} s; v = {:.3e} m at t = {:.2} s",
        last[2], last[0]
    );
    assert!(vmax_before < 5.0, "the unstiffened run should stay bounded until the speed passes 3.798 rad/s");
    assert!(t_5m > t_c, "deflection above 5 m at {t_5m} s before the critical speed at {t_c} s");
    assert!(
        last[2].abs() > 100.0 && last[0] < 15.0,
        "without stress stiffening the deflection should diverge: {} m at {} s",
        last[2],
        last[0]
    );
}

#[test]
fn spinup_beam_wu_haug_history() {
    let path = reference_file("spinup_wuhaug_history.txt");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let refh: Vec<[f64; 3]> = text
        .lines()
        .filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let c = wu_haug();
    let (se, tip) = reduced_beam(&c, 8);
    println!("Wu-Haug beam: {} coordinates, fixed-interface modes {:.4?} Hz", se.k.nrows, se.modal_frequencies_hz);
    let t_end = refh.last().unwrap()[0];
    let (hist, status, stats) = run(&c, &se, &tip, true, 0.01, t_end);
    println!("{status:?}; {stats}");
    assert!(status.is_completed());
    let (tmin, vmin) = minimum(&hist);
    println!("minimum tip deflection {vmin:.5} m at t = {tmin:.3} s (reference -0.5337 m at 6.77 s), error {:.2} %", 100.0 * (vmin / -0.5337 - 1.0));
    let vpk = refh.iter().fold(0.0f64, |m, r| m.max(r[2].abs()));
    let (mut se2, mut emax, mut n) = (0.0, 0.0f64, 0);
    for r in &refh {
        let e = at(&hist, r[0], 2) - r[2];
        se2 += e * e;
        emax = emax.max(e.abs());
        n += 1;
    }
    let rms = (se2 / n as f64).sqrt();
    println!(
        "transverse tip deflection vs reference history ({n} samples to {t_end} s): RMS error {rms:.4e} m ({:.2} % of peak), max error {emax:.4e} m ({:.2} % of peak)",
        100.0 * rms / vpk,
        100.0 * emax / vpk
    );
    for t in [5.0, 10.0, 15.0, 20.0, 30.0] {
        println!("t = {t:4.1}: v = {:.5} (ref {:.5}), u = {:.4e} (ref {:.4e})", at(&hist, t, 2), at(&refh, t, 2), at(&hist, t, 1), at(&refh, t, 1));
    }
    assert!((vmin / -0.5337 - 1.0).abs() < 0.03, "minimum {vmin} vs -0.5337");
    // The reference is a geometrically exact beam; this body is linear in the floating frame
    // with first-order (centrifugal) stress stiffening. What it lacks, the foreshortening of
    // the bent beam (axial -v^2/L, about -1.3e-2 m at t = 5 s in the reference's u), changes v
    // by O((v/L)^2) ~ 0.5 %: tolerances 0.5 % (RMS) and 1 % (max) of the peak deflection.
    assert!(rms < 0.005 * vpk && emax < 0.01 * vpk, "RMS {rms} max {emax} (peak {vpk})");
    // After the spin-up the deflection is small and the axial stretch is the centrifugal one.
    let (u_end, u_ref) = (at(&hist, t_end, 1), at(&refh, t_end, 1));
    assert!((u_end / u_ref - 1.0).abs() < 0.05, "steady axial stretch {u_end} vs {u_ref}");
}
