//! Structured revolved lattice: the one meshing engine behind all part generators.
//!
//! A part is a set of active cells on a tensor lattice of corner coordinates
//! (radius `r`, angle `theta` (periodic, full circle), axial `z`). Every cell becomes one
//! C3D20 (or a C3D15 wedge where the cell touches the axis `r = 0`). Nodes live on the
//! quadratic lattice (indices doubled, odd index = mid-side position), so nodes shared by
//! neighbouring cells are merged by construction, never by tolerance. A part-supplied map
//! turns parametric `(r, theta, z)` into Cartesian coordinates; mid-side nodes are mapped from
//! the parametric mid-point, so they lie on arcs (or on whatever curve the map traces).

use crate::mesh::{Element, ElementFace, ElementType, Material, Mesh};
use std::collections::{BTreeSet, HashMap};
use std::f64::consts::TAU;

/// Face of a lattice cell, named by its direction; the value is the Abaqus C3D20 face number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Dir {
    /// z-min face, S1 (nodes 1-2-3-4).
    ZLo = 1,
    /// z-max face, S2 (nodes 5-8-7-6).
    ZHi = 2,
    /// theta-min face, S3 (nodes 1-5-6-2).
    ThLo = 3,
    /// r-max face, S4 (nodes 2-6-7-3).
    ROut = 4,
    /// theta-max face, S5 (nodes 3-7-8-4).
    ThHi = 5,
    /// r-min face, S6 (nodes 4-8-5-1).
    RIn = 6,
}

/// All six directions.
pub(crate) const DIRS: [Dir; 6] = [Dir::ZLo, Dir::ZHi, Dir::ThLo, Dir::ROut, Dir::ThHi, Dir::RIn];

/// C3D20 nodes as quadratic-lattice offsets (dr, dtheta, dz), Abaqus order: corners
/// 1-4 bottom (counter-clockwise seen from +z with r = xi, theta = eta), 5-8 top,
/// 9-12 bottom edges, 13-16 top edges, 17-20 vertical edges.
const HEX20: [(usize, usize, usize); 20] = [
    (0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0),
    (0, 0, 2), (2, 0, 2), (2, 2, 2), (0, 2, 2),
    (1, 0, 0), (2, 1, 0), (1, 2, 0), (0, 1, 0),
    (1, 0, 2), (2, 1, 2), (1, 2, 2), (0, 1, 2),
    (0, 0, 1), (2, 0, 1), (2, 2, 1), (0, 2, 1),
];

/// C3D15 wedge at the axis: node 1 on the axis, 2 = (r1, theta_k), 3 = (r1, theta_k+1);
/// 4-6 on top; 7-9 bottom edges 1-2, 2-3, 3-1; 10-12 top edges; 13-15 vertical edges.
const WEDGE15: [(usize, usize, usize); 15] = [
    (0, 0, 0), (2, 0, 0), (2, 2, 0),
    (0, 0, 2), (2, 0, 2), (2, 2, 2),
    (1, 0, 0), (2, 1, 0), (1, 2, 0),
    (1, 0, 2), (2, 1, 2), (1, 2, 2),
    (0, 0, 1), (2, 0, 1), (2, 2, 1),
];

/// Local (0-based) node indices of C3D20 faces S1..S6.
const HEX20_FACES: [&[usize]; 6] = [
    &[0, 1, 2, 3, 8, 9, 10, 11],
    &[4, 5, 6, 7, 12, 13, 14, 15],
    &[0, 1, 4, 5, 8, 12, 16, 17],
    &[1, 2, 5, 6, 9, 13, 17, 18],
    &[2, 3, 6, 7, 10, 14, 18, 19],
    &[0, 3, 4, 7, 11, 15, 16, 19],
];

