//! Linear run-up in the system's modal coordinates: the linearized precursor of the nonlinear
//! run-up. The modal equations at rest are integrated with a commanded reference speed
//! Omega_ref(t) (linear ramp), speed-dependent gyroscopic (and, when computed, stress
//! stiffening) terms, and the rotating loads of the imbalances and of the sleeve's tumble:
//!
//! z'' + (C + Omega_ref(t) sum_b r_b G_b) z' + (K + Omega_ref(t)^2 sum_b r_b^2 Kw_b) z = Phi^T f(t).
//!
//! Every rotating load is a d'Alembert force -m a of a point (or a body's mass) carried on a
//! circle about a spin axis: with the radial vector d (at angle zero) and the axis e, the force
//! is m [Omega^2 R(theta) d - Omega' e x R(theta) d]. See docs/SYSTEM_MODEL.md for what is
//! neglected (first order in offset and tilt, no parametric terms, no tilt couples).

use super::commands::Solved;
use super::model::{Attachment, BodyRef, SystemModel};
use crate::dynamics::{Formulation, Integrator, Options, Status};
use crate::dynamics::DynamicProblem;
use crate::error::InputError;
use crate::signal::{Channel, OrderSettings, TimeData};
use faer::{Mat, MatMut, c64};
use nalgebra::Vector3;
use serde::Serialize;
use std::f64::consts::TAU;
use std::path::Path;

/// Run-up settings.
#[derive(Debug, Clone)]
pub struct RunupOptions {
    /// Start speed of the reference rotor (rpm); default the model's speed range start.
    pub from_rpm: Option<f64>,
    /// End speed (rpm); default the model's speed range end.
    pub to_rpm: Option<f64>,
    /// Ramp duration (s).
    pub duration_s: f64,
    /// Constant-speed hold after the ramp (s).
    pub hold_s: f64,
    /// Time step (s); default 1 / (20 f_max).
    pub dt: Option<f64>,
    /// Spectral radius at infinity of the generalized-alpha scheme.
    pub rho_inf: f64,
    /// Apply the imbalances.
    pub imbalance: bool,
    /// Apply the tumble of offset/tilted spinning frames.
    pub tumble: bool,
    /// Write PNGs (the CSV and JSON are always written when an output directory is given).
    pub plots: bool,
}

impl Default for RunupOptions {
    fn default() -> Self {
        RunupOptions { from_rpm: None, to_rpm: None, duration_s: 10.0, hold_s: 0.0, dt: None, rho_inf: 0.9, imbalance: true, tumble: true, plots: true }
    }
}

/// Commanded reference speed: linear ramp, then a hold.
#[derive(Debug, Clone, Copy)]
pub struct Profile {
    /// Start (rad/s).
    pub w0: f64,
    /// End (rad/s).
    pub w1: f64,
    /// Ramp duration (s).
    pub t_ramp: f64,
}

impl Profile {
    /// Speed (rad/s), its derivative (rad/s^2) and the angle (rad) at time t.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        if self.t_ramp > 0.0 && t < self.t_ramp {
            let a = (self.w1 - self.w0) / self.t_ramp;
            (self.w0 + a * t, a, self.w0 * t + 0.5 * a * t * t)
        } else {
            let th_ramp = 0.5 * (self.w0 + self.w1) * self.t_ramp;
            (self.w1, 0.0, th_ramp + self.w1 * (t - self.t_ramp.max(0.0)))
        }
    }
}

/// A load rotating with a rotor, in modal coordinates: the force at rotor angle theta is
/// (Omega^2 cos + Omega' sin) u + (Omega^2 sin - Omega' cos) w, with u = Phi^T (m d) and
/// w = Phi^T (m e x d) applied through the attachment kinematics.
#[derive(Debug, Clone)]
pub struct RotatingLoad {
    /// What it is ("imbalance 'crown'", "tumble of 'shaft'").
    pub label: String,
    /// Rotor frame whose angle turns it.
    pub rotor: usize,
    /// Rotor speed per reference speed.
    pub ratio: f64,
    /// Modal load of the radial part.
    pub u: Vec<f64>,
    /// Modal load of the tangential part.
    pub w: Vec<f64>,
    /// m |d| (kg m).
    pub mass_radius: f64,
}

/// One rotating load as reported.
#[derive(Debug, Clone, Serialize)]
pub struct LoadInfo {
    /// Label.
    pub label: String,
    /// Rotor (frame name).
    pub rotor: String,
    /// Mass (kg).
    pub mass_kg: f64,
    /// Radius of the circle its mass centre runs on (m).
    pub radius_m: f64,
    /// Product (kg m).
    pub mass_radius_kg_m: f64,
}

/// Peak of one order in one sensor.
#[derive(Debug, Clone, Serialize)]
pub struct OrderPeak {
    /// Order label ("1x shaft").
    pub label: String,
    /// Order per reference revolution.
    pub order: f64,
    /// Sensor.
    pub sensor: String,
    /// Peak amplitude (sensor unit, peak).
    pub peak_amplitude: f64,
    /// Reference speed at the peak (rpm).
    pub peak_rpm: f64,
    /// Unit.
    pub unit: String,
}

