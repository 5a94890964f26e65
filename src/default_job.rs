//! The main job of `cargo run --release` without arguments: the default study on the embedded
//! default model, the representative coring tool of `substructures/coring_tool.toml`.
//! Stages: Craig-Bampton reduction of every part through the superelement cache
//! (`reductions/cache/`), the assembled system's modes at rest (hand-held) with types and
//! energy shares, a Campbell diagram over the speed range with critical speeds, FRFs at the core
//! bit tip with and without the hand, and the stand variant's modes with their MAC against the
//! hand-held ones. Writes PNGs and `summary.json` into `plots/`.

use crate::system::commands::{SystemOptions, format_modes, print_campbell, solve, write_campbell_json};
use crate::system::linear::{self, FrfKind};
use std::path::{Path, PathBuf};

/// The default system file: in the working directory's `substructures/` when run from the
/// repository, else the copy in the crate's source tree.
pub fn default_system_file() -> PathBuf {
    let local = Path::new("substructures/coring_tool.toml");
    if local.exists() {
        return local.to_path_buf();
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("substructures/coring_tool.toml")
}

fn stage(pb: &indicatif::ProgressBar, n: usize, total: usize, s: &str) {
    pb.set_message(format!("[{n}/{total}] {s}"));
}

/// Run the default study, writing into `plots/` and caching into `reductions/cache/`.
pub fn run() -> anyhow::Result<()> {
    let t_all = std::time::Instant::now();
    let out = Path::new("plots");
    std::fs::create_dir_all(out)?;
    let file = default_system_file();
    let cache = file.parent().and_then(Path::parent).map(|p| p.join("reductions/cache")).unwrap_or_else(|| PathBuf::from("reductions/cache"));
    println!("rotorcms default study: {} (representative data, SI units)", file.display());
    let opts = SystemOptions { cache_dir: cache.clone(), ..Default::default() };
    let pb = crate::cli::stage_spinner();
    const N: usize = 6;
    stage(&pb, 1, N, "reducing parts (superelement cache) and assembling");
    let mut solved = solve(&file, &opts, &|s| stage(&pb, 1, N, s))?;
    let model = &solved.model;
    pb.suspend(|| {
        println!("\n== superelements ({}) ==", cache.display());
        println!("  part          boundary  modes  fcut [Hz]  mass [kg]  cache    time [s]");
        for p in &model.parts {
            println!(
                "  {:<12}  {:>8}  {:>5}  {:>9.0}  {:>9.3}  {:<7}  {:>8.2}",
                p.name, p.se.n_boundary, p.se.n_modal, p.se.fcut_hz, p.se.mass_full.mass, p.cache, p.time_s
            );
        }
    });
    stage(&pb, 2, N, "modes at rest");
    let modes = linear::rest_modes(model, &solved.sys, &solved.basis)?;
    let fmax = model.spec.analysis.f_max_hz;
    let shown: Vec<_> = modes.iter().filter(|m| m.frequency_hz <= fmax).cloned().collect();
    pb.suspend(|| {
        println!("\n== modes at rest, hand-held ({} DOFs, {} system modes) ==", model.ndof, solved.basis.phi.ncols());
        print!("{}", format_modes(&shown));
    });
    // The first lateral pair in which the drive shaft carries the largest strain share.
    let shaft_pair: Vec<&linear::RestMode> = shown
        .iter()
        .filter(|m| m.kind == "lateral" && m.strain_energy.first().map(|s| s.0 == "shaft").unwrap_or(false))
        .take(2)
        .collect();
    let shaft_pair_hz: Vec<f64> = shaft_pair.iter().map(|m| m.frequency_hz).collect();
    let mut pictures = Vec::new();
    for m in shown.iter().filter(|m| m.kind == "lateral" && m.frequency_hz > 15.0).take(4) {
        let p = out.join(format!("system_mode_{:02}.png", m.index));
        crate::system::pictures::plot_system_mode(model, &solved.basis, m, &p)?;
        pictures.push(p.display().to_string());
    }
    stage(&pb, 3, N, "Campbell diagram (100 speeds)");
    let [lo, hi] = model.spec.operating.speed_range_rpm;
    let _ = lo;
    let speeds: Vec<f64> = (0..100).map(|i| 1.1 * hi * i as f64 / 99.0).collect();
    let t_c = std::time::Instant::now();
    let camp = linear::campbell(model, &solved.basis, &speeds, None, fmax)?;
    let campbell_s = t_c.elapsed().as_secs_f64();
    let cpng = out.join("campbell.png");
    crate::system::commands::plot_campbell(&camp, &model.name, fmax, &cpng)?;
    write_campbell_json(&out.join("campbell.json"), &camp)?;
    pb.suspend(|| {
        println!("\n== Campbell diagram ({} speeds in {campbell_s:.2} s) ==", speeds.len());
        print_campbell(&camp);
    });
    stage(&pb, 4, N, "FRFs at the core bit tip, with and without the hand");
    let freqs: Vec<f64> = (0..1500).map(|i| fmax * (i as f64 + 0.5) / 1500.0).collect();
    let h_hand = linear::frf(model, &solved.basis, "tip_y", "tip_y", &freqs, 0.0, FrfKind::Accelerance)?;
    let no_hand = SystemOptions { without: vec!["hand_arm".into()], ..opts.clone() };
    let (_, basis_free, _) = crate::system::commands::solve_loaded(model, &no_hand, &|_| {})?;
    let h_free = linear::frf(model, &basis_free, "tip_y", "tip_y", &freqs, 0.0, FrfKind::Accelerance)?;
    let to_c = |h: &[faer::c64]| h.iter().map(|z| num_complex::Complex64::new(z.re, z.im)).collect::<Vec<_>>();
    let (c_hand, c_free) = (to_c(&h_hand), to_c(&h_free));
    let fpng = out.join("frf_tip_hand.png");
    crate::plot::signal_plots::plot_frf(
        &[
            crate::plot::signal_plots::FrfCurve { label: "hand-held (hand-arm spring-damper)", freq: &freqs, h: &c_hand },
            crate::plot::signal_plots::FrfCurve { label: "without the hand (free machine)", freq: &freqs, h: &c_free },
        ],
        freqs[0],
        fmax,
        FrfKind::Accelerance.unit(),
        "accelerance at the core bit tip (vertical, relative to the housing), at rest",
        &fpng,
    )?;
    // The same around the shaft-bending resonance, where the hand's damping shows.
    let fzoom = out.join("frf_tip_hand_zoom.png");
    if let Some(f1) = shaft_pair_hz.first() {
        crate::plot::signal_plots::plot_frf(
            &[
                crate::plot::signal_plots::FrfCurve { label: "hand-held (hand-arm spring-damper)", freq: &freqs, h: &c_hand },
                crate::plot::signal_plots::FrfCurve { label: "without the hand (free machine)", freq: &freqs, h: &c_free },
            ],
            0.8 * f1,
            1.2 * f1,
            FrfKind::Accelerance.unit(),
            "core bit tip accelerance around the drive shaft bending mode: the hand adds damping",
            &fzoom,
        )?;
    }
    // Damping of the shaft-bending pair with and without the hand.
    let zeta_of = |b: &linear::ModalBasis, f: f64| -> anyhow::Result<(f64, f64)> { Ok(linear::damped_mode_near(b, f)?.unwrap_or((f64::NAN, f64::NAN))) };
    let f1 = shaft_pair.first().map(|m| m.frequency_hz).unwrap_or(f64::NAN);
    let (fh, zh) = zeta_of(&solved.basis, f1)?;
    let (ff, zf) = zeta_of(&basis_free, f1)?;
    let peak = |h: &[faer::c64]| h.iter().zip(&freqs).filter(|(_, f)| **f > 15.0).map(|(z, f)| (z.norm(), *f)).fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
    let (ph, pfh) = peak(&h_hand);
    let (pf, pff) = peak(&h_free);
    pb.suspend(|| {
        println!("\n== FRF tip_y / tip_y (accelerance) ==");
        println!("  hand-held: peak {ph:.3e} m/(s^2 N) at {pfh:.1} Hz; shaft-bending mode {fh:.2} Hz, damping {:.2} %", 100.0 * zh);
        println!("  free:      peak {pf:.3e} m/(s^2 N) at {pff:.1} Hz; shaft-bending mode {ff:.2} Hz, damping {:.2} %", 100.0 * zf);
    });
    stage(&pb, 5, N, "stand variant and MAC against the hand-held modes");
    let hand_variant = solved.model.variant.clone();
    solved.model.variant = "stand".into();
    let (sys_stand, basis_stand, _) = crate::system::commands::solve_loaded(&solved.model, &opts, &|_| {})?;
    let modes_stand = linear::rest_modes(&solved.model, &sys_stand, &basis_stand)?;
    solved.model.variant = hand_variant;
    let model = &solved.model;
    let pick = |ms: &[linear::RestMode]| -> Vec<usize> { ms.iter().filter(|m| m.kind != "rigid" && m.frequency_hz > 15.0 && m.frequency_hz <= fmax).take(12).map(|m| m.index - 1).collect() };
    let (ih, is) = (pick(&modes), pick(&modes_stand));
    let mac: Vec<Vec<f64>> = ih
        .iter()
        .map(|&a| {
            is.iter()
                .map(|&b| {
                    let x: Vec<f64> = solved.basis.phi.col(a).iter().copied().collect();
                    let y: Vec<f64> = basis_stand.phi.col(b).iter().copied().collect();
                    crate::ema::correlation::mac_real(&x, &y)
                })
                .collect()
        })
        .collect();
    let lab = |ms: &[linear::RestMode], ix: &[usize]| -> Vec<String> { ix.iter().map(|&i| format!("{} ({:.0} Hz)", i + 1, ms[i].frequency_hz)).collect() };
    let mpng = out.join("mac_hand_vs_stand.png");
    if !mac.is_empty() && !mac[0].is_empty() {
        crate::plot::mac_matrix::plot_mac_matrix(&mac, &lab(&modes, &ih), &lab(&modes_stand, &is), "hand-held modes", "stand modes", "MAC of the system modes: hand-held vs on the stand", &mpng)?;
    }
    stage(&pb, 6, N, "linear run-up over the speed range (imbalance and tumble)");
    let run_dir = out.join("runup");
    let runup = crate::system::runup::run_runup(&solved, &crate::system::runup::RunupOptions::default(), &run_dir)?;
    pb.finish_and_clear();
    println!("\n== linear run-up ({}) ==", run_dir.display());
    print!("{}", crate::system::runup::format_summary(&runup));
    let summary = serde_json::json!({
        "model": model.name,
        "file": file.display().to_string(),
        "units": {"frequency_hz": "Hz", "rpm": "rpm", "damping_ratio": "1", "accelerance": "m/(s^2 N)", "time_s": "s"},
        "dofs": model.ndof,
        "parts": model.parts.iter().map(|p| serde_json::json!({"name": p.name, "boundary_dofs": p.se.n_boundary, "modal_dofs": p.se.n_modal, "fcut_hz": p.se.fcut_hz, "mass_kg": p.se.mass_full.mass, "cache": p.cache, "time_s": p.time_s})).collect::<Vec<_>>(),
        "modes_at_rest": shown,
        "shaft_bending_pair_hz": shaft_pair.iter().map(|m| m.frequency_hz).collect::<Vec<_>>(),
        "critical_speeds_forward": camp.critical_speeds.iter().filter(|k| k.whirl == linear::Whirl::Forward && k.in_speed_range).collect::<Vec<_>>(),
        "speed_range_rpm": model.spec.operating.speed_range_rpm,
        "frf_tip": {"hand": {"peak": ph, "at_hz": pfh, "shaft_mode_hz": fh, "damping_ratio": zh}, "no_hand": {"peak": pf, "at_hz": pff, "shaft_mode_hz": ff, "damping_ratio": zf}},
        "runup": runup,
        "stand_modes": modes_stand.iter().filter(|m| m.frequency_hz <= fmax).collect::<Vec<_>>(),
        "timing_s": {"load_and_reduce": solved.timing_s[0], "assembly": solved.timing_s[1], "modes": solved.timing_s[2], "campbell_100_speeds": campbell_s, "total": t_all.elapsed().as_secs_f64()},
        "pictures": {"campbell": cpng.display().to_string(), "frf": fpng.display().to_string(), "frf_zoom": fzoom.display().to_string(), "mac": mpng.display().to_string(), "mode_shapes": pictures},
    });
    let p = out.join("summary.json");
    crate::atomic_write::write_atomic(&p, serde_json::to_string_pretty(&summary)?.as_bytes())?;
    println!("\n== files ==");
    println!("  {}  Campbell diagram with critical speeds (and campbell.json)", cpng.display());
    println!("  {}  core bit tip FRF with and without the hand", fpng.display());
    println!("  {}  the same, zoomed on the drive shaft bending mode", fzoom.display());
    println!("  {}  MAC hand-held vs stand", mpng.display());
    for q in &pictures {
        println!("  {q}  mode shape");
    }
    println!("  {}/  run-up: orders.png, waterfall.png, orbit.png, rpm.png, runup.csv, runup.json", run_dir.display());
    println!("  {}  everything above as numbers", p.display());
    println!("default study done in {:.1} s", t_all.elapsed().as_secs_f64());
    Ok(())
}
