//! Modal assurance criterion (MAC) matrix as a picture: one square cell per mode pair, white
//! (0) to dark (1), with the value written in the cells of small matrices.

use crate::error::InputError;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontTransform;
use std::path::Path;

use super::{render_png, FONT};

/// Largest matrix dimension for which values are written into the cells.
pub const MAC_VALUES_MAX: usize = 15;

/// White-to-dark-blue colour for a MAC value t in [0, 1] (clamped; NaN gives grey).
pub fn mac_colormap(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] =
        [(255.0, 255.0, 255.0), (198.0, 219.0, 239.0), (107.0, 174.0, 214.0), (33.0, 113.0, 181.0), (8.0, 40.0, 95.0)];
    if !t.is_finite() {
        return RGBColor(170, 170, 170);
    }
    let x = t.clamp(0.0, 1.0) * (A.len() - 1) as f64;
    let i = (x.floor() as usize).min(A.len() - 2);
    let u = x - i as f64;
    let l = |a: f64, b: f64| (a + u * (b - a)).round() as u8;
    RGBColor(l(A[i].0, A[i + 1].0), l(A[i].1, A[i + 1].1), l(A[i].2, A[i + 1].2))
}

fn bad(msg: String) -> anyhow::Error {
    InputError::Entity(format!("MAC matrix plot: {msg}")).into()
}

/// Rough pixel width of `s` at font size `px` (DejaVu Sans averages ~0.5 em per character).
fn text_px(s: &str, px: u32) -> u32 {
    (s.chars().count() as f64 * 0.5 * px as f64).ceil() as u32
}

/// Draw the MAC matrix `mac[row][col]` to the PNG `path`. Rows are labelled with `row_labels`
/// and named `row_axis` (left), columns with `col_labels` and `col_axis` (bottom). Errors on
/// empty or ragged input and on label counts that do not match the matrix.
pub fn plot_mac_matrix(
    mac: &[Vec<f64>],
    row_labels: &[String],
    col_labels: &[String],
    row_axis: &str,
    col_axis: &str,
    title: &str,
    path: &Path,
) -> anyhow::Result<()> {
    let nr = mac.len();
    let nc = mac.first().map(|r| r.len()).unwrap_or(0);
    if nr == 0 || nc == 0 {
        return Err(bad("the matrix is empty".into()));
    }
    if let Some((i, r)) = mac.iter().enumerate().find(|(_, r)| r.len() != nc) {
        return Err(bad(format!("row {i} has {} columns, row 0 has {nc}", r.len())));
    }
    if row_labels.len() != nr {
        return Err(bad(format!("{} row labels for {nr} rows", row_labels.len())));
    }
    if col_labels.len() != nc {
        return Err(bad(format!("{} column labels for {nc} columns", col_labels.len())));
    }

    // Square cells: the picture is sized from the cell size and the label lengths.
    let cell = (720 / nr.max(nc) as u32).clamp(16, 140);
    let label_px = if nr.max(nc) > 30 { 13 } else { 18 };
    let row_w = row_labels.iter().map(|s| text_px(s, label_px)).max().unwrap_or(0).clamp(10, 320);
    let col_w = col_labels.iter().map(|s| text_px(s, label_px)).max().unwrap_or(0).clamp(10, 320);
    // Column labels wider than a cell are written vertically.
    let rotate = col_w + 6 > cell;
    let bottom = if rotate { col_w + 16 } else { label_px + 16 } + 34;
    let left = row_w + 16 + 40;
    let (caption, margin, bar_w) = (50u32, 20u32, 150u32);
    // Exact sizes (title area split off by hand) keep the cells square.
    let width = 2 * margin + left + nc as u32 * cell + bar_w;
    let height = caption + 2 * margin + nr as u32 * cell + bottom;
    let show_values = nr <= MAC_VALUES_MAX && nc <= MAC_VALUES_MAX;
    let value_px = ((cell as f64 / 3.4) as u32).clamp(9, 22);

    render_png(path, (width, height), |root| {
        let (main, bar) = root.split_horizontally(width - bar_w);
        let (head, main) = main.split_vertically(caption);
        head.draw(&Text::new(
            title.to_string(),
            ((margin + left) as i32, (caption / 2) as i32 + 5),
            TextStyle::from((FONT, 28).into_font()).pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        let mut ch = ChartBuilder::on(&main)
            .margin(margin)
            .x_label_area_size(bottom)
            .y_label_area_size(left)
            .build_cartesian_2d(0.0..nc as f64, 0.0..nr as f64)?;
        ch.configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc(col_axis)
            .y_desc(row_axis)
            .axis_desc_style((FONT, 22))
            .draw()?;
        // Row 0 at the top, as the matrix is written.
        let y_of = |r: usize| (nr - 1 - r) as f64;
        let mut cells = Vec::with_capacity(nr * nc);
        for (r, row) in mac.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                let (x, y) = (c as f64, y_of(r));
                cells.push(Rectangle::new([(x, y), (x + 1.0, y + 1.0)], mac_colormap(v).filled()));
                cells.push(Rectangle::new([(x, y), (x + 1.0, y + 1.0)], RGBColor(200, 200, 200).stroke_width(1)));
            }
        }
        ch.draw_series(cells)?;
        if show_values {
            let mut texts = Vec::with_capacity(nr * nc);
            for (r, row) in mac.iter().enumerate() {
                for (c, &v) in row.iter().enumerate() {
                    let col: &'static RGBColor = if v.is_finite() && v > 0.55 { &WHITE } else { &BLACK };
                    let s = if v.is_finite() { format!("{v:.2}") } else { "NaN".into() };
                    let style =
                        TextStyle::from((FONT, value_px).into_font()).color(col).pos(Pos::new(HPos::Center, VPos::Center));
                    texts.push(Text::new(s, (c as f64 + 0.5, y_of(r) + 0.5), style));
                }
            }
            ch.draw_series(texts)?;
        }
        // Axis labels at the cell centres (the chart's own ticks would not land there).
        let rstyle = TextStyle::from((FONT, label_px).into_font()).pos(Pos::new(HPos::Right, VPos::Center));
        ch.draw_series(row_labels.iter().enumerate().map(|(r, s)| {
            EmptyElement::at((0.0, y_of(r) + 0.5)) + Text::new(s.clone(), (-8, 0), rstyle.clone())
        }))?;
        let cstyle = if rotate {
            TextStyle::from((FONT, label_px).into_font().transform(FontTransform::Rotate270))
                .pos(Pos::new(HPos::Right, VPos::Center))
        } else {
            TextStyle::from((FONT, label_px).into_font()).pos(Pos::new(HPos::Center, VPos::Top))
        };
        ch.draw_series(col_labels.iter().enumerate().map(|(c, s)| {
            EmptyElement::at((c as f64 + 0.5, 0.0)) + Text::new(s.clone(), (0, 8), cstyle.clone())
        }))?;

        // Colour bar 0..1.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(caption + margin)
            .margin_bottom(bottom + margin)
            .margin_right(10)
            .margin_left(10)
            .y_label_area_size(0)
            .right_y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("MAC")
            .y_labels(6)
            .label_style((FONT, 18))
            .axis_desc_style((FONT, 20))
            .draw()?;
        let steps = 100;
        cb.draw_series((0..steps).map(|s| {
            let a = s as f64 / steps as f64;
            Rectangle::new([(0.0, a), (1.0, a + 1.0 / steps as f64)], mac_colormap(a + 0.5 / steps as f64).filled())
        }))?;
        Ok(())
    })
}
