//! The figure of a sweep: a heat map of a metric over two parameters (mean over seeds, value
//! printed in each cell) or, with one parameter, a line.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::plot::Figure;
use super::PlotError;

/// A metric over one or two swept parameters.
pub struct SweepFigure {
    pub title: String,
    pub metric: String,
    pub x_key: String,
    pub y_key: Option<String>,
    /// (x value, y value, mean, runs), from `sweep::grid`.
    pub cells: Vec<(String, String, f64, usize)>,
}

fn de<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError::Draw(format!("{e:?}"))
}

fn distinct(it: impl Iterator<Item = String>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for v in it {
        if !out.contains(&v) {
            out.push(v);
        }
    }
    out
}

/// Blue (low) → yellow (high).
fn heat(f: f64) -> RGBColor {
    if !f.is_finite() {
        return RGBColor(200, 200, 200);
    }
    let f = f.clamp(0.0, 1.0);
    RGBColor((40.0 + 215.0 * f) as u8, (60.0 + 170.0 * f) as u8, (160.0 - 120.0 * f) as u8)
}

impl SweepFigure {
    fn draw_heat<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, y_key: &str) -> Result<(), PlotError> {
        let xs = distinct(self.cells.iter().map(|c| c.0.clone()));
        let ys = distinct(self.cells.iter().map(|c| c.1.clone()));
        let finite: Vec<f64> = self.cells.iter().map(|c| c.2).filter(|v| v.is_finite()).collect();
        let lo = finite.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = finite.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..xs.len() as f64, 0.0..ys.len() as f64)
            .map_err(de)?;
        let (xl, yl) = (xs.clone(), ys.clone());
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.x_key)
            .y_desc(y_key)
            .x_labels(xs.len() * 2 + 1)
            .y_labels(ys.len() * 2 + 1)
            .x_label_formatter(&|v| label(&xl, *v))
            .y_label_formatter(&|v| label(&yl, *v))
            .draw()
            .map_err(de)?;
        for (x, y, v, _) in &self.cells {
            let i = xs.iter().position(|a| a == x).unwrap_or(0) as f64;
            let j = ys.iter().position(|a| a == y).unwrap_or(0) as f64;
            let f = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
            chart
                .draw_series(std::iter::once(Rectangle::new([(i, j), (i + 1.0, j + 1.0)], heat(f).filled())))
                .map_err(de)?;
            let text = if v.is_finite() { format!("{v:.3}") } else { "—".into() };
            chart
                .draw_series(std::iter::once(Text::new(text, (i + 0.3, j + 0.6), ("sans-serif", 14).into_font())))
                .map_err(de)?;
        }
        Ok(())
    }

    fn draw_line<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let xs = distinct(self.cells.iter().map(|c| c.0.clone()));
        let pts: Vec<(f64, f64)> = self
            .cells
            .iter()
            .map(|c| (xs.iter().position(|a| a == &c.0).unwrap_or(0) as f64 + 0.5, c.2))
            .filter(|p| p.1.is_finite())
            .collect();
        let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min).min(0.0);
        let hi = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max).max(lo + 1e-9);
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..xs.len() as f64, lo..hi * 1.05)
            .map_err(de)?;
        let xl = xs.clone();
        chart
            .configure_mesh()
            .x_desc(&self.x_key)
            .y_desc(&self.metric)
            .x_labels(xs.len() * 2 + 1)
            .x_label_formatter(&|v| label(&xl, *v))
            .draw()
            .map_err(de)?;
        chart.draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(2))).map_err(de)?;
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, BLUE.filled()))).map_err(de)?;
        Ok(())
    }
}

/// The category label at a cell centre (k + 0.5), empty elsewhere.
fn label(values: &[String], v: f64) -> String {
    let k = v - 0.5;
    if (k - k.round()).abs() < 1e-6 && k >= 0.0 {
        values.get(k.round() as usize).cloned().unwrap_or_default()
    } else {
        String::new()
    }
}

impl Figure for SweepFigure {
    fn size(&self) -> (u32, u32) {
        (900, 600)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        match &self.y_key {
            Some(y) => self.draw_heat(root, y),
            None => self.draw_line(root),
        }
    }
}
