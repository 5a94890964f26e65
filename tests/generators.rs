//! Tests of the parametric part generators against analytic geometry.
//!
//! The C3D20 / C3D15 shape functions are written out here independently of the FE module,
//! so volumes and Jacobians are checked against the element definitions themselves.

use rotorcms::mesh::generators::{
    PartDefinition, PartGeometry, default_parts, generate, parse_part_toml, read_part_toml,
    with_refinement,
};
use rotorcms::mesh::{ElementType, Mesh};
use std::collections::{BTreeSet, HashMap};
use std::f64::consts::PI;
use std::path::Path;

// ---------- element geometry written from the Abaqus element definitions ----------

/// Natural coordinates of C3D20 nodes in Abaqus order.
const HEX_NAT: [[f64; 3]; 20] = [
    [-1., -1., -1.], [1., -1., -1.], [1., 1., -1.], [-1., 1., -1.],
    [-1., -1., 1.], [1., -1., 1.], [1., 1., 1.], [-1., 1., 1.],
    [0., -1., -1.], [1., 0., -1.], [0., 1., -1.], [-1., 0., -1.],
    [0., -1., 1.], [1., 0., 1.], [0., 1., 1.], [-1., 0., 1.],
    [-1., -1., 0.], [1., -1., 0.], [1., 1., 0.], [-1., 1., 0.],
];

fn hex20_shape(x: [f64; 3]) -> [f64; 20] {
    let mut n = [0.0; 20];
    for (i, a) in HEX_NAT.iter().enumerate() {
        let f = |d: usize| 1.0 + x[d] * a[d];
        n[i] = if a.iter().all(|&c| c != 0.0) {
            0.125 * f(0) * f(1) * f(2) * (x[0] * a[0] + x[1] * a[1] + x[2] * a[2] - 2.0)
        } else {
            let z = a.iter().position(|&c| c == 0.0).unwrap();
            let mut v = 0.25 * (1.0 - x[z] * x[z]);
            for d in 0..3 {
                if d != z {
                    v *= f(d);
                }
            }
            v
        };
    }
    n
}

/// C3D15: (g, h) triangle coordinates, zeta in [-1, 1].
fn wedge15_shape(x: [f64; 3]) -> [f64; 15] {
    let l = [1.0 - x[0] - x[1], x[0], x[1]];
    let z = x[2];
    let mut n = [0.0; 15];
    for i in 0..3 {
        n[i] = 0.5 * l[i] * (2.0 * l[i] - 1.0) * (1.0 - z) - 0.5 * l[i] * (1.0 - z * z);
        n[i + 3] = 0.5 * l[i] * (2.0 * l[i] - 1.0) * (1.0 + z) - 0.5 * l[i] * (1.0 - z * z);
        n[i + 12] = l[i] * (1.0 - z * z);
    }
    let e = [(0, 1), (1, 2), (2, 0)];
    for (m, &(a, b)) in e.iter().enumerate() {
        n[6 + m] = 2.0 * l[a] * l[b] * (1.0 - z);
        n[9 + m] = 2.0 * l[a] * l[b] * (1.0 + z);
    }
    n
}

fn shape(kind: ElementType, x: [f64; 3]) -> Vec<f64> {
    match kind {
        ElementType::C3D15 => wedge15_shape(x).to_vec(),
        _ => hex20_shape(x).to_vec(),
    }
}

/// det J at natural point x. Shape functions are at most quadratic in each single natural
/// coordinate, so central differences are exact for any step; a large step avoids round-off.
fn det_j(mesh: &Mesh, e: usize, x: [f64; 3]) -> f64 {
    let el = &mesh.elements[e];
    let h = 0.5;
    let mut j = [[0.0; 3]; 3];
    for d in 0..3 {
        let mut xp = x;
        let mut xm = x;
        xp[d] += h;
        xm[d] -= h;
        let (np, nm) = (shape(el.kind, xp), shape(el.kind, xm));
        for (a, &node) in el.nodes.iter().enumerate() {
            let dn = (np[a] - nm[a]) / (2.0 * h);
            for c in 0..3 {
                j[c][d] += dn * mesh.coords[node][c];
            }
        }
    }
    j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1]) - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
        + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0])
}

const G4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_85),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_2),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_2),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_85),
];

/// 7-point degree-5 triangle rule (Dunavant), weights summing to 1/2.
fn tri7() -> Vec<(f64, f64, f64)> {
    let a1 = 0.059_715_871_789_770;
    let b1 = 0.470_142_064_105_115;
    let a2 = 0.797_426_985_353_087;
    let b2 = 0.101_286_507_323_456;
    let w0 = 0.225 / 2.0;
    let w1 = 0.132_394_152_788_506 / 2.0;
    let w2 = 0.125_939_180_544_827 / 2.0;
    vec![
        (1.0 / 3.0, 1.0 / 3.0, w0),
        (a1, b1, w1), (b1, a1, w1), (b1, b1, w1),
        (a2, b2, w2), (b2, a2, w2), (b2, b2, w2),
    ]
}

