//! PNG plots through plotters, with an embedded font so text renders on a bare machine.
//!
//! Every plot is drawn to a temporary file beside the target and renamed when complete,
//! so a failed plot never leaves a half-written PNG.

pub mod campbell;
pub mod mac_matrix;
pub mod mode_shape;
pub mod signal_plots;

use std::path::{Path, PathBuf};
use std::sync::Once;

/// The embedded font family name used by all plots.
pub const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Register the embedded DejaVu Sans as the "sans-serif" family (idempotent).
pub fn ensure_font() {
    REGISTER.call_once(|| {
        for style in [
            plotters::style::FontStyle::Normal,
            plotters::style::FontStyle::Bold,
            plotters::style::FontStyle::Italic,
            plotters::style::FontStyle::Oblique,
        ] {
            // The font is compiled in; failure would be a build defect, so report and go on.
            if plotters::style::register_font(FONT, style, FONT_BYTES).is_err() {
                eprintln!("warning: embedded font could not be registered");
            }
        }
    });
}

/// A temporary path beside `path` for drawing before the atomic rename.
pub(crate) fn temp_png_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
    let stem = name.trim_end_matches(".png");
    path.with_file_name(format!(".{stem}.tmp{}.png", crate::atomic_write::unique_suffix()))
}

/// Draw into a temporary PNG with `draw`, then rename it to `path`.
pub fn render_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(
        plotters::drawing::DrawingArea<plotters::prelude::BitMapBackend, plotters::coord::Shift>,
    ) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    ensure_font();
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)?;
        }
    }
    let tmp = temp_png_path(path);
    let result = (|| {
        {
            let root = BitMapBackend::new(&tmp, size).into_drawing_area();
            root.fill(&WHITE)?;
            draw(root.clone())?;
            root.present()?;
        }
        std::fs::rename(&tmp, path)?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|e: anyhow::Error| anyhow::anyhow!("writing {}: {e}", path.display()))
}
