//! Linear analyses of the assembled system: matrices at a working point, modes at rest with
//! energy shares, complex modes over speed (Campbell) with whirl and MAC tracking, critical
//! speeds, and FRFs between sensors by modal superposition.
//!
//! Spinning parts use the inertial-frame (stationary) description of an axisymmetric body,
//! [`crate::fe::convective`]: gyroscopic `Omega G` from the part's invariants and, with stress
//! stiffening on, `Omega^2 (K_sigma - B)`. Rigid rotors add `-Omega J_p skew(e)` to their
//! rotational DOFs. The linear model is frozen at the reference configuration (all spin angles
//! zero); each body spins about its own axis at the component of its absolute angular velocity
//! along that axis (see docs/SYSTEM_MODEL.md for what this neglects on the tumbling shaft).

use super::model::{BodyRef, SystemModel};
use crate::reduction::coupling::CouplingKind;
use faer::sparse::SparseColMat;
use faer::{Mat, c64};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;
use std::sync::{Arc, OnceLock};

pub use crate::plot::campbell::Whirl;

/// A dense block of a part in system coordinates (shared between the systems assembled from
/// one [`AssemblyCache`]).
#[derive(Debug, Clone)]
pub struct PartBlock {
    /// First DOF.
    pub offset: usize,
    /// Stiffness.
    pub k: Arc<Mat<f64>>,
    /// Mass.
    pub m: Arc<Mat<f64>>,
}

/// Speed-dependent terms of one spinning body.
#[derive(Debug, Clone)]
pub struct SpinTerm {
    /// Body name.
    pub body: String,
    /// Body spin speed per reference speed.
    pub ratio: f64,
    /// First system DOF of the body's block.
    pub offset: usize,
    /// Gyroscopic matrix for unit spin on the block (term +Omega G q').
    pub g: Arc<Mat<f64>>,
    /// Speed stiffening for unit spin squared on the block (term +Omega^2 Kw q), when computed.
    pub kw: Option<Arc<Mat<f64>>>,
}

/// Assembled matrices of the system at the working point.
#[derive(Debug, Clone)]
pub struct LinearSystem {
    /// DOFs.
    pub n: usize,
    /// Stiffness.
    pub k: SparseColMat<usize, f64>,
    /// Mass.
    pub m: SparseColMat<usize, f64>,
    /// Damping (parts and connectors).
    pub c: SparseColMat<usize, f64>,
    /// Spinning bodies.
    pub spin: Vec<SpinTerm>,
    /// Part blocks (for energies).
    pub blocks: Vec<PartBlock>,
    /// Connectors left out.
    pub disabled: Vec<String>,
    /// The template K, M and C were assembled on ([`assemble_cached`]), with the eigen
    /// analysis of its patterns; None for a plain [`assemble`].
    pub template: Option<Arc<AssemblyTemplate>>,
}

/// T X T^T for a part: its 3-vectors (interface translations/rotations, contact nodes) rotate
/// with the part placement `q`; modal coordinates do not.
fn rotate_block(x: Mat<f64>, groups: &[[usize; 3]], q: &Matrix3<f64>) -> Mat<f64> {
    let mut y = x;
    if (q - Matrix3::identity()).abs().max() < 1e-15 {
        return y;
    }
    let n = y.nrows();
    // Rows: column by column (contiguous memory; each entry gets the same arithmetic).
    for j in 0..n {
        for g in groups {
            let v = [y[(g[0], j)], y[(g[1], j)], y[(g[2], j)]];
            for a in 0..3 {
                y[(g[a], j)] = q[(a, 0)] * v[0] + q[(a, 1)] * v[1] + q[(a, 2)] * v[2];
            }
        }
    }
    for g in groups {
        for i in 0..n {
            let v = [y[(i, g[0])], y[(i, g[1])], y[(i, g[2])]];
            for a in 0..3 {
                y[(i, g[a])] = q[(a, 0)] * v[0] + q[(a, 1)] * v[1] + q[(a, 2)] * v[2];
            }
        }
    }
    y
}

/// The 3-vectors of a superelement's coordinates, each once (two `nodes` interfaces may share
/// nodes; rotating a shared node twice would break the part's rigid-body motion).
fn groups_of(se: &crate::reduction::craig_bampton::Superelement) -> Vec<[usize; 3]> {
    let mut g = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for i in &se.interfaces {
        for c in i.dofs.chunks(3) {
            if c.len() == 3 && seen.insert(c[0]) {
                g.push([c[0], c[1], c[2]]);
            }
        }
    }
    g
}

/// Builder of a symmetric system matrix from dense diagonal blocks (parts, contiguous DOF
/// ranges that do not overlap) and scattered entries (connectors, rigid bodies, point
/// masses), straight into compressed columns: no triplet list of the dense blocks, no sort of
/// millions of entries. Exact zeros of the blocks are not stored (as before).
struct BlockAssembler {
    n: usize,
    /// Scattered (col, row, value).
    extra: Vec<(usize, usize, f64)>,
}

impl BlockAssembler {
    fn new(n: usize) -> Self {
        Self { n, extra: Vec::new() }
    }

    fn add(&mut self, i: usize, j: usize, v: f64) {
        self.extra.push((j, i, v));
    }

    /// The scattered entries by column then row (a stable sort: duplicates keep their order
    /// of addition, which is the order they are summed in).
    fn sorted(mut self) -> anyhow::Result<Vec<(usize, usize, f64)>> {
        let n = self.n;
        for &(j, i, _) in &self.extra {
            anyhow::ensure!(i < n && j < n, "system assembly: entry ({i}, {j}) out of range {n}");
        }
        self.extra.sort_by_key(|e| (e.0, e.1));
        Ok(self.extra)
    }
}

/// The structure of one assembled matrix: its pattern (the blocks' nonzeros and the scattered
/// entries' positions), the block values on it, and the position each scattered entry (in
/// sorted order) is added to. The values of a matrix with the same blocks and the same
/// scattered positions are then one copy and one addition per scattered entry, bit for bit
/// the sums of the direct assembly: a position without a block value starts from -0.0, the
/// identity of IEEE addition (-0.0 + x = x for every x, +0.0 included).
#[derive(Debug)]
struct MatrixTemplate {
    sym: faer::sparse::SymbolicSparseColMat<usize>,
    base: Vec<f64>,
    /// (col, row) of the sorted scattered entries.
    keys: Vec<(usize, usize)>,
    /// Value index each sorted scattered entry is added to.
    dst: Vec<usize>,
}