/// Integration points (natural coordinates, weight) of an element kind.
fn points(kind: ElementType) -> Vec<([f64; 3], f64)> {
    let mut p = Vec::new();
    match kind {
        ElementType::C3D15 => {
            for (g, h, w) in tri7() {
                for &(z, wz) in &G4 {
                    p.push(([g, h, z], w * wz));
                }
            }
        }
        _ => {
            for &(a, wa) in &G4 {
                for &(b, wb) in &G4 {
                    for &(c, wc) in &G4 {
                        p.push(([a, b, c], wa * wb * wc));
                    }
                }
            }
        }
    }
    p
}

fn volume(mesh: &Mesh) -> f64 {
    (0..mesh.elements.len())
        .map(|e| points(mesh.elements[e].kind).iter().map(|&(x, w)| w * det_j(mesh, e, x)).sum::<f64>())
        .sum()
}

/// Smallest det J over integration points and corner nodes, relative to the mean.
fn min_rel_jacobian(mesh: &Mesh) -> f64 {
    let mut worst = f64::INFINITY;
    for (e, el) in mesh.elements.iter().enumerate() {
        let mut pts: Vec<[f64; 3]> = points(el.kind).iter().map(|p| p.0).collect();
        match el.kind {
            ElementType::C3D15 => {
                for z in [-1.0, 1.0] {
                    pts.extend([[0.0, 0.0, z], [1.0, 0.0, z], [0.0, 1.0, z]]);
                }
            }
            _ => pts.extend(HEX_NAT[..8].iter().copied()),
        }
        let v: Vec<f64> = pts.iter().map(|&x| det_j(mesh, e, x)).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        for d in v {
            worst = worst.min(d / mean.abs().max(1e-300) * mean.signum());
        }
    }
    worst
}

/// Signed volume of the corner hexahedron (8 corners, split into 6 tetrahedra) or wedge.
fn corner_signed_volume(mesh: &Mesh, e: usize) -> f64 {
    let el = &mesh.elements[e];
    let p = |i: usize| mesh.coords[el.nodes[i]];
    let tet = |a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]| {
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
        (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
            + u[2] * (v[0] * w[1] - v[1] * w[0]))
            / 6.0
    };
    match el.kind {
        ElementType::C3D15 => {
            tet(p(0), p(1), p(2), p(3)) + tet(p(1), p(2), p(3), p(4)) + tet(p(2), p(3), p(4), p(5))
        }
        _ => {
            // Decomposition of the hex 1..8 about the diagonal 1-7.
            let t = [[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]];
            t.iter().map(|q| tet(p(q[0]), p(q[1]), p(q[2]), p(q[3]))).sum()
        }
    }
}

/// Abaqus face node lists (1-based, corners then mid-sides), written from the manual.
fn abaqus_face(kind: ElementType, face: u8) -> Vec<usize> {
    let v: &[usize] = match (kind, face) {
        (ElementType::C3D15, 1) => &[1, 2, 3, 7, 8, 9],
        (ElementType::C3D15, 2) => &[4, 6, 5, 12, 11, 10],
        (ElementType::C3D15, 3) => &[1, 4, 5, 2, 13, 10, 14, 7],
        (ElementType::C3D15, 4) => &[2, 5, 6, 3, 14, 11, 15, 8],
        (ElementType::C3D15, 5) => &[3, 6, 4, 1, 15, 12, 13, 9],
        (_, 1) => &[1, 2, 3, 4, 9, 10, 11, 12],
        (_, 2) => &[5, 8, 7, 6, 16, 15, 14, 13],
        (_, 3) => &[1, 5, 6, 2, 17, 13, 18, 9],
        (_, 4) => &[2, 6, 7, 3, 18, 14, 19, 10],
        (_, 5) => &[3, 7, 8, 4, 19, 15, 20, 11],
        (_, 6) => &[4, 8, 5, 1, 20, 16, 17, 12],
        _ => &[],
    };
    v.iter().map(|i| i - 1).collect()
}

// ---------- generic mesh checks ----------

fn find(p: &mut Vec<usize>, mut a: usize) -> usize {
    while p[a] != a {
        p[a] = p[p[a]];
        a = p[a];
    }
    a
}

