//! Plots of the signal layer: order tracks, Campbell waterfall with order lines, rpm over time,
//! orbits with their 1x ellipse, FRF magnitude / phase overlays. Sized for reports (1200x800).

use crate::signal::{OrderTable, Orbit, Waterfall};
use num_complex::Complex64;
use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;
use std::path::Path;

use super::{render_png, FONT};

const SIZE: (u32, u32) = (1200, 800);

/// Distinct line colours for series.
pub(crate) fn palette(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

/// Viridis-like colour for t in [0, 1].
pub fn colormap(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 6] = [
        (68.0, 1.0, 84.0),
        (65.0, 68.0, 135.0),
        (42.0, 120.0, 142.0),
        (34.0, 168.0, 132.0),
        (122.0, 209.0, 81.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (A.len() - 1) as f64;
    let i = (x.floor() as usize).min(A.len() - 2);
    let u = x - i as f64;
    let l = |a: f64, b: f64| (a + u * (b - a)).round() as u8;
    RGBColor(l(A[i].0, A[i + 1].0), l(A[i].1, A[i + 1].1), l(A[i].2, A[i + 1].2))
}

/// Compact tick label: scientific notation for very small or large magnitudes.
pub(crate) fn tick(v: &f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" { "0".to_string() } else { s.to_string() }
    }
}

pub(crate) fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo.is_finite() && hi.is_finite() {
        if hi > lo { Some((lo, hi)) } else { Some((lo - 0.5 - lo.abs() * 0.05, hi + 0.5 + hi.abs() * 0.05)) }
    } else {
        None
    }
}

/// Order amplitudes over rpm for the orders at `order_indices` (all if empty), with the overall
/// RMS as a dashed grey line when `with_rms`. `unit` is the signal unit for the y label.
pub fn plot_orders(
    table: &OrderTable,
    order_indices: &[usize],
    with_rms: bool,
    unit: &str,
    title: &str,
    path: &Path,
) -> anyhow::Result<()> {
    let idx: Vec<usize> =
        if order_indices.is_empty() { (0..table.orders.len()).collect() } else { order_indices.to_vec() };
    let (x0, x1) = finite_range(table.rpm.iter().copied()).ok_or_else(|| anyhow::anyhow!("order plot: no data"))?;
    let mut ymax = idx.iter().flat_map(|&k| table.column(k)).filter(|v| v.is_finite()).fold(0.0f64, f64::max);
    if with_rms {
        ymax = ymax.max(table.overall_rms.iter().copied().fold(0.0, f64::max));
    }
    let ymax = if ymax > 0.0 { ymax * 1.1 } else { 1.0 };
    render_png(path, SIZE, |root| {
        let mut ch = ChartBuilder::on(&root)
            .caption(title, (FONT, 30))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(100)
            .build_cartesian_2d(x0..x1, 0.0..ymax)?;
        ch.configure_mesh()
            .x_desc("rotational speed [1/min]")
            .y_desc(format!("order amplitude (peak) [{unit}]"))
            .y_label_formatter(&tick)
            .label_style((FONT, 20))
            .axis_desc_style((FONT, 24))
            .draw()?;
        for (c, &k) in idx.iter().enumerate() {
            let col = palette(c);
            let pts: Vec<(f64, f64)> =
                table.rpm.iter().zip(table.column(k)).filter(|(_, a)| a.is_finite()).map(|(&r, a)| (r, a)).collect();
            let name = format!("order {}", table.orders.get(k).copied().unwrap_or(f64::NAN));
            ch.draw_series(LineSeries::new(pts, col.stroke_width(3)))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(3)));
        }
        if with_rms {
            let grey = RGBColor(120, 120, 120);
            let pts: Vec<(f64, f64)> = table.rpm.iter().copied().zip(table.overall_rms.iter().copied()).collect();
            ch.draw_series(DashedLineSeries::new(pts, 10, 6, grey.stroke_width(2)))?
                .label("overall RMS")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(2)));
        }
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 22))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        Ok(())
    })
}

