//! Craig-Bampton reduction against the full model, the reference table of
//! tests/reference/README.md (Craig-Bampton on the Abaqus C3D20 block) and exactness checks.

mod common;
use common::*;
use rotorcms::mesh::load::load_mesh;
use rotorcms::reduction::coupling::{CouplingKind, Interface};
use rotorcms::reduction::craig_bampton::{ModeSelection, ReductionSettings, coupled_problem, reduce};

fn block() -> rotorcms::mesh::Mesh {
    let p = reference_dir().join("abaqus_block/blockC3D20.inp");
    load_mesh(&p, None).expect("block loads").mesh
}

fn nodes_at_x(mesh: &rotorcms::mesh::Mesh, x: f64) -> Vec<usize> {
    (0..mesh.node_count()).filter(|&i| (mesh.coords[i][0] - x).abs() < 1e-9).collect()
}

/// Clamped at x = 0 (README): 81.7673 (x2), 300.7446, 415.2174 (x2), 524.1603 Hz.
const CLAMPED: [f64; 6] = [81.7673, 81.7673, 300.7446, 415.2174, 415.2174, 524.1603];

fn cb_errors(kind: CouplingKind, n: usize) -> Vec<f64> {
    let mesh = block();
    let clamp = nodes_at_x(&mesh, 0.0);
    let face = nodes_at_x(&mesh, 4.0);
    assert_eq!(face.len(), 21);
    let itf = vec![Interface { name: "tip".into(), kind, nodes: face }];
    let se = reduce(
        "block",
        &mesh,
        &itf,
        &ReductionSettings { modes: ModeSelection::Count(n), clamp_nodes: clamp.clone(), frame_interface: None, spin_axis: None, residual_vectors: vec![] },
        &|_| {},
    )
    .expect("reduction");
    let red = se.frequencies_hz(&[]).expect("reduced modes");
    // The full model solved the same way (couplings applied, same clamp).
    let cp = coupled_problem(&mesh, &itf, &clamp).unwrap();
    let full = rotorcms::eigen::lanczos::solve_generalized(
        &cp.k,
        &cp.m,
        &rotorcms::eigen::lanczos::EigenOptions { n_modes: 6, ..Default::default() },
    )
    .unwrap();
    if kind == CouplingKind::Nodes {
        for (a, b) in full.frequencies_hz.iter().zip(CLAMPED) {
            assert!(rel(*a, b) < 2e-6, "full clamped block {a} vs Abaqus-derived {b}");
        }
    }
    (0..6).map(|i| (red[i] - full.frequencies_hz[i]) / full.frequencies_hz[i]).collect()
}

#[test]
fn block_nodes_interface_matches_reference_table() {
    // README: n = 10: 9.2e-5 .. 4.5e-3; n = 20: 9.4e-6 .. 5.0e-4 (always positive).
    for (n, lo, hi) in [(10, 9.2e-5, 4.5e-3), (20, 9.4e-6, 5.0e-4)] {
        let e = cb_errors(CouplingKind::Nodes, n);
        eprintln!("nodes interface, n = {n}: errors {e:?}");
        let (mn, mx) = e.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(e.iter().all(|&x| x > 0.0), "n={n}: errors must be positive: {e:?}");
        // The table gives two digits: agreement to 3 % of each bound.
        assert!(rel(mn, lo) < 0.03 && rel(mx, hi) < 0.03, "n={n}: errors {mn:.3e}..{mx:.3e}, table {lo:e}..{hi:e}");
    }
}

#[test]
fn block_rbe3_interface_converges_from_above() {
    let e10 = cb_errors(CouplingKind::Rbe3, 10);
    let e20 = cb_errors(CouplingKind::Rbe3, 20);
    eprintln!("rbe3 interface: n = 10 {e10:?}, n = 20 {e20:?}");
    for i in 0..6 {
        assert!(e10[i] > 0.0 && e20[i] > 0.0, "errors positive: {e10:?} {e20:?}");
        assert!(e20[i] <= e10[i] * 1.0001, "more modes, smaller error");
    }
    assert!(e20.iter().cloned().fold(0.0, f64::max) < 1e-3);
}

