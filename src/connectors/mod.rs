//! Nonlinear connectors: force laws between two points with frames, each returning the
//! transmitted force/moment together with its consistent tangent, so a Newton-based
//! generalized-alpha integrator and linearized (modal, Campbell) analyses can use them.
//!
//! # Conventions (all SI: m, rad, N, N*m, s)
//! A connector joins point A (first body) and point B (second body), which coincide in the
//! undeformed configuration. All vectors are in the connector frame (axis 3 = z = spin axis for
//! bearings, chuck and drive).
//! * [`RelativeState::du`]: translation of B relative to A \[m\]; [`RelativeState::dtheta`]: small
//!   rotation vector of B relative to A \[rad\]; `v`, `w`: their rates \[m/s\], \[rad/s\].
//! * [`ConnectorOutput::force`] / [`ConnectorOutput::moment`]: the load the connector applies
//!   **to body A** \[N\], \[N*m\]; body B receives the negative. With this sign a linear spring reads
//!   `force = K du`, so `k` is the usual positive (semi-)definite stiffness.
//! * `k = d(force, moment)/d(du, dtheta)` and `c = d(force, moment)/d(v, w)`, 6x6, ordering
//!   (x, y, z, rx, ry, rz).
//!
//! Stateful laws (friction contact) evaluate a *trial* state from their last committed state;
//! the integrator calls [`Connector::commit`] after each converged step.

use nalgebra::{Matrix3, Matrix6, Vector3};

pub mod bearing;
pub mod chuck;
pub mod chuck_contact;
pub mod contact;
pub mod drag;
pub mod hertz;
pub mod imbalance;
pub mod linear;
pub mod pchip;
pub mod spec;
pub mod thick_ring;

pub use spec::ConnectorSpec;

/// Relative kinematics of point B with respect to point A, in the connector frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RelativeState {
    /// Relative translation \[m\].
    pub du: Vector3<f64>,
    /// Small relative rotation vector \[rad\].
    pub dtheta: Vector3<f64>,
    /// Relative translational velocity \[m/s\].
    pub v: Vector3<f64>,
    /// Relative angular velocity \[rad/s\].
    pub w: Vector3<f64>,
}

impl RelativeState {
    /// State with the given displacement and rotation and zero velocities.
    pub fn at(du: Vector3<f64>, dtheta: Vector3<f64>) -> Self {
        RelativeState { du, dtheta, v: Vector3::zeros(), w: Vector3::zeros() }
    }
    /// Generalized displacement (du, dtheta) as one 6-vector.
    pub fn q(&self) -> [f64; 6] {
        [self.du.x, self.du.y, self.du.z, self.dtheta.x, self.dtheta.y, self.dtheta.z]
    }
    /// Generalized velocity (v, w) as one 6-vector.
    pub fn qdot(&self) -> [f64; 6] {
        [self.v.x, self.v.y, self.v.z, self.w.x, self.w.y, self.w.z]
    }
    /// Build from generalized displacement and velocity 6-vectors.
    pub fn from_q(q: &[f64; 6], qd: &[f64; 6]) -> Self {
        RelativeState {
            du: Vector3::new(q[0], q[1], q[2]),
            dtheta: Vector3::new(q[3], q[4], q[5]),
            v: Vector3::new(qd[0], qd[1], qd[2]),
            w: Vector3::new(qd[3], qd[4], qd[5]),
        }
    }
}

/// Discrete state of a connector, for sensors and for reporting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ConnectorStateFlags {
    /// Bearing: every ball is unloaded (the relative motion is inside the clearance).
    pub in_clearance: bool,
    /// Contact separated / chuck preload exceeded / belt strand slack.
    pub lifted_off: bool,
    /// Friction contact slipping (false = sticking or open).
    pub slipping: bool,
    /// Number of loaded rolling elements (bearings), else 0.
    pub loaded_elements: u32,
}

/// What a connector returns: load on body A and its tangents.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConnectorOutput {
    /// Force on body A \[N\] (body B gets the negative).
    pub force: Vector3<f64>,
    /// Moment on body A \[N*m\] (body B gets the negative).
    pub moment: Vector3<f64>,
    /// d(force, moment)/d(du, dtheta) \[N/m, N, N*m/m, N*m/rad\].
    pub k: Matrix6<f64>,
    /// d(force, moment)/d(v, w) \[N*s/m, N*m*s/rad, ...\].
    pub c: Matrix6<f64>,
    /// Discrete state.
    pub state: ConnectorStateFlags,
}

impl ConnectorOutput {
    /// Zero load and zero tangents.
    pub fn zero() -> Self {
        ConnectorOutput {
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
            k: Matrix6::zeros(),
            c: Matrix6::zeros(),
            state: ConnectorStateFlags::default(),
        }
    }
    /// Generalized load (force, moment) as a 6-vector.
    pub fn load(&self) -> [f64; 6] {
        [self.force.x, self.force.y, self.force.z, self.moment.x, self.moment.y, self.moment.z]
    }
    /// Add a generalized load component `i` (0..6).
    pub(crate) fn add_load(&mut self, i: usize, value: f64) {
        if i < 3 {
            self.force[i] += value;
        } else if i < 6 {
            self.moment[i - 3] += value;
        }
    }
}

