//! Generalized-alpha time stepping with (modified) Newton, factorization reuse and step cutting.

use std::fmt;
use std::time::Instant;

use faer::Mat;
use faer::linalg::solvers::{PartialPivLu, Solve};

use super::params::GenAlpha;
use super::problem::{DynamicProblem, Energy, IterCoefs};

/// Which generalized-alpha form is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Formulation {
    /// Arnold & Bruls (2007): equilibrium exactly at `t_{n+1}`, the alpha weights act on the
    /// auxiliary acceleration `a`; works on Lie groups (Bruls, Cardona & Arnold 2012).
    #[default]
    ArnoldBruls,
    /// Chung & Hulbert (1993): equilibrium at `t_{n+1-alpha_f}` with `a_{n+1-alpha_m}`;
    /// vector-space configurations only.
    ChungHulbert,
}

/// Newton iteration controls.
#[derive(Debug, Clone, PartialEq)]
pub struct NewtonOptions {
    /// Iterations per step attempt before the attempt fails.
    pub max_iter: usize,
    /// Relative tolerance on the configuration increment of the step.
    pub rtol: f64,
    /// Absolute tolerance on the configuration increment (units of q).
    pub atol: f64,
    /// Keep the factorized iteration matrix across iterations and steps (modified Newton).
    pub reuse_factorization: bool,
    /// Contraction rate above which the iteration matrix is refactorized.
    pub theta_max: f64,
    /// Refactorize after this many iterations on one factorization.
    pub max_iter_per_factor: usize,
    /// Refactorize at the start of the next step when a step needed more iterations than this.
    pub slow_step_iterations: usize,
    /// Damped Newton: after a fresh factorization, halve the correction until the natural
    /// monotonicity test `|S^-1 r(x + a d)| <= (1 - a/4) |d|` holds (Deuflhard), down to
    /// `a = 1/32`. For piecewise smooth residuals (contact) whose full Newton steps cycle
    /// between active sets; off by default.
    pub line_search: bool,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            max_iter: 20,
            rtol: 1e-10,
            atol: 1e-13,
            reuse_factorization: true,
            theta_max: 0.1,
            max_iter_per_factor: 8,
            slow_step_iterations: 3,
            line_search: false,
        }
    }
}

/// Run controls.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Generalized-alpha parameters.
    pub params: GenAlpha,
    /// Arnold-Bruls (default) or Chung-Hulbert.
    pub formulation: Formulation,
    /// Nominal step size.
    pub h: f64,
    /// Smallest step the cutting may reach before the run stops with a failure.
    pub h_min: f64,
    /// End time.
    pub t_end: f64,
    /// Successful steps at a cut step size before the step is doubled back towards `h`.
    pub grow_after: usize,
    /// Newton controls.
    pub newton: NewtonOptions,
    /// Record every k-th accepted step (0: only the initial and final states).
    pub record_every: usize,
    /// Record q, v, q'' (false: only times, energies and momenta).
    pub record_states: bool,
}

impl Options {
    /// Defaults for a given `rho_inf`, step and end time: `h_min = h / 1024`.
    pub fn new(rho_inf: f64, h: f64, t_end: f64) -> anyhow::Result<Self> {
        Ok(Options {
            params: GenAlpha::from_rho_inf(rho_inf)?,
            formulation: Formulation::ArnoldBruls,
            h,
            h_min: h / 1024.0,
            t_end,
            grow_after: 4,
            newton: NewtonOptions::default(),
            record_every: 1,
            record_states: true,
        })
    }
}

/// The integrator state at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Time.
    pub t: f64,
    /// Configuration (`nq` entries).
    pub q: Vec<f64>,
    /// Velocity.
    pub v: Vec<f64>,
    /// Acceleration q''.
    pub qdd: Vec<f64>,
    /// Auxiliary acceleration `a` of the Arnold-Bruls form (equals q'' for Chung-Hulbert).
    pub a: Vec<f64>,
}

