//! Nonlinear run-up of the system model: the linear part (parts, linear connectors) projected
//! on a reduced basis, the connectors marked `nonlinear = true` evaluated on their attachment
//! kinematics with their own laws and tangents, and the spin of the kinematic tree as one
//! angle theta of the reference rotor, free when the model has a `drive` connector (the motor
//! follows the commanded angle through its torsional spring, so resonances can pull the speed
//! down: the Sommerfeld effect), prescribed by the speed profile otherwise.
//!
//! Reduced basis: the system modes at rest up to `nonlinear.f_cut_hz` plus, per nonlinear
//! connector, the six static responses to unit relative loads across it (residual flexibility),
//! made M-orthogonal to the rigid spin field psi of the tree and M-orthonormalized, then
//! diagonalized on the linearized stiffness. With B^T M B = I and q = [z, theta]:
//!
//! ```text
//! z'' + C0 z' + K0 z + theta' G z' + theta'^2 Kw z + sum_c L_c^T f_c(L_c z, L_c z')
//!     + theta'' m(theta) + theta'^2 m'(theta) - b_m T_drive = 0
//! J theta'' + m(theta).z'' + T_drag(theta') - r_m T_drive = 0
//! ```
//!
//! with m(theta) = sum_l r_l [(cos phi_l - 1) w_l - sin phi_l u_l] (phi_l = r_l theta) the
//! inertial coupling of every rotating load l (imbalance, tumble; u_l, w_l its modal loads as in
//! [`super::runup::RotatingLoad`]) and J = psi^T M psi. See docs/SYSTEM_MODEL.md.

use super::commands::Solved;
use super::model::{Attachment, PlacedLaw, SystemModel};
use super::runup::{Profile, RotatingLoad, RunupOptions, RunupResult, RunupSummary};
use crate::connectors::{Connector, ConnectorSpec, RelativeState};
use crate::dynamics::{DynamicProblem, Integrator, Options, Status};
use crate::error::InputError;
use crate::reduction::coupling::CouplingKind;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, MatMut};
use nalgebra::{Matrix3, Matrix6, Vector3};
use serde::Serialize;
use std::f64::consts::TAU;
use std::path::Path;

/// Settings of a nonlinear run.
#[derive(Debug, Clone, Default)]
pub struct NonlinearOptions {
    /// Speed profile, step, rho_inf, loads and plots as for the linear run-up.
    pub runup: RunupOptions,
    /// Connectors evaluated nonlinearly besides those marked `nonlinear = true`.
    pub nonlinear_connectors: Vec<String>,
    /// Force the spin to follow the profile even when the model has a drive.
    pub prescribed_speed: bool,
    /// Start with the speed at the profile's start and the response at rest (default), or
    /// additionally with the modal velocity of an impulse (N s) at a sensor point along
    /// its direction (free decay).
    pub impulse: Option<(String, f64)>,
    /// Override of `nonlinear.f_cut_hz`.
    pub f_cut_hz: Option<f64>,
    /// An external force pulse (hammer impact) at a sensor point along its direction.
    pub pulse: Option<ForcePulse>,
    /// Output sample interval (s); default the step times floor(1 / (4 f_max h)).
    pub dt_out: Option<f64>,
    /// Attachments ("part.interface" or a rigid body) held to ground by stiff ties (static
    /// virtual experiments: the chuck in a vice), with their static modes in the basis.
    pub holds: Vec<String>,
}

/// A hammer impact: F(t) = peak sin^2(pi (t - t0) / width) for t0 <= t <= t0 + width, at the
/// point of sensor `sensor` along its direction.
#[derive(Debug, Clone, PartialEq)]
pub struct ForcePulse {
    /// Sensor whose point and direction take the force.
    pub sensor: String,
    /// Peak force (N).
    pub peak_n: f64,
    /// Pulse duration (s).
    pub width_s: f64,
    /// Start (s).
    pub t0_s: f64,
}

impl ForcePulse {
    /// Force (N) at time t.
    pub fn at(&self, t: f64) -> f64 {
        let x = (t - self.t0_s) / self.width_s;
        if (0.0..=1.0).contains(&x) { self.peak_n * (std::f64::consts::PI * x).sin().powi(2) } else { 0.0 }
    }
}


/// Penalty stiffness of a hold (N/m) and its rotational counterpart (N m/rad).
const HOLD_K: f64 = 1.0e10;
const HOLD_KR: f64 = 1.0e8;

/// A connector evaluated on the motion: its law and relative kinematics on the basis.
struct NlConnector {
    name: String,
    law: Box<dyn Connector>,
    /// Relative state d = L z (6 x m).
    l: Mat<f64>,
    /// Load of the last evaluation (for diagnosis), generalized on the basis.
    last_load: Vec<f64>,
    last_state: crate::connectors::ConnectorStateFlags,
}

/// One node pair of a contact set on the basis.
struct NlPair {
    law: crate::connectors::chuck_contact::PairLaw,
    /// du = l z: three rows of length m.
    l: [Vec<f64>; 3],
    /// n^T l: the gap change on the basis (an open surface pair is skipped on one dot product).
    ln: Vec<f64>,
    node: Vector3<f64>,
    /// |force| of the last evaluation (N).
    last_force: f64,
    last_state: crate::connectors::ConnectorStateFlags,
}

/// A node-to-surface contact set (`chuck_contact`) evaluated pair by pair.
struct NlContact {
    name: String,
    pairs: Vec<NlPair>,
    /// Generalized load of the last evaluation.
    last_load: Vec<f64>,
    /// Pair states over the accepted steps.
    hist: ContactHistory,
    /// Pin of each pair (seat pairs only), from the pairs' angular positions about the clamp axis.
    pin_of: Vec<Option<usize>>,
}

/// Pair states of a contact set over the accepted steps of a run (runup.json `contact`): when
/// the pins lifted off their seats, how far the bit rolled into the bore, how much slipped.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ContactHistory {
    /// Connector name.
    pub name: String,
    /// Accepted steps.
    pub steps: usize,
    /// Seat pairs of the set.
    pub seat_pairs: usize,
    /// Steps with every seat closed (the pins clamped).
    pub steps_all_seats_closed: usize,
    /// Fewest closed seats in a step, and the first time it happened (s).
    pub min_seats_closed: usize,
    /// Time of the first step with the fewest closed seats (s).
    pub min_seats_closed_at_s: f64,
    /// First and last time a seat was open (s); None if the pins never lifted off.
    pub seat_open_from_s: Option<f64>,
    /// Last time a seat was open (s).
    pub seat_open_until_s: Option<f64>,
    /// Most surface pairs (bore, socket flanks) closed in a step, and when (s).
    pub max_surface_closed: usize,
    /// Time of the first step with the most closed surface pairs (s).
    pub max_surface_closed_at_s: f64,
    /// Steps with at least one slipping pair.
    pub steps_with_slip: usize,
    /// Pins found among the seat pairs (clusters of seat nodes by angle about the clamp axis).
    pub pins: usize,
    /// Most pins lifted off at once (a pin is lifted when every seat pair of it is open: the
    /// clamp no longer holds it, the bit tilts about the other pins).
    pub max_pins_lifted: usize,
    /// Steps with at least one pin lifted.
    pub steps_pin_lifted: usize,
    /// First and last time a pin was lifted (s); None if the clamp held every pin.
    pub pin_lifted_from_s: Option<f64>,
    /// Last time a pin was lifted (s).
    pub pin_lifted_until_s: Option<f64>,
    /// (time, pins lifted) at every change of the lifted count (for the chuck events).
    #[serde(skip)]
    pub pin_timeline: Vec<(f64, usize)>,
}

impl ContactHistory {
    fn record(&mut self, t: f64, seats_closed: usize, surface_closed: usize, slipping: usize) {
        if self.steps == 0 || seats_closed < self.min_seats_closed {
            self.min_seats_closed = seats_closed;
            self.min_seats_closed_at_s = t;
        }
        if surface_closed > self.max_surface_closed {
            self.max_surface_closed = surface_closed;
            self.max_surface_closed_at_s = t;
        }
        self.steps += 1;
        if seats_closed == self.seat_pairs {
            self.steps_all_seats_closed += 1;
        } else {
            self.seat_open_from_s.get_or_insert(t);
            self.seat_open_until_s = Some(t);
        }
        self.steps_with_slip += usize::from(slipping > 0);
    }

    fn record_pins(&mut self, t: f64, lifted: usize) {
        if self.pin_timeline.last().map(|x| x.1) != Some(lifted) && !(self.pin_timeline.is_empty() && lifted == 0) {
            self.pin_timeline.push((t, lifted));
        }
        self.max_pins_lifted = self.max_pins_lifted.max(lifted);
        if lifted > 0 {
            self.steps_pin_lifted += 1;
            self.pin_lifted_from_s.get_or_insert(t);
            self.pin_lifted_until_s = Some(t);
        }
    }
}

