//! Uniform subdivision of a mesh through each element's own shape functions: every C3D20,
//! C3D20R, C3D15 and C3D10 element is split into 8 children of the same type whose nodes are
//! placed on the parent's (curved, quadratic) map, so the geometry is exactly the parent's and
//! only the interpolation gets finer. This is the discretization estimate of a mesh that cannot
//! be regenerated (a user's `.inp`): solving the refined mesh once shows how far the model's
//! frequencies still move with the mesh.
//!
//! Children are defined in the parent's natural coordinates (corners at parent corners, edge
//! midpoints, face and body centres); their mid-side nodes are the natural-space midpoints of
//! their edges. Nodes shared by neighbouring parents (on common faces and edges) map to the same
//! point because a conforming quadratic face is fixed by its own nodes; they are merged by
//! position (tolerance 1e-7 of the smallest element extent).

use super::{Element, ElementType, Mesh};
use crate::fe::shape;
use crate::error::InputError;
use std::collections::HashMap;

/// Mid-side node `i` of a quadratic type lies on the edge between corners `EDGES[i - corners]`.
fn edges(kind: ElementType) -> &'static [[usize; 2]] {
    match kind {
        ElementType::C3D10 => &[[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]],
        ElementType::C3D15 => &[[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3], [0, 3], [1, 4], [2, 5]],
        _ => &[[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]],
    }
}

fn corners(kind: ElementType) -> usize {
    match kind {
        ElementType::C3D10 => 4,
        ElementType::C3D15 => 6,
        _ => 8,
    }
}

fn mid(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
}

/// The corner natural coordinates of the 8 children of a parent of `kind`.
fn children(kind: ElementType) -> Vec<Vec<[f64; 3]>> {
    match kind {
        ElementType::C3D20 | ElementType::C3D20R => {
            let mut out = Vec::new();
            for k in 0..2 {
                for j in 0..2 {
                    for i in 0..2 {
                        let (x0, y0, z0) = (-1.0 + i as f64, -1.0 + j as f64, -1.0 + k as f64);
                        let (x1, y1, z1) = (x0 + 1.0, y0 + 1.0, z0 + 1.0);
                        out.push(vec![
                            [x0, y0, z0],
                            [x1, y0, z0],
                            [x1, y1, z0],
                            [x0, y1, z0],
                            [x0, y0, z1],
                            [x1, y0, z1],
                            [x1, y1, z1],
                            [x0, y1, z1],
                        ]);
                    }
                }
            }
            out
        }
        ElementType::C3D15 => {
            // Triangle split into four (orientation kept), times two layers in zeta.
            let (p1, p2, p3) = ([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]);
            let m = |a: [f64; 2], b: [f64; 2]| [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
            let (m12, m23, m31) = (m(p1, p2), m(p2, p3), m(p3, p1));
            let tris = [[p1, m12, m31], [m12, p2, m23], [m31, m23, p3], [m12, m23, m31]];
            let mut out = Vec::new();
            for (z0, z1) in [(-1.0, 0.0), (0.0, 1.0)] {
                for t in &tris {
                    let mut c: Vec<[f64; 3]> = t.iter().map(|p| [p[0], p[1], z0]).collect();
                    c.extend(t.iter().map(|p| [p[0], p[1], z1]));
                    out.push(c);
                }
            }
            out
        }
        _ => {
            // C3D10: four corner tetrahedra and the inner octahedron cut along its 5-10 diagonal.
            let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            let m = |a: usize, b: usize| mid(v[a], v[b]);
            let (m01, m12, m20, m03, m13, m23) = (m(0, 1), m(1, 2), m(2, 0), m(0, 3), m(1, 3), m(2, 3));
            let mut out = vec![
                vec![v[0], m01, m20, m03],
                vec![m01, v[1], m12, m13],
                vec![m20, m12, v[2], m23],
                vec![m03, m13, m23, v[3]],
                vec![m01, m23, m20, m03],
                vec![m01, m23, m03, m13],
                vec![m01, m23, m13, m12],
                vec![m01, m23, m12, m20],
            ];
            // Positive orientation in natural space (same as the parent's).
            for c in &mut out {
                let d = |a: [f64; 3], b: [f64; 3]| [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let (a, b, cc) = (d(c[0], c[1]), d(c[0], c[2]), d(c[0], c[3]));
                let det = a[0] * (b[1] * cc[2] - b[2] * cc[1]) - a[1] * (b[0] * cc[2] - b[2] * cc[0]) + a[2] * (b[0] * cc[1] - b[1] * cc[0]);
                if det < 0.0 {
                    c.swap(1, 2);
                }
            }
            out
        }
    }
}

/// Merges nodes by position on a grid of cell `q`, looking in the neighbouring cells too.
struct NodeMerger {
    q: f64,
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl NodeMerger {
    fn key(&self, x: [f64; 3]) -> [i64; 3] {
        [(x[0] / self.q).floor() as i64, (x[1] / self.q).floor() as i64, (x[2] / self.q).floor() as i64]
    }
    fn find_or_add(&mut self, x: [f64; 3], out: &mut Mesh, next_id: &mut u64) -> usize {
        let k = self.key(x);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = self.cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        for &i in list {
                            let p = out.coords[i];
                            if (0..3).all(|d| (p[d] - x[d]).abs() <= self.q) {
                                return i;
                            }
                        }
                    }
                }
            }
        }
        out.coords.push(x);
        out.node_ids.push(*next_id);
        *next_id += 1;
        let i = out.coords.len() - 1;
        self.cells.entry(k).or_default().push(i);
        i
    }
}