/// Summary of a run-up (runup.json).
#[derive(Debug, Clone, Serialize)]
pub struct RunupSummary {
    /// Model name.
    pub model: String,
    /// Reference rotor.
    pub reference: String,
    /// Start and end speed of the reference (rpm).
    pub rpm_range: [f64; 2],
    /// Ramp and hold (s).
    pub duration_s: f64,
    /// Hold (s).
    pub hold_s: f64,
    /// Time step (s).
    pub dt_s: f64,
    /// Output sample interval (s).
    pub dt_out_s: f64,
    /// Generalized-alpha rho_inf.
    pub rho_inf: f64,
    /// Modal coordinates.
    pub modes: usize,
    /// Accepted steps.
    pub steps: usize,
    /// Steps per wall second.
    pub steps_per_second: f64,
    /// Newton iterations per step (the shared integrator checks convergence with a second
    /// solve; the first already solves the linear step exactly).
    pub newton_iterations_per_step: f64,
    /// Wall time of the integration (s).
    pub integration_s: f64,
    /// Rotating loads.
    pub loads: Vec<LoadInfo>,
    /// Order peaks of every sensor.
    pub order_peaks: Vec<OrderPeak>,
    /// Forward and backward whirl order peaks of the lateral sensor pair (sensor named
    /// "x+iy forward" / "x+iy backward"): radius of the circular whirl component.
    pub whirl_order_peaks: Vec<OrderPeak>,
    /// Files written.
    pub files: Vec<String>,
    /// Units.
    pub units: String,
}

/// Time histories of a run-up (output samples).
#[derive(Debug, Clone)]
pub struct RunupResult {
    /// Output sample interval (s); samples start at t = 0.
    pub dt_out: f64,
    /// Reference speed (rpm) per sample.
    pub rpm_ref: Vec<f64>,
    /// Reference angle (rad) per sample.
    pub theta_ref: Vec<f64>,
    /// Sensor names.
    pub sensor_names: Vec<String>,
    /// Sensor readings (m) per sensor per sample.
    pub sensors: Vec<Vec<f64>>,
    /// Modal coordinates at the last sample.
    pub z_end: Vec<f64>,
    /// Summary.
    pub summary: RunupSummary,
    /// True when the speeds are the simulated ones (free spin), not the commanded profile.
    pub nonlinear: bool,
}


/// Modal load of force `f` at point `at` of attachment `a`: Phi^T E^T f, E = [I, -skew(r)].
fn point_load(phi: &Mat<f64>, a: &Attachment, at: Vector3<f64>, f: Vector3<f64>) -> Vec<f64> {
    let Some(d) = a.dofs else { return vec![0.0; phi.ncols()] };
    let mom = (at - a.node).cross(&f);
    let row: Vec<(usize, f64)> = (0..3).map(|i| (d[i], f[i])).chain((0..3).map(|i| (d[3 + i], mom[i]))).collect();
    super::linear::row_on_basis(phi, &row)
}

/// Radial vector of point `p` from the axis through `o` along unit `e`.
fn radial(p: Vector3<f64>, o: Vector3<f64>, e: Vector3<f64>) -> Vector3<f64> {
    let v = p - o;
    v - e * e.dot(&v)
}

/// Mass, mass centre and modal loads (m x 3, unit acceleration per column, force m a
/// distributed by the body's own mass) of a body.
fn body_inertia(s: &Solved, rigid: &[Vec<f64>], body: BodyRef) -> Option<(f64, Vector3<f64>, [Vec<f64>; 3])> {
    let phi = &s.basis.phi;
    let m = phi.ncols();
    match body {
        BodyRef::Ground => None,
        BodyRef::Rigid(r) => {
            let rb = &s.model.rigid[r];
            let cols = [0, 1, 2].map(|c| (0..m).map(|j| rb.mass * phi[(rb.offset + c, j)]).collect());
            Some((rb.mass, rb.centre, cols))
        }
        BodyRef::Part(p) => {
            let b = &s.sys.blocks[p];
            let (off, nr) = (b.offset, b.m.nrows());
            // Rigid fields restricted to the block: M_b T gives the body's own inertia load.
            let field = |c: usize| Mat::<f64>::from_fn(nr, 1, |i, _| rigid[c][off + i]);
            let mt: Vec<Mat<f64>> = (0..6).map(|c| &*b.m * field(c)).collect();
            let dot = |a: usize, bm: &Mat<f64>| (0..nr).map(|i| rigid[a][off + i] * bm[(i, 0)]).sum::<f64>();
            let mass = dot(0, &mt[0]);
            if mass.is_nan() || mass <= 0.0 {
                return None;
            }
            // t_y.M r_z = m c_x, t_z.M r_x = m c_y, t_x.M r_y = m c_z.
            let c = Vector3::new(dot(1, &mt[5]), dot(2, &mt[3]), dot(0, &mt[4])) / mass;
            let pb = phi.subrows(off, nr);
            let cols = [0, 1, 2].map(|k| (0..m).map(|j| (0..nr).map(|i| pb[(i, j)] * mt[k][(i, 0)]).sum()).collect());
            Some((mass, c, cols))
        }
    }
}