impl MatrixTemplate {
    /// The structure for the dense `blocks` (offset, square block) and the sorted scattered
    /// entries `extra` (see [`BlockAssembler::sorted`]).
    fn build(n: usize, blocks: &[(usize, &Mat<f64>)], extra: &[(usize, usize, f64)]) -> anyhow::Result<Self> {
        let mut blocks = blocks.to_vec();
        blocks.sort_by_key(|b| b.0);
        for w in blocks.windows(2) {
            anyhow::ensure!(w[0].0 + w[0].1.nrows() <= w[1].0, "system assembly: part blocks overlap");
        }
        if let Some(b) = blocks.last() {
            anyhow::ensure!(b.0 + b.1.nrows() <= n && b.1.nrows() == b.1.ncols(), "system assembly: part block out of range");
        }
        // Block of each column.
        let mut col_block = vec![usize::MAX; n];
        for (bi, (off, x)) in blocks.iter().enumerate() {
            for c in 0..x.ncols() {
                col_block[off + c] = bi;
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let nnz_est: usize = blocks.iter().map(|(_, x)| x.nrows() * x.ncols()).sum::<usize>() + extra.len();
        let mut row_idx: Vec<usize> = Vec::with_capacity(nnz_est);
        let mut base: Vec<f64> = Vec::with_capacity(nnz_est);
        let mut dst = vec![0usize; extra.len()];
        col_ptr.push(0);
        let mut e = 0usize;
        for j in 0..n {
            let e_end = {
                let mut k = e;
                while k < extra.len() && extra[k].0 == j {
                    k += 1;
                }
                k
            };
            let start = row_idx.len();
            // A scattered entry: onto the last position of the column when it is the same row
            // (duplicates, and an entry on a block value), else a new position.
            let scatter = |k: usize, row_idx: &mut Vec<usize>, base: &mut Vec<f64>, dst: &mut Vec<usize>| {
                let i = extra[k].1;
                if row_idx.len() > start && row_idx.last() == Some(&i) {
                    dst[k] = row_idx.len() - 1;
                } else {
                    row_idx.push(i);
                    base.push(-0.0);
                    dst[k] = row_idx.len() - 1;
                }
            };
            let bi = col_block[j];
            if bi != usize::MAX {
                let (off, x) = &blocks[bi];
                let col = x.col(j - off);
                // Scattered entries above the block, the block merged with those inside, then below.
                while e < e_end && extra[e].1 < *off {
                    scatter(e, &mut row_idx, &mut base, &mut dst);
                    e += 1;
                }
                for r in 0..x.nrows() {
                    let i = off + r;
                    let v = col[r];
                    if v != 0.0 {
                        row_idx.push(i);
                        base.push(v);
                    }
                    while e < e_end && extra[e].1 == i {
                        scatter(e, &mut row_idx, &mut base, &mut dst);
                        e += 1;
                    }
                }
            }
            while e < e_end {
                scatter(e, &mut row_idx, &mut base, &mut dst);
                e += 1;
            }
            col_ptr.push(row_idx.len());
        }
        let sym = faer::sparse::SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        Ok(Self { sym, base, keys: extra.iter().map(|e| (e.0, e.1)).collect(), dst })
    }

    /// The matrix for scattered entries `extra` (sorted) at the template's positions; None
    /// when their positions differ from the template's.
    fn values(&self, extra: &[(usize, usize, f64)]) -> Option<SparseColMat<usize, f64>> {
        if extra.len() != self.keys.len() || extra.iter().zip(&self.keys).any(|(e, k)| (e.0, e.1) != *k) {
            return None;
        }
        let mut v = self.base.clone();
        for (e, &d) in extra.iter().zip(&self.dst) {
            v[d] += e.2;
        }
        Some(SparseColMat::new(self.sym.clone(), v))
    }

    /// Is `a` stored on this template's pattern?
    fn same_pattern(&self, a: &SparseColMat<usize, f64>) -> bool {
        let s = a.symbolic();
        s.nrows() == self.sym.nrows() && s.col_nnz().is_none() && s.col_ptr() == self.sym.col_ptr() && s.row_idx() == self.sym.row_idx()
    }
}

/// The parts' share of a system assembly, kept by an [`AssemblyCache`]: the parts it was made
/// for (superelements by identity, placement, damping), their rotated blocks and spin
/// matrices, the K, M and C structures, and the eigen analysis of the K and M patterns.
#[derive(Debug)]
pub struct AssemblyTemplate {
    n: usize,
    stress_stiffening: bool,
    /// Per part: superelement, offset, rotation, Rayleigh and modal damping.
    parts: Vec<(Arc<crate::reduction::craig_bampton::Superelement>, usize, Matrix3<f64>, Option<[f64; 2]>, Option<f64>)>,
    blocks: Vec<PartBlock>,
    c_blocks: Vec<(usize, Arc<Mat<f64>>)>,
    /// Per part: rotated gyroscopic and speed-stiffening matrices (when the part spun).
    part_spin: Vec<Option<(Arc<Mat<f64>>, Option<Arc<Mat<f64>>>)>>,
    k: MatrixTemplate,
    m: MatrixTemplate,
    c: MatrixTemplate,
    /// Clique-aware analysis of the K and M patterns (made by the first modal solve).
    analysis: OnceLock<Arc<crate::eigen::factor::Analysis>>,
}

impl AssemblyTemplate {
    /// Are the parts of `model` the template's (the same superelements, placed and damped the
    /// same way)?
    fn fits(&self, model: &SystemModel, stress_stiffening: bool) -> bool {
        self.n == model.ndof
            && self.stress_stiffening == stress_stiffening
            && self.parts.len() == model.parts.len()
            && self.parts.iter().zip(&model.parts).all(|((se, off, rot, ray, md), p)| {
                Arc::ptr_eq(se, &p.se) && *off == p.offset && *rot == p.rot && *ray == p.rayleigh && *md == p.modal_damping
            })
    }

    /// The clique-aware eigen analysis ([`crate::eigen::factor::Analysis::new_clique_aware`])
    /// of `sys`'s K and M when they are on this template's patterns (made once, then shared).
    fn analysis_for(&self, sys: &LinearSystem) -> anyhow::Result<Option<Arc<crate::eigen::factor::Analysis>>> {
        if !(self.k.same_pattern(&sys.k) && self.m.same_pattern(&sys.m)) {
            return Ok(None);
        }
        if let Some(a) = self.analysis.get() {
            return Ok(Some(a.clone()));
        }
        // Two evaluations may both make it the first time: the same deterministic result.
        let a = Arc::new(crate::eigen::factor::Analysis::new_clique_aware(sys.k.as_ref(), sys.m.as_ref())?);
        let _ = self.analysis.set(a.clone());
        Ok(Some(self.analysis.get().cloned().unwrap_or(a)))
    }
}

/// Reuse of the parts' share between assemblies of models that differ in connectors, rigid
/// bodies or point masses only (a system update: each evaluation rebuilds the model with the
/// parts of the nominal model): the first [`assemble_cached`] keeps its template, later ones
/// whose parts are the same superelements ([`std::sync::Arc::ptr_eq`]) at the same placement
/// copy the block values and add the scattered entries, and their modal solve reuses the
/// symbolic analysis. Results are bit-identical to [`assemble`]'s. Thread-safe (shared by
/// the parallel finite-difference evaluations).
#[derive(Debug, Default)]
pub struct AssemblyCache {
    template: OnceLock<Arc<AssemblyTemplate>>,
}

impl AssemblyCache {
    /// An empty cache (the first assembly fills it).
    pub fn new() -> Self {
        Self::default()
    }
}

/// Rotated blocks of part `pi`: K, M, C and, when it spins, the gyroscopic and speed
/// stiffening matrices.
#[allow(clippy::type_complexity)]
fn part_matrices(model: &SystemModel, pi: usize, stress_stiffening: bool) -> anyhow::Result<(PartBlock, Mat<f64>, Option<(Arc<Mat<f64>>, Option<Arc<Mat<f64>>>)>)> {
    let p = &model.parts[pi];
    let groups = groups_of(&p.se);
    let k = rotate_block(p.se.k.to_faer(), &groups, &p.rot);
    let m = rotate_block(p.se.m.to_faer(), &groups, &p.rot);
    let nr = k.nrows();
    let mut c = Mat::<f64>::zeros(nr, nr);
    if let Some([a, b]) = p.rayleigh {
        c = &m * faer::Scale(a) + &k * faer::Scale(b);
    }
    if let Some(z) = p.modal_damping {
        // Modal coordinates: DOFs not in any interface.
        let mut is_b = vec![false; nr];
        for i in &p.se.interfaces {
            for &d in &i.dofs {
                is_b[d] = true;
            }
        }
        for j in 0..nr {
            if !is_b[j] {
                let (kj, mj) = (p.se.k.get(j, j), p.se.m.get(j, j));
                if kj > 0.0 && mj > 0.0 {
                    c[(j, j)] += 2.0 * z * (kj * mj).sqrt();
                }
            }
        }
    }
    let mut spin = None;
    if model.body_omega(BodyRef::Part(pi)).norm() > 0.0 {
        if let Some(rot) = &p.se.rotating {
            let g = rotate_block(rot.gyro_inertial.to_faer(), &groups, &p.rot);
            let kw = if stress_stiffening {
                match rot.stress_stiffening(rot.spin_axis) {
                    Some(ks) => {
                        let kw = &ks - rot.convective.to_faer();
                        Some(Arc::new(rotate_block(kw, &groups, &p.rot)))
                    }
                    None => {
                        eprintln!("warning: part '{}' has no stress stiffening (no frame interface in its recipe); spin stiffening left out", p.name);
                        None
                    }
                }
            } else {
                None
            };
            spin = Some((Arc::new(g), kw));
        } else {
            anyhow::bail!("part '{}' spins but its superelement has no rotating-body terms", p.name);
        }
    }
    Ok((PartBlock { offset: p.offset, k: Arc::new(k), m: Arc::new(m) }, c, spin))
}

/// Assemble the system matrices. Connectors named in `disable` are left out (e.g. the hand).
pub fn assemble(model: &SystemModel, stress_stiffening: bool, disable: &[String]) -> anyhow::Result<LinearSystem> {
    assemble_with(model, stress_stiffening, disable, None)
}

/// [`assemble`] through an [`AssemblyCache`]: the parts' blocks are made once and reused while
/// the model's parts are the cached ones (the same result, bit for bit).
pub fn assemble_cached(model: &SystemModel, stress_stiffening: bool, disable: &[String], cache: &AssemblyCache) -> anyhow::Result<LinearSystem> {
    assemble_with(model, stress_stiffening, disable, Some(cache))
}

fn assemble_with(model: &SystemModel, stress_stiffening: bool, disable: &[String], cache: Option<&AssemblyCache>) -> anyhow::Result<LinearSystem> {
    for d in disable {
        if !model.connectors.iter().any(|c| &c.name == d) {
            anyhow::bail!("connector '{d}' (to disable) is not a connector of the model");
        }
    }
    // Connectors of other variants are left out like disabled ones.
    let mut disable: Vec<String> = disable.to_vec();
    disable.extend(model.connectors.iter().filter(|c| !c.in_variant(&model.variant)).map(|c| c.name.clone()));
    let disable = &disable[..];
    let n = model.ndof;
    let tmpl = cache.and_then(|c| c.template.get()).filter(|t| t.fits(model, stress_stiffening)).cloned();
    let mut tk = BlockAssembler::new(n);
    let mut tm = BlockAssembler::new(n);
    let mut tc = BlockAssembler::new(n);
    let mut c_blocks: Vec<(usize, Arc<Mat<f64>>)> = Vec::new();
    let mut blocks = Vec::new();
    let mut part_spin = Vec::new();
    let mut spin = Vec::new();
    let ref_ratio = model.reference_ratio();
    for (pi, p) in model.parts.iter().enumerate() {
        let omega = model.body_omega(BodyRef::Part(pi));
        let cached = tmpl.as_ref().filter(|t| (omega.norm() > 0.0) == t.part_spin[pi].is_some());
        let (b, c, s) = match cached {
            Some(t) => (t.blocks[pi].clone(), t.c_blocks[pi].1.clone(), t.part_spin[pi].clone()),
            None => {
                let (b, c, s) = part_matrices(model, pi, stress_stiffening)?;
                (b, Arc::new(c), s)
            }
        };
        if let (Some((g, kw)), Some(rot)) = (&s, &p.se.rotating) {
            let e = p.rot * Vector3::from(rot.spin_axis);
            let ratio = if ref_ratio != 0.0 { omega.dot(&e) / ref_ratio } else { 0.0 };
            spin.push(SpinTerm { body: p.name.clone(), ratio, offset: p.offset, g: g.clone(), kw: kw.clone() });
        }
        c_blocks.push((p.offset, c));
        blocks.push(b);
        part_spin.push(s);
    }
    for (ri, r) in model.rigid.iter().enumerate() {
        let o = r.offset;
        for d in 0..3 {
            tm.add(o + d, o + d, r.mass);
        }
        for a in 0..3 {
            for b in 0..3 {
                tm.add(o + 3 + a, o + 3 + b, r.inertia[(a, b)]);
            }
        }
        let omega = model.body_omega(BodyRef::Rigid(ri));
        if omega.norm() > 0.0 {
            // Axisymmetric rotor about its own spin axis: -Omega Jp skew(e).
            let e = omega.normalize();
            let jp = e.dot(&(r.inertia * e));
            let ratio = if ref_ratio != 0.0 { omega.dot(&e) / ref_ratio } else { 0.0 };
            let sk = super::model::skew(&e);
            let g = Mat::<f64>::from_fn(6, 6, |i, j| if i >= 3 && j >= 3 { -jp * sk[(i - 3, j - 3)] } else { 0.0 });
            spin.push(SpinTerm { body: r.name.clone(), ratio, offset: o, g: Arc::new(g), kw: None });
        }
    }
    for pm in &model.point_masses {
        if let Some(d) = pm.attach.dofs {
            // u(at) = u - r x theta: E = [I, -skew(r)]
            let r = pm.at - pm.attach.node;
            let sk = -super::model::skew(&r);
            let e = |i: usize, j: usize| -> f64 {
                if j < 3 { if i == j { 1.0 } else { 0.0 } } else { sk[(i, j - 3)] }
            };
            for a in 0..6 {
                for b in 0..6 {
                    let v: f64 = (0..3).map(|i| e(i, a) * e(i, b)).sum::<f64>() * pm.mass;
                    if v != 0.0 {
                        tm.add(d[a], d[b], v);
                    }
                }
            }
        }
    }
    for c in &model.connectors {
        if disable.contains(&c.name) {
            continue;
        }
        // Column by column (contiguous memory: a contact connector has thousands of DOFs)
        // when the connector's DOFs are distinct: each position is then added to once per
        // connector, so the order within it changes no sum (the sort is stable and keeps the
        // connectors' order); else row by row, as the entries were always added.
        let mut sorted_dofs = c.dofs.clone();
        sorted_dofs.sort_unstable();
        if sorted_dofs.windows(2).all(|w| w[0] != w[1]) {
            for (b, &db) in c.dofs.iter().enumerate() {
                let (kc, cc) = (c.k.col(b), c.c.col(b));
                for (a, &da) in c.dofs.iter().enumerate() {
                    if kc[a] != 0.0 {
                        tk.add(da, db, kc[a]);
                    }
                    if cc[a] != 0.0 {
                        tc.add(da, db, cc[a]);
                    }
                }
            }
        } else {
            for (a, &da) in c.dofs.iter().enumerate() {
                for (b, &db) in c.dofs.iter().enumerate() {
                    if c.k[(a, b)] != 0.0 {
                        tk.add(da, db, c.k[(a, b)]);
                    }
                    if c.c[(a, b)] != 0.0 {
                        tc.add(da, db, c.c[(a, b)]);
                    }
                }
            }
        }
    }
    let (ek, em, ec) = (tk.sorted()?, tm.sorted()?, tc.sorted()?);
    let disabled = disable.to_vec();
    // The template's structures, when the scattered entries sit where they did.
    if let Some(t) = &tmpl {
        if let (Some(k), Some(m), Some(c)) = (t.k.values(&ek), t.m.values(&em), t.c.values(&ec)) {
            return Ok(LinearSystem { n, k, m, c, spin, blocks, disabled, template: Some(t.clone()) });
        }
        if std::env::var_os("ROTORCMS_VERBOSE").is_some() {
            let diff = |t: &MatrixTemplate, e: &[(usize, usize, f64)]| {
                if t.keys.len() != e.len() { format!("{} entries, template {}", e.len(), t.keys.len()) } else { t.keys.iter().zip(e).position(|(k, e)| *k != (e.0, e.1)).map_or("same".into(), |i| format!("entry {i}: {:?} vs {:?}", t.keys[i], (e[i].0, e[i].1))) }
            };
            eprintln!("assembly: scattered entries moved (K {}, M {}, C {}): full assembly", diff(&t.k, &ek), diff(&t.m, &em), diff(&t.c, &ec));
        }
    }
    let kb: Vec<(usize, &Mat<f64>)> = blocks.iter().map(|b: &PartBlock| (b.offset, &*b.k)).collect();
    let mb: Vec<(usize, &Mat<f64>)> = blocks.iter().map(|b: &PartBlock| (b.offset, &*b.m)).collect();
    let cb: Vec<(usize, &Mat<f64>)> = c_blocks.iter().map(|(o, c)| (*o, &**c)).collect();
    let (kt, mt, ct) = (MatrixTemplate::build(n, &kb, &ek)?, MatrixTemplate::build(n, &mb, &em)?, MatrixTemplate::build(n, &cb, &ec)?);
    drop((kb, mb, cb));
    let missing = || anyhow::anyhow!("system assembly: scattered entries differ from their own structure");
    let (k, m, c) = (kt.values(&ek).ok_or_else(missing)?, mt.values(&em).ok_or_else(missing)?, ct.values(&ec).ok_or_else(missing)?);
    let mut template = None;
    if let Some(cache) = cache {
        if cache.template.get().is_none() {
            let parts = model.parts.iter().map(|p| (p.se.clone(), p.offset, p.rot, p.rayleigh, p.modal_damping)).collect();
            let t = Arc::new(AssemblyTemplate { n, stress_stiffening, parts, blocks: blocks.clone(), c_blocks, part_spin, k: kt, m: mt, c: ct, analysis: OnceLock::new() });
            let _ = cache.template.set(t);
        }
        template = cache.template.get().filter(|t| t.fits(model, stress_stiffening) && t.k.same_pattern(&k)).cloned();
    }
    Ok(LinearSystem { n, k, m, c, spin, blocks, disabled, template })
}

/// Modes at rest (undamped, speed zero) and the system projected on them.
#[derive(Debug, Clone)]
pub struct ModalBasis {
    /// Undamped frequencies at rest (Hz).
    pub frequencies_hz: Vec<f64>,
    /// Mode shapes (n x m), mass-normalized.
    pub phi: Mat<f64>,
    /// Projected stiffness (diagonal omega^2 up to round-off).
    pub k: Mat<f64>,
    /// Projected damping.
    pub c: Mat<f64>,
    /// Projected gyroscopic matrices with their speed ratios.
    pub g: Vec<(f64, Mat<f64>)>,
    /// Projected speed stiffening with their speed ratios.
    pub kw: Vec<(f64, Mat<f64>)>,
    /// True when every mode of the system is in the basis (dense solve).
    pub complete: bool,
}

fn project(a: &SparseColMat<usize, f64>, phi: &Mat<f64>) -> Mat<f64> {
    let ap = a * phi;
    phi.transpose() * ap
}


/// Modes at rest: all of them (dense) when the system has at most `full_limit` DOFs, else the
/// `n_modes` lowest by shift-invert Lanczos; then the projection of every matrix on them.
pub fn modal_basis(sys: &LinearSystem, n_modes: usize, full_limit: usize) -> anyhow::Result<ModalBasis> {
    let n = sys.n;
    anyhow::ensure!(n > 0, "the system has no degrees of freedom");
    let (freqs, phi, complete, k) = if n <= full_limit {
        let (lam, x) = crate::eigen::dense::dense_generalized(sys.k.to_dense().as_ref(), sys.m.to_dense().as_ref())?;
        let m = n_modes.max(1).min(n);
        let f: Vec<f64> = lam.iter().take(m).map(|&l| crate::eigen::lanczos::lambda_to_hz(l)).collect();
        // Mass-normalize (the dense solver returns M-orthonormal vectors; make sure).
        let mut phi = x.subcols(0, m).to_owned();
        let mp = sys.m.as_ref() * &phi;
        for j in 0..phi.ncols() {
            let s: f64 = (0..n).map(|i| phi[(i, j)] * mp[(i, j)]).sum::<f64>();
            if s > 0.0 {
                let f = 1.0 / s.sqrt();
                for i in 0..n {
                    phi[(i, j)] *= f;
                }
            }
        }
        let k = project(&sys.k, &phi);
        (f, phi, m == n, k)
    } else {
        // An assembly of superelements: K - sigma M is a union of dense part blocks (the
        // clique-aware ordering), stiff connectors and tied contact (the start block
        // (K - sigma M)^-1 M r), and the spectrum of the inverse decays fast, so blocks of 16
        // and a basis of up to 400 columns converge without a restart (measured fastest of
        // block 10, 12, 16, 20 on the default machine, 3350 DOFs, 30 modes).
        let opts = crate::eigen::lanczos::EigenOptions {
            n_modes: n_modes.max(1).min(n),
            sturm_check: false,
            tol: 1e-8,
            verbose: std::env::var_os("ROTORCMS_VERBOSE").is_some(),
            residuals: false,
            reuse_analysis: true,
            clique_order: true,
            start_inverse: true,
            block_size: 16,
            max_basis: 400,
            ..Default::default()
        };
        // Systems assembled on one template share the analysis of its patterns (the same as
        // the pattern-keyed cache gives, without hashing the patterns every time).
        let sol = match sys.template.as_ref().map(|t| t.analysis_for(sys)).transpose()?.flatten() {
            Some(a) => crate::eigen::lanczos::solve_generalized_analysed(&sys.k, &sys.m, &opts, &a)?,
            None => crate::eigen::lanczos::solve_generalized(&sys.k, &sys.m, &opts)?,
        };
        // Lanczos returns M-orthonormal Ritz vectors of residual <= tol: the projected
        // stiffness is diag(lambda) to that accuracy, no n x nnz product needed.
        let m = sol.vectors.ncols();
        let k = Mat::from_fn(m, m, |i, j| if i == j { sol.eigenvalues[i] } else { 0.0 });
        (sol.frequencies_hz.clone(), sol.vectors, false, k)
    };
    let c = project(&sys.c, &phi);
    let pb = |off: usize, x: &Mat<f64>| {
        let p = phi.subrows(off, x.nrows());
        p.transpose() * (x * p)
    };
    let g = sys.spin.iter().map(|s| (s.ratio, pb(s.offset, &s.g))).collect();
    let kw = sys.spin.iter().filter_map(|s| s.kw.as_ref().map(|k| (s.ratio, pb(s.offset, k)))).collect();
    Ok(ModalBasis { frequencies_hz: freqs, phi, k, c, g, kw, complete })
}

/// A reading over system DOFs (`(dof, coefficient)` pairs) expressed on the modal basis:
/// `row . phi_j` for every mode j.
pub fn row_on_basis(phi: &Mat<f64>, row: &[(usize, f64)]) -> Vec<f64> {
    (0..phi.ncols()).map(|j| row.iter().map(|&(d, c)| c * phi[(d, j)]).sum()).collect()
}

/// The damped mode at speed zero nearest to `f_hz` (above 1 Hz): (frequency, damping ratio).
pub fn damped_mode_near(basis: &ModalBasis, f_hz: f64) -> anyhow::Result<Option<(f64, f64)>> {
    Ok(nearest_damped(&modes_at_speed(basis, 0.0)?, f_hz, 1.0))
}

/// Among `modes` above `f_min` Hz, the one nearest to `f_hz`: (frequency, damping ratio).
fn nearest_damped(modes: &[crate::complex_modes::ComplexMode], f_hz: f64, f_min: f64) -> Option<(f64, f64)> {
    modes
        .iter()
        .filter(|m| m.frequency_hz > f_min)
        .min_by(|a, b| (a.frequency_hz - f_hz).abs().total_cmp(&(b.frequency_hz - f_hz).abs()))
        .map(|m| (m.frequency_hz, m.damping_ratio))
}

/// One mode at rest with its energy distribution.
#[derive(Debug, Clone, Serialize)]
pub struct RestMode {
    /// 1-based index.
    pub index: usize,
    /// Undamped frequency (Hz).
    pub frequency_hz: f64,
    /// Damping ratio of the damped mode nearest to it.
    pub damping_ratio: f64,
    /// "lateral", "axial", "torsional" or "rigid".
    #[serde(rename = "type")]
    pub kind: String,
    /// Words: what moves against what.
    pub description: String,
    /// Strain energy shares of parts and connectors (sum 1), largest first.
    pub strain_energy: Vec<(String, f64)>,
    /// Kinetic energy shares of bodies (sum 1), largest first.
    pub kinetic_energy: Vec<(String, f64)>,
}

fn quad_block(x: &Mat<f64>, v: &[f64]) -> f64 {
    let n = v.len();
    let mut s = 0.0;
    for j in 0..n {
        if v[j] == 0.0 {
            continue;
        }
        let mut t = 0.0;
        for i in 0..n {
            t += x[(i, j)] * v[i];
        }
        s += t * v[j];
    }
    s
}

/// Displacement of every node of part `p` in system axes, for system vector `q`.
pub fn part_displacements(model: &SystemModel, p: usize, q: &[f64]) -> anyhow::Result<Vec<Vector3<f64>>> {
    let part = &model.parts[p];
    let nr = part.se.k.nrows;
    // System DOFs -> part coordinates (inverse rotation of the 3-groups).
    let mut ql: Vec<f64> = q[part.offset..part.offset + nr].to_vec();
    let rt = part.rot.transpose();
    for g in groups_of(&part.se) {
        let v = Vector3::new(ql[g[0]], ql[g[1]], ql[g[2]]);
        let w = rt * v;
        for a in 0..3 {
            ql[g[a]] = w[a];
        }
    }
    let rec = part.se.recovery.get()?;
    let nn = part.mesh.node_count();
    let mut out = vec![Vector3::zeros(); nn];
    for (j, &qj) in ql.iter().enumerate() {
        if qj == 0.0 {
            continue;
        }
        let col = rec.col(j);
        for i in 0..nn {
            out[i] += Vector3::new(col[3 * i], col[3 * i + 1], col[3 * i + 2]) * qj;
        }
    }
    Ok(out.into_iter().map(|u| part.rot * u).collect())
}

/// Element mass shared evenly by its nodes: weights for classifying nodal motion.
fn lumped_node_mass(mesh: &crate::mesh::Mesh) -> Vec<f64> {
    let mut w = vec![0.0; mesh.node_count()];
    for e in &mesh.elements {
        let x: Vec<[f64; 3]> = e.nodes.iter().map(|&n| mesh.coords[n]).collect();
        let v = crate::fe::element::element_volume(e.kind, &x).unwrap_or(0.0);
        let m = v * mesh.materials.get(e.material).map(|m| m.density).unwrap_or(0.0) / e.nodes.len() as f64;
        for &n in &e.nodes {
            w[n] += m;
        }
    }
    w
}

/// Classify and describe the modes at rest.
pub fn rest_modes(model: &SystemModel, sys: &LinearSystem, basis: &ModalBasis) -> anyhow::Result<Vec<RestMode>> {
    let fref = &model.frames[model.reference];
    let e = fref.spin_axis.unwrap_or_else(Vector3::z);
    let p0 = fref.origin;
    // Damping ratios of the damped modes at rest, matched by frequency.
    let cm = modes_at_speed(basis, 0.0)?;
    let weights: Vec<Vec<f64>> = model.parts.iter().map(|p| lumped_node_mass(&p.mesh)).collect();
    use rayon::prelude::*;
    let out: anyhow::Result<Vec<RestMode>> = basis.frequencies_hz.par_iter().enumerate().map(|(j, &f)| {
        let v: Vec<f64> = (0..sys.n).map(|i| basis.phi[(i, j)]).collect();
        let mut strain = Vec::new();
        let mut kinetic = Vec::new();
        for (p, b) in model.parts.iter().zip(&sys.blocks) {
            let vb = &v[b.offset..b.offset + b.k.nrows()];
            strain.push((p.name.clone(), quad_block(&b.k, vb).max(0.0)));
            kinetic.push((p.name.clone(), quad_block(&b.m, vb).max(0.0)));
        }
        for r in &model.rigid {
            let o = r.offset;
            let u = Vector3::new(v[o], v[o + 1], v[o + 2]);
            let t = Vector3::new(v[o + 3], v[o + 4], v[o + 5]);
            kinetic.push((r.name.clone(), r.mass * u.norm_squared() + t.dot(&(r.inertia * t))));
        }
        for c in &model.connectors {
            if sys.disabled.contains(&c.name) {
                continue;
            }
            let vl: Vec<f64> = c.dofs.iter().map(|&d| v[d]).collect();
            strain.push((c.name.clone(), quad_block(&c.k, &vl).max(0.0)));
        }
        let norm = |x: &mut Vec<(String, f64)>| {
            let s: f64 = x.iter().map(|p| p.1).sum();
            if s > 0.0 {
                x.iter_mut().for_each(|p| p.1 /= s);
            }
            x.sort_by(|a, b| b.1.total_cmp(&a.1));
            x.retain(|p| p.1 >= 0.005);
        };
        norm(&mut strain);
        norm(&mut kinetic);
        // Motion type from the nodal motion of every part and rigid body.
        let (mut ax, mut lat, mut circ) = (0.0, 0.0, 0.0);
        for (pi, p) in model.parts.iter().enumerate() {
            let u = part_displacements(model, pi, &v)?;
            let w = &weights[pi];
            for (k, uk) in u.iter().enumerate() {
                let x = p.to_system(p.mesh.coords[k]) - p0;
                let r = x - e * e.dot(&x);
                let ua = e.dot(uk);
                let up = uk - e * ua;
                ax += w[k] * ua * ua;
                lat += w[k] * up.norm_squared();
                if r.norm() > 1e-9 {
                    let t = e.cross(&r.normalize());
                    circ += w[k] * t.dot(&up).powi(2);
                }
            }
        }
        for r in &model.rigid {
            let o = r.offset;
            let u = Vector3::new(v[o], v[o + 1], v[o + 2]);
            let ua = e.dot(&u);
            ax += r.mass * ua * ua;
            let up = u - e * ua;
            lat += r.mass * up.norm_squared();
            let x = r.centre - p0;
            let rr = x - e * e.dot(&x);
            if rr.norm() > 1e-9 {
                circ += r.mass * e.cross(&rr.normalize()).dot(&up).powi(2);
            }
        }
        let rigid = f.abs() < 1e-3 * basis.frequencies_hz.iter().cloned().fold(1.0, f64::max).max(1.0) && f.abs() < 1.0;
        let kind = if rigid {
            "rigid"
        } else if ax > lat {
            "axial"
        } else if lat > 0.0 && circ / lat > 0.8 {
            "torsional"
        } else {
            "lateral"
        };
        let top = |x: &Vec<(String, f64)>, n: usize| -> String {
            x.iter().take(n).map(|(s, v)| format!("{s} {:.0} %", 100.0 * v)).collect::<Vec<_>>().join(", ")
        };
        let description = if rigid {
            format!("rigid-body motion: {}", top(&kinetic, 3))
        } else {
            format!("{kind}: moving {}; deforming {}", top(&kinetic, 3), top(&strain, 3))
        };
        let zeta = nearest_damped(&cm, f, 0.0).map(|m| m.1).unwrap_or(0.0);
        let zeta = if rigid { 0.0 } else { zeta };
        Ok(RestMode { index: j + 1, frequency_hz: f, damping_ratio: zeta, kind: kind.into(), description, strain_energy: strain, kinetic_energy: kinetic })
    }).collect();
    out
}

/// A Campbell diagram.
#[derive(Debug, Clone, Serialize)]
pub struct Campbell {
    /// Reference rotor.
    pub reference: String,
    /// Reference speeds (rpm).
    pub speeds_rpm: Vec<f64>,
    /// Tracked branches.
    pub modes: Vec<CampbellMode>,
    /// Crossings of order lines with branches.
    pub critical_speeds: Vec<CriticalSpeed>,
    /// Orders: label and Hz per reference rpm.
    pub orders: Vec<(String, f64)>,
    /// Operating range of the reference rotor (rpm).
    pub speed_range_rpm: [f64; 2],
}

/// One tracked branch.
#[derive(Debug, Clone, Serialize)]
pub struct CampbellMode {
    /// Damped frequency per speed (Hz).
    pub frequencies_hz: Vec<f64>,
    /// Whirl per speed.
    pub whirl: Vec<Whirl>,
    /// Damping ratio per speed.
    pub damping_ratio: Vec<f64>,
    /// MAC of the tracking step into each speed (1 at the first).
    pub tracking_mac: Vec<f64>,
}

/// A crossing.
#[derive(Debug, Clone, Serialize)]
pub struct CriticalSpeed {
    /// Order label.
    pub order: String,
    /// Reference speed (rpm).
    pub rpm: f64,
    /// Branch index (0-based).
    pub mode: usize,
    /// Frequency at the crossing (Hz).
    pub frequency_hz: f64,
    /// Whirl of the branch there.
    pub whirl: Whirl,
    /// Inside the operating range.
    pub in_speed_range: bool,
}

/// Rows measuring the orbit at the whirl reference points: (row along p1, along p2, along the
/// spin axis e), p1 x p2 = e, for the translations of 6-DOF nodes and, scaled by a length of
/// 0.1 m, for their rotations (the orbit of the spin axis' tip, so conical motion counts).
fn whirl_rows(model: &SystemModel) -> Vec<[Vec<(usize, f64)>; 3]> {
    let mut out = Vec::new();
    let filter = model.spec.analysis.whirl_reference.clone();
    let mut add = |body: BodyRef, dofs: [usize; 6], name: String| {
        if let Some(f) = &filter {
            if !name.eq_ignore_ascii_case(f) && !name.split('.').next().map(|b| b.eq_ignore_ascii_case(f)).unwrap_or(false) {
                return;
            }
        }
        let w = model.body_omega(body);
        if w.norm() == 0.0 {
            return;
        }
        let e = w.normalize();
        let fr = super::model::frame_from_axis(e, None);
        let (p1, p2) = (fr.column(0).into_owned(), fr.column(1).into_owned());
        out.push([(0..3).map(|i| (dofs[i], p1[i])).collect(), (0..3).map(|i| (dofs[i], p2[i])).collect(), (0..3).map(|i| (dofs[i], e[i])).collect()]);
        // Tilt: the axis tip moves by theta x (L e): along p1 L theta.p2, along p2 -L theta.p1.
        const L: f64 = 0.1;
        out.push([
            (0..3).map(|i| (dofs[3 + i], L * p2[i])).collect(),
            (0..3).map(|i| (dofs[3 + i], -L * p1[i])).collect(),
            (0..3).map(|i| (dofs[3 + i], L * e[i])).collect(),
        ]);
    };
    for (pi, p) in model.parts.iter().enumerate() {
        for i in &p.se.interfaces {
            if i.kind != CouplingKind::Nodes {
                let o = p.offset;
                let d = &i.dofs;
                add(BodyRef::Part(pi), [o + d[0], o + d[1], o + d[2], o + d[3], o + d[4], o + d[5]], format!("{}.{}", p.name, i.name));
            }
        }
    }
    for (ri, r) in model.rigid.iter().enumerate() {
        let o = r.offset;
        add(BodyRef::Rigid(ri), [o, o + 1, o + 2, o + 3, o + 4, o + 5], r.name.clone());
    }
    out
}

/// Projected damping-plus-gyroscopic and stiffness matrices at reference speed `omega_ref`
/// (rad/s): `C + sum Omega_b G_b` and `K + sum Omega_b^2 Kw_b`.
pub fn speed_matrices(basis: &ModalBasis, omega_ref: f64) -> (Mat<f64>, Mat<f64>) {
    let mut c = basis.c.clone();
    for (r, g) in &basis.g {
        c += g * faer::Scale(r * omega_ref);
    }
    let mut k = basis.k.clone();
    for (r, kw) in &basis.kw {
        k += kw * faer::Scale((r * omega_ref).powi(2));
    }
    (c, k)
}

/// Damped complex modes of the projected system at reference speed `omega_ref` (rad/s).
pub fn modes_at_speed(basis: &ModalBasis, omega_ref: f64) -> anyhow::Result<Vec<crate::complex_modes::ComplexMode>> {
    let m = basis.k.nrows();
    let (c, k) = speed_matrices(basis, omega_ref);
    let eye = Mat::<f64>::identity(m, m);
    crate::complex_modes::complex_modes(eye.as_ref(), c.as_ref(), k.as_ref())
}


/// The Campbell diagram at `speeds_rpm` of the reference rotor `reference` (a spinning frame;
/// default the model's), branches up to `f_max_hz`.
pub fn campbell(model: &SystemModel, basis: &ModalBasis, speeds_rpm: &[f64], reference: Option<&str>, f_max_hz: f64) -> anyhow::Result<Campbell> {
    anyhow::ensure!(!speeds_rpm.is_empty(), "campbell: no speeds");
    let refi = match reference {
        None => model.reference,
        Some(r) => {
            let i = model.frames.iter().position(|f| f.name == r).ok_or_else(|| anyhow::anyhow!("--reference '{r}' is not a frame of the model"))?;
            anyhow::ensure!(model.frames[i].spin_axis.is_some() && model.rotor_speed(i, 1.0) != 0.0, "--reference '{r}' does not spin");
            i
        }
    };
    // Speed of the model's reference per unit speed of the chosen reference.
    let per = 1.0 / model.rotor_speed(refi, 1.0);
    let rows = whirl_rows(model);
    let wphi: Vec<[Vec<f64>; 3]> = rows
        .iter()
        .map(|r| [row_on_basis(&basis.phi, &r[0]), row_on_basis(&basis.phi, &r[1]), row_on_basis(&basis.phi, &r[2])])
        .collect();
    let whirl_of = |z: &[c64]| -> Whirl {
        let (mut s, mut tot, mut ax) = (0.0, 0.0, 0.0);
        for [a, b, e] in &wphi {
            let x: c64 = a.iter().zip(z).map(|(p, q)| q * p).sum();
            let y: c64 = b.iter().zip(z).map(|(p, q)| q * p).sum();
            let w: c64 = e.iter().zip(z).map(|(p, q)| q * p).sum();
            s += -2.0 * (x.conj() * y).im;
            tot += x.norm_sqr() + y.norm_sqr();
            ax += w.norm_sqr();
        }
        // No orbit: nothing lateral, or mostly axial/torsional motion at the reference points.
        if tot <= 1e-12 * (tot + ax).max(1e-300) || tot < 0.25 * ax || tot <= 0.0 {
            return Whirl::Mixed;
        }
        let w = s / tot;
        if w > 0.2 {
            Whirl::Forward
        } else if w < -0.2 {
            Whirl::Backward
        } else {
            Whirl::Mixed
        }
    };
    // Rigid-body pairs (lambda ~ 0, a Jordan block the dense solver splits into tiny
    // complex pairs) are not branches.
    let fmin = (1e-4 * f_max_hz).max(1e-3);
    let mut branches: Vec<CampbellMode> = Vec::new();
    let mut last: Vec<Vec<c64>> = Vec::new();
    for (si, &rpm) in speeds_rpm.iter().enumerate() {
        anyhow::ensure!(rpm.is_finite(), "campbell: speed {rpm} rpm is not finite");
        let omega = rpm * std::f64::consts::TAU / 60.0 * per;
        let modes: Vec<_> = modes_at_speed(basis, omega)?.into_iter().filter(|m| m.frequency_hz > fmin).collect();
        if si == 0 {
            for m in modes.iter().filter(|m| m.frequency_hz <= f_max_hz) {
                branches.push(CampbellMode { frequencies_hz: vec![m.frequency_hz], whirl: vec![whirl_of(&m.shape)], damping_ratio: vec![m.damping_ratio], tracking_mac: vec![1.0] });
                last.push(m.shape.clone());
            }
            continue;
        }
        // Greedy assignment by MAC, tie-broken by frequency closeness.
        let mut pairs = Vec::new();
        for (bi, s) in last.iter().enumerate() {
            let fprev = *branches[bi].frequencies_hz.last().unwrap_or(&0.0);
            for (mi, m) in modes.iter().enumerate() {
                let mac = crate::ema::correlation::mac(s, &m.shape);
                let df = (m.frequency_hz - fprev).abs() / fprev.max(1e-9);
                pairs.push((mac - 0.1 * df.min(1.0), bi, mi, mac));
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut bused = vec![false; last.len()];
        let mut mused = vec![false; modes.len()];
        for (_, bi, mi, mac) in pairs {
            if bused[bi] || mused[mi] {
                continue;
            }
            bused[bi] = true;
            mused[mi] = true;
            let m = &modes[mi];
            branches[bi].frequencies_hz.push(m.frequency_hz);
            branches[bi].whirl.push(whirl_of(&m.shape));
            branches[bi].damping_ratio.push(m.damping_ratio);
            branches[bi].tracking_mac.push(mac);
            last[bi] = m.shape.clone();
        }
        for (bi, used) in bused.iter().enumerate() {
            if !used {
                branches[bi].frequencies_hz.push(f64::NAN);
                branches[bi].whirl.push(Whirl::Mixed);
                branches[bi].damping_ratio.push(f64::NAN);
                branches[bi].tracking_mac.push(0.0);
            }
        }
    }
    let orders: Vec<(String, f64)> = model
        .orders
        .iter()
        .map(|o| (o.label.clone(), o.multiple * (model.rotor_speed(o.rotor, 1.0) * per).abs() / 60.0))
        .collect();
    let range = {
        let s = (model.rotor_speed(model.reference, 1.0) * per).abs();
        let [a, b] = model.spec.operating.speed_range_rpm;
        [a / s, b / s]
    };
    let mut critical = Vec::new();
    for (oi, (label, h)) in orders.iter().enumerate() {
        let _ = oi;
        for (bi, b) in branches.iter().enumerate() {
            for k in 1..speeds_rpm.len() {
                let (r0, r1) = (speeds_rpm[k - 1], speeds_rpm[k]);
                let (f0, f1) = (b.frequencies_hz[k - 1], b.frequencies_hz[k]);
                if !(f0.is_finite() && f1.is_finite()) {
                    continue;
                }
                let (d0, d1) = (f0 - h * r0, f1 - h * r1);
                if d0 == 0.0 || d0 * d1 < 0.0 {
                    let t = if d0 == d1 { 0.0 } else { d0 / (d0 - d1) };
                    let rpm = r0 + t * (r1 - r0);
                    let whirl = if t < 0.5 { b.whirl[k - 1] } else { b.whirl[k] };
                    critical.push(CriticalSpeed { order: label.clone(), rpm, mode: bi, frequency_hz: h * rpm, whirl, in_speed_range: rpm >= range[0] && rpm <= range[1] });
                }
            }
        }
    }
    critical.sort_by(|a, b| a.rpm.total_cmp(&b.rpm));
    Ok(Campbell { reference: model.frames[refi].name.clone(), speeds_rpm: speeds_rpm.to_vec(), modes: branches, critical_speeds: critical, orders, speed_range_rpm: range })
}

/// FRF kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FrfKind {
    /// Displacement / force (m/N).
    Receptance,
    /// Velocity / force (m/s/N).
    Mobility,
    /// Acceleration / force (m/s^2/N).
    Accelerance,
}

impl FrfKind {
    /// Unit.
    pub fn unit(&self) -> &'static str {
        match self {
            FrfKind::Receptance => "m/N",
            FrfKind::Mobility => "m/(s N)",
            FrfKind::Accelerance => "m/(s^2 N)",
        }
    }
}

/// FRF between two sensors (force at `input` along its direction, reading of `output`) by
/// modal superposition on the basis, at reference speed `omega_ref` (rad/s).
pub fn frf(model: &SystemModel, basis: &ModalBasis, input: &str, output: &str, freqs_hz: &[f64], omega_ref: f64, kind: FrfKind) -> anyhow::Result<Vec<c64>> {
    let find = |s: &str| model.sensors.iter().find(|x| x.name == s).ok_or_else(|| {
        let known: Vec<&str> = model.sensors.iter().map(|x| x.name.as_str()).collect();
        anyhow::anyhow!("sensor '{s}' is not a sensor of the model (it has {known:?})")
    });
    let (si, so) = (find(input)?, find(output)?);
    let m = basis.phi.ncols();
    let (bi, bo) = (row_on_basis(&basis.phi, &si.row), row_on_basis(&basis.phi, &so.row));
    let (c, k) = speed_matrices(basis, omega_ref);
    let mut out = Vec::with_capacity(freqs_hz.len());
    for &f in freqs_hz {
        anyhow::ensure!(f.is_finite() && f >= 0.0, "FRF frequency {f} Hz must be >= 0");
        let w = std::f64::consts::TAU * f;
        let a = Mat::<c64>::from_fn(m, m, |i, j| c64::new(k[(i, j)] - if i == j { w * w } else { 0.0 }, w * c[(i, j)]));
        let rhs = Mat::<c64>::from_fn(m, 1, |i, _| c64::new(bi[i], 0.0));
        let lu = a.partial_piv_lu();
        let x = faer::linalg::solvers::Solve::solve(&lu, rhs.as_ref());
        let mut h: c64 = (0..m).map(|i| x[(i, 0)] * bo[i]).sum();
        if !(h.re.is_finite() && h.im.is_finite()) {
            h = c64::new(f64::NAN, f64::NAN);
        }
        let iw = c64::new(0.0, w);
        out.push(match kind {
            FrfKind::Receptance => h,
            FrfKind::Mobility => h * iw,
            FrfKind::Accelerance => h * iw * iw,
        });
    }
    Ok(out)
}

/// The six rigid-body motions of the whole system (translations, rotations about the
/// origin) as system vectors: parts' interface nodes and rigid bodies follow them, modal
/// coordinates are zero.
pub fn rigid_motions(model: &SystemModel) -> Vec<Vec<f64>> {
    (0..6)
        .map(|c| {
            let mut q = vec![0.0; model.ndof];
            let (t, th) = if c < 3 {
                (Vector3::from_fn(|i, _| if i == c { 1.0 } else { 0.0 }), Vector3::zeros())
            } else {
                (Vector3::zeros(), Vector3::from_fn(|i, _| if i == c - 3 { 1.0 } else { 0.0 }))
            };
            for p in &model.parts {
                for i in &p.se.interfaces {
                    if i.kind == CouplingKind::Nodes {
                        for (k, &n) in i.nodes.iter().enumerate() {
                            let u = t + th.cross(&p.to_system(p.mesh.coords[n]));
                            for d in 0..3 {
                                q[p.offset + i.dofs[3 * k + d]] = u[d];
                            }
                        }
                    } else {
                        let u = t + th.cross(&p.to_system(i.reference_point));
                        for d in 0..3 {
                            q[p.offset + i.dofs[d]] = u[d];
                            q[p.offset + i.dofs[3 + d]] = th[d];
                        }
                    }
                }
            }
            for r in &model.rigid {
                let u = t + th.cross(&r.centre);
                for d in 0..3 {
                    q[r.offset + d] = u[d];
                    q[r.offset + 3 + d] = th[d];
                }
            }
            q
        })
        .collect()
}

/// Strain energy that each part and connector stores under the six rigid-body motions of the
/// whole system (unit translations in m, unit rotations in rad about the origin), relative to
/// the cancellation-free scale sum |K_ii| q_i^2 of the same element: round-off (say < 1e-8)
/// for everything that is not tied to ground, order one for connectors to ground.
pub fn rigid_body_check(model: &SystemModel, sys: &LinearSystem) -> Vec<(String, usize, f64)> {
    let mut out = Vec::new();
    for (c, q) in rigid_motions(model).iter().enumerate() {
        for (p, b) in model.parts.iter().zip(&sys.blocks) {
            let v = &q[b.offset..b.offset + b.k.nrows()];
            let e = quad_block(&b.k, v);
            let r: f64 = v.iter().enumerate().map(|(i, x)| b.k[(i, i)].abs() * x * x).sum();
            out.push((p.name.clone(), c, if r > 0.0 { e.abs() / r } else { 0.0 }));
        }
        for cn in &model.connectors {
            let v: Vec<f64> = cn.dofs.iter().map(|&d| q[d]).collect();
            let r: f64 = v.iter().enumerate().map(|(i, x)| cn.k[(i, i)].abs() * x * x).sum();
            out.push((cn.name.clone(), c, if r > 0.0 { quad_block(&cn.k, &v).abs() / r } else { 0.0 }));
        }
    }
    out
}
