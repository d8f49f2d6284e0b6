//! The figures of a run, each a [`Figure`] drawn from data it is given: the snapshots of the tube
//! and robots, time series (d_t,all, drift), latency histograms and CDFs.

use plotters::coord::Shift;
use plotters::prelude::*;
use swarm_runtime::model::tube::CurveTube;
use swarm_runtime::Vector2;

use super::data::RunData;
use super::render::{de, robot_color, Figure, FONT};
use crate::PlotError;

/// Boundary and centre polylines of a tube.
pub(crate) fn tube_lines(tube: &CurveTube) -> [Vec<(f64, f64)>; 3] {
    let len = tube.length();
    let k = ((len / 0.05).ceil() as usize).clamp(200, 20_000);
    let mut out = [Vec::with_capacity(k + 1), Vec::with_capacity(k + 1), Vec::with_capacity(k + 1)];
    for j in 0..=k {
        let s = len * j as f64 / k as f64;
        let (p, nrm, r) = (tube.point(s), tube.normal(s), tube.half_width(s));
        let a: Vector2<f64> = p + nrm * r;
        let b: Vector2<f64> = p - nrm * r;
        out[0].push((a.x, a.y));
        out[1].push((b.x, b.y));
        out[2].push((p.x, p.y));
    }
    out
}

/// A chart in metres on both axes.
pub(crate) type XyChart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

/// The axes of a map in metres, then the tube over them: both boundaries and the generating
/// curve (dashed), from [`tube_lines`].
pub(crate) fn draw_tube<DB: DrawingBackend>(
    chart: &mut XyChart<'_, DB>,
    lines: &[Vec<(f64, f64)>; 3],
) -> Result<(), PlotError> {
    chart.configure_mesh().disable_mesh().x_desc("x (m)").y_desc("y (m)").label_style((FONT, 14)).draw().map_err(de)?;
    let grey = RGBColor(90, 90, 90);
    chart.draw_series(LineSeries::new(lines[0].iter().copied(), grey.stroke_width(2))).map_err(de)?;
    chart.draw_series(LineSeries::new(lines[1].iter().copied(), grey.stroke_width(2))).map_err(de)?;
    let centre = lines[2].iter().copied();
    chart.draw_series(DashedLineSeries::new(centre, 8, 6, RGBColor(170, 170, 170).into())).map_err(de)?;
    Ok(())
}

/// The paper's snapshot figure: three panels at the given truth-sample indices.
pub struct Snapshots<'a> {
    pub data: &'a RunData,
    pub tube: &'a CurveTube,
    pub at: [usize; 3],
}

impl Snapshots<'_> {
    /// Snapshots at 1/6, 1/2 and 5/6 of the recording.
    pub fn default_times(data: &RunData) -> [usize; 3] {
        let last = data.t.len().saturating_sub(1);
        [last / 6, last / 2, last * 5 / 6]
    }

    fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
        let mut ys = xs;
        let lines = tube_lines(self.tube);
        for (x, y) in lines.iter().flatten().copied().chain(self.data.positions.iter().flatten().map(|p| (p[0], p[1])))
        {
            xs = (xs.0.min(x), xs.1.max(x));
            ys = (ys.0.min(y), ys.1.max(y));
        }
        let m = self.data.r_s + 0.3;
        ((xs.0 - m, xs.1 + m), (ys.0 - m, ys.1 + m))
    }
}

const W: u32 = 1600;

