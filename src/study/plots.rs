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

fn label(study: &Study, k: usize, log: bool) -> String {
    let p = &study.parameters[k];
    let s = if p.scale { format!("{} (scale)", p.path) } else { p.path.clone() };
    if log { format!("log10 {s}") } else { s }
}

fn file_safe(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// Draw all study plots into `dir`; returns the files written.
pub fn plot_study(study: &Study, results: &[VariantResult], speed_range_rpm: Option<[f64; 2]>, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let np = study.parameters.len();
    let no = study.outputs.len();
    let xs: Vec<(bool, Vec<f64>)> = (0..np).map(|k| axis(&results.iter().map(|r| r.values[k].axis_value()).collect::<Vec<_>>())).collect();
    let ys: Vec<Vec<f64>> = (0..no).map(|j| results.iter().map(|r| r.outputs[j]).collect()).collect();
    let mut written = Vec::new();
    let (cw, ch) = (420u32, 300u32);
    let draw_grid = |path: &Path, rows: &[usize], title: &str, effects: bool| -> anyhow::Result<()> {
        let size = (cw * np as u32, ch * rows.len() as u32 + 50);
        render_png(path, size, |root| {
            let (head, body) = root.split_vertically(50);
            head.titled(title, (FONT, 26))?;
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
                        .x_desc(label(study, k, *log))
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
