//! A Craig-Bampton superelement in a floating frame: large rigid motion of the frame (position
//! and rotation on SO(3)) plus small elastic coordinates of the superelement relative to it.
//!
//! Kinematics. A material point with part coordinates X sits at `x = r + A (X + u)`, with the
//! frame origin `r` (inertial), the frame rotation `A`, and the elastic displacement in frame
//! axes `u = R_e q` (`R_e` the superelement's recovery restricted to the elastic coordinates).
//! The frame origin is the part origin.
//!
//! Frame condition: the boundary DOFs of the frame interface (the 6 reference-node DOFs of an
//! RBE2/RBE3 coupling) are held zero in the frame, i.e. removed from the elastic coordinates.
//! The frame therefore follows that reference node (a clamped root moves with the frame), and
//! the elastic coordinates are the other boundary DOFs and the fixed-interface modes.
//!
//! Inertia is exact for the discretized body: every term is a bilinear form of nodal fields with
//! the scalar consistent mass M_s, taken from the rotating invariants
//! `s_a = R_a^T M_s 1`, `q_ab = R_a^T M_s x_b`, `P_ab = R_a^T M_s R_b` and the rigid mass
//! properties (see docs/MULTIBODY.md for the equations). Centrifugal stress stiffening uses the
//! reduced geometric stiffness of the six unit products W_ab combined with the products of the
//! current angular velocity (it is switchable; it is computed with the frame interface held,
//! which is the frame condition used here).
//!
//! Uniform gravity is optional ([`FloatingBody::with_gravity`]).
//!
//! Velocities: `[r' (inertial), omega (frame axes), q']`; configuration
//! `[r, A row-major, q]` with the right update `A exp(delta)` (as [`crate::dynamics::RigidBody`]
//! with body axes). With a prescribed frame rotation only `q` remains.
//!
//! The tangent `K_t`, `C_t` is by central finite differences of the residual (the residual is
//! at most quadratic in the velocities and nearly linear in q, so the differences are accurate
//! to round-off); `M_t` is the analytic mass matrix. The integrator's iteration matrix is
//! formed directly by differences along the Newton update (`iteration_matrix`).

use faer::MatMut;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::dynamics::so3::{self, hat};
use crate::dynamics::{DynamicProblem, Energy, IterCoefs};
use crate::error::InputError;
use crate::reduction::craig_bampton::Superelement;

/// Frame angle, rate and acceleration `(theta, theta', theta'')` at a time.
pub type AngleLaw = Box<dyn Fn(f64) -> (f64, f64, f64) + Send + Sync>;

/// Frame rotation `A`, angular velocity and angular acceleration (both in frame axes) at a time.
pub type RotationLaw = Box<dyn Fn(f64) -> (Matrix3<f64>, Vector3<f64>, Vector3<f64>) + Send + Sync>;

/// How the frame moves.
pub enum FrameMotion {
    /// Free floating frame: position and rotation are unknowns (6 DOFs).
    Free,
    /// Frame origin fixed at the inertial origin and rotation `exp(theta(t) axis)` prescribed;
    /// only the elastic coordinates are unknowns.
    Prescribed {
        /// Unit rotation axis (inertial = frame axes, since the rotation is about a fixed axis).
        axis: [f64; 3],
        /// The angle law.
        angle: AngleLaw,
    },
    /// Frame origin fixed at the inertial origin, general rotation prescribed (e.g. a shaft
    /// tumbling in an inclined bore); only the elastic coordinates are unknowns.
    PrescribedRotation(RotationLaw),
}

/// The frame's motion at one state: rotation, origin acceleration (inertial), angular velocity
/// and acceleration (frame axes).
struct FrameState {
    a: Matrix3<f64>,
    rdd: Vector3<f64>,
    w: Vector3<f64>,
    wd: Vector3<f64>,
}

/// The kinematic quantities of one state that the residual, the mass matrix and the momenta
/// share.
struct Kin {
    /// `h[a][b] = R_b^T M_s b_a` with `b = X + u` (ne each): `int rho b_a u_b = h[a][b] . q`.
    h: [[DVector<f64>; 3]; 3],
    /// First moment `int rho b` (frame axes).
    s: Vector3<f64>,
    /// Inertia tensor about the frame origin (frame axes).
    j: Matrix3<f64>,
    /// `M_wq`: row c = sum_ab eps_cab h[a][b]^T (3 x ne).
    m_wq: DMatrix<f64>,
}