/// Pins of a contact set: the seat pairs grouped by their angle about the clamp axis (the
/// normal of the seats) around the seat nodes' centroid; a gap of more than 20 degrees between
/// neighbouring angles starts a new pin.
fn pins_of_seats(pairs: &[NlPair]) -> (Vec<Option<usize>>, usize) {
    use crate::connectors::chuck_contact::PairKind;
    let seats: Vec<usize> = (0..pairs.len()).filter(|&i| pairs[i].law.kind == PairKind::Seat).collect();
    let mut pin_of = vec![None; pairs.len()];
    if seats.is_empty() {
        return (pin_of, 0);
    }
    let e = pairs[seats[0]].law.normal.normalize();
    let c = seats.iter().map(|&i| pairs[i].node).sum::<Vector3<f64>>() / seats.len() as f64;
    // Any unit vector normal to e.
    let a = if e.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = (a - e * e.dot(&a)).normalize();
    let w = e.cross(&u);
    let mut ang: Vec<(f64, usize)> = seats
        .iter()
        .map(|&i| {
            let d = pairs[i].node - c;
            (d.dot(&w).atan2(d.dot(&u)), i)
        })
        .collect();
    ang.sort_by(|x, y| x.0.total_cmp(&y.0));
    let gap = 20f64.to_radians();
    let mut pin = 0usize;
    let mut first_break = None;
    for k in 0..ang.len() {
        if k > 0 && ang[k].0 - ang[k - 1].0 > gap {
            pin += 1;
            first_break.get_or_insert(k);
        }
        pin_of[ang[k].1] = Some(pin);
    }
    let mut n = pin + 1;
    // The cluster that wraps through +-pi is one pin.
    if n > 1 && ang[0].0 + 2.0 * std::f64::consts::PI - ang[ang.len() - 1].0 <= gap {
        for v in pin_of.iter_mut().flatten() {
            if *v == pin {
                *v = 0;
            }
        }
        n -= 1;
    }
    (pin_of, n)
}

impl NlContact {
    /// True when a surface pair (no clip spring) is open at z: it carries no load and no
    /// tangent, so its law need not be evaluated.
    fn open(p: &NlPair, z: &[f64]) -> bool {
        p.law.kind == crate::connectors::chuck_contact::PairKind::Surface && p.law.gap0 + p.ln.iter().zip(z).map(|(a, b)| a * b).sum::<f64>() >= 0.0
    }

    fn rel(p: &NlPair, z: &[f64], zd: &[f64]) -> RelativeState {
        let mut du = Vector3::zeros();
        let mut v = Vector3::zeros();
        for r in 0..3 {
            let row = &p.l[r];
            let (mut a, mut b) = (0.0, 0.0);
            for j in 0..row.len() {
                a += row[j] * z[j];
                b += row[j] * zd[j];
            }
            du[r] = a;
            v[r] = b;
        }
        RelativeState { du, dtheta: Vector3::zeros(), v, w: Vector3::zeros() }
    }
}

/// Pair states of a contact set in the last evaluation.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ContactState {
    /// Connector name.
    pub name: String,
    /// Seat pairs (pins on their seats) and how many are closed / slipping.
    pub seat_pairs: usize,
    /// Closed seat pairs.
    pub seats_closed: usize,
    /// Slipping seat pairs.
    pub seats_slipping: usize,
    /// Surface pairs (bore, socket flanks).
    pub surface_pairs: usize,
    /// Closed surface pairs.
    pub surface_closed: usize,
    /// Slipping surface pairs.
    pub surface_slipping: usize,
}

/// The drive: motor through a torsional spring-damper to the commanded angle.
struct DriveTerm {
    name: String,
    k: f64,
    c: f64,
    /// Motor spin per reference spin.
    ratio: f64,
    /// Motor spin rotation (elastic) on the basis.
    row: Vec<f64>,
}

/// The reduced nonlinear system; implements [`DynamicProblem`] on q = [z, theta] (theta only
/// with a free spin).
pub struct NonlinearProblem {
    m: usize,
    free: bool,
    k0: Mat<f64>,
    c0: Mat<f64>,
    g: Mat<f64>,
    kw: Mat<f64>,
    conns: Vec<NlConnector>,
    contacts: Vec<NlContact>,
    drive: Option<DriveTerm>,
    loads: Vec<RotatingLoad>,
    load_info: Vec<super::runup::LoadInfo>,
    /// Spin inertia of the tree on the reference angle (kg m^2).
    pub j_spin: f64,
    drag: [f64; 3],
    profile: Profile,
    /// Angle lag of the start: theta(0) = -lag0 so the drive balances drag and acceleration.
    lag0: f64,
    /// Reduced basis (n x m), M-orthonormal, M-orthogonal to the rigid spin.
    pub basis: Mat<f64>,
    /// Frequencies of the basis vectors on the linearized system (Hz).
    pub basis_hz: Vec<f64>,
    /// Modes at rest and static modes in the basis (before orthonormalization).
    pub counts: [usize; 2],
    /// psi^T K psi / psi^T M psi of the rigid spin field (1/s^2): zero for a consistent tree.
    pub spin_stiffness_check: f64,
    scratch: Vec<f64>,
    /// External force pulse and its modal row.
    pulse: Option<(ForcePulse, Vec<f64>)>,
}

fn dense_of(a: &SparseColMat<usize, f64>, t: &Mat<f64>) -> Mat<f64> {
    a * t
}

fn sparse_add(a: &SparseColMat<usize, f64>, b: &SparseColMat<usize, f64>, sb: f64) -> anyhow::Result<SparseColMat<usize, f64>> {
    let n = a.nrows();
    let mut t = Vec::new();
    for (x, s) in [(a, 1.0), (b, sb)] {
        for j in 0..n {
            for (i, v) in x.row_idx_of_col(j).zip(x.val_of_col(j)) {
                t.push(Triplet::new(i, j, s * v));
            }
        }
    }
    SparseColMat::try_new_from_triplets(n, n, &t).map_err(|e| anyhow::anyhow!("nonlinear basis: {e:?}"))
}

/// The rigid spin field psi of the kinematic tree per unit reference angle: every frame g
/// turns by its relative speed ratio about its own axis through its origin, a body inherits
/// the motions of all its ancestors. Modal coordinates of parts are zero.
pub fn spin_field(model: &SystemModel) -> Vec<f64> {
    let rr = model.reference_ratio();
    let rr = if rr != 0.0 { rr } else { 1.0 };
    let chain = |f: Option<usize>| -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let mut out = Vec::new();
        let mut g = f;
        while let Some(i) = g {
            let fr = &model.frames[i];
            if let Some(e) = fr.spin_axis {
                out.push((e * fr.speed_ratio / rr, fr.origin));
            }
            g = fr.parent;
        }
        out
    };
    let field = |ch: &[(Vector3<f64>, Vector3<f64>)], x: Vector3<f64>| -> (Vector3<f64>, Vector3<f64>) {
        let mut u = Vector3::zeros();
        let mut th = Vector3::zeros();
        for (w, o) in ch {
            u += w.cross(&(x - o));
            th += w;
        }
        (u, th)
    };
    let mut q = vec![0.0; model.ndof];
    for p in &model.parts {
        let ch = chain(p.frame);
        if ch.is_empty() {
            continue;
        }
        for i in &p.se.interfaces {
            if i.kind == CouplingKind::Nodes {
                for (k, &n) in i.nodes.iter().enumerate() {
                    let (u, _) = field(&ch, p.to_system(p.mesh.coords[n]));
                    for d in 0..3 {
                        q[p.offset + i.dofs[3 * k + d]] = u[d];
                    }
                }
            } else {
                let (u, th) = field(&ch, p.to_system(i.reference_point));
                for d in 0..3 {
                    q[p.offset + i.dofs[d]] = u[d];
                    q[p.offset + i.dofs[3 + d]] = th[d];
                }
            }
        }
    }
    for r in &model.rigid {
        let ch = chain(r.frame);
        let (u, th) = field(&ch, r.centre);
        for d in 0..3 {
            q[r.offset + d] = u[d];
            q[r.offset + 3 + d] = th[d];
        }
    }
    q
}

/// Six unit resultant loads of a contact set spread over its pairs (forces F/N per pair along
/// x, y, z; moments as forces e x (x_k - c) / sum |x_k - c|^2 about the pairs' centroid c),
/// as system load vectors sum_k C_k^T f_k (n x 6).
fn contact_resultant_loads(cs: &super::model::NodeContactSet, n: usize) -> Mat<f64> {
    let np = cs.pairs.len().max(1) as f64;
    let c = cs.pairs.iter().map(|p| p.node).sum::<Vector3<f64>>() / np;
    let s2: f64 = cs.pairs.iter().map(|p| (p.node - c).norm_squared()).sum::<f64>().max(1e-300);
    let mut out = Mat::<f64>::zeros(n, 6);
    for p in &cs.pairs {
        for i in 0..6 {
            let f = if i < 3 {
                let mut e = Vector3::zeros();
                e[i] = 1.0 / np;
                e
            } else {
                let mut e = Vector3::zeros();
                e[i - 3] = 1.0;
                e.cross(&(p.node - c)) / s2
            };
            for (d, cm) in &p.blocks {
                let g = cm.transpose() * f;
                for r in 0..3 {
                    out[(d[r], i)] += g[r];
                }
            }
        }
    }
    out
}