/// The frame a body moves with (None for ground).
pub(crate) fn body_frame(model: &SystemModel, b: BodyRef) -> Option<usize> {
    match b {
        BodyRef::Ground => None,
        BodyRef::Part(p) => model.parts[p].frame,
        BodyRef::Rigid(r) => model.rigid[r].frame,
    }
}

/// In-plane axes of a balancing plane normal to the spin axis `e`: x is the global x
/// projected on the plane (global y if e is along x), y = e x x. Angles in the plane are
/// measured from x about e: the absolute angle reference of balancing.
pub(crate) fn plane_axes(e: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let gx = Vector3::x();
    let ex = (gx - e * e.dot(&gx)).try_normalize(1e-9).unwrap_or_else(Vector3::y);
    (ex, e.cross(&ex))
}

/// The rotating loads of the model: every imbalance about its body's spin axis, and the
/// tumble of every spinning frame carried by a spinning parent (its axis offset and tilted
/// from the parent's): each body of that frame runs with the parent on the circle that the
/// frame's axis, at the body's axial station, describes about the parent's axis.
pub fn rotating_loads(s: &Solved, imbalance: bool, tumble: bool) -> anyhow::Result<(Vec<RotatingLoad>, Vec<LoadInfo>)> {
    let model = &s.model;
    let phi = &s.basis.phi;
    let m = phi.ncols();
    let mut loads = Vec::new();
    let mut info = Vec::new();
    if imbalance {
        for pm in &model.point_masses {
            let who = format!("imbalance '{}'", pm.name);
            let f = body_frame(model, pm.attach.body).ok_or_else(|| InputError::in_file(&model.file, format!("{who}: its body is not in a spinning frame")))?;
            let fr = &model.frames[f];
            let Some(e) = fr.spin_axis else {
                return Err(InputError::in_file(&model.file, format!("{who}: frame '{}' of its body does not spin", fr.name)).into());
            };
            let d = radial(pm.at, fr.origin, e);
            let u = point_load(phi, &pm.attach, pm.at, d * pm.mass);
            let w = point_load(phi, &pm.attach, pm.at, e.cross(&d) * pm.mass);
            loads.push(RotatingLoad { label: who.clone(), rotor: f, ratio: model.rotor_speed(f, 1.0), u, w, mass_radius: pm.mass * d.norm() });
            info.push(LoadInfo { label: who, rotor: fr.name.clone(), mass_kg: pm.mass, radius_m: d.norm(), mass_radius_kg_m: pm.mass * d.norm() });
        }
    }
    if tumble {
        let rigid = super::linear::rigid_motions(model);
        for (fi, fr) in model.frames.iter().enumerate() {
            let (Some(e_f), Some(p)) = (fr.spin_axis, fr.parent) else { continue };
            let par = &model.frames[p];
            let Some(e_p) = par.spin_axis else { continue };
            let mut u = vec![0.0; m];
            let mut w = vec![0.0; m];
            let (mut mass, mut first) = (0.0, Vector3::zeros());
            let mut bodies: Vec<BodyRef> = (0..model.parts.len()).map(BodyRef::Part).collect();
            bodies.extend((0..model.rigid.len()).map(BodyRef::Rigid));
            for b in bodies {
                if body_frame(model, b) != Some(fi) {
                    continue;
                }
                let Some((mb, c, cols)) = body_inertia(s, &rigid, b) else { continue };
                // The frame's axis at the body's axial station (the body is axisymmetric
                // about it; its reduced mass centre may sit slightly off).
                let pa = fr.origin + e_f * e_f.dot(&(c - fr.origin));
                let d = radial(pa, par.origin, e_p);
                let t = e_p.cross(&d);
                for j in 0..m {
                    u[j] += (0..3).map(|k| cols[k][j] * d[k]).sum::<f64>();
                    w[j] += (0..3).map(|k| cols[k][j] * t[k]).sum::<f64>();
                }
                mass += mb;
                first += d * mb;
            }
            for pm in &model.point_masses {
                if body_frame(model, pm.attach.body) != Some(fi) {
                    continue;
                }
                let pa = fr.origin + e_f * e_f.dot(&(pm.at - fr.origin));
                let d = radial(pa, par.origin, e_p);
                let uu = point_load(phi, &pm.attach, pm.at, d * pm.mass);
                let ww = point_load(phi, &pm.attach, pm.at, e_p.cross(&d) * pm.mass);
                for j in 0..m {
                    u[j] += uu[j];
                    w[j] += ww[j];
                }
                mass += pm.mass;
                first += d * pm.mass;
            }
            if mass <= 0.0 {
                continue;
            }
            let label = format!("tumble of '{}'", fr.name);
            loads.push(RotatingLoad { label: label.clone(), rotor: p, ratio: model.rotor_speed(p, 1.0), u, w, mass_radius: first.norm() });
            info.push(LoadInfo { label, rotor: par.name.clone(), mass_kg: mass, radius_m: first.norm() / mass, mass_radius_kg_m: first.norm() });
        }
    }
    Ok((loads, info))
}