/// Campbell waterfall: rpm on x, frequency on y, colour = amplitude in dB re the maximum
/// (`range_db` below it is the floor), with the order lines f = k rpm / 60 for `orders`.
pub fn plot_waterfall(
    wf: &Waterfall,
    orders: &[f64],
    range_db: f64,
    unit: &str,
    title: &str,
    path: &Path,
) -> anyhow::Result<()> {
    if wf.rpm.is_empty() || wf.freq.len() < 2 {
        anyhow::bail!("waterfall plot: no data");
    }
    let peak = wf.magnitude.iter().flatten().copied().filter(|v| v.is_finite()).fold(0.0f64, f64::max);
    let peak = if peak > 0.0 { peak } else { 1.0 };
    let range_db = if range_db > 0.0 { range_db } else { 60.0 };
    let db = |m: f64| 20.0 * (m.max(1e-300) / peak).log10();
    let nr = wf.rpm.len();
    let edge = |i: usize| -> (f64, f64) {
        let l = if i > 0 { 0.5 * (wf.rpm[i - 1] + wf.rpm[i]) } else { wf.rpm[0] - 0.5 * (wf.rpm.get(1).copied().unwrap_or(wf.rpm[0] + 1.0) - wf.rpm[0]) };
        let r = if i + 1 < nr { 0.5 * (wf.rpm[i] + wf.rpm[i + 1]) } else { wf.rpm[i] + (wf.rpm[i] - l) };
        (l.min(r), l.max(r))
    };
    let (xa, xb) = (edge(0).0.min(edge(nr - 1).0), edge(0).1.max(edge(nr - 1).1));
    let df = wf.freq[1] - wf.freq[0];
    let fmax = wf.freq[wf.freq.len() - 1] + 0.5 * df;
    render_png(path, SIZE, |root| {
        let (main, bar) = root.split_horizontally(1040);
        let mut ch = ChartBuilder::on(&main)
            .caption(title, (FONT, 30))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(xa..xb, 0.0..fmax)?;
        ch.configure_mesh()
            .disable_mesh()
            .x_desc("rotational speed [1/min]")
            .y_desc("frequency [Hz]")
            .label_style((FONT, 20))
            .axis_desc_style((FONT, 24))
            .draw()?;
        let mut cells = Vec::with_capacity(nr * wf.freq.len());
        for (i, col) in wf.magnitude.iter().enumerate() {
            let (l, r) = edge(i);
            for (k, &m) in col.iter().enumerate() {
                let f = wf.freq[k];
                let t = (db(m) + range_db) / range_db;
                cells.push(Rectangle::new([(l, (f - 0.5 * df).max(0.0)), (r, f + 0.5 * df)], colormap(t).filled()));
            }
        }
        ch.draw_series(cells)?;
        for (c, &k) in orders.iter().enumerate() {
            let col = if c == 0 { WHITE } else { RGBColor(255, 190, 190) };
            let pts: Vec<(f64, f64)> =
                [xa, xb].iter().map(|&r| (r, k * r / 60.0)).collect();
            ch.draw_series(DashedLineSeries::new(pts, 12, 6, col.stroke_width(2)))?;
            // Label where the line leaves the plot (top or right edge).
            let (lx, ly) = if k * xb / 60.0 > fmax { (fmax * 60.0 / k, fmax * 0.97) } else { (xb, k * xb / 60.0) };
            ch.draw_series(std::iter::once(Text::new(
                format!("{k}x"),
                (lx - (xb - xa) * 0.035, ly),
                (FONT, 22).into_font().color(&WHITE),
            )))?;
        }
        // Colour bar.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(60)
            .margin_bottom(80)
            .margin_right(10)
            .y_label_area_size(0)
            .right_y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, -range_db..0.0)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(format!("amplitude [dB re {} {unit}]", tick(&peak)))
            .label_style((FONT, 18))
            .axis_desc_style((FONT, 20))
            .draw()?;
        let steps = 100;
        cb.draw_series((0..steps).map(|s| {
            let a = -range_db + range_db * s as f64 / steps as f64;
            let b = a + range_db / steps as f64;
            Rectangle::new([(0.0, a), (1.0, b)], colormap((a + range_db) / range_db).filled())
        }))?;
        Ok(())
    })
}