/// tgt += l^T b l with b the 3x3 translational block of a pair's 6x6 tangent (a rank-3
/// update, column by column on contiguous slices).
fn add_pair_tangent(mat: &Matrix6<f64>, l: &[Vec<f64>; 3], mut tgt: MatMut<'_, f64>) {
    let b3 = mat.fixed_view::<3, 3>(0, 0);
    if b3.iter().all(|x| *x == 0.0) {
        return;
    }
    let m = l[0].len();
    let (l0, l1, l2) = (&l[0][..m], &l[1][..m], &l[2][..m]);
    for j in 0..m {
        let lj = [l0[j], l1[j], l2[j]];
        let b: [f64; 3] = std::array::from_fn(|r| b3[(r, 0)] * lj[0] + b3[(r, 1)] * lj[1] + b3[(r, 2)] * lj[2]);
        if b == [0.0; 3] {
            continue;
        }
        match tgt.as_mut().col_mut(j).try_as_col_major_mut() {
            Some(col) => {
                let col = &mut col.as_slice_mut()[..m];
                for i in 0..m {
                    col[i] += l0[i] * b[0] + l1[i] * b[1] + l2[i] * b[2];
                }
            }
            None => {
                for i in 0..m {
                    tgt[(i, j)] += l0[i] * b[0] + l1[i] * b[1] + l2[i] * b[2];
                }
            }
        }
    }
}

fn mdot(a: &Mat<f64>, x: &[f64], out: &mut [f64]) {
    // out += A x
    for j in 0..a.ncols() {
        let xj = x[j];
        if xj == 0.0 {
            continue;
        }
        for i in 0..a.nrows() {
            out[i] += a[(i, j)] * xj;
        }
    }
}