/// A flexible superelement body in a floating frame.
pub struct FloatingBody {
    name: String,
    /// Reduced DOFs of the superelement kept as elastic coordinates.
    elastic: Vec<usize>,
    mass: f64,
    /// `int rho X` (part axes).
    first_moment: Vector3<f64>,
    /// `int rho X_a X_b`.
    theta: Matrix3<f64>,
    /// Rows `s_a^T` (3 x ne).
    s_bar: DMatrix<f64>,
    /// `q_ab = R_a^T M_s x_b`, index 3a + b.
    qx: Vec<DVector<f64>>,
    /// `P_ab`, index 3a + b.
    p: Vec<DMatrix<f64>>,
    m_ee: DMatrix<f64>,
    k_ee: DMatrix<f64>,
    /// Geometric stiffness of the unit products xx, yy, zz, xy, xz, yz (empty if absent).
    kg: Vec<DMatrix<f64>>,
    /// Include centrifugal stress stiffening `sum W_ab(omega) K_ab`.
    pub stress_stiffening: bool,
    /// Uniform gravity acceleration (inertial axes); zero by default.
    pub gravity: Vector3<f64>,
    /// How the frame moves.
    pub motion: FrameMotion,
}

fn restrict(m: &crate::reduction::dense::DenseMatrix, keep: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(keep.len(), keep.len(), |i, j| m.get(keep[i], keep[j]))
}

fn levi(c: usize, a: usize, b: usize) -> f64 {
    match (c, a, b) {
        (0, 1, 2) | (1, 2, 0) | (2, 0, 1) => 1.0,
        (0, 2, 1) | (2, 1, 0) | (1, 0, 2) => -1.0,
        _ => 0.0,
    }
}

impl FloatingBody {
    /// A floating body of superelement `se` whose frame is the reference node of the interface
    /// `frame_interface` (its DOFs are removed from the elastic coordinates). The superelement
    /// must carry rotating invariants; stress stiffening (off by default, see
    /// [`FloatingBody::with_stress_stiffening`]) needs them computed with the same frame
    /// interface.
    pub fn new(se: &Superelement, frame_interface: &str, motion: FrameMotion) -> anyhow::Result<Self> {
        let name = se.name.clone();
        let inv = se.rotating.as_ref().ok_or_else(|| {
            InputError::Entity(format!("floating body '{name}': the superelement has no rotating invariants"))
        })?;
        let frame = se.interface_dofs(frame_interface).ok_or_else(|| {
            InputError::Entity(format!("floating body '{name}': no interface '{frame_interface}'"))
        })?;
        let nr = se.k.nrows;
        let elastic: Vec<usize> = (0..nr).filter(|i| !frame.contains(i)).collect();
        let ne = elastic.len();
        if let FrameMotion::Prescribed { axis, .. } = &motion {
            let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
            if !(n.is_finite() && (n - 1.0).abs() < 1e-9) {
                return Err(InputError::Entity(format!("floating body '{name}': prescribed rotation axis {axis:?} must be a unit vector")).into());
            }
        }
        let mp = &se.mass_full;
        let c = Vector3::from(mp.centre_of_mass);
        let r6 = &mp.rigid_mass_6x6;
        let j_o = Matrix3::from_fn(|a, b| r6[3 + a][3 + b]);
        // J_o = tr(Theta) I - Theta  =>  Theta = tr(J_o)/2 I - J_o.
        let theta = Matrix3::identity() * (0.5 * j_o.trace()) - j_o;
        let s_bar = DMatrix::from_fn(3, ne, |a, j| inv.s[a][elastic[j]]);
        let qx: Vec<DVector<f64>> =
            inv.q.iter().map(|v| DVector::from_iterator(ne, elastic.iter().map(|&i| v[i]))).collect();
        let mut p = Vec::with_capacity(9);
        for pm in &inv.p {
            p.push(restrict(pm.get()?, &elastic));
        }
        anyhow::ensure!(p.len() == 9 && qx.len() == 9 && inv.s.len() == 3, "floating body '{name}': incomplete rotating invariants");
        let kg = if inv.kg.len() == 6 && inv.frame_interface.as_deref().is_some_and(|f| f.eq_ignore_ascii_case(frame_interface)) {
            inv.kg.iter().map(|k| restrict(k, &elastic)).collect()
        } else {
            Vec::new()
        };
        // The elastic mass from the invariants: sum_a P_aa (equals the reduced mass block).
        let m_ee = &p[0] + &p[4] + &p[8];
        let k_ee = restrict(&se.k, &elastic);
        if k_ee.clone().cholesky().is_none() {
            return Err(InputError::Entity(format!(
                "floating body '{name}': the stiffness with '{frame_interface}' held is not positive definite (the frame interface does not hold the body)"
            ))
            .into());
        }
        Ok(FloatingBody {
            name,
            elastic,
            mass: mp.mass,
            first_moment: c * mp.mass,
            theta,
            s_bar,
            qx,
            p,
            m_ee,
            k_ee,
            kg,
            stress_stiffening: false,
            gravity: Vector3::zeros(),
            motion,
        })
    }

