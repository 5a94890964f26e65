//! PNGs of a diagnosis: the gap per mode before and after, and the ranking of candidate sets.

use super::Diagnosis;
use crate::plot::{FONT, render_png};
use plotters::prelude::*;
use std::path::Path;

/// Write `gap.png` and `ranking.png` into `dir`.
pub fn write_plots(d: &Diagnosis, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("creating {}: {e}", dir.display()))?;
    gap_plot(d, &dir.join("gap.png"))?;
    ranking_plot(d, &dir.join("ranking.png"))
}

fn gap_plot(d: &Diagnosis, path: &Path) -> anyhow::Result<()> {
    let before: Vec<f64> = d.where_.iter().map(|r| r.error_pct).collect();
    let after = &d.diagnosis.errors_after_pct;
    let n = before.len().max(1);
    let ymax = before.iter().chain(after.iter()).fold(0.5f64, |a, x| a.max(x.abs())) * 1.15;
    let title = if d.diagnosis.effects.is_empty() {
        format!("{}: frequency gap (no unmodelled effect found)", d.part)
    } else {
        format!("{}: gap before / after {}", d.part, d.diagnosis.effects.iter().map(|e| e.name.as_str()).collect::<Vec<_>>().join(" + "))
    };
    let labels: Vec<String> = d.where_.iter().map(|r| format!("{} #{}", &r.kind[..r.kind.len().min(4)], r.order)).collect();
    render_png(path, (900, 500), |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), -ymax..ymax)?;
        chart
            .configure_mesh()
            .y_desc("(model - measured)/measured [%]")
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 { labels.get(i as usize).cloned().unwrap_or_default() } else { String::new() }
            })
            .label_style((FONT, 12))
            .draw()?;
        chart
            .draw_series(before.iter().enumerate().map(|(i, &e)| Rectangle::new([(i as f64 - 0.38, 0.0), (i as f64 - 0.02, e)], RGBColor(200, 80, 60).filled())))?
            .label("before (nominal)")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], RGBColor(200, 80, 60).filled()));
        chart
            .draw_series(after.iter().enumerate().map(|(i, &e)| Rectangle::new([(i as f64 + 0.02, 0.0), (i as f64 + 0.38, e)], RGBColor(40, 110, 180).filled())))?
            .label("after (with the diagnosed effects)")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], RGBColor(40, 110, 180).filled()));
        let band = d.noise_pct;
        chart.draw_series(std::iter::once(Rectangle::new([(-0.5, -band), (n as f64 - 0.5, band)], RGBColor(120, 120, 120).mix(0.15).filled())))?;
        chart.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).label_font((FONT, 13)).draw()?;
        Ok(())
    })
}

fn ranking_plot(d: &Diagnosis, path: &Path) -> anyhow::Result<()> {
    let rows: Vec<(String, f64)> = d.ranking.iter().take(12).map(|r| (if r.effects.is_empty() { "none".into() } else { r.effects.join(" + ") }, r.score)).collect();
    let n = rows.len().max(1);
    let lo = rows.iter().fold(0.0f64, |a, r| a.min(r.1));
    let hi = rows.iter().fold(1.0f64, |a, r| a.max(r.1)) * 1.1;
    render_png(path, (900, 60 + 34 * n as u32), |root| {
        let (left, right) = root.split_horizontally(330);
        for (i, (name, _)) in rows.iter().enumerate() {
            left.draw(&Text::new(name.clone(), (8, 42 + 34 * i as i32), (FONT, 14)))?;
        }
        let mut chart = ChartBuilder::on(&right)
            .caption("ranking: information criterion (lower is better)", (FONT, 16))
            .margin(8)
            .x_label_area_size(30)
            .build_cartesian_2d(lo.min(0.0)..hi, 0f64..n as f64)?;
        chart.configure_mesh().disable_y_mesh().y_labels(0).label_style((FONT, 12)).draw()?;
        chart.draw_series(rows.iter().enumerate().map(|(i, (_, s))| {
            let y = n as f64 - i as f64;
            let c = if i == 0 { RGBColor(40, 110, 180) } else { RGBColor(150, 150, 150) };
            Rectangle::new([(0.0, y - 0.85), (*s, y - 0.15)], c.filled())
        }))?;
        Ok(())
    })
}
