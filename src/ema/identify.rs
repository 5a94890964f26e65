//! Experimental modal identification: poly-reference least-squares complex frequency (pLSCF)
//! for the poles, a stabilization diagram, automatic selection of stable physical poles, and
//! least-squares frequency domain (LSFD) for residues and mode shapes.
//!
//! pLSCF (Guillaume, Peeters et al.): a right matrix-fraction model H(w) = N(z) D(z)^-1 in the
//! z-domain, z = exp(i w dt) with dt = 1/(2 f_max), real coefficients, denominator D of size
//! n_inputs x n_inputs. The numerator coefficients are eliminated from the normal equations
//! (the usual reduction M = sum_o T_o - S_o^T R^-1 S_o), the highest denominator coefficient is
//! fixed to I, and the poles follow from the block companion matrix. The bases are Toeplitz in
//! the order, so all sums are formed once from z^d sums.

use crate::ema::uff::{Dataset, UffFile};
use crate::error::InputError;
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;
use std::f64::consts::PI;
use std::path::Path;

/// What the FRFs measure per unit force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum FrfKind {
    /// Displacement / force.
    Receptance,
    /// Velocity / force.
    Mobility,
    /// Acceleration / force.
    Accelerance,
}

/// A degree of freedom: node label and direction (1..6 = X, Y, Z, RX, RY, RZ; sign allowed).
pub type Dof = (i64, i64);

/// A complete set of FRFs on a common frequency axis.
#[derive(Debug, Clone)]
pub struct FrfSet {
    /// Frequencies (Hz).
    pub freq_hz: Vec<f64>,
    /// Response DOFs.
    pub outputs: Vec<Dof>,
    /// Reference (excitation) DOFs.
    pub inputs: Vec<Dof>,
    /// FRFs `h[output][input][frequency]`.
    pub h: Vec<Vec<Vec<Complex64>>>,
    /// What the FRFs are.
    pub kind: FrfKind,
    /// Node coordinates from the same file, if any.
    pub node_coords: Vec<(u64, [f64; 3])>,
    /// Notes (e.g. reciprocity used).
    pub notes: Vec<String>,
}

impl FrfSet {
    /// FRFs (function type 4) of a UFF file. A roving-hammer set (more references than
    /// responses) is transposed by reciprocity so the fewer DOFs become the references.
    pub fn from_uff(u: &UffFile) -> Result<FrfSet, InputError> {
        let fns: Vec<_> = u.datasets.iter().filter_map(|d| if let Dataset::Function58(f) = d { Some(f) } else { None }).filter(|f| f.func_type == 4).collect();
        let first = fns.first().ok_or_else(|| InputError::Entity("no FRF (dataset 58, function type 4) in the file".into()))?;
        let freq = first.abscissa();
        let mut outputs: Vec<Dof> = Vec::new();
        let mut inputs: Vec<Dof> = Vec::new();
        for (k, f) in fns.iter().enumerate() {
            let x = f.abscissa();
            if x.len() != freq.len() || x.iter().zip(&freq).any(|(a, b)| (a - b).abs() > 1e-9 * b.abs().max(1.0)) {
                return Err(InputError::Entity(format!("FRF #{} (response {}:{}, reference {}:{}) has a different frequency axis than the first", k + 1, f.rsp_node, f.rsp_dir, f.ref_node, f.ref_dir)));
            }
            if !outputs.contains(&(f.rsp_node, f.rsp_dir)) {
                outputs.push((f.rsp_node, f.rsp_dir));
            }
            if !inputs.contains(&(f.ref_node, f.ref_dir)) {
                inputs.push((f.ref_node, f.ref_dir));
            }
        }
        let mut h = vec![vec![Vec::new(); inputs.len()]; outputs.len()];
        for f in &fns {
            let o = outputs.iter().position(|d| *d == (f.rsp_node, f.rsp_dir)).unwrap_or(0);
            let i = inputs.iter().position(|d| *d == (f.ref_node, f.ref_dir)).unwrap_or(0);
            h[o][i] = f.data.clone();
        }
        for (o, row) in h.iter().enumerate() {
            for (i, v) in row.iter().enumerate() {
                if v.is_empty() {
                    return Err(InputError::Entity(format!("FRF for response {:?} and reference {:?} is missing (incomplete FRF matrix)", outputs[o], inputs[i])));
                }
            }
        }
        let kind = match first.axes[1].data_type {
            8 => FrfKind::Receptance,
            11 => FrfKind::Mobility,
            _ => FrfKind::Accelerance,
        };
        let node_coords = u
            .datasets
            .iter()
            .filter_map(|d| if let Dataset::Nodes(n) = d { Some(n) } else { None })
            .flat_map(|n| n.nodes.iter().map(|p| (p.id, p.xyz)))
            .collect();
        let mut set = FrfSet { freq_hz: freq, outputs, inputs, h, kind, node_coords, notes: Vec::new() };
        if set.inputs.len() > set.outputs.len() {
            set = set.transposed();
            set.notes.push("more references than responses: transposed by reciprocity".into());
        }
        Ok(set)
    }

