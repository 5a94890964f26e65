//! Sim-to-real gap diagnosis of a machine in a run-up: which unmodelled effect makes the
//! measured order tracks (and, in a free-spin run-up, the speed drop) depart from the model.
//!
//! Observables. The complex 1x order of every rotor that carries a flexible part (the shaft
//! and the sleeve of the default machine), at every sensor, tracked against the measured
//! reference angle: A(rpm) = 2 <x e^{-i k theta}> over a Hann block centred where the speed
//! crosses each grid rpm (grid spacing: the rpm swept in one block, so neighbouring rows are
//! nearly independent). In a free-spin run-up also the speed deficit, commanded minus
//! measured reference rpm, as block means. The model goes through exactly the same tracker.
//!
//! Model evaluation. The order tracks of the model are the linear modal run-up equations
//! (those of `system::runup`) integrated along the *measured* speed history (speed and
//! acceleration from the measured angle; Newmark average acceleration, several load cases at
//! once). The equations are linear in the rotating loads, so an added imbalance (complex
//! m r per rotor) and a misalignment (a tilt vector of the tool part about its seat) are
//! exact linear least squares on precomputed unit responses. The bearing damping (one factor
//! on every bearing's damping) is a 1-D scan over re-assembled models. The speed deficit
//! needs the spin as a DOF: it comes from the nonlinear free-spin run-up
//! (`system::nonlinear`, driven through the `drive` connector), which is the only place the
//! drive's torsional stiffness acts; the drive compliance is a 1-D scan of those runs.
//!
//! Misalignment, as parametrized here: the tool part (the part carrying the reference
//! rotor's imbalance, e.g. the core bit) is tilted by a small rotation vector t (rad, normal
//! to the spin axis, components along the balancing plane's x and y at rotor angle 0) about
//! the point where it is held (the connector joining it to the next body, projected on the
//! spin axis). Its mass then runs on the cone t x (x - c): a 1x d'Alembert load distributed
//! over the part (first order in t, no tilt couples, as the tumble of `system::runup`), and a
//! displacement sensor on the part reads the rigid runout t x (x_s - c) at any speed. The
//! system file expresses the same geometry as a `[[frame]]` between the shaft and the part
//! with `rotation = [tx, ty, 0]` about the seat.
//!
//! Ranking and the no-effect test as at rest ([`crate::diagnosis::ranking`]): residual rows
//! over their stated noise, chi-square, information criterion, nominal kept when its
//! chi-square is within the 99 % band of the noise.

use crate::diagnosis::ranking::no_effect_threshold;
use crate::error::InputError;
use crate::study::ParamValue;
use crate::study::apply::{apply, parse_path};
use crate::system::commands::{Solved, SystemOptions, solve_loaded};
use crate::system::model::{Attachment, BodyRef, PointMass, SystemModel};
use crate::system::nonlinear::NonlinearOptions;
use crate::system::runup::{Profile, RotatingLoad, RunupOptions, rotating_loads};
use faer::Mat;
use nalgebra::Vector3;
use num_complex::Complex64 as C64;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{Value, json};
use std::f64::consts::TAU;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Information criterion of a fit with stated noise: chi2 + k ln n (BIC). The at-rest
/// criterion's floor at chi2 = n is not used here: with two channels of very different row
/// counts (order tracks, speed deficit) an effect that shows in one channel can leave the
/// total chi-square under n, and the floor would then rank by parameter count alone.
pub fn score(chi2: f64, n: usize, k: usize) -> f64 {
    chi2 + k as f64 * (n.max(2) as f64).ln()
}

/// A run-up candidate effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunupEffect {
    /// An added imbalance on one rotor: amount m r (kg m) and angle.
    Imbalance,
    /// A tilt of the tool part about its seat (rad) and its angle.
    Misalignment,
    /// One factor on the viscous damping of every bearing.
    BearingDamping,
    /// One factor on the drive's torsional stiffness (free-spin run-ups only).
    DriveCompliance,
}

/// All run-up effects, in library order.
pub const ALL_RUNUP_EFFECTS: [RunupEffect; 4] = [RunupEffect::Imbalance, RunupEffect::Misalignment, RunupEffect::BearingDamping, RunupEffect::DriveCompliance];

impl RunupEffect {
    /// Name on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            RunupEffect::Imbalance => "imbalance",
            RunupEffect::Misalignment => "misalignment",
            RunupEffect::BearingDamping => "bearing_damping",
            RunupEffect::DriveCompliance => "drive_compliance",
        }
    }

    /// Parse a comma-separated list; the error lists the known names.
    pub fn parse_list(names: &str) -> Result<Vec<Self>, InputError> {
        crate::diagnosis::effects::parse_effect_list(names, |n| {
            let n = n.trim().to_ascii_lowercase();
            ALL_RUNUP_EFFECTS.iter().copied().find(|e| e.name() == n).ok_or_else(|| {
                let known: Vec<&str> = ALL_RUNUP_EFFECTS.iter().map(|e| e.name()).collect();
                InputError::Entity(format!("unknown run-up effect '{n}'; run-up effects are: {}", known.join(", ")))
            })
        })
    }
}

/// The commanded ramp of a run-up (reference rotor).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Command {
    /// Start (rpm).
    pub from_rpm: f64,
    /// End (rpm).
    pub to_rpm: f64,
    /// Ramp (s).
    pub duration_s: f64,
    /// Hold after the ramp (s).
    pub hold_s: f64,
}

impl Command {
    /// Commanded rpm at time t.
    pub fn rpm(&self, t: f64) -> f64 {
        let k = TAU / 60.0;
        Profile { w0: self.from_rpm * k, w1: self.to_rpm * k, t_ramp: self.duration_s }.at(t).0 / k
    }
}

/// Measured run-up data: the reference rotor's speed and angle and the sensor readings.
#[derive(Debug, Clone)]
pub struct RunupData {
    /// Where it came from.
    pub source: PathBuf,
    /// Sample interval (s); samples start at t = 0.
    pub dt: f64,
    /// Reference rotor speed (rpm) per sample.
    pub rpm: Vec<f64>,
    /// Reference rotor angle (rad, unwrapped) per sample.
    pub angle: Vec<f64>,
    /// Sensor channels (name, readings in m).
    pub sensors: Vec<(String, Vec<f64>)>,
    /// The commanded ramp.
    pub command: Command,
    /// The speed is the simulated / measured one of a free spin (not the command).
    pub free_spin: bool,
}

fn unwrap(a: &mut [f64]) {
    let mut off = 0.0;
    for i in 1..a.len() {
        let d = a[i] + off - a[i - 1];
        if d < -std::f64::consts::PI {
            off += TAU * ((-d / TAU).round()).max(1.0);
        }
        a[i] += off;
    }
}

/// Whether `path` holds run-up time data: a directory with runup.csv, a CSV with a time
/// column, or a UFF whose datasets 58 are time responses.
pub fn is_runup_data(path: &Path) -> bool {
    if path.is_dir() {
        return path.join("runup.csv").is_file();
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "csv" => true,
        "uff" | "unv" => crate::ema::uff::read_uff(path).is_ok_and(|u| u.datasets.iter().any(|d| matches!(d, crate::ema::uff::Dataset::Function58(f) if f.func_type == 1))),
        _ => false,
    }
}

fn read_channels(path: &Path) -> anyhow::Result<crate::signal::TimeData> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    if ext == "uff" || ext == "unv" {
        let u = crate::ema::uff::read_uff(path)?;
        let mut chans = Vec::new();
        let mut dt = None;
        for d in &u.datasets {
            let crate::ema::uff::Dataset::Function58(f) = d else { continue };
            if f.func_type != 1 {
                continue;
            }
            if !f.even {
                return Err(InputError::in_file(path, "time data with uneven abscissa: resample to a constant step").into());
            }
            if dt.is_some_and(|d: f64| (d - f.dx).abs() > 1e-9 * d) {
                return Err(InputError::in_file(path, "time responses with different sample intervals").into());
            }
            dt = Some(f.dx);
            let name = String::from_utf8_lossy(&f.id_lines[0]).trim().to_string();
            let (n, u) = match name.split_once('[') {
                Some((a, b)) => (a.trim().to_string(), b.trim_end_matches(']').trim().to_string()),
                None => (name.clone(), String::new()),
            };
            chans.push(crate::signal::Channel::new(n, u, f.data.iter().map(|c| c.re).collect()));
        }
        let dt = dt.ok_or_else(|| InputError::in_file(path, "no time response (dataset 58, function type 1)"))?;
        return Ok(crate::signal::TimeData::from_parts(0.0, dt, chans)?);
    }
    Ok(crate::signal::TimeData::read_csv(path)?)
}

/// Read run-up data as `rotorcms runup` writes it (runup.csv, or the directory holding it;
/// or a UFF of time responses named like the CSV's channels): the reference rotor's
/// `rpm_<rotor>` and `angle_<rotor>` channels and the sensor channels. The commanded ramp and
/// whether the spin was free come from runup.json beside it; without it the command is the
/// straight ramp from the first to the last rpm and the spin is free when the speed departs
/// from it by more than 1 rpm.
pub fn read_runup_data(path: &Path, reference: &str, sensor_names: &[String]) -> anyhow::Result<RunupData> {
    let (file, dir) = if path.is_dir() { (path.join("runup.csv"), path.to_path_buf()) } else { (path.to_path_buf(), path.parent().map(Path::to_path_buf).unwrap_or_default()) };
    let td = read_channels(&file)?;
    if td.len() < 16 {
        return Err(InputError::in_file(&file, format!("{} samples: too short for a run-up", td.len())).into());
    }
    let rpm = td.channel(&format!("rpm_{reference}")).ok_or_else(|| InputError::in_file(&file, format!("no channel 'rpm_{reference}' (speed of the reference rotor '{reference}')")))?.values.clone();
    let mut angle = td.channel(&format!("angle_{reference}")).ok_or_else(|| InputError::in_file(&file, format!("no channel 'angle_{reference}' (angle of the reference rotor '{reference}'): phases need the rotor angle")))?.values.clone();
    unwrap(&mut angle);
    if rpm.iter().chain(&angle).any(|v| !v.is_finite()) {
        return Err(InputError::in_file(&file, "non-finite speed or angle sample").into());
    }
    let mut sensors = Vec::new();
    for s in sensor_names {
        if let Some(c) = td.channel(s) {
            if c.values.iter().any(|v| !v.is_finite()) {
                return Err(InputError::in_file(&file, format!("channel '{s}': non-finite sample")).into());
            }
            sensors.push((s.clone(), c.values.clone()));
        }
    }
    if sensors.is_empty() {
        return Err(InputError::in_file(&file, format!("no channel named like a sensor of the model ({})", sensor_names.join(", "))).into());
    }
    let n = rpm.len();
    let t_end = (n - 1) as f64 * td.dt;
    let json_path = dir.join("runup.json");
    let side: Option<Value> = std::fs::read_to_string(&json_path).ok().and_then(|t| serde_json::from_str(&t).ok());
    let (command, free_spin) = match side.as_ref().and_then(|v| {
        let r = v.get("rpm_range")?.as_array()?;
        Some((Command { from_rpm: r.first()?.as_f64()?, to_rpm: r.get(1)?.as_f64()?, duration_s: v.get("duration_s")?.as_f64()?, hold_s: v.get("hold_s").and_then(|h| h.as_f64()).unwrap_or(0.0) }, v.get("nonlinear").and_then(|b| b.as_bool()).unwrap_or(false)))
    }) {
        Some(x) => x,
        None => {
            let c = Command { from_rpm: rpm[0], to_rpm: rpm[n - 1], duration_s: t_end, hold_s: 0.0 };
            let dev = (0..n).map(|i| (rpm[i] - c.rpm(i as f64 * td.dt)).abs()).fold(0.0, f64::max);
            (c, dev > 1.0)
        }
    };
    Ok(RunupData { source: file, dt: td.dt, rpm, angle, sensors, command, free_spin })
}