fn check_mesh(name: &str, mesh: &Mesh) {
    assert!(!mesh.elements.is_empty(), "{name}: no elements");
    // Right-handed elements: corner signed volume and full Jacobian.
    for e in 0..mesh.elements.len() {
        assert!(corner_signed_volume(mesh, e) > 0.0, "{name}: element {e} corner volume <= 0");
    }
    let mj = min_rel_jacobian(mesh);
    assert!(mj > 0.05, "{name}: min relative det J {mj}");
    // Element types and node counts.
    for el in &mesh.elements {
        assert!(matches!(el.kind, ElementType::C3D20 | ElementType::C3D15));
        assert_eq!(el.nodes.len(), el.kind.node_count());
        let s: BTreeSet<_> = el.nodes.iter().collect();
        assert_eq!(s.len(), el.nodes.len(), "{name}: repeated node in element {}", el.id);
        assert!(el.material < mesh.materials.len());
    }
    // No unused nodes.
    assert!(mesh.used_nodes().iter().all(|&u| u), "{name}: unused nodes");
    // No duplicate coordinates (spatial hash at 1 um, neighbours checked).
    let h = 0.5;
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, c) in mesh.coords.iter().enumerate() {
        let k = [(c[0] / h).floor() as i64, (c[1] / h).floor() as i64, (c[2] / h).floor() as i64];
        grid.entry(k).or_default().push(i);
    }
    for (i, c) in mesh.coords.iter().enumerate() {
        let k = [(c[0] / h).floor() as i64, (c[1] / h).floor() as i64, (c[2] / h).floor() as i64];
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        for &j in v {
                            if j != i {
                                let d: f64 = (0..3).map(|q| (mesh.coords[j][q] - c[q]).powi(2)).sum::<f64>().sqrt();
                                assert!(d > 1e-7, "{name}: nodes {i} and {j} coincide");
                            }
                        }
                    }
                }
            }
        }
    }
    // Connected.
    let mut p: Vec<usize> = (0..mesh.node_count()).collect();
    for el in &mesh.elements {
        for w in el.nodes.windows(2) {
            let (a, b) = (find(&mut p, w[0]), find(&mut p, w[1]));
            p[a] = b;
        }
    }
    let roots: BTreeSet<usize> = (0..mesh.node_count()).map(|i| find(&mut p, i)).collect();
    assert_eq!(roots.len(), 1, "{name}: mesh has {} disconnected pieces", roots.len());
    // Sets: non-empty, valid, element sets cover every element once per section.
    for (s, v) in &mesh.node_sets {
        assert!(!v.is_empty(), "{name}: node set {s} empty");
        assert!(v.windows(2).all(|w| w[0] < w[1]), "{name}: node set {s} not sorted/unique");
        assert!(v.iter().all(|&n| n < mesh.node_count()));
    }
    let mut covered = vec![0; mesh.elements.len()];
    for v in mesh.element_sets.values() {
        for &e in v {
            covered[e] += 1;
        }
    }
    assert!(covered.iter().all(|&c| c == 1), "{name}: element sets must partition the elements");
    // Surfaces: faces are free faces, and their nodes are the node set of the same name.
    let mut face_count: HashMap<Vec<usize>, usize> = HashMap::new();
    for el in &mesh.elements {
        let nf = if el.kind == ElementType::C3D15 { 5 } else { 6 };
        for f in 1..=nf {
            let mut key: Vec<usize> = abaqus_face(el.kind, f).iter().map(|&l| el.nodes[l]).collect();
            key.sort_unstable();
            *face_count.entry(key).or_default() += 1;
        }
    }
    for (s, faces) in &mesh.surfaces {
        assert!(!faces.is_empty(), "{name}: surface {s} empty");
        let mut nodes = BTreeSet::new();
        for f in faces {
            let el = &mesh.elements[f.element];
            let mut key: Vec<usize> = abaqus_face(el.kind, f.face).iter().map(|&l| el.nodes[l]).collect();
            nodes.extend(key.iter().copied());
            key.sort_unstable();
            assert_eq!(face_count[&key], 1, "{name}: surface {s} has an interior face");
            // Outward: face centroid minus element centroid along the face normal is positive.
            let loc = abaqus_face(el.kind, f.face);
            let corners = if loc.len() == 6 { 3 } else { 4 };
            let c = |i: usize| mesh.coords[el.nodes[loc[i]]];
            let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            let (u, v) = if corners == 3 { (sub(c(1), c(0)), sub(c(2), c(0))) } else { (sub(c(2), c(0)), sub(c(3), c(1))) };
            let nrm = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            let mut fc = [0.0; 3];
            let mut ec = [0.0; 3];
            for i in 0..corners {
                for q in 0..3 {
                    fc[q] += c(i)[q] / corners as f64;
                }
            }
            for &n in &el.nodes {
                for q in 0..3 {
                    ec[q] += mesh.coords[n][q] / el.nodes.len() as f64;
                }
            }
            // Abaqus face node order: the right-hand normal points into the element, so the
            // face lies on the side of the element opposite to that normal.
            let d = sub(fc, ec);
            assert!(
                nrm[0] * d[0] + nrm[1] * d[1] + nrm[2] * d[2] < 0.0,
                "{name}: surface {s} face S{} of element {} is not on the element boundary side",
                f.face,
                el.id
            );
        }
        let set: BTreeSet<usize> = mesh.node_sets[s].iter().copied().collect();
        assert_eq!(nodes, set, "{name}: node set {s} differs from the nodes of surface {s}");
    }
}

