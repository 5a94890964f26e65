//! Rotating-body terms of Craig-Bampton superelements: a spinning tube, reduced vs the full mesh
//! solved the same way (rotating frame attached to a seat's reference node: gyroscopic, spin
//! softening and centrifugal stress stiffening), and a rigid disk rotor on two isotropic springs
//! against the rigid-rotor formulas of tests/reference/README.md.

mod common;
use common::*;
use faer::Mat;
use rotorcms::complex_modes::complex_modes;
use rotorcms::dof_partition::{DofSubset, sub_block};
use rotorcms::mesh::generators::{generate, parse_part_toml};
use rotorcms::reduction::coupling::{CouplingKind, Interface};
use rotorcms::reduction::craig_bampton::{ModeSelection, ReductionSettings, coupled_problem, reduce};
use rotorcms::reduction::rotating::{compute, full_operators, prestress_operators, scalar_mass};

fn part(od: f64, wall: f64, len: f64, e: f64, nc: usize, na: usize) -> rotorcms::mesh::Mesh {
    let t = format!(
        r#"
[part]
kind = "tube"
name = "t"
units = "SI"
outer_diameter = {od}
wall = {wall}
length = {len}
material = "m"
n_radial = 1
n_circumferential = {nc}
n_axial = {na}
[[material]]
name = "m"
youngs_modulus = {e}
poisson_ratio = 0.3
density = 7850.0
"#
    );
    generate(&parse_part_toml(&t, std::path::Path::new("t.toml")).unwrap()).unwrap()
}

fn set(mesh: &rotorcms::mesh::Mesh, name: &str) -> Vec<usize> {
    mesh.node_set(name).unwrap().clone()
}

fn dense_of(a: &faer::sparse::SparseColMat<usize, f64>) -> Mat<f64> {
    a.to_dense()
}

fn restrict(a: &Mat<f64>, keep: &[usize]) -> Mat<f64> {
    Mat::from_fn(keep.len(), keep.len(), |i, j| a[(keep[i], keep[j])])
}

fn lowest(m: &Mat<f64>, c: &Mat<f64>, k: &Mat<f64>, n: usize) -> Vec<f64> {
    complex_modes(m.as_ref(), c.as_ref(), k.as_ref())
        .unwrap()
        .into_iter()
        .map(|x| x.frequency_hz)
        .filter(|&f| f > 1e-3)
        .take(n)
        .collect()
}

#[test]
fn spinning_tube_reduced_matches_full_mesh() {
    let mesh = part(0.025, 0.0015, 0.3, 210e9, 8, 8);
    let itf = vec![
        Interface { name: "seat_a".into(), kind: CouplingKind::Rbe3, nodes: set(&mesh, "END_Z0") },
        Interface { name: "seat_b".into(), kind: CouplingKind::Rbe3, nodes: set(&mesh, "END_Z1") },
    ];
    let se = reduce("t", &mesh, &itf, &ReductionSettings { modes: ModeSelection::Count(40), clamp_nodes: vec![], frame_interface: None, spin_axis: None, residual_vectors: vec![] }, &|_| {}).unwrap();
    let inv = compute(&se, &mesh, &itf, Some("seat_a")).unwrap();
    let e = [0.0, 0.0, 1.0];
    // Reduced, frame condition: seat_a reference DOFs held (their columns dropped).
    let frame = se.interface_dofs("seat_a").unwrap().to_vec();
    let keep_r: Vec<usize> = (0..se.k.nrows).filter(|i| !frame.contains(i)).collect();
    let (kr, mr) = (restrict(&se.k.to_faer(), &keep_r), restrict(&se.m.to_faer(), &keep_r));
    let gr = restrict(&inv.gyroscopic(e).unwrap(), &keep_r);
    let sr = restrict(&inv.spin_softening(e).unwrap(), &keep_r);
    let kgr = restrict(&inv.stress_stiffening(e).unwrap(), &keep_r);
    // Full mesh with the same couplings and frame condition.
    let cp = coupled_problem(&mesh, &itf, &[]).unwrap();
    let asm = rotorcms::fe::assembly::assemble(&mesh).unwrap();
    let (gf, sf) = full_operators(&scalar_mass(&asm.m), e);
    let kg_ops = prestress_operators(&mesh, &itf, &[], "seat_a").unwrap();
    let mut kgf = kg_ops[2].clone(); // W_zz = 1 for e = z
    let _ = &mut kgf;
    let tr = &cp.transform;
    let held: Vec<usize> = tr.interfaces[0].dofs.iter().map(|&d| cp.free.local[d]).collect();
    let keep = DofSubset::from_mask(&(0..cp.free.len()).map(|i| !held.contains(&i)).collect::<Vec<_>>());
    let cut = |a: &faer::sparse::SparseColMat<usize, f64>| {
        let t = tr.transform_matrix(a);
        let f = sub_block(&t, &cp.free, &cp.free);
        dense_of(&sub_block(&f, &keep, &keep))
    };
    let (kf, mf) = (dense_of(&sub_block(&cp.k, &keep, &keep)), dense_of(&sub_block(&cp.m, &keep, &keep)));
    let (gf, sf, kgf) = (cut(&gf), cut(&sf), cut(&kgf));
    eprintln!("full model: {} DOF, reduced: {} DOF", kf.nrows(), kr.nrows());
    let (lam, _) = rotorcms::eigen::dense::dense_generalized(kf.as_ref(), mf.as_ref()).unwrap();
    eprintln!("full, symmetric dense solver at rest: {:.3?}", lam.iter().take(6).map(|l| l.sqrt() / std::f64::consts::TAU).collect::<Vec<_>>());
    let (lam, _) = rotorcms::eigen::dense::dense_generalized(kr.as_ref(), mr.as_ref()).unwrap();
    eprintln!("reduced, symmetric dense solver at rest: {:.3?}", lam.iter().take(6).map(|l| l.sqrt() / std::f64::consts::TAU).collect::<Vec<_>>());
    let mut worst = 0.0f64;
    for omega in [0.0, 800.0, 2000.0] {
        let w2 = omega * omega;
        let kr_w = &kr + &((&kgr - &sr) * faer::Scale(w2));
        let cr_w = &gr * faer::Scale(2.0 * omega);
        let kf_w = &kf + &((&kgf - &sf) * faer::Scale(w2));
        let cf_w = &gf * faer::Scale(2.0 * omega);
        let fr = lowest(&mr, &cr_w, &kr_w, 8);
        let ff = lowest(&mf, &cf_w, &kf_w, 8);
        let errs: Vec<f64> = fr.iter().zip(&ff).map(|(a, b)| rel(*a, *b)).collect();
        eprintln!("Omega {omega} rad/s: full {ff:.2?} Hz, reduced {fr:.2?} Hz, max error {:.2e}", errs.iter().cloned().fold(0.0, f64::max));
        worst = worst.max(errs.iter().cloned().fold(0.0, f64::max));
    }
    assert!(worst < 1e-3, "reduced vs full Campbell frequencies: worst {worst:.2e}");
}