/// Write run-up data in the layout of `rotorcms runup` (runup.csv with the reference rotor's
/// speed and angle and the sensors, runup.json with the command).
pub fn write_runup_data(d: &RunupData, reference: &str, dir: &Path) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("cannot create '{}': {e}", dir.display()))?;
    let mut ch = vec![
        crate::signal::Channel::new(format!("rpm_{reference}"), "1/min", d.rpm.clone()),
        crate::signal::Channel::new(format!("angle_{reference}"), "rad", d.angle.clone()),
    ];
    for (n, v) in &d.sensors {
        ch.push(crate::signal::Channel::new(n.clone(), "m", v.clone()));
    }
    let csv = dir.join("runup.csv");
    crate::signal::TimeData::from_parts(0.0, d.dt, ch)?.write_csv(&csv).map_err(|e| anyhow::anyhow!("cannot write '{}': {e}", csv.display()))?;
    let j = json!({"rpm_range": [d.command.from_rpm, d.command.to_rpm], "duration_s": d.command.duration_s, "hold_s": d.command.hold_s, "nonlinear": d.free_spin, "reference": reference});
    crate::atomic_write::write_atomic(&dir.join("runup.json"), serde_json::to_string_pretty(&j)?.as_bytes())?;
    Ok(csv)
}

// ------------------------------------------------------------------ model-side geometry

use crate::system::runup::{body_frame, plane_axes};

/// A balancing plane of one rotor: where an added imbalance is applied.
#[derive(Debug, Clone)]
pub struct Plane {
    /// Rotor frame.
    pub rotor: usize,
    /// Rotor name.
    pub name: String,
    /// Attachment that carries the mass.
    pub attach: Attachment,
    /// Axis point of the plane.
    pub centre: Vector3<f64>,
    /// Plane x (global x projected), y = e x ex.
    pub ex: Vector3<f64>,
    /// Plane y.
    pub ey: Vector3<f64>,
    /// Radius of the mass (m).
    pub radius: f64,
}

impl Plane {
    /// Point mass of unbalance `u` (kg m, complex in the plane's x, y).
    pub fn mass(&self, u: C64, name: &str) -> PointMass {
        let a = u.arg();
        PointMass { name: name.into(), attach: self.attach, at: self.centre + self.radius * (a.cos() * self.ex + a.sin() * self.ey), mass: u.norm() / self.radius }
    }
}

/// The balancing planes: one per spinning rotor that carries a flexible part, in the plane of
/// the file's imbalance on that rotor, else at a rigid body (or an attachment) of that rotor.
pub fn planes(model: &SystemModel) -> Vec<Plane> {
    let mut out = Vec::new();
    for (f, fr) in model.frames.iter().enumerate() {
        let Some(e) = fr.spin_axis else { continue };
        if !model.parts.iter().any(|p| p.frame == Some(f)) {
            continue;
        }
        let placed = || model.placements.iter().flat_map(|p| [p.a, p.b]);
        let found = model
            .point_masses
            .iter()
            .find(|pm| body_frame(model, pm.attach.body) == Some(f))
            .map(|pm| (pm.attach, pm.at))
            .or_else(|| {
                model.rigid.iter().enumerate().filter(|(_, r)| r.frame == Some(f)).find_map(|(ri, r)| placed().find(|a| a.body == BodyRef::Rigid(ri)).map(|a| (a, r.centre)))
            })
            .or_else(|| placed().find(|a| a.dofs.is_some() && body_frame(model, a.body) == Some(f)).map(|a| (a, a.node)));
        let Some((attach, at0)) = found else { continue };
        let centre = fr.origin + e * e.dot(&(at0 - fr.origin));
        let r = (at0 - centre).norm();
        let (ex, ey) = plane_axes(e);
        out.push(Plane { rotor: f, name: fr.name.clone(), attach, centre, ex, ey, radius: if r > 1e-4 { r } else { 0.03 } });
    }
    out
}

/// The tool part of a misalignment: its index, seat (pivot on the spin axis), rotor.
#[derive(Debug, Clone)]
pub struct Tool {
    /// Part index.
    pub part: usize,
    /// Part name.
    pub name: String,
    /// Pivot (system coordinates).
    pub pivot: Vector3<f64>,
    /// Rotor frame.
    pub rotor: usize,
    /// Spin axis, plane x and y.
    pub e: Vector3<f64>,
    /// Plane x.
    pub ex: Vector3<f64>,
    /// Plane y.
    pub ey: Vector3<f64>,
}

/// The tool: the part carrying the reference rotor's (first) imbalance, else the part of a
/// spinning frame with the most sensors on it; its seat is the first connector joining it to
/// another body.
pub fn tool(s: &Solved) -> Option<Tool> {
    let model = &s.model;
    let on_part = |p: usize, row: &[(usize, f64)]| {
        let b = &s.sys.blocks[p];
        row.iter().any(|(d, _)| *d >= b.offset && *d < b.offset + b.m.nrows())
    };
    let part = model
        .point_masses
        .iter()
        .find_map(|pm| match pm.attach.body {
            BodyRef::Part(p) if model.parts[p].frame.is_some_and(|f| model.frames[f].spin_axis.is_some()) && model.sensors.iter().any(|x| on_part(p, &x.row)) => Some(p),
            _ => None,
        })
        .or_else(|| {
            (0..model.parts.len())
                .filter(|&p| model.parts[p].frame.is_some_and(|f| model.frames[f].spin_axis.is_some()))
                .map(|p| (p, model.sensors.iter().filter(|x| on_part(p, &x.row)).count()))
                .filter(|x| x.1 > 0)
                .max_by_key(|x| x.1)
                .map(|x| x.0)
        })?;
    let f = model.parts[part].frame?;
    let fr = &model.frames[f];
    let e = fr.spin_axis?;
    let b = &s.sys.blocks[part];
    let inside = |d: usize| d >= b.offset && d < b.offset + b.m.nrows();
    let seat = model.connectors.iter().filter(|c| c.in_variant(&model.variant)).find(|c| c.dofs.iter().any(|&d| inside(d)) && c.dofs.iter().any(|&d| !inside(d)))?;
    let pivot = fr.origin + e * e.dot(&(seat.at - fr.origin));
    let (ex, ey) = plane_axes(e);
    Some(Tool { part, name: model.parts[part].name.clone(), pivot, rotor: f, e, ex, ey })
}

/// Unit imbalance loads of a plane (1 kg m along the plane's x, then y).
fn unit_imbalance(s: &mut Solved, p: &Plane) -> anyhow::Result<[RotatingLoad; 2]> {
    let saved = std::mem::take(&mut s.model.point_masses);
    let mut out = Vec::new();
    for u in [C64::new(1.0, 0.0), C64::new(0.0, 1.0)] {
        s.model.point_masses = vec![p.mass(u, "unit")];
        let r = rotating_loads(s, true, false);
        match r {
            Ok((mut l, _)) if l.len() == 1 => out.push(l.remove(0)),
            Ok(_) => {
                s.model.point_masses = saved;
                anyhow::bail!("unit imbalance on rotor '{}': no load", p.name)
            }
            Err(e) => {
                s.model.point_masses = saved;
                return Err(e);
            }
        }
    }
    s.model.point_masses = saved;
    let b = out.pop().expect("two loads");
    let a = out.pop().expect("two loads");
    Ok([a, b])
}

/// Unit tilt loads of the tool (1 rad about the plane's x, then y) and the runout phasors
/// per model sensor (reading = Re(y e^{i theta_rotor})).
pub(crate) fn unit_tilt(s: &Solved, t: &Tool) -> ([RotatingLoad; 2], [Vec<C64>; 2]) {
    let model = &s.model;
    let rigid = crate::system::linear::rigid_motions(model);
    let phi = &s.basis.phi;
    let m = phi.ncols();
    let b = &s.sys.blocks[t.part];
    let (off, nr) = (b.offset, b.m.nrows());
    // Rigid rotation field about the pivot: tv x (x - c) = sum_j tv_j rot_j - (tv x c)_j tr_j.
    let field = |tv: Vector3<f64>| -> Mat<f64> {
        let tc = tv.cross(&t.pivot);
        Mat::<f64>::from_fn(nr, 1, |i, _| (0..3).map(|j| tv[j] * rigid[3 + j][off + i] - tc[j] * rigid[j][off + i]).sum())
    };
    let modal = |tv: Vector3<f64>| -> Vec<f64> {
        let mt = &*b.m * field(tv);
        (0..m).map(|j| (0..nr).map(|i| phi[(off + i, j)] * mt[(i, 0)]).sum()).collect()
    };
    let ratio = model.rotor_speed(t.rotor, 1.0);
    let on_part = |row: &[(usize, f64)]| row.iter().any(|(d, _)| *d >= off && *d < off + nr);
    let mk = |tv: Vector3<f64>, label: &str| -> (RotatingLoad, Vec<C64>) {
        let tw = t.e.cross(&tv);
        let load = RotatingLoad { label: label.into(), rotor: t.rotor, ratio, u: modal(tv), w: modal(tw), mass_radius: 0.0 };
        let y = model
            .sensors
            .iter()
            .map(|x| {
                if !on_part(&x.row) {
                    return C64::new(0.0, 0.0);
                }
                let r = x.at - t.pivot;
                C64::new(x.direction.dot(&tv.cross(&r)), -x.direction.dot(&tw.cross(&r)))
            })
            .collect();
        (load, y)
    };
    let (la, ya) = mk(t.ex, "unit tilt x");
    let (lb, yb) = mk(t.ey, "unit tilt y");
    ([la, lb], [ya, yb])
}

// ------------------------------------------------------------------ time integration

/// The measured speed history of the reference rotor, at the sample times.
#[derive(Debug, Clone)]
pub struct SpeedHistory {
    dt: f64,
    theta: Vec<f64>,
    omega: Vec<f64>,
    alpha: Vec<f64>,
}

impl SpeedHistory {
    /// Speed and acceleration by central differences of the angle (an encoder angle is clean
    /// where a speed channel is noisy).
    pub fn from_angle(angle: &[f64], dt: f64) -> Self {
        let n = angle.len();
        let d = |v: &[f64], i: usize| -> f64 {
            if i == 0 {
                (v[1] - v[0]) / dt
            } else if i + 1 == n {
                (v[n - 1] - v[n - 2]) / dt
            } else {
                (v[i + 1] - v[i - 1]) / (2.0 * dt)
            }
        };
        let omega: Vec<f64> = (0..n).map(|i| d(angle, i)).collect();
        let alpha: Vec<f64> = (0..n).map(|i| d(&omega, i)).collect();
        SpeedHistory { dt, theta: angle.to_vec(), omega, alpha }
    }
    fn at(&self, t: f64) -> (f64, f64, f64) {
        let n = self.theta.len();
        let x = (t / self.dt).max(0.0);
        let i = (x.floor() as usize).min(n - 2);
        let tau = t - i as f64 * self.dt;
        let a = (x - i as f64).clamp(0.0, 1.0);
        let om = self.omega[i] + a * (self.omega[i + 1] - self.omega[i]);
        let al = self.alpha[i] + a * (self.alpha[i + 1] - self.alpha[i]);
        // Angle: second-order Taylor from the sample before (exact for a ramp).
        let th = self.theta[i] + self.omega[i] * tau + 0.5 * self.alpha[i] * tau * tau;
        (om, al, th)
    }
    /// Reference rpm per sample (from the angle).
    pub fn rpm(&self) -> Vec<f64> {
        self.omega.iter().map(|w| w * 60.0 / TAU).collect()
    }
}