fn default_def(file: &str) -> PartDefinition {
    let (_, text) = default_parts().into_iter().find(|(n, _)| *n == file).unwrap();
    parse_part_toml(text, Path::new(file)).unwrap()
}

/// Area ratio of a circle meshed with `n` equal quadratic arcs (3 nodes each on the circle) to
/// the true circle: by Green's theorem one element edge spanning 2a encloses, with the centre,
/// r^2 sin(a) (1 + (1 - cos a) / 3) instead of r^2 a.
fn quadratic_arc_ratio(n: usize) -> f64 {
    let a = PI / n as f64;
    a.sin() * (1.0 + (1.0 - a.cos()) / 3.0) / a
}

fn radius(c: [f64; 3]) -> f64 {
    (c[0] * c[0] + c[1] * c[1]).sqrt()
}

// ---------- tests ----------

#[test]
fn all_default_parts_are_valid_meshes() {
    for (file, text) in default_parts() {
        let def = parse_part_toml(text, Path::new(file)).unwrap();
        let mesh = generate(&def).unwrap();
        check_mesh(file, &mesh);
        let wedges = mesh.elements.iter().filter(|e| e.kind == ElementType::C3D15).count();
        println!(
            "{file}: {} nodes, {} elements ({} C3D15), {} DOF, min det J / mean {:.3}, sets {:?}",
            mesh.node_count(),
            mesh.elements.len(),
            wedges,
            mesh.dof_count(),
            min_rel_jacobian(&mesh),
            mesh.node_sets.keys().collect::<Vec<_>>()
        );
        assert!(mesh.dof_count() < 40_000, "{file}: {} DOF", mesh.dof_count());
    }
}

#[test]
fn files_on_disk_match_embedded_defaults() {
    for (file, text) in default_parts() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("substructures").join(file);
        assert_eq!(std::fs::read_to_string(&p).unwrap(), text);
        let def = read_part_toml(&p).unwrap();
        assert!(def.source.is_some());
    }
}

#[test]
fn tube_volume_and_surfaces_exact() {
    let def = default_def("tube.toml");
    let PartGeometry::Tube(t) = &def.geometry else { panic!() };
    let (ro, ri, l) = (0.5 * t.outer_diameter, 0.5 * t.outer_diameter - t.wall, t.length);
    let exact = PI * (ro * ro - ri * ri) * l;
    let mut prev_err = f64::INFINITY;
    for f in [1, 2] {
        let mesh = generate(&with_refinement(&def, f)).unwrap();
        let v = volume(&mesh);
        let err = ((v - exact) / exact).abs();
        println!("tube refinement {f}: volume {v:.9e}, exact {exact:.9e}, rel err {err:.2e}");
        // Quadratic arcs through 3 exact points: area error ~ (2 pi / n)^4 / 480 = 9.8e-6 at
        // n = 24, falling with the 4th power of the refinement.
        assert!(err < 1.1e-5 / (f * f * f * f) as f64, "rel err {err}");
        // Against the exact volume of the discretised geometry: only quadrature round-off left.
        let discrete = exact * quadratic_arc_ratio(t.n_circumferential * f);
        assert!(((v - discrete) / exact).abs() < 1e-11, "vs discrete {:.2e}", (v - discrete) / exact);
        assert!(err < prev_err);
        prev_err = err;
        // Every node radius is a lattice radius; OUTER / INNER on the surfaces, incl. mid-sides.
        for &n in &mesh.node_sets["OUTER"] {
            assert!((radius(mesh.coords[n]) - ro).abs() < 1e-12);
        }
        for &n in &mesh.node_sets["INNER"] {
            assert!((radius(mesh.coords[n]) - ri).abs() < 1e-12);
        }
        for &n in &mesh.node_sets["END_Z1"] {
            assert!((mesh.coords[n][2] - l).abs() < 1e-12);
        }
        for &n in &mesh.node_sets["SEAT_A"] {
            let c = mesh.coords[n];
            assert!((radius(c) - ro).abs() < 1e-12 && c[2] <= 0.02 + 1e-12);
        }
        if f == 1 {
            assert_eq!(mesh.elements.len(), 2 * 24 * 20);
            // Quadratic ring lattice: per corner level 5 x 24, per mid level 3 x 24.
            assert_eq!(mesh.node_count(), 21 * (3 * 2 * 24 + 2 * 24) + 20 * 3 * 24);
        } else {
            assert_eq!(mesh.elements.len(), 8 * 2 * 24 * 20);
        }
    }
}