/// Local (0-based) node indices of C3D15 faces S1..S5.
const WEDGE15_FACES: [&[usize]; 5] = [
    &[0, 1, 2, 6, 7, 8],
    &[3, 4, 5, 9, 10, 11],
    &[0, 1, 3, 4, 6, 9, 12, 13],
    &[1, 2, 4, 5, 7, 10, 13, 14],
    &[0, 2, 3, 5, 8, 11, 12, 14],
];

/// Local node indices of face `face` (1-based Abaqus number) of an element of kind `kind`.
pub(crate) fn face_local_nodes(kind: ElementType, face: u8) -> &'static [usize] {
    let f = face as usize;
    match kind {
        ElementType::C3D15 if (1..=5).contains(&f) => WEDGE15_FACES[f - 1],
        ElementType::C3D20 | ElementType::C3D20R if (1..=6).contains(&f) => HEX20_FACES[f - 1],
        _ => &[],
    }
}

/// A material section: element set name and material index.
#[derive(Debug, Clone)]
pub(crate) struct Section {
    /// Element set name (upper case).
    pub name: String,
    /// Index into the mesh material list.
    pub material: usize,
}

/// The lattice of corner coordinates and the active cells.
#[derive(Debug, Clone)]
pub(crate) struct Lattice {
    /// Corner radii, increasing; `r[0] == 0` means the first cell ring touches the axis.
    pub r: Vec<f64>,
    /// Corner angles in [theta0, theta0 + 2 pi), increasing; periodic.
    pub theta: Vec<f64>,
    /// Corner axial positions, increasing.
    pub z: Vec<f64>,
    /// Section index per cell, `None` = empty.
    pub cells: Vec<Option<usize>>,
    /// Free tag per cell (pin / clip number etc.), 0 = none.
    pub tags: Vec<u32>,
}

const EPS: f64 = 1e-12;

/// Is angle `a` inside the arc [lo, hi] (taken counter-clockwise, lengths below 2 pi)?
pub(crate) fn angle_in(a: f64, lo: f64, hi: f64) -> bool {
    let d = (a - lo).rem_euclid(TAU);
    let len = (hi - lo).rem_euclid(TAU);
    d <= len + 1e-9 || d >= TAU - 1e-9
}

/// Signed angle difference a - b wrapped to (-pi, pi].
pub(crate) fn wrap_pi(a: f64) -> f64 {
    let d = a.rem_euclid(TAU);
    if d > std::f64::consts::PI { d - TAU } else { d }
}

/// Split intervals between sorted breakpoints into element counts.
/// `count(len)` gives the wanted count of an interval; at least 1 each.
pub(crate) fn subdivide(breaks: &[f64], count: impl Fn(f64, f64) -> usize) -> Vec<f64> {
    let mut out = Vec::new();
    for w in breaks.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = count(a, b).max(1);
        for s in 0..n {
            out.push(a + (b - a) * s as f64 / n as f64);
        }
    }
    if let Some(&last) = breaks.last() {
        out.push(last);
    }
    out
}

/// Sorted unique breakpoints (merging values closer than `tol`).
pub(crate) fn breakpoints(mut v: Vec<f64>, tol: f64) -> Vec<f64> {
    v.retain(|x| x.is_finite());
    v.sort_by(|a, b| a.total_cmp(b));
    let mut out: Vec<f64> = Vec::new();
    for x in v {
        if out.last().is_none_or(|&l| x - l > tol) {
            out.push(x);
        }
    }
    out
}

/// Element count for an interval of length `len` at target size `size`, times `refine`.
/// Clamped so absurd sizes cannot exhaust memory; `Lattice::new` then rejects the lattice.
pub(crate) fn count_for(len: f64, size: f64, refine: usize) -> usize {
    let n = ((len / size) - 1e-9).ceil();
    let n = if n.is_finite() { n.clamp(1.0, 100_000.0) as usize } else { 100_000 };
    n * refine.max(1)
}

/// Largest lattice accepted (cells), far above any sensible part mesh.
const MAX_CELLS: usize = 4_000_000;