impl NonlinearProblem {
    /// Build from a solved (linearized) system. `solved` is borrowed mutably only to compute
    /// the rotating loads on the new basis; it is unchanged on return.
    pub fn build(solved: &mut Solved, opts: &NonlinearOptions) -> anyhow::Result<NonlinearProblem> {
        let file = solved.model.file.clone();
        let ferr = |m: String| -> anyhow::Error { InputError::in_file(&file, m).into() };
        let model = &solved.model;
        let n = model.ndof;
        for c in &opts.nonlinear_connectors {
            if !model.placements.iter().any(|p| &p.name == c) && !model.contacts.iter().any(|p| &p.name == c) {
                let known: Vec<&str> = model.placements.iter().map(|p| p.name.as_str()).chain(model.contacts.iter().map(|p| p.name.as_str())).collect();
                return Err(ferr(format!("--nonlinear-connectors: '{c}' is not a connector with a law of its own (those are {known:?})")));
            }
        }
        let active = |name: &str| model.connectors.iter().any(|c| c.name == name && c.in_variant(&model.variant) && !solved.sys.disabled.contains(&c.name));
        // The drive (at most one) and the nonlinear connectors.
        let mut drive_p = None;
        let mut nl = Vec::new();
        for p in &model.placements {
            if !active(&p.name) {
                continue;
            }
            if let PlacedLaw::Spec(ConnectorSpec::Drive(d)) = &p.law {
                if drive_p.is_some() {
                    return Err(ferr(format!("connector '{}': a second drive; the nonlinear run-up has one spin DOF", p.name)));
                }
                drive_p = Some((p, d.clone()));
                continue;
            }
            if p.nonlinear || opts.nonlinear_connectors.contains(&p.name) {
                if let PlacedLaw::Spec(ConnectorSpec::Contact(_)) = &p.law {
                    return Err(ferr(format!("connector '{}': law 'contact' on single nodes is not evaluated by the nonlinear run-up yet", p.name)));
                }
                nl.push(p);
            }
        }
        let nl_contacts: Vec<&super::model::NodeContactSet> = model.contacts.iter().filter(|c| active(&c.name) && (c.nonlinear || opts.nonlinear_connectors.contains(&c.name))).collect();
        let free = drive_p.is_some() && !opts.prescribed_speed;
        let mut names = std::collections::HashMap::new();
        for (i, p) in model.parts.iter().enumerate() {
            names.insert(p.name.clone(), super::model::BodyRef::Part(i));
        }
        for (i, r) in model.rigid.iter().enumerate() {
            names.insert(r.name.clone(), super::model::BodyRef::Rigid(i));
        }
        let mut extra = Vec::new();
        for h in &opts.holds {
            let b = model.attachment(h, &names, &format!("hold '{h}'"), "attachment")?;
            let a = Attachment { body: super::model::BodyRef::Ground, dofs: None, node: Vector3::zeros() };
            extra.push(super::model::ConnectorPlacement {
                name: format!("hold {h}"),
                law_name: "tie".into(),
                law: PlacedLaw::Diagonal { k: [HOLD_K, HOLD_K, HOLD_K, HOLD_KR, HOLD_KR, HOLD_KR], c: [0.0; 6] },
                a,
                b,
                at: b.node,
                rc: Matrix3::identity(),
                nonlinear: true,
            });
        }
        nl.extend(extra.iter());
        // Modes at rest up to the cutoff.
        let fmax = model.spec.analysis.f_max_hz;
        let f_cut = opts.f_cut_hz.or(model.spec.nonlinear.f_cut_hz).unwrap_or(2.5 * fmax);
        if !(f_cut.is_finite() && f_cut > 0.0) {
            return Err(ferr(format!("nonlinear.f_cut_hz = {f_cut} must be > 0 Hz")));
        }
        let phi = &solved.basis.phi;
        let keep: Vec<usize> = (0..phi.ncols()).filter(|&j| solved.basis.frequencies_hz.get(j).is_some_and(|f| *f <= f_cut)).collect();
        // Static modes: (K + sigma M)^-1 L^T e_i per nonlinear connector (the shift keeps a
        // free spin or a floating body solvable; it is far below every elastic mode).
        let lrows: Vec<Vec<(usize, [f64; 6])>> = nl.iter().map(|p| super::model::relative_rows(&p.a, &p.b, p.at, &p.rc)).collect();
        // Per contact set: unit resultant loads (3 forces, 3 moments about the pairs' centroid)
        // spread over its pairs, solved with the set tied (local compliance) and with it
        // removed (the core bit's rigid motion relative to the chuck: lift-off, tilt, slip).
        let contact_loads: Vec<Mat<f64>> = nl_contacts.iter().map(|cs| contact_resultant_loads(cs, n)).collect();
        let nsc = contact_loads.iter().map(|l| 2 * l.ncols()).sum::<usize>();
        let ns = 6 * nl.len() + nsc;
        let mut cols = Mat::<f64>::zeros(n, keep.len() + ns);
        for (c, &j) in keep.iter().enumerate() {
            for i in 0..n {
                cols[(i, c)] = phi[(i, j)];
            }
        }
        if ns > 0 {
            let sigma = (TAU * 1.0f64).powi(2);
            let a = sparse_add(&solved.sys.k, &solved.sys.m, sigma)?;
            let sym = crate::eigen::factor::SymbolicFactor::analyze(a.symbolic())?;
            let fac = crate::eigen::factor::SymFactor::auto(&sym, a.as_ref())?;
            let mut rhs = Mat::<f64>::zeros(n, 6 * nl.len() + nsc / 2);
            let mut col = 6 * nl.len();
            for ld in &contact_loads {
                for j in 0..ld.ncols() {
                    for i in 0..n {
                        rhs[(i, col + j)] = ld[(i, j)];
                    }
                }
                col += ld.ncols();
            }
            for (ci, rows) in lrows.iter().enumerate() {
                for &(dof, l) in rows {
                    for k in 0..6 {
                        rhs[(dof, 6 * ci + k)] += l[k];
                    }
                }
            }
            fac.solve_in_place(rhs.as_mut());
            for j in 0..rhs.ncols() {
                for i in 0..n {
                    cols[(i, keep.len() + j)] = rhs[(i, j)];
                }
            }
            let mut col = keep.len() + rhs.ncols();
            for (cs, ld) in nl_contacts.iter().zip(&contact_loads) {
                let el = model.connectors.iter().find(|c| c.name == cs.name).ok_or_else(|| ferr(format!("connector '{}': its linear element is missing", cs.name)))?;
                let mut t = Vec::new();
                for (i, &di) in el.dofs.iter().enumerate() {
                    for (j, &dj) in el.dofs.iter().enumerate() {
                        if el.k[(i, j)] != 0.0 {
                            t.push(Triplet::new(di, dj, -el.k[(i, j)]));
                        }
                    }
                }
                let kel = SparseColMat::try_new_from_triplets(n, n, &t).map_err(|e| anyhow::anyhow!("nonlinear basis: {e:?}"))?;
                let kfree = sparse_add(&a, &kel, 1.0)?;
                let symf = crate::eigen::factor::SymbolicFactor::analyze(kfree.symbolic())?;
                let facf = crate::eigen::factor::SymFactor::auto(&symf, kfree.as_ref())?;
                let mut r2 = ld.clone();
                facf.solve_in_place(r2.as_mut());
                for j in 0..r2.ncols() {
                    for i in 0..n {
                        cols[(i, col + j)] = r2[(i, j)];
                    }
                }
                col += r2.ncols();
            }
        }
        // M-orthogonal to the rigid spin.
        let psi = spin_field(model);
        let psi_m = Mat::<f64>::from_fn(n, 1, |i, _| psi[i]);
        let mpsi = dense_of(&solved.sys.m, &psi_m);
        let j_spin: f64 = (0..n).map(|i| psi[i] * mpsi[(i, 0)]).sum();
        let kpsi = dense_of(&solved.sys.k, &psi_m);
        let psi_k: f64 = (0..n).map(|i| psi[i] * kpsi[(i, 0)]).sum();
        if j_spin > 0.0 {
            for c in 0..cols.ncols() {
                let s: f64 = (0..n).map(|i| mpsi[(i, 0)] * cols[(i, c)]).sum::<f64>() / j_spin;
                for i in 0..n {
                    cols[(i, c)] -= s * psi[i];
                }
            }
        }
        // M-orthonormalize (dropping dependent directions), then diagonalize K. Static modes
        // are tiny (1/k): scale every column to unit M-norm first.
        let mt = dense_of(&solved.sys.m, &cols);
        for c in 0..cols.ncols() {
            let s: f64 = (0..n).map(|i| cols[(i, c)] * mt[(i, c)]).sum();
            if s > 0.0 {
                let f = 1.0 / s.sqrt();
                for i in 0..n {
                    cols[(i, c)] *= f;
                }
            }
        }
        let mt = dense_of(&solved.sys.m, &cols);
        let mr = cols.transpose() * &mt;
        let (lam, v) = crate::eigen::dense::symmetric_eigen(mr.as_ref())?;
        let lmax = lam.iter().cloned().fold(0.0f64, f64::max);
        let good: Vec<usize> = (0..lam.len()).filter(|&i| lam[i] > 1e-10 * lmax).collect();
        let t2 = Mat::<f64>::from_fn(cols.ncols(), good.len(), |i, j| v[(i, good[j])] / lam[good[j]].sqrt());
        let b1 = &cols * &t2;
        let kt = dense_of(&solved.sys.k, &b1);
        let kr = b1.transpose() * &kt;
        let (lk, w) = crate::eigen::dense::symmetric_eigen(kr.as_ref())?;
        let basis = &b1 * &w;
        let m = basis.ncols();
        let basis_hz: Vec<f64> = lk.iter().map(|&l| l.max(0.0).sqrt() / TAU).collect();
        // Linear part: everything minus the nonlinear connectors and the drive.
        let kb = dense_of(&solved.sys.k, &basis);
        let mut k0 = basis.transpose() * &kb;
        let cb = dense_of(&solved.sys.c, &basis);
        let mut c0 = basis.transpose() * &cb;
        let removed: Vec<&str> = nl.iter().map(|p| p.name.as_str()).chain(drive_p.iter().map(|p| p.0.name.as_str())).chain(nl_contacts.iter().map(|c| c.name.as_str())).collect();
        for el in model.connectors.iter().filter(|c| removed.contains(&c.name.as_str())) {
            let bs = Mat::<f64>::from_fn(el.dofs.len(), m, |i, j| basis[(el.dofs[i], j)]);
            k0 -= bs.transpose() * (&el.k * &bs);
            c0 -= bs.transpose() * (&el.c * &bs);
        }
        // Speed terms of the spinning bodies.
        let mut g = Mat::<f64>::zeros(m, m);
        let mut kw = Mat::<f64>::zeros(m, m);
        for s in &solved.sys.spin {
            let p = basis.subrows(s.offset, s.g.nrows());
            g += (p.transpose() * (&*s.g * p)) * faer::Scale(s.ratio);
            if let Some(k) = &s.kw {
                kw += (p.transpose() * (&**k * p)) * faer::Scale(s.ratio * s.ratio);
            }
        }
        // Connectors.
        let mut conns = Vec::new();
        for (p, rows) in nl.iter().zip(&lrows) {
            let law: Box<dyn Connector> = match &p.law {
                PlacedLaw::Spec(cs) => cs.build(&p.name).map_err(&ferr)?,
                PlacedLaw::Diagonal { k, c } => Box::new(crate::connectors::linear::SpringDamper::new(&p.name, *k, *c, [0.0; 6], [0.0; 3]).map_err(&ferr)?),
            };
            let mut l = Mat::<f64>::zeros(6, m);
            for &(dof, lc) in rows {
                for r in 0..6 {
                    if lc[r] != 0.0 {
                        for j in 0..m {
                            l[(r, j)] += lc[r] * basis[(dof, j)];
                        }
                    }
                }
            }
            conns.push(NlConnector { name: p.name.clone(), law, l, last_load: vec![0.0; m], last_state: Default::default() });
        }
        let mut contacts = Vec::new();
        for cs in &nl_contacts {
            let pairs: Vec<NlPair> = cs
                .pairs
                .iter()
                .map(|p| {
                    let mut l = [vec![0.0; m], vec![0.0; m], vec![0.0; m]];
                    for (d, c) in &p.blocks {
                        for (r, lr) in l.iter_mut().enumerate() {
                            for s in 0..3 {
                                let cv = c[(r, s)];
                                if cv != 0.0 {
                                    for j in 0..m {
                                        lr[j] += cv * basis[(d[s], j)];
                                    }
                                }
                            }
                        }
                    }
                    let nv = p.law.normal.normalize();
                    let ln = (0..m).map(|j| nv.x * l[0][j] + nv.y * l[1][j] + nv.z * l[2][j]).collect();
                    NlPair { law: p.law.clone(), l, ln, node: p.node, last_force: 0.0, last_state: Default::default() }
                })
                .collect();
            let seat_pairs = cs.pairs.iter().filter(|p| p.law.kind == crate::connectors::chuck_contact::PairKind::Seat).count();
            let (pin_of, pins) = pins_of_seats(&pairs);
            let hist = ContactHistory { name: cs.name.clone(), seat_pairs, pins, ..Default::default() };
            contacts.push(NlContact { name: cs.name.clone(), pairs, last_load: vec![0.0; m], hist, pin_of });
        }
        let mut spin_k_drive = 0.0;
        let drive = match &drive_p {
            None => None,
            Some((p, d)) => {
                let rows = super::model::relative_rows(&p.a, &p.b, p.at, &p.rc);
                let mut row = vec![0.0; m];
                for &(dof, lc) in &rows {
                    for j in 0..m {
                        row[j] += lc[5] * basis[(dof, j)];
                    }
                }
                // Spin of the motor per reference spin: the rigid field's relative rotation
                // about the drive axis.
                let ratio: f64 = rows.iter().map(|&(dof, lc)| lc[5] * psi[dof]).sum();
                if ratio.abs() < 1e-12 {
                    return Err(ferr(format!("connector '{}': the drive's body does not spin about the drive axis", p.name)));
                }
                spin_k_drive = d.k_torsion * ratio * ratio;
                Some(DriveTerm { name: p.name.clone(), k: d.k_torsion, c: d.c_torsion, ratio, row })
            }
        };
        // Rotating loads on the new basis (the shared code reads the basis of `solved`).
        let mut tmp = basis.clone();
        std::mem::swap(&mut solved.basis.phi, &mut tmp);
        let loads = super::runup::rotating_loads(solved, opts.runup.imbalance, opts.runup.tumble);
        std::mem::swap(&mut solved.basis.phi, &mut tmp);
        let (loads, load_info) = loads?;
        let model = &solved.model;
        let [db, dc] = model.spec.nonlinear.drag;
        let dreg = model.spec.nonlinear.drag_omega_reg;
        if !(db.is_finite() && dc.is_finite() && db >= 0.0 && dc >= 0.0 && dreg.is_finite() && dreg > 0.0) {
            return Err(ferr(format!("nonlinear: drag [{db}, {dc}] must be >= 0 and drag_omega_reg {dreg} > 0")));
        }
        let profile = profile_of(model, &opts.runup)?;
        let mut prob = NonlinearProblem {
            m,
            free,
            k0,
            c0,
            g,
            kw,
            conns,
            contacts,
            drive,
            loads,
            load_info,
            j_spin,
            drag: [db, dc, dreg],
            profile,
            lag0: 0.0,
            basis,
            basis_hz,
            counts: [keep.len(), ns],
            spin_stiffness_check: if j_spin > 0.0 { (psi_k - spin_k_drive) / j_spin } else { 0.0 },
            scratch: vec![0.0; m],
            pulse: None,
        };
        if let Some(p) = &opts.pulse {
            let i = model.sensors.iter().position(|x| x.name == p.sensor).ok_or_else(|| InputError::in_file(&model.file, format!("hammer: '{}' is not a sensor of the model", p.sensor)))?;
            if !(p.peak_n.is_finite() && p.width_s.is_finite() && p.width_s > 0.0 && p.t0_s.is_finite() && p.t0_s >= 0.0) {
                return Err(InputError::in_file(&model.file, format!("hammer: force {} N, width {} s, start {} s must be finite, width > 0", p.peak_n, p.width_s, p.t0_s)).into());
            }
            let row = super::linear::row_on_basis(&prob.basis, &model.sensors[i].row);
            prob.pulse = Some((p.clone(), row));
        }
        if let (true, Some(d)) = (free, &prob.drive) {
            let (w0, a0, _) = profile.at(0.0);
            let t_need = prob.drag_torque(w0).0 + j_spin * a0;
            prob.lag0 = t_need / (d.k * d.ratio * d.ratio);
        }
        Ok(prob)
    }

    /// Modal row of sensor `i` of the model (reading = row . z).
    pub fn sensor_row(&self, model: &SystemModel, i: usize) -> Vec<f64> {
        super::linear::row_on_basis(&self.basis, &model.sensors[i].row)
    }

    /// Modal coordinates.
    pub fn modes(&self) -> usize {
        self.m
    }