/// Recorded time history.
#[derive(Debug, Clone, Default)]
pub struct History {
    /// Times.
    pub t: Vec<f64>,
    /// Configurations (empty unless `record_states`).
    pub q: Vec<Vec<f64>>,
    /// Velocities (empty unless `record_states`).
    pub v: Vec<Vec<f64>>,
    /// Accelerations (empty unless `record_states`).
    pub qdd: Vec<Vec<f64>>,
    /// Energies, when the problem reports them.
    pub energy: Vec<Option<Energy>>,
    /// Momenta, when the problem reports them.
    pub momentum: Vec<Option<Vec<f64>>>,
}

/// Run statistics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    /// Accepted steps.
    pub steps: usize,
    /// Failed step attempts (each followed by a step cut or the stop).
    pub failed_attempts: usize,
    /// Step cuts (halvings).
    pub step_cuts: usize,
    /// Halvings of a Newton correction by the line search (`NewtonOptions::line_search`).
    pub line_search_cuts: usize,
    /// Newton iterations (linear solves) over all attempts.
    pub newton_iterations: usize,
    /// Residual evaluations.
    pub residual_evaluations: usize,
    /// Factorizations of the iteration matrix.
    pub refactorizations: usize,
    /// Smallest step size used.
    pub h_min_used: f64,
    /// Wall time of the run in seconds.
    pub wall_seconds: f64,
}

impl Stats {
    /// Accepted steps per wall-clock second.
    pub fn steps_per_second(&self) -> f64 {
        if self.wall_seconds > 0.0 { self.steps as f64 / self.wall_seconds } else { f64::INFINITY }
    }
    /// Mean Newton iterations per accepted step.
    pub fn newton_per_step(&self) -> f64 {
        if self.steps > 0 { self.newton_iterations as f64 / self.steps as f64 } else { 0.0 }
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} steps ({:.0} steps/s), {:.2} Newton iterations/step, {} factorizations, {} step cuts, {} failed attempts, smallest h {:.3e}",
            self.steps,
            self.steps_per_second(),
            self.newton_per_step(),
            self.refactorizations,
            self.step_cuts,
            self.failed_attempts,
            self.h_min_used
        )
    }
}

/// Why a step attempt (or the run) failed.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// Start time of the failed step.
    pub time: f64,
    /// Step size of the failed attempt.
    pub h: f64,
    /// What went wrong (non-finite residual, divergence, no convergence, singular matrix).
    pub reason: String,
    /// Where the worst residual sits, from `DynamicProblem::diagnose`.
    pub location: String,
    /// Max-norm of the last residual.
    pub residual_norm: f64,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "time integration failed at t = {:.9e} s (step h = {:.3e} s): {}; worst residual |r| = {:.3e} at {}",
            self.time, self.h, self.reason, self.residual_norm, self.location
        )
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Reached the end time.
    Completed,
    /// Stopped: steps kept failing down to the minimum step size. Results up to
    /// `failure.time` are kept.
    Failed(Failure),
    /// The observer asked to stop at this time.
    Stopped(f64),
}

impl Status {
    /// True if the end time was reached.
    pub fn is_completed(&self) -> bool {
        matches!(self, Status::Completed)
    }
}

/// Result of a run: always carries the history up to where it got.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// How the run ended.
    pub status: Status,
    /// Recorded history.
    pub history: History,
    /// Statistics.
    pub stats: Stats,
    /// Final state (last accepted step).
    pub state: State,
}

/// One accepted step's Newton figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Newton iterations used.
    pub iterations: usize,
    /// Last contraction-rate estimate (0 if not available).
    pub theta: f64,
}

/// The generalized-alpha integrator. Holds the state and the factorized iteration matrix.
pub struct Integrator {
    opts: Options,
    n: usize,
    nq: usize,
    state: State,
    stats: Stats,
    lu: Option<PartialPivLu<f64>>,
    lu_h: f64,
    lu_stale: bool,
    km: Mat<f64>,
    cm: Mat<f64>,
    mm: Mat<f64>,
    s: Mat<f64>,
    rhs: Mat<f64>,
}

