//! Rigid body with large rotations on SO(3) (rotation stored as a matrix, body angular
//! velocity as the velocity), for the Lie-group generalized-alpha integrator.

use faer::MatMut;
use nalgebra::{Matrix3, Vector3};

use super::problem::{DynamicProblem, Energy};
use super::so3;
use crate::error::InputError;

/// How the body is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Support {
    /// Free body: DOFs are the centre-of-mass position (inertial) and the rotation.
    /// q = [x (3), R row-major (9)], v = [x' (3), body angular velocity (3)].
    Free,
    /// Spherical joint at the inertial origin: DOFs are the rotation only.
    /// `com` is the centre of mass relative to the fixed point in body axes.
    /// q = [R row-major (9)], v = body angular velocity (3).
    FixedPoint {
        /// Body-frame position of the centre of mass from the fixed point.
        com: [f64; 3],
    },
}

/// In which axes the angular velocity (and the rotation increment) is expressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AngularVelocity {
    /// Body axes, `R_{n+1} = R_n exp(delta)` (Euler's equations with constant inertia).
    #[default]
    Body,
    /// Inertial axes, `R_{n+1} = exp(delta) R_n`. For a fast spin about a symmetry axis the
    /// inertial angular velocity varies slowly while the body one whirls at the spin speed,
    /// so the time discretization error is far smaller (heavy top: about 300 times).
    Spatial,
}

/// A rigid body under gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBody {
    /// Mass.
    pub mass: f64,
    /// Inertia about the centre of mass in body axes.
    pub j_c: Matrix3<f64>,
    /// Support.
    pub support: Support,
    /// Gravity acceleration (inertial).
    pub gravity: Vector3<f64>,
    /// Axes of the angular velocity DOFs.
    pub velocity_axes: AngularVelocity,
    /// Inertia about the rotation centre (centre of mass or fixed point), body axes.
    j: Matrix3<f64>,
    name: String,
}

impl RigidBody {
    /// A body named `name` (used in errors and diagnostics). The inertia must be symmetric
    /// positive definite and the mass positive.
    pub fn new(
        name: &str,
        mass: f64,
        j_c: [[f64; 3]; 3],
        support: Support,
        gravity: [f64; 3],
    ) -> Result<Self, InputError> {
        let jc = Matrix3::from_fn(|i, k| j_c[i][k]);
        if !(mass.is_finite() && mass > 0.0) {
            return Err(InputError::Entity(format!("rigid body '{name}': mass {mass} must be positive")));
        }
        if jc.iter().any(|x| !x.is_finite()) || (jc - jc.transpose()).norm() > 1e-12 * jc.norm() {
            return Err(InputError::Entity(format!("rigid body '{name}': inertia must be finite and symmetric")));
        }
        if jc.cholesky().is_none() {
            return Err(InputError::Entity(format!("rigid body '{name}': inertia is not positive definite")));
        }
        let g = Vector3::from(gravity);
        if g.iter().any(|x| !x.is_finite()) {
            return Err(InputError::Entity(format!("rigid body '{name}': gravity not finite")));
        }
        let j = match support {
            Support::Free => jc,
            Support::FixedPoint { com } => {
                let x = Vector3::from(com);
                if x.iter().any(|v| !v.is_finite()) {
                    return Err(InputError::Entity(format!("rigid body '{name}': centre of mass not finite")));
                }
                jc + (Matrix3::identity() * x.norm_squared() - x * x.transpose()) * mass
            }
        };
        Ok(RigidBody {
            mass,
            j_c: jc,
            support,
            gravity: g,
            velocity_axes: AngularVelocity::Body,
            j,
            name: name.to_string(),
        })
    }

    /// Choose the axes of the angular velocity DOFs (builder style).
    pub fn with_velocity_axes(mut self, axes: AngularVelocity) -> Self {
        self.velocity_axes = axes;
        self
    }