#[test]
fn rigid_disk_rotor_matches_rigid_rotor_formula() {
    // A thick steel-density disk made 1000x stiffer than steel so it behaves rigidly,
    // on isotropic lateral springs k at both end faces (a = L/2 from the centre of mass).
    let (od, id, len, rho) = (0.2, 0.1, 0.1, 7850.0);
    let mesh = part(od, (od - id) / 2.0, len, 2.1e14, 24, 4);
    let itf = vec![
        Interface { name: "a".into(), kind: CouplingKind::Rbe3, nodes: set(&mesh, "END_Z0") },
        Interface { name: "b".into(), kind: CouplingKind::Rbe3, nodes: set(&mesh, "END_Z1") },
    ];
    let se = reduce("disk", &mesh, &itf, &ReductionSettings { modes: ModeSelection::Count(4), clamp_nodes: vec![], frame_interface: None, spin_axis: None, residual_vectors: vec![] }, &|_| {}).unwrap();
    // The centrifugal prestress matters for a rigid body too: it supplies the second-order
    // terms of the finite rotation (same order as spin softening). Frame 'a' only holds the
    // self-equilibrated load.
    let inv = compute(&se, &mesh, &itf, Some("a")).unwrap();
    let k_s = 1.0e6;
    let e = [0.0, 0.0, 1.0];
    let mut k = se.k.to_faer();
    // Springs on ux, uy of both reference nodes, and a soft axial/torsional hold so that the
    // only free rigid motions are the lateral ones (axial and spin modes are not compared).
    for name in ["a", "b"] {
        let d = se.interface_dofs(name).unwrap().to_vec();
        k[(d[0], d[0])] += k_s;
        k[(d[1], d[1])] += k_s;
        k[(d[2], d[2])] += 1e3;
        k[(d[5], d[5])] += 1e1;
    }
    let m = se.m.to_faer();
    let (ro, ri) = (od / 2.0, id / 2.0);
    let mass = rho * std::f64::consts::PI * (ro * ro - ri * ri) * len;
    let jp = mass * (ro * ro + ri * ri) / 2.0;
    let jt = mass * (3.0 * (ro * ro + ri * ri) + len * len) / 12.0;
    let a = len / 2.0;
    for omega in [0.0f64, 300.0, 1000.0] {
        let kw = &k + &((inv.stress_stiffening(e).unwrap() - inv.spin_softening(e).unwrap()) * faer::Scale(omega * omega));
        let cw = inv.gyroscopic(e).unwrap() * faer::Scale(2.0 * omega);
        let modes = complex_modes(m.as_ref(), cw.as_ref(), kw.as_ref()).unwrap();
        // Inertial-frame predictions, seen in the rotating frame as |w - Omega| (forward)
        // and w + Omega (backward).
        let cyl = (2.0 * k_s / mass).sqrt();
        let disc = (jp * jp * omega * omega + 8.0 * jt * k_s * a * a).sqrt();
        let (cf, cb) = ((jp * omega + disc) / (2.0 * jt), (-jp * omega + disc) / (2.0 * jt));
        let expect = [(cyl - omega).abs(), cyl + omega, (cf - omega).abs(), cb + omega];
        let found: Vec<f64> = modes.iter().map(|x| x.frequency_hz * std::f64::consts::TAU).filter(|&w| w > 5.0 && w < 5e4).collect();
        for w in expect {
            if w < 1e-6 {
                continue;
            }
            let best = found.iter().map(|f| rel(*f, w)).fold(f64::INFINITY, f64::min);
            eprintln!("Omega {omega}: expected {w:.4} rad/s, closest relative error {best:.2e}");
            assert!(best < 1e-3, "Omega {omega}: no mode near {w} rad/s in {found:?}");
        }
    }
}