    /// FRFs from text files with one complex value per line (`(re+imj)` or `re im`), one file
    /// per FRF, on the axis f0 + k df. The files are taken as responses `dofs[k]` to one
    /// reference `reference` (a roving-hammer set read by reciprocity).
    pub fn from_text_columns(paths: &[&Path], f0: f64, df: f64, dofs: &[Dof], reference: Dof, kind: FrfKind) -> Result<FrfSet, InputError> {
        let mut h = Vec::new();
        for p in paths {
            h.push(vec![read_complex_column(p)?]);
        }
        let n = h.first().map(|c| c[0].len()).unwrap_or(0);
        for (p, c) in paths.iter().zip(&h) {
            if c[0].len() != n {
                return Err(InputError::in_file(p, format!("{} values, the first file has {n}", c[0].len())));
            }
        }
        if dofs.len() != paths.len() {
            return Err(InputError::Entity(format!("{} files but {} response DOFs", paths.len(), dofs.len())));
        }
        Ok(FrfSet { freq_hz: (0..n).map(|k| f0 + k as f64 * df).collect(), outputs: dofs.to_vec(), inputs: vec![reference], h, kind, node_coords: Vec::new(), notes: Vec::new() })
    }

    /// Swap responses and references (reciprocity H_oi = H_io).
    pub fn transposed(&self) -> FrfSet {
        let h = (0..self.inputs.len()).map(|i| (0..self.outputs.len()).map(|o| self.h[o][i].clone()).collect()).collect();
        FrfSet { outputs: self.inputs.clone(), inputs: self.outputs.clone(), h, ..self.clone() }
    }

    /// Sum of FRF magnitudes over all pairs, per frequency line.
    pub fn magnitude_sum(&self) -> Vec<f64> {
        let mut s = vec![0.0; self.freq_hz.len()];
        for row in &self.h {
            for v in row {
                for (a, x) in s.iter_mut().zip(v) {
                    *a += x.norm();
                }
            }
        }
        s
    }
}

/// Read one complex value per line: Python `(re+imj)`, `re+imj`, or `re im` / `re,im`.
pub fn read_complex_column(path: &Path) -> Result<Vec<Complex64>, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        out.push(parse_complex(t).ok_or_else(|| InputError::at_line(path, i + 1, format!("not a complex number: '{t}'")))?);
    }
    Ok(out)
}

fn parse_complex(t: &str) -> Option<Complex64> {
    let t = t.trim_start_matches('(').trim_end_matches(')').trim();
    let parts: Vec<&str> = t.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty()).collect();
    if parts.len() == 2 {
        return Some(Complex64::new(parts[0].parse().ok()?, parts[1].trim_end_matches(['j', 'i']).parse().ok()?));
    }
    if let Some(body) = t.strip_suffix(['j', 'i']) {
        // Split at the last sign that is not an exponent sign.
        let b = body.as_bytes();
        let k = (1..b.len()).rev().find(|&k| (b[k] == b'+' || b[k] == b'-') && !matches!(b[k - 1], b'e' | b'E'))?;
        return Some(Complex64::new(body[..k].parse().ok()?, body[k..].parse().ok()?));
    }
    t.parse().ok().map(|re| Complex64::new(re, 0.0))
}

