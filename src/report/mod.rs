//! Report pages (PNG) and their index.html for analyses and studies.
//!
//! `rotorcms report SYSTEM.toml [--study STUDY.toml] [--measured FILE] --out DIR` solves the
//! system once and writes, in order: a title block, the model summary (part, rigid-body and
//! connector tables), the modes at rest (table and mode-shape pictures), the Campbell diagram
//! with its critical speeds, an FRF, the linear run-up's order plot and waterfall, the
//! identified modes of measured FRFs (with `--measured`) and the study plots (with
//! `--study`). `DIR/index.html` shows every page in order, each with a caption naming what
//! it shows, the model and the date. The pages reuse the plot functions of the analyses.

use crate::plot::{FONT, render_png};
use crate::system::commands::{SystemOptions, solve};
use crate::system::linear::{self, FrfKind, Whirl};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// What to report.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// System file.
    pub system: PathBuf,
    /// Optional study file.
    pub study: Option<PathBuf>,
    /// Optional measured FRFs (UFF 58).
    pub measured: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Superelement cache.
    pub cache: PathBuf,
    /// Duration of the run-up ramp over the operating range (s).
    pub runup_s: f64,
}

/// One page: a PNG and its caption.
#[derive(Debug, Clone)]
pub struct Page {
    /// PNG, relative to the report folder.
    pub file: String,
    /// Section heading.
    pub heading: String,
    /// What the figure shows.
    pub caption: String,
}

/// Today's date and time (UTC) as "YYYY-MM-DD HH:MM UTC", from the system clock.
pub fn now_utc() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02} UTC", rem / 3600, (rem % 3600) / 60)
}

/// A text page: a title, then blocks of either wrapped paragraphs or tables (cells aligned
/// in columns sized by their longest entry).
enum Block {
    Para(String),
    Table(Vec<String>, Vec<Vec<String>>),
    Heading(String),
}