    /// True when the spin angle is a degree of freedom.
    pub fn free_spin(&self) -> bool {
        self.free
    }

    /// Names of the connectors evaluated nonlinearly.
    pub fn connector_names(&self) -> Vec<String> {
        self.conns.iter().map(|c| c.name.clone()).chain(self.contacts.iter().map(|c| c.name.clone())).collect()
    }

    /// Whether node-to-surface contact sets are evaluated (piecewise smooth residual).
    pub fn has_contacts(&self) -> bool {
        !self.contacts.is_empty()
    }

    /// Per contact set, the pair states over the accepted steps so far.
    pub fn contact_history(&self) -> Vec<ContactHistory> {
        self.contacts.iter().map(|c| c.hist.clone()).collect()
    }

    /// Per contact set, the pair states of the last evaluation.
    pub fn contact_states(&self) -> Vec<ContactState> {
        use crate::connectors::chuck_contact::PairKind;
        self.contacts
            .iter()
            .map(|c| {
                let mut st = ContactState { name: c.name.clone(), ..Default::default() };
                for p in &c.pairs {
                    let closed = !p.last_state.lifted_off;
                    let slip = p.last_state.slipping;
                    match p.law.kind {
                        PairKind::Seat => {
                            st.seat_pairs += 1;
                            st.seats_closed += usize::from(closed);
                            st.seats_slipping += usize::from(slip);
                        }
                        PairKind::Surface => {
                            st.surface_pairs += 1;
                            st.surface_closed += usize::from(closed);
                            st.surface_slipping += usize::from(slip);
                        }
                    }
                }
                st
            })
            .collect()
    }

    /// Name of the drive connector, if any.
    pub fn drive_name(&self) -> Option<&str> {
        self.drive.as_ref().map(|d| d.name.as_str())
    }

    fn drag_torque(&self, w: f64) -> (f64, f64) {
        let [b, c, reg] = self.drag;
        let t = (w / reg).tanh();
        (b * w + c * t, b + c / reg * (1.0 - t * t))
    }

    /// Spin angle, speed and acceleration: the DOF's when free, the profile's otherwise.
    fn spin(&self, t: f64, q: &[f64], v: &[f64], a: &[f64]) -> (f64, f64, f64) {
        if self.free {
            (q[self.m], v[self.m], a[self.m])
        } else {
            let (w, wd, th) = self.profile.at(t);
            (th, w, wd)
        }
    }

    /// Inertial coupling of the rotating loads: m(theta), m'(theta), m''(theta).
    fn coupling(&self, th: f64, out: [&mut [f64]; 3]) {
        let [m0, m1, m2] = out;
        m0.iter_mut().for_each(|x| *x = 0.0);
        m1.iter_mut().for_each(|x| *x = 0.0);
        m2.iter_mut().for_each(|x| *x = 0.0);
        for l in &self.loads {
            let r = l.ratio;
            let (s, c) = (r * th).sin_cos();
            for j in 0..self.m {
                let (u, w) = (l.u[j], l.w[j]);
                m0[j] += r * ((c - 1.0) * w - s * u);
                m1[j] += r * r * (-s * w - c * u);
                m2[j] += r * r * r * (-c * w + s * u);
            }
        }
    }

    /// Drive torque on the motor and its partial derivatives (theta, theta', z-row scale).
    fn drive_torque(&self, t: f64, z: &[f64], zd: &[f64], th: f64, w: f64) -> Option<f64> {
        let d = self.drive.as_ref()?;
        let (wc, _, thc) = self.profile.at(t);
        let ez: f64 = d.row.iter().zip(z).map(|(a, b)| a * b).sum();
        let ev: f64 = d.row.iter().zip(zd).map(|(a, b)| a * b).sum();
        Some(d.k * (d.ratio * (thc - self.lag0 - th) - ez) + d.c * (d.ratio * (wc - w) - ev))
    }

    /// Sensor rows on the basis.
    pub fn sensor_rows(&self, model: &SystemModel) -> Vec<Vec<f64>> {
        model.sensors.iter().map(|x| super::linear::row_on_basis(&self.basis, &x.row)).collect()
    }

    /// Commanded reference speed (rad/s) and angle at t.
    pub fn command(&self, t: f64) -> (f64, f64) {
        let (w, _, th) = self.profile.at(t);
        (w, th)
    }

    /// The starting state: (q0, v0).
    pub fn initial_state(&self) -> (Vec<f64>, Vec<f64>) {
        let nd = self.ndof();
        let mut q = vec![0.0; nd];
        let mut v = vec![0.0; nd];
        if self.free {
            q[self.m] = -self.lag0;
            v[self.m] = self.profile.at(0.0).0;
        }
        (q, v)
    }
}

fn profile_of(model: &SystemModel, opts: &RunupOptions) -> anyhow::Result<Profile> {
    let [lo, hi] = model.spec.operating.speed_range_rpm;
    let (from, to) = (opts.from_rpm.unwrap_or(lo), opts.to_rpm.unwrap_or(hi));
    if !(from.is_finite() && to.is_finite() && from >= 0.0 && to >= 0.0) {
        return Err(InputError::in_file(&model.file, format!("run-up: --from {from} and --to {to} rpm must be finite and >= 0")).into());
    }
    let k = TAU / 60.0;
    Ok(Profile { w0: from * k, w1: to * k, t_ramp: opts.duration_s })
}

impl DynamicProblem for NonlinearProblem {
    fn ndof(&self) -> usize {
        self.m + usize::from(self.free)
    }