    /// Switch centrifugal stress stiffening on or off (builder style). Errors when the
    /// superelement has no geometric stiffness for this frame interface.
    pub fn with_stress_stiffening(mut self, on: bool) -> anyhow::Result<Self> {
        if on && self.kg.len() != 6 {
            return Err(InputError::Entity(format!(
                "floating body '{}': stress stiffening needs the geometric stiffness computed with the frame interface (ReductionSettings::frame_interface)",
                self.name
            ))
            .into());
        }
        self.stress_stiffening = on;
        Ok(self)
    }

    /// Set a uniform gravity acceleration (inertial axes, builder style).
    pub fn with_gravity(mut self, g: [f64; 3]) -> anyhow::Result<Self> {
        if g.iter().any(|x| !x.is_finite()) {
            return Err(InputError::Entity(format!("floating body '{}': gravity {g:?} not finite", self.name)).into());
        }
        self.gravity = Vector3::from(g);
        Ok(self)
    }

    /// Number of elastic coordinates.
    pub fn n_elastic(&self) -> usize {
        self.elastic.len()
    }

    /// Reduced DOFs of the superelement used as elastic coordinates, in order.
    pub fn elastic_dofs(&self) -> &[usize] {
        &self.elastic
    }

    /// Body mass.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    fn is_free(&self) -> bool {
        matches!(self.motion, FrameMotion::Free)
    }

    /// Offset of the elastic coordinates in the velocity vector.
    fn off_v(&self) -> usize {
        if self.is_free() { 6 } else { 0 }
    }

    /// Offset of the elastic coordinates in the configuration vector.
    fn off_q(&self) -> usize {
        if self.is_free() { 12 } else { 0 }
    }

    /// Configuration vector of a free body for frame position `r`, rotation `a` and elastic
    /// coordinates `q` (prescribed frame: `q` only).
    pub fn configuration(&self, r: [f64; 3], a: &Matrix3<f64>, q: &[f64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.nq());
        if self.is_free() {
            out.extend_from_slice(&r);
            for i in 0..3 {
                for k in 0..3 {
                    out.push(a[(i, k)]);
                }
            }
        }
        out.extend_from_slice(q);
        out
    }

    /// Frame rotation in the configuration `q` at time `t`.
    pub fn frame_rotation(&self, t: f64, q: &[f64]) -> Matrix3<f64> {
        match &self.motion {
            FrameMotion::Free => Matrix3::from_fn(|i, k| q[3 + 3 * i + k]),
            FrameMotion::Prescribed { axis, angle } => so3::exp(&(Vector3::from(*axis) * angle(t).0)),
            FrameMotion::PrescribedRotation(law) => law(t).0,
        }
    }

    /// Elastic coordinates of the configuration.
    pub fn elastic_coordinates<'a>(&self, q: &'a [f64]) -> &'a [f64] {
        &q[self.off_q()..]
    }

    /// Operator (3 x ne) giving the mean elastic displacement (frame axes) of mesh `nodes`
    /// from the elastic coordinates.
    pub fn displacement_operator(&self, se: &Superelement, nodes: &[usize]) -> anyhow::Result<DMatrix<f64>> {
        let rec = se.recovery.get()?;
        if nodes.is_empty() {
            return Err(InputError::Entity(format!("floating body '{}': empty node list for a displacement", self.name)).into());
        }
        let ne = self.elastic.len();
        let mut d = DMatrix::zeros(3, ne);
        for &n in nodes {
            if 3 * n + 2 >= rec.nrows {
                return Err(InputError::Entity(format!("floating body '{}': node index {n} outside the mesh", self.name)).into());
            }
            for a in 0..3 {
                for (j, &e) in self.elastic.iter().enumerate() {
                    d[(a, j)] += rec.get(3 * n + a, e) / nodes.len() as f64;
                }
            }
        }
        Ok(d)
    }

    #[allow(clippy::needless_range_loop)] // tensor index notation
    fn kinematics(&self, q: &DVector<f64>) -> Kin {
        let h: [[DVector<f64>; 3]; 3] = std::array::from_fn(|a| {
            std::array::from_fn(|b| &self.qx[3 * b + a] + &self.p[3 * b + a] * q)
        });
        let s = self.first_moment + &self.s_bar * q;
        let mut i2 = Matrix3::zeros();
        for a in 0..3 {
            for b in 0..3 {
                i2[(a, b)] = self.theta[(a, b)] + self.qx[3 * a + b].dot(q) + h[a][b].dot(q);
            }
        }
        let i2 = (i2 + i2.transpose()) * 0.5;
        let j = Matrix3::identity() * i2.trace() - i2;
        let ne = q.len();
        let mut m_wq = DMatrix::zeros(3, ne);
        for c in 0..3 {
            for a in 0..3 {
                for b in 0..3 {
                    let e = levi(c, a, b);
                    if e != 0.0 {
                        for k in 0..ne {
                            m_wq[(c, k)] += e * h[a][b][k];
                        }
                    }
                }
            }
        }
        Kin { h, s, j, m_wq }
    }

    /// The frame's motion at time `t` for velocity `v` and acceleration `acc`.
    fn frame_state(&self, t: f64, q: &[f64], v: &[f64], acc: &[f64]) -> FrameState {
        match &self.motion {
            FrameMotion::Free => FrameState {
                a: Matrix3::from_fn(|i, k| q[3 + 3 * i + k]),
                rdd: Vector3::new(acc[0], acc[1], acc[2]),
                w: Vector3::new(v[3], v[4], v[5]),
                wd: Vector3::new(acc[3], acc[4], acc[5]),
            },
            FrameMotion::Prescribed { axis, angle } => {
                let (th, w, wd) = angle(t);
                let e = Vector3::from(*axis);
                FrameState { a: so3::exp(&(e * th)), rdd: Vector3::zeros(), w: e * w, wd: e * wd }
            }
            FrameMotion::PrescribedRotation(law) => {
                let (a, w, wd) = law(t);
                FrameState { a, rdd: Vector3::zeros(), w, wd }
            }
        }
    }

    /// Force (inertial axes) and moment about the frame origin (frame axes) of the frame
    /// equations: inertia forces minus nothing else, i.e. what a support must apply to the body
    /// at the frame origin to produce this motion.
    fn frame_rows(&self, k: &Kin, f: &FrameState, qd: &DVector<f64>, qdd: &DVector<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let (a, rdd, w, wd) = (&f.a, f.rdd, f.w, f.wd);
        let rdd_b = a.transpose() * rdd;
        let v3 = |x: DVector<f64>| Vector3::new(x[0], x[1], x[2]);
        let sqd = v3(&self.s_bar * qd);
        let sqdd = v3(&self.s_bar * qdd);
        // Gravity acts as -m g on the frame origin and -S x A^T g about it.
        let g_b = a.transpose() * self.gravity;
        let force = rdd * self.mass + a * (wd.cross(&k.s) + sqdd + w.cross(&w.cross(&k.s)) + w.cross(&sqd) * 2.0)
            - self.gravity * self.mass;
        // C_ab = int rho b_a u'_b.
        let cm = Matrix3::from_fn(|aa, bb| k.h[aa][bb].dot(qd));
        let moment = k.s.cross(&rdd_b)
            + k.j * wd
            + v3(&k.m_wq * qdd)
            + w.cross(&(k.j * w))
            + (w * cm.trace() - cm.transpose() * w) * 2.0
            - k.s.cross(&g_b);
        (force, moment)
    }

    /// Support force (inertial axes) and moment about the frame origin (frame axes) that hold
    /// a body with prescribed frame motion on its path (bearing reactions); for a free body the
    /// frame residual (zero at convergence).
    pub fn frame_reactions(&self, t: f64, q: &[f64], v: &[f64], acc: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        let (oq, ov) = (self.off_q(), self.off_v());
        let qe = DVector::from_column_slice(&q[oq..]);
        let qd = DVector::from_column_slice(&v[ov..]);
        let qdd = DVector::from_column_slice(&acc[ov..]);
        let k = self.kinematics(&qe);
        let f = self.frame_state(t, q, v, acc);
        self.frame_rows(&k, &f, &qd, &qdd)
    }

    /// Stress-stiffening matrix for the angular velocity `w` (zero-sized if off).
    fn k_sigma(&self, w: &Vector3<f64>) -> Option<DMatrix<f64>> {
        if !self.stress_stiffening || self.kg.len() != 6 {
            return None;
        }
        let c = [w.x * w.x, w.y * w.y, w.z * w.z, w.x * w.y, w.x * w.z, w.y * w.z];
        let mut k = DMatrix::zeros(self.kg[0].nrows(), self.kg[0].ncols());
        for (ci, kg) in c.iter().zip(&self.kg) {
            if *ci != 0.0 {
                k += kg * *ci;
            }
        }
        Some(k)
    }

    /// Mass matrix at configuration `q` (ndof x ndof, column major into `m`).
    fn mass_matrix(&self, t: f64, q: &[f64], mut m: MatMut<'_, f64>) {
        let o = self.off_q();
        let qe = DVector::from_column_slice(&q[o..]);
        let k = self.kinematics(&qe);
        let ne = qe.len();
        let ov = self.off_v();
        if self.is_free() {
            let a = self.frame_rotation(t, q);
            let m_rw = -a * hat(&k.s);
            let m_rq = a * &self.s_bar;
            for i in 0..3 {
                m[(i, i)] += self.mass;
                for c in 0..3 {
                    m[(i, 3 + c)] += m_rw[(i, c)];
                    m[(3 + c, i)] += m_rw[(i, c)];
                    m[(3 + i, 3 + c)] += k.j[(i, c)];
                }
                for j in 0..ne {
                    m[(i, 6 + j)] += m_rq[(i, j)];
                    m[(6 + j, i)] += m_rq[(i, j)];
                    m[(3 + i, 6 + j)] += k.m_wq[(i, j)];
                    m[(6 + j, 3 + i)] += k.m_wq[(i, j)];
                }
            }
        }
        for j in 0..ne {
            for i in 0..ne {
                m[(ov + i, ov + j)] += self.m_ee[(i, j)];
            }
        }
    }

    fn residual_impl(&self, t: f64, q: &[f64], v: &[f64], acc: &[f64], res: &mut [f64]) {
        let (oq, ov) = (self.off_q(), self.off_v());
        let qe = DVector::from_column_slice(&q[oq..]);
        let qd = DVector::from_column_slice(&v[ov..]);
        let qdd = DVector::from_column_slice(&acc[ov..]);
        let k = self.kinematics(&qe);
        let f = self.frame_state(t, q, v, acc);
        let (w, wd) = (f.w, f.wd);
        let ne = qe.len();
        // Elastic equation.
        // Frame-origin acceleration less gravity, in frame axes: S_bar^T A^T (r'' - g).
        let rdd_b = f.a.transpose() * (f.rdd - self.gravity);
        let mut rq = &self.m_ee * &qdd + &self.k_ee * &qe + k.m_wq.transpose() * wd;
        if rdd_b != Vector3::zeros() {
            rq += self.s_bar.transpose() * DVector::from_column_slice(rdd_b.as_slice());
        }
        let w2 = w.norm_squared();
        for b in 0..3 {
            for d in 0..3 {
                // Centrifugal: sum (w_b w_d - |w|^2 delta_bd) R_b^T M_s b_d.
                let c = w[b] * w[d] - if b == d { w2 } else { 0.0 };
                if c != 0.0 {
                    rq.axpy(c, &k.h[d][b], 1.0);
                }
                // Coriolis 2 G(omega) q' with G = sum skew(omega)_bd P_bd.
                let g = 2.0 * (0..3).map(|cc| levi(b, cc, d) * w[cc]).sum::<f64>();
                if g != 0.0 {
                    rq.gemv(g, &self.p[3 * b + d], &qd, 1.0);
                }
            }
        }
        if let Some(ks) = self.k_sigma(&w) {
            rq.gemv(1.0, &ks, &qe, 1.0);
        }
        if self.is_free() {
            let (rr, rw) = self.frame_rows(&k, &f, &qd, &qdd);
            for i in 0..3 {
                res[i] = rr[i];
                res[3 + i] = rw[i];
            }
        }
        for i in 0..ne {
            res[ov + i] = rq[i];
        }
    }

    /// Linear momentum and angular momentum about the inertial origin (inertial axes) of a
    /// free body.
    pub fn momenta(&self, t: f64, q: &[f64], v: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        let (oq, ov) = (self.off_q(), self.off_v());
        let qe = DVector::from_column_slice(&q[oq..]);
        let qd = DVector::from_column_slice(&v[ov..]);
        let k = self.kinematics(&qe);
        let a = self.frame_rotation(t, q);
        let (r, rd) = if self.is_free() {
            (Vector3::new(q[0], q[1], q[2]), Vector3::new(v[0], v[1], v[2]))
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        let w = self.frame_state(t, q, v, v).w;
        let sqd = &self.s_bar * &qd;
        let sqd = Vector3::new(sqd[0], sqd[1], sqd[2]);
        let p = rd * self.mass + a * (w.cross(&k.s) + sqd);
        let hq = &k.m_wq * &qd;
        let l = r.cross(&p) + (a * k.s).cross(&rd) + a * (k.j * w + Vector3::new(hq[0], hq[1], hq[2]));
        (p, l)
    }
}

