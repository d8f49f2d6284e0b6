//! Drawing any [`Figure`] to PNG and SVG with plotters, and what every figure shares: the
//! embedded font (DejaVu Sans from the `dejavu` crate through plotters' `ab_glyph` backend, so no
//! system font is needed), robot colours.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::PlotError;

pub(crate) const FONT: &str = "sans-serif";

/// Registers the embedded font (once per process).
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let ok = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok();
        assert!(ok, "the embedded DejaVu Sans font did not load");
    });
}

/// A figure that can draw itself on any plotters backend.
pub trait Figure {
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draws on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError>;
}

pub(crate) fn de<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError::Draw(format!("{e:?}"))
}

/// Writes `fig` as `<base>.png` and `<base>.svg`; returns both paths.
pub fn render(fig: &impl Figure, base: &Path) -> Result<Vec<PathBuf>, PlotError> {
    register_fonts();
    let png = base.with_extension("png");
    let svg = base.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(de)?;
        fig.draw(&root)?;
        root.present().map_err(|e| PlotError::Present { path: png.clone(), detail: format!("{e:?}") })?;
    }
    {
        let root = SVGBackend::new(&svg, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(de)?;
        fig.draw(&root)?;
        root.present().map_err(|e| PlotError::Present { path: svg.clone(), detail: format!("{e:?}") })?;
    }
    Ok(vec![png, svg])
}

pub(crate) fn robot_color(i: usize) -> RGBColor {
    let c = Palette99::pick(i).to_rgba();
    RGBColor(c.0, c.1, c.2)
}