    fn residual(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], r: &mut [f64]) {
        let m = self.m;
        let (z, zd, zdd) = (&q[..m], &v[..m], &a[..m]);
        let (th, w, wd) = self.spin(t, q, v, a);
        r.iter_mut().for_each(|x| *x = 0.0);
        let rz = &mut r[..m];
        rz.copy_from_slice(zdd);
        mdot(&self.k0, z, rz);
        mdot(&self.c0, zd, rz);
        let mut tmp = std::mem::take(&mut self.scratch);
        tmp.iter_mut().for_each(|x| *x = 0.0);
        mdot(&self.g, zd, &mut tmp);
        for i in 0..m {
            rz[i] += w * tmp[i];
        }
        tmp.iter_mut().for_each(|x| *x = 0.0);
        mdot(&self.kw, z, &mut tmp);
        for i in 0..m {
            rz[i] += w * w * tmp[i];
        }
        self.scratch = tmp;
        for cn in &mut self.conns {
            let mut d = [0.0; 6];
            let mut dv = [0.0; 6];
            for k in 0..6 {
                for j in 0..m {
                    d[k] += cn.l[(k, j)] * z[j];
                    dv[k] += cn.l[(k, j)] * zd[j];
                }
            }
            let out = cn.law.evaluate(&RelativeState::from_q(&d, &dv));
            let f = out.load();
            for j in 0..m {
                let s: f64 = (0..6).map(|k| cn.l[(k, j)] * f[k]).sum();
                cn.last_load[j] = s;
                rz[j] += s;
            }
            cn.last_state = out.state;
        }
        for cs in &mut self.contacts {
            cs.last_load.iter_mut().for_each(|x| *x = 0.0);
            for p in &mut cs.pairs {
                if NlContact::open(p, z) {
                    p.last_force = 0.0;
                    p.last_state = crate::connectors::ConnectorStateFlags { lifted_off: true, ..Default::default() };
                    continue;
                }
                let rel = NlContact::rel(p, z, zd);
                let out = p.law.evaluate(&rel);
                let f = out.force;
                p.last_force = f.norm();
                p.last_state = out.state;
                if f.x == 0.0 && f.y == 0.0 && f.z == 0.0 {
                    continue;
                }
                for r in 0..3 {
                    let (row, fr) = (&p.l[r], f[r]);
                    for j in 0..m {
                        cs.last_load[j] += row[j] * fr;
                    }
                }
            }
            for j in 0..m {
                rz[j] += cs.last_load[j];
            }
        }
        let mut m0 = vec![0.0; m];
        let mut m1 = vec![0.0; m];
        let mut m2 = vec![0.0; m];
        self.coupling(th, [&mut m0, &mut m1, &mut m2]);
        for j in 0..m {
            rz[j] += wd * m0[j] + w * w * m1[j];
        }
        if let Some((p, row)) = &self.pulse {
            let f = p.at(t);
            for j in 0..m {
                rz[j] -= row[j] * f;
            }
        }
        let td = self.drive_torque(t, z, zd, th, w);
        if let (Some(tq), Some(d)) = (td, &self.drive) {
            for j in 0..m {
                rz[j] -= d.row[j] * tq;
            }
        }
        if self.free {
            let mut rt = self.j_spin * wd + self.drag_torque(w).0;
            rt += (0..m).map(|j| m0[j] * zdd[j]).sum::<f64>();
            if let (Some(tq), Some(d)) = (td, &self.drive) {
                rt -= d.ratio * tq;
            }
            r[m] = rt;
        }
    }

    fn tangent(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], mut k: MatMut<'_, f64>, mut c: MatMut<'_, f64>, mut mm: MatMut<'_, f64>) {
        let m = self.m;
        let (z, zd, zdd) = (&q[..m], &v[..m], &a[..m]);
        let (th, w, wd) = self.spin(t, q, v, a);
        for j in 0..m {
            for i in 0..m {
                k[(i, j)] = self.k0[(i, j)] + w * w * self.kw[(i, j)];
                c[(i, j)] = self.c0[(i, j)] + w * self.g[(i, j)];
            }
            mm[(j, j)] = 1.0;
        }
        for cn in &self.conns {
            let mut d = [0.0; 6];
            let mut dv = [0.0; 6];
            for kk in 0..6 {
                for j in 0..m {
                    d[kk] += cn.l[(kk, j)] * z[j];
                    dv[kk] += cn.l[(kk, j)] * zd[j];
                }
            }
            let out = cn.law.evaluate(&RelativeState::from_q(&d, &dv));
            // L^T k6 L and L^T c6 L.
            let kl = Mat::<f64>::from_fn(6, m, |r, j| (0..6).map(|s| out.k[(r, s)] * cn.l[(s, j)]).sum());
            let cl = Mat::<f64>::from_fn(6, m, |r, j| (0..6).map(|s| out.c[(r, s)] * cn.l[(s, j)]).sum());
            for j in 0..m {
                for i in 0..m {
                    let (mut sk, mut sc) = (0.0, 0.0);
                    for r in 0..6 {
                        sk += cn.l[(r, i)] * kl[(r, j)];
                        sc += cn.l[(r, i)] * cl[(r, j)];
                    }
                    k[(i, j)] += sk;
                    c[(i, j)] += sc;
                }
            }
        }
        for cs in &self.contacts {
            for p in &cs.pairs {
                if NlContact::open(p, z) {
                    continue;
                }
                let rel = NlContact::rel(p, z, zd);
                let out = p.law.evaluate(&rel);
                add_pair_tangent(&out.k, &p.l, k.as_mut());
                add_pair_tangent(&out.c, &p.l, c.as_mut());
            }
        }
        if let Some(d) = &self.drive {
            for j in 0..m {
                for i in 0..m {
                    k[(i, j)] += d.k * d.row[i] * d.row[j];
                    c[(i, j)] += d.c * d.row[i] * d.row[j];
                }
            }
        }
        if !self.free {
            return;
        }
        let mut m0 = vec![0.0; m];
        let mut m1 = vec![0.0; m];
        let mut m2 = vec![0.0; m];
        self.coupling(th, [&mut m0, &mut m1, &mut m2]);
        let mut gz = vec![0.0; m];
        mdot(&self.g, zd, &mut gz);
        let mut kz = vec![0.0; m];
        mdot(&self.kw, z, &mut kz);
        for i in 0..m {
            k[(i, m)] += wd * m1[i] + w * w * m2[i];
            c[(i, m)] += gz[i] + 2.0 * w * kz[i] + 2.0 * w * m1[i];
            mm[(i, m)] += m0[i];
            mm[(m, i)] += m0[i];
        }
        k[(m, m)] += (0..m).map(|j| m1[j] * zdd[j]).sum::<f64>();
        mm[(m, m)] += self.j_spin;
        c[(m, m)] += self.drag_torque(w).1;
        if let Some(d) = &self.drive {
            // R_z -= row T, R_theta -= ratio T; dT/dtheta = -k ratio, dT/dz = -k row.
            for i in 0..m {
                k[(i, m)] += d.k * d.row[i] * d.ratio;
                k[(m, i)] += d.k * d.ratio * d.row[i];
                c[(i, m)] += d.c * d.row[i] * d.ratio;
                c[(m, i)] += d.c * d.ratio * d.row[i];
            }
            k[(m, m)] += d.k * d.ratio * d.ratio;
            c[(m, m)] += d.c * d.ratio * d.ratio;
        }
    }

    fn commit(&mut self, t: f64, q: &[f64], v: &[f64], _a: &[f64]) {
        let m = self.m;
        for cn in &mut self.conns {
            let mut d = [0.0; 6];
            let mut dv = [0.0; 6];
            for k in 0..6 {
                for j in 0..m {
                    d[k] += cn.l[(k, j)] * q[j];
                    dv[k] += cn.l[(k, j)] * v[j];
                }
            }
            cn.law.commit(&RelativeState::from_q(&d, &dv));
        }
        for cs in &mut self.contacts {
            let (mut seats, mut surf, mut slip) = (0, 0, 0);
            let mut pin_closed = vec![false; cs.hist.pins];
            for (ip, p) in cs.pairs.iter_mut().enumerate() {
                if NlContact::open(p, &q[..m]) {
                    p.law.commit(&NlContact::rel(p, &q[..m], &v[..m]));
                    continue;
                }
                let rel = NlContact::rel(p, &q[..m], &v[..m]);
                let st = p.law.evaluate(&rel).state;
                if !st.lifted_off {
                    if let Some(k) = cs.pin_of[ip] {
                        pin_closed[k] = true;
                    }
                    match p.law.kind {
                        crate::connectors::chuck_contact::PairKind::Seat => seats += 1,
                        crate::connectors::chuck_contact::PairKind::Surface => surf += 1,
                    }
                }
                slip += usize::from(st.slipping);
                p.law.commit(&rel);
            }
            cs.hist.record(t, seats, surf, slip);
            cs.hist.record_pins(t, pin_closed.iter().filter(|c| !**c).count());
        }
    }

    fn diagnose(&self, r: &[f64]) -> String {
        let worst = r.iter().position(|x| !x.is_finite()).or_else(|| r.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).map(|x| x.0));
        let Some(worst) = worst else { return "no DOFs".into() };
        let base = format!("DOF {worst}: residual {:.3e}", r[worst]);
        if worst == self.m {
            return format!("the spin DOF (reference angle): {base}");
        }
        let by = self
            .conns
            .iter()
            .filter(|c| c.last_load.get(worst).is_some_and(|x| x.is_finite()))
            .max_by(|a, b| a.last_load[worst].abs().total_cmp(&b.last_load[worst].abs()));
        let f = self.basis_hz.get(worst).copied().unwrap_or(f64::NAN);
        let by_contact = self.contacts.iter().filter(|c| c.last_load.get(worst).is_some_and(|x| x.is_finite())).max_by(|a, b| a.last_load[worst].abs().total_cmp(&b.last_load[worst].abs()));
        if let Some(cs) = by_contact {
            let conn_load = by.map(|c| c.last_load[worst].abs()).unwrap_or(0.0);
            if cs.last_load[worst].abs() >= conn_load && cs.last_load[worst] != 0.0 {
                let closed = cs.pairs.iter().filter(|p| !p.last_state.lifted_off).count();
                let slip = cs.pairs.iter().filter(|p| p.last_state.slipping).count();
                let pw = cs.pairs.iter().max_by(|a, b| a.last_force.total_cmp(&b.last_force));
                let pd = pw.map(|p| format!("; largest pair force {:.3e} N at the node ({:.4}, {:.4}, {:.4}) m, slipping {}", p.last_force, p.node.x, p.node.y, p.node.z, p.last_state.slipping)).unwrap_or_default();
                return format!("basis vector {worst} ({f:.1} Hz), largest connector load there from contact '{}' ({:.3e}; {closed} of {} pairs closed, {slip} slipping{pd}): {base}", cs.name, cs.last_load[worst], cs.pairs.len());
            }
        }
        match by {
            Some(c) => format!(
                "basis vector {worst} ({f:.1} Hz), largest connector load there from '{}' ({:.3e}; clearance {}, lift-off {}, slipping {}): {base}",
                c.name, c.last_load[worst], c.last_state.in_clearance, c.last_state.lifted_off, c.last_state.slipping
            ),
            None => format!("basis vector {worst} ({f:.1} Hz): {base}"),
        }
    }

    /// Kinetic energy (modal plus spin, without the small inertial coupling of the rotating
    /// loads) and the strain energy of the linear part only (the nonlinear connectors' is
    /// not tracked): a monitor, not a conservation check.
    fn energy(&self, t: f64, q: &[f64], v: &[f64]) -> Option<crate::dynamics::Energy> {
        let m = self.m;
        let kin = 0.5 * v[..m].iter().map(|x| x * x).sum::<f64>() + if self.free { 0.5 * self.j_spin * v[m] * v[m] } else { 0.0 };
        let _ = t;
        let mut kz = vec![0.0; m];
        mdot(&self.k0, &q[..m], &mut kz);
        let pot = 0.5 * (0..m).map(|i| q[i] * kz[i]).sum::<f64>();
        Some(crate::dynamics::Energy { kinetic: kin, potential: pot })
    }
}

/// Speed drop figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct SpeedDrop {
    /// Largest deficit commanded - actual reference speed (rpm).
    pub max_deficit_rpm: f64,
    /// Commanded reference speed there (rpm).
    pub at_command_rpm: f64,
    /// Time there (s).
    pub at_time_s: f64,
    /// Deficit at the end (rpm).
    pub final_deficit_rpm: f64,
}

/// Time histories and figures of a nonlinear run.
#[derive(Debug, Clone)]
pub struct NonlinearResult {
    /// The histories in the layout of the linear run-up (rpm and angle: the actual ones).
    pub run: RunupResult,
    /// Commanded reference speed (rpm) per sample.
    pub rpm_command: Vec<f64>,
    /// Speed drop.
    pub speed_drop: SpeedDrop,
    /// Why the run stopped early, if it did (results are kept up to there).
    pub failure: Option<String>,
    /// Integrator statistics.
    pub stats: crate::dynamics::Stats,
    /// Modal coordinates and connector count.
    pub info: serde_json::Value,
    /// Per contact set, its pair states over the run.
    pub contact: Vec<ContactHistory>,
}