#[test]
fn shaft_volume_matches_segments() {
    let def = default_def("drive_shaft.toml");
    let PartGeometry::SteppedShaft(s) = &def.geometry else { panic!() };
    let exact: f64 = s
        .segment
        .iter()
        .map(|g| PI / 4.0 * (g.outer_diameter.powi(2) - g.inner_diameter.powi(2)) * g.length)
        .sum();
    let mut errs = Vec::new();
    for f in [1, 2] {
        let mesh = generate(&with_refinement(&def, f)).unwrap();
        if f == 2 {
            check_mesh("drive_shaft x2", &mesh);
        }
        let v = volume(&mesh);
        let err = ((v - exact) / exact).abs();
        println!("shaft refinement {f}: volume {v:.9e}, exact {exact:.9e}, rel err {err:.2e}");
        errs.push(err);
        let discrete = exact * quadratic_arc_ratio(s.n_circumferential * f);
        assert!(((v - discrete) / exact).abs() < 1e-11, "vs discrete {:.2e}", (v - discrete) / exact);
        // Solid segments have wedges on the axis; axis nodes lie on the axis.
        let wedges: Vec<_> = mesh.elements.iter().filter(|e| e.kind == ElementType::C3D15).collect();
        assert!(!wedges.is_empty());
        for w in wedges {
            for l in [0, 3, 12] {
                assert!(radius(mesh.coords[w.nodes[l]]) < 1e-15);
            }
        }
        for &n in &mesh.node_sets["BEARING_FRONT"] {
            assert!((radius(mesh.coords[n]) - 0.0125).abs() < 1e-12);
        }
    }
    // 16 quadratic arcs around: (2 pi / 16)^4 / 480 = 5e-5; 4th-order convergence.
    assert!(errs[0] < 5.5e-5, "{errs:?}");
    assert!(errs[1] < errs[0] / 14.0, "{errs:?}");
}

#[test]
fn sleeve_bore_on_inclined_offset_cylinder() {
    let def = default_def("sleeve.toml");
    let PartGeometry::Sleeve(s) = &def.geometry else { panic!() };
    let mesh = generate(&def).unwrap();
    let (rb, ro, e, phi, zc) = (0.5 * s.bore_diameter, 0.5 * s.outer_diameter, s.eccentricity, s.inclination, 0.5 * s.length);
    let axis_p = [e, 0.0, zc];
    let axis_d = [phi.sin(), 0.0, phi.cos()];
    let dist = |c: [f64; 3]| {
        let v = [c[0] - axis_p[0], c[1] - axis_p[1], c[2] - axis_p[2]];
        let t = v[0] * axis_d[0] + v[1] * axis_d[1] + v[2] * axis_d[2];
        ((v[0] - t * axis_d[0]).powi(2) + (v[1] - t * axis_d[1]).powi(2) + (v[2] - t * axis_d[2]).powi(2)).sqrt()
    };
    for &n in &mesh.node_sets["BORE"] {
        assert!((dist(mesh.coords[n]) - rb).abs() < 1e-12, "bore node off the bore cylinder");
    }
    for &n in &mesh.node_sets["OUTER"] {
        assert!((radius(mesh.coords[n]) - ro).abs() < 1e-12);
    }
    for name in ["BEARING_OUTER_A", "BEARING_OUTER_B", "BELT_SEAT", "BORE_BEARING_A", "BORE_BEARING_B"] {
        assert!(mesh.node_sets[name].len() > 10, "{name}");
    }
    // Volume: the bore is a cylinder cut by two planes normal to z: pi rb^2 L / cos(phi).
    let exact = PI * ro * ro * s.length - PI * rb * rb * s.length / phi.cos();
    let v = volume(&mesh);
    println!("sleeve volume rel err {:.2e}", ((v - exact) / exact).abs());
    assert!(((v - exact) / exact).abs() < 2e-5);
}