fn wrap(s: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for w in s.split_whitespace() {
        if !cur.is_empty() && cur.chars().count() + 1 + w.chars().count() > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur += w;
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

const W: u32 = 1400;
const CHAR_W: f64 = 7.6; // DejaVu Sans at 14 px, a generous mean advance

fn block_height(b: &Block) -> u32 {
    match b {
        Block::Para(s) => 22 * wrap(s, 165).len() as u32 + 8,
        Block::Table(_, rows) => 24 * (rows.len() as u32 + 1) + 14,
        Block::Heading(_) => 40,
    }
}

fn text_page(path: &Path, title: &str, blocks: &[Block]) -> anyhow::Result<()> {
    let h = 90 + blocks.iter().map(block_height).sum::<u32>() + 20;
    render_png(path, (W, h), |root| {
        let dark = RGBColor(30, 30, 30);
        root.draw(&Text::new(title.to_string(), (30, 26), (FONT, 30).into_font().color(&dark)))?;
        root.draw(&PathElement::new(vec![(30, 70), (W as i32 - 30, 70)], RGBColor(31, 119, 180).stroke_width(2)))?;
        let mut y = 90i32;
        for b in blocks {
            match b {
                Block::Heading(s) => {
                    root.draw(&Text::new(s.clone(), (30, y + 8), (FONT, 20).into_font().color(&RGBColor(31, 80, 140))))?;
                    y += 40;
                }
                Block::Para(s) => {
                    for l in wrap(s, 165) {
                        root.draw(&Text::new(l, (30, y), (FONT, 15).into_font().color(&dark)))?;
                        y += 22;
                    }
                    y += 8;
                }
                Block::Table(head, rows) => {
                    let ncol = head.len();
                    let widths: Vec<usize> = (0..ncol).map(|c| rows.iter().map(|r| r.get(c).map(|s| s.chars().count()).unwrap_or(0)).chain(std::iter::once(head[c].chars().count())).max().unwrap_or(4)).collect();
                    let total: f64 = widths.iter().map(|&w| w as f64 * CHAR_W + 18.0).sum();
                    let scale = if total > (W - 60) as f64 { (W - 60) as f64 / total } else { 1.0 };
                    let xs: Vec<i32> = widths.iter().scan(30.0, |x, &w| {
                        let at = *x;
                        *x += (w as f64 * CHAR_W + 18.0) * scale;
                        Some(at as i32)
                    }).collect();
                    root.draw(&Rectangle::new([(28, y - 3), (W as i32 - 28, y + 20)], RGBColor(226, 234, 244).filled()))?;
                    for (c, t) in head.iter().enumerate() {
                        root.draw(&Text::new(t.clone(), (xs[c], y), (FONT, 14).into_font().style(FontStyle::Bold).color(&dark)))?;
                    }
                    y += 24;
                    for (ri, r) in rows.iter().enumerate() {
                        if ri % 2 == 1 {
                            root.draw(&Rectangle::new([(28, y - 3), (W as i32 - 28, y + 20)], RGBColor(246, 246, 246).filled()))?;
                        }
                        for (c, t) in r.iter().enumerate().take(ncol) {
                            root.draw(&Text::new(t.clone(), (xs[c], y), (FONT, 14).into_font().color(&dark)))?;
                        }
                        y += 24;
                    }
                    y += 14;
                }
            }
        }
        Ok(())
    })
}

fn f(x: f64, d: usize) -> String {
    if x.is_finite() { format!("{x:.d$}") } else { "-".into() }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Write the index page.
fn write_index(out: &Path, model: &str, date: &str, pages: &[Page]) -> anyhow::Result<PathBuf> {
    let mut h = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>rotorcms report: {m}</title>\n<style>body{{font-family:sans-serif;margin:24px auto;max-width:1320px;color:#222}} figure{{margin:0 0 36px 0}} img{{max-width:100%;border:1px solid #ccc}} figcaption{{font-size:15px;margin-top:6px;line-height:1.4}} h2{{color:#1f508c;border-bottom:1px solid #ddd}}</style></head><body>\n<h1>rotorcms report: {m}</h1>\n<p>{d}. {n} pages.</p>\n",
        m = esc(model),
        d = esc(date),
        n = pages.len()
    );
    for (i, p) in pages.iter().enumerate() {
        h += &format!(
            "<h2>{}. {}</h2>\n<figure><img src=\"{}\" alt=\"{}\"><figcaption><b>Figure {}.</b> {} Model: {}. Date: {}.</figcaption></figure>\n",
            i + 1,
            esc(&p.heading),
            esc(&p.file),
            esc(&p.heading),
            i + 1,
            esc(&p.caption),
            esc(model),
            esc(date)
        );
    }
    h += "</body></html>\n";
    let p = out.join("index.html");
    crate::atomic_write::write_atomic(&p, h.as_bytes()).map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))?;
    Ok(p)
}

/// `rotorcms report`: solve, draw every page, write index.html; returns the pages.
pub fn report_command(o: &ReportOptions) -> anyhow::Result<Vec<Page>> {
    let t0 = std::time::Instant::now();
    // Inputs first: a bad study or measured file must fail before anything is written.
    let study = match &o.study {
        Some(s) => Some(crate::study::prepare(crate::study::Study::load(s)?)?),
        None => None,
    };
    if let Some(m) = &o.measured {
        if !m.is_file() {
            return Err(crate::error::InputError::in_file(m, "--measured: no such file").into());
        }
    }
    if !(o.runup_s.is_finite() && o.runup_s > 0.0) {
        return Err(crate::error::InputError::Entity(format!("--runup-duration {} s: must be > 0", o.runup_s)).into());
    }
    crate::study::check_cache_writable(&o.cache)?;
    let date = now_utc();
    let opts = SystemOptions { cache_dir: o.cache.clone(), ..Default::default() };
    let pb = crate::cli::stage_spinner();
    pb.set_message("loading and solving the system");
    let solved = solve(&o.system, &opts, &|s| pb.set_message(s.to_string()))?;
    std::fs::create_dir_all(&o.out).map_err(|e| crate::error::InputError::Entity(format!("--out {}: cannot create: {e}", o.out.display())))?;
    let model = &solved.model;
    let name = model.name.clone();
    let mut pages: Vec<Page> = Vec::new();
    let out = &o.out;
    let fmax = model.spec.analysis.f_max_hz;
    let [lo, hi] = model.spec.operating.speed_range_rpm;

    // 1. Title block.
    pb.set_message("title and model summary");
    let p = "01_title.png";
    let mut blocks = vec![
        Block::Para(format!("Model: {name}")),
        Block::Para(format!("System file: {}", o.system.display())),
        Block::Para(format!("Date: {date}. rotorcms {}.", env!("CARGO_PKG_VERSION"))),
        Block::Para(format!(
            "Operating range of '{}': {lo:.0} to {hi:.0} rpm. Variant: {}. {} system DOFs, {} modes at rest kept (f_max {fmax:.0} Hz).",
            model.frames[model.reference].name,
            model.variant,
            model.ndof,
            solved.basis.phi.ncols()
        )),
    ];
    if !model.spec.description.is_empty() {
        blocks.push(Block::Heading("Description".into()));
        blocks.push(Block::Para(model.spec.description.clone()));
    }
    let mut contents = vec!["title block", "model summary", "modes at rest", "mode shapes", "Campbell diagram", "FRF", "run-up orders", "run-up waterfall"];
    if o.measured.is_some() {
        contents.push("measured modes");
    }
    if o.study.is_some() {
        contents.push("study plots");
    }
    blocks.push(Block::Heading("Contents".into()));
    blocks.push(Block::Para(contents.join(", ")));
    text_page(&out.join(p), &format!("Rotordynamics report: {name}"), &blocks)?;
    pages.push(Page { file: p.into(), heading: "Title".into(), caption: format!("Title block: model, system file, operating range and contents of this report (rotorcms {}).", env!("CARGO_PKG_VERSION")) });

    // 2. Model summary.
    let parts: Vec<Vec<String>> = model
        .parts
        .iter()
        .map(|p| vec![p.name.clone(), p.frame.map(|f| model.frames[f].name.clone()).unwrap_or_else(|| "ground".into()), p.se.n_boundary.to_string(), p.se.n_modal.to_string(), f(p.se.fcut_hz, 0), f(p.se.mass_full.mass, 3), p.cache.to_string()])
        .collect();
    let rigid: Vec<Vec<String>> = model.spec.rigid_bodies.iter().map(|r| vec![r.name.clone(), r.frame.clone(), f(r.mass, 3), format!("{:.3}, {:.3}, {:.3}", r.centre[0], r.centre[1], r.centre[2])]).collect();
    let disabled = &solved.sys.disabled;
    let cons: Vec<Vec<String>> = model
        .spec
        .connectors
        .iter()
        .map(|t| {
            let g = |k: &str| t.get(k).and_then(|v| v.as_str()).unwrap_or("").to_string();
            let n = g("name");
            let active = model.connectors.iter().any(|c| c.name == n) && !disabled.contains(&n);
            vec![n, g("law"), g("a"), g("b"), if active { "yes".into() } else { "no (other variant)".into() }]
        })
        .collect();
    let p = "02_model.png";
    text_page(
        &out.join(p),
        &format!("Model summary: {name}"),
        &[
            Block::Heading(format!("Flexible parts (Craig-Bampton superelements), {}", parts.len())),
            Block::Table(["part", "frame", "boundary DOFs", "modes", "f_cut [Hz]", "mass [kg]", "cache"].map(String::from).to_vec(), parts),
            Block::Heading(format!("Rigid bodies, {}", rigid.len())),
            Block::Table(["body", "frame", "mass [kg]", "centre [m]"].map(String::from).to_vec(), rigid),
            Block::Heading(format!("Connectors, {}", cons.len())),
            Block::Table(["connector", "law", "a", "b", "active"].map(String::from).to_vec(), cons),
        ],
    )?;
    pages.push(Page { file: p.into(), heading: "Model summary".into(), caption: "Parts with their superelement sizes and masses, rigid bodies, and every connector with its law, the two bodies it joins and whether it is active in this variant.".into() });

    // 3. Modes at rest.
    pb.set_message("modes at rest");
    let modes = linear::rest_modes(model, &solved.sys, &solved.basis)?;
    let shown: Vec<&linear::RestMode> = modes.iter().filter(|m| m.frequency_hz <= fmax).collect();
    let rows: Vec<Vec<String>> = shown
        .iter()
        .map(|m| {
            let d: String = m.description.chars().take(120).collect();
            vec![m.index.to_string(), f(m.frequency_hz, 2), f(100.0 * m.damping_ratio, 2), m.kind.clone(), d]
        })
        .collect();
    let p = "03_modes.png";
    text_page(&out.join(p), &format!("Modes at rest: {name}"), &[Block::Table(["mode", "f [Hz]", "damping [%]", "type", "what moves against what (kinetic / strain energy shares)"].map(String::from).to_vec(), rows)])?;
    pages.push(Page { file: p.into(), heading: "Modes at rest".into(), caption: format!("The system's modes at rest up to {fmax:.0} Hz (connectors linearized at their working points): frequency, modal damping, type, and the bodies with the largest kinetic and strain energy shares.") });
    for m in shown.iter().filter(|m| m.kind == "lateral" && m.frequency_hz > 15.0).take(3) {
        let p = format!("04_mode_{:02}.png", m.index);
        crate::system::pictures::plot_system_mode(model, &solved.basis, m, &out.join(&p))?;
        pages.push(Page { file: p, heading: format!("Mode shape {} ({:.1} Hz)", m.index, m.frequency_hz), caption: format!("Mode {} at rest, {:.2} Hz, {}: deformed wireframe of every part over the undeformed one.", m.index, m.frequency_hz, m.description) });
    }

    // 4. Campbell.
    pb.set_message("Campbell diagram");
    let speeds: Vec<f64> = (0..100).map(|i| 1.1 * hi * i as f64 / 99.0).collect();
    let camp = linear::campbell(model, &solved.basis, &speeds, None, fmax)?;
    let p = "05_campbell.png";
    crate::system::commands::plot_campbell(&camp, &name, fmax, &out.join(p))?;
    let crit: Vec<String> = camp.critical_speeds.iter().filter(|k| k.whirl == Whirl::Forward && k.in_speed_range).map(|k| format!("{} at {:.0} rpm ({:.1} Hz)", k.order, k.rpm, k.frequency_hz)).collect();
    pages.push(Page {
        file: p.into(),
        heading: "Campbell diagram".into(),
        caption: format!(
            "Damped natural frequencies over the speed of '{}' (0 to {:.0} rpm, 100 speeds) with whirl direction, order lines and the operating range; forward critical speeds in the range: {}.",
            camp.reference,
            1.1 * hi,
            if crit.is_empty() { "none".to_string() } else { crit.join("; ") }
        ),
    });

    // 5. FRF: the first sensor's driving point; with a hand-arm connector also without it.
    if let Some(s0) = model.sensors.first() {
        pb.set_message("FRF");
        let freqs: Vec<f64> = (0..1500).map(|i| fmax * (i as f64 + 0.5) / 1500.0).collect();
        let h = linear::frf(model, &solved.basis, &s0.name, &s0.name, &freqs, 0.0, FrfKind::Accelerance)?;
        let to_c = |h: &[faer::c64]| h.iter().map(|z| num_complex::Complex64::new(z.re, z.im)).collect::<Vec<_>>();
        let c1 = to_c(&h);
        let hand: Vec<String> = model.spec.connectors.iter().filter(|t| t.get("law").and_then(|v| v.as_str()) == Some("hand_arm")).filter_map(|t| t.get("name").and_then(|v| v.as_str()).map(String::from)).filter(|n| model.connectors.iter().any(|c| &c.name == n)).collect();
        let c2 = if hand.is_empty() {
            None
        } else {
            let o2 = SystemOptions { without: hand.clone(), ..opts.clone() };
            let (_, b2, _) = crate::system::commands::solve_loaded(model, &o2, &|_| {})?;
            Some(to_c(&linear::frf(model, &b2, &s0.name, &s0.name, &freqs, 0.0, FrfKind::Accelerance)?))
        };
        let mut curves = vec![crate::plot::signal_plots::FrfCurve { label: "as modelled", freq: &freqs, h: &c1 }];
        let lab2 = format!("without {}", hand.join(", "));
        if let Some(c2) = &c2 {
            curves.push(crate::plot::signal_plots::FrfCurve { label: &lab2, freq: &freqs, h: c2 });
        }
        let p = "06_frf.png";
        crate::plot::signal_plots::plot_frf(&curves, freqs[0], fmax, FrfKind::Accelerance.unit(), &format!("driving-point accelerance at sensor {} at rest", s0.name), &out.join(p))?;
        pages.push(Page {
            file: p.into(),
            heading: format!("FRF at {}", s0.name),
            caption: format!("Driving-point accelerance (magnitude and phase) at sensor '{}' at rest, by modal superposition of the modes at rest{}.", s0.name, if c2.is_some() { format!(", with and without {}", hand.join(", ")) } else { String::new() }),
        });
    }

    // 6. Run-up.
    pb.set_message("linear run-up");
    let rdir = out.join("runup");
    let ro = crate::system::runup::RunupOptions { duration_s: o.runup_s, ..Default::default() };
    let rs = crate::system::runup::run_runup(&solved, &ro, &rdir)?;
    let peaks: Vec<String> = rs.order_peaks.iter().filter(|p| p.peak_amplitude.is_finite() && p.peak_amplitude > 0.0).take(4).map(|p| format!("{} at {}: {:.2e} m at {:.0} rpm", p.label, p.sensor, p.peak_amplitude, p.peak_rpm)).collect();
    for (file, what) in [("orders.png", "Order amplitudes"), ("waterfall.png", "Waterfall")] {
        if rdir.join(file).is_file() {
            let cap = if file == "orders.png" {
                format!("Order amplitudes over speed of the linear run-up {:.0} to {:.0} rpm in {} s (imbalance and tumble loads); peaks: {}.", rs.rpm_range[0], rs.rpm_range[1], rs.duration_s, peaks.join("; "))
            } else {
                format!("Waterfall (spectra over speed, order lines marked) of the primary sensor in the linear run-up {:.0} to {:.0} rpm.", rs.rpm_range[0], rs.rpm_range[1])
            };
            pages.push(Page { file: format!("runup/{file}"), heading: format!("Run-up: {what}"), caption: cap });
        }
    }

    // 7. Measured FRFs.
    if let Some(mf) = &o.measured {
        pb.set_message("identifying the measured FRFs");
        let p = "07_stabilization.png";
        let id = crate::ema::identify_command(mf, None, 40, None, Some(&out.join(p)))?;
        pages.push(Page { file: p.into(), heading: "Measured FRFs: stabilization diagram".into(), caption: format!("Stabilization diagram of the measured FRFs in {} (pLSCF, model orders up to 40) with the {} selected poles.", mf.display(), id.modes.len()) });
        let rows: Vec<Vec<String>> = id
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let near = shown.iter().min_by(|a, b| (a.frequency_hz - m.frequency_hz).abs().total_cmp(&(b.frequency_hz - m.frequency_hz).abs()));
                let (mi, mf_) = near.map(|n| (n.index.to_string(), n.frequency_hz)).unwrap_or(("-".into(), f64::NAN));
                vec![(i + 1).to_string(), f(m.frequency_hz, 2), f(100.0 * m.damping_ratio, 2), mi, f(mf_, 2), f(100.0 * (mf_ - m.frequency_hz) / m.frequency_hz, 2)]
            })
            .collect();
        let p = "08_measured_modes.png";
        text_page(&out.join(p), &format!("Measured against model: {name}"), &[Block::Table(["measured mode", "f [Hz]", "damping [%]", "nearest model mode", "model f [Hz]", "difference [%]"].map(String::from).to_vec(), rows)])?;
        pages.push(Page { file: p.into(), heading: "Measured against model".into(), caption: "Modes identified from the measured FRFs and the nearest mode at rest of the model (by frequency), with the frequency difference.".into() });
    }

    // 8. Study.
    if let (Some(prep), Some(sp)) = (&study, &o.study) {
        pb.set_message("study");
        let sdir = out.join("study");
        let so = crate::study::StudyOptions { out_dir: sdir.clone(), threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1), cache_dir: o.cache.clone(), progress: false, plots: true, shard: None };
        let s = crate::study::run(prep, &so)?;
        let desc: Vec<String> = prep.study.parameters.iter().map(|p| p.path.clone()).collect();
        for plot in &s.plots {
            let Some(fname) = plot.file_name().map(|n| n.to_string_lossy().to_string()) else { continue };
            let (heading, cap) = if fname == "tornado.png" {
                ("Study: sensitivity (tornado)".to_string(), "Per output, the mean output at each parameter's lowest and highest value relative to the mean over all variants, largest swing on top.".to_string())
            } else if fname == "main_effects.png" {
                ("Study: main effects".to_string(), "Per output (rows) and parameter (columns): every variant (light) and the mean per parameter value (dark line).".to_string())
            } else if fname == "campbell_variants.png" {
                ("Study: Campbell diagrams of chosen variants".to_string(), "Forward-whirl branches of the chosen variants' Campbell diagrams overlaid, with order lines, the operating range (band) and each variant's forward critical speeds (rings).".to_string())
            } else {
                (format!("Study: {}", fname.trim_end_matches(".png").replace('_', " ")), "One output against every parameter, all variants; speeds show the operating range as a band.".to_string())
            };
            pages.push(Page { file: format!("study/{fname}"), heading, caption: format!("{cap} Study {} ({} variants; parameters: {}).", sp.display(), s.results.len(), desc.join(", ")) });
        }
    }
    pb.finish_and_clear();
    let index = write_index(out, &name, &date, &pages)?;
    for p in &pages {
        println!("wrote {}", out.join(&p.file).display());
    }
    println!("wrote {} ({} pages) in {:.1} s", index.display(), pages.len(), t0.elapsed().as_secs_f64());
    Ok(pages)
}
