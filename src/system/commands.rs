//! CLI commands on a system file: `modes`, `campbell`, `frf`.

use super::linear::{self, Campbell, FrfKind, LinearSystem, ModalBasis, RestMode};
use super::model::SystemModel;
use crate::error::InputError;
use std::path::{Path, PathBuf};

/// Options shared by the system commands.
#[derive(Debug, Clone, Default)]
pub struct SystemOptions {
    /// Superelement cache.
    pub cache_dir: PathBuf,
    /// Variant override.
    pub variant: Option<String>,
    /// Connectors to leave out (e.g. the hand).
    pub without: Vec<String>,
    /// Stress stiffening override.
    pub stress_stiffening: Option<bool>,
    /// Number of system modes (override of `[analysis] modes`).
    pub modes: Option<usize>,
    /// Edits of the system file before it is loaded (`--set PATH=VALUE`, the parameter paths
    /// of studies: `connector.chuck_clamp.preload=2500`, `imbalance.crown.mass=0.01`).
    pub set: Vec<String>,
}

/// The system file's text with the `--set PATH=VALUE` edits applied (the file's own text when
/// there are none). Errors name the edit and the file.
pub fn edited_text(path: &Path, set: &[String]) -> anyhow::Result<String> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::in_file(path, format!("cannot read: {e}")))?;
    if set.is_empty() {
        return Ok(text);
    }
    let mut tree: toml::Table = toml::from_str(&text).map_err(|e| InputError::in_file(path, e.message().to_string()))?;
    for s in set {
        let bad = |m: String| anyhow::Error::from(InputError::Entity(format!("--set '{s}' on {}: {m}", path.display())));
        let (p, v) = s.split_once('=').ok_or_else(|| bad("expected PATH=VALUE".into()))?;
        let fp = crate::study::apply::parse_path(p.trim()).map_err(bad)?;
        if fp.is_mesh {
            return Err(bad("mesh parameters need a study (the part is re-reduced)".into()));
        }
        let vt = v.trim();
        let num = |t: &str| t.trim().parse::<f64>().ok().filter(|x| x.is_finite());
        let value = if let Some(inner) = vt.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
            let xs: Option<Vec<f64>> = inner.split(',').map(num).collect();
            crate::study::spec::ParamValue::Array(xs.ok_or_else(|| bad(format!("'{vt}' is not an array of finite numbers")))?)
        } else {
            crate::study::spec::ParamValue::Num(num(vt).ok_or_else(|| bad(format!("'{vt}' is not a finite number")))?)
        };
        crate::study::apply::apply(&mut tree, &fp, &value, false).map_err(bad)?;
    }
    Ok(toml::to_string(&tree)?)
}

/// A loaded, assembled and modally solved system.
pub struct Solved {
    /// The model.
    pub model: SystemModel,
    /// Its matrices.
    pub sys: LinearSystem,
    /// Modes at rest and projections.
    pub basis: ModalBasis,
    /// Seconds: load+reduce, assembly, modes.
    pub timing_s: [f64; 3],
}

/// Load, assemble and solve the modes at rest.
pub fn solve(path: &Path, opts: &SystemOptions, progress: &dyn Fn(&str)) -> anyhow::Result<Solved> {
    let t0 = std::time::Instant::now();
    let model = if opts.set.is_empty() {
        SystemModel::load(path, &opts.cache_dir, opts.variant.as_deref(), progress)?
    } else {
        SystemModel::from_str(&edited_text(path, &opts.set)?, path, &opts.cache_dir, opts.variant.as_deref(), progress)?
    };
    let t1 = t0.elapsed().as_secs_f64();
    let (sys, basis, [ta, tm]) = solve_loaded(&model, opts, progress)?;
    Ok(Solved { model, sys, basis, timing_s: [t1, ta, tm] })
}

/// Assemble and solve the modes at rest of an already loaded model (variants and disabled
/// connectors cost no reload). Returns the seconds for assembly and modes.
pub fn solve_loaded(model: &SystemModel, opts: &SystemOptions, progress: &dyn Fn(&str)) -> anyhow::Result<(LinearSystem, ModalBasis, [f64; 2])> {
    solve_loaded_cached(model, opts, None, progress)
}