fn all_finite(x: &[f64]) -> bool {
    x.iter().all(|v| v.is_finite())
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| if v.is_nan() { f64::NAN } else { m.max(v.abs()) })
}

impl Integrator {
    /// Set up at `t0` with configuration `q0` and velocity `v0`. If `qdd0` is None the
    /// consistent initial acceleration is solved from `R(t0, q0, v0, qdd0) = 0`.
    pub fn new<P: DynamicProblem + ?Sized>(
        problem: &mut P,
        opts: Options,
        t0: f64,
        q0: &[f64],
        v0: &[f64],
        qdd0: Option<&[f64]>,
    ) -> anyhow::Result<Self> {
        let n = problem.ndof();
        let nq = problem.nq();
        if q0.len() != nq || v0.len() != n || qdd0.is_some_and(|a| a.len() != n) {
            anyhow::bail!(
                "time integration: initial state sizes q {} v {} (expected nq {} ndof {})",
                q0.len(),
                v0.len(),
                nq,
                n
            );
        }
        if !(opts.h.is_finite() && opts.h > 0.0) || !(opts.h_min > 0.0 && opts.h_min <= opts.h) {
            anyhow::bail!("time integration: step h = {} and h_min = {} must satisfy 0 < h_min <= h", opts.h, opts.h_min);
        }
        if !(opts.t_end.is_finite() && t0.is_finite() && opts.t_end >= t0) {
            anyhow::bail!("time integration: end time {} before start time {}", opts.t_end, t0);
        }
        if opts.formulation == Formulation::ChungHulbert && problem.is_lie_group() {
            anyhow::bail!("time integration: the Chung-Hulbert form needs a vector-space configuration; use Arnold-Bruls for Lie groups");
        }
        let mut it = Integrator {
            opts,
            n,
            nq,
            state: State { t: t0, q: q0.to_vec(), v: v0.to_vec(), qdd: vec![0.0; n], a: vec![0.0; n] },
            stats: Stats { h_min_used: f64::INFINITY, ..Stats::default() },
            lu: None,
            lu_h: f64::NAN,
            lu_stale: false,
            km: Mat::zeros(n, n),
            cm: Mat::zeros(n, n),
            mm: Mat::zeros(n, n),
            s: Mat::zeros(n, n),
            rhs: Mat::zeros(n, 1),
        };
        match qdd0 {
            Some(a) => it.state.qdd.copy_from_slice(a),
            None => it.initial_acceleration(problem)?,
        }
        it.state.a.copy_from_slice(&it.state.qdd);
        Ok(it)
    }

    /// Current state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Overwrite the state (e.g. to measure the amplification matrix); drops the factorization.
    pub fn set_state(&mut self, state: State) -> anyhow::Result<()> {
        if state.q.len() != self.nq || state.v.len() != self.n || state.qdd.len() != self.n || state.a.len() != self.n {
            anyhow::bail!("time integration: set_state with wrong vector sizes");
        }
        self.state = state;
        self.lu = None;
        Ok(())
    }

    /// Statistics so far.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Options in use.
    pub fn options(&self) -> &Options {
        &self.opts
    }

