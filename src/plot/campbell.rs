//! Campbell diagram of a rotor: natural-frequency branches over reference speed with whirl
//! direction as marker shape, damping ratio as marker colour, excitation order lines, critical
//! speeds and the operating speed range.

use crate::error::InputError;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

use super::signal_plots::{colormap, finite_range, palette, tick};
use super::{ensure_font, render_png, FONT};

/// Picture size of the Campbell diagram in pixels (width, height).
pub const CAMPBELL_SIZE: (u32, u32) = (1400, 900);

/// Whirl direction of a mode at one speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Whirl {
    /// Whirl in the direction of rotation.
    Forward,
    /// Whirl against the direction of rotation.
    Backward,
    /// No clear whirl (axial, torsional or planar motion).
    Mixed,
}

/// One mode followed over speed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CampbellBranch {
    /// Legend / identification label of the mode.
    pub label: String,
    /// Natural frequency at each speed of [`CampbellData::speeds_rpm`] (Hz); NaN = not found.
    pub frequencies_hz: Vec<f64>,
    /// Whirl direction at each speed.
    pub whirl: Vec<Whirl>,
    /// Modal damping ratio at each speed (fraction, not %); NaN = unknown (grey marker).
    pub damping_ratio: Vec<f64>,
}

/// Excitation order line f = `hz_per_rpm` x reference speed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OrderLine {
    /// Label written at the end of the line (e.g. "1x shaft").
    pub label: String,
    /// Slope: excitation frequency in Hz per rpm of the reference speed (1x = 1/60).
    pub hz_per_rpm: f64,
}

/// A critical speed: crossing of an order line with a branch.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CriticalMark {
    /// Label of the order line that crosses.
    pub order: String,
    /// Reference speed of the crossing (rpm).
    pub rpm: f64,
    /// Frequency of the crossing (Hz).
    pub frequency_hz: f64,
    /// Index of the crossed branch in [`CampbellData::branches`].
    pub mode: usize,
}

/// Everything drawn in a Campbell diagram.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CampbellData {
    /// Picture title.
    pub title: String,
    /// Reference speeds (rpm) at which the branches are evaluated.
    pub speeds_rpm: Vec<f64>,
    /// Mode branches, each with one value per speed.
    pub branches: Vec<CampbellBranch>,
    /// Excitation order lines.
    pub orders: Vec<OrderLine>,
    /// Critical speeds to mark.
    pub critical: Vec<CriticalMark>,
    /// Operating speed range (rpm), shaded.
    pub speed_range_rpm: Option<(f64, f64)>,
    /// Name of the reference speed for the x label (e.g. "drive shaft speed").
    pub reference: String,
    /// Upper frequency limit of the plot (Hz); automatic when None.
    pub f_max_hz: Option<f64>,
}

/// Axis and colour ranges derived from validated data.
struct Layout {
    x0: f64,
    x1: f64,
    y1: f64,
    /// Damping colour range in %.
    d_lo: f64,
    d_hi: f64,
}

fn bad(msg: String) -> anyhow::Error {
    InputError::Entity(format!("Campbell diagram: {msg}")).into()
}