    /// Angular velocity DOFs for a body-axes angular velocity `w_body` at rotation `r`.
    pub fn angular_velocity_dofs(&self, r: &Matrix3<f64>, w_body: [f64; 3]) -> [f64; 3] {
        let w = Vector3::from(w_body);
        let x = match self.velocity_axes {
            AngularVelocity::Body => w,
            AngularVelocity::Spatial => r * w,
        };
        [x.x, x.y, x.z]
    }

    /// Inertia about the rotation centre in the axes of the velocity DOFs.
    fn inertia(&self, r: &Matrix3<f64>) -> Matrix3<f64> {
        match self.velocity_axes {
            AngularVelocity::Body => self.j,
            AngularVelocity::Spatial => r * self.j * r.transpose(),
        }
    }

    fn off(&self) -> usize {
        match self.support {
            Support::Free => 3,
            Support::FixedPoint { .. } => 0,
        }
    }

    /// Rotation matrix stored in `q`.
    pub fn rotation(&self, q: &[f64]) -> Matrix3<f64> {
        let o = self.off();
        Matrix3::from_fn(|i, k| q[o + 3 * i + k])
    }

    /// Configuration vector for a position (ignored for a fixed point) and rotation.
    pub fn configuration(&self, x: [f64; 3], r: &Matrix3<f64>) -> Vec<f64> {
        let mut q = Vec::with_capacity(12);
        if self.off() == 3 {
            q.extend_from_slice(&x);
        }
        for i in 0..3 {
            for k in 0..3 {
                q.push(r[(i, k)]);
            }
        }
        q
    }

    /// Centre-of-mass position (inertial).
    pub fn com_position(&self, q: &[f64]) -> Vector3<f64> {
        match self.support {
            Support::Free => Vector3::new(q[0], q[1], q[2]),
            Support::FixedPoint { com } => self.rotation(q) * Vector3::from(com),
        }
    }

    /// Angular momentum about the rotation centre in inertial axes.
    pub fn angular_momentum(&self, q: &[f64], v: &[f64]) -> Vector3<f64> {
        let o = self.off();
        let w = Vector3::new(v[o], v[o + 1], v[o + 2]);
        let r = self.rotation(q);
        match self.velocity_axes {
            AngularVelocity::Body => r * (self.j * w),
            AngularVelocity::Spatial => self.inertia(&r) * w,
        }
    }
}

fn write3(m: &mut MatMut<'_, f64>, r0: usize, c0: usize, a: &Matrix3<f64>) {
    for i in 0..3 {
        for k in 0..3 {
            m[(r0 + i, c0 + k)] += a[(i, k)];
        }
    }
}

