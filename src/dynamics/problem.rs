//! The interface between a model and the time integrator.

use faer::{Mat, MatMut};

/// Coefficients of the iteration matrix `S = m M_t + c C_t + k K_t T(delta)`.
///
/// For both generalized-alpha forms `m = (1 - alpha_m) / ((1 - alpha_f) beta h^2)`,
/// `c = gamma / (beta h)` and `k = 1`; the Newton unknown is the configuration increment of
/// the step. For the consistent initial acceleration `m = 1`, `c = k = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterCoefs {
    /// Coefficient of `M_t = dR/da`.
    pub m: f64,
    /// Coefficient of `C_t = dR/dv`.
    pub c: f64,
    /// Coefficient of `K_t = dR/dq`.
    pub k: f64,
}

/// Energies a problem may report for monitoring.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// Kinetic energy.
    pub kinetic: f64,
    /// Potential (strain + gravity) energy.
    pub potential: f64,
}

impl Energy {
    /// Kinetic plus potential energy.
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential
    }
}

/// A second-order system `R(t, q, v, a) = M(q) a + f_int(q, v, t) - f_ext(t) = 0`.
///
/// Velocities `v` and accelerations `a` have `ndof()` entries. The configuration `q` has
/// `nq()` entries; when it is not a vector space (rotations), `compose` maps an increment in
/// the Lie algebra to the new configuration and `K_t` is the derivative with respect to a
/// right perturbation `q exp(eta)` (the integrator then asks `apply_tangent_operator` to
/// multiply it by the tangent operator `T(delta)` of the step increment).
pub trait DynamicProblem {
    /// Number of velocity degrees of freedom.
    fn ndof(&self) -> usize;

    /// Length of the configuration vector (default `ndof()`).
    fn nq(&self) -> usize {
        self.ndof()
    }

    /// True when the configuration is not a vector space (Chung-Hulbert form refuses it).
    fn is_lie_group(&self) -> bool {
        false
    }

    /// `out = q composed with the increment delta`; default `q + delta`.
    fn compose(&self, q: &[f64], delta: &[f64], out: &mut [f64]) {
        for ((o, qi), di) in out.iter_mut().zip(q).zip(delta) {
            *o = qi + di;
        }
    }

    /// Residual `r = M(q) a + f_int(q, v, t) - f_ext(t)`.
    fn residual(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], r: &mut [f64]);

    /// Tangent matrices `K_t = dR/dq`, `C_t = dR/dv`, `M_t = dR/da` (outputs arrive zeroed,
    /// `ndof x ndof`).
    fn tangent(
        &mut self,
        t: f64,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        k: MatMut<'_, f64>,
        c: MatMut<'_, f64>,
        m: MatMut<'_, f64>,
    );

    /// Right-multiply `K_t` by the tangent operator `T(delta)` of `compose` (identity for a
    /// vector space, the default).
    fn apply_tangent_operator(&self, _delta: &[f64], _k: MatMut<'_, f64>) {}

    /// Optionally assemble the iteration matrix `S = m M_t + c C_t + k K_t T(delta)` directly
    /// into `s` (cheaper for large systems); return false (default) to let the integrator
    /// combine the matrices from `tangent`.
    #[allow(clippy::too_many_arguments)]
    fn iteration_matrix(
        &mut self,
        _t: f64,
        _q: &[f64],
        _v: &[f64],
        _a: &[f64],
        _delta: &[f64],
        _coefs: IterCoefs,
        _s: &mut Mat<f64>,
    ) -> bool {
        false
    }

    /// Accept a converged step (lets connector states such as friction anchors advance).
    fn commit(&mut self, _t: f64, _q: &[f64], _v: &[f64], _a: &[f64]) {}

    /// Describe where the worst residual entry sits (DOF, connector...). The default names
    /// the DOF with the largest (or first non-finite) entry.
    fn diagnose(&self, r: &[f64]) -> String {
        default_diagnose(r)
    }

    /// Kinetic and potential energy, if the problem can tell.
    fn energy(&self, _t: f64, _q: &[f64], _v: &[f64]) -> Option<Energy> {
        None
    }

    /// Momentum (linear and/or angular, problem-defined components), if the problem can tell.
    fn momentum(&self, _t: f64, _q: &[f64], _v: &[f64]) -> Option<Vec<f64>> {
        None
    }
}

/// Index of the first non-finite entry, else of the largest one (0 for an empty slice).
pub fn worst_index(r: &[f64]) -> usize {
    if let Some(i) = r.iter().position(|x| !x.is_finite()) {
        return i;
    }
    let mut worst = 0;
    for (i, x) in r.iter().enumerate() {
        if x.abs() > r[worst].abs() {
            worst = i;
        }
    }
    worst
}

/// Names the DOF with the first non-finite or the largest residual entry.
pub fn default_diagnose(r: &[f64]) -> String {
    let worst = worst_index(r);
    if r.get(worst).is_some_and(|x| !x.is_finite()) {
        return format!("DOF {worst}: residual {}", r[worst]);
    }
    match r.get(worst) {
        Some(x) => format!("DOF {worst}: residual {x:.3e}"),
        None => "no DOFs".to_string(),
    }
}
