//! Mode-type classification for tube-like parts.
//!
//! A mode of an axisymmetric-ish part is decomposed, slice by slice along the part axis, into
//! circumferential harmonics of its cylindrical displacement components (u_r, u_theta, u_z).
//! The harmonic family that carries most of the squared displacement names the mode:
//! n = 1 lateral -> bending, n >= 2 radial/tangential -> ovalization (wave number n),
//! n = 0 tangential -> torsion, n = 0 axial -> longitudinal, n = 0 radial -> radial (breathing).
//! Bending order comes from the sign changes of the lateral deflection line along the axis.

use serde::Serialize;

/// The family a mode belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ModeFamily {
    /// Lateral bending (n = 1).
    Bending,
    /// Shell-type ovalization (n >= 2).
    Ovalization,
    /// Torsion about the axis (n = 0, tangential).
    Torsion,
    /// Axial (n = 0, axial).
    Longitudinal,
    /// Radial breathing (n = 0, radial).
    Radial,
    /// No family dominates (mixed or not tube-like).
    Other,
}

impl ModeFamily {
    /// Lower-case name used in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            ModeFamily::Bending => "bending",
            ModeFamily::Ovalization => "ovalization",
            ModeFamily::Torsion => "torsion",
            ModeFamily::Longitudinal => "longitudinal",
            ModeFamily::Radial => "radial",
            ModeFamily::Other => "other",
        }
    }
}

/// The classification of one mode.
#[derive(Debug, Clone, Serialize)]
pub struct ModeType {
    /// Family.
    pub family: ModeFamily,
    /// Circumferential wave number n (0 torsion/longitudinal, 1 bending, >= 2 ovalization).
    pub wave_number: usize,
    /// Number of sign changes of the dominant component along the axis (axial node count).
    pub axial_nodes: usize,
    /// Share of the squared displacement carried by the winning family (0..1).
    pub share: f64,
}

impl ModeType {
    /// Short label such as "bending", "ovalization n=3".
    pub fn label(&self) -> String {
        match self.family {
            ModeFamily::Ovalization => format!("ovalization n={}", self.wave_number),
            f => f.name().to_string(),
        }
    }
}

/// Geometry of a tube-like part: an axis through a centre, and per-node cylindrical coordinates.
#[derive(Debug, Clone)]
pub struct AxisFrame {
    /// A point on the axis (m).
    pub centre: [f64; 3],
    /// Unit axis direction.
    pub axis: [f64; 3],
    /// Unit radial reference direction e1 (theta = 0), perpendicular to the axis.
    pub e1: [f64; 3],
    /// Unit e2 = axis x e1.
    pub e2: [f64; 3],
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

impl AxisFrame {
    /// The principal axis of largest extent of a node cloud (a tube's long axis).
    pub fn from_points(coords: &[[f64; 3]]) -> Self {
        let n = coords.len().max(1) as f64;
        let mut c = [0.0; 3];
        for p in coords {
            for d in 0..3 {
                c[d] += p[d] / n;
            }
        }
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        for p in coords {
            let v = nalgebra::Vector3::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
            cov += v * v.transpose();
        }
        let eig = nalgebra::SymmetricEigen::new(cov);
        let mut imax = 0;
        for i in 1..3 {
            if eig.eigenvalues[i] > eig.eigenvalues[imax] {
                imax = i;
            }
        }
        let a = eig.eigenvectors.column(imax);
        let mut axis = normalize([a[0], a[1], a[2]]);
        // Prefer a positive dominant component so results are reproducible.
        let dom = (0..3).max_by(|&i, &j| axis[i].abs().total_cmp(&axis[j].abs())).unwrap_or(2);
        if axis[dom] < 0.0 {
            axis = [-axis[0], -axis[1], -axis[2]];
        }
        Self::with_axis(c, axis)
    }