#[test]
fn core_bit_sections_pins_and_sets() {
    let def = default_def("core_bit.toml");
    let PartGeometry::CoreBit(c) = &def.geometry else { panic!() };
    let mesh = generate(&def).unwrap();
    for s in ["CONNECTING_END", "TUBE", "CROWN"] {
        assert!(!mesh.element_sets[s].is_empty());
    }
    let mats: BTreeSet<usize> = mesh.elements.iter().map(|e| e.material).collect();
    assert_eq!(mats.len(), 3);
    // Sections share nodes: the tube's first and last ring nodes also belong to flange / crown.
    let nodes_of = |set: &str| -> BTreeSet<usize> {
        mesh.element_sets[set].iter().flat_map(|&e| mesh.elements[e].nodes.iter().copied()).collect()
    };
    let (t, ce, cr) = (nodes_of("TUBE"), nodes_of("CONNECTING_END"), nodes_of("CROWN"));
    assert!(t.intersection(&ce).count() > 0 && t.intersection(&cr).count() > 0);
    // Pins: flat flanks at +-width/2 from the pin axis, top at spigot radius + height.
    let ro_ce = 0.5 * c.connecting_end.outer_diameter;
    for q in 0..3 {
        let tc = 2.0 * PI * q as f64 / 3.0;
        let (ct, st) = (tc.cos(), tc.sin());
        let flank = &mesh.node_sets[&format!("PIN_{}_FLANKS", q + 1)];
        for &n in flank {
            let x = mesh.coords[n];
            let lateral = -x[0] * st + x[1] * ct;
            assert!((lateral.abs() - 0.5 * c.pins.width).abs() < 1e-12, "pin flank not flat");
            let along = x[0] * ct + x[1] * st;
            assert!(along > ro_ce * (1.0 - 0.01) - 1e-12);
        }
        let pin = &mesh.node_sets[&format!("PIN_{}", q + 1)];
        assert!(pin.len() > flank.len());
        for &n in &mesh.node_sets["CONTACT_END"] {
            assert!(radius(mesh.coords[n]) > ro_ce - 1e-9);
        }
    }
    let sensor = &mesh.node_sets["SENSOR_TIP"];
    assert_eq!(sensor.len(), 1);
    let x = mesh.coords[sensor[0]];
    let z_tip = c.connecting_end.length + c.connecting_end.flange_thickness + c.tube.length + c.crown.length;
    assert!((radius(x) - 0.5 * c.crown.outer_diameter).abs() < 1e-12 && (x[2] - z_tip).abs() < 1e-12);
    for &n in &mesh.node_sets["TIP"] {
        assert!((mesh.coords[n][2] - z_tip).abs() < 1e-12);
    }
    for &n in &mesh.node_sets["CONNECTING_END_BORE"] {
        assert!((radius(mesh.coords[n]) - 0.5 * c.connecting_end.inner_diameter).abs() < 1e-12);
    }
    // Volume: sum of the revolved rectangles plus three prismatic pins (flat flanks, base and
    // top arcs of radius ro_ce / shifted by the height): pin cross-section = w*h exactly.
    let ring = |ro: f64, ri: f64, l: f64| PI * (ro * ro - ri * ri) * l;
    let ce_ = &c.connecting_end;
    let (ri_t, ro_t) = (0.5 * c.tube.inner(), 0.5 * c.tube.outer_diameter);
    let exact = ring(ro_ce, 0.5 * ce_.inner_diameter, ce_.length)
        + ring(ro_ce.max(ro_t), (0.5 * ce_.inner_diameter).min(ri_t), ce_.flange_thickness)
        + ring(ro_t, ri_t, c.tube.length)
        + ring(0.5 * c.crown.outer_diameter, 0.5 * c.crown.inner(), c.crown.length)
        + 3.0 * c.pins.width * c.pins.height * c.pins.length;
    let v = volume(&mesh);
    println!("core bit volume rel err {:.2e}", ((v - exact) / exact).abs());
    // Quadratic arcs miss the circle's area by O(dtheta^4): 3e-6 at 36 sectors, 1.6e-5 at the
    // default 24 (15 degrees per element).
    let sectors = c.n_circumferential as f64;
    let tol = 1e-5 * (36.0 / sectors).powi(4).max(1.0) * 1.2;
    assert!(((v - exact) / exact).abs() < tol, "volume error {:.2e} vs tolerance {tol:.2e}", ((v - exact) / exact).abs());
}