impl DynamicProblem for RigidBody {
    fn ndof(&self) -> usize {
        self.off() + 3
    }
    fn nq(&self) -> usize {
        self.off() + 9
    }
    fn is_lie_group(&self) -> bool {
        true
    }
    fn compose(&self, q: &[f64], delta: &[f64], out: &mut [f64]) {
        let o = self.off();
        for i in 0..o {
            out[i] = q[i] + delta[i];
        }
        let e = so3::exp(&Vector3::new(delta[o], delta[o + 1], delta[o + 2]));
        let r = match self.velocity_axes {
            AngularVelocity::Body => self.rotation(q) * e,
            AngularVelocity::Spatial => e * self.rotation(q),
        };
        for i in 0..3 {
            for k in 0..3 {
                out[o + 3 * i + k] = r[(i, k)];
            }
        }
    }
    fn residual(&mut self, _t: f64, q: &[f64], v: &[f64], a: &[f64], res: &mut [f64]) {
        let o = self.off();
        let w = Vector3::new(v[o], v[o + 1], v[o + 2]);
        let wd = Vector3::new(a[o], a[o + 1], a[o + 2]);
        let r = self.rotation(q);
        let j = self.inertia(&r);
        let mut rr = j * wd + w.cross(&(j * w));
        match self.support {
            Support::Free => {
                for i in 0..3 {
                    res[i] = self.mass * (a[i] - self.gravity[i]);
                }
            }
            Support::FixedPoint { com } => {
                let x = Vector3::from(com);
                rr -= match self.velocity_axes {
                    AngularVelocity::Body => x.cross(&(r.transpose() * self.gravity)),
                    AngularVelocity::Spatial => (r * x).cross(&self.gravity),
                } * self.mass;
            }
        }
        for i in 0..3 {
            res[o + i] = rr[i];
        }
    }
    fn tangent(
        &mut self,
        _t: f64,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        mut k: MatMut<'_, f64>,
        mut c: MatMut<'_, f64>,
        mut m: MatMut<'_, f64>,
    ) {
        use so3::hat;
        let o = self.off();
        let w = Vector3::new(v[o], v[o + 1], v[o + 2]);
        let wd = Vector3::new(a[o], a[o + 1], a[o + 2]);
        let r = self.rotation(q);
        let j = self.inertia(&r);
        for i in 0..o {
            m[(i, i)] += self.mass;
        }
        write3(&mut m, o, o, &j);
        write3(&mut c, o, o, &(hat(&w) * j - hat(&(j * w))));
        let mut kr = Matrix3::zeros();
        if self.velocity_axes == AngularVelocity::Spatial {
            // R -> exp(eta) R: J -> J + hat(eta) J - J hat(eta).
            kr += -hat(&(j * wd)) + j * hat(&wd) + hat(&w) * (j * hat(&w) - hat(&(j * w)));
        }
        if let Support::FixedPoint { com } = self.support {
            let x = Vector3::from(com);
            kr += match self.velocity_axes {
                // R -> R exp(eta): R^T g -> R^T g + hat(R^T g) eta.
                AngularVelocity::Body => -hat(&x) * hat(&(r.transpose() * self.gravity)) * self.mass,
                // R x -> R x - hat(R x) eta.
                AngularVelocity::Spatial => -hat(&self.gravity) * hat(&(r * x)) * self.mass,
            };
        }
        write3(&mut k, o, o, &kr);
    }
    fn apply_tangent_operator(&self, delta: &[f64], mut k: MatMut<'_, f64>) {
        let o = self.off();
        let d = Vector3::new(delta[o], delta[o + 1], delta[o + 2]);
        // Right update R exp(delta): T(delta); left update exp(delta) R: T(-delta).
        let t = match self.velocity_axes {
            AngularVelocity::Body => so3::tangent(&d),
            AngularVelocity::Spatial => so3::tangent(&(-d)),
        };
        let n = self.ndof();
        for i in 0..n {
            let row = Vector3::new(k[(i, o)], k[(i, o + 1)], k[(i, o + 2)]);
            let new = t.transpose() * row;
            for c in 0..3 {
                k[(i, o + c)] = new[c];
            }
        }
    }
    fn diagnose(&self, r: &[f64]) -> String {
        let o = self.off();
        let names = ["force x", "force y", "force z", "moment x", "moment y", "moment z"];
        let worst = crate::dynamics::worst_index(r);
        let label = names.get(worst + 3 - o).copied().unwrap_or("?");
        format!("rigid body '{}' {label} (DOF {worst}): residual {:.3e}", self.name, r.get(worst).copied().unwrap_or(0.0))
    }
    fn energy(&self, _t: f64, q: &[f64], v: &[f64]) -> Option<Energy> {
        let o = self.off();
        let w = Vector3::new(v[o], v[o + 1], v[o + 2]);
        let mut kin = 0.5 * w.dot(&(self.inertia(&self.rotation(q)) * w));
        if o == 3 {
            kin += 0.5 * self.mass * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        }
        Some(Energy { kinetic: kin, potential: -self.mass * self.gravity.dot(&self.com_position(q)) })
    }
    fn momentum(&self, _t: f64, q: &[f64], v: &[f64]) -> Option<Vec<f64>> {
        let l = self.angular_momentum(q, v);
        match self.support {
            Support::Free => {
                let p = Vector3::new(v[0], v[1], v[2]) * self.mass;
                let lo = self.com_position(q).cross(&p) + l;
                Some(vec![p.x, p.y, p.z, lo.x, lo.y, lo.z])
            }
            Support::FixedPoint { .. } => Some(vec![l.x, l.y, l.z]),
        }
    }
}