    /// A frame with a given centre and axis direction.
    pub fn with_axis(centre: [f64; 3], axis: [f64; 3]) -> Self {
        let axis = normalize(axis);
        let trial = if axis[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
        let t = dot(trial, axis);
        let e1 = normalize([trial[0] - t * axis[0], trial[1] - t * axis[1], trial[2] - t * axis[2]]);
        let e2 = cross(axis, e1);
        AxisFrame { centre, axis, e1, e2 }
    }

    /// (r, theta, z) of a point.
    pub fn cylindrical(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let d = [p[0] - self.centre[0], p[1] - self.centre[1], p[2] - self.centre[2]];
        let z = dot(d, self.axis);
        let x = dot(d, self.e1);
        let y = dot(d, self.e2);
        ((x * x + y * y).sqrt(), y.atan2(x), z)
    }
}

/// Highest circumferential harmonic resolved.
const MAX_WAVE: usize = 8;

/// Classify one mode shape `u` (3 per node, node-major) on nodes `coords`.
///
/// `supported` tells whether the part is held (changes nothing in the family, only documents
/// the axial node count meaning). Nodes on the axis (r ~ 0) carry no harmonic information and
/// are skipped for the tangential/radial split.
pub fn classify(coords: &[[f64; 3]], u: &[f64], frame: &AxisFrame) -> ModeType {
    classify_up_to(coords, u, frame, MAX_WAVE)
}

/// [`classify`] with harmonics up to `max_wave` only (at least 2): a sparse point set (M
/// points around a station) aliases harmonic k onto M - k, so only wave numbers below M/2 may
/// enter the energy split, or aliases would dilute the winning family's share.
pub fn classify_up_to(coords: &[[f64; 3]], u: &[f64], frame: &AxisFrame, max_wave: usize) -> ModeType {
    let max_wave = max_wave.clamp(2, MAX_WAVE);
    let n = coords.len();
    let cyl: Vec<(f64, f64, f64)> = coords.iter().map(|&p| frame.cylindrical(p)).collect();
    let (zmin, zmax) = cyl
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(c.2), b.max(c.2)));
    let rmax = cyl.iter().fold(0.0f64, |a, c| a.max(c.0));
    let len = (zmax - zmin).max(1e-30);
    // Axial slices: enough to resolve several axial wavelengths.
    let nslices = 48usize;
    let slice_of = |z: f64| (((z - zmin) / len * nslices as f64) as usize).min(nslices - 1);

    // Per slice and harmonic: least-squares-free projection using sums (nodes of a structured
    // ring are uniformly spread in theta; for unstructured meshes this is an estimate).
    // comp: 0 radial, 1 tangential, 2 axial.
    let mut cos_sum = vec![[[0.0f64; MAX_WAVE + 1]; 3]; nslices];
    let mut sin_sum = vec![[[0.0f64; MAX_WAVE + 1]; 3]; nslices];
    let mut count = vec![0usize; nslices];
    let mut total = 0.0;
    for i in 0..n {
        let (r, th, z) = cyl[i];
        let ui = [u[3 * i], u[3 * i + 1], u[3 * i + 2]];
        let ua = dot(ui, frame.axis);
        let ux = dot(ui, frame.e1);
        let uy = dot(ui, frame.e2);
        if r <= 1e-6 * rmax {
            continue;
        }
        let (s1, c1) = th.sin_cos();
        let (ur, ut) = (ux * c1 + uy * s1, -ux * s1 + uy * c1);
        let s = slice_of(z);
        count[s] += 1;
        let comps = [ur, ut, ua];
        total += ur * ur + ut * ut + ua * ua;
        // cos(k th), sin(k th) by the angle-addition recurrence (one sin_cos per node instead
        // of one per harmonic: this loop runs for every node of every mode of an update).
        let (mut cs, mut sn) = (1.0f64, 0.0f64);
        for k in 0..=MAX_WAVE {
            for c in 0..3 {
                cos_sum[s][c][k] += comps[c] * cs;
                sin_sum[s][c][k] += comps[c] * sn;
            }
            (cs, sn) = (cs * c1 - sn * s1, sn * c1 + cs * s1);
        }
    }
    if total <= 0.0 {
        return ModeType { family: ModeFamily::Other, wave_number: 0, axial_nodes: 0, share: 0.0 };
    }
    // Energy of harmonic k of component c: sum over slices of (a^2 + b^2) * norm / count,
    // where the Fourier normalization is 1 for k = 0 and 2 for k >= 1 (mean of cos^2 is 1/2).
    let mut energy = [[0.0f64; MAX_WAVE + 1]; 3];
    for s in 0..nslices {
        if count[s] == 0 {
            continue;
        }
        let m = count[s] as f64;
        for c in 0..3 {
            for k in 0..=max_wave {
                let norm = if k == 0 { 1.0 } else { 2.0 };
                energy[c][k] += norm * (cos_sum[s][c][k].powi(2) + sin_sum[s][c][k].powi(2)) / m;
            }
        }
    }
    let bending = energy[0][1] + energy[1][1] + energy[2][1];
    let torsion = energy[1][0];
    let longitudinal = energy[2][0];
    let radial = energy[0][0];
    let (mut best_oval, mut best_k) = (0.0, 2);
    for k in 2..=max_wave {
        let e = energy[0][k] + energy[1][k] + energy[2][k];
        if e > best_oval {
            best_oval = e;
            best_k = k;
        }
    }
    let families = [
        (ModeFamily::Bending, bending, 1usize),
        (ModeFamily::Ovalization, best_oval, best_k),
        (ModeFamily::Torsion, torsion, 0),
        (ModeFamily::Longitudinal, longitudinal, 0),
        (ModeFamily::Radial, radial, 0),
    ];
    let sum: f64 = energy.iter().flat_map(|c| c.iter()).sum();
    let (fam, e, k) = families
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((ModeFamily::Other, 0.0, 0));
    let share = if sum > 0.0 { e / sum } else { 0.0 };
    let family = if share < 0.4 { ModeFamily::Other } else { fam };

