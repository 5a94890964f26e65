//! The main job of `cargo run --release` without arguments: the default study on the embedded
//! default model (parts in `substructures/`, reduction recipes in `reductions/`, both compiled
//! in). Stages: free-free modal analysis of every part (full mesh, Sturm-checked), Craig-Bampton
//! reduction through the superelement cache (`reductions/cache/`), and the check of reduced
//! against full frequencies for every mode below a quarter of the cutoff. Writes wireframe PNGs
//! of the core bit's first modes, a VTU with its mode shapes and `plots/summary.json`.

use crate::modal::{ModalRequest, format_table, run_modal};
use crate::reduction::cache::{CacheOutcome, cached_reduce};
use crate::reduction::craig_bampton::{ModeSelection, ReductionSettings};
use crate::reduction::recipe::{default_recipes, parse_recipe, resolve};
use std::path::Path;

/// Run the default study, writing into `plots/` and caching into `reductions/cache/`.
pub fn run() -> anyhow::Result<()> {
    let out = Path::new("plots");
    std::fs::create_dir_all(out)?;
    let cache = Path::new("reductions/cache");
    let mut summary = serde_json::Map::new();
    let parts = crate::mesh::generators::default_parts();
    let recipes = default_recipes();
    println!("rotorcms default study: {} default parts of the coring tool (representative data, SI units)", parts.len());
    let mut table = Vec::new();
    for (file, text) in parts {
        let def = crate::mesh::generators::parse_part_toml(text, Path::new(file))?;
        let mesh = crate::mesh::generators::generate(&def)?;
        let stem = file.trim_end_matches(".toml");
        let recipe = recipes.iter().find(|(f, _)| *f == file).map(|(f, t)| parse_recipe(t, Path::new(f))).transpose()?;
        let fcut = recipe.as_ref().and_then(|r| r.reduction.fcut_hz);
        let pb = crate::cli::stage_spinner();
        let request = match fcut {
            // All full-model modes up to a quarter of the cutoff, for the reduction check.
            Some(f) => ModalRequest { modes: Some(10), fmax_hz: Some(0.25 * f) },
            None => ModalRequest { modes: Some(10), fmax_hz: None },
        };
        let (report, shapes) = run_modal(&mesh, &[], &request, &|s| pb.set_message(format!("{stem}: {s}")))?;
        pb.finish_and_clear();
        println!("\n== {stem} ({}) ==", def.name);
        print!("{}", format_table(&report));
        if stem == "core_bit" {
            for (m, u) in report.modes.iter().zip(&shapes.shapes).take(4) {
                let p = out.join(format!("{stem}_mode_{:02}.png", m.index));
                let title = format!(
                    "core bit, free-free mode {}: {:.1} Hz ({})",
                    m.index,
                    m.frequency_hz,
                    shapes.types[m.index - 1].label()
                );
                crate::plot::mode_shape::plot_mode_shape(&mesh, u, &title, &p, 0.08)?;
                println!("wrote {}", p.display());
            }
            let vtu = out.join(format!("{stem}_modes.vtu"));
            crate::modal::write_modes_vtu(&mesh, &report, &shapes, &vtu)?;
            println!("wrote {}", vtu.display());
        }
        let mut entry = serde_json::json!({ "modal": report });
        if let Some(r) = recipe {
            let itfs = r.interface.iter().map(|s| resolve(&mesh, s)).collect::<Result<Vec<_>, _>>()?;
            let settings = ReductionSettings {
                modes: match (r.reduction.modes, r.reduction.fcut_hz) {
                    (Some(n), _) => ModeSelection::Count(n),
                    (None, Some(f)) => ModeSelection::Cutoff(f),
                    (None, None) => ModeSelection::Count(20),
                },
                clamp_nodes: Vec::new(),
                frame_interface: r.reduction.frame.clone(),
                spin_axis: r.reduction.spin(),
            };
            let pb = crate::cli::stage_spinner();
            let t0 = std::time::Instant::now();
            let (se, outcome, path) = cached_reduce(
                cache,
                stem,
                &mesh,
                &itfs,
                &settings,
                &|w| eprintln!("warning: {w}"),
                &|s| pb.set_message(format!("{stem}: reduce: {s}")),
            )?;
            pb.finish_and_clear();
            let secs = t0.elapsed().as_secs_f64();
            // Reduced free-free frequencies against the full mesh (couplings change nothing
            // free-free: they are a change of variables), for modes below fcut / 4.
            let red = se.frequencies_hz(&[])?;
            let quarter = 0.25 * se.fcut_hz;
            let pairs: Vec<(f64, f64)> = report
                .modes
                .iter()
                .filter(|m| m.frequency_hz <= quarter)
                .zip(red.iter().skip(report.rigid_body_modes))
                .map(|(m, &r)| (m.frequency_hz, r))
                .collect();
            let worst = pairs.iter().map(|(f, r)| (r - f).abs() / f).fold(0.0f64, f64::max);
            let cache_word = match outcome {
                CacheOutcome::Hit => "cache hit",
                CacheOutcome::Built => "reduced",
                CacheOutcome::Rebuilt => "rebuilt",
            };
            println!(
                "superelement: {} boundary DOF + {} fixed-interface modes (fcut {:.0} Hz), {cache_word} in {secs:.2} s -> {}",
                se.n_boundary,
                se.n_modal,
                se.fcut_hz,
                path.display()
            );
            println!(
                "  reduced vs full: {} mode(s) below fcut/4 = {:.0} Hz, worst error {:.2e}",
                pairs.len(),
                quarter,
                worst
            );
            table.push((stem.to_string(), se.n_boundary, se.n_modal, se.fcut_hz, pairs.len(), worst, cache_word, secs));
            entry["reduction"] = serde_json::json!({
                "boundary_dofs": se.n_boundary, "modal_dofs": se.n_modal, "fcut_hz": se.fcut_hz,
                "mass_kg": se.mass_full.mass, "cache": cache_word, "file": path.display().to_string(),
                "check_below_quarter_cutoff": pairs.iter().map(|(f, r)| serde_json::json!({"full_hz": f, "reduced_hz": r})).collect::<Vec<_>>(),
                "worst_rel_error": worst, "time_s": secs,
            });
        }
        summary.insert(stem.to_string(), entry);
    }
    println!("\n== superelements ==");
    println!("  part          boundary  modes  fcut [Hz]  checked  worst error  cache        time [s]");
    for (n, b, m, f, c, w, o, s) in &table {
        println!("  {n:<12}  {b:>8}  {m:>5}  {f:>9.0}  {c:>7}  {w:>11.2e}  {o:<11}  {s:>8.2}");
    }
    let p = out.join("summary.json");
    crate::atomic_write::write_atomic(&p, serde_json::to_string_pretty(&summary)?.as_bytes())?;
    println!("\nwrote {} (plots and mode shapes in plots/, superelements in reductions/cache/)", p.display());
    Ok(())
}