#[test]
fn mass_properties_and_static_response_are_exact() {
    let mesh = block();
    let face0 = nodes_at_x(&mesh, 0.0);
    let face4 = nodes_at_x(&mesh, 4.0);
    let itf = vec![
        Interface { name: "root".into(), kind: CouplingKind::Rbe3, nodes: face0.clone() },
        Interface { name: "tip".into(), kind: CouplingKind::Nodes, nodes: face4 },
    ];
    let se = reduce(
        "block",
        &mesh,
        &itf,
        &ReductionSettings { modes: ModeSelection::Count(8), clamp_nodes: vec![], frame_interface: None, spin_axis: None, residual_vectors: vec![] },
        &|_| {},
    )
    .unwrap();
    let (f, r) = (&se.mass_full, &se.mass_reduced);
    assert!(rel(r.mass, f.mass) < 1e-10 && rel(f.mass, 11600.0) < 1e-12);
    for d in 0..3 {
        assert!((r.centre_of_mass[d] - f.centre_of_mass[d]).abs() < 1e-10 * 4.0);
        for e in 0..3 {
            let scale = f.inertia_com[0][0].abs().max(f.inertia_com[1][1].abs());
            assert!((r.inertia_com[d][e] - f.inertia_com[d][e]).abs() < 1e-10 * scale, "inertia {d}{e}");
        }
    }
    // Static: hold the root reference node, load the tip nodes; the reduced solution equals
    // the full one (constraint modes make static condensation exact).
    let cp = coupled_problem(&mesh, &itf, &[]).unwrap();
    let root = &cp.transform.interfaces[0].dofs;
    let tip = &cp.transform.interfaces[1].dofs;
    let mut load = vec![0.0; cp.free.len()];
    for (k, &d) in tip.iter().enumerate() {
        load[d] = if k % 3 == 2 { -1000.0 } else if k % 3 == 1 { 250.0 * (k as f64).sin() } else { 0.0 };
    }
    let keep: Vec<bool> = (0..cp.free.len()).map(|i| !root.contains(&i)).collect();
    let sub = rotorcms::dof_partition::DofSubset::from_mask(&keep);
    let kff = rotorcms::dof_partition::sub_block(&cp.k, &sub, &sub);
    let sym = rotorcms::eigen::factor::SymbolicFactor::analyze(kff.symbolic()).unwrap();
    let fac = rotorcms::eigen::factor::SymFactor::cholesky(&sym, kff.as_ref()).unwrap();
    let mut rhs = faer::Mat::from_fn(sub.len(), 1, |i, _| load[sub.full[i]]);
    fac.solve_in_place(rhs.as_mut());
    // Reduced: boundary = root (6, held) + tip (63); modal coordinates free.
    let rroot = se.interface_dofs("root").unwrap().to_vec();
    let rtip = se.interface_dofs("tip").unwrap().to_vec();
    let nr = se.k.nrows;
    let free_r: Vec<usize> = (0..nr).filter(|i| !rroot.contains(i)).collect();
    let kr = faer::Mat::from_fn(free_r.len(), free_r.len(), |i, j| se.k.get(free_r[i], free_r[j]));
    let mut fr = faer::Mat::<f64>::zeros(free_r.len(), 1);
    for (k, &d) in rtip.iter().enumerate() {
        let pos = free_r.iter().position(|&x| x == d).unwrap();
        fr[(pos, 0)] = load[tip[k]];
    }
    use faer::linalg::solvers::Solve;
    let qr = kr.as_ref().llt(faer::Side::Lower).unwrap().solve(&fr);
    let mut worst = 0.0f64;
    let mut umax = 0.0f64;
    for (k, &d) in tip.iter().enumerate() {
        let full_u = rhs[(sub.local[d], 0)];
        let pos = free_r.iter().position(|&x| x == rtip[k]).unwrap();
        worst = worst.max((qr[(pos, 0)] - full_u).abs());
        umax = umax.max(full_u.abs());
    }
    assert!(worst < 1e-8 * umax, "static tip displacement differs by {:.2e} of {umax:.2e}", worst / umax);
}