impl Lattice {
    /// Empty lattice on the given corner coordinates; refuses oversized lattices.
    pub fn new(r: Vec<f64>, theta: Vec<f64>, z: Vec<f64>) -> Result<Self, String> {
        let n = r.len().saturating_sub(1).saturating_mul(theta.len()).saturating_mul(z.len().saturating_sub(1));
        if n > MAX_CELLS {
            return Err(format!(
                "mesh would have {} x {} x {} cells (limit {MAX_CELLS}): element sizes too small or refinement too high",
                r.len().saturating_sub(1),
                theta.len(),
                z.len().saturating_sub(1)
            ));
        }
        Ok(Lattice { r, theta, z, cells: vec![None; n], tags: vec![0; n] })
    }
    /// Cells in r.
    pub fn nr(&self) -> usize {
        self.r.len().saturating_sub(1)
    }
    /// Cells in theta (= corner angles, periodic).
    pub fn nt(&self) -> usize {
        self.theta.len()
    }
    /// Cells in z.
    pub fn nz(&self) -> usize {
        self.z.len().saturating_sub(1)
    }
    fn idx(&self, i: usize, k: usize, j: usize) -> usize {
        (j * self.nt() + k) * self.nr() + i
    }
    /// Section of cell (i, k, j); k wraps, out-of-range i / j are empty.
    pub fn cell(&self, i: isize, k: isize, j: isize) -> Option<usize> {
        if i < 0 || j < 0 || i as usize >= self.nr() || j as usize >= self.nz() || self.nt() == 0 {
            return None;
        }
        let k = k.rem_euclid(self.nt() as isize) as usize;
        self.cells[self.idx(i as usize, k, j as usize)]
    }
    /// Tag of cell (i, k, j) (in range).
    pub fn tag(&self, i: usize, k: usize, j: usize) -> u32 {
        self.tags[self.idx(i, k, j)]
    }
    /// Angle of corner k with periodic continuation (k may equal nt).
    pub(crate) fn theta_at(&self, k: usize) -> f64 {
        let nt = self.nt();
        self.theta[k % nt] + TAU * (k / nt) as f64
    }
    /// Parametric centre (r, theta, z) of cell (i, k, j).
    pub fn center(&self, i: usize, k: usize, j: usize) -> (f64, f64, f64) {
        (
            0.5 * (self.r[i] + self.r[i + 1]),
            0.5 * (self.theta_at(k) + self.theta_at(k + 1)),
            0.5 * (self.z[j] + self.z[j + 1]),
        )
    }
    /// Quadratic-lattice parametric coordinates of node (I, K, J).
    fn param(&self, ii: usize, kk: usize, jj: usize) -> (f64, f64, f64) {
        let r = if ii % 2 == 0 { self.r[ii / 2] } else { 0.5 * (self.r[ii / 2] + self.r[ii / 2 + 1]) };
        let k = kk / 2;
        let t = if kk % 2 == 0 { self.theta_at(k) } else { 0.5 * (self.theta_at(k) + self.theta_at(k + 1)) };
        let z = if jj % 2 == 0 { self.z[jj / 2] } else { 0.5 * (self.z[jj / 2] + self.z[jj / 2 + 1]) };
        (r, t, z)
    }
    /// Set the section (and tag) of every cell whose centre lies in the box; `arcs` limits the
    /// angular range to a union of [lo, hi] arcs (None = full circle).
    pub fn fill(
        &mut self,
        rr: (f64, f64),
        zz: (f64, f64),
        arcs: Option<&[(f64, f64)]>,
        section: Option<usize>,
        tag: u32,
    ) {
        for j in 0..self.nz() {
            for k in 0..self.nt() {
                for i in 0..self.nr() {
                    let (r, t, z) = self.center(i, k, j);
                    if r < rr.0 || r > rr.1 || z < zz.0 || z > zz.1 {
                        continue;
                    }
                    if let Some(a) = arcs
                        && !a.iter().any(|&(lo, hi)| angle_in(t, lo, hi))
                    {
                        continue;
                    }
                    let id = self.idx(i, k, j);
                    self.cells[id] = section;
                    self.tags[id] = tag;
                }
            }
        }
    }
    fn on_axis(&self) -> bool {
        self.r.first().is_some_and(|&r0| r0.abs() < EPS)
    }
}