/// Split every element of `mesh` into 8 of the same type through the parent's shape functions
/// (C3D20, C3D20R, C3D15, C3D10). Materials and the C3D20R mass rule are kept; node and element
/// sets map to the children (a node set keeps its original nodes), surfaces are dropped.
/// Errors name the first element of another type (linear elements have no curved map to
/// refine through and are not supported).
pub fn subdivide(mesh: &Mesh) -> Result<Mesh, InputError> {
    if let Some(e) = mesh.elements.iter().find(|e| !matches!(e.kind, ElementType::C3D20 | ElementType::C3D20R | ElementType::C3D15 | ElementType::C3D10)) {
        return Err(InputError::Entity(format!(
            "element {} is {}: uniform subdivision is implemented for the quadratic C3D20/C3D20R/C3D15/C3D10 only",
            e.id,
            e.kind.abaqus_name()
        )));
    }
    // Tolerance from the smallest element extent.
    let mut hmin = f64::INFINITY;
    for e in &mesh.elements {
        let (a, b) = (mesh.coords[e.nodes[0]], mesh.coords[e.nodes[1]]);
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        if d > 0.0 {
            hmin = hmin.min(d);
        }
    }
    if !hmin.is_finite() {
        return Err(InputError::Entity("subdivision: every element is degenerate".into()));
    }
    let mut out = Mesh { materials: mesh.materials.clone(), c3d20r_mass: mesh.c3d20r_mass, ..Default::default() };
    let mut merger = NodeMerger { q: 1e-7 * hmin, cells: HashMap::new() };
    let mut next_id = 1u64;
    // The parent nodes first (in order), so node sets keep their indices.
    let used = mesh.used_nodes();
    let mut old_to_new = vec![usize::MAX; mesh.coords.len()];
    for (i, &x) in mesh.coords.iter().enumerate() {
        if used[i] {
            old_to_new[i] = merger.find_or_add(x, &mut out, &mut next_id);
        }
    }
    let mut new_index: Vec<Vec<usize>> = vec![Vec::new(); mesh.elements.len()];
    let mut next_el = 1u64;
    let mut n = vec![0.0; 20];
    let mut dn = vec![[0.0; 3]; 20];
    let mut cache: HashMap<ElementType, Vec<Vec<[f64; 3]>>> = HashMap::new();
    for (ei, e) in mesh.elements.iter().enumerate() {
        let kids = cache.entry(e.kind).or_insert_with(|| {
            let nc = corners(e.kind);
            let ed = edges(e.kind);
            children(e.kind)
                .into_iter()
                .map(|c| {
                    let mut all = c.clone();
                    all.truncate(nc);
                    all.extend(ed.iter().map(|&[a, b]| mid(c[a], c[b])));
                    all
                })
                .collect()
        });
        let x: Vec<[f64; 3]> = e.nodes.iter().map(|&i| mesh.coords[i]).collect();
        let nat = shape::natural_nodes(e.kind);
        for kid in kids.iter() {
            let mut nodes = Vec::with_capacity(kid.len());
            for &p in kid {
                // A parent node keeps its own index (exact, no round-off).
                if let Some(j) = nat.iter().position(|q| (0..3).all(|d| (q[d] - p[d]).abs() < 1e-12)) {
                    nodes.push(old_to_new[e.nodes[j]]);
                    continue;
                }
                shape::eval(e.kind, p, &mut n, &mut dn);
                let mut y = [0.0; 3];
                for (a, xa) in x.iter().enumerate() {
                    for d in 0..3 {
                        y[d] += n[a] * xa[d];
                    }
                }
                nodes.push(merger.find_or_add(y, &mut out, &mut next_id));
            }
            new_index[ei].push(out.elements.len());
            out.elements.push(Element { id: next_el, kind: e.kind, nodes, material: e.material });
            next_el += 1;
        }
    }
    for (name, set) in &mesh.node_sets {
        let mut s: Vec<usize> = set.iter().filter_map(|&i| old_to_new.get(i).copied().filter(|&j| j != usize::MAX)).collect();
        s.sort_unstable();
        s.dedup();
        out.node_sets.insert(name.clone(), s);
    }
    for (name, set) in &mesh.element_sets {
        let mut s: Vec<usize> = set.iter().flat_map(|&i| new_index[i].iter().copied()).collect();
        s.sort_unstable();
        out.element_sets.insert(name.clone(), s);
    }
    Ok(out)
}