/// Options of [`identify`].
#[derive(Debug, Clone)]
pub struct IdentifyOptions {
    /// Frequency band (Hz); default: the whole axis above 0 Hz.
    pub band: Option<(f64, f64)>,
    /// Highest model order (denominator polynomial degree).
    pub max_order: usize,
    /// Frequency stability tolerance (relative).
    pub tol_f: f64,
    /// Damping stability tolerance (relative).
    pub tol_d: f64,
    /// Participation-vector tolerance (1 - MAC).
    pub tol_v: f64,
    /// Poles with damping ratio above this are not physical for selection.
    pub max_damping: f64,
    /// Minimum number of stable poles in a cluster (0 = a quarter of the orders, at least 3).
    pub min_stable: usize,
    /// Include lower (mass-like) and upper (stiffness-like) residuals in LSFD.
    pub residuals: bool,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions { band: None, max_order: 40, tol_f: 0.01, tol_d: 0.05, tol_v: 0.02, max_damping: 0.2, min_stable: 0, residuals: true }
    }
}

/// One pole of the stabilization diagram.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StabPoint {
    /// Model order.
    pub order: usize,
    /// Natural frequency (Hz).
    pub frequency_hz: f64,
    /// Damping ratio.
    pub damping_ratio: f64,
    /// Frequency stable against the previous order.
    pub stable_f: bool,
    /// Damping stable.
    pub stable_d: bool,
    /// Participation vector stable.
    pub stable_v: bool,
}

/// An identified mode.
#[derive(Debug, Clone)]
pub struct IdentifiedMode {
    /// Natural frequency |lambda|/2pi (Hz).
    pub frequency_hz: f64,
    /// Viscous damping ratio -Re(lambda)/|lambda|.
    pub damping_ratio: f64,
    /// Pole (rad/s).
    pub pole: Complex64,
    /// Mode shape at the responses: the displacement residues of the strongest reference.
    pub shape: Vec<Complex64>,
    /// Unit-modal-mass shape when the strongest reference is also a response (driving point).
    pub shape_mass_normalized: Option<Vec<Complex64>>,
    /// Participation factors over the references (from pLSCF).
    pub participation: Vec<Complex64>,
    /// Residues `[output][input]` (displacement / force).
    pub residues: Vec<Vec<Complex64>>,
    /// Number of stable poles in its cluster.
    pub stable_count: usize,
    /// Relative standard deviation of the cluster's stable pole frequencies over the model
    /// orders (0 for a single pole): how much the frequency moves with the model order, a
    /// data-driven scale of the frequency uncertainty (noise and modelling both move it).
    pub frequency_scatter: f64,
}

/// Rayleigh damping fitted to identified damping ratios.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Rayleigh {
    /// Mass-proportional coefficient (1/s).
    pub alpha: f64,
    /// Stiffness-proportional coefficient (s).
    pub beta: f64,
}

/// Result of [`identify`].
#[derive(Debug, Clone)]
pub struct Identification {
    /// Selected modes, by frequency.
    pub modes: Vec<IdentifiedMode>,
    /// Stabilization diagram data.
    pub stabilization: Vec<StabPoint>,
    /// Rayleigh fit to the modes' damping (None with fewer than two modes).
    pub rayleigh: Option<Rayleigh>,
    /// Band used (Hz).
    pub band: (f64, f64),
    /// Response DOFs (shape order).
    pub outputs: Vec<Dof>,
    /// Reference DOFs.
    pub inputs: Vec<Dof>,
}

/// A pole with its participation vector.
#[derive(Debug, Clone)]
struct Pole {
    lambda: Complex64,
    f: f64,
    zeta: f64,
    l: Vec<Complex64>,
}