/// Parametric-to-Cartesian map (r, theta, z) -> [x, y, z].
pub(crate) type Map<'a> = &'a dyn Fn(f64, f64, f64) -> [f64; 3];

/// A meshed lattice: the mesh plus the cell -> element relation needed to pick faces.
pub(crate) struct Built {
    /// The mesh.
    pub mesh: Mesh,
    /// Lattice it was built from.
    pub lat: Lattice,
    /// Element index per cell.
    pub cell_elem: Vec<Option<usize>>,
}

/// Mesh the active cells of `lat`.
pub(crate) fn build(
    lat: Lattice,
    sections: &[Section],
    materials: Vec<Material>,
    map: Map,
) -> Result<Built, String> {
    if lat.nr() == 0 || lat.nt() < 3 || lat.nz() == 0 {
        return Err("lattice needs at least one radial and axial cell and 3 around".into());
    }
    let axis = lat.on_axis();
    let nt2 = 2 * lat.nt();
    let mut key_to_node: HashMap<(usize, usize, usize), usize> = HashMap::new();
    let mut mesh = Mesh { materials, ..Default::default() };
    let mut cell_elem = vec![None; lat.cells.len()];
    let mut sets: Vec<Vec<usize>> = vec![Vec::new(); sections.len()];
    for j in 0..lat.nz() {
        for k in 0..lat.nt() {
            for i in 0..lat.nr() {
                let Some(sec) = lat.cells[lat.idx(i, k, j)] else { continue };
                let section = sections.get(sec).ok_or("cell refers to a missing section")?;
                let wedge = axis && i == 0;
                let (kind, pattern): (ElementType, &[(usize, usize, usize)]) =
                    if wedge { (ElementType::C3D15, &WEDGE15) } else { (ElementType::C3D20, &HEX20) };
                let mut nodes = Vec::with_capacity(pattern.len());
                for &(di, dk, dj) in pattern {
                    let ii = 2 * i + di;
                    let jj = 2 * j + dj;
                    // Nodes on the axis are one node for all angles.
                    let kk = if axis && ii == 0 { 0 } else { (2 * k + dk) % nt2 };
                    let next = mesh.coords.len();
                    let n = *key_to_node.entry((ii, kk, jj)).or_insert(next);
                    if n == next {
                        let (r, t, z) = lat.param(ii, kk, jj);
                        mesh.coords.push(map(r, t, z));
                        mesh.node_ids.push(next as u64 + 1);
                    }
                    nodes.push(n);
                }
                let e = mesh.elements.len();
                mesh.elements.push(Element { id: e as u64 + 1, kind, nodes, material: section.material });
                cell_elem[lat.idx(i, k, j)] = Some(e);
                sets[sec].push(e);
            }
        }
    }
    for (s, set) in sections.iter().zip(sets) {
        if !set.is_empty() {
            mesh.element_sets.entry(s.name.clone()).or_default().extend(set);
        }
    }
    for v in mesh.element_sets.values_mut() {
        v.sort_unstable();
        v.dedup();
    }
    check_corner_jacobians(&mesh)?;
    Ok(Built { mesh, lat, cell_elem })
}