    fn initial_acceleration<P: DynamicProblem + ?Sized>(&mut self, problem: &mut P) -> anyhow::Result<()> {
        let n = self.n;
        let mut r = vec![0.0; n];
        let zeros = vec![0.0; n];
        let coefs = IterCoefs { m: 1.0, c: 0.0, k: 0.0 };
        let (t, q, v) = (self.state.t, self.state.q.clone(), self.state.v.clone());
        let mut qdd = vec![0.0; n];
        let mut prev = f64::INFINITY;
        for _ in 0..10 {
            problem.residual(t, &q, &v, &qdd, &mut r);
            self.stats.residual_evaluations += 1;
            if !all_finite(&r) {
                anyhow::bail!(
                    "time integration: initial residual not finite at t = {t}: {}",
                    problem.diagnose(&r)
                );
            }
            self.build_matrix(problem, t, &q, &v, &qdd, &zeros, coefs);
            let lu = self.s.partial_piv_lu();
            for i in 0..n {
                self.rhs[(i, 0)] = -r[i];
            }
            lu.solve_in_place(self.rhs.as_mut());
            let d: Vec<f64> = (0..n).map(|i| self.rhs[(i, 0)]).collect();
            if !all_finite(&d) {
                anyhow::bail!("time integration: singular mass matrix at t = {t} (cannot solve the initial acceleration)");
            }
            for i in 0..n {
                qdd[i] += d[i];
            }
            let dn = max_abs(&d);
            let an = max_abs(&qdd);
            if dn <= 1e-12 * an.max(1e-300) || dn == 0.0 || dn >= prev {
                break;
            }
            prev = dn;
        }
        self.state.qdd = qdd;
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn build_matrix<P: DynamicProblem + ?Sized>(
        &mut self,
        problem: &mut P,
        t: f64,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        delta: &[f64],
        coefs: IterCoefs,
    ) {
        self.s.fill(0.0);
        if problem.iteration_matrix(t, q, v, a, delta, coefs, &mut self.s) {
            return;
        }
        self.km.fill(0.0);
        self.cm.fill(0.0);
        self.mm.fill(0.0);
        problem.tangent(t, q, v, a, self.km.as_mut(), self.cm.as_mut(), self.mm.as_mut());
        problem.apply_tangent_operator(delta, self.km.as_mut());
        let n = self.n;
        for j in 0..n {
            for i in 0..n {
                self.s[(i, j)] = coefs.m * self.mm[(i, j)] + coefs.c * self.cm[(i, j)] + coefs.k * self.km[(i, j)];
            }
        }
    }

    /// One step attempt of size `h`. On success the state advances and the problem's `commit`
    /// is called; on failure the state is unchanged.
    pub fn step<P: DynamicProblem + ?Sized>(&mut self, problem: &mut P, h: f64) -> Result<StepInfo, Failure> {
        let n = self.n;
        let GenAlpha { alpha_m: am, alpha_f: af, gamma, beta, .. } = self.opts.params;
        let ab = self.opts.formulation == Formulation::ArnoldBruls;
        let bp = (1.0 - am) / ((1.0 - af) * beta * h * h);
        let gp = gamma / (beta * h);
        let coefs = IterCoefs { m: bp, c: gp, k: 1.0 };
        let st = &self.state;
        let t1 = st.t + h;

        // Predictor: constant acceleration.
        let mut qdd1 = st.qdd.clone();
        let mut a1: Vec<f64> = if ab {
            (0..n).map(|i| (af * st.qdd[i] + (1.0 - af) * qdd1[i] - am * st.a[i]) / (1.0 - am)).collect()
        } else {
            qdd1.clone()
        };
        let aold = if ab { st.a.clone() } else { st.qdd.clone() };
        let mut v1: Vec<f64> = (0..n).map(|i| st.v[i] + h * (1.0 - gamma) * aold[i] + h * gamma * a1[i]).collect();
        let mut delta: Vec<f64> =
            (0..n).map(|i| h * st.v[i] + h * h * (0.5 - beta) * aold[i] + h * h * beta * a1[i]).collect();

        let mut q1 = vec![0.0; self.nq];
        let mut r = vec![0.0; n];
        let mut qe = vec![0.0; self.nq];
        let mut ve = vec![0.0; n];
        let mut ae = vec![0.0; n];
        let zero_delta = vec![0.0; n];
        let nopt = self.opts.newton.clone();
        let mut refactor =
            !nopt.reuse_factorization || self.lu_stale || self.lu.is_none() || (self.lu_h - h).abs() > 1e-12 * h;
        let mut iters_on_factor = 0usize;
        let mut fresh = false;
        let mut prev_norm = f64::NAN;
        let mut theta = 0.0;
        let fail = |reason: String, r: &[f64], problem: &P, t: f64| Failure {
            time: t,
            h,
            reason,
            location: problem.diagnose(r),
            residual_norm: max_abs(r),
        };

        // Residual at the unknowns (delta, v1, qdd1): the equilibrium point of the form.
        let eval = |problem: &mut P, st: &State, delta: &[f64], v1: &[f64], qdd1: &[f64], q1: &mut [f64], qe: &mut [f64], ve: &mut [f64], ae: &mut [f64], r: &mut [f64]| -> f64 {
            problem.compose(&st.q, delta, q1);
            let te;
            if ab {
                te = t1;
                qe.copy_from_slice(q1);
                ve.copy_from_slice(v1);
                ae.copy_from_slice(qdd1);
            } else {
                te = st.t + (1.0 - af) * h;
                for i in 0..q1.len() {
                    qe[i] = (1.0 - af) * q1[i] + af * st.q[i];
                }
                for i in 0..v1.len() {
                    ve[i] = (1.0 - af) * v1[i] + af * st.v[i];
                    ae[i] = (1.0 - am) * qdd1[i] + am * st.qdd[i];
                }
            }
            problem.residual(te, qe, ve, ae, r);
            if !ab {
                for x in r.iter_mut() {
                    *x /= 1.0 - af;
                }
            }
            te
        };
        let euclid = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let da = 1.0 / (beta * h * h);
        // Trial unknowns of the line search.
        let (mut delta_t, mut v_t, mut qdd_t) = (delta.clone(), v1.clone(), qdd1.clone());
        let mut q_t = vec![0.0; self.nq];
        let mut r_t = vec![0.0; n];
        // The residual at the current unknowns is already in r (from the line search).
        let mut have_r = false;

        for k in 0..nopt.max_iter {
            let t0 = self.state.t;
            let te = if have_r {
                // q1, qe, ve, ae were left at the accepted trial point by the line search.
                if ab { t1 } else { t0 + (1.0 - af) * h }
            } else {
                let te = eval(problem, &self.state, &delta, &v1, &qdd1, &mut q1, &mut qe, &mut ve, &mut ae, &mut r);
                self.stats.residual_evaluations += 1;
                te
            };
            have_r = false;
            if !all_finite(&r) {
                self.stats.failed_attempts += 1;
                return Err(fail(format!("residual not finite (Newton iteration {k})"), &r, problem, t0));
            }
            let mut built_here = false;
            if refactor {
                let dl = if ab { delta.clone() } else { zero_delta.clone() };
                self.build_matrix(problem, te, &qe, &ve, &ae, &dl, coefs);
                if !self.s.as_ref().is_all_finite() {
                    self.stats.failed_attempts += 1;
                    return Err(fail(format!("iteration matrix not finite (Newton iteration {k})"), &r, problem, t0));
                }
                self.lu = Some(self.s.partial_piv_lu());
                self.lu_h = h;
                self.stats.refactorizations += 1;
                self.lu_stale = false;
                iters_on_factor = 0;
                fresh = true;
                built_here = true;
                refactor = false;
            }
            for i in 0..n {
                self.rhs[(i, 0)] = -r[i];
            }
            if let Some(lu) = &self.lu {
                lu.solve_in_place(self.rhs.as_mut());
            }
            self.stats.newton_iterations += 1;
            iters_on_factor += 1;
            let d: Vec<f64> = (0..n).map(|i| self.rhs[(i, 0)]).collect();
            if !all_finite(&d) {
                if !fresh {
                    refactor = true;
                    continue;
                }
                self.stats.failed_attempts += 1;
                self.lu = None;
                return Err(fail(format!("singular iteration matrix (Newton iteration {k})"), &r, problem, t0));
            }
            // Damped Newton on a fresh tangent (the true Newton direction): halve the step
            // until the simplified correction at the trial point, with the same factorization,
            // is smaller than the full correction (natural monotonicity). The accepted trial's
            // residual is kept for the next iteration.
            let mut alpha = 1.0;
            if nopt.line_search && built_here {
                let dn = euclid(&d);
                loop {
                    for i in 0..n {
                        delta_t[i] = delta[i] + alpha * d[i];
                        v_t[i] = v1[i] + alpha * gp * d[i];
                        // (the auxiliary acceleration a1 does not enter the residual)
                        if ab {
                            qdd_t[i] = qdd1[i] + alpha * bp * d[i];
                        } else {
                            qdd_t[i] = qdd1[i] + alpha * da * d[i];
                        }
                    }
                    eval(problem, &self.state, &delta_t, &v_t, &qdd_t, &mut q_t, &mut qe, &mut ve, &mut ae, &mut r_t);
                    self.stats.residual_evaluations += 1;
                    let ok = if all_finite(&r_t) {
                        for i in 0..n {
                            self.rhs[(i, 0)] = -r_t[i];
                        }
                        if let Some(lu) = &self.lu {
                            lu.solve_in_place(self.rhs.as_mut());
                        }
                        let dt = euclid(&(0..n).map(|i| self.rhs[(i, 0)]).collect::<Vec<_>>());
                        dt.is_finite() && dt <= (1.0 - 0.25 * alpha) * dn
                    } else {
                        false
                    };
                    if ok || alpha <= 1.0 / 32.0 {
                        if all_finite(&r_t) {
                            r.copy_from_slice(&r_t);
                            q1.copy_from_slice(&q_t);
                            have_r = true;
                        }
                        break;
                    }
                    alpha *= 0.5;
                    self.stats.line_search_cuts += 1;
                }
            }
            // Update the unknowns consistently with the integration formulas.
            for i in 0..n {
                let di = alpha * d[i];
                delta[i] += di;
                v1[i] += gp * di;
                if ab {
                    a1[i] += da * di;
                    qdd1[i] += bp * di;
                } else {
                    qdd1[i] += da * di;
                }
            }
            let norm = d
                .iter()
                .zip(&delta)
                .fold(0.0f64, |m, (di, xi)| m.max(alpha * di.abs() / (nopt.atol + nopt.rtol * xi.abs())));
            // Accept when the last correction is within tolerance and the contraction-rate
            // estimate of the remaining error is too. The first test matters with an old
            // factorization: d1/d0 can underestimate the rate (d0 carries the predictor error
            // that the old matrix removes well), and an error of rtol * delta in the
            // increment becomes an error of order rtol * delta / h in the velocities. A damped
            // correction is never a converged one.
            let converged = alpha == 1.0
                && if k == 0 || !prev_norm.is_finite() || prev_norm == 0.0 {
                    norm <= 1e-3
                } else {
                    theta = norm / prev_norm;
                    norm <= 1.0 && theta < 1.0 && theta / (1.0 - theta) * norm <= 1.0
                };
            if alpha < 1.0 && k > 0 && prev_norm.is_finite() && prev_norm > 0.0 {
                theta = norm / prev_norm;
            }
            if converged || norm == 0.0 {
                // q1: the configuration of this iteration's residual (after a line search the
                // accepted trial's, compose(q, delta)); the last correction is within tolerance.
                if !ab {
                    a1.copy_from_slice(&qdd1);
                }
                let st = &mut self.state;
                st.t = t1;
                st.q.copy_from_slice(&q1);
                st.v = v1;
                st.qdd = qdd1;
                st.a = a1;
                problem.commit(st.t, &st.q, &st.v, &st.qdd);
                self.stats.steps += 1;
                self.stats.h_min_used = self.stats.h_min_used.min(h);
                // A slow step with an old factorization: the next step starts with a fresh one.
                self.lu_stale = k + 1 > nopt.slow_step_iterations;
                return Ok(StepInfo { iterations: k + 1, theta });
            }
            if k > 0 && theta >= 1.0 {
                if fresh && iters_on_factor >= 2 && !(nopt.line_search && alpha < 1.0) {
                    self.stats.failed_attempts += 1;
                    self.lu = None;
                    return Err(fail(format!("Newton diverging (contraction rate {theta:.2} at iteration {k})"), &r, problem, t0));
                }
                refactor = true;
            } else if !nopt.reuse_factorization
                || (k > 0 && theta > nopt.theta_max)
                || iters_on_factor >= nopt.max_iter_per_factor
                || (nopt.line_search && alpha < 1.0)
            {
                refactor = true;
            }
            if refactor {
                fresh = false;
            }
            prev_norm = norm;
        }
        self.stats.failed_attempts += 1;
        self.lu = None;
        Err(fail(
            format!("Newton did not converge in {} iterations (last contraction rate {theta:.2})", nopt.max_iter),
            &r,
            problem,
            self.state.t,
        ))
    }

    fn record<P: DynamicProblem + ?Sized>(&self, problem: &P, hist: &mut History) {
        let st = &self.state;
        hist.t.push(st.t);
        if self.opts.record_states {
            hist.q.push(st.q.clone());
            hist.v.push(st.v.clone());
            hist.qdd.push(st.qdd.clone());
        }
        hist.energy.push(problem.energy(st.t, &st.q, &st.v));
        hist.momentum.push(problem.momentum(st.t, &st.q, &st.v));
    }

    /// Integrate to `t_end`.
    pub fn run<P: DynamicProblem + ?Sized>(&mut self, problem: &mut P) -> RunResult {
        self.run_with_observer(problem, &mut |_: &State| true)
    }

    /// Integrate to `t_end`, calling `observer` after every accepted step; it returns false to
    /// stop the run (status `Stopped`).
    pub fn run_with_observer<P: DynamicProblem + ?Sized>(
        &mut self,
        problem: &mut P,
        observer: &mut dyn FnMut(&State) -> bool,
    ) -> RunResult {
        let start = Instant::now();
        let mut hist = History::default();
        self.record(problem, &mut hist);
        let h_nom = self.opts.h;
        let t_end = self.opts.t_end;
        let mut h_cur = h_nom;
        let mut good = 0usize;
        let mut since_record = 0usize;
        let mut recorded_last = true;
        let mut status = Status::Completed;
        while self.state.t < t_end {
            let remaining = t_end - self.state.t;
            if remaining <= 1e-12 * h_nom.max(t_end.abs() * 1e-4) {
                self.state.t = t_end;
                break;
            }
            // Absorb a last partial step into the previous one when it is tiny.
            let h = if remaining <= h_cur * (1.0 + 1e-6) { remaining } else { h_cur };
            let last = h == remaining;
            match self.step(problem, h) {
                Ok(_) => {
                    if last {
                        self.state.t = t_end;
                    }
                    good += 1;
                    if h_cur < h_nom && good >= self.opts.grow_after {
                        h_cur = (2.0 * h_cur).min(h_nom);
                        good = 0;
                    }
                    since_record += 1;
                    recorded_last = false;
                    if self.opts.record_every > 0 && since_record >= self.opts.record_every {
                        self.record(problem, &mut hist);
                        since_record = 0;
                        recorded_last = true;
                    }
                    if !observer(&self.state) {
                        status = Status::Stopped(self.state.t);
                        break;
                    }
                }
                Err(f) => {
                    good = 0;
                    let h_next = 0.5 * h.min(h_cur);
                    if h_next < self.opts.h_min {
                        let mut f = f;
                        f.reason = format!(
                            "{}; step cut down to h = {:.3e} s (minimum {:.3e} s) without success",
                            f.reason, h, self.opts.h_min
                        );
                        status = Status::Failed(f);
                        break;
                    }
                    h_cur = h_next;
                    self.stats.step_cuts += 1;
                }
            }
        }
        if !recorded_last {
            self.record(problem, &mut hist);
        }
        self.stats.wall_seconds += start.elapsed().as_secs_f64();
        RunResult { status, history: hist, stats: self.stats.clone(), state: self.state.clone() }
    }
}