/// pLSCF poles for orders 1..=max_order.
fn plscf(freq: &[f64], h: &[Vec<Vec<Complex64>>], f_max: f64, max_order: usize) -> Vec<Vec<Pole>> {
    let no = h.len();
    let ni = h.first().map_or(0, |r| r.len());
    let dt = 1.0 / (2.0 * f_max);
    let z: Vec<Complex64> = freq.iter().map(|f| Complex64::from_polar(1.0, 2.0 * PI * f * dt)).collect();
    let pm = max_order;
    // zpow[d][k] = z_k^d for d = 0..=pm (negative d by conjugation).
    let mut zpow = vec![vec![Complex64::new(1.0, 0.0); z.len()]; pm + 1];
    for d in 1..=pm {
        for k in 0..z.len() {
            zpow[d][k] = zpow[d - 1][k] * z[k];
        }
    }
    let zd = |d: i64, k: usize| -> Complex64 { if d >= 0 { zpow[d as usize][k] } else { zpow[(-d) as usize][k].conj() } };
    let nd = 2 * pm + 1;
    let idx = |d: i64| (d + pm as i64) as usize;
    // c(d) = sum z^d, P_oj(d) = sum z^d H_oj, Q_oij(d) = sum z^d conj(H_oi) H_oj.
    let mut c = vec![0.0; nd];
    for d in -(pm as i64)..=(pm as i64) {
        c[idx(d)] = (0..z.len()).map(|k| zd(d, k).re).sum();
    }
    let mut p = vec![vec![vec![Complex64::new(0.0, 0.0); nd]; ni]; no];
    let mut q = vec![vec![vec![vec![Complex64::new(0.0, 0.0); nd]; ni]; ni]; no];
    for o in 0..no {
        for d in -(pm as i64)..=(pm as i64) {
            for j in 0..ni {
                p[o][j][idx(d)] = (0..z.len()).map(|k| zd(d, k) * h[o][j][k]).sum();
                for i in 0..ni {
                    q[o][i][j][idx(d)] = (0..z.len()).map(|k| zd(d, k) * h[o][i][k].conj() * h[o][j][k]).sum();
                }
            }
        }
    }
    let mut out = Vec::with_capacity(pm);
    for n in 1..=pm {
        let nb = n + 1;
        let r = DMatrix::from_fn(nb, nb, |a, b| c[idx(b as i64 - a as i64)]);
        let Some(rchol) = r.clone().cholesky() else {
            out.push(Vec::new());
            continue;
        };
        let na = nb * ni;
        let mut m = DMatrix::<f64>::zeros(na, na);
        for o in 0..no {
            let s = DMatrix::from_fn(nb, na, |a, col| {
                let (b, j) = (col / ni, col % ni);
                -p[o][j][idx(b as i64 - a as i64)].re
            });
            let t = DMatrix::from_fn(na, na, |row, col| {
                let (a, i) = (row / ni, row % ni);
                let (b, j) = (col / ni, col % ni);
                q[o][i][j][idx(b as i64 - a as i64)].re
            });
            let rs = rchol.solve(&s);
            m += t - s.transpose() * rs;
        }
        // alpha_n = I: solve M[..n ni, ..n ni] A = -M[..n ni, n ni..].
        let k = n * ni;
        let a11 = m.view((0, 0), (k, k)).into_owned();
        let a12 = m.view((0, k), (k, ni)).into_owned();
        let Some(sol) = a11.lu().solve(&(-a12)) else {
            out.push(Vec::new());
            continue;
        };
        // Coefficients B_r = alpha_r^T (left null vectors of D give the participation factors).
        let b: Vec<DMatrix<f64>> = (0..n).map(|r| sol.view((r * ni, 0), (ni, ni)).transpose()).collect();
        let mut comp = DMatrix::<f64>::zeros(k, k);
        for r in 0..n.saturating_sub(1) {
            for i in 0..ni {
                comp[(r * ni + i, (r + 1) * ni + i)] = 1.0;
            }
        }
        for (r, br) in b.iter().enumerate() {
            for i in 0..ni {
                for j in 0..ni {
                    comp[((n - 1) * ni + i, r * ni + j)] = -br[(i, j)];
                }
            }
        }
        let eig = comp.complex_eigenvalues();
        let mut poles = Vec::new();
        for zz in eig.iter() {
            if zz.norm() < 1e-300 || zz.im <= 0.0 {
                continue;
            }
            let lambda = zz.ln() / dt;
            let wn = lambda.norm();
            let pole_f = wn / (2.0 * PI);
            let zeta = -lambda.re / wn;
            // Participation: null vector of P(z) = z^n I + sum z^r B_r.
            let l = if ni == 1 {
                vec![Complex64::new(1.0, 0.0)]
            } else {
                let mut pz = DMatrix::<Complex64>::identity(ni, ni) * zz.powu(n as u32);
                for (r, br) in b.iter().enumerate() {
                    pz += br.map(|x| Complex64::new(x, 0.0)) * zz.powu(r as u32);
                }
                let svd = pz.svd(false, true);
                match svd.v_t {
                    Some(vt) => {
                        let (mut kmin, mut smin) = (0, f64::INFINITY);
                        for (kk, s) in svd.singular_values.iter().enumerate() {
                            if *s < smin {
                                smin = *s;
                                kmin = kk;
                            }
                        }
                        (0..ni).map(|j| vt[(kmin, j)].conj()).collect()
                    }
                    None => vec![Complex64::new(1.0, 0.0); ni],
                }
            };
            poles.push(Pole { lambda, f: pole_f, zeta, l });
        }
        poles.sort_by(|a, b| a.f.total_cmp(&b.f));
        out.push(poles);
    }
    out
}