/// How to linearize a connector for modal/Campbell analyses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Linearization {
    /// The consistent tangent at the operating point.
    Tangent,
    /// Secant stiffness per DOF over a symmetric amplitude around the operating point:
    /// `k_ii = (f_i(q + a e_i) - f_i(q - a e_i)) / (2 a)` (a column-wise central secant, so the
    /// coupling terms are the secant of each column). Damping is the tangent damping.
    Secant {
        /// Amplitude \[m\] for translations; the same number is used \[rad\] for rotations.
        amplitude: f64,
    },
}

/// A force law between two points with frames.
pub trait Connector: Send + Sync + std::fmt::Debug {
    /// Name of the connector (as given in the system file).
    fn name(&self) -> &str;
    /// Load on body A and consistent tangents for the relative state (trial evaluation for
    /// stateful laws: the committed state is not changed).
    fn evaluate(&self, rel: &RelativeState) -> ConnectorOutput;
    /// Accept the state `rel` of a converged step (stateful laws update their history).
    fn commit(&mut self, _rel: &RelativeState) {}
    /// Linearized stiffness and damping (K, C) at an operating point.
    fn linearize(&self, at: &RelativeState, mode: Linearization) -> (Matrix6<f64>, Matrix6<f64>) {
        let out = self.evaluate(at);
        match mode {
            Linearization::Tangent => (out.k, out.c),
            Linearization::Secant { amplitude } => {
                let a = if amplitude.is_finite() && amplitude > 0.0 { amplitude } else { 1e-9 };
                let q0 = at.q();
                let qd = at.qdot();
                let mut k = Matrix6::zeros();
                for j in 0..6 {
                    let mut qp = q0;
                    let mut qm = q0;
                    qp[j] += a;
                    qm[j] -= a;
                    let fp = self.evaluate(&RelativeState::from_q(&qp, &qd)).load();
                    let fm = self.evaluate(&RelativeState::from_q(&qm, &qd)).load();
                    for i in 0..6 {
                        k[(i, j)] = (fp[i] - fm[i]) / (2.0 * a);
                    }
                }
                (k, out.c)
            }
        }
    }
    /// Downcast access (e.g. a belt's torsional part, a drive's speed command).
    fn as_any(&self) -> &dyn std::any::Any;
}

/// Error text naming the connector and the field, e.g.
/// `connector 'shaft_bearing_rear': ball_diameter must be > 0`.
pub(crate) fn field_err(name: &str, field: &str, what: &str) -> String {
    format!("connector '{name}': {field} {what}")
}

/// Require a finite value > 0.
pub(crate) fn positive(name: &str, field: &str, x: f64) -> Result<f64, String> {
    if x.is_finite() && x > 0.0 { Ok(x) } else { Err(field_err(name, field, &format!("must be > 0 (got {x})"))) }
}

/// Require a finite value >= 0.
pub(crate) fn non_negative(name: &str, field: &str, x: f64) -> Result<f64, String> {
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        Err(field_err(name, field, &format!("must be >= 0 (got {x})")))
    }
}

/// Require a finite value.
pub(crate) fn finite(name: &str, field: &str, x: f64) -> Result<f64, String> {
    if x.is_finite() { Ok(x) } else { Err(field_err(name, field, &format!("must be finite (got {x})"))) }
}

/// Rotation matrix from a rotation vector (Rodrigues), used for frame offsets.
pub fn rotation_from_vector(phi: &Vector3<f64>) -> Matrix3<f64> {
    nalgebra::Rotation3::new(*phi).into_inner()
}

/// Central finite-difference tangent of any connector (for tests and checks):
/// returns (K, C) with step `h` on each of the 12 inputs.
pub fn finite_difference_tangent(
    conn: &dyn Connector,
    at: &RelativeState,
    h: f64,
) -> (Matrix6<f64>, Matrix6<f64>) {
    let q0 = at.q();
    let qd0 = at.qdot();
    let mut k = Matrix6::zeros();
    let mut c = Matrix6::zeros();
    for j in 0..6 {
        let (mut qp, mut qm) = (q0, q0);
        qp[j] += h;
        qm[j] -= h;
        let fp = conn.evaluate(&RelativeState::from_q(&qp, &qd0)).load();
        let fm = conn.evaluate(&RelativeState::from_q(&qm, &qd0)).load();
        let (mut vp, mut vm) = (qd0, qd0);
        vp[j] += h;
        vm[j] -= h;
        let gp = conn.evaluate(&RelativeState::from_q(&q0, &vp)).load();
        let gm = conn.evaluate(&RelativeState::from_q(&q0, &vm)).load();
        for i in 0..6 {
            k[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
            c[(i, j)] = (gp[i] - gm[i]) / (2.0 * h);
        }
    }
    (k, c)
}
