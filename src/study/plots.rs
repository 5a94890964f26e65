//! Study plots: main effects of every parameter on every output (`main_effects.png`), and
//! per output the raw scatter against each parameter (`scatter_<output>.png`) with the
//! operating speed range shaded when the output is a speed.

use super::{Study, VariantResult};
use crate::plot::{FONT, render_png};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const BLUE: RGBColor = RGBColor(31, 119, 180);
const LIGHT: RGBColor = RGBColor(160, 190, 220);
const BAND: RGBColor = RGBColor(222, 224, 232);

/// Parameter axis: values spanning a decade or more (all positive) are shown as log10.
fn axis(xs: &[f64]) -> (bool, Vec<f64>) {
    let (lo, hi) = xs.iter().filter(|x| x.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |a, &x| (a.0.min(x), a.1.max(x)));
    let log = lo > 0.0 && hi / lo >= 10.0;
    (log, xs.iter().map(|&x| if log { x.log10() } else { x }).collect())
}

/// Tick text with 4 significant digits.
fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-2..1e5).contains(&a) {
        let d = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.d$}")
    } else {
        format!("{v:.3e}")
    }
}

fn pad(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let d = hi - lo;
    let d = if d > 0.0 { d } else { lo.abs().max(1.0) * 0.1 };
    (lo - 0.08 * d, hi + 0.08 * d)
}

/// The numbers of parameter `k` on a plot axis, and the entry shown: a number parameter is
/// itself; an array parameter (e.g. a bearing's load-deflection table) is shown by its first
/// entry that varies over the design (`Some(j)`: the axis is `path[j]`).
pub fn param_axis(results: &[VariantResult], k: usize) -> (Vec<f64>, Option<usize>) {
    use super::ParamValue;
    let arrays: Vec<&Vec<f64>> = results.iter().filter_map(|r| if let ParamValue::Array(a) = &r.values[k] { Some(a) } else { None }).collect();
    if arrays.len() == results.len() && !arrays.is_empty() {
        let n = arrays.iter().map(|a| a.len()).min().unwrap_or(0);
        if let Some(j) = (0..n).find(|&j| arrays.iter().any(|a| a[j] != arrays[0][j])) {
            return (arrays.iter().map(|a| a[j]).collect(), Some(j));
        }
    }
    (results.iter().map(|r| r.values[k].axis_value()).collect(), None)
}

/// Main effect curve: mean output per distinct parameter value (at most 10 distinct values),
/// else per equal-width bin (5 bins), as (x, mean) points.
pub fn main_effect(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> = x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
    let mut distinct: Vec<f64> = pts.iter().map(|p| p.0).collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    if distinct.len() <= 10 {
        return distinct
            .iter()
            .map(|&d| {
                let v: Vec<f64> = pts.iter().filter(|p| p.0 == d).map(|p| p.1).collect();
                (d, v.iter().sum::<f64>() / v.len() as f64)
            })
            .collect();
    }
    let (lo, hi) = (distinct[0], distinct[distinct.len() - 1]);
    let nb = 5;
    (0..nb)
        .filter_map(|b| {
            let (a, c) = (lo + (hi - lo) * b as f64 / nb as f64, lo + (hi - lo) * (b + 1) as f64 / nb as f64);
            let v: Vec<&(f64, f64)> = pts.iter().filter(|p| p.0 >= a && (p.0 < c || (b == nb - 1 && p.0 <= c))).collect();
            (!v.is_empty()).then(|| (v.iter().map(|p| p.0).sum::<f64>() / v.len() as f64, v.iter().map(|p| p.1).sum::<f64>() / v.len() as f64))
        })
        .collect()
}

fn label_at(study: &Study, k: usize, log: bool, entry: Option<usize>) -> String {
    let p = &study.parameters[k];
    let path = match entry {
        Some(j) => format!("{}[{j}]", p.path),
        None => p.path.clone(),
    };
    let s = if p.scale { format!("{path} (scale)") } else { path };
    if log { format!("log10 {s}") } else { s }
}