/// MAC of two complex vectors.
fn mac(a: &[Complex64], b: &[Complex64]) -> f64 {
    let ab: Complex64 = a.iter().zip(b).map(|(x, y)| x.conj() * y).sum();
    let aa: f64 = a.iter().map(|x| x.norm_sqr()).sum();
    let bb: f64 = b.iter().map(|x| x.norm_sqr()).sum();
    ab.norm_sqr() / (aa * bb).max(1e-300)
}

/// Identify modes from FRFs.
pub fn identify(frfs: &FrfSet, opts: &IdentifyOptions) -> anyhow::Result<Identification> {
    let nf = frfs.freq_hz.len();
    if nf < 4 || frfs.outputs.is_empty() || frfs.inputs.is_empty() {
        anyhow::bail!("identification needs at least 4 frequency lines and one FRF");
    }
    let (lo, hi) = opts.band.unwrap_or((frfs.freq_hz.iter().copied().find(|&f| f > 0.0).unwrap_or(0.0), frfs.freq_hz[nf - 1]));
    if !(hi > lo && lo >= 0.0) {
        anyhow::bail!("bad frequency band {lo}..{hi} Hz");
    }
    let sel: Vec<usize> = (0..nf).filter(|&k| frfs.freq_hz[k] >= lo && frfs.freq_hz[k] <= hi && frfs.freq_hz[k] > 0.0 && frfs.h.iter().all(|r| r.iter().all(|v| v[k].re.is_finite() && v[k].im.is_finite()))).collect();
    let ni = frfs.inputs.len();
    if sel.len() < 2 * opts.max_order.max(1) * ni / frfs.outputs.len().max(1) + 4 {
        anyhow::bail!("{} frequency lines in {lo}..{hi} Hz are too few for model order {}", sel.len(), opts.max_order);
    }
    let freq: Vec<f64> = sel.iter().map(|&k| frfs.freq_hz[k]).collect();
    let h: Vec<Vec<Vec<Complex64>>> = frfs.h.iter().map(|r| r.iter().map(|v| sel.iter().map(|&k| v[k]).collect()).collect()).collect();
    let poles = plscf(&freq, &h, hi, opts.max_order);

    // Stabilization against the previous order.
    let mut stab = Vec::new();
    let mut stable_poles: Vec<(usize, Pole)> = Vec::new();
    for (n, ps) in poles.iter().enumerate() {
        let order = n + 1;
        for p in ps {
            if p.f < lo || p.f > hi {
                continue;
            }
            let prev = if n > 0 { poles[n - 1].iter().filter(|q| q.f >= lo * 0.9 && q.f <= hi * 1.1).min_by(|a, b| (a.f - p.f).abs().total_cmp(&(b.f - p.f).abs())) } else { None };
            let (sf, sd, sv) = match prev {
                Some(q) => (
                    (p.f - q.f).abs() <= opts.tol_f * p.f,
                    (p.zeta - q.zeta).abs() <= opts.tol_d * p.zeta.abs() && p.zeta > 0.0,
                    1.0 - mac(&p.l, &q.l) <= opts.tol_v,
                ),
                None => (false, false, false),
            };
            stab.push(StabPoint { order, frequency_hz: p.f, damping_ratio: p.zeta, stable_f: sf, stable_d: sd, stable_v: sv });
            if sf && sd && sv && p.zeta > 0.0 && p.zeta < opts.max_damping {
                stable_poles.push((order, p.clone()));
            }
        }
    }
    // Cluster the stable poles by frequency.
    stable_poles.sort_by(|a, b| a.1.f.total_cmp(&b.1.f));
    let mut clusters: Vec<Vec<(usize, Pole)>> = Vec::new();
    for sp in stable_poles {
        match clusters.last_mut() {
            Some(c) if {
                let mean = c.iter().map(|x| x.1.f).sum::<f64>() / c.len() as f64;
                (sp.1.f - mean).abs() <= opts.tol_f * 0.5 * mean
            } => c.push(sp),
            _ => clusters.push(vec![sp]),
        }
    }
    let min_stable = if opts.min_stable > 0 { opts.min_stable } else { (opts.max_order / 4).max(3) };
    let mut chosen: Vec<(Pole, usize, f64)> = Vec::new();
    for c in clusters.into_iter().filter(|c| c.len() >= min_stable) {
        let mut fs: Vec<f64> = c.iter().map(|x| x.1.f).collect();
        let mut zs: Vec<f64> = c.iter().map(|x| x.1.zeta).collect();
        let f = median(&mut fs);
        let zeta = median(&mut zs);
        let fmean = fs.iter().sum::<f64>() / fs.len() as f64;
        let scatter = if fs.len() > 1 { (fs.iter().map(|x| (x - fmean).powi(2)).sum::<f64>() / (fs.len() - 1) as f64).sqrt() / fmean } else { 0.0 };
        let wn = 2.0 * PI * f;
        let lambda = Complex64::new(-zeta * wn, wn * (1.0 - zeta * zeta).max(0.0).sqrt());
        let best = c.iter().max_by_key(|x| x.0).map(|x| x.1.l.clone()).unwrap_or_default();
        // A single physical mode per cluster; overlapping clusters keep the better supported one.
        if let Some(last) = chosen.last_mut() {
            if (last.0.f - f).abs() <= opts.tol_f * f {
                if c.len() > last.1 {
                    *last = (Pole { lambda, f, zeta, l: best }, c.len(), scatter);
                }
                continue;
            }
        }
        chosen.push((Pole { lambda, f, zeta, l: best }, c.len(), scatter));
    }
    let lambdas: Vec<Complex64> = chosen.iter().map(|c| c.0.lambda).collect();
    let residues = lsfd(frfs, &sel, &lambdas, opts.residuals);
    let mut modes = Vec::new();
    for (m, (p, count, scatter)) in chosen.iter().enumerate() {
        let r = &residues[m];
        let iref = (0..ni).max_by(|&a, &b| {
            let na: f64 = r.iter().map(|row| row[a].norm_sqr()).sum();
            let nb: f64 = r.iter().map(|row| row[b].norm_sqr()).sum();
            na.total_cmp(&nb)
        }).unwrap_or(0);
        let shape: Vec<Complex64> = r.iter().map(|row| row[iref]).collect();
        // Unit modal mass for proportional damping: R_od = phi_o phi_d / (2 i w_d).
        let mass = frfs.outputs.iter().position(|d| *d == frfs.inputs[iref]).map(|od| {
            let two_iwd = Complex64::new(0.0, 2.0 * p.lambda.im);
            let phi_d = (two_iwd * r[od][iref]).sqrt();
            shape.iter().map(|x| *x * two_iwd / phi_d).collect()
        });
        modes.push(IdentifiedMode { frequency_hz: p.f, damping_ratio: p.zeta, pole: p.lambda, shape, shape_mass_normalized: mass, participation: p.l.clone(), residues: r.clone(), stable_count: *count, frequency_scatter: *scatter });
    }
    let rayleigh = rayleigh_fit(&modes.iter().map(|m| (2.0 * PI * m.frequency_hz, m.damping_ratio)).collect::<Vec<_>>());
    Ok(Identification { modes, stabilization: stab, rayleigh, band: (lo, hi), outputs: frfs.outputs.clone(), inputs: frfs.inputs.clone() })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// LSFD: displacement residues `[mode][output][input]` for the given poles, fitted per FRF with
/// the model sum_m R/(iw - l) + conj(R)/(iw - conj l) + UR + LR/(iw)^2 (real unknowns).
pub fn lsfd(frfs: &FrfSet, sel: &[usize], poles: &[Complex64], residuals: bool) -> Vec<Vec<Vec<Complex64>>> {
    let nm = poles.len();
    let no = frfs.outputs.len();
    let ni = frfs.inputs.len();
    let mut out = vec![vec![vec![Complex64::new(0.0, 0.0); ni]; no]; nm];
    if nm == 0 || sel.is_empty() {
        return out;
    }
    let ncol = 2 * nm + if residuals { 4 } else { 0 };
    let nr = 2 * sel.len();
    let mut a = DMatrix::<f64>::zeros(nr, ncol);
    for (row, &k) in sel.iter().enumerate() {
        let iw = Complex64::new(0.0, 2.0 * PI * frfs.freq_hz[k]);
        let mut put = |col: usize, v: Complex64| {
            a[(2 * row, col)] = v.re;
            a[(2 * row + 1, col)] = v.im;
        };
        for (m, l) in poles.iter().enumerate() {
            let g1 = 1.0 / (iw - l);
            let g2 = 1.0 / (iw - l.conj());
            put(2 * m, g1 + g2);
            put(2 * m + 1, Complex64::i() * (g1 - g2));
        }
        if residuals {
            put(2 * nm, Complex64::new(1.0, 0.0));
            put(2 * nm + 1, Complex64::i());
            put(2 * nm + 2, 1.0 / (iw * iw));
            put(2 * nm + 3, Complex64::i() / (iw * iw));
        }
    }
    // Column scaling keeps the least-squares problem well conditioned.
    let scale: Vec<f64> = (0..ncol).map(|c| a.column(c).norm().max(1e-300)).collect();
    for c in 0..ncol {
        let s = scale[c];
        a.column_mut(c).scale_mut(1.0 / s);
    }
    let svd = a.svd(true, true);
    for o in 0..no {
        for i in 0..ni {
            let mut b = DVector::<f64>::zeros(nr);
            for (row, &k) in sel.iter().enumerate() {
                let iw = Complex64::new(0.0, 2.0 * PI * frfs.freq_hz[k]);
                let hd = to_receptance(frfs.h[o][i][k], iw, frfs.kind);
                b[2 * row] = hd.re;
                b[2 * row + 1] = hd.im;
            }
            if let Ok(x) = svd.solve(&b, 1e-12) {
                for m in 0..nm {
                    out[m][o][i] = Complex64::new(x[2 * m] / scale[2 * m], x[2 * m + 1] / scale[2 * m + 1]);
                }
            }
        }
    }
    out
}

fn to_receptance(h: Complex64, iw: Complex64, kind: FrfKind) -> Complex64 {
    match kind {
        FrfKind::Receptance => h,
        FrfKind::Mobility => h / iw,
        FrfKind::Accelerance => h / (iw * iw),
    }
}

/// Least-squares Rayleigh fit zeta_i = alpha/(2 w_i) + beta w_i / 2 (w in rad/s).
pub fn rayleigh_fit(modes: &[(f64, f64)]) -> Option<Rayleigh> {
    if modes.len() < 2 {
        return None;
    }
    let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(w, z) in modes {
        let (p, q) = (0.5 / w, 0.5 * w);
        a11 += p * p;
        a12 += p * q;
        a22 += q * q;
        b1 += p * z;
        b2 += q * z;
    }
    let det = a11 * a22 - a12 * a12;
    if det.abs() <= 1e-14 * a11 * a22 {
        return None;
    }
    Some(Rayleigh { alpha: (b1 * a22 - b2 * a12) / det, beta: (a11 * b2 - a12 * b1) / det })
}

/// JSON of an identification: modes (frequency, damping, shapes as re/im arrays with DOFs),
/// stabilization points and the Rayleigh fit.
pub fn identification_json(id: &Identification) -> serde_json::Value {
    use serde_json::json;
    let cx = |v: &[Complex64]| json!({"re": v.iter().map(|c| c.re).collect::<Vec<_>>(), "im": v.iter().map(|c| c.im).collect::<Vec<_>>()});
    let modes: Vec<_> = id
        .modes
        .iter()
        .map(|m| {
            json!({
                "frequency_hz": m.frequency_hz,
                "damping_ratio": m.damping_ratio,
                "pole_rad_s": {"re": m.pole.re, "im": m.pole.im},
                "shape": cx(&m.shape),
                "shape_mass_normalized": m.shape_mass_normalized.as_ref().map(|s| cx(s)),
                "participation": cx(&m.participation),
                "stable_count": m.stable_count,
            })
        })
        .collect();
    json!({
        "units": "SI (Hz, rad/s; shapes are displacement residues per N)",
        "band_hz": [id.band.0, id.band.1],
        "dofs": id.outputs.iter().map(|d| json!({"node": d.0, "dir": d.1})).collect::<Vec<_>>(),
        "references": id.inputs.iter().map(|d| json!({"node": d.0, "dir": d.1})).collect::<Vec<_>>(),
        "modes": modes,
        "stabilization": id.stabilization,
        "rayleigh": id.rayleigh,
    })
}

/// Identified modes as UFF 55 datasets (complex eigenvalue analysis, one value per node:
/// the shape component in the response direction; translation DOFs only).
pub fn modes_to_uff55(id: &Identification) -> Vec<Dataset> {
    use crate::ema::uff::Mode55;
    let mut nodes: Vec<i64> = Vec::new();
    for d in &id.outputs {
        if !nodes.contains(&d.0) {
            nodes.push(d.0);
        }
    }
    id.modes
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let shape = m.shape_mass_normalized.as_ref().unwrap_or(&m.shape);
            let values = nodes
                .iter()
                .map(|n| {
                    let mut v = vec![Complex64::new(0.0, 0.0); 3];
                    for (d, s) in id.outputs.iter().zip(shape) {
                        let dir = d.1.unsigned_abs() as usize;
                        if d.0 == *n && (1..=3).contains(&dir) {
                            v[dir - 1] = if d.1 < 0 { -s } else { *s };
                        }
                    }
                    v
                })
                .collect();
            Dataset::Modes55(Mode55 {
                id_lines: [format!("rotorcms EMA mode {}", k + 1).into_bytes(), format!("f = {:.6} Hz, zeta = {:.6e}", m.frequency_hz, m.damping_ratio).into_bytes(), b"NONE".to_vec(), b"NONE".to_vec(), b"NONE".to_vec()],
                model_type: 1,
                analysis_type: 3,
                data_characteristic: 2,
                specific_data_type: 8,
                data_type: 5,
                ndv: 3,
                int_data: vec![1, k as i64 + 1],
                real_data: vec![m.pole.re, m.pole.im, 0.0, 0.0, 0.0, 0.0],
                nodes: nodes.iter().map(|&n| n.max(0) as u64).collect(),
                values,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn complex_text_forms() {
        assert_eq!(parse_complex("(-0.5+2.5e-08j)"), Some(Complex64::new(-0.5, 2.5e-8)));
        assert_eq!(parse_complex("1e-3-4E+2j"), Some(Complex64::new(1e-3, -400.0)));
        assert_eq!(parse_complex("1.0 2.0"), Some(Complex64::new(1.0, 2.0)));
        assert_eq!(parse_complex("x"), None);
    }

    #[test]
    fn rayleigh_recovers_coefficients() {
        let (a, b) = (3.0, 2e-5);
        let m: Vec<(f64, f64)> = [100.0, 300.0, 900.0, 2000.0].iter().map(|&w: &f64| (w, a / (2.0 * w) + b * w / 2.0)).collect();
        let r = rayleigh_fit(&m).unwrap();
        assert!((r.alpha - a).abs() < 1e-9 * a && (r.beta - b).abs() < 1e-9 * b);
    }
}