impl Figure for Snapshots<'_> {
    fn size(&self) -> (u32, u32) {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let panel_h = ((W as f64 - 90.0) * (y1 - y0) / (x1 - x0) + 70.0).clamp(180.0, 1200.0);
        (W, 60 + 3 * panel_h as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let root = root.titled(&format!("Snapshots — {}", self.data.title), (FONT, 26)).map_err(de)?;
        let panels = root.split_evenly((3, 1));
        let lines = tube_lines(self.tube);
        let d = self.data;
        let n = d.positions.first().map_or(0, Vec::len);
        for (panel, &k) in panels.iter().zip(&self.at) {
            let k = k.min(d.t.len().saturating_sub(1));
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("t = {:.2} s", d.t.get(k).copied().unwrap_or(0.0)), (FONT, 20))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(50)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(de)?;
            draw_tube(&mut chart, &lines)?;
            for i in 0..n {
                let c = robot_color(i);
                // thin the trajectory to at most ~2000 points
                let step = (k / 2000).max(1);
                let traj = d.positions[..=k].iter().step_by(step).map(|p| (p[i][0], p[i][1]));
                chart.draw_series(LineSeries::new(traj, c.mix(0.8).stroke_width(1))).map_err(de)?;
                let [px, py] = d.positions[k][i];
                let circle: Vec<(f64, f64)> = (0..=48)
                    .map(|j| {
                        let a = j as f64 / 48.0 * std::f64::consts::TAU;
                        (px + d.r_s * a.cos(), py + d.r_s * a.sin())
                    })
                    .collect();
                let alpha = if d.active[k][i] { 0.35 } else { 0.12 };
                chart.draw_series(std::iter::once(Polygon::new(circle.clone(), c.mix(alpha).filled()))).map_err(de)?;
                chart.draw_series(LineSeries::new(circle, c.stroke_width(2))).map_err(de)?;
            }
        }
        Ok(())
    }
}

/// One labelled line: (label, colour, points).
pub type Line = (String, RGBColor, Vec<(f64, f64)>);

/// Lines over time on one chart.
pub struct TimeSeries<'a> {
    pub title: String,
    pub y_desc: String,
    pub lines: Vec<Line>,
    pub note: Option<&'a str>,
}

/// An axis tick: as many decimals as the axis span needs, never `-0` or `-0.0`.
pub fn tick(v: f64, span: f64) -> String {
    let decimals = (2.0 - span.abs().max(1e-12).log10().floor()).clamp(0.0, 6.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Width of the legend strip right of a chart (px).
pub(crate) const LEGEND_W: u32 = 340;

/// Draws a legend (colour, label) in its own strip, beside the data, not over it; more than
/// 16 entries end with "…".
pub(crate) fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor)],
) -> Result<(), PlotError> {
    let style = (FONT, 15).into_font().color(&BLACK);
    for (k, (label, c)) in entries.iter().take(16).enumerate() {
        let y = 60 + 24 * k as i32;
        area.draw(&PathElement::new(vec![(8, y), (32, y)], c.stroke_width(3))).map_err(de)?;
        area.draw_text(label, &style, (40, y - 8)).map_err(de)?;
    }
    if entries.len() > 16 {
        area.draw_text(&format!("… {} more", entries.len() - 16), &style, (40, 60 + 24 * 16 - 8)).map_err(de)?;
    }
    Ok(())
}

pub(crate) fn extent(it: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = it.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let m = 0.05 * (hi - lo);
    (lo - m, hi + m)
}

/// Keeps at most `max` points of a line (every k-th).
pub(crate) fn thin(points: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max {
        return points;
    }
    let step = points.len().div_ceil(max);
    let last = *points.last().expect("non-empty");
    let mut v: Vec<_> = points.into_iter().step_by(step).collect();
    if v.last() != Some(&last) {
        v.push(last);
    }
    v
}

impl Figure for TimeSeries<'_> {
    fn size(&self) -> (u32, u32) {
        (1400 + LEGEND_W, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let (x0, x1) = extent(self.lines.iter().flat_map(|l| l.2.iter().map(|p| p.0)));
        let (y0, y1) = extent(self.lines.iter().flat_map(|l| l.2.iter().map(|p| p.1)));
        let (plot_area, legend) = root.split_horizontally(self.size().0 - LEGEND_W);
        legend_strip(&legend, &self.lines.iter().map(|l| (l.0.clone(), l.1)).collect::<Vec<_>>())?;
        let (xs, ys) = (x1 - x0, y1 - y0);
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(&self.title, (FONT, 24))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(self.y_desc.as_str())
            .x_label_formatter(&|v| tick(*v, xs))
            .y_label_formatter(&|v| tick(*v, ys))
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(de)?;
        for (_, c, pts) in &self.lines {
            chart.draw_series(LineSeries::new(thin(pts.clone(), 4000), c.stroke_width(2))).map_err(de)?;
        }
        if let Some(note) = self.note {
            root.draw_text(
                note,
                &(FONT, 15).into_font().color(&RGBColor(80, 80, 80)),
                (100, self.size().1 as i32 - 22),
            )
            .map_err(de)?;
        }
        Ok(())
    }
}