/// The modal run-up problem for the time integrator.
struct ModalProblem {
    k: Mat<f64>,
    c: Mat<f64>,
    g: Mat<f64>,
    kw: Mat<f64>,
    loads: Vec<RotatingLoad>,
    profile: Profile,
}

impl ModalProblem {
    fn force(&self, t: f64, out: &mut [f64]) {
        out.iter_mut().for_each(|x| *x = 0.0);
        let (w, wd, th) = self.profile.at(t);
        for l in &self.loads {
            let (om, omd, ang) = (l.ratio * w, l.ratio * wd, l.ratio * th);
            let (s, c) = ang.sin_cos();
            let (a, b) = (om * om * c + omd * s, om * om * s - omd * c);
            for ((o, u), v) in out.iter_mut().zip(&l.u).zip(&l.w) {
                *o += a * u + b * v;
            }
        }
    }
}

impl DynamicProblem for ModalProblem {
    fn ndof(&self) -> usize {
        self.k.nrows()
    }
    fn residual(&mut self, t: f64, q: &[f64], v: &[f64], a: &[f64], r: &mut [f64]) {
        let n = self.ndof();
        self.force(t, r);
        let w = self.profile.at(t).0;
        let w2 = w * w;
        for i in 0..n {
            r[i] = a[i] - r[i];
        }
        for j in 0..n {
            let (qj, vj) = (q[j], v[j]);
            for i in 0..n {
                r[i] += (self.c[(i, j)] + w * self.g[(i, j)]) * vj + (self.k[(i, j)] + w2 * self.kw[(i, j)]) * qj;
            }
        }
    }
    fn tangent(&mut self, t: f64, _q: &[f64], _v: &[f64], _a: &[f64], mut k: MatMut<'_, f64>, mut c: MatMut<'_, f64>, mut m: MatMut<'_, f64>) {
        let w = self.profile.at(t).0;
        let n = self.ndof();
        for j in 0..n {
            for i in 0..n {
                k[(i, j)] = self.k[(i, j)] + w * w * self.kw[(i, j)];
                c[(i, j)] = self.c[(i, j)] + w * self.g[(i, j)];
            }
            m[(j, j)] = 1.0;
        }
    }
}

/// Speed-summed gyroscopic and stiffening matrices per unit reference speed (squared).
fn speed_matrices(s: &Solved) -> (Mat<f64>, Mat<f64>) {
    let m = s.basis.phi.ncols();
    let mut g = Mat::<f64>::zeros(m, m);
    for (r, gb) in &s.basis.g {
        g += gb * faer::Scale(*r);
    }
    let mut kw = Mat::<f64>::zeros(m, m);
    for (r, kb) in &s.basis.kw {
        kw += kb * faer::Scale(r * r);
    }
    (g, kw)
}

/// Steady response at constant reference speed `omega_ref` (rad/s) by the harmonic solution
/// of the same modal equations, one rotor frequency per load: for every load, the complex
/// sensor amplitudes y such that reading = Re(y e^{i theta_rotor}).
pub fn harmonic_response(s: &Solved, loads: &[RotatingLoad], omega_ref: f64) -> anyhow::Result<Vec<Vec<c64>>> {
    let m = s.basis.phi.ncols();
    let (g, kw) = speed_matrices(s);
    let rows: Vec<Vec<f64>> = s.model.sensors.iter().map(|x| super::linear::row_on_basis(&s.basis.phi, &x.row)).collect();
    let mut out = Vec::new();
    for l in loads {
        let om = l.ratio * omega_ref;
        let a = Mat::<c64>::from_fn(m, m, |i, j| {
            let k = s.basis.k[(i, j)] + omega_ref * omega_ref * kw[(i, j)] - if i == j { om * om } else { 0.0 };
            c64::new(k, om * (s.basis.c[(i, j)] + omega_ref * g[(i, j)]))
        });
        // cos u + sin w = Re(e^{i theta} (u - i w)).
        let rhs = Mat::<c64>::from_fn(m, 1, |i, _| c64::new(om * om * l.u[i], -om * om * l.w[i]));
        let lu = a.partial_piv_lu();
        let z = faer::linalg::solvers::Solve::solve(&lu, rhs.as_ref());
        out.push(rows.iter().map(|r| (0..m).map(|j| z[(j, 0)] * r[j]).sum()).collect());
    }
    Ok(out)
}

/// Integrate the run-up; no files written.
/// The time step and end time of a run-up (linear or nonlinear), checked: duration and hold
/// >= 0 with a positive total, the step `--dt` or 1/(20 f_max), at most 5e7 steps.
pub fn time_grid(model: &SystemModel, opts: &RunupOptions) -> anyhow::Result<(f64, f64)> {
    let file = &model.file;
    if !(opts.duration_s.is_finite() && opts.duration_s >= 0.0 && opts.hold_s.is_finite() && opts.hold_s >= 0.0 && opts.duration_s + opts.hold_s > 0.0) {
        return Err(InputError::in_file(file, format!("run-up: --duration {} s (and hold {} s) must be >= 0 with a positive total", opts.duration_s, opts.hold_s)).into());
    }
    let f_max = model.spec.analysis.f_max_hz;
    let h = match opts.dt {
        Some(d) => d,
        None => {
            if !(f_max.is_finite() && f_max > 0.0) {
                return Err(InputError::in_file(file, format!("run-up: analysis.f_max_hz = {f_max} must be > 0 for the default step (or give --dt)")).into());
            }
            1.0 / (20.0 * f_max)
        }
    };
    if !(h.is_finite() && h > 0.0) {
        return Err(InputError::in_file(file, format!("run-up: --dt {h} s must be > 0")).into());
    }
    let t_end = opts.duration_s + opts.hold_s;
    if t_end / h > 5.0e7 {
        return Err(InputError::in_file(file, format!("run-up: {t_end} s at dt {h} s is more than 5e7 steps")).into());
    }
    Ok((h, t_end))
}