/// rpm over time for one or more series (label, time s, rpm 1/min).
pub fn plot_rpm(series: &[(&str, &[f64], &[f64])], title: &str, path: &Path) -> anyhow::Result<()> {
    let (t0, t1) = finite_range(series.iter().flat_map(|s| s.1.iter().copied()))
        .ok_or_else(|| anyhow::anyhow!("rpm plot: no data"))?;
    let (r0, r1) = finite_range(series.iter().flat_map(|s| s.2.iter().copied())).unwrap_or((0.0, 1.0));
    let pad = 0.05 * (r1 - r0);
    render_png(path, SIZE, |root| {
        let mut ch = ChartBuilder::on(&root)
            .caption(title, (FONT, 30))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(100)
            .build_cartesian_2d(t0..t1, (r0 - pad).min(0.0f64.max(r0 - pad))..(r1 + pad))?;
        ch.configure_mesh()
            .x_desc("time [s]")
            .y_desc("rotational speed [1/min]")
            .label_style((FONT, 20))
            .axis_desc_style((FONT, 24))
            .draw()?;
        for (i, (name, t, r)) in series.iter().enumerate() {
            let col = palette(i);
            // Thin long series for drawing speed; the shape is unchanged at plot resolution.
            let stride = (t.len() / 20_000).max(1);
            let pts: Vec<(f64, f64)> = t.iter().zip(r.iter()).step_by(stride).map(|(&a, &b)| (a, b)).collect();
            ch.draw_series(LineSeries::new(pts, col.stroke_width(2)))?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(3)));
        }
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 22))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        Ok(())
    })
}

/// Orbit: raw x-y trace (light) and the filtered ellipse at the whirl frequency (bold), equal
/// axis scaling, forward / backward radii in the legend.
pub fn plot_orbit(orbit: &Orbit, unit: &str, title: &str, path: &Path) -> anyhow::Result<()> {
    let w = &orbit.whirl;
    let ell = w.ellipse(360);
    // Centre the raw orbit on its mean so it overlays the (zero-mean) filtered ellipse.
    let mx = orbit.x.iter().sum::<f64>() / orbit.x.len().max(1) as f64;
    let my = orbit.y.iter().sum::<f64>() / orbit.y.len().max(1) as f64;
    let raw: Vec<(f64, f64)> = orbit.x.iter().zip(&orbit.y).map(|(&a, &b)| (a - mx, b - my)).collect();
    let r = raw.iter().chain(ell.iter()).map(|p| p.0.abs().max(p.1.abs())).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let r = if r > 0.0 { r * 1.15 } else { 1.0 };
    render_png(path, (1000, 900), |root| {
        let (w_px, h_px) = (1000.0 - 140.0, 900.0 - 140.0);
        let rx = r * (w_px / h_px);
        let mut ch = ChartBuilder::on(&root)
            .caption(title, (FONT, 30))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(100)
            .build_cartesian_2d(-rx..rx, -r..r)?;
        ch.configure_mesh()
            .x_desc(format!("x [{unit}]"))
            .y_desc(format!("y [{unit}]"))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style((FONT, 20))
            .axis_desc_style((FONT, 24))
            .draw()?;
        let light = RGBColor(150, 170, 210);
        ch.draw_series(LineSeries::new(raw, light.stroke_width(1)))?
            .label("signal (mean removed)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], light.stroke_width(2)));
        let red = RGBColor(200, 30, 30);
        let lbl = format!(
            "{:.1} Hz: forward {:.3e}, backward {:.3e} ({})",
            w.freq,
            w.forward_radius(),
            w.backward_radius(),
            if w.is_forward() { "forward whirl" } else { "backward whirl" }
        );
        ch.draw_series(LineSeries::new(ell.clone(), red.stroke_width(3)))?
            .label(lbl)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red.stroke_width(3)));
        // Mark the start of the filtered orbit to show the direction of whirl.
        if let (Some(a), Some(b)) = (ell.first(), ell.get(8)) {
            ch.draw_series(std::iter::once(Circle::new(*a, 8, red.filled())))?;
            ch.draw_series(std::iter::once(PathElement::new(vec![*a, *b], BLACK.stroke_width(4))))?;
        }
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 20))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        Ok(())
    })
}