/// [`solve_loaded`], assembling through `cache` when given (models that share their parts,
/// e.g. the evaluations of a system update: see [`linear::AssemblyCache`]).
pub fn solve_loaded_cached(model: &SystemModel, opts: &SystemOptions, cache: Option<&linear::AssemblyCache>, progress: &dyn Fn(&str)) -> anyhow::Result<(LinearSystem, ModalBasis, [f64; 2])> {
    let t0 = std::time::Instant::now();
    progress("assembling the system");
    let ss = opts.stress_stiffening.unwrap_or(model.spec.analysis.stress_stiffening);
    let sys = match cache {
        Some(c) => linear::assemble_cached(model, ss, &opts.without, c),
        None => linear::assemble(model, ss, &opts.without),
    }
    .map_err(|e| InputError::in_file(&model.file, e.to_string()))?;
    let t1 = t0.elapsed().as_secs_f64();
    progress("modes at rest");
    let n_modes = opts.modes.unwrap_or(model.spec.analysis.modes);
    let basis = linear::modal_basis(&sys, n_modes, model.spec.analysis.full_limit)?;
    Ok((sys, basis, [t1, t0.elapsed().as_secs_f64() - t1]))
}

/// Parse FROM:TO:N (rpm).
pub fn parse_speeds(s: &str) -> anyhow::Result<Vec<f64>> {
    let bad = || InputError::Entity(format!("--speeds '{s}': expected FROM:TO:N (rpm, N >= 2), e.g. 0:6000:100"));
    let p: Vec<&str> = s.split(':').collect();
    if p.len() != 3 {
        return Err(bad().into());
    }
    let a: f64 = p[0].trim().parse().map_err(|_| bad())?;
    let b: f64 = p[1].trim().parse().map_err(|_| bad())?;
    let n: usize = p[2].trim().parse().map_err(|_| bad())?;
    if !(a.is_finite() && b.is_finite() && a >= 0.0 && b > a && n >= 2) {
        return Err(bad().into());
    }
    Ok((0..n).map(|i| a + (b - a) * i as f64 / (n - 1) as f64).collect())
}

/// Text table of the modes at rest.
pub fn format_modes(modes: &[RestMode]) -> String {
    let mut s = String::from("  mode  frequency [Hz]  damping [%]  type        what moves against what\n");
    for m in modes {
        s += &format!("  {:>4}  {:>14.2}  {:>11.2}  {:<10}  {}\n", m.index, m.frequency_hz, 100.0 * m.damping_ratio, m.kind, m.description);
    }
    s
}

/// `rotorcms modes SYSTEM.toml`.
pub fn modes_command(path: &Path, opts: &SystemOptions, json: Option<&Path>, png: Option<&Path>) -> anyhow::Result<(Solved, Vec<RestMode>)> {
    let pb = crate::cli::stage_spinner();
    let solved = solve(path, opts, &|s| pb.set_message(s.to_string()))?;
    pb.finish_and_clear();
    let modes = linear::rest_modes(&solved.model, &solved.sys, &solved.basis)?;
    println!("{}: {} DOFs, {} parts, {} rigid bodies, {} connectors", solved.model.name, solved.model.ndof, solved.model.parts.len(), solved.model.rigid.len(), solved.sys_connectors());
    let fmax = solved.model.spec.analysis.f_max_hz;
    let shown: Vec<RestMode> = modes.iter().filter(|m| m.frequency_hz <= fmax).cloned().collect();
    print!("{}", format_modes(&shown));
    if let Some(j) = json {
        let v = serde_json::json!({
            "model": solved.model.name, "dofs": solved.model.ndof, "modes": modes,
            "units": {"frequency_hz": "Hz", "damping_ratio": "1", "energy shares": "1"},
            "timing_s": {"load_and_reduce": solved.timing_s[0], "assembly": solved.timing_s[1], "modes": solved.timing_s[2]},
        });
        crate::atomic_write::write_atomic(j, serde_json::to_string_pretty(&v)?.as_bytes())?;
    }
    if let Some(dir) = png {
        std::fs::create_dir_all(dir)?;
        for m in shown.iter().filter(|m| m.kind != "rigid").take(6) {
            let p = dir.join(format!("system_mode_{:02}.png", m.index));
            super::pictures::plot_system_mode(&solved.model, &solved.basis, m, &p)?;
            println!("wrote {}", p.display());
        }
    }
    Ok((solved, modes))
}

impl Solved {
    fn sys_connectors(&self) -> usize {
        self.model.connectors.iter().filter(|c| !self.sys.disabled.contains(&c.name)).count()
    }
}