pub fn simulate(s: &Solved, opts: &RunupOptions) -> anyhow::Result<RunupResult> {
    let model = &s.model;
    let file = &model.file;
    let [lo, hi] = model.spec.operating.speed_range_rpm;
    let (from, to) = (opts.from_rpm.unwrap_or(lo), opts.to_rpm.unwrap_or(hi));
    if !(from.is_finite() && to.is_finite() && from >= 0.0 && to >= 0.0) {
        return Err(InputError::in_file(file, format!("run-up: --from {from} and --to {to} rpm must be finite and >= 0")).into());
    }
    let f_max = model.spec.analysis.f_max_hz;
    let (h, t_end) = time_grid(model, opts)?;
    let k_rpm = TAU / 60.0;
    let profile = Profile { w0: from * k_rpm, w1: to * k_rpm, t_ramp: opts.duration_s };
    let (loads, info) = rotating_loads(s, opts.imbalance, opts.tumble)?;
    let (g, kw) = speed_matrices(s);
    let m = s.basis.phi.ncols();
    let mut prob = ModalProblem { k: s.basis.k.clone(), c: s.basis.c.clone(), g, kw, loads, profile };
    let rows: Vec<Vec<f64>> = model.sensors.iter().map(|x| super::linear::row_on_basis(&s.basis.phi, &x.row)).collect();
    // Output at >= 4 f_max (the content above f_max is outside the modal model's validity).
    let decim = if f_max > 0.0 { ((1.0 / (4.0 * f_max)) / h).floor().max(1.0) as usize } else { 1 };
    let dt_out = h * decim as f64;
    let mut io = Options::new(opts.rho_inf, h, t_end)?;
    io.formulation = Formulation::ChungHulbert;
    io.record_every = 0;
    io.record_states = false;
    // The step is linear: a fresh factorization solves it in one iteration (the second only
    // confirms); a reused one would be off by the change of Omega G over the step.
    io.newton.reuse_factorization = false;
    let zeros = vec![0.0; m];
    let mut integ = Integrator::new(&mut prob, io, 0.0, &zeros, &zeros, None)?;
    let mut sensors: Vec<Vec<f64>> = vec![vec![0.0]; rows.len()];
    let mut step = 0usize;
    let mut last_z = zeros.clone();
    let res = integ.run_with_observer(&mut prob, &mut |st| {
        step += 1;
        if step.is_multiple_of(decim) {
            for (y, r) in sensors.iter_mut().zip(&rows) {
                y.push(r.iter().zip(&st.q).map(|(a, b)| a * b).sum());
            }
        }
        last_z.copy_from_slice(&st.q);
        true
    });
    if let Status::Failed(f) = &res.status {
        anyhow::bail!("run-up of '{}': {f}", file.display());
    }
    let ns = sensors.first().map(Vec::len).unwrap_or(1);
    let (rpm_ref, theta_ref): (Vec<f64>, Vec<f64>) = (0..ns).map(|i| {
        let (w, _, th) = profile.at(i as f64 * dt_out);
        (w / k_rpm, th)
    }).unzip();
    let summary = RunupSummary {
        model: model.name.clone(),
        reference: model.frames[model.reference].name.clone(),
        rpm_range: [from, to],
        duration_s: opts.duration_s,
        hold_s: opts.hold_s,
        dt_s: h,
        dt_out_s: dt_out,
        rho_inf: opts.rho_inf,
        modes: m,
        steps: res.stats.steps,
        steps_per_second: res.stats.steps_per_second(),
        newton_iterations_per_step: res.stats.newton_per_step(),
        integration_s: res.stats.wall_seconds,
        loads: info,
        order_peaks: Vec::new(),
        whirl_order_peaks: Vec::new(),
        files: Vec::new(),
        units: "SI: time s, speed 1/min, angle rad, sensor readings m".into(),
    };
    Ok(RunupResult { dt_out, rpm_ref, theta_ref, sensor_names: model.sensors.iter().map(|x| x.name.clone()).collect(), sensors, z_end: last_z, summary, nonlinear: false })
}

/// Orders of the model per reference revolution, with labels.
pub fn orders_per_reference(model: &SystemModel) -> Vec<(String, f64)> {
    model.orders.iter().map(|o| (o.label.clone(), o.multiple * model.rotor_speed(o.rotor, 1.0).abs())).collect()
}