/// Crown slots: `count` columns cut `depth` deep from the tip, none at theta = 0 (the tip
/// sensor stays on a segment), every element still valid, and the volume drops by exactly the
/// cut columns' share of the slotted crown ring.
#[test]
fn core_bit_crown_slots() {
    let base = default_def("core_bit.toml");
    let base_mesh = generate(&base).unwrap();
    let mut def = base.clone();
    let PartGeometry::CoreBit(c) = &mut def.geometry else { panic!() };
    let depth = 0.4 * c.crown.length;
    c.crown_slots = Some(rotorcms::mesh::generators::CrownSlotSpec { count: 6, depth });
    let c = c.clone();
    let mesh = generate(&def).unwrap();
    check_mesh("slotted core bit", &mesh);
    let z_tip = c.connecting_end.length + c.connecting_end.flange_thickness + c.tube.length + c.crown.length;
    // Centre angles of the crown elements touching the tip: all columns but the six slots.
    let tip_columns = |m: &Mesh| -> Vec<f64> {
        let mut cols = Vec::new();
        for &e in &m.element_sets["CROWN"] {
            let el = &m.elements[e];
            let zmax = el.nodes.iter().map(|&n| m.coords[n][2]).fold(f64::MIN, f64::max);
            if (zmax - z_tip).abs() < 1e-12 {
                let (sx, sy) = el.nodes.iter().fold((0.0, 0.0), |(a, b), &n| (a + m.coords[n][0], b + m.coords[n][1]));
                cols.push(sy.atan2(sx).rem_euclid(2.0 * PI));
            }
        }
        cols.sort_by(f64::total_cmp);
        cols.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        cols
    };
    let cols = tip_columns(&mesh);
    let cols_all = tip_columns(&base_mesh);
    assert_eq!(cols_all.len() - cols.len(), 6, "six columns cut at the tip");
    let sensor = mesh.node_sets["SENSOR_TIP"][0];
    let x = mesh.coords[sensor];
    assert!(x[1].abs() < 1e-9 && (x[2] - z_tip).abs() < 1e-12, "tip sensor on the segment at theta = 0");
    // Volume removed: the six slots at 30 + 60 q degrees lie between the three pins (0, 120,
    // 240 degrees), in the uniform gap columns, whose width is the spacing of two neighbouring
    // column centres away from the pins (at 60 degrees). Quadratic arcs miss the circle by
    // O(dtheta^4), so the removed volume matches the ring's share to 1e-4.
    let near = |a: f64| cols_all.iter().copied().min_by(|p, q| (p - a).abs().total_cmp(&(q - a).abs())).unwrap();
    let i = cols_all.iter().position(|&t| t == near(PI / 3.0)).unwrap();
    let width = cols_all[i + 1] - cols_all[i];
    let ring = PI * (0.25 * c.crown.outer_diameter.powi(2) - 0.25 * c.crown.inner().powi(2)) * depth;
    let expected = ring * 6.0 * width / (2.0 * PI);
    let removed = volume(&base_mesh) - volume(&mesh);
    assert!(((removed - expected) / expected).abs() < 1e-4, "removed {removed}, expected {expected}");
    // A slot deeper than the crown is an input error naming the field.
    let mut bad = base.clone();
    let PartGeometry::CoreBit(b) = &mut bad.geometry else { panic!() };
    b.crown_slots = Some(rotorcms::mesh::generators::CrownSlotSpec { count: 6, depth: 2.0 * b.crown.length });
    let e = generate(&bad).unwrap_err().to_string();
    assert!(e.contains("crown_slots.depth"), "{e}");
}

#[test]
fn chuck_inner_sockets_flat_with_chamfer() {
    let def = default_def("chuck_inner.toml");
    let PartGeometry::ChuckInner(s) = &def.geometry else { panic!() };
    for f in [1, 2] {
        let mesh = generate(&with_refinement(&def, f)).unwrap();
        if f == 2 {
            check_mesh("chuck_inner x2", &mesh);
        }
        let rb = 0.5 * s.connecting_end_diameter + s.clearance;
        for &n in &mesh.node_sets["BORE_CONTACT"] {
            assert!((radius(mesh.coords[n]) - rb).abs() < 1e-12);
        }
        for q in 0..3 {
            let tc = 2.0 * PI * q as f64 / 3.0;
            let set = &mesh.node_sets[&format!("SOCKET_{}", q + 1)];
            assert!(!set.is_empty());
            for &n in set {
                let x = mesh.coords[n];
                let lateral = (-x[0] * tc.sin() + x[1] * tc.cos()).abs();
                let ch = s.sockets.chamfer;
                let expect = 0.5 * s.sockets.width + if x[2] < ch { ch - x[2] } else { 0.0 };
                assert!((lateral - expect).abs() < 1e-12, "socket flank at z {} lateral {lateral} vs {expect}", x[2]);
            }
        }
        for name in ["THREAD", "SPRING_SEAT"] {
            assert!(!mesh.node_sets[name].is_empty());
        }
        for &n in &mesh.node_sets["THREAD"] {
            assert!((radius(mesh.coords[n]) - 0.5 * s.thread_diameter).abs() < 1e-12);
        }
        for &n in &mesh.node_sets["SPRING_SEAT"] {
            assert!((mesh.coords[n][2] - (s.front_length + s.bottom_thickness)).abs() < 1e-12);
        }
    }
}

#[test]
fn chuck_outer_clips() {
    let def = default_def("chuck_outer.toml");
    let mesh = generate(&def).unwrap();
    let PartGeometry::ChuckOuter(s) = &def.geometry else { panic!() };
    for q in 1..=3 {
        for &n in &mesh.node_sets[&format!("CLIP_{q}")] {
            assert!((mesh.coords[n][2] - (s.ring_length + s.clip_length)).abs() < 1e-12);
        }
    }
    for &n in &mesh.node_sets["SPRING_SEAT"] {
        assert!(mesh.coords[n][2].abs() < 1e-12);
    }
}