/// One FRF curve for [`plot_frf`].
pub struct FrfCurve<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Frequencies (Hz).
    pub freq: &'a [f64],
    /// Complex FRF values.
    pub h: &'a [Complex64],
}

/// FRF overlay: magnitude (log scale) on top, phase in degrees below, between `f_lo` and
/// `f_hi` Hz. `unit` is the FRF unit (e.g. "m/N").
pub fn plot_frf(curves: &[FrfCurve], f_lo: f64, f_hi: f64, unit: &str, title: &str, path: &Path) -> anyhow::Result<()> {
    let inband = |c: &FrfCurve| -> Vec<(f64, Complex64)> {
        c.freq.iter().zip(c.h).filter(|(f, h)| **f >= f_lo && **f <= f_hi && h.norm().is_finite() && h.norm() > 0.0).map(|(&f, &h)| (f, h)).collect()
    };
    let all: Vec<Vec<(f64, Complex64)>> = curves.iter().map(inband).collect();
    let (m0, m1) = finite_range(all.iter().flatten().map(|p| p.1.norm().log10()))
        .ok_or_else(|| anyhow::anyhow!("FRF plot: no data in {f_lo}..{f_hi} Hz"))?;
    let (ylo, yhi) = (10f64.powf(m0.floor()), 10f64.powf(m1.ceil()));
    render_png(path, SIZE, |root| {
        let root = root.titled(title, (FONT, 30))?;
        let (top, bottom) = root.split_vertically(440);
        let mut ch = ChartBuilder::on(&top)
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(110)
            .build_cartesian_2d(f_lo..f_hi, (ylo..yhi).log_scale())?;
        ch.configure_mesh()
            .y_desc(format!("|H| [{unit}]"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style((FONT, 20))
            .axis_desc_style((FONT, 24))
            .draw()?;
        for (i, (c, pts)) in curves.iter().zip(&all).enumerate() {
            let col = palette(i);
            ch.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1.norm())), col.stroke_width(2)))?
                .label(c.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(3)));
        }
        ch.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 22))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        let mut ph = ChartBuilder::on(&bottom)
            .margin(15)
            .x_label_area_size(60)
            .y_label_area_size(110)
            .build_cartesian_2d(f_lo..f_hi, -180.0..180.0)?;
        ph.configure_mesh()
            .x_desc("frequency [Hz]")
            .y_desc("phase [deg]")
            .y_labels(9)
            .label_style((FONT, 20))
            .axis_desc_style((FONT, 24))
            .draw()?;
        for (i, pts) in all.iter().enumerate() {
            let col = palette(i);
            ph.draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1.arg().to_degrees())), col.stroke_width(2)))?;
        }
        Ok(())
    })
}

/// Several labelled (x, y) curves on linear axes (y from 0), e.g. order amplitudes of two runs.
pub fn plot_curves(series: &[(String, Vec<(f64, f64)>)], x_desc: &str, y_desc: &str, title: &str, path: &Path) -> anyhow::Result<()> {
    let (x0, x1) = finite_range(series.iter().flat_map(|s| s.1.iter().map(|p| p.0))).ok_or_else(|| anyhow::anyhow!("curve plot: no data"))?;
    let ymax = series.iter().flat_map(|s| s.1.iter().map(|p| p.1)).filter(|v| v.is_finite()).fold(0.0f64, f64::max);
    let ymax = if ymax > 0.0 { ymax * 1.1 } else { 1.0 };
    render_png(path, SIZE, |root| {
        let mut ch = ChartBuilder::on(&root)
            .caption(title, (FONT, 30))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(100)
            .build_cartesian_2d(x0..x1, 0.0..ymax)?;
        ch.configure_mesh().x_desc(x_desc).y_desc(y_desc).y_label_formatter(&tick).label_style((FONT, 20)).axis_desc_style((FONT, 24)).draw()?;
        for (i, (name, pts)) in series.iter().enumerate() {
            let col = palette(i);
            ch.draw_series(LineSeries::new(pts.iter().copied(), col.stroke_width(3)))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(3)));
        }
        ch.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).label_font((FONT, 22)).position(SeriesLabelPosition::UpperLeft).draw()?;
        Ok(())
    })
}