/// Check the data for consistency and derive the axis ranges.
fn layout(data: &CampbellData) -> anyhow::Result<Layout> {
    let n = data.speeds_rpm.len();
    if n == 0 {
        return Err(bad("no speeds given".into()));
    }
    if data.branches.is_empty() {
        return Err(bad("no mode branches given".into()));
    }
    if let Some(i) = data.speeds_rpm.iter().position(|s| !s.is_finite()) {
        return Err(bad(format!("speed {i} is not finite ({})", data.speeds_rpm[i])));
    }
    for (b, br) in data.branches.iter().enumerate() {
        for (what, len) in
            [("frequencies", br.frequencies_hz.len()), ("whirl flags", br.whirl.len()), ("damping ratios", br.damping_ratio.len())]
        {
            if len != n {
                return Err(bad(format!("branch {b} '{}' has {len} {what} for {n} speeds", br.label)));
            }
        }
    }
    for o in &data.orders {
        if !o.hz_per_rpm.is_finite() {
            return Err(bad(format!("order line '{}' has a non-finite slope", o.label)));
        }
    }
    for c in &data.critical {
        if c.mode >= data.branches.len() {
            return Err(bad(format!(
                "critical speed '{}' at {} rpm names mode {} but there are {} branches",
                c.order,
                c.rpm,
                c.mode,
                data.branches.len()
            )));
        }
    }
    if let Some((a, b)) = data.speed_range_rpm
        && !(a.is_finite() && b.is_finite())
    {
        return Err(bad(format!("operating speed range {a}..{b} rpm is not finite")));
    }
    let fmax_data = data
        .branches
        .iter()
        .flat_map(|b| b.frequencies_hz.iter().copied())
        .filter(|f| f.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    if !fmax_data.is_finite() {
        return Err(bad("no finite frequency in any branch".into()));
    }
    let y1 = match data.f_max_hz {
        Some(f) if f.is_finite() && f > 0.0 => f,
        Some(f) => return Err(bad(format!("upper frequency limit {f} Hz must be positive"))),
        None if fmax_data > 0.0 => fmax_data * 1.1,
        None => 1.0,
    };
    // The speed axis starts at standstill and covers speeds, operating range and crossings.
    let extra = data.speed_range_rpm.iter().flat_map(|&(a, b)| [a, b]);
    let crit = data.critical.iter().map(|c| c.rpm);
    let (lo, hi) = finite_range(data.speeds_rpm.iter().copied().chain(extra).chain(crit).chain([0.0]))
        .ok_or_else(|| bad("no finite speed".into()))?;
    let x1 = hi + 0.03 * (hi - lo);
    let x0 = if lo < 0.0 { lo - 0.03 * (hi - lo) } else { lo };
    let (d_lo, d_hi) = finite_range(data.branches.iter().flat_map(|b| b.damping_ratio.iter().map(|d| d * 100.0)))
        .unwrap_or((0.0, 1.0));
    Ok(Layout { x0, x1, y1, d_lo, d_hi })
}

/// Clip the segment p-q to the frequency band 0..=y1 (x is always inside the axis).
fn clip_segment(p: (f64, f64), q: (f64, f64), y1: f64) -> Option<[(f64, f64); 2]> {
    let dy = q.1 - p.1;
    let (mut a, mut b) = (0.0f64, 1.0f64);
    if dy != 0.0 {
        let ta = (0.0 - p.1) / dy;
        let tb = (y1 - p.1) / dy;
        let (lo, hi) = if ta < tb { (ta, tb) } else { (tb, ta) };
        a = a.max(lo);
        b = b.min(hi);
    } else if p.1 < 0.0 || p.1 > y1 {
        return None;
    }
    if a > b {
        return None;
    }
    let at = |t: f64| (p.0 + t * (q.0 - p.0), p.1 + t * dy);
    Some([at(a), at(b)])
}

/// Pixel outline of a triangle marker of half size `r`, pointing up or down.
fn triangle(r: i32, up: bool) -> Vec<(i32, i32)> {
    let s = if up { 1 } else { -1 };
    vec![(0, -s * r), (-r, s * (r * 7 / 10)), (r, s * (r * 7 / 10))]
}

/// The plot corner whose quarter-size box holds the fewest drawn points, for the legend.
fn legend_corner(data: &CampbellData, l: &Layout) -> SeriesLabelPosition {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for br in &data.branches {
        pts.extend(data.speeds_rpm.iter().copied().zip(br.frequencies_hz.iter().copied()).filter(|p| p.1.is_finite()));
    }
    // Labels weigh more than markers: a legend over a critical-speed or order label hides it.
    const LABEL_WEIGHT: usize = 40;
    for c in &data.critical {
        pts.extend(std::iter::repeat_n((c.rpm, c.frequency_hz), LABEL_WEIGHT));
    }
    for o in &data.orders {
        if let Some([p, q]) = clip_segment((l.x0, o.hz_per_rpm * l.x0), (l.x1, o.hz_per_rpm * l.x1), l.y1) {
            let end = if q.0 >= p.0 { q } else { p };
            pts.extend(std::iter::repeat_n(end, LABEL_WEIGHT));
            pts.extend((0..=40).map(|i| {
                let t = i as f64 / 40.0;
                (p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1))
            }));
        }
    }
    let norm: Vec<(f64, f64)> = pts.iter().map(|p| ((p.0 - l.x0) / (l.x1 - l.x0), p.1 / l.y1)).collect();
    let count = |left: bool, top: bool| {
        norm.iter()
            .filter(|(u, v)| (if left { *u < 0.27 } else { *u > 0.73 }) && (if top { *v > 0.73 } else { *v < 0.27 }))
            .count()
    };
    // Preference order on ties: upper left, upper right, lower right, lower left.
    let cands = [
        (count(true, true), SeriesLabelPosition::UpperLeft),
        (count(false, true), SeriesLabelPosition::UpperRight),
        (count(false, false), SeriesLabelPosition::LowerRight),
        (count(true, false), SeriesLabelPosition::LowerLeft),
    ];
    let best = cands.iter().map(|c| c.0).min().unwrap_or(0);
    cands.into_iter().find(|c| c.0 == best).map(|c| c.1).unwrap_or(SeriesLabelPosition::UpperLeft)
}