/// Reject inverted or degenerate elements: corner Jacobians of the linear corner element.
fn check_corner_jacobians(mesh: &Mesh) -> Result<(), String> {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let det = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0])
    };
    // Corner -> (edge neighbours along xi, eta, zeta) as a right-handed triple.
    const HEX: [[usize; 4]; 8] = [
        [0, 1, 3, 4], [1, 2, 0, 5], [2, 3, 1, 6], [3, 0, 2, 7],
        [4, 7, 5, 0], [5, 4, 6, 1], [6, 5, 7, 2], [7, 6, 4, 3],
    ];
    const WEDGE: [[usize; 4]; 6] = [
        [0, 1, 2, 3], [1, 2, 0, 4], [2, 0, 1, 5], [3, 5, 4, 0], [4, 3, 5, 1], [5, 4, 3, 2],
    ];
    for e in &mesh.elements {
        let p = |l: usize| mesh.coords[e.nodes[l]];
        let table: &[[usize; 4]] = if e.kind == ElementType::C3D15 { &WEDGE } else { &HEX };
        let mut scale = 0.0f64;
        for &n in &e.nodes {
            for d in 0..3 {
                scale = scale.max((mesh.coords[n][d] - p(0)[d]).abs());
            }
        }
        for t in table {
            let o = p(t[0]);
            let v = det(sub(p(t[1]), o), sub(p(t[2]), o), sub(p(t[3]), o));
            if v <= 1e-9 * scale.powi(3) {
                return Err(format!("element {} has a non-positive corner Jacobian", e.id));
            }
        }
    }
    Ok(())
}

impl Built {
    /// Exposed faces (no active neighbour across them) accepted by `pred(i, k, j, dir)`.
    pub fn faces(&self, pred: impl Fn(usize, usize, usize, Dir) -> bool) -> Vec<ElementFace> {
        let lat = &self.lat;
        let axis = lat.on_axis();
        let mut out = Vec::new();
        for j in 0..lat.nz() {
            for k in 0..lat.nt() {
                for i in 0..lat.nr() {
                    let Some(e) = self.cell_elem[lat.idx(i, k, j)] else { continue };
                    let wedge = axis && i == 0;
                    for d in DIRS {
                        if wedge && d == Dir::RIn {
                            continue;
                        }
                        let (ii, kk, jj) = (i as isize, k as isize, j as isize);
                        let nb = match d {
                            Dir::ZLo => lat.cell(ii, kk, jj - 1),
                            Dir::ZHi => lat.cell(ii, kk, jj + 1),
                            Dir::ThLo => lat.cell(ii, kk - 1, jj),
                            Dir::ThHi => lat.cell(ii, kk + 1, jj),
                            Dir::ROut => lat.cell(ii + 1, kk, jj),
                            Dir::RIn => lat.cell(ii - 1, kk, jj),
                        };
                        if nb.is_none() && pred(i, k, j, d) {
                            // Wedge faces: S3 = theta-min, S4 = outer, S5 = theta-max.
                            let face = if wedge {
                                match d {
                                    Dir::ThLo => 3,
                                    Dir::ROut => 4,
                                    Dir::ThHi => 5,
                                    other => other as u8,
                                }
                            } else {
                                d as u8
                            };
                            out.push(ElementFace { element: e, face });
                        }
                    }
                }
            }
        }
        out
    }

    /// Nodes of a list of faces, sorted and unique.
    pub fn face_nodes(&self, faces: &[ElementFace]) -> Vec<usize> {
        let mut s = BTreeSet::new();
        for f in faces {
            let e = &self.mesh.elements[f.element];
            for &l in face_local_nodes(e.kind, f.face) {
                s.insert(e.nodes[l]);
            }
        }
        s.into_iter().collect()
    }

    /// Store `faces` as surface `name` and their nodes as node set `name`.
    /// Empty selections are an error: a named set the user relies on must exist.
    pub fn add_surface(&mut self, name: &str, faces: Vec<ElementFace>) -> Result<(), String> {
        if faces.is_empty() {
            return Err(format!("surface '{name}' selects no element faces"));
        }
        let nodes = self.face_nodes(&faces);
        self.mesh.node_sets.insert(name.to_ascii_uppercase(), nodes);
        self.mesh.surfaces.insert(name.to_ascii_uppercase(), faces);
        Ok(())
    }
}