/// Integrate the nonlinear run-up; no files written.
pub fn simulate(solved: &mut Solved, opts: &NonlinearOptions) -> anyhow::Result<NonlinearResult> {
    let mut prob = NonlinearProblem::build(solved, opts)?;
    let model = &solved.model;
    let file = &model.file;
    let ro = &opts.runup;
    let f_max = model.spec.analysis.f_max_hz;
    let (h, t_end) = super::runup::time_grid(model, ro)?;
    let decim = match opts.dt_out {
        Some(d) if d.is_finite() && d > 0.0 => (d / h).round().max(1.0),
        _ if f_max > 0.0 => ((1.0 / (4.0 * f_max)) / h).floor().max(1.0),
        _ => 1.0,
    };
    let dt_out = h * decim;
    let rows = prob.sensor_rows(model);
    let (q0, mut v0) = prob.initial_state();
    if let Some((sensor, p)) = &opts.impulse {
        let i = model.sensors.iter().position(|s| &s.name == sensor).ok_or_else(|| InputError::in_file(file, format!("impulse: '{sensor}' is not a sensor of the model")))?;
        for j in 0..prob.modes() {
            v0[j] += rows[i][j] * p;
        }
    }
    let rho_inf = if prob.has_contacts() {
        let r = model.spec.nonlinear.contact_rho_inf;
        if !(0.0..=1.0).contains(&r) {
            return Err(InputError::in_file(file, format!("nonlinear.contact_rho_inf = {r} must be in [0, 1]")).into());
        }
        r
    } else {
        ro.rho_inf
    };
    let mut io = Options::new(rho_inf, h, t_end)?;
    io.record_every = 0;
    io.record_states = false;
    // Contact makes the residual piecewise smooth: full Newton steps can cycle between
    // active sets, a damped step does not.
    io.newton.line_search = prob.has_contacts();
    let mut integ = Integrator::new(&mut prob, io, 0.0, &q0, &v0, None)?;
    let m = prob.modes();
    let free = prob.free_spin();
    let spin_of = |t: f64, q: &[f64], v: &[f64], pr: &Profile| -> (f64, f64) {
        if free {
            (q[m], v[m])
        } else {
            let (w, _, th) = pr.at(t);
            (th, w)
        }
    };
    let profile = prob.profile;
    let n_out = (t_end / dt_out).floor() as usize + 1;
    let mut sensors: Vec<Vec<f64>> = vec![Vec::with_capacity(n_out); rows.len()];
    let mut speed = Vec::with_capacity(n_out);
    let mut angle = Vec::with_capacity(n_out);
    let mut push = |q: &[f64], v: &[f64], t: f64, sensors: &mut Vec<Vec<f64>>| {
        for (y, r) in sensors.iter_mut().zip(&rows) {
            y.push(r.iter().zip(q).map(|(a, b)| a * b).sum());
        }
        let (th, w) = spin_of(t, q, v, &profile);
        angle.push(th);
        speed.push(w);
    };
    push(&q0, &v0, 0.0, &mut sensors);
    let (mut tp, mut qp, mut vp) = (0.0, q0.clone(), v0.clone());
    let mut next = 1usize;
    let res = integ.run_with_observer(&mut prob, &mut |st| {
        while next < n_out && (next as f64) * dt_out <= st.t + 1e-9 * dt_out {
            let ts = next as f64 * dt_out;
            let a = if st.t > tp { ((ts - tp) / (st.t - tp)).clamp(0.0, 1.0) } else { 1.0 };
            let q: Vec<f64> = qp.iter().zip(&st.q).map(|(x, y)| x + a * (y - x)).collect();
            let v: Vec<f64> = vp.iter().zip(&st.v).map(|(x, y)| x + a * (y - x)).collect();
            push(&q, &v, ts, &mut sensors);
            next += 1;
        }
        tp = st.t;
        qp.copy_from_slice(&st.q);
        vp.copy_from_slice(&st.v);
        true
    });
    let failure = match &res.status {
        Status::Failed(f) => Some(format!("nonlinear run-up of '{}': {f}", file.display())),
        _ => None,
    };
    let k_rpm = TAU / 60.0;
    let ns = speed.len();
    let rpm: Vec<f64> = speed.iter().map(|w| w / k_rpm).collect();
    let rpm_command: Vec<f64> = (0..ns).map(|i| profile.at(i as f64 * dt_out).0 / k_rpm).collect();
    let deficit: Vec<f64> = rpm_command.iter().zip(&rpm).map(|(a, b)| a - b).collect();
    let (imax, dmax) = deficit.iter().enumerate().fold((0, f64::NEG_INFINITY), |acc, (i, &d)| if d > acc.1 { (i, d) } else { acc });
    let speed_drop = SpeedDrop {
        max_deficit_rpm: if ns > 0 { dmax } else { 0.0 },
        at_command_rpm: rpm_command.get(imax).copied().unwrap_or(0.0),
        at_time_s: imax as f64 * dt_out,
        final_deficit_rpm: deficit.last().copied().unwrap_or(0.0),
    };
    let info_loads = prob.load_info.clone();
    let [from, to] = [profile.w0 / k_rpm, profile.w1 / k_rpm];
    let summary = RunupSummary {
        model: model.name.clone(),
        reference: model.frames[model.reference].name.clone(),
        rpm_range: [from, to],
        duration_s: ro.duration_s,
        hold_s: ro.hold_s,
        dt_s: h,
        dt_out_s: dt_out,
        rho_inf,
        modes: m,
        steps: res.stats.steps,
        steps_per_second: res.stats.steps_per_second(),
        newton_iterations_per_step: res.stats.newton_per_step(),
        integration_s: res.stats.wall_seconds,
        loads: info_loads,
        order_peaks: Vec::new(),
        whirl_order_peaks: Vec::new(),
        files: Vec::new(),
        units: "SI: time s, speed 1/min, angle rad, sensor readings m".into(),
    };
    let info = serde_json::json!({
        "modes_at_rest": prob.counts[0],
        "static_modes": prob.counts[1],
        "basis": m,
        "basis_max_hz": prob.basis_hz.iter().cloned().fold(0.0f64, f64::max),
        "free_spin": free,
        "spin_inertia_kg_m2": prob.j_spin,
        "spin_field_stiffness_1_s2": prob.spin_stiffness_check,
        "nonlinear_connectors": prob.connector_names(),
        "drive": prob.drive_name(),
        "refactorizations": res.stats.refactorizations,
        "step_cuts": res.stats.step_cuts,
        "line_search_cuts": res.stats.line_search_cuts,
    });
    let run = RunupResult { dt_out, rpm_ref: rpm, theta_ref: angle, sensor_names: model.sensors.iter().map(|x| x.name.clone()).collect(), sensors, z_end: res.state.q[..m].to_vec(), summary, nonlinear: true };
    Ok(NonlinearResult { run, rpm_command, speed_drop, failure, stats: res.stats.clone(), info, contact: prob.contact_history() })
}

/// Run the nonlinear run-up and write `out/` as the linear run-up does (runup.csv with the
/// actual speeds and angles, orders, waterfall, orbit, rpm) plus speed.png (commanded and
/// actual reference speed), speed_drop.png (their difference) and runup.json with
/// `steps_per_second`, `newton_per_step` and `speed_drop`. A run that failed part-way writes
/// what it has and then returns the failure as the error.
pub fn run_nonlinear_runup(solved: &mut Solved, opts: &NonlinearOptions, out: &Path) -> anyhow::Result<(RunupSummary, NonlinearResult)> {
    let res = simulate(solved, opts)?;
    let mut ro = opts.runup.clone();
    if res.failure.is_some() {
        // Order analysis of a truncated ramp would be misleading.
        ro.duration_s = 0.0;
    }
    let mut summary = super::runup::write_outputs(solved, &ro, &res.run, out)?;
    let n = res.rpm_command.len();
    let time: Vec<f64> = (0..n).map(|i| i as f64 * res.run.dt_out).collect();
    if opts.runup.plots && n > 1 {
        let name = &solved.model.frames[solved.model.reference].name;
        let p = out.join("speed.png");
        crate::plot::signal_plots::plot_rpm(&[("commanded", &time, &res.rpm_command), ("actual", &time, &res.run.rpm_ref)], &format!("{}: speed of '{name}' (nonlinear run-up)", solved.model.name), &p)?;
        summary.files.push(p.display().to_string());
        let deficit: Vec<f64> = res.rpm_command.iter().zip(&res.run.rpm_ref).map(|(a, b)| a - b).collect();
        let p = out.join("speed_drop.png");
        crate::plot::signal_plots::plot_rpm(&[("commanded - actual", &time, &deficit)], &format!("{}: speed deficit of '{name}'", solved.model.name), &p)?;
        summary.files.push(p.display().to_string());
    }
    let mut v = serde_json::to_value(&summary)?;
    if let Some(o) = v.as_object_mut() {
        o.insert("nonlinear".into(), serde_json::Value::Bool(true));
        o.insert("steps_per_second".into(), serde_json::json!(res.stats.steps_per_second()));
        o.insert("newton_per_step".into(), serde_json::json!(res.stats.newton_per_step()));
        o.insert("speed_drop".into(), serde_json::to_value(&res.speed_drop)?);
        if !res.contact.is_empty() {
            o.insert("contact".into(), serde_json::to_value(&res.contact)?);
            o.insert("chuck_events".into(), serde_json::to_value(super::chuck_events::chuck_events(&solved.model, &res))?);
        }
        o.insert("reduced_model".into(), res.info.clone());
        o.insert("failure".into(), res.failure.clone().map(serde_json::Value::String).unwrap_or(serde_json::Value::Null));
    }
    let p = out.join("runup.json");
    crate::atomic_write::write_atomic(&p, serde_json::to_string_pretty(&v)?.as_bytes()).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", p.display()))?;
    if let Some(f) = &res.failure {
        anyhow::bail!("{f} (results up to there written to {})", out.display());
    }
    Ok((summary, res))
}