/// Order analysis block: a power of two of about 0.3 s.
fn order_block(dt: f64) -> usize {
    let n = (0.3 / dt).max(64.0);
    2usize.pow(n.log2().round() as u32)
}

/// Order amplitudes of one signal over the reference rpm and the peak of every order (rpm
/// refined by a parabola through the three points around the maximum).
pub fn order_peaks(x: &[f64], dt: f64, rpm: &[f64], orders: &[(String, f64)]) -> anyhow::Result<(crate::signal::OrderTable, Vec<(f64, f64)>)> {
    order_peaks_block(x, dt, rpm, orders, order_block(dt))
}

/// [`order_peaks`] with an analysis block of `block` samples (a power of two; a short
/// run-up needs blocks shorter than the default 0.3 s, which would span a large part of
/// its speed range).
pub fn order_peaks_block(x: &[f64], dt: f64, rpm: &[f64], orders: &[(String, f64)], block: usize) -> anyhow::Result<(crate::signal::OrderTable, Vec<(f64, f64)>)> {
    let (a, b) = (rpm.first().copied().unwrap_or(0.0), rpm.last().copied().unwrap_or(0.0));
    let step = ((b - a).abs() / 280.0).max(1.0);
    let ks: Vec<f64> = orders.iter().map(|o| o.1).collect();
    let table = crate::signal::order_analysis(x, dt, rpm, &OrderSettings::new(&ks, a, b, step, block))?;
    let peaks = (0..ks.len())
        .map(|k| {
            let col = table.column(k);
            let Some((i, &p)) = col.iter().enumerate().filter(|(_, v)| v.is_finite()).max_by(|x, y| x.1.total_cmp(y.1)) else {
                return (f64::NAN, f64::NAN);
            };
            let mut r = table.rpm_block[i];
            if i > 0 && i + 1 < col.len() && col[i - 1].is_finite() && col[i + 1].is_finite() {
                let (y0, y2) = (col[i - 1], col[i + 1]);
                let den = y0 - 2.0 * p + y2;
                if den < 0.0 {
                    let d = (0.5 * (y0 - y2) / den).clamp(-1.0, 1.0);
                    r += d * 0.5 * (table.rpm_block[i + 1] - table.rpm_block[i - 1]);
                }
            }
            (p, r)
        })
        .collect();
    Ok((table, peaks))
}

/// Whirl order tracking with the known rotor angle: the forward (`sign` = -1) or backward
/// (+1) circular component of order `k` of the orbit x + i y, |<(x + i y) e^{sign i k theta}>|
/// with a Hann-weighted average over a block of `block` samples centred where the reference
/// rpm crosses each value of `rpm_grid`. Returns (rpm, radius) of the blocks that fit.
#[allow(clippy::too_many_arguments)]
pub fn whirl_order(x: &[f64], y: &[f64], theta_ref: &[f64], rpm: &[f64], dt: f64, k: f64, sign: f64, rpm_grid: &[f64], block: usize) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len()).min(theta_ref.len()).min(rpm.len());
    let w: Vec<f64> = (0..block).map(|i| 0.5 - 0.5 * (TAU * (i as f64 + 0.5) / block as f64).cos()).collect();
    let ws: f64 = w.iter().sum();
    let mut out = Vec::new();
    for (r, t) in rpm_grid.iter().zip(crate::signal::order::track_instants(&rpm[..n], dt, rpm_grid)) {
        let Some(t) = t else { continue };
        let c = (t / dt).round() as i64 - (block / 2) as i64;
        if c < 0 || c as usize + block > n {
            continue;
        }
        let c = c as usize;
        let mut acc = c64::new(0.0, 0.0);
        for i in 0..block {
            let (sn, cs) = (sign * k * theta_ref[c + i]).sin_cos();
            acc += c64::new(x[c + i], y[c + i]) * c64::new(cs, sn) * w[i];
        }
        out.push((*r, acc.norm() / ws));
    }
    out
}

/// Peak of a sampled curve, the abscissa refined by a parabola through the top three points.
fn curve_peak(c: &[(f64, f64)]) -> (f64, f64) {
    let Some((i, &(r, p))) = c.iter().enumerate().filter(|(_, v)| v.1.is_finite()).max_by(|a, b| a.1 .1.total_cmp(&b.1 .1)) else {
        return (f64::NAN, f64::NAN);
    };
    let mut x = r;
    if i > 0 && i + 1 < c.len() {
        let (y0, y2) = (c[i - 1].1, c[i + 1].1);
        let den = y0 - 2.0 * p + y2;
        if den < 0.0 {
            let d = (0.5 * (y0 - y2) / den).clamp(-1.0, 1.0);
            x += d * 0.5 * (c[i + 1].0 - c[i - 1].0);
        }
    }
    (p, x)
}

/// The sensor pair (x, y) at one point, orthogonal and lateral, with x cross y along the
/// reference spin axis (forward whirl positive).
pub(crate) fn orbit_pair(model: &SystemModel) -> Option<(usize, usize)> {
    let e = model.frames[model.reference].spin_axis?;
    let ss = &model.sensors;
    for i in 0..ss.len() {
        for j in 0..ss.len() {
            let (a, b) = (&ss[i], &ss[j]);
            if i != j && (a.at - b.at).norm() < 1e-9 && a.relative_to == b.relative_to && a.direction.dot(&b.direction).abs() < 1e-6 && a.direction.cross(&b.direction).dot(&e) > 0.99 {
                return Some((i, j));
            }
        }
    }
    None
}