/// Modal matrices of a solved system (speed terms summed per unit reference speed).
pub(crate) struct ModalMats {
    k: Mat<f64>,
    c: Mat<f64>,
    g: Mat<f64>,
    kw: Mat<f64>,
    rows: Vec<Vec<f64>>,
}

impl ModalMats {
    pub(crate) fn of(s: &Solved) -> Self {
        let m = s.basis.phi.ncols();
        let mut g = Mat::<f64>::zeros(m, m);
        for (r, gb) in &s.basis.g {
            g += gb * faer::Scale(*r);
        }
        let mut kw = Mat::<f64>::zeros(m, m);
        for (r, kb) in &s.basis.kw {
            kw += kb * faer::Scale(r * r);
        }
        let rows = s.model.sensors.iter().map(|x| crate::system::linear::row_on_basis(&s.basis.phi, &x.row)).collect();
        ModalMats { k: s.basis.k.clone(), c: s.basis.c.clone(), g, kw, rows }
    }
}

/// Sensor readings (per case, per model sensor, per sample) of the modal run-up equations
/// z'' + (C + w G) z' + (K + w^2 Kw) z = sum of rotating loads, along the speed history, from
/// rest. Newmark average acceleration (no numerical damping, second order) with a step of
/// at most 1 / (20 f_max) that divides the sample interval; all load cases share the
/// factorization of each step.
pub(crate) fn respond(mm: &ModalMats, hist: &SpeedHistory, cases: &[Vec<&RotatingLoad>], n_samples: usize, f_max: f64) -> Vec<Vec<Vec<f64>>> {
    let m = mm.k.nrows();
    let nc = cases.len();
    let sub = ((hist.dt * 20.0 * f_max).ceil() as usize).max(1);
    let h = hist.dt / sub as f64;
    let (beta, gamma) = (0.25, 0.5);
    let force = |t: f64, out: &mut Mat<f64>| {
        let (w, wd, th) = hist.at(t);
        for (c, loads) in cases.iter().enumerate() {
            for i in 0..m {
                out[(i, c)] = 0.0;
            }
            for l in loads {
                let (om, omd, ang) = (l.ratio * w, l.ratio * wd, l.ratio * th);
                let (sn, cs) = ang.sin_cos();
                let (a, b) = (om * om * cs + omd * sn, om * om * sn - omd * cs);
                for i in 0..m {
                    out[(i, c)] += a * l.u[i] + b * l.w[i];
                }
            }
        }
    };
    let mut z = Mat::<f64>::zeros(m, nc);
    let mut v = Mat::<f64>::zeros(m, nc);
    let mut a = Mat::<f64>::zeros(m, nc);
    force(0.0, &mut a);
    let mut out: Vec<Vec<Vec<f64>>> = (0..nc).map(|_| vec![vec![0.0; n_samples]; mm.rows.len()]).collect();
    let mut f = Mat::<f64>::zeros(m, nc);
    for step in 1..=(n_samples - 1) * sub {
        let t = step as f64 * h;
        let w = hist.at(t).0;
        let cm = &mm.c + &mm.g * faer::Scale(w);
        let km = &mm.k + &mm.kw * faer::Scale(w * w);
        let zs = &z + &v * faer::Scale(h) + &a * faer::Scale(h * h * (0.5 - beta));
        let vs = &v + &a * faer::Scale(h * (1.0 - gamma));
        let mut lhs = &cm * faer::Scale(gamma * h) + &km * faer::Scale(beta * h * h);
        for i in 0..m {
            lhs[(i, i)] += 1.0;
        }
        force(t, &mut f);
        let rhs = &f - &cm * &vs - &km * &zs;
        let lu = lhs.partial_piv_lu();
        a = faer::linalg::solvers::Solve::solve(&lu, rhs.as_ref());
        z = &zs + &a * faer::Scale(beta * h * h);
        v = &vs + &a * faer::Scale(gamma * h);
        if step % sub == 0 {
            let k = step / sub;
            for (c, oc) in out.iter_mut().enumerate() {
                for (r, o) in mm.rows.iter().zip(oc.iter_mut()) {
                    o[k] = (0..m).map(|j| r[j] * z[(j, c)]).sum();
                }
            }
        }
    }
    out
}

// ------------------------------------------------------------------ order tracking

/// One tracked order.
#[derive(Debug, Clone, Serialize)]
pub struct TrackedOrder {
    /// Label ("1x shaft").
    pub label: String,
    /// Rotor frame.
    pub rotor: usize,
    /// Order per reference revolution.
    pub ratio: f64,
}

/// The tracker: grid, blocks and kernels shared by measurement and model.
struct Tracker {
    grid: Vec<f64>,
    starts: Vec<usize>,
    block: usize,
    orders: Vec<TrackedOrder>,
    /// [order][grid][i]: 2 w_i e^{-i k theta} / sum w.
    kernels: Vec<Vec<Vec<C64>>>,
}

impl Tracker {
    fn new(data: &RunupData, hist: &SpeedHistory, orders: Vec<TrackedOrder>) -> anyhow::Result<Self> {
        let dt = data.dt;
        let block = 2usize.pow(((0.3 / dt).max(64.0)).log2().round() as u32);
        let rpm = hist.rpm();
        let n_ramp = (((data.command.duration_s / dt).floor() as usize) + 1).min(rpm.len());
        let (a, b) = (rpm[0], rpm[n_ramp - 1]);
        let rate = (b - a).abs() / (n_ramp as f64 * dt).max(dt);
        let step = (rate * block as f64 * dt).max(1.0);
        let lo = a.min(b) + 0.5 * step;
        let hi = a.max(b) - 0.5 * step;
        if hi <= lo {
            return Err(InputError::in_file(&data.source, format!("speed range {a:.0}-{b:.0} rpm is too narrow for order tracking with {:.2} s blocks", block as f64 * dt)).into());
        }
        let mut grid0 = crate::signal::order::rpm_grid(lo, hi, step)?;
        if b < a {
            grid0.reverse();
        }
        let inst = crate::signal::order::track_instants(&rpm[..n_ramp], dt, &grid0);
        let mut grid = Vec::new();
        let mut starts = Vec::new();
        for (g, t) in grid0.iter().zip(inst) {
            let Some(t) = t else { continue };
            let c = (t / dt).round() as i64 - (block / 2) as i64;
            if c < 0 || c as usize + block > n_ramp {
                continue;
            }
            grid.push(*g);
            starts.push(c as usize);
        }
        if grid.len() < 4 {
            return Err(InputError::in_file(&data.source, "fewer than 4 order-tracking blocks fit in the run-up").into());
        }
        let w: Vec<f64> = (0..block).map(|i| 0.5 - 0.5 * (TAU * (i as f64 + 0.5) / block as f64).cos()).collect();
        let ws: f64 = w.iter().sum();
        let kernels = orders
            .iter()
            .map(|o| {
                starts
                    .iter()
                    .map(|&c| (0..block).map(|i| C64::from_polar(2.0 * w[i] / ws, -o.ratio * data.angle[c + i])).collect())
                    .collect()
            })
            .collect();
        Ok(Tracker { grid, starts, block, orders, kernels })
    }

    /// [order][grid] phasors of one signal.
    fn track(&self, x: &[f64]) -> Vec<Vec<C64>> {
        self.kernels.iter().map(|ko| ko.iter().zip(&self.starts).map(|(k, &c)| k.iter().zip(&x[c..c + self.block]).map(|(k, v)| k * v).sum()).collect()).collect()
    }
}

/// Tracks: [sensor][order][grid].
type Tracks = Vec<Vec<Vec<C64>>>;

fn add_scaled(a: &mut Tracks, b: &Tracks, s: f64) {
    for (x, y) in a.iter_mut().zip(b) {
        for (x, y) in x.iter_mut().zip(y) {
            for (x, y) in x.iter_mut().zip(y) {
                *x += y * s;
            }
        }
    }
}

// ------------------------------------------------------------------ the diagnosis

/// Options of a run-up diagnosis.
#[derive(Debug, Clone)]
pub struct RunupDiagnoseOptions {
    /// Candidate effects.
    pub effects: Vec<RunupEffect>,
    /// Stated relative uncertainty of an order phasor (1 sigma, percent): noise and
    /// model-form error, after the calibration gains are fitted.
    pub track_noise_pct: f64,
    /// Stated calibration uncertainty of each sensor (1 sigma gain error, percent): one real
    /// gain per sensor is fitted along with every candidate, with this Gaussian prior. A gain
    /// error scales a whole track; a physical effect changes its shape (an added imbalance
    /// its phase, a damping change the peak against the flanks), so the two separate. 0: no
    /// gain fitted (the gain error must then be inside `track_noise_pct`).
    pub calibration_pct: f64,
    /// Correct the linear model tracks by the nominal model's nonlinear free-spin run
    /// (free-spin data with a drive only, where that run is made anyway).
    pub nonlinearity_correction: bool,
    /// Stated noise floor of a track (percent of its largest measured amplitude); `None`:
    /// measured on orders no rotor excites.
    pub track_floor_pct: Option<f64>,
    /// Stated relative uncertainty of the speed deficit (percent of its largest measured value).
    pub speed_noise_pct: f64,
    /// Progress to stderr.
    pub verbose: bool,
}

impl Default for RunupDiagnoseOptions {
    fn default() -> Self {
        RunupDiagnoseOptions { effects: ALL_RUNUP_EFFECTS.to_vec(), track_noise_pct: 0.2, calibration_pct: 1.0, nonlinearity_correction: true, track_floor_pct: None, speed_noise_pct: 3.0, verbose: false }
    }
}

/// Gap of a run-up model against the measurement.
#[derive(Debug, Clone, Serialize)]
pub struct RunupGap {
    /// RMS of the complex order-track difference over the RMS of the measured tracks (%).
    pub track_rms_pct: f64,
    /// Largest peak amplitude error over all tracks (%).
    pub peak_amplitude_max_pct: f64,
    /// Largest resonance (peak) rpm error over all tracks (%).
    pub resonance_rpm_max_pct: f64,
    /// RMS speed-deficit difference (rpm), free-spin run-ups.
    pub speed_deficit_rms_rpm: Option<f64>,
    /// RMS of the residual rows over their stated noise (1: at the noise).
    pub normalized_rms: f64,
}

/// One fitted candidate set.
#[derive(Debug, Clone, Serialize)]
pub struct RunupRankEntry {
    /// Candidate labels (empty: the nominal model).
    pub effects: Vec<String>,
    /// Fitted parameters per candidate.
    pub parameters: Vec<Value>,
    /// Gap after the fit.
    pub gap_after: RunupGap,
    /// Chi-square.
    pub chi2: f64,
    /// Information criterion (lower is better).
    pub score: f64,
}

/// The run-up diagnosis (top-level keys as the at-rest and part-level ones).
#[derive(Debug, Clone, Serialize)]
pub struct RunupDiagnosis {
    /// System file.
    pub system: String,
    /// Measured data.
    pub measured: String,
    /// "runup".
    pub data: String,
    /// Free-spin run-up (speed deficit used).
    pub free_spin: bool,
    /// Gap of the nominal model.
    pub gap_before: RunupGap,
    /// Per sensor and order: resonance rpm and peak amplitude measured / model, where the
    /// track departs; and the speed deficit row.
    #[serde(rename = "where")]
    pub where_: Vec<Value>,
    /// Where the gap lies, in words.
    pub where_text: Vec<String>,
    /// Chosen effects (empty: none found), gap after, shrink.
    pub diagnosis: Value,
    /// All fitted sets, best first.
    pub ranking: Vec<RunupRankEntry>,
    /// Residual rows.
    pub residuals: usize,
    /// Nominal chi-square.
    pub nominal_chi2: f64,
    /// No-effect threshold.
    pub no_effect_threshold: f64,
    /// How each candidate was evaluated.
    pub method: Vec<String>,
    /// Notes.
    pub notes: Vec<String>,
    /// Model runs (modal run-up integrations and nonlinear free-spin runs).
    pub evaluations: usize,
    /// Wall time (s).
    pub elapsed_s: f64,
}