/// `rotorcms campbell SYSTEM.toml --speeds FROM:TO:N`.
pub fn campbell_command(path: &Path, opts: &SystemOptions, speeds: &str, reference: Option<&str>, json: Option<&Path>, png: Option<&Path>) -> anyhow::Result<Campbell> {
    let speeds = parse_speeds(speeds)?;
    let pb = crate::cli::stage_spinner();
    let solved = solve(path, opts, &|s| pb.set_message(s.to_string()))?;
    pb.set_message(format!("complex modes at {} speeds", speeds.len()));
    let t0 = std::time::Instant::now();
    let c = linear::campbell(&solved.model, &solved.basis, &speeds, reference, solved.model.spec.analysis.f_max_hz)
        .map_err(|e| InputError::in_file(path, e.to_string()))?;
    let secs = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    print_campbell(&c);
    println!("({} speeds in {secs:.2} s on {} system modes)", speeds.len(), solved.basis.phi.ncols());
    if let Some(j) = json {
        write_campbell_json(j, &c)?;
    }
    if let Some(p) = png {
        plot_campbell(&c, &solved.model.name, solved.model.spec.analysis.f_max_hz, p)?;
        println!("wrote {}", p.display());
    }
    Ok(c)
}

/// Print the critical speeds.
pub fn print_campbell(c: &Campbell) {
    println!("critical speeds (reference: {}, operating range {:.0}..{:.0} rpm):", c.reference, c.speed_range_rpm[0], c.speed_range_rpm[1]);
    let fw: Vec<_> = c.critical_speeds.iter().filter(|k| k.whirl == linear::Whirl::Forward).collect();
    if fw.is_empty() {
        println!("  no forward-whirl crossing in the speed grid");
    }
    for k in fw {
        let w = format!("{:?}", k.whirl).to_lowercase();
        println!(
            "  {:<14} {:>9.0} rpm  {:>8.2} Hz  branch {:>2}  {:<8} {}",
            k.order,
            k.rpm,
            k.frequency_hz,
            k.mode,
            w,
            if k.in_speed_range { "in range" } else { "" }
        );
    }
    let others = c.critical_speeds.iter().filter(|k| k.whirl != linear::Whirl::Forward).count();
    if others > 0 {
        println!("  (+{others} crossings of backward-whirl or axial/torsional branches, listed in the JSON)");
    }
}

/// The Campbell JSON (contract: speeds_rpm, modes[].frequencies_hz/whirl/damping_ratio,
/// critical_speeds[].order/rpm/mode).
pub fn write_campbell_json(path: &Path, c: &Campbell) -> anyhow::Result<()> {
    let nan_null = |v: &Vec<f64>| v.iter().map(|x| if x.is_finite() { serde_json::json!(x) } else { serde_json::Value::Null }).collect::<Vec<_>>();
    let modes: Vec<_> = c
        .modes
        .iter()
        .map(|m| serde_json::json!({"frequencies_hz": nan_null(&m.frequencies_hz), "whirl": m.whirl, "damping_ratio": nan_null(&m.damping_ratio), "tracking_mac": m.tracking_mac}))
        .collect();
    let v = serde_json::json!({
        "reference": c.reference,
        "speeds_rpm": c.speeds_rpm,
        "modes": modes,
        "critical_speeds": c.critical_speeds,
        "orders": c.orders.iter().map(|(l, h)| serde_json::json!({"order": l, "hz_per_rpm": h})).collect::<Vec<_>>(),
        "speed_range_rpm": c.speed_range_rpm,
        "units": {"speeds_rpm": "rpm", "frequencies_hz": "Hz", "damping_ratio": "1"},
    });
    crate::atomic_write::write_atomic(path, serde_json::to_string_pretty(&v)?.as_bytes())?;
    Ok(())
}

/// Draw a Campbell diagram.
pub fn plot_campbell(c: &Campbell, model: &str, f_max: f64, path: &Path) -> anyhow::Result<()> {
    use crate::plot::campbell::{CampbellBranch, CampbellData, CriticalMark, OrderLine, plot_campbell};
    let data = CampbellData {
        title: format!("Campbell diagram: {model}"),
        speeds_rpm: c.speeds_rpm.clone(),
        branches: c
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| CampbellBranch { label: format!("branch {i}"), frequencies_hz: m.frequencies_hz.clone(), whirl: m.whirl.clone(), damping_ratio: m.damping_ratio.clone() })
            .collect(),
        orders: c.orders.iter().map(|(l, h)| OrderLine { label: l.clone(), hz_per_rpm: *h }).collect(),
        critical: c
            .critical_speeds
            .iter()
            .filter(|k| k.whirl == linear::Whirl::Forward && k.in_speed_range)
            .map(|k| CriticalMark { order: k.order.clone(), rpm: k.rpm, frequency_hz: k.frequency_hz, mode: k.mode })
            .collect(),
        speed_range_rpm: Some((c.speed_range_rpm[0], c.speed_range_rpm[1])),
        reference: format!("speed of {}", c.reference),
        f_max_hz: Some(f_max),
    };
    plot_campbell(&data, path)
}