const MARK_R: i32 = 8;
const GREY_LINE: RGBColor = RGBColor(150, 150, 150);
const NO_DAMPING: RGBColor = RGBColor(190, 190, 190);
// Slightly blue-tinted so anti-aliased black text never produces the same colour.
pub const BAND_COLOR: RGBColor = RGBColor(222, 224, 232);
const CRIT: RGBColor = RGBColor(200, 20, 20);

fn draw(root: &DrawingArea<BitMapBackend, Shift>, data: &CampbellData, l: &Layout) -> anyhow::Result<()> {
    let (main, bar) = root.split_horizontally(CAMPBELL_SIZE.0 - 150);
    let mut ch = ChartBuilder::on(&main)
        .caption(&data.title, (FONT, 30))
        .margin(20)
        .x_label_area_size(65)
        .y_label_area_size(95)
        .build_cartesian_2d(l.x0..l.x1, 0.0..l.y1)?;
    let reference = if data.reference.trim().is_empty() { "reference speed" } else { data.reference.as_str() };
    ch.configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .x_desc(format!("{reference} [rpm]"))
        .y_desc("frequency [Hz]")
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style((FONT, 20))
        .axis_desc_style((FONT, 24))
        .draw()?;

    // Operating range first so everything else is drawn over it.
    if let Some((a, b)) = data.speed_range_rpm {
        let (a, b) = (a.min(b).max(l.x0), a.max(b).min(l.x1));
        if b > a {
            ch.draw_series(std::iter::once(Rectangle::new([(a, 0.0), (b, l.y1)], BAND_COLOR.filled())))?
                .label("operating speed range")
                .legend(|(x, y)| Rectangle::new([(x, y - 7), (x + 20, y + 7)], BAND_COLOR.filled()));
        }
    }

    // Order lines, clipped to the plot, labelled where they leave it.
    for (i, o) in data.orders.iter().enumerate() {
        let k = o.hz_per_rpm;
        let Some([p, q]) = clip_segment((l.x0, k * l.x0), (l.x1, k * l.x1), l.y1) else { continue };
        let col = palette(i);
        ch.draw_series(DashedLineSeries::new([p, q], 12, 7, col.stroke_width(2)))?;
        let end = if q.0 >= p.0 { q } else { p };
        let at_top = (end.1 - l.y1).abs() <= 1e-9 * l.y1.max(1.0) && end.0 < l.x1 - 1e-9 * (l.x1 - l.x0);
        let (off, pos) = if at_top {
            ((6, 4), Pos::new(HPos::Left, VPos::Top))
        } else {
            ((-6, -4), Pos::new(HPos::Right, VPos::Bottom))
        };
        let style = TextStyle::from((FONT, 20).into_font()).color(&col).pos(pos);
        ch.draw_series(std::iter::once(EmptyElement::at(end) + Text::new(o.label.clone(), off, style)))?;
    }

    // Branch lines: thin grey, broken where the frequency is missing, clipped at the top.
    for br in &data.branches {
        let pts: Vec<(f64, f64)> = data.speeds_rpm.iter().copied().zip(br.frequencies_hz.iter().copied()).collect();
        let segs: Vec<[(f64, f64); 2]> = pts
            .windows(2)
            .filter(|w| w[0].1.is_finite() && w[1].1.is_finite())
            .filter_map(|w| clip_segment(w[0], w[1], l.y1))
            .collect();
        ch.draw_series(segs.into_iter().map(|s| PathElement::new(s.to_vec(), GREY_LINE.stroke_width(1))))?;
    }

    // Markers: shape = whirl, colour = damping ratio.
    let span = l.d_hi - l.d_lo;
    let color_of = |d: f64| if d.is_finite() { colormap((d * 100.0 - l.d_lo) / span) } else { NO_DAMPING };
    let mut tris = Vec::new();
    let mut dots = Vec::new();
    for br in &data.branches {
        for (i, &s) in data.speeds_rpm.iter().enumerate() {
            let (Some(&f), Some(&w), Some(&d)) = (br.frequencies_hz.get(i), br.whirl.get(i), br.damping_ratio.get(i)) else {
                continue;
            };
            if !(f.is_finite() && (0.0..=l.y1).contains(&f)) {
                continue;
            }
            let col = color_of(d);
            match w {
                Whirl::Forward | Whirl::Backward => tris.push(((s, f), w == Whirl::Forward, col)),
                Whirl::Mixed => dots.push(((s, f), col)),
            }
        }
    }
    ch.draw_series(tris.into_iter().map(|(c, up, col)| {
        let t = triangle(MARK_R, up);
        let mut outline = t.clone();
        outline.push(t[0]);
        EmptyElement::at(c) + Polygon::new(t, col.filled()) + PathElement::new(outline, BLACK.stroke_width(1))
    }))?;
    ch.draw_series(
        dots.into_iter()
            .map(|(c, col)| EmptyElement::at(c) + Circle::new((0, 0), 5, col.filled()) + Circle::new((0, 0), 5, BLACK.stroke_width(1))),
    )?;

    // Legend entries for the marker kinds (drawn as empty series so only the legend shows).
    let legend_col = RGBColor(120, 120, 120);
    let empty = || std::iter::empty::<Circle<(f64, f64), i32>>();
    ch.draw_series(empty())?
        .label("forward whirl")
        .legend(move |(x, y)| EmptyElement::at((x + 10, y)) + Polygon::new(triangle(MARK_R, true), legend_col.filled()));
    ch.draw_series(empty())?
        .label("backward whirl")
        .legend(move |(x, y)| EmptyElement::at((x + 10, y)) + Polygon::new(triangle(MARK_R, false), legend_col.filled()));
    ch.draw_series(empty())?
        .label("axial/torsional")
        .legend(move |(x, y)| Circle::new((x + 10, y), 5, legend_col.filled()));

    // Critical speeds: large open circles with "order: rpm" labels; a label that would cover
    // one already placed is moved up (then down) by whole label heights.
    let mut any_crit = false;
    let mut placed: Vec<[(i32, i32); 2]> = Vec::new();
    let overlaps = |a: &[(i32, i32); 2], b: &[(i32, i32); 2]| a[0].0 < b[1].0 && b[0].0 < a[1].0 && a[0].1 < b[1].1 && b[0].1 < a[1].1;
    let mut crits: Vec<&CriticalMark> = data.critical.iter().collect();
    crits.sort_by(|a, b| a.rpm.total_cmp(&b.rpm));
    for c in crits {
        if !(c.rpm.is_finite() && c.frequency_hz.is_finite()) {
            continue;
        }
        if !((l.x0..=l.x1).contains(&c.rpm) && (0.0..=l.y1).contains(&c.frequency_hz)) {
            continue;
        }
        any_crit = true;
        let right_side = c.rpm > l.x0 + 0.7 * (l.x1 - l.x0);
        let text = format!("{}: {:.0} rpm", c.order, c.rpm);
        let pos = if right_side { Pos::new(HPos::Right, VPos::Bottom) } else { Pos::new(HPos::Left, VPos::Bottom) };
        let style = TextStyle::from((FONT, 19).into_font()).color(&CRIT).pos(pos);
        let (tw, th) = main.estimate_text_size(&text, &style).unwrap_or((0, 0));
        let (tw, th) = (tw as i32 + 6, th as i32 + 4);
        let anchor = ch.backend_coord(&(c.rpm, c.frequency_hz));
        let box_at = |dy: i32| -> ((i32, i32), [(i32, i32); 2]) {
            let off = if right_side { (-16, dy) } else { (16, dy) };
            let bx = if right_side { [(off.0 - tw + 3, off.1 - th + 2), (off.0 + 3, off.1 + 2)] } else {
                [(off.0 - 3, off.1 - th + 2), (off.0 + tw - 3, off.1 + 2)]
            };
            (off, bx)
        };
        let abs = |bx: &[(i32, i32); 2]| [(anchor.0 + bx[0].0, anchor.1 + bx[0].1), (anchor.0 + bx[1].0, anchor.1 + bx[1].1)];
        let candidates = [-12, -12 - th, -12 - 2 * th, 12 + th, 12 + 2 * th, -12 - 3 * th];
        let (off, bx) = candidates
            .iter()
            .map(|&dy| box_at(dy))
            .find(|(_, bx)| !placed.iter().any(|p| overlaps(p, &abs(bx))))
            .unwrap_or_else(|| box_at(-12));
        placed.push(abs(&bx));
        // White box behind the label so it stays readable over lines and markers.
        ch.draw_series(std::iter::once(
            EmptyElement::at((c.rpm, c.frequency_hz))
                + Circle::new((0, 0), 15, CRIT.stroke_width(3))
                + Rectangle::new(bx, WHITE.mix(0.8).filled())
                + Text::new(text, off, style),
        ))?;
    }
    if any_crit {
        ch.draw_series(empty())?
            .label("critical speed")
            .legend(|(x, y)| Circle::new((x + 10, y), 8, CRIT.stroke_width(3)));
    }
    ch.configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FONT, 20))
        .position(legend_corner(data, l))
        .draw()?;

    // Colour bar for the damping ratio.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(70)
        .margin_bottom(85)
        .margin_right(10)
        .margin_left(10)
        .y_label_area_size(0)
        .right_y_label_area_size(85)
        .build_cartesian_2d(0.0..1.0, l.d_lo..l.d_hi)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("damping ratio [%]")
        .y_label_formatter(&tick)
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .draw()?;
    let steps = 100;
    cb.draw_series((0..steps).map(|s| {
        let a = l.d_lo + span * s as f64 / steps as f64;
        let b = a + span / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], colormap((a - l.d_lo) / span).filled())
    }))?;
    Ok(())
}

/// Draw the Campbell diagram of `data` to the PNG `path` ([`CAMPBELL_SIZE`] pixels).
/// Errors (never panics) on empty or inconsistent data; NaN frequencies are left out.
pub fn plot_campbell(data: &CampbellData, path: &Path) -> anyhow::Result<()> {
    let l = layout(data)?;
    render_png(path, CAMPBELL_SIZE, |root| draw(&root, data, &l))
}

/// Draw the Campbell diagram into an in-memory RGB buffer (row-major, 3 bytes per pixel,
/// [`CAMPBELL_SIZE`]), e.g. to check the picture without decoding a PNG.
pub fn campbell_rgb(data: &CampbellData) -> anyhow::Result<Vec<u8>> {
    let l = layout(data)?;
    ensure_font();
    let (w, h) = CAMPBELL_SIZE;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, CAMPBELL_SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root, data, &l)?;
        root.present()?;
    }
    Ok(buf)
}