/// Block length of the speed-deficit rows (s).
pub const SPEED_BLOCK_S: f64 = 0.02;

/// Speed-deficit observation (free spin).
struct SpeedObs {
    /// Block start sample, block length.
    blocks: Vec<usize>,
    nb: usize,
    meas: Vec<f64>,
    sigma: Vec<f64>,
}

/// What the fit needs of the measurement.
struct Obs<'a> {
    data: &'a RunupData,
    /// Data sensor index -> model sensor index.
    sensor_model: Vec<usize>,
    tracker: Tracker,
    meas: Tracks,
    sigma: Vec<Vec<Vec<f64>>>,
    /// Nonlinearity correction of the model tracks: the nominal model's nonlinear free-spin
    /// run minus its linear modal run along the same speed, on the data's grid (added to
    /// every model prediction, not to unit responses).
    correction: Option<Tracks>,
    /// Calibration prior of the sensor gains (fraction, 0: gains not fitted).
    calibration: f64,
    speed: Option<SpeedObs>,
}

impl Obs<'_> {
    /// Tracks of model readings ([model sensor][sample]) plus runout phasors per model sensor.
    fn tracks_of(&self, readings: &[Vec<f64>], runout: Option<(&[C64], f64)>) -> Tracks {
        self.sensor_model
            .iter()
            .map(|&ms| {
                let mut x = readings[ms].clone();
                if let Some((y, ratio)) = runout {
                    if y[ms].norm() > 0.0 {
                        for (i, v) in x.iter_mut().enumerate() {
                            *v += (y[ms] * C64::from_polar(1.0, ratio * self.data.angle[i])).re;
                        }
                    }
                }
                self.tracker.track(&x)
            })
            .collect()
    }
    /// Chi-square of model tracks with the sensor gains profiled out (each sensor's reading
    /// is g times the model, g with its calibration prior), and the gains.
    fn track_fit(&self, t: &Tracks) -> (f64, Vec<f64>) {
        let mut s = 0.0;
        let mut gains = Vec::with_capacity(t.len());
        for (a, (b, c)) in t.iter().zip(self.meas.iter().zip(&self.sigma)) {
            // Weighted least squares of g a = b with the prior (g - 1)^2 / cal^2.
            let prior = if self.calibration > 0.0 { 1.0 / (self.calibration * self.calibration) } else { f64::INFINITY };
            let g = if prior.is_finite() {
                let (mut num, mut den) = (prior, prior);
                for (a, (b, c)) in a.iter().zip(b.iter().zip(c)) {
                    for (a, (b, c)) in a.iter().zip(b.iter().zip(c)) {
                        let w = 1.0 / (c * c);
                        num += w * (a.conj() * b).re;
                        den += w * a.norm_sqr();
                    }
                }
                num / den
            } else {
                1.0
            };
            for (a, (b, c)) in a.iter().zip(b.iter().zip(c)) {
                for (a, (b, c)) in a.iter().zip(b.iter().zip(c)) {
                    s += (a * g - b).norm_sqr() / (c * c);
                }
            }
            if prior.is_finite() {
                s += (g - 1.0).powi(2) * prior;
            }
            gains.push(g);
        }
        (s, gains)
    }
    fn track_chi2(&self, t: &Tracks) -> f64 {
        self.track_fit(t).0
    }
    /// Model tracks with the nonlinearity correction.
    fn corrected(&self, mut t: Tracks) -> Tracks {
        if let Some(c) = &self.correction {
            add_scaled(&mut t, c, 1.0);
        }
        t
    }
    fn track_rows(&self) -> usize {
        2 * self.meas.iter().flatten().map(Vec::len).sum::<usize>()
    }
    /// Model deficit at the speed blocks from a free-spin run (dt, command - actual).
    fn speed_model(&self, dt: f64, deficit: &[f64]) -> Vec<f64> {
        let Some(sp) = &self.speed else { return Vec::new() };
        sp.blocks
            .iter()
            .map(|&b| {
                (b..b + sp.nb)
                    .map(|i| {
                        let x = i as f64 * self.data.dt / dt;
                        let j = (x.floor() as usize).min(deficit.len().saturating_sub(2));
                        let a = (x - j as f64).clamp(0.0, 1.0);
                        deficit[j] + a * (deficit[j + 1] - deficit[j])
                    })
                    .sum::<f64>()
                    / sp.nb as f64
            })
            .collect()
    }
    fn speed_chi2(&self, model: &[f64]) -> f64 {
        let Some(sp) = &self.speed else { return 0.0 };
        model.iter().zip(sp.meas.iter().zip(&sp.sigma)).map(|(a, (b, s))| ((a - b) / s).powi(2)).sum()
    }
    fn gap(&self, t: &Tracks, speed: Option<&[f64]>, chi2: f64, n: usize) -> RunupGap {
        let (mut num, mut den) = (0.0, 0.0);
        let (mut pk, mut rr) = (0.0f64, 0.0f64);
        for (a, b) in t.iter().zip(&self.meas) {
            for (a, b) in a.iter().zip(b) {
                for (x, y) in a.iter().zip(b) {
                    num += (x - y).norm_sqr();
                    den += y.norm_sqr();
                }
                let (pa, ra) = peak(&self.tracker.grid, a);
                let (pb, rb) = peak(&self.tracker.grid, b);
                pk = pk.max((100.0 * (pa / pb - 1.0)).abs());
                rr = rr.max((100.0 * (ra / rb - 1.0)).abs());
            }
        }
        let sd = match (&self.speed, speed) {
            (Some(sp), Some(m)) => Some((m.iter().zip(&sp.meas).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / m.len().max(1) as f64).sqrt()),
            _ => None,
        };
        RunupGap { track_rms_pct: 100.0 * (num / den.max(1e-300)).sqrt(), peak_amplitude_max_pct: pk, resonance_rpm_max_pct: rr, speed_deficit_rms_rpm: sd, normalized_rms: (chi2 / n.max(1) as f64).sqrt() }
    }
}

/// Peak amplitude and rpm of a track (rpm refined by a parabola through the top three).
fn peak(grid: &[f64], a: &[C64]) -> (f64, f64) {
    let Some((i, p)) = a.iter().map(|z| z.norm()).enumerate().max_by(|x, y| x.1.total_cmp(&y.1)) else { return (f64::NAN, f64::NAN) };
    let mut r = grid[i];
    if i > 0 && i + 1 < a.len() {
        let (y0, y2) = (a[i - 1].norm(), a[i + 1].norm());
        let den = y0 - 2.0 * p + y2;
        if den < 0.0 {
            r += (0.5 * (y0 - y2) / den).clamp(-1.0, 1.0) * 0.5 * (grid[i + 1] - grid[i - 1]);
        }
    }
    (p, r)
}

/// A candidate of the run-up diagnosis.
#[derive(Debug, Clone)]
enum Cand {
    /// Imbalance in a plane (index into the planes).
    Imbalance(usize),
    /// Tilt of the tool.
    Misalignment,
    /// Factor on the bearing damping fields.
    Damping(Vec<String>, Vec<String>),
    /// Factor on the drive's torsional stiffness.
    Drive(String),
}

/// Free-spin (or prescribed-speed) nonlinear run of a solved model; command minus actual
/// reference rpm at its output samples.
fn speed_run(s: &mut Solved, c: &Command) -> anyhow::Result<(f64, Vec<f64>)> {
    let r = free_spin_run(s, c)?;
    Ok((r.dt, r.deficit))
}

/// A nonlinear free-spin run of a model: its speed deficit, reference angle and readings.
struct FreeSpinRun {
    dt: f64,
    /// Command minus reference rpm per sample.
    deficit: Vec<f64>,
    rpm: Vec<f64>,
    angle: Vec<f64>,
    /// [model sensor][sample].
    sensors: Vec<Vec<f64>>,
}

fn free_spin_run(s: &mut Solved, c: &Command) -> anyhow::Result<FreeSpinRun> {
    let o = NonlinearOptions { runup: RunupOptions { from_rpm: Some(c.from_rpm), to_rpm: Some(c.to_rpm), duration_s: c.duration_s, hold_s: c.hold_s, plots: false, ..Default::default() }, ..Default::default() };
    let r = crate::system::nonlinear::simulate(s, &o)?;
    if let Some(f) = r.failure {
        anyhow::bail!("{f}");
    }
    let deficit = r.rpm_command.iter().zip(&r.run.rpm_ref).map(|(a, b)| a - b).collect();
    Ok(FreeSpinRun { dt: r.run.dt_out, deficit, rpm: r.run.rpm_ref, angle: r.run.theta_ref, sensors: r.run.sensors })
}

/// Orders (per reference revolution) that no rotor excites: up to 8 of a 0.05 grid in
/// 0.2-2.9 at least 0.15 orders from every line a rotating load or its first harmonic puts
/// there (n1 q1 + n2 q2 with |n1| + |n2| <= 2 over the rotors' speed ratios q), where only
/// noise and leakage land.
fn off_orders(ratios: &[f64]) -> Vec<f64> {
    let mut lines = vec![0.0];
    for (i, a) in ratios.iter().enumerate() {
        for b in &ratios[i..] {
            for (n1, n2) in [(1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, -1.0), (2.0, 0.0), (0.0, 2.0)] {
                lines.push(n1 * a + n2 * b);
            }
        }
    }
    let free: Vec<f64> = (4..=58).map(|k| k as f64 * 0.05).filter(|c| lines.iter().all(|l| (c - l.abs()).abs() >= 0.15 - 1e-9)).collect();
    let step = free.len().div_ceil(8).max(1);
    free.into_iter().step_by(step).collect()
}

/// Noise of one component of a tracked phasor (1 sigma) from off-order phasors: their
/// median modulus over the Rayleigh median sqrt(2 ln 2) (the median ignores the few blocks
/// where leakage of a crossed resonance or a start transient lands).
fn noise_floor(t: &[Vec<C64>]) -> f64 {
    let mut m: Vec<f64> = t.iter().flatten().map(|z| z.norm()).collect();
    if m.is_empty() {
        return 0.0;
    }
    m.sort_by(f64::total_cmp);
    m[m.len() / 2] / (2.0 * std::f64::consts::LN_2).sqrt()
}

/// Complex tracks on one rpm grid interpolated onto another (linear in rpm; nearest value
/// outside).
fn regrid(from: &[f64], t: &Tracks, to: &[f64]) -> Tracks {
    let mut idx: Vec<usize> = (0..from.len()).collect();
    idx.sort_by(|&a, &b| from[a].total_cmp(&from[b]));
    let xs: Vec<f64> = idx.iter().map(|&i| from[i]).collect();
    let at = |y: &[C64], r: f64| -> C64 {
        if xs.is_empty() {
            return C64::new(0.0, 0.0);
        }
        let j = xs.partition_point(|&x| x < r);
        if j == 0 {
            return y[idx[0]];
        }
        if j >= xs.len() {
            return y[idx[xs.len() - 1]];
        }
        let (x0, x1) = (xs[j - 1], xs[j]);
        let a = if x1 > x0 { (r - x0) / (x1 - x0) } else { 0.0 };
        y[idx[j - 1]] * (1.0 - a) + y[idx[j]] * a
    };
    t.iter().map(|so| so.iter().map(|tr| to.iter().map(|&r| at(tr, r)).collect()).collect()).collect()
}