impl DynamicProblem for FloatingBody {
    fn ndof(&self) -> usize {
        self.off_v() + self.elastic.len()
    }
    fn nq(&self) -> usize {
        self.off_q() + self.elastic.len()
    }
    fn is_lie_group(&self) -> bool {
        self.is_free()
    }
    fn compose(&self, q: &[f64], delta: &[f64], out: &mut [f64]) {
        let (oq, ov) = (self.off_q(), self.off_v());
        if self.is_free() {
            for i in 0..3 {
                out[i] = q[i] + delta[i];
            }
            let a = Matrix3::from_fn(|i, k| q[3 + 3 * i + k]) * so3::exp(&Vector3::new(delta[3], delta[4], delta[5]));
            for i in 0..3 {
                for k in 0..3 {
                    out[3 + 3 * i + k] = a[(i, k)];
                }
            }
        }
        for i in 0..self.elastic.len() {
            out[oq + i] = q[oq + i] + delta[ov + i];
        }
    }
    fn residual(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], r: &mut [f64]) {
        self.residual_impl(t, q, v, a, r);
    }
    fn tangent(
        &mut self,
        t: f64,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        mut k: MatMut<'_, f64>,
        mut c: MatMut<'_, f64>,
        m: MatMut<'_, f64>,
    ) {
        self.mass_matrix(t, q, m);
        let n = self.ndof();
        let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
        let mut qp = vec![0.0; q.len()];
        let mut qm = vec![0.0; q.len()];
        let mut d = vec![0.0; n];
        for j in 0..n {
            // Configuration: right perturbation q exp(eps e_j).
            let eps = 1e-6 * (1.0 + if j >= self.off_v() { q[self.off_q() + j - self.off_v()].abs() } else { 0.0 });
            d[j] = eps;
            self.compose(q, &d, &mut qp);
            d[j] = -eps;
            self.compose(q, &d, &mut qm);
            d[j] = 0.0;
            self.residual_impl(t, &qp, v, a, &mut rp);
            self.residual_impl(t, &qm, v, a, &mut rm);
            for i in 0..n {
                k[(i, j)] = (rp[i] - rm[i]) / (2.0 * eps);
            }
            // Velocity (the residual is quadratic in v: central differences are exact).
            let epsv = 1e-6 * (1.0 + v[j].abs());
            let mut vp = v.to_vec();
            vp[j] += epsv;
            self.residual_impl(t, q, &vp, a, &mut rp);
            vp[j] -= 2.0 * epsv;
            self.residual_impl(t, q, &vp, a, &mut rm);
            for i in 0..n {
                c[(i, j)] = (rp[i] - rm[i]) / (2.0 * epsv);
            }
        }
    }
    /// The iteration matrix `S = m M_t + c C_t + k K_t T(delta)` in one pass: column j is the
    /// central difference of the residual along the Newton update of unknown j (configuration
    /// `compose(q_n, delta + k eps e_j)`, velocity `+ c eps`, acceleration `+ m eps`), half the
    /// residual evaluations of `tangent` and with `T(delta)` exact.
    fn iteration_matrix(
        &mut self,
        t: f64,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        delta: &[f64],
        coefs: IterCoefs,
        s: &mut faer::Mat<f64>,
    ) -> bool {
        let n = self.ndof();
        let nq = self.nq();
        // q = compose(q_n, delta) with q_n = compose(q, -delta) (exact inverse of the update).
        let minus: Vec<f64> = delta.iter().map(|d| -d).collect();
        let mut qn = vec![0.0; nq];
        self.compose(q, &minus, &mut qn);
        let (mut qp, mut qm) = (vec![0.0; nq], vec![0.0; nq]);
        let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
        let (mut vp, mut ap) = (v.to_vec(), a.to_vec());
        let mut d = delta.to_vec();
        for j in 0..n {
            let x = if j >= self.off_v() { q[self.off_q() + j - self.off_v()].abs() } else { 0.0 };
            let eps = 1e-6 * (1.0 + x);
            for (sign, qx, rx) in [(1.0, &mut qp, &mut rp), (-1.0, &mut qm, &mut rm)] {
                d[j] = delta[j] + sign * coefs.k * eps;
                self.compose(&qn, &d, qx);
                vp[j] = v[j] + sign * coefs.c * eps;
                ap[j] = a[j] + sign * coefs.m * eps;
                self.residual_impl(t, qx, &vp, &ap, rx);
            }
            d[j] = delta[j];
            vp[j] = v[j];
            ap[j] = a[j];
            for i in 0..n {
                s[(i, j)] = (rp[i] - rm[i]) / (2.0 * eps);
            }
        }
        true
    }
    fn apply_tangent_operator(&self, delta: &[f64], mut k: MatMut<'_, f64>) {
        if !self.is_free() {
            return;
        }
        let t = so3::tangent(&Vector3::new(delta[3], delta[4], delta[5]));
        for i in 0..self.ndof() {
            let row = Vector3::new(k[(i, 3)], k[(i, 4)], k[(i, 5)]);
            let new = t.transpose() * row;
            for c in 0..3 {
                k[(i, 3 + c)] = new[c];
            }
        }
    }
    fn diagnose(&self, r: &[f64]) -> String {
        let worst = crate::dynamics::worst_index(r);
        let ov = self.off_v();
        let what = match worst {
            i if i < ov && i < 3 => format!("frame force {}", ["x", "y", "z"][i]),
            i if i < ov => format!("frame moment {}", ["x", "y", "z"][i - 3]),
            i => format!("elastic coordinate {} (superelement DOF {})", i - ov, self.elastic.get(i - ov).copied().unwrap_or(0)),
        };
        format!("floating body '{}' {what} (DOF {worst}): residual {:.3e}", self.name, r.get(worst).copied().unwrap_or(0.0))
    }
    fn energy(&self, t: f64, q: &[f64], v: &[f64]) -> Option<Energy> {
        // A prescribed frame exchanges energy with its drive: report the free body only.
        if !self.is_free() {
            return None;
        }
        let n = self.ndof();
        let mut m = faer::Mat::<f64>::zeros(n, n);
        let oq = self.off_q();
        self.mass_matrix(t, q, m.as_mut());
        let mut kin = 0.0;
        for j in 0..n {
            for i in 0..n {
                kin += 0.5 * v[i] * m[(i, j)] * v[j];
            }
        }
        let qe = DVector::from_column_slice(&q[oq..]);
        let kin_s = self.kinematics(&qe).s;
        let r = Vector3::new(q[0], q[1], q[2]);
        let a = self.frame_rotation(t, q);
        let pot = 0.5 * qe.dot(&(&self.k_ee * &qe)) - self.gravity.dot(&(r * self.mass + a * kin_s));
        Some(Energy { kinetic: kin, potential: pot })
    }
    fn momentum(&self, t: f64, q: &[f64], v: &[f64]) -> Option<Vec<f64>> {
        if !self.is_free() {
            return None;
        }
        let (p, l) = self.momenta(t, q, v);
        Some(vec![p.x, p.y, p.z, l.x, l.y, l.z])
    }
}