fn file_safe(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// Draw all study plots into `dir`; returns the files written.
pub fn plot_study(study: &Study, results: &[VariantResult], speed_range_rpm: Option<[f64; 2]>, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let np = study.parameters.len();
    let no = study.outputs.len();
    let entries: Vec<Option<usize>> = (0..np).map(|k| param_axis(results, k).1).collect();
    let xs: Vec<(bool, Vec<f64>)> = (0..np).map(|k| axis(&param_axis(results, k).0)).collect();
    let ys: Vec<Vec<f64>> = (0..no).map(|j| results.iter().map(|r| r.outputs[j]).collect()).collect();
    let mut written = Vec::new();
    let (cw, ch) = (420u32, 300u32);
    let draw_grid = |path: &Path, rows: &[usize], title: &str, effects: bool| -> anyhow::Result<()> {
        let size = (cw * np as u32, ch * rows.len() as u32 + 50);
        render_png(path, size, |root| {
            let (head, body) = root.split_vertically(50);
            // The title fits the grid's width (a narrow grid of two parameters clipped it).
            let fs = (1.7 * size.0 as f64 / title.chars().count().max(1) as f64).clamp(12.0, 26.0);
            head.titled(title, (FONT, fs))?;
            let cells = body.split_evenly((rows.len(), np));
            for (ri, &j) in rows.iter().enumerate() {
                let o = &study.outputs[j];
                let y = &ys[j];
                let fin: Vec<f64> = y.iter().copied().filter(|v| v.is_finite()).collect();
                let mut ylo = fin.iter().copied().fold(f64::INFINITY, f64::min);
                let mut yhi = fin.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let is_speed = o.kind.unit() == "rpm" && matches!(o.kind, super::OutputKind::FirstCriticalRpm { .. });
                if let (true, false, Some([a, b])) = (is_speed, effects, speed_range_rpm) {
                    ylo = ylo.min(a);
                    yhi = yhi.max(b);
                }
                let (ylo, yhi) = pad(ylo, yhi);
                for k in 0..np {
                    let area = &cells[ri * np + k];
                    let (log, x) = (&xs[k].0, &xs[k].1);
                    let xlo = x.iter().copied().filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
                    let xhi = x.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
                    let (xlo, xhi) = pad(xlo, xhi);
                    let mut c = ChartBuilder::on(area).margin(12).x_label_area_size(40).y_label_area_size(70).build_cartesian_2d(xlo..xhi, ylo..yhi)?;
                    c.configure_mesh()
                        .light_line_style(RGBColor(238, 238, 238))
                        .x_desc(label_at(study, k, *log, entries[k]))
                        .y_desc(format!("{} [{}]", o.name, o.kind.unit()))
                        .x_labels(5)
                        .y_labels(5)
                        .x_label_formatter(&|v| tick(*v))
                        .y_label_formatter(&|v| tick(*v))
                        .label_style((FONT, 13))
                        .axis_desc_style((FONT, 14))
                        .draw()?;
                    if let (true, Some([a, b])) = (is_speed && !effects, speed_range_rpm) {
                        c.draw_series(std::iter::once(Rectangle::new([(xlo, a.max(ylo)), (xhi, b.min(yhi))], BAND.filled())))?;
                    }
                    if matches!(o.kind, super::OutputKind::MarginToRange { .. }) && ylo < 0.0 && yhi > 0.0 {
                        c.draw_series(std::iter::once(PathElement::new(vec![(xlo, 0.0), (xhi, 0.0)], RED.stroke_width(1))))?;
                    }
                    let pts: Vec<(f64, f64)> = x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
                    let col = if effects { LIGHT } else { BLUE };
                    c.draw_series(pts.iter().map(|&p| Circle::new(p, 4, col.filled())))?;
                    if effects {
                        let me = main_effect(x, y);
                        c.draw_series(LineSeries::new(me.clone(), BLUE.stroke_width(3)))?;
                        c.draw_series(me.iter().map(|&p| Circle::new(p, 5, BLUE.filled())))?;
                    }
                }
            }
            Ok(())
        })
    };
    let me = dir.join("main_effects.png");
    draw_grid(&me, &(0..no).collect::<Vec<_>>(), &format!("main effects (mean over the other parameters), {} variants", results.len()), true)?;
    written.push(me);
    for j in 0..no {
        let p = dir.join(format!("scatter_{}.png", file_safe(&study.outputs[j].name)));
        let title = if study.outputs[j].kind.unit() == "rpm" && speed_range_rpm.is_some() && matches!(study.outputs[j].kind, super::OutputKind::FirstCriticalRpm { .. }) {
            format!("{} against the parameters (grey band: operating speed range)", study.outputs[j].name)
        } else {
            format!("{} against the parameters", study.outputs[j].name)
        };
        draw_grid(&p, &[j], &title, false)?;
        written.push(p);
    }
    Ok(written)
}

/// Tornado bars of one output: per parameter, the main-effect means at its lowest and its
/// highest value, relative to the mean over all variants; sorted by the swing, largest on top.
pub fn tornado_bars(x: &[Vec<f64>], y: &[f64]) -> Vec<(usize, f64, f64)> {
    let fin: Vec<f64> = y.iter().copied().filter(|v| v.is_finite()).collect();
    if fin.is_empty() {
        return Vec::new();
    }
    let mean = fin.iter().sum::<f64>() / fin.len() as f64;
    let mut bars: Vec<(usize, f64, f64)> = x
        .iter()
        .enumerate()
        .filter_map(|(k, xk)| {
            let me = main_effect(xk, y);
            let (lo, hi) = (me.first()?, me.last()?);
            Some((k, lo.1 - mean, hi.1 - mean))
        })
        .collect();
    bars.sort_by(|a, b| (b.2 - b.1).abs().total_cmp(&(a.2 - a.1).abs()).then(a.0.cmp(&b.0)));
    bars
}

/// `tornado.png`: one panel per output; per parameter a bar from the mean output at the
/// parameter's lowest value (light) to that at its highest (dark), relative to the mean over
/// all variants (the vertical line).
pub fn plot_tornado(study: &Study, results: &[VariantResult], path: &Path) -> anyhow::Result<()> {
    let np = study.parameters.len();
    let no = study.outputs.len();
    let axes: Vec<(Vec<f64>, Option<usize>)> = (0..np).map(|k| param_axis(results, k)).collect();
    let xs: Vec<Vec<f64>> = axes.iter().map(|a| a.0.clone()).collect();
    let cols = if no > 1 { 2 } else { 1 };
    let rows = no.div_ceil(cols);
    let (cw, ch) = (640u32, 90 + 46 * np as u32);
    render_png(path, (cw * cols as u32, ch * rows as u32 + 60), |root| {
        let (head, body) = root.split_vertically(60);
        head.titled(&format!("sensitivity (tornado): output at the lowest (light) and highest (dark) value of each parameter, {} variants", results.len()), (FONT, 20))?;
        let cells = body.split_evenly((rows, cols));
        for j in 0..no {
            let o = &study.outputs[j];
            let y: Vec<f64> = results.iter().map(|r| r.outputs[j]).collect();
            let bars = tornado_bars(&xs, &y);
            let fin: Vec<f64> = y.iter().copied().filter(|v| v.is_finite()).collect();
            let mean = if fin.is_empty() { 0.0 } else { fin.iter().sum::<f64>() / fin.len() as f64 };
            let span = bars.iter().flat_map(|b| [b.1.abs(), b.2.abs()]).fold(0.0, f64::max);
            let span = if span > 0.0 { span * 1.15 } else { mean.abs().max(1.0) * 1e-3 };
            let area = &cells[j];
            let n = np.max(1) as f64;
            let mut c = ChartBuilder::on(area)
                .margin(10)
                .caption(format!("{} [{}], mean {}", o.name, o.kind.unit(), if fin.is_empty() { "- (no values)".to_string() } else { tick(mean) }), (FONT, 16))
                .x_label_area_size(36)
                .y_label_area_size(200)
                .build_cartesian_2d(-span..span, 0.0..n)?;
            let names: Vec<String> = bars.iter().map(|b| label_at(study, b.0, false, axes[b.0].1)).collect();
            c.configure_mesh()
                .disable_y_mesh()
                .light_line_style(RGBColor(238, 238, 238))
                .x_desc(format!("change from the mean [{}]", o.kind.unit()))
                .x_labels(5)
                .x_label_formatter(&|v| tick(if v.abs() < 1e-9 * span { 0.0 } else { *v }))
                .y_labels(np.max(1) * 2 + 1)
                .y_label_formatter(&|v| {
                    let i = (n - *v - 0.5).round();
                    if (n - *v - 0.5 - i).abs() < 1e-6 && i >= 0.0 { names.get(i as usize).map(|s| short(s, 28)).unwrap_or_default() } else { String::new() }
                })
                .label_style((FONT, 12))
                .axis_desc_style((FONT, 13))
                .draw()?;
            for (r, b) in bars.iter().enumerate() {
                let yc = n - r as f64 - 0.5;
                c.draw_series(std::iter::once(Rectangle::new([(0.0f64.min(b.1), yc - 0.32), (0.0f64.max(b.1), yc + 0.32)], LIGHT.filled())))?;
                c.draw_series(std::iter::once(Rectangle::new([(0.0f64.min(b.2), yc - 0.18), (0.0f64.max(b.2), yc + 0.18)], BLUE.filled())))?;
            }
            c.draw_series(std::iter::once(PathElement::new(vec![(0.0, 0.0), (0.0, n)], BLACK.stroke_width(1))))?;
        }
        Ok(())
    })
}

fn short(s: &str, n: usize) -> String {
    if s.chars().count() <= n { s.to_string() } else { format!("...{}", s.chars().rev().take(n - 3).collect::<Vec<_>>().into_iter().rev().collect::<String>()) }
}

/// `campbell_variants.png`: the forward-whirl branches of several variants' Campbell diagrams
/// in one chart (a colour per variant), the order lines (grey), the operating range (band)
/// and each variant's forward critical speeds (rings).
pub fn plot_campbell_overlay(curves: &[(String, crate::system::linear::Campbell)], title: &str, path: &Path) -> anyhow::Result<()> {
    use crate::system::linear::Whirl;
    let Some((_, first)) = curves.first() else { return Ok(()) };
    let smax = curves.iter().flat_map(|c| c.1.speeds_rpm.iter().copied()).fold(0.0, f64::max).max(1.0);
    let fmax = curves.iter().flat_map(|c| c.1.modes.iter().flat_map(|m| m.frequencies_hz.iter().copied())).filter(|f| f.is_finite()).fold(0.0, f64::max).max(1.0);
    render_png(path, (1300, 820), |root| {
        let mut c = ChartBuilder::on(&root)
            .margin(16)
            .caption(title, (FONT, 24))
            .x_label_area_size(46)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..smax, 0.0..fmax * 1.02)?;
        c.configure_mesh()
            .light_line_style(RGBColor(238, 238, 238))
            .x_desc(format!("speed of {} [rpm]", first.reference))
            .y_desc("frequency [Hz]")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()?;
        let [a, b] = first.speed_range_rpm;
        c.draw_series(std::iter::once(Rectangle::new([(a, 0.0), (b.min(smax), fmax * 1.02)], BAND.filled())))?;
        for (l, hz_per_rpm) in &first.orders {
            let end = (smax, hz_per_rpm * smax);
            let end = if end.1 > fmax { (fmax / hz_per_rpm, fmax) } else { end };
            c.draw_series(std::iter::once(PathElement::new(vec![(0.0, 0.0), end], RGBColor(120, 120, 120).stroke_width(1))))?;
            c.draw_series(std::iter::once(Text::new(l.clone(), (end.0 * 0.97, end.1 * 0.97), (FONT, 13).into_font().color(&RGBColor(90, 90, 90)))))?;
        }
        for (vi, (lab, cd)) in curves.iter().enumerate() {
            let col = crate::plot::signal_plots::palette(vi);
            let mut legend_done = false;
            for m in &cd.modes {
                // Forward-whirl stretches only: the branches a forward critical speed is read on.
                let mut seg: Vec<(f64, f64)> = Vec::new();
                let mut segs = Vec::new();
                for (k, &s) in cd.speeds_rpm.iter().enumerate() {
                    let f = m.frequencies_hz.get(k).copied().unwrap_or(f64::NAN);
                    if m.whirl.get(k) == Some(&Whirl::Forward) && f.is_finite() && f <= fmax * 1.02 {
                        seg.push((s, f));
                    } else if !seg.is_empty() {
                        segs.push(std::mem::take(&mut seg));
                    }
                }
                if !seg.is_empty() {
                    segs.push(seg);
                }
                for sg in segs.into_iter().filter(|s| s.len() > 1) {
                    let series = c.draw_series(LineSeries::new(sg, col.stroke_width(2)))?;
                    if !legend_done {
                        series.label(lab.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], col.stroke_width(3)));
                        legend_done = true;
                    }
                }
            }
            let crit: Vec<(f64, f64)> = cd.critical_speeds.iter().filter(|k| k.whirl == Whirl::Forward && k.rpm <= smax).map(|k| (k.rpm, k.frequency_hz)).collect();
            c.draw_series(crit.into_iter().map(|p| Circle::new(p, 6, col.stroke_width(2))))?;
        }
        c.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).label_font((FONT, 13)).position(SeriesLabelPosition::UpperLeft).draw()?;
        Ok(())
    })
}