/// Load and solve a variant of the system from its (edited) table, reusing the nominal
/// model's superelements.
pub(crate) fn solve_table(t: &toml::Table, path: &Path, cache: &Path, variant: &str, reuse: Option<&SystemModel>) -> anyhow::Result<Solved> {
    let text = toml::to_string(t)?;
    let model = SystemModel::from_str_reusing(&text, path, cache, Some(variant), &|_: &str| {}, reuse)?;
    let so = SystemOptions { cache_dir: cache.to_path_buf(), ..Default::default() };
    let (sys, basis, _) = solve_loaded(&model, &so, &|_: &str| {})?;
    Ok(Solved { model, sys, basis, timing_s: [0.0; 3] })
}

pub(crate) fn scaled(base: &toml::Table, paths: &[String], f: f64) -> anyhow::Result<toml::Table> {
    let mut t = base.clone();
    for p in paths {
        apply(&mut t, &parse_path(p).map_err(|m| anyhow::anyhow!("{p}: {m}"))?, &ParamValue::Num(f), true).map_err(|m| anyhow::anyhow!("{p}: {m}"))?;
    }
    Ok(t)
}

fn str_of<'a>(t: &'a toml::Table, k: &str) -> &'a str {
    t.get(k).and_then(|v| v.as_str()).unwrap_or("")
}

/// Damping fields of the bearings (table bearings' c_radial/c_axial/c_tilt; linear
/// connectors named "*bearing*" with `damping`) active in `variant`, and the drive's
/// torsional stiffness path.
pub fn factor_paths(base: &toml::Table, variant: &str) -> (Vec<String>, Vec<String>, Option<String>) {
    let mut paths = Vec::new();
    let mut names = Vec::new();
    let mut drive = None;
    for c in base.get("connector").and_then(|v| v.as_array()).into_iter().flatten().filter_map(|c| c.as_table()) {
        let active = match c.get("variants").and_then(|v| v.as_array()) {
            None => true,
            Some(a) => a.iter().any(|v| v.as_str() == Some(variant)),
        };
        if !active {
            continue;
        }
        let name = str_of(c, "name");
        let fields: Vec<&str> = match str_of(c, "law") {
            "table_bearing" => ["c_radial", "c_axial", "c_tilt"].into_iter().filter(|f| c.contains_key(*f)).collect(),
            "linear" if name.contains("bearing") && c.contains_key("damping") => vec!["damping"],
            "drive" => {
                if c.contains_key("k_torsion") && drive.is_none() {
                    drive = Some(format!("connector.{name}.k_torsion"));
                }
                vec![]
            }
            _ => vec![],
        };
        if !fields.is_empty() {
            names.push(name.to_string());
            paths.extend(fields.iter().map(|f| format!("connector.{name}.{f}")));
        }
    }
    (paths, names, drive)
}

/// 1-D scan of a factor in [0.25, 4] (log grid, three bisections of the bracket, a parabolic
/// vertex); returns
/// (factor, chi2, sigma of ln factor, payload of the best, evaluations).
fn scan<T: Send + Clone>(eval: &(dyn Fn(f64) -> anyhow::Result<(f64, T)> + Sync)) -> anyhow::Result<(f64, f64, f64, T, usize)> {
    let grid = [0.25f64, 0.4, 0.63, 1.0, 1.6, 2.5, 4.0];
    let mut pts: Vec<(f64, f64, T)> = grid[..].par_iter().map(|&f| eval(f).map(|(c, p)| (f.ln(), c, p))).collect::<anyhow::Result<_>>()?;
    let mut evals = pts.len();
    // Bisection of the bracket around the best point (both halves at once), then a parabola
    // through the best and its neighbours: robust for a chi-square that is far from
    // quadratic over the coarse grid (the speed deficit's is nearly V-shaped).
    for _ in 0..3 {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let i = pts.iter().enumerate().min_by(|a, b| a.1 .1.total_cmp(&b.1 .1)).map(|x| x.0).unwrap_or(0);
        if i == 0 || i + 1 == pts.len() || pts[i + 1].0 - pts[i - 1].0 < 0.02 {
            break;
        }
        let xs = [0.5 * (pts[i - 1].0 + pts[i].0), 0.5 * (pts[i].0 + pts[i + 1].0)];
        let new: Vec<(f64, f64, T)> = xs[..].par_iter().map(|&x| eval(x.exp()).map(|(c, p)| (x, c, p))).collect::<anyhow::Result<_>>()?;
        evals += new.len();
        pts.extend(new);
    }
    let mut sigma = f64::NAN;
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let i = pts.iter().enumerate().min_by(|a, b| a.1 .1.total_cmp(&b.1 .1)).map(|x| x.0).unwrap_or(0);
    if i > 0 && i + 1 < pts.len() {
        let (x0, y0) = (pts[i - 1].0, pts[i - 1].1);
        let (x1, y1) = (pts[i].0, pts[i].1);
        let (x2, y2) = (pts[i + 1].0, pts[i + 1].1);
        let d01 = (y1 - y0) / (x1 - x0);
        let d12 = (y2 - y1) / (x2 - x1);
        let a = (d12 - d01) / (x2 - x0);
        if a > 0.0 {
            sigma = (1.0 / a).sqrt();
            // Vertex of the parabola through the three points.
            let xv = (0.5 * (x0 + x1) - d01 / (2.0 * a) + 0.5 * (x1 + x2) - d12 / (2.0 * a)) * 0.5;
            let xv = xv.clamp(x0 + 0.1 * (x1 - x0), x2 - 0.1 * (x2 - x1));
            if pts.iter().all(|p| (p.0 - xv).abs() > 1e-4) {
                let (c, p) = eval(xv.exp())?;
                evals += 1;
                pts.push((xv, c, p));
            }
        }
    }
    let best = pts.iter().min_by(|a, b| a.1.total_cmp(&b.1)).expect("points").clone();
    Ok((best.0.exp(), best.1, sigma, best.2, evals))
}

/// Weighted linear least squares of the track residual on unit responses: returns the
/// parameters, their covariance (unscaled) and the tracks after.
fn linear_fit(obs: &Obs, nominal: &Tracks, units: &[&Tracks]) -> (Vec<f64>, Vec<Vec<f64>>, Tracks) {
    // Alternating: the loads for fixed sensor gains (the readings divided by them), then the
    // gains for the loads; a few rounds converge as the gains stay near 1.
    let mut gains = vec![1.0; obs.meas.len()];
    let mut out = linear_fit_gains(obs, nominal, units, &gains);
    if obs.calibration > 0.0 {
        for _ in 0..4 {
            let g = obs.track_fit(&out.2).1;
            let change = g.iter().zip(&gains).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            gains = g;
            out = linear_fit_gains(obs, nominal, units, &gains);
            if change < 1e-6 {
                break;
            }
        }
    }
    out
}

/// [`linear_fit`] for fixed sensor gains (model times gain against the readings).
fn linear_fit_gains(obs: &Obs, nominal: &Tracks, units: &[&Tracks], gains: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>, Tracks) {
    let k = units.len();
    let mut a = vec![vec![0.0; k]; k];
    let mut b = vec![0.0; k];
    for si in 0..obs.meas.len() {
        for o in 0..obs.meas[si].len() {
            for g in 0..obs.meas[si][o].len() {
                let gs = gains[si];
                let w = gs * gs / obs.sigma[si][o][g].powi(2);
                let r = obs.meas[si][o][g] / gs - nominal[si][o][g];
                for i in 0..k {
                    let ui = units[i][si][o][g];
                    b[i] += w * (ui.conj() * r).re;
                    for j in 0..k {
                        a[i][j] += w * (ui.conj() * units[j][si][o][g]).re;
                    }
                }
            }
        }
    }
    let am = nalgebra::DMatrix::from_fn(k, k, |i, j| a[i][j]);
    let inv = am.clone().try_inverse().unwrap_or_else(|| nalgebra::DMatrix::zeros(k, k));
    let p: Vec<f64> = (0..k).map(|i| (0..k).map(|j| inv[(i, j)] * b[j]).sum()).collect();
    let mut t = nominal.clone();
    for (u, &pi) in units.iter().zip(&p) {
        add_scaled(&mut t, u, pi);
    }
    (p, (0..k).map(|i| (0..k).map(|j| inv[(i, j)]).collect()).collect(), t)
}

/// Amount and angle of a complex parameter (re, im) with their 1-sigma from the 2x2 covariance.
fn polar(re: f64, im: f64, cov: [[f64; 2]; 2]) -> (f64, f64, f64, f64) {
    let r = (re * re + im * im).sqrt().max(1e-300);
    let (u, v) = ([re / r, im / r], [-im / r, re / r]);
    let q = |x: [f64; 2]| (0..2).map(|i| (0..2).map(|j| x[i] * cov[i][j] * x[j]).sum::<f64>()).sum::<f64>().max(0.0).sqrt();
    (r, im.atan2(re).to_degrees(), q(u), (q(v) / r).to_degrees())
}