/// Residual vectors make the static response to interior body loads exact: with every boundary
/// DOF held, the reduced solution under uniform gravity and under the centrifugal load of unit
/// spin equals the full mesh's interior solution (to solver round-off), although only four
/// fixed-interface modes are kept.
#[test]
fn residual_vectors_make_body_load_statics_exact() {
    let mesh = block();
    let face0 = nodes_at_x(&mesh, 0.0);
    let face4 = nodes_at_x(&mesh, 4.0);
    let itf = vec![
        Interface { name: "root".into(), kind: CouplingKind::Rbe3, nodes: face0 },
        Interface { name: "tip".into(), kind: CouplingKind::Nodes, nodes: face4 },
    ];
    let settings = ReductionSettings {
        modes: ModeSelection::Count(4),
        clamp_nodes: vec![],
        frame_interface: None,
        spin_axis: None,
        residual_vectors: vec!["gravity_z".into(), "centrifugal".into()],
    };
    let se = reduce("block", &mesh, &itf, &settings, &|_| {}).unwrap();
    assert_eq!(se.n_modal, 6, "4 modes + 2 residual vectors");
    let cp = coupled_problem(&mesh, &itf, &[]).unwrap();
    let rot = se.rotating.as_ref().unwrap();
    let (p, e) = (rot.spin_point, rot.spin_axis);
    let nn = mesh.node_count();
    let fields: Vec<Vec<f64>> = vec![
        (0..3 * nn).map(|i| if i % 3 == 2 { 1.0 } else { 0.0 }).collect(),
        (0..3 * nn)
            .map(|i| {
                let x = mesh.coords[i / 3];
                let r = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
                let er = e[0] * r[0] + e[1] * r[1] + e[2] * r[2];
                r[i % 3] - e[i % 3] * er
            })
            .collect(),
    ];
    // Full: every boundary DOF of the coupled problem held.
    let mut held = vec![false; cp.free.len()];
    for i in &cp.transform.interfaces {
        for &d in &i.dofs {
            let f = cp.free.local[d];
            if f != usize::MAX {
                held[f] = true;
            }
        }
    }
    let sub = rotorcms::dof_partition::DofSubset::from_mask(&held.iter().map(|h| !h).collect::<Vec<_>>());
    let kff = rotorcms::dof_partition::sub_block(&cp.k, &sub, &sub);
    let sym = rotorcms::eigen::factor::SymbolicFactor::analyze(kff.symbolic()).unwrap();
    let fac = rotorcms::eigen::factor::SymFactor::cholesky(&sym, kff.as_ref()).unwrap();
    let rec = se.recovery.get().unwrap().to_faer();
    let modal: Vec<usize> = (0..se.k.nrows).filter(|j| !se.interfaces.iter().any(|i| i.dofs.contains(j))).collect();
    for (name, a) in ["gravity_z", "centrifugal"].iter().zip(&fields) {
        let am = faer::MatRef::from_column_major_slice(a, a.len(), 1);
        let f_orig = &cp.m_orig * am;
        let f_orig: Vec<f64> = (0..a.len()).map(|i| f_orig[(i, 0)]).collect();
        let f_new = cp.transform.reduce_load(&f_orig);
        let mut rhs = faer::Mat::from_fn(sub.len(), 1, |i, _| f_new[cp.free.full[sub.full[i]]]);
        fac.solve_in_place(rhs.as_mut());
        let mut u_new = vec![0.0; cp.transform.n_new];
        for i in 0..sub.len() {
            u_new[cp.free.full[sub.full[i]]] = rhs[(i, 0)];
        }
        let u_full = cp.transform.expand(&u_new);
        // Reduced: boundary held, modal coordinates solve K_mm q = R_m^T f.
        let fr: Vec<f64> = modal.iter().map(|&j| (0..a.len()).map(|i| rec[(i, j)] * f_orig[i]).sum()).collect();
        let kmm = faer::Mat::from_fn(modal.len(), modal.len(), |i, j| se.k.get(modal[i], modal[j]));
        let b = faer::Mat::from_fn(modal.len(), 1, |i, _| fr[i]);
        use faer::linalg::solvers::Solve;
        let q = kmm.as_ref().llt(faer::Side::Lower).unwrap().solve(&b);
        let (mut worst, mut umax) = (0.0f64, 0.0f64);
        for i in 0..a.len() {
            let ur: f64 = modal.iter().enumerate().map(|(k, &j)| rec[(i, j)] * q[(k, 0)]).sum();
            worst = worst.max((ur - u_full[i]).abs());
            umax = umax.max(u_full[i].abs());
        }
        println!("{name}: max |u_red - u_full| / max |u| = {:.2e}", worst / umax);
        assert!(worst < 1e-8 * umax, "{name}: {:.3e} of {:.3e}", worst, umax);
    }
}