/// `rotorcms frf SYSTEM.toml --in SENSOR --out SENSOR`.
#[allow(clippy::too_many_arguments)]
pub fn frf_command(
    path: &Path,
    opts: &SystemOptions,
    input: &str,
    output: &str,
    kind: &str,
    fmax: Option<f64>,
    points: usize,
    rpm: f64,
    compare_without: &[String],
    json: Option<&Path>,
    png: Option<&Path>,
) -> anyhow::Result<()> {
    let kind = match kind {
        "receptance" => FrfKind::Receptance,
        "mobility" => FrfKind::Mobility,
        "accelerance" => FrfKind::Accelerance,
        o => return Err(InputError::Entity(format!("--kind '{o}': use receptance, mobility or accelerance")).into()),
    };
    if points < 2 {
        return Err(InputError::Entity("--points must be >= 2".into()).into());
    }
    if !(rpm.is_finite() && rpm >= 0.0) {
        return Err(InputError::Entity(format!("--rpm {rpm} must be >= 0")).into());
    }
    let pb = crate::cli::stage_spinner();
    let solved = solve(path, opts, &|s| pb.set_message(s.to_string()))?;
    let f_hi = fmax.unwrap_or(solved.model.spec.analysis.f_max_hz);
    if !(f_hi.is_finite() && f_hi > 0.0) {
        return Err(InputError::Entity(format!("--fmax {f_hi} must be > 0 Hz")).into());
    }
    let freqs: Vec<f64> = (0..points).map(|i| f_hi * (i as f64 + 0.5) / points as f64).collect();
    let omega = rpm * std::f64::consts::TAU / 60.0 / solved.model.rotor_speed(solved.model.reference, 1.0).max(1e-300);
    let h = linear::frf(&solved.model, &solved.basis, input, output, &freqs, omega, kind).map_err(|e| InputError::in_file(path, e.to_string()))?;
    let mut curves = vec![(format!("{} (as modelled)", solved.model.name), h)];
    for w in compare_without {
        pb.set_message(format!("without {w}"));
        let mut o = opts.clone();
        o.without.push(w.clone());
        let (_, b2, _) = solve_loaded(&solved.model, &o, &|_| {})?;
        let h2 = linear::frf(&solved.model, &b2, input, output, &freqs, omega, kind)?;
        curves.push((format!("without {w}"), h2));
    }
    pb.finish_and_clear();
    for (label, h) in &curves {
        let (i, peak) = h.iter().enumerate().filter(|(_, z)| z.norm().is_finite()).max_by(|a, b| a.1.norm().total_cmp(&b.1.norm())).map(|(i, z)| (i, z.norm())).unwrap_or((0, f64::NAN));
        println!("{label}: peak |H| = {peak:.3e} {} at {:.2} Hz", kind.unit(), freqs[i]);
    }
    if let Some(j) = json {
        let v = serde_json::json!({
            "input": input, "output": output, "kind": kind, "unit": kind.unit(), "rpm": rpm,
            "frequencies_hz": freqs,
            "curves": curves.iter().map(|(l, h)| serde_json::json!({"label": l, "re": h.iter().map(|z| z.re).collect::<Vec<_>>(), "im": h.iter().map(|z| z.im).collect::<Vec<_>>()})).collect::<Vec<_>>(),
        });
        crate::atomic_write::write_atomic(j, serde_json::to_string_pretty(&v)?.as_bytes())?;
    }
    if let Some(p) = png {
        let hs: Vec<Vec<num_complex::Complex64>> = curves.iter().map(|(_, h)| h.iter().map(|z| num_complex::Complex64::new(z.re, z.im)).collect()).collect();
        let fc: Vec<crate::plot::signal_plots::FrfCurve> = curves.iter().zip(&hs).map(|((l, _), h)| crate::plot::signal_plots::FrfCurve { label: l, freq: &freqs, h }).collect();
        crate::plot::signal_plots::plot_frf(&fc, freqs[0], f_hi, kind.unit(), &format!("FRF {output} / {input} ({:?}, {rpm:.0} rpm)", kind).to_lowercase(), p)?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