/// Diagnose a system's run-up against measured run-up data.
pub fn diagnose_runup(system: &Path, data: &RunupData, cache_dir: &Path, opts: &RunupDiagnoseOptions) -> anyhow::Result<RunupDiagnosis> {
    let t0 = std::time::Instant::now();
    let log = |s: String| {
        if opts.verbose {
            eprintln!("diagnose run-up: {s}");
        }
    };
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(system, e.message().trim().to_string()))?;
    let so = SystemOptions { cache_dir: cache_dir.to_path_buf(), ..Default::default() };
    let mut nominal = crate::system::commands::solve(system, &so, &|_: &str| {})?;
    let variant = nominal.model.variant.clone();
    let f_max = nominal.model.spec.analysis.f_max_hz;
    if !(f_max.is_finite() && f_max > 0.0) {
        return Err(InputError::in_file(system, "analysis.f_max_hz must be > 0 for the run-up diagnosis").into());
    }
    let mut notes = Vec::new();
    let mut method = Vec::new();
    let mut evaluations = 0usize;
    // Sensors of the data that the model has.
    let sensor_model: Vec<usize> = data.sensors.iter().map(|(n, _)| nominal.model.sensors.iter().position(|s| &s.name == n).expect("read_runup_data keeps model sensors")).collect();
    let hist = SpeedHistory::from_angle(&data.angle, data.dt);
    let n = data.rpm.len();
    // Rotating loads of the nominal model; candidates.
    let (nom_loads, _) = rotating_loads(&nominal, true, true)?;
    let pls = planes(&nominal.model);
    let tl = tool(&nominal);
    let (damp_paths, damp_names, drive_path) = factor_paths(&base, &variant);
    let has_drive = drive_path.is_some();
    let mut cands: Vec<Cand> = Vec::new();
    for e in &opts.effects {
        match e {
            RunupEffect::Imbalance => cands.extend((0..pls.len()).map(Cand::Imbalance)),
            RunupEffect::Misalignment => {
                if tl.is_some() {
                    cands.push(Cand::Misalignment)
                } else {
                    notes.push("misalignment left out: no spinning part carries a sensor".into())
                }
            }
            RunupEffect::BearingDamping => {
                if damp_paths.is_empty() {
                    notes.push("bearing_damping left out: no bearing damping fields in the system file".into())
                } else {
                    cands.push(Cand::Damping(damp_paths.clone(), damp_names.clone()))
                }
            }
            RunupEffect::DriveCompliance => match (&drive_path, data.free_spin) {
                (Some(p), true) => cands.push(Cand::Drive(p.clone())),
                (None, _) => notes.push("drive_compliance left out: the system has no `drive` connector with k_torsion".into()),
                (_, false) => notes.push("drive_compliance left out: the measured speed follows the command (no free spin), so the drive's torsional stiffness is not observable".into()),
            },
        }
    }
    if cands.is_empty() {
        return Err(InputError::in_file(system, "no run-up candidate effect applies to this system").into());
    }
    // Orders: 1x of every rotor that carries a flexible part (where loads act).
    let mut orders: Vec<TrackedOrder> = Vec::new();
    for (f, fr) in nominal.model.frames.iter().enumerate() {
        if fr.spin_axis.is_some() && nominal.model.parts.iter().any(|p| p.frame == Some(f)) {
            orders.push(TrackedOrder { label: format!("1x {}", fr.name), rotor: f, ratio: nominal.model.rotor_speed(f, 1.0) });
        }
    }
    if orders.is_empty() {
        return Err(InputError::in_file(system, "no spinning rotor with a flexible part: no order to track").into());
    }
    let spin_ratios: Vec<f64> = (0..nominal.model.frames.len()).filter(|&f| nominal.model.frames[f].spin_axis.is_some()).map(|f| nominal.model.rotor_speed(f, 1.0)).collect();
    let tracker = Tracker::new(data, &hist, orders)?;
    let meas: Tracks = data.sensors.iter().map(|(_, x)| tracker.track(x)).collect();
    // The noise floor of a track: stated, or measured on orders that no rotor excites.
    let floors: Vec<f64> = match opts.track_floor_pct {
        Some(p) => meas.iter().map(|so| so.iter().map(|tr| 0.01 * p * tr.iter().map(|z| z.norm()).fold(0.0, f64::max)).fold(0.0, f64::max)).collect(),
        None => {
            let off = off_orders(&spin_ratios);
            if off.is_empty() {
                return Err(InputError::in_file(system, "no order free of the rotors' harmonics to measure the noise floor on; state the floor").into());
            }
            let tr_off = Tracker::new(data, &hist, off.iter().map(|&r| TrackedOrder { label: format!("{r:.2}x (noise)"), rotor: 0, ratio: r }).collect())?;
            let fl: Vec<f64> = data.sensors.iter().map(|(_, x)| noise_floor(&tr_off.track(x))).collect();
            notes.push(format!(
                "noise floor of the order tracks measured on {} orders no rotor excites ({}): {} per sensor (1 sigma per component, sensor units)",
                off.len(),
                off.iter().map(|r| format!("{r:.2}")).collect::<Vec<_>>().join(", "),
                fl.iter().map(|v| format!("{v:.2e}")).collect::<Vec<_>>().join(", ")
            ));
            fl
        }
    };
    let sigma: Vec<Vec<Vec<f64>>> = meas
        .iter()
        .zip(&floors)
        .map(|(so, fl)| so.iter().map(|tr| tr.iter().map(|z| (fl.powi(2) + (0.01 * opts.track_noise_pct * z.norm()).powi(2)).sqrt().max(1e-30)).collect()).collect())
        .collect();
    // Speed deficit blocks of 0.02 s (short enough to keep the drive train's torsional
    // transients, which carry the drive stiffness; the mean over a longer block is near zero),
    // with the rpm channel's own noise (against the angle).
    let speed = if data.free_spin && has_drive {
        let nb = ((SPEED_BLOCK_S / data.dt).round() as usize).max(1);
        let rpm_ang = hist.rpm();
        let res: Vec<f64> = data.rpm.iter().zip(&rpm_ang).skip(2).take(n.saturating_sub(4)).map(|(a, b)| a - b).collect();
        let mean = res.iter().sum::<f64>() / res.len().max(1) as f64;
        let s_rpm = (res.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / res.len().max(1) as f64).sqrt();
        let blocks: Vec<usize> = (0..n / nb).map(|k| k * nb).collect();
        let meas_d: Vec<f64> = blocks.iter().map(|&b| (b..b + nb).map(|i| data.command.rpm(i as f64 * data.dt) - data.rpm[i]).sum::<f64>() / nb as f64).collect();
        let dmax = meas_d.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let sig: Vec<f64> = meas_d.iter().map(|_| ((s_rpm * s_rpm / nb as f64) + (0.01 * opts.speed_noise_pct * dmax).powi(2)).sqrt().max(1e-3)).collect();
        Some(SpeedObs { blocks, nb, meas: meas_d, sigma: sig })
    } else {
        if data.free_spin {
            notes.push("free-spin data but no drive in the model: speed deficit not compared".into());
        }
        None
    };
    if !(opts.calibration_pct >= 0.0) {
        return Err(InputError::Entity(format!("calibration {} %: must be >= 0", opts.calibration_pct)).into());
    }
    let mut obs = Obs { data, sensor_model, tracker, meas, sigma, correction: None, calibration: 0.01 * opts.calibration_pct, speed };
    let n_rows = obs.track_rows() + obs.speed.as_ref().map_or(0, |s| s.meas.len());
    method.push(format!("order tracks: 1x of {} at {} sensors on {} rpm blocks of {:.3} s, model by the modal run-up equations integrated along the measured speed (Newmark, step <= 1/(20 f_max))", obs.tracker.orders.iter().map(|o| o.label.clone()).collect::<Vec<_>>().join(", "), obs.meas.len(), obs.tracker.grid.len(), obs.tracker.block as f64 * data.dt));
    // Nominal and unit responses in one integration.
    let mut unit_loads: Vec<RotatingLoad> = Vec::new();
    let mut unit_of_plane = Vec::new();
    for p in &pls {
        let [a, b] = unit_imbalance(&mut nominal, p)?;
        unit_of_plane.push(unit_loads.len());
        unit_loads.push(a);
        unit_loads.push(b);
    }
    let tilt = tl.as_ref().map(|t| unit_tilt(&nominal, t));
    let tilt_at = unit_loads.len();
    if let Some(([a, b], _)) = &tilt {
        unit_loads.push(a.clone());
        unit_loads.push(b.clone());
    }
    let mm = ModalMats::of(&nominal);
    let mut cases: Vec<Vec<&RotatingLoad>> = vec![nom_loads.iter().collect()];
    cases.extend(unit_loads.iter().map(|l| vec![l]));
    log(format!("integrating the nominal run-up and {} unit load cases", unit_loads.len()));
    let resp = respond(&mm, &hist, &cases, n, f_max);
    evaluations += 1;
    let mut nom_tracks = obs.tracks_of(&resp[0], None);
    let unit_tracks: Vec<Tracks> = (0..unit_loads.len())
        .map(|i| {
            let runout = tilt.as_ref().filter(|_| i >= tilt_at).map(|(_, y)| (&y[i - tilt_at][..], unit_loads[i].ratio));
            obs.tracks_of(&resp[i + 1], runout)
        })
        .collect();
    // Nominal speed deficit (free spin).
    let nom_speed: Option<Vec<f64>> = if obs.speed.is_some() {
        log("nonlinear free-spin run of the nominal model".into());
        let run = free_spin_run(&mut nominal, &data.command)?;
        evaluations += 1;
        method.push("speed deficit: command minus measured reference rpm in 0.02 s blocks, model by the nonlinear free-spin run-up (drive connector)".into());
        if opts.nonlinearity_correction {
            // The linear modal equations miss what the connectors' nonlinearity does to the
            // tracks (bearing load-deflection, contact). The nominal nonlinear run is at hand:
            // its tracks minus the linear equations' along its own speed, moved onto the
            // data's grid, correct every model prediction to first order (as the refined mesh
            // corrects a part's frequencies).
            let nl_data = RunupData {
                source: data.source.clone(),
                dt: run.dt,
                rpm: run.rpm.clone(),
                angle: run.angle.clone(),
                sensors: data.sensors.iter().zip(&obs.sensor_model).map(|((n, _), &ms)| (n.clone(), run.sensors[ms].clone())).collect(),
                command: data.command,
                free_spin: true,
            };
            let hist_nl = SpeedHistory::from_angle(&run.angle, run.dt);
            let tr_nl = Tracker::new(&nl_data, &hist_nl, obs.tracker.orders.clone())?;
            let lin = respond(&mm, &hist_nl, &[nom_loads.iter().collect()], run.angle.len(), f_max);
            evaluations += 1;
            let mut delta: Tracks = nl_data.sensors.iter().map(|(_, x)| tr_nl.track(x)).collect();
            let lin_t: Tracks = obs.sensor_model.iter().map(|&ms| tr_nl.track(&lin[0][ms])).collect();
            add_scaled(&mut delta, &lin_t, -1.0);
            let delta = regrid(&tr_nl.grid, &delta, &obs.tracker.grid);
            let (mut num, mut den) = (0.0, 0.0);
            for (d, m) in delta.iter().flatten().flatten().zip(obs.meas.iter().flatten().flatten()) {
                num += d.norm_sqr();
                den += m.norm_sqr();
            }
            notes.push(format!("nonlinearity correction: the nominal nonlinear run departs from the linear modal equations by {:.2} % RMS of the measured tracks; added to every model track", 100.0 * (num / den.max(1e-300)).sqrt()));
            method.push("model tracks: linear modal equations plus the nominal nonlinear-minus-linear difference (first-order nonlinearity correction)".into());
            obs.correction = Some(delta);
            nom_tracks = obs.corrected(nom_tracks);
        }
        Some(obs.speed_model(run.dt, &run.deficit))
    } else {
        None
    };
    let chi_speed_nom = nom_speed.as_ref().map_or(0.0, |m| obs.speed_chi2(m));
    let chi_nom = obs.track_chi2(&nom_tracks) + chi_speed_nom;
    let threshold = no_effect_threshold(n_rows);
    // The no-effect test per channel (order tracks, speed deficit), each at its own 99 %
    // band: an effect that shows in one channel only is not diluted by the other's rows.
    let chi_track_nom = chi_nom - chi_speed_nom;
    let n_speed = obs.speed.as_ref().map_or(0, |s| s.meas.len());
    let gap_found = chi_track_nom > no_effect_threshold(obs.track_rows()) || (n_speed > 0 && chi_speed_nom > no_effect_threshold(n_speed));
    let gap_before = obs.gap(&nom_tracks, nom_speed.as_deref(), chi_nom, n_rows);
    if opts.verbose {
        // The gains need their own profiled fit: only worth it when the line is printed.
        log(format!("nominal chi-square {chi_nom:.1} over {n_rows} rows (threshold {threshold:.1}): tracks {chi_track_nom:.1} over {} rows, speed {chi_speed_nom:.1} over {n_speed}; sensor gains {:?}", obs.track_rows(), obs.track_fit(&nom_tracks).1));
    }
    // Speed deficit of a model with added point masses (fitted imbalances).
    let speed_with = |pms: Vec<PointMass>| -> anyhow::Result<Option<Vec<f64>>> {
        if obs.speed.is_none() || pms.is_empty() {
            return Ok(nom_speed.clone());
        }
        let mut s = solve_table(&base, system, cache_dir, &variant, Some(&nominal.model))?;
        s.model.point_masses.extend(pms);
        let (sys, basis, _) = solve_loaded(&s.model, &so, &|_: &str| {})?;
        s.sys = sys;
        s.basis = basis;
        let (dt, d) = speed_run(&mut s, &data.command)?;
        Ok(Some(obs.speed_model(dt, &d)))
    };
    struct Entry {
        labels: Vec<String>,
        params: Vec<Value>,
        effects: Vec<Value>,
        tracks: Tracks,
        speed: Option<Vec<f64>>,
        chi2: f64,
        k: usize,
    }
    let mut entries: Vec<Entry> = Vec::new();
    let label_of = |c: &Cand| -> String {
        match c {
            Cand::Imbalance(i) => format!("imbalance@{}", pls[*i].name),
            Cand::Misalignment => "misalignment".into(),
            Cand::Damping(..) => "bearing_damping".into(),
            Cand::Drive(_) => "drive_compliance".into(),
        }
    };
    // Linear candidates (imbalance planes, misalignment): parameter columns and describers.
    let linear_cols = |c: &Cand| -> Option<[usize; 2]> {
        match c {
            Cand::Imbalance(i) => Some([unit_of_plane[*i], unit_of_plane[*i] + 1]),
            Cand::Misalignment => Some([tilt_at, tilt_at + 1]),
            _ => None,
        }
    };
    let describe_linear = |c: &Cand, p: [f64; 2], cov: [[f64; 2]; 2], scale: f64| -> (Value, Value, Option<PointMass>) {
        let cs = [[cov[0][0] * scale, cov[0][1] * scale], [cov[1][0] * scale, cov[1][1] * scale]];
        let (r, ang, sr, sa) = polar(p[0], p[1], cs);
        match c {
            Cand::Imbalance(i) => {
                let pl = &pls[*i];
                let par = json!({"amount_kg_m": r, "angle_deg": ang, "amount_sigma_kg_m": sr, "angle_sigma_deg": sa, "mass_kg": r / pl.radius, "radius_m": pl.radius});
                let eff = json!({"name": "imbalance", "parameters": par, "location": {"rotor": pl.name, "plane_xyz_m": [pl.centre.x, pl.centre.y, pl.centre.z]}});
                (par, eff, Some(pl.mass(C64::new(p[0], p[1]), "diagnosed imbalance")))
            }
            _ => {
                let t = tl.as_ref().expect("misalignment has a tool");
                let par = json!({"tilt_rad": r, "angle_deg": ang, "tilt_sigma_rad": sr, "angle_sigma_deg": sa});
                let eff = json!({"name": "misalignment", "parameters": par, "location": {"part": t.name, "rotor": nominal.model.frames[t.rotor].name, "pivot_xyz_m": [t.pivot.x, t.pivot.y, t.pivot.z]}});
                (par, eff, None)
            }
        }
    };
    let fit_linear_set = |set: &[&Cand]| -> anyhow::Result<Entry> {
        let cols: Vec<usize> = set.iter().flat_map(|c| linear_cols(c).expect("linear")).collect();
        let units: Vec<&Tracks> = cols.iter().map(|&i| &unit_tracks[i]).collect();
        let (mut p, mut cov, mut tracks) = linear_fit(&obs, &nom_tracks, &units);
        let masses = |p: &[f64]| -> Vec<PointMass> {
            set.iter().enumerate().filter_map(|(j, c)| match c {
                Cand::Imbalance(i) => Some(pls[*i].mass(C64::new(p[2 * j], p[2 * j + 1]), "diagnosed imbalance")),
                _ => None,
            }).collect()
        };
        let pms1 = masses(&p);
        if !pms1.is_empty() {
            // A second Gauss-Newton step with the fitted masses in the model: their inertia
            // detunes the rotor (tens of grams on the sleeve move its resonance), which the
            // unit loads on the nominal model do not see.
            let mut s1 = solve_table(&base, system, cache_dir, &variant, Some(&nominal.model))?;
            s1.model.point_masses.extend(pms1);
            let (sys, basis, _) = solve_loaded(&s1.model, &so, &|_: &str| {})?;
            s1.sys = sys;
            s1.basis = basis;
            let (loads1, _) = rotating_loads(&s1, true, true)?;
            let mut ul: Vec<RotatingLoad> = Vec::new();
            let mut which: Vec<Option<usize>> = Vec::new();
            for (j, c) in set.iter().enumerate() {
                if let Cand::Imbalance(i) = c {
                    let [a, b] = unit_imbalance(&mut s1, &pls[*i])?;
                    which.push(Some(ul.len()));
                    which.push(Some(ul.len() + 1));
                    ul.push(a);
                    ul.push(b);
                } else {
                    which.push(None);
                    which.push(None);
                }
                let _ = j;
            }
            let mut cases: Vec<Vec<&RotatingLoad>> = vec![loads1.iter().collect()];
            cases.extend(ul.iter().map(|l| vec![l]));
            let r1 = respond(&ModalMats::of(&s1), &hist, &cases, n, f_max);
            let mut base1 = obs.corrected(obs.tracks_of(&r1[0], None));
            // The tilt part of the first step stays a load on the model (its units barely
            // change with the masses).
            for (q, w) in which.iter().enumerate() {
                if w.is_none() {
                    add_scaled(&mut base1, units[q], p[q]);
                }
            }
            let units1: Vec<Tracks> = which.iter().enumerate().map(|(q, w)| match w {
                Some(u) => obs.tracks_of(&r1[u + 1], None),
                None => units[q].clone(),
            }).collect();
            let refs: Vec<&Tracks> = units1.iter().collect();
            let (dp, cov1, tracks1) = linear_fit(&obs, &base1, &refs);
            for (a, b) in p.iter_mut().zip(&dp) {
                *a += b;
            }
            cov = cov1;
            tracks = tracks1;
        }
        let chi_t = obs.track_chi2(&tracks);
        let k = p.len();
        let scale = (chi_t / (obs.track_rows().saturating_sub(k)).max(1) as f64).max(1.0);
        let mut params = Vec::new();
        let mut effects = Vec::new();
        for (j, c) in set.iter().enumerate() {
            let cv = [[cov[2 * j][2 * j], cov[2 * j][2 * j + 1]], [cov[2 * j + 1][2 * j], cov[2 * j + 1][2 * j + 1]]];
            let (par, eff, _) = describe_linear(c, [p[2 * j], p[2 * j + 1]], cv, scale);
            params.push(par);
            effects.push(eff);
        }
        let speed = speed_with(masses(&p))?;
        let chi2 = chi_t + speed.as_ref().map_or(0.0, |m| obs.speed_chi2(m));
        Ok(Entry { labels: set.iter().map(|c| label_of(c)).collect(), params, effects, tracks, speed, chi2, k })
    };
    if gap_found {
        for c in &cands {
            let label = label_of(c);
            log(format!("fitting {label}"));
            match c {
                Cand::Imbalance(_) | Cand::Misalignment => {
                    let e = fit_linear_set(&[c])?;
                    evaluations += usize::from(obs.speed.is_some() && matches!(c, Cand::Imbalance(_)));
                    entries.push(e);
                }
                Cand::Damping(paths, names) => {
                    let chi_speed = chi_speed_nom;
                    let eval = |f: f64| -> anyhow::Result<(f64, Tracks)> {
                        let s = solve_table(&scaled(&base, paths, f)?, system, cache_dir, &variant, Some(&nominal.model))?;
                        let (loads, _) = rotating_loads(&s, true, true)?;
                        let r = respond(&ModalMats::of(&s), &hist, &[loads.iter().collect()], n, f_max);
                        let t = obs.corrected(obs.tracks_of(&r[0], None));
                        Ok((obs.track_chi2(&t) + chi_speed, t))
                    };
                    let (f, _, sx, tracks, ev) = scan(&eval)?;
                    evaluations += ev;
                    let speed = if obs.speed.is_some() {
                        let mut s = solve_table(&scaled(&base, paths, f)?, system, cache_dir, &variant, Some(&nominal.model))?;
                        let (dt, d) = speed_run(&mut s, &data.command)?;
                        evaluations += 1;
                        Some(obs.speed_model(dt, &d))
                    } else {
                        None
                    };
                    let chi2 = obs.track_chi2(&tracks) + speed.as_ref().map_or(0.0, |m| obs.speed_chi2(m));
                    let par = json!({"relative_change": f - 1.0, "factor": f, "factor_sigma": f * sx});
                    let eff = json!({"name": "bearing_damping", "parameters": par, "location": {"connectors": names}});
                    entries.push(Entry { labels: vec![label], params: vec![par], effects: vec![eff], tracks, speed, chi2, k: 1 });
                }
                Cand::Drive(path) => {
                    // The drive acts on the spin only: fitted on the speed deficit, the order
                    // tracks (along the measured speed) are the nominal ones.
                    let chi_t = obs.track_chi2(&nom_tracks);
                    if chi_speed_nom <= no_effect_threshold(obs.speed.as_ref().map_or(0, |s| s.meas.len())) {
                        notes.push("drive_compliance not fitted: the speed deficit is within its noise".into());
                        continue;
                    }
                    let paths = vec![path.clone()];
                    let eval = |f: f64| -> anyhow::Result<(f64, Vec<f64>)> {
                        let mut s = solve_table(&scaled(&base, &paths, f)?, system, cache_dir, &variant, Some(&nominal.model))?;
                        let (dt, d) = speed_run(&mut s, &data.command)?;
                        let m = obs.speed_model(dt, &d);
                        Ok((chi_t + obs.speed_chi2(&m), m))
                    };
                    let (f, chi2, sx, sp, ev) = scan(&eval)?;
                    evaluations += ev;
                    let par = json!({"relative_change": f - 1.0, "factor": f, "factor_sigma": f * sx});
                    let cname = path.split('.').nth(1).unwrap_or("drive").to_string();
                    let eff = json!({"name": "drive_compliance", "parameters": par, "location": {"connectors": [cname]}});
                    entries.push(Entry { labels: vec![label], params: vec![par], effects: vec![eff], tracks: nom_tracks.clone(), speed: Some(sp), chi2, k: 1 });
                }
            }
        }
        // Pairs of linear candidates, only when no single one reaches the noise.
        let best = entries.iter().map(|e| e.chi2).fold(f64::INFINITY, f64::min);
        if best > n_rows as f64 {
            let lin: Vec<&Cand> = cands.iter().filter(|c| linear_cols(c).is_some()).collect();
            for a in 0..lin.len() {
                for b in a + 1..lin.len() {
                    log(format!("fitting {} + {}", label_of(lin[a]), label_of(lin[b])));
                    entries.push(fit_linear_set(&[lin[a], lin[b]])?);
                }
            }
            if lin.len() > 1 {
                method.push("pairs: the linear candidates (imbalances, misalignment) jointly; pairs with a factor candidate are not fitted".into());
            }
        }
    }
    method.push("imbalance, misalignment: weighted linear least squares on unit responses (exact: the equations are linear in the loads); bearing_damping: log scan 0.25-4 of re-assembled models with parabolic refinement; drive_compliance: the same scan of nonlinear free-spin runs".into());
    let mut ranking: Vec<RunupRankEntry> = vec![RunupRankEntry { effects: vec![], parameters: vec![], gap_after: gap_before.clone(), chi2: chi_nom, score: score(chi_nom, n_rows, 0) }];
    let mut eff_of: Vec<Vec<Value>> = vec![vec![]];
    for e in &entries {
        ranking.push(RunupRankEntry { effects: e.labels.clone(), parameters: e.params.clone(), gap_after: obs.gap(&e.tracks, e.speed.as_deref(), e.chi2, n_rows), chi2: e.chi2, score: score(e.chi2, n_rows, e.k) });
        eff_of.push(e.effects.clone());
    }
    let mut order: Vec<usize> = (0..ranking.len()).collect();
    order.sort_by(|&a, &b| ranking[a].score.total_cmp(&ranking[b].score));
    let ranking: Vec<RunupRankEntry> = order.iter().map(|&i| ranking[i].clone()).collect();
    let eff_of: Vec<Vec<Value>> = order.iter().map(|&i| eff_of[i].clone()).collect();
    let wi = if !gap_found { ranking.iter().position(|r| r.effects.is_empty()).unwrap_or(0) } else { 0 };
    let winner = &ranking[wi];
    let shrink = if gap_before.normalized_rms > 0.0 { 100.0 * (1.0 - winner.gap_after.normalized_rms / gap_before.normalized_rms) } else { 0.0 };
    // The gap beyond the noise, sqrt(max(chi2 - n, 0)): what an effect can remove at most.
    let excess = |c: f64| (c - n_rows as f64).max(0.0).sqrt();
    let excess_shrink = if excess(chi_nom) > 0.0 { 100.0 * (1.0 - excess(winner.chi2) / excess(chi_nom)) } else { 0.0 };
    // Where: per sensor and order, and the speed deficit.
    let mut where_ = Vec::new();
    let mut where_text = Vec::new();
    let mut worst: Option<(f64, String)> = None;
    for (si, (name, _)) in data.sensors.iter().enumerate() {
        for (oi, o) in obs.tracker.orders.iter().enumerate() {
            let (a, b) = (&nom_tracks[si][oi], &obs.meas[si][oi]);
            let (pm, rm) = peak(&obs.tracker.grid, b);
            let (pa, ra) = peak(&obs.tracker.grid, a);
            let z: Vec<f64> = a.iter().zip(b).zip(&obs.sigma[si][oi]).map(|((x, y), s)| (x - y).norm() / s).collect();
            let bad: Vec<f64> = obs.tracker.grid.iter().zip(&z).filter(|(_, z)| **z > 3.0).map(|(g, _)| *g).collect();
            let range = if bad.is_empty() { Value::Null } else { json!([bad.iter().cloned().fold(f64::INFINITY, f64::min), bad.iter().cloned().fold(f64::NEG_INFINITY, f64::max)]) };
            let den: f64 = b.iter().map(|y| y.norm_sqr()).sum::<f64>().max(1e-300);
            let rms = 100.0 * (a.iter().zip(b).map(|(x, y)| (x - y).norm_sqr()).sum::<f64>() / den).sqrt();
            let zmax = z.iter().cloned().fold(0.0, f64::max);
            where_.push(json!({"sensor": name, "order": o.ratio, "label": o.label, "measured_peak_rpm": rm, "model_peak_rpm": ra, "resonance_rpm_error_pct": 100.0 * (ra / rm - 1.0), "measured_peak_m": pm, "model_peak_m": pa, "peak_amplitude_error_pct": 100.0 * (pa / pm - 1.0), "track_rms_pct": rms, "rpm_range_over_3_sigma": range, "type": "order_track"}));
            if worst.as_ref().is_none_or(|w| zmax > w.0) {
                let rr = match (bad.first(), bad.last()) {
                    (Some(x), Some(y)) => format!(", beyond 3 sigma over {:.0}-{:.0} rpm", x.min(*y), x.max(*y)),
                    _ => String::new(),
                };
                worst = Some((zmax, format!("largest order-track gap: {} at {name}: {rms:.1} % RMS, peak {:+.1} % at {:.0} rpm measured vs {:.0} rpm model ({:+.2} %){rr}", o.label, 100.0 * (pa / pm - 1.0), rm, ra, 100.0 * (ra / rm - 1.0))));
            }
        }
    }
    if let Some((_, w)) = worst {
        where_text.push(w);
    }
    if let (Some(sp), Some(m)) = (&obs.speed, &nom_speed) {
        let imax = |v: &[f64]| v.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|x| x.0).unwrap_or(0);
        let (im, ia) = (imax(&sp.meas), imax(m));
        let rpm_at = |i: usize| data.rpm[sp.blocks[i] + sp.nb / 2];
        where_.push(json!({"type": "speed_deficit", "measured_max_rpm": sp.meas[im], "at_rpm": rpm_at(im), "model_max_rpm": m[ia], "model_at_rpm": rpm_at(ia), "rms_difference_rpm": gap_before.speed_deficit_rms_rpm}));
        where_text.push(format!("speed deficit: measured max {:.2} rpm at {:.0} rpm, model {:.2} rpm at {:.0} rpm (RMS difference {:.2} rpm)", sp.meas[im], rpm_at(im), m[ia], rpm_at(ia), gap_before.speed_deficit_rms_rpm.unwrap_or(0.0)));
    }
    let effects: Vec<Value> = if wi < eff_of.len() { eff_of[wi].clone() } else { vec![] };
    let diagnosis = json!({"effects": effects, "gap_after": winner.gap_after, "shrink_pct": shrink, "excess_shrink_pct": excess_shrink});
    Ok(RunupDiagnosis {
        system: system.display().to_string(),
        measured: data.source.display().to_string(),
        data: "runup".into(),
        free_spin: data.free_spin,
        gap_before,
        where_,
        where_text,
        diagnosis,
        ranking,
        residuals: n_rows,
        nominal_chi2: chi_nom,
        no_effect_threshold: threshold,
        method,
        notes,
        evaluations,
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}

/// Text report of a run-up diagnosis.
pub fn format_runup_diagnosis(d: &RunupDiagnosis) -> String {
    let mut s = String::new();
    let g = &d.gap_before;
    let _ = writeln!(s, "system {} against the run-up {}{}: order tracks {:.2} % RMS off, peak amplitude up to {:.1} %, resonance rpm up to {:.2} %{}", d.system, d.measured, if d.free_spin { " (free spin)" } else { "" }, g.track_rms_pct, g.peak_amplitude_max_pct, g.resonance_rpm_max_pct, g.speed_deficit_rms_rpm.map_or(String::new(), |v| format!(", speed deficit {v:.2} rpm RMS off")));
    for w in &d.where_text {
        let _ = writeln!(s, "  {w}");
    }
    let _ = writeln!(s, "  nominal chi-square {:.1} over {} residuals (no-effect threshold {:.1})", d.nominal_chi2, d.residuals, d.no_effect_threshold);
    let eff = d.diagnosis["effects"].as_array().cloned().unwrap_or_default();
    if eff.is_empty() {
        let _ = writeln!(s, "diagnosis: no unmodelled effect found");
    }
    for e in &eff {
        let _ = writeln!(s, "diagnosis: {} at {}: {}", e["name"].as_str().unwrap_or(""), e["location"], e["parameters"]);
    }
    let _ = writeln!(s, "  normalized residual {:.2} -> {:.2} (shrink {:.1} %; of the gap beyond the noise {:.1} %)", g.normalized_rms, d.diagnosis["gap_after"]["normalized_rms"].as_f64().unwrap_or(f64::NAN), d.diagnosis["shrink_pct"].as_f64().unwrap_or(f64::NAN), d.diagnosis["excess_shrink_pct"].as_f64().unwrap_or(f64::NAN));
    let _ = writeln!(s, "ranking (score, chi-square, track RMS after):");
    for r in d.ranking.iter().take(8) {
        let name = if r.effects.is_empty() { "(nominal)".to_string() } else { r.effects.join(" + ") };
        let _ = writeln!(s, "  {:>10.2}  {:>10.1}  {:>7.2} %  {name}", r.score, r.chi2, r.gap_after.track_rms_pct);
    }
    for n in &d.notes {
        let _ = writeln!(s, "note: {n}");
    }
    let _ = writeln!(s, "{} model runs, {:.1} s", d.evaluations, d.elapsed_s);
    s
}

/// `rotorcms diagnose SYSTEM.toml --measured RUNUP_DATA`.
pub fn diagnose_runup_command(system: &Path, measured: &Path, effects: Option<&str>, noise_pct: Option<f64>, calibration_pct: Option<f64>, json_out: Option<&Path>, cache_dir: &Path) -> anyhow::Result<RunupDiagnosis> {
    let mut opts = RunupDiagnoseOptions { verbose: std::env::var_os("ROTORCMS_VERBOSE").is_some(), ..Default::default() };
    if let Some(e) = effects {
        opts.effects = RunupEffect::parse_list(e)?;
    }
    if let Some(n) = noise_pct {
        if !(n.is_finite() && n > 0.0) {
            return Err(InputError::Entity(format!("--noise-pct {n}: must be > 0")).into());
        }
        opts.track_noise_pct = n;
    }
    if let Some(c) = calibration_pct {
        if !(c.is_finite() && c >= 0.0) {
            return Err(InputError::Entity(format!("--calibration-pct {c}: must be >= 0")).into());
        }
        opts.calibration_pct = c;
    }
    let text = std::fs::read_to_string(system).map_err(|e| InputError::in_file(system, format!("cannot read: {e}")))?;
    let base: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(system, e.message().trim().to_string()))?;
    let reference = base.get("operating").and_then(|o| o.get("reference")).and_then(|v| v.as_str()).ok_or_else(|| InputError::in_file(system, "[operating] reference: the reference rotor names the speed and angle channels"))?.to_string();
    let sensors: Vec<String> = base.get("sensor").and_then(|v| v.as_array()).map(|a| a.iter().filter_map(|s| s.get("name").and_then(|n| n.as_str()).map(str::to_string)).collect()).unwrap_or_default();
    let data = read_runup_data(measured, &reference, &sensors)?;
    let d = diagnose_runup(system, &data, cache_dir, &opts)?;
    if let Some(j) = json_out {
        crate::atomic_write::write_atomic(j, serde_json::to_string_pretty(&d)?.as_bytes())?;
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_orders_keep_clear_of_every_rotor_line() {
        // The default machine: shaft 1, sleeve 0.7, motor 3 per reference revolution.
        let q = [1.0, 0.7, 3.0];
        let off = off_orders(&q);
        assert!(!off.is_empty() && off.len() <= 8, "{off:?}");
        for o in &off {
            for (a, b) in [(1.0, 0.0), (0.7, 0.0), (0.3, 0.0), (1.4, 0.0), (1.7, 0.0), (2.0, 0.0), (2.3, 0.0), (3.0, 0.0)] {
                assert!((o - a - b).abs() >= 0.149, "{o} too close to the line {a}");
            }
        }
        // A single rotor: the lines are 1 and 2 only.
        let one = off_orders(&[1.0]);
        assert!(one.iter().all(|o| (o - 1.0f64).abs() >= 0.149 && (o - 2.0f64).abs() >= 0.149));
    }

    #[test]
    fn noise_floor_of_complex_gaussian_phasors() {
        // Components of 1 sigma = 2e-6: the Rayleigh median over sqrt(2 ln 2) gives it back.
        let mut rng = crate::diagnosis::bench::Rng::new(9);
        let t: Vec<Vec<C64>> = (0..4).map(|_| (0..500).map(|_| C64::new(2e-6 * rng.normal(), 2e-6 * rng.normal())).collect()).collect();
        let s = noise_floor(&t);
        assert!((s / 2e-6 - 1.0).abs() < 0.05, "floor {s:e}");
        assert_eq!(noise_floor(&[]), 0.0);
    }

    #[test]
    fn regrid_interpolates_in_rpm_either_direction() {
        let from = [1000.0, 2000.0, 3000.0];
        let t: Tracks = vec![vec![vec![C64::new(1.0, 0.0), C64::new(3.0, 2.0), C64::new(5.0, 0.0)]]];
        let g = regrid(&from, &t, &[1500.0, 2500.0, 500.0, 4000.0]);
        assert!((g[0][0][0] - C64::new(2.0, 1.0)).norm() < 1e-12);
        assert!((g[0][0][1] - C64::new(4.0, 1.0)).norm() < 1e-12);
        assert!((g[0][0][2] - C64::new(1.0, 0.0)).norm() < 1e-12, "nearest below");
        assert!((g[0][0][3] - C64::new(5.0, 0.0)).norm() < 1e-12, "nearest above");
        // A run-down grid (falling rpm) gives the same values.
        let rev: Tracks = vec![vec![t[0][0].iter().rev().cloned().collect()]];
        let h = regrid(&[3000.0, 2000.0, 1000.0], &rev, &[1500.0, 2500.0]);
        assert!((h[0][0][0] - g[0][0][0]).norm() < 1e-12 && (h[0][0][1] - g[0][0][1]).norm() < 1e-12);
    }
}