/// The pinned split of the interior problem (an RBE3 seat's coupling clique carried as a
/// low-rank Woodbury term instead of in the sparse factor) solves and counts like the direct
/// Cholesky of the assembled K_ii: two RBE3 seats on the free block, so that only the
/// averaged seat constraints hold the interior. Tolerances: solves 1e-8 relative (the split
/// forms its answer as a difference of stiffness-sized terms, documented accuracy about 1e-9),
/// Sturm counts exact, reduced frequencies 1e-9 relative.
#[test]
fn pinned_split_matches_the_direct_interior_factor() {
    use rotorcms::reduction::craig_bampton::InteriorSolver;
    let mesh = block();
    let itf = vec![
        Interface { name: "a".into(), kind: CouplingKind::Rbe3, nodes: nodes_at_x(&mesh, 0.0) },
        Interface { name: "b".into(), kind: CouplingKind::Rbe3, nodes: nodes_at_x(&mesh, 4.0) },
    ];
    let cp = coupled_problem(&mesh, &itf, &[]).unwrap();
    let mut keep = vec![true; cp.free.len()];
    for i in &cp.transform.interfaces {
        for &d in &i.dofs {
            keep[cp.free.local[d]] = false;
        }
    }
    let interior = rotorcms::dof_partition::DofSubset::from_mask(&keep);
    let k_ii = rotorcms::dof_partition::sub_block(&cp.k, &interior, &interior);
    let m_ii = rotorcms::dof_partition::sub_block(&cp.m, &interior, &interior);
    let split = InteriorSolver::split(&cp, &interior, &k_ii).unwrap().expect("the split applies to two RBE3 seats");
    let direct = InteriorSolver::direct(&k_ii).unwrap();
    let InteriorSolver::Split(pinned) = &split else { panic!("the two RBE3 seats should give the pinned split: {}", split.describe()) };
    assert_eq!(pinned.rank_half(), 12);
    let n = interior.len();
    let b = faer::Mat::<f64>::from_fn(n, 3, |i, j| ((i * 7 + j * 13) % 17) as f64 - 8.0);
    let (mut xs, mut xd) = (b.clone(), b.clone());
    split.solve_in_place(xs.as_mut());
    direct.solve_in_place(xd.as_mut());
    let err = (&xs - &xd).norm_l2() / xd.norm_l2();
    assert!(err < 1e-8, "split vs direct solve: {err:.2e}");
    // Sturm counts between and around the fixed-interface eigenvalues.
    let sol = rotorcms::eigen::lanczos::solve_generalized(&k_ii, &m_ii, &rotorcms::eigen::EigenOptions { n_modes: 8, ..Default::default() }).unwrap();
    let l = &sol.eigenvalues;
    // Shifts in clear gaps only (the square block has its bending modes in pairs).
    let mut shifts = vec![0.5 * l[0], 1.5 * l[7]];
    shifts.extend((0..7).filter(|&i| l[i + 1] - l[i] > 1e-3 * l[i]).map(|i| 0.5 * (l[i] + l[i + 1])));
    assert!(shifts.len() >= 4, "eigenvalues {l:?}");
    for sigma in shifts {
        let want = rotorcms::eigen::lanczos::sturm_count(k_ii.as_ref(), m_ii.as_ref(), sigma).unwrap();
        assert_eq!(pinned.sturm_count(sigma).unwrap(), want, "Sturm count at {sigma:e}");
    }
    // The reduction of this small part (direct factor below SPLIT_MIN_DOFS) equals the
    // eigenvalues of the direct problem, and so do the split's Sturm counts above.
    let se = reduce(
        "block",
        &mesh,
        &itf,
        &ReductionSettings { modes: ModeSelection::Count(6), clamp_nodes: vec![], frame_interface: None, spin_axis: None, residual_vectors: vec![] },
        &|_| {},
    )
    .unwrap();
    for (j, f) in se.modal_frequencies_hz.iter().enumerate() {
        assert!(rel(*f, sol.frequencies_hz[j]) < 1e-9, "mode {j}: {f} vs {}", sol.frequencies_hz[j]);
    }
    assert!(rel(se.mass_reduced.mass, se.mass_full.mass) < 1e-10);
}