/// Text summary of a nonlinear run-up for the terminal.
pub fn format_summary(s: &RunupSummary, r: &NonlinearResult) -> String {
    let mut t = format!(
        "{}: nonlinear run-up {:.0} -> {:.0} rpm ({}) in {} s (+{} s hold), dt {:.3e} s, {} basis vectors {}\n  {} steps in {:.2} s ({:.0} steps/s, {:.2} Newton iterations/step, {} factorizations, {} step cuts)\n  speed drop: largest deficit {:.1} rpm at {:.0} rpm commanded (t = {:.2} s)\n",
        s.model, s.rpm_range[0], s.rpm_range[1], s.reference, s.duration_s, s.hold_s, s.dt_s, s.modes, r.info,
        s.steps, s.integration_s, r.stats.steps_per_second(), r.stats.newton_per_step(), r.stats.refactorizations, r.stats.step_cuts,
        r.speed_drop.max_deficit_rpm, r.speed_drop.at_command_rpm, r.speed_drop.at_time_s
    );
    for p in &s.order_peaks {
        t += &format!("  {:<10} order {:<6.3} {:<12} peak {:.3e} {} at {:.0} rpm\n", p.label, p.order, p.sensor, p.peak_amplitude, p.unit, p.peak_rpm);
    }
    for p in &s.whirl_order_peaks {
        t += &format!("  {:<10} order {:<6.3} {:<24} peak {:.3e} {} at {:.0} rpm\n", p.label, p.order, p.sensor, p.peak_amplitude, p.unit, p.peak_rpm);
    }
    for f in &s.files {
        t += &format!("  wrote {f}\n");
    }
    t
}

/// Settings of a simulated hammer test.
#[derive(Debug, Clone)]
pub struct HammerOptions {
    /// Sensor whose point and direction take the hit.
    pub at: String,
    /// Peak forces (N), one run each (a nonlinear FRF changes with the force).
    pub forces_n: Vec<f64>,
    /// Pulse duration (s); default 0.25 / f_max.
    pub width_s: Option<f64>,
    /// Constant reference speed (rpm).
    pub rpm: f64,
    /// Record length (s).
    pub duration_s: f64,
    /// Time step (s); default 1 / (20 f_max).
    pub dt: Option<f64>,
    /// Connectors evaluated nonlinearly besides those marked in the file.
    pub nonlinear_connectors: Vec<String>,
    /// Time constant of the exponential window (s) on force and response (adds 1/tau to
    /// every decay rate); None: no window (the record must be long enough to decay).
    pub exp_tau_s: Option<f64>,
    /// Write PNGs.
    pub plots: bool,
}

/// Peak of one simulated FRF.
#[derive(Debug, Clone, Serialize)]
pub struct HammerPeak {
    /// Peak force of the hit (N).
    pub force_n: f64,
    /// Response sensor.
    pub sensor: String,
    /// Frequency of the largest |H1| between 2 Hz and f_max (Hz).
    pub peak_hz: f64,
    /// |H1| there (m/N).
    pub peak_m_per_n: f64,
}

/// Simulated hammer test: for every force a run at constant speed (no imbalance or tumble
/// loads) with a sin^2 pulse at the sensor point, the H1 FRF of every sensor against the
/// force (one hit, optional exponential window), and `out/`: hammer.json,
/// hammer_<F>N.csv, hammer_frf_<sensor>.png (one curve per force).
pub fn run_hammer(solved: &mut Solved, o: &HammerOptions, out: &Path) -> anyhow::Result<(Vec<HammerPeak>, serde_json::Value)> {
    let file = solved.model.file.clone();
    let f_max = solved.model.spec.analysis.f_max_hz;
    if !(f_max.is_finite() && f_max > 0.0) {
        return Err(InputError::in_file(&file, format!("hammer: analysis.f_max_hz = {f_max} must be > 0")).into());
    }
    if o.forces_n.is_empty() || o.forces_n.iter().any(|f| !(f.is_finite() && *f != 0.0)) {
        return Err(InputError::Entity(format!("hammer: --force {:?} must list finite non-zero forces (N)", o.forces_n)).into());
    }
    if !(o.duration_s.is_finite() && o.duration_s > 0.0) {
        return Err(InputError::Entity(format!("hammer: --duration {} s must be > 0", o.duration_s)).into());
    }
    let h = o.dt.unwrap_or(1.0 / (20.0 * f_max));
    let width = o.width_s.unwrap_or(0.25 / f_max);
    std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("cannot create output directory '{}': {e}", out.display()))?;
    let mut peaks = Vec::new();
    let mut curves: Vec<(f64, Vec<crate::signal::Frf>)> = Vec::new();
    let mut names = Vec::new();
    let mut runs = Vec::new();
    for &f in &o.forces_n {
        let pulse = ForcePulse { sensor: o.at.clone(), peak_n: f, width_s: width, t0_s: 5.0 * h };
        let no = NonlinearOptions {
            runup: RunupOptions { from_rpm: Some(o.rpm), to_rpm: Some(o.rpm), duration_s: 0.0, hold_s: o.duration_s, dt: Some(h), imbalance: false, tumble: false, plots: false, ..Default::default() },
            nonlinear_connectors: o.nonlinear_connectors.clone(),
            prescribed_speed: true,
            pulse: Some(pulse.clone()),
            dt_out: Some(h),
            ..Default::default()
        };
        let r = simulate(solved, &no)?;
        if let Some(fl) = &r.failure {
            anyhow::bail!("hammer at {f} N: {fl}");
        }
        let dt = r.run.dt_out;
        let n = r.run.sensors.first().map(Vec::len).unwrap_or(0);
        let force: Vec<f64> = (0..n).map(|k| pulse.at(k as f64 * dt)).collect();
        let win = crate::signal::frf::ImpactWindows { force_width: None, force_pre: 0.0, exp_tau: o.exp_tau_s };
        let mut frfs = Vec::new();
        for (si, y) in r.run.sensors.iter().enumerate() {
            let frf = crate::signal::frf::frf_impact(std::slice::from_ref(&force), std::slice::from_ref(y), dt, &win)?;
            let (pf, pm) = frf.peak(2.0, f_max).unwrap_or((f64::NAN, f64::NAN));
            peaks.push(HammerPeak { force_n: f, sensor: r.run.sensor_names[si].clone(), peak_hz: pf, peak_m_per_n: pm });
            frfs.push(frf);
        }
        let mut ch = vec![crate::signal::Channel::new("force", "N", force)];
        for (nm, y) in r.run.sensor_names.iter().zip(&r.run.sensors) {
            ch.push(crate::signal::Channel::new(nm.clone(), "m", y.clone()));
        }
        let p = out.join(format!("hammer_{f}N.csv"));
        crate::signal::TimeData::from_parts(0.0, dt, ch)?.write_csv(&p).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", p.display()))?;
        runs.push(serde_json::json!({"force_n": f, "steps": r.stats.steps, "steps_per_second": r.stats.steps_per_second(), "newton_per_step": r.stats.newton_per_step(), "csv": p.display().to_string()}));
        names = r.run.sensor_names.clone();
        curves.push((f, frfs));
    }
    let mut files = Vec::new();
    if o.plots {
        for (si, name) in names.iter().enumerate() {
            let labels: Vec<String> = curves.iter().map(|(f, _)| format!("{f} N")).collect();
            let fc: Vec<crate::plot::signal_plots::FrfCurve> = curves
                .iter()
                .zip(&labels)
                .map(|((_, frfs), l)| crate::plot::signal_plots::FrfCurve { label: l, freq: &frfs[si].freq, h: &frfs[si].h1 })
                .collect();
            let p = out.join(format!("hammer_frf_{name}.png"));
            crate::plot::signal_plots::plot_frf(&fc, 2.0, f_max, "m/N", &format!("{}: {name} / hit at {} ({} rpm, time integration, H1)", solved.model.name, o.at, o.rpm), &p)?;
            files.push(p.display().to_string());
        }
    }
    let v = serde_json::json!({
        "model": solved.model.name, "hit_at": o.at, "rpm": o.rpm, "pulse_width_s": width, "dt_s": h,
        "record_s": o.duration_s, "exponential_window_tau_s": o.exp_tau_s,
        "peaks": peaks, "runs": runs, "files": files,
        "units": "SI: force N, FRF m/N, frequency Hz",
    });
    let p = out.join("hammer.json");
    crate::atomic_write::write_atomic(&p, serde_json::to_string_pretty(&v)?.as_bytes()).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", p.display()))?;
    Ok((peaks, v))
}