    // Axial node count: sign changes of the dominant harmonic's amplitude along the axis,
    // projected on the slice-summed direction so that a rotated mode pair counts the same.
    let comp_k: Vec<(usize, usize)> = match family {
        ModeFamily::Bending => vec![(0, 1), (1, 1)],
        ModeFamily::Ovalization => vec![(0, k)],
        ModeFamily::Torsion => vec![(1, 0)],
        ModeFamily::Longitudinal => vec![(2, 0)],
        ModeFamily::Radial => vec![(0, 0)],
        ModeFamily::Other => vec![],
    };
    let mut axial_nodes = 0;
    if let Some(&(c, kk)) = comp_k.first() {
        // Dominant phase: the (cos, sin) direction with most energy over all slices.
        let (mut cc, mut ss, mut cs) = (0.0, 0.0, 0.0);
        for s in 0..nslices {
            cc += cos_sum[s][c][kk].powi(2);
            ss += sin_sum[s][c][kk].powi(2);
            cs += cos_sum[s][c][kk] * sin_sum[s][c][kk];
        }
        let phi = 0.5 * (2.0 * cs).atan2(cc - ss);
        let (sp, cp) = phi.sin_cos();
        let line: Vec<f64> = (0..nslices)
            .filter(|&s| count[s] > 0)
            .map(|s| (cos_sum[s][c][kk] * cp + sin_sum[s][c][kk] * sp) / count[s] as f64)
            .collect();
        let peak = line.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut last = 0.0;
        for v in line {
            if v.abs() < 0.05 * peak {
                continue;
            }
            if last != 0.0 && v.signum() != last {
                axial_nodes += 1;
            }
            last = v.signum();
        }
    }
    ModeType { family, wave_number: if family == ModeFamily::Bending { 1 } else { k }, axial_nodes, share }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring_nodes() -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for iz in 0..30 {
            for it in 0..24 {
                let th = it as f64 * std::f64::consts::TAU / 24.0;
                v.push([0.02 * th.cos(), 0.02 * th.sin(), iz as f64 * 0.01]);
            }
        }
        v
    }

    #[test]
    fn synthetic_fields_are_named() {
        let p = ring_nodes();
        let f = AxisFrame::from_points(&p);
        let field = |g: &dyn Fn([f64; 3]) -> [f64; 3]| -> Vec<f64> {
            p.iter().flat_map(|&x| g(x)).collect()
        };
        let bend = field(&|x| [(x[2] * 20.0).cos(), 0.0, 0.0]);
        assert_eq!(classify(&p, &bend, &f).family, ModeFamily::Bending);
        let tors = field(&|x| [-x[1] * x[2], x[0] * x[2], 0.0]);
        assert_eq!(classify(&p, &tors, &f).family, ModeFamily::Torsion);
        let axial = field(&|x| [0.0, 0.0, (x[2] * 10.0).sin()]);
        assert_eq!(classify(&p, &axial, &f).family, ModeFamily::Longitudinal);
        let oval = field(&|x| {
            let th = x[1].atan2(x[0]);
            let ur = (3.0 * th).cos();
            [ur * th.cos(), ur * th.sin(), 0.0]
        });
        let t = classify(&p, &oval, &f);
        assert_eq!((t.family, t.wave_number), (ModeFamily::Ovalization, 3));
    }
}