/// An absolute sensor (no `relative_to`) at the point of the orbit pair, when the pair itself
/// is relative: the tip seen from the ground.
pub(crate) fn absolute_twin(model: &SystemModel) -> Option<usize> {
    let (ix, iy) = orbit_pair(model)?;
    let ss = &model.sensors;
    if ss[iy].relative_to.is_none() {
        return None;
    }
    (0..ss.len()).find(|&k| k != ix && k != iy && ss[k].relative_to.is_none() && (ss[k].at - ss[iy].at).norm() < 1e-9)
}

/// Run the run-up and write `out/`: runup.csv (time, rpm and angle per rotor, every sensor),
/// orders.csv, runup.json and (with `plots`) orders.png, waterfall.png, orbit.png, rpm.png.
pub fn run_runup(solved: &Solved, opts: &RunupOptions, out: &Path) -> anyhow::Result<RunupSummary> {
    let res = simulate(solved, opts)?;
    write_outputs(solved, opts, &res, out)
}

/// Post-process a simulated run-up and write the files (see [`run_runup`]).
pub fn write_outputs(solved: &Solved, opts: &RunupOptions, res: &RunupResult, out: &Path) -> anyhow::Result<RunupSummary> {
    let model = &solved.model;
    std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("cannot create output directory '{}': {e}", out.display()))?;
    let mut summary = res.summary.clone();
    let dt = res.dt_out;
    let n = res.rpm_ref.len();
    let time: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
    // Time histories.
    let mut ch = Vec::new();
    let rotors: Vec<usize> = (0..model.frames.len()).filter(|&i| model.frames[i].spin_axis.is_some()).collect();
    for &r in &rotors {
        let q = model.rotor_speed(r, 1.0);
        ch.push(Channel::new(format!("rpm_{}", model.frames[r].name), "1/min", res.rpm_ref.iter().map(|x| x * q).collect()));
    }
    for &r in &rotors {
        let q = model.rotor_speed(r, 1.0);
        ch.push(Channel::new(format!("angle_{}", model.frames[r].name), "rad", res.theta_ref.iter().map(|x| x * q).collect()));
    }
    for (name, y) in res.sensor_names.iter().zip(&res.sensors) {
        ch.push(Channel::new(name.clone(), "m", y.clone()));
    }
    let csv = out.join("runup.csv");
    TimeData::from_parts(0.0, dt, ch)?.write_csv(&csv).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", csv.display()))?;
    summary.files.push(csv.display().to_string());
    let orders = orders_per_reference(model);
    let ramp = (summary.rpm_range[1] - summary.rpm_range[0]).abs() > 1.0 && summary.duration_s > 0.0;
    let primary = orbit_pair(model).map(|p| p.1).unwrap_or(0);
    // Only the ramp is order-analysed (a hold would pile blocks on the last rpm).
    let n_ramp = if ramp { ((summary.duration_s / dt).floor() as usize + 1).min(n) } else { 0 };
    if ramp && !res.sensors.is_empty() {
        let rpm = &res.rpm_ref[..n_ramp];
        let mut primary_table = None;
        for (si, y) in res.sensors.iter().enumerate() {
            let (table, peaks) = order_peaks(&y[..n_ramp], dt, rpm, &orders)?;
            for ((label, k), (p, r)) in orders.iter().zip(&peaks) {
                summary.order_peaks.push(OrderPeak { label: label.clone(), order: *k, sensor: res.sensor_names[si].clone(), peak_amplitude: *p, peak_rpm: *r, unit: "m".into() });
            }
            if si == primary {
                let p = out.join("orders.csv");
                table.write_csv(&p, "m").map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", p.display()))?;
                summary.files.push(p.display().to_string());
                primary_table = Some(table);
            }
        }
        if let Some((ix, iy)) = orbit_pair(model) {
            let (a, b) = (rpm[0], rpm[rpm.len() - 1]);
            let grid = crate::signal::order::rpm_grid(a, b, ((b - a).abs() / 280.0).max(1.0))?;
            for (label, k) in &orders {
                for (sign, what) in [(-1.0, "forward"), (1.0, "backward")] {
                    let c = whirl_order(&res.sensors[ix], &res.sensors[iy], &res.theta_ref, rpm, dt, *k, sign, &grid, order_block(dt));
                    let (p, r) = curve_peak(&c);
                    let sensor = format!("{}+i{} {what}", res.sensor_names[ix], res.sensor_names[iy]);
                    summary.whirl_order_peaks.push(OrderPeak { label: label.clone(), order: *k, sensor, peak_amplitude: p, peak_rpm: r, unit: "m".into() });
                }
            }
        }
        if opts.plots {
            let name = &res.sensor_names[primary];
            if let Some(t) = &primary_table {
                if !t.rpm.is_empty() {
                    let p = out.join("orders.png");
                    // Legend: orders to 3 decimals (the ratios carry the tilt's cos phi).
                    let mut shown = t.clone();
                    shown.orders.iter_mut().for_each(|k| *k = (*k * 1000.0).round() / 1000.0);
                    crate::plot::signal_plots::plot_orders(&shown, &[], true, "m", &format!("{}: orders of {name} ({} run-up)", model.name, if res.nonlinear { "nonlinear" } else { "linear" }), &p)?;
                    summary.files.push(p.display().to_string());
                }
            }
            let mut shown = vec![(primary, "waterfall.png".to_string())];
            // The absolute sensor at the orbit pair's point too (the dissertation's absolute
            // waterfall shows mode-locking as a line at constant frequency).
            if let Some(k) = absolute_twin(model) {
                shown.push((k, format!("waterfall_{}.png", res.sensor_names[k])));
            }
            for (si, file) in shown {
                let (a, b) = (rpm[0], rpm[rpm.len() - 1]);
                let step = ((b - a).abs() / 140.0).max(1.0);
                let wf = crate::signal::waterfall(&res.sensors[si][..n_ramp], dt, rpm, a, b, step, order_block(dt), crate::signal::window::Window::Hann, Some(model.spec.analysis.f_max_hz))?;
                if !wf.rpm.is_empty() {
                    let ks: Vec<f64> = orders.iter().map(|o| (o.1 * 1000.0).round() / 1000.0).collect();
                    let p = out.join(file);
                    crate::plot::signal_plots::plot_waterfall(&wf, &ks, 60.0, "m", &format!("{}: waterfall of {}", model.name, res.sensor_names[si]), &p)?;
                    summary.files.push(p.display().to_string());
                }
            }
        }
    }
    if opts.plots {
        let series: Vec<(String, Vec<f64>)> = rotors.iter().map(|&r| (model.frames[r].name.clone(), res.rpm_ref.iter().map(|x| x * model.rotor_speed(r, 1.0)).collect())).collect();
        let refs: Vec<(&str, &[f64], &[f64])> = series.iter().map(|(a, b)| (a.as_str(), &time[..], &b[..])).collect();
        let p = out.join("rpm.png");
        crate::plot::signal_plots::plot_rpm(&refs, &format!("{}: {} rotor speeds", model.name, if res.nonlinear { "simulated" } else { "commanded" }), &p)?;
        summary.files.push(p.display().to_string());
        if let Some((ix, iy)) = orbit_pair(model) {
            // At the 1x-reference peak of the y sensor (the first resonance), else at the end.
            let ref_label = format!("1x {}", model.frames[model.reference].name);
            let rpm_at = summary.order_peaks.iter().find(|p| p.sensor == res.sensor_names[iy] && p.label == ref_label).map(|p| p.peak_rpm).filter(|r| r.is_finite());
            let (centre, rpm_c) = match rpm_at {
                Some(r) => {
                    let i = res.rpm_ref[..n_ramp.max(1)].iter().enumerate().min_by(|a, b| (a.1 - r).abs().total_cmp(&(b.1 - r).abs())).map(|x| x.0).unwrap_or(0);
                    (i, r)
                }
                None => (n.saturating_sub(1), res.rpm_ref.last().copied().unwrap_or(0.0)),
            };
            if rpm_c > 0.0 {
                let half = ((6.0 * 60.0 / rpm_c) / dt).ceil() as usize;
                let (a, b) = (centre.saturating_sub(half), (centre + half).min(n));
                if b > a + 8 {
                    let o = crate::signal::orbit(&res.sensors[ix][a..b], &res.sensors[iy][a..b], dt, rpm_c / 60.0)?;
                    let p = out.join("orbit.png");
                    let title = format!("orbit of {}/{} at {:.0} rpm", res.sensor_names[ix], res.sensor_names[iy], rpm_c);
                    crate::plot::signal_plots::plot_orbit(&o, "m", &title, &p)?;
                    summary.files.push(p.display().to_string());
                }
            }
        }
    }
    let p = out.join("runup.json");
    summary.files.push(p.display().to_string());
    let text = serde_json::to_string_pretty(&summary)?;
    crate::atomic_write::write_atomic(&p, text.as_bytes()).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", p.display()))?;
    Ok(summary)
}

/// Text summary of a run-up for the terminal.
pub fn format_summary(s: &RunupSummary) -> String {
    let mut t = format!(
        "{}: linear run-up {:.0} -> {:.0} rpm ({}) in {} s (+{} s hold), dt {:.3e} s, {} modes\n  {} steps in {:.2} s ({:.0} steps/s, {:.2} Newton iterations/step)\n",
        s.model, s.rpm_range[0], s.rpm_range[1], s.reference, s.duration_s, s.hold_s, s.dt_s, s.modes, s.steps, s.integration_s, s.steps_per_second, s.newton_iterations_per_step
    );
    for l in &s.loads {
        t += &format!("  load {}: {:.4} kg at {:.3e} m ({:.3e} kg m), with '{}'\n", l.label, l.mass_kg, l.radius_m, l.mass_radius_kg_m, l.rotor);
    }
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