/// Histograms and CDFs of latency samples (µs).
pub struct Latency {
    pub title: String,
    /// (label, colour, samples µs)
    pub sets: Vec<(String, RGBColor, Vec<f64>)>,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i]
}

impl Figure for Latency {
    fn size(&self) -> (u32, u32) {
        (1400, 620)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let root = root.titled(&self.title, (FONT, 24)).map_err(de)?;
        let (left, right) = root.split_horizontally(700);
        let sorted: Vec<(String, RGBColor, Vec<f64>)> = self
            .sets
            .iter()
            .map(|(l, c, v)| {
                let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
                v.sort_by(f64::total_cmp);
                (l.clone(), *c, v)
            })
            .collect();
        // log10 of µs, so that compute (µs) and sensor_to_command (up to ms) share an axis
        let lg = |x: f64| x.max(0.01).log10();
        let (x0, x1) = extent(sorted.iter().flat_map(|s| s.2.iter().map(|&x| lg(x))));
        let bins = 60usize;
        let width = (x1 - x0) / bins as f64;
        let hists: Vec<Vec<f64>> = sorted
            .iter()
            .map(|(_, _, v)| {
                let mut h = vec![0.0; bins];
                for &x in v {
                    let b = (((lg(x) - x0) / width) as usize).min(bins - 1);
                    h[b] += 1.0;
                }
                let n = v.len().max(1) as f64;
                h.iter().map(|c| c / n).collect()
            })
            .collect();
        let ymax = hists.iter().flatten().copied().fold(0.0f64, f64::max).max(1e-3) * 1.1;
        let fmt_us = |v: &f64| {
            let us = 10f64.powf(*v);
            if us >= 1000.0 {
                format!("{:.1} ms", us * 1e-3)
            } else if us >= 10.0 {
                format!("{us:.0} µs")
            } else {
                format!("{us:.1} µs")
            }
        };
        {
            let mut chart = ChartBuilder::on(&left)
                .caption("histogram", (FONT, 18))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, 0.0..ymax)
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc("latency (log scale)")
                .y_desc("fraction of commands")
                .x_label_formatter(&fmt_us)
                .label_style((FONT, 14))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(de)?;
            for ((label, c, _), h) in sorted.iter().zip(&hists) {
                let c = *c;
                chart
                    .draw_series(h.iter().enumerate().map(|(b, &f)| {
                        let xa = x0 + b as f64 * width;
                        Rectangle::new([(xa, 0.0), (xa + width, f)], c.mix(0.45).filled())
                    }))
                    .map_err(de)?
                    .label(label.as_str())
                    .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], c.mix(0.6).filled()));
            }
            chart
                .configure_series_labels()
                .label_font((FONT, 15))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(de)?;
        }
        let mut chart = ChartBuilder::on(&right)
            .caption("CDF", (FONT, 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, 0.0..1.0)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("latency (log scale)")
            .y_desc("fraction ≤ x")
            .x_label_formatter(&fmt_us)
            .label_style((FONT, 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(de)?;
        for (label, c, v) in &sorted {
            let c = *c;
            let n = v.len().max(1) as f64;
            let pts: Vec<(f64, f64)> = v.iter().enumerate().map(|(i, &x)| (lg(x), (i + 1) as f64 / n)).collect();
            let text = format!(
                "{label}: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs (n = {})",
                quantile(v, 0.5),
                quantile(v, 0.99),
                v.last().copied().unwrap_or(f64::NAN),
                v.len()
            );
            chart
                .draw_series(LineSeries::new(thin(pts, 4000), c.stroke_width(2)))
                .map_err(de)?
                .label(text)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(de)?;
        Ok(())
    }
}