#[test]
fn solid_shaft_and_refinement_counts() {
    let text = r#"
[part]
kind = "stepped_shaft"
name = "s"
n_circumferential = 8
[[part.segment]]
outer_diameter = 0.02
length = 0.05
material = "m"
[[material]]
name = "m"
youngs_modulus = 2e11
poisson_ratio = 0.3
density = 7800.0
"#;
    let def = parse_part_toml(text, Path::new("inline.toml")).unwrap();
    let m1 = generate(&def).unwrap();
    let m2 = generate(&with_refinement(&def, 2)).unwrap();
    check_mesh("solid", &m1);
    check_mesh("solid x2", &m2);
    assert_eq!(m2.elements.len(), 8 * m1.elements.len());
    let exact = PI * 0.01 * 0.01 * 0.05;
    let (e1, e2) = ((volume(&m1) - exact).abs() / exact, (volume(&m2) - exact).abs() / exact);
    println!("solid shaft: rel err {e1:.2e} -> {e2:.2e}");
    assert!(e2 < e1 / 12.0 && e1 < 1e-3);
    let discrete = exact * quadratic_arc_ratio(8);
    assert!(((volume(&m1) - discrete) / exact).abs() < 1e-11);
    // Top-level refinement is the same as with_refinement.
    let def2 = parse_part_toml(&format!("refinement = 2\n{text}"), Path::new("inline.toml")).unwrap();
    assert_eq!(generate(&def2).unwrap().elements.len(), m2.elements.len());
}

#[test]
fn input_errors_name_file_line_and_field() {
    let good = default_parts().into_iter().find(|(n, _)| *n == "tube.toml").unwrap().1;
    // Syntax error: line reported.
    let bad = good.replace("wall = 0.004", "wall = = 0.004");
    let e = parse_part_toml(&bad, Path::new("t.toml")).unwrap_err().to_string();
    let line = good.lines().position(|l| l.starts_with("wall")).unwrap() + 1;
    assert!(e.starts_with(&format!("t.toml:{line}:")), "{e}");
    // Unknown field: line reported.
    let bad = good.replace("wall = 0.004", "wal = 0.004");
    let e = parse_part_toml(&bad, Path::new("t.toml")).unwrap_err().to_string();
    assert!(e.starts_with("t.toml:") && e.contains("wal"), "{e}");
    // Semantic: field named.
    let bad = good.replace("wall = 0.004", "wall = 0.0");
    let e = parse_part_toml(&bad, Path::new("t.toml")).unwrap_err().to_string();
    assert_eq!(e, format!("t.toml:{line}: part 'tube': wall 0 must be > 0"));
    let cb = default_parts().into_iter().find(|(n, _)| *n == "core_bit.toml").unwrap().1;
    let bad = cb.replace("wall = 0.0018", "wall = -0.0018");
    let e = parse_part_toml(&bad, Path::new("c.toml")).unwrap_err().to_string();
    let line = cb.lines().position(|l| l.starts_with("wall = 0.0018")).unwrap() + 1;
    assert_eq!(e, format!("c.toml:{line}: part 'core_bit_82': tube.wall -0.0018 must be > 0"));
    let ds = default_parts().into_iter().find(|(n, _)| *n == "drive_shaft.toml").unwrap().1;
    let bad = ds.replace("length = 0.090", "length = 0.0");
    let e = parse_part_toml(&bad, Path::new("d.toml")).unwrap_err().to_string();
    let line = ds.lines().position(|l| l.starts_with("length = 0.090")).unwrap() + 1;
    assert!(e.starts_with(&format!("d.toml:{line}: ")) && e.contains("segment[3].length"), "{e}");
    let bad = good.replace("material = \"steel\"", "material = \"unobtainium\"");
    let e = parse_part_toml(&bad, Path::new("t.toml")).unwrap_err().to_string();
    assert!(e.contains("unobtainium"), "{e}");
    let bad = good.replace("kind = \"tube\"", "kind = \"wheel\"");
    let e = parse_part_toml(&bad, Path::new("t.toml")).unwrap_err().to_string();
    assert!(e.contains("t.toml:") && e.contains("wheel"), "{e}");
    let e = read_part_toml(Path::new("/nonexistent/x.toml")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/x.toml"));
    // Absurd sizes are refused, not allocated.
    let bad = ds.replace("axial_element_size = 0.010", "axial_element_size = 1e-12");
    let e = generate(&parse_part_toml(&bad, Path::new("d.toml")).unwrap()).unwrap_err().to_string();
    assert!(e.contains("too small"), "{e}");
    // generate() re-validates definitions built in code.
    let mut def = default_def("tube.toml");
    if let PartGeometry::Tube(t) = &mut def.geometry {
        t.wall = 0.03;
    }
    let e = generate(&def).unwrap_err().to_string();
    assert!(e.contains("2*wall"), "{e}");
}
