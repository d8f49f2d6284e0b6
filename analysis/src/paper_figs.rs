//! The paper's comparison figures for `swarm compare --plot`, from the reference simulation's
//! trace (`swarm sim --trace` rows at control ticks):
//!
//! * `compare_snapshots` — original (left) and robust (right) at the same three instants: the
//!   tube, each robot's trajectory so far and its safety circle r_s, a legend per robot;
//! * `compare_drift_velocity` — one robot's odometry drift ‖p̂ − p‖ and velocity error
//!   ‖v − v_c‖ over time, both controllers.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use swarm_runtime::model::tube::CurveTube;

use super::plot::{de, extent, legend_strip, render, robot_color, thin, tick, tube_lines, Figure, FONT, LEGEND_W};
use super::PlotError;

/// One run's robots at the control ticks, parsed from a trace.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    /// Tick times (s).
    pub t: Vec<f64>,
    /// p\[k\]\[i\], p_hat\[k\]\[i\], v\[k\]\[i\], v_c\[k\]\[i\] (m, m/s).
    pub p: Vec<Vec<[f64; 2]>>,
    pub p_hat: Vec<Vec<[f64; 2]>>,
    pub v: Vec<Vec<[f64; 2]>>,
    pub v_c: Vec<Vec<[f64; 2]>>,
}

impl Track {
    /// Parses trace rows `t,robot,active,px,py,vx,vy,px_hat,py_hat,vx_hat,vy_hat,vcx,vcy,…`
    /// (the header line is skipped); rows of one tick are consecutive.
    pub fn from_trace(text: &str) -> Self {
        let mut tr = Track::default();
        for line in text.lines().skip(1) {
            let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
            if f.len() < 13 {
                continue;
            }
            if tr.t.last() != Some(&f[0]) {
                tr.t.push(f[0]);
                for v in [&mut tr.p, &mut tr.p_hat, &mut tr.v, &mut tr.v_c] {
                    v.push(Vec::new());
                }
            }
            let k = tr.t.len() - 1;
            tr.p[k].push([f[3], f[4]]);
            tr.v[k].push([f[5], f[6]]);
            tr.p_hat[k].push([f[7], f[8]]);
            tr.v_c[k].push([f[11], f[12]]);
        }
        tr
    }

    fn robots(&self) -> usize {
        self.p.first().map_or(0, Vec::len)
    }

    /// Index of the last tick at or before `t_s`.
    fn at(&self, t_s: f64) -> usize {
        self.t.partition_point(|&t| t <= t_s).saturating_sub(1)
    }
}

/// The side-by-side snapshot figure.
pub struct SideBySide<'a> {
    pub original: &'a Track,
    pub robust: &'a Track,
    pub tube: &'a CurveTube,
    pub r_s: f64,
    pub at_s: [f64; 3],
    pub title: String,
}

const PANEL_W: u32 = 760;

impl SideBySide<'_> {
    /// Instants at 1/6, 1/2 and 5/6 of the shorter run.
    pub fn default_times(a: &Track, b: &Track) -> [f64; 3] {
        let end = a.t.last().copied().unwrap_or(0.0).min(b.t.last().copied().unwrap_or(0.0));
        [end / 6.0, end / 2.0, end * 5.0 / 6.0]
    }

    fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let lines = tube_lines(self.tube);
        let pts = lines.iter().flatten().copied();
        let (x, y): (Vec<f64>, Vec<f64>) = pts.unzip();
        let (mx, my) = (extent(x.into_iter()), extent(y.into_iter()));
        let m = self.r_s + 0.2;
        ((mx.0 - m, mx.1 + m), (my.0 - m, my.1 + m))
    }

    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        tr: &Track,
        t_s: f64,
        name: &str,
    ) -> Result<(), PlotError> {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let k = tr.at(t_s);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name} · t = {:.1} s", tr.t.get(k).copied().unwrap_or(0.0)), (FONT, 18))
            .margin(6)
            .x_label_area_size(26)
            .y_label_area_size(44)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(de)?;
        let (xs, ys) = (x1 - x0, y1 - y0);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_label_formatter(&|v| tick(*v, xs))
            .y_label_formatter(&|v| tick(*v, ys))
            .label_style((FONT, 13))
            .draw()
            .map_err(de)?;
        let lines = tube_lines(self.tube);
        let grey = RGBColor(90, 90, 90);
        for l in &lines[..2] {
            chart.draw_series(LineSeries::new(l.iter().copied(), grey.stroke_width(2))).map_err(de)?;
        }
        for i in 0..tr.robots() {
            let c = robot_color(i);
            let traj: Vec<(f64, f64)> = tr.p[..=k].iter().map(|p| (p[i][0], p[i][1])).collect();
            chart.draw_series(LineSeries::new(thin(traj, 1500), c.mix(0.8).stroke_width(1))).map_err(de)?;
            let [px, py] = tr.p[k][i];
            let circle: Vec<(f64, f64)> = (0..=40)
                .map(|j| {
                    let a = j as f64 / 40.0 * std::f64::consts::TAU;
                    (px + self.r_s * a.cos(), py + self.r_s * a.sin())
                })
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(circle.clone(), c.mix(0.3).filled()))).map_err(de)?;
            chart.draw_series(LineSeries::new(circle, c.stroke_width(2))).map_err(de)?;
        }
        Ok(())
    }
}

impl Figure for SideBySide<'_> {
    fn size(&self) -> (u32, u32) {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let panel_h = ((PANEL_W as f64 - 60.0) * (y1 - y0) / (x1 - x0) + 50.0).clamp(160.0, 700.0) as u32;
        (2 * PANEL_W + LEGEND_W, 50 + 3 * panel_h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let root = root.titled(&self.title, (FONT, 22)).map_err(de)?;
        let (panels, legend) = root.split_horizontally(2 * PANEL_W);
        let n = self.original.robots().max(self.robust.robots());
        let entries: Vec<_> = (0..n).map(|i| (format!("robot {i}"), robot_color(i))).collect();
        legend_strip(&legend, &entries)?;
        let cells = panels.split_evenly((3, 2));
        for (row, &t) in self.at_s.iter().enumerate() {
            self.panel(&cells[2 * row], self.original, t, "original")?;
            self.panel(&cells[2 * row + 1], self.robust, t, "robust")?;
        }
        Ok(())
    }
}

/// A figure of robot i at tick k of a track.
type Measure = fn(&Track, usize, usize) -> f64;

fn drift(t: &Track, k: usize, i: usize) -> f64 {
    (t.p_hat[k][i][0] - t.p[k][i][0]).hypot(t.p_hat[k][i][1] - t.p[k][i][1])
}

fn velocity_error(t: &Track, k: usize, i: usize) -> f64 {
    (t.v[k][i][0] - t.v_c[k][i][0]).hypot(t.v[k][i][1] - t.v_c[k][i][1])
}

/// One robot's drift and velocity error, both controllers.
pub struct DriftVelocity<'a> {
    pub original: &'a Track,
    pub robust: &'a Track,
    pub robot: usize,
    pub title: String,
}

fn series(tr: &Track, robot: usize, f: Measure) -> Vec<(f64, f64)> {
    (0..tr.t.len()).filter(|&k| robot < tr.p[k].len()).map(|k| (tr.t[k], f(tr, k, robot))).collect()
}

impl Figure for DriftVelocity<'_> {
    fn size(&self) -> (u32, u32) {
        (1400 + LEGEND_W, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let root = root.titled(&self.title, (FONT, 22)).map_err(de)?;
        let (charts, legend) = root.split_horizontally(1400);
        let (red, blue) = (RGBColor(220, 50, 50), RGBColor(30, 110, 210));
        legend_strip(&legend, &[("original".into(), red), ("robust".into(), blue)])?;
        let note = (FONT, 14).into_font().color(&RGBColor(80, 80, 80));
        legend.draw_text("same noise seed:", &note, (8, 130)).map_err(de)?;
        legend.draw_text("the drifts coincide", &note, (8, 150)).map_err(de)?;
        let i = self.robot;
        let rows = charts.split_evenly((2, 1));
        let plots: [(&str, Measure); 2] =
            [("drift ‖p̂ − p‖ (m)", drift), ("velocity error ‖v − v_c‖ (m/s)", velocity_error)];
        for (area, (desc, f)) in rows.iter().zip(plots) {
            let lines = [(series(self.original, i, f), red), (series(self.robust, i, f), blue)];
            let (x0, x1) = extent(lines.iter().flat_map(|l| l.0.iter().map(|p| p.0)));
            let (y0, y1) = extent(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)));
            let (xs, ys) = (x1 - x0, y1 - y0);
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .y_desc(desc)
                .x_label_formatter(&|v| tick(*v, xs))
                .y_label_formatter(&|v| tick(*v, ys))
                .label_style((FONT, 15))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(de)?;
            // 1 px lines: thick polylines of noisy data grow miter spikes at sharp turns; the
            // original first, since both runs share the noise streams (the drift
            // lines coincide)
            for ((pts, c), w) in lines.into_iter().zip([1, 1]) {
                chart.draw_series(LineSeries::new(thin(pts, 4000), c.stroke_width(w))).map_err(de)?;
            }
        }
        Ok(())
    }
}

/// Draws both figures into `out`; returns the files written.
pub fn plot_paper_figures(
    original: &Track,
    robust: &Track,
    tube: &CurveTube,
    r_s: f64,
    title: &str,
    out: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    let at_s = SideBySide::default_times(original, robust);
    let fig = SideBySide { original, robust, tube, r_s, at_s, title: format!("original vs robust — {title}") };
    let mut files = render(&fig, &out.join("compare_snapshots"))?;
    let fig =
        DriftVelocity { original, robust, robot: 0, title: format!("robot 0: drift and velocity error — {title}") };
    files.extend(render(&fig, &out.join("compare_drift_velocity"))?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trace_parses_into_ticks_and_robots() {
        let text = "header\n0.02,0,1,1,2,0,0,1.1,2,0,0,0.5,0,0,0,0.3\n0.02,1,1,3,4,0,0,3,4,0,0,0,0,0,0,0.3\n0.04,0,1,1.5,2,1,0,1.5,2,1,0,1,0,0,0,0.3\n0.04,1,1,3,4,0,0,3,4,0,0,0,0,0,0,0.3\n";
        let t = Track::from_trace(text);
        assert_eq!(t.t, [0.02, 0.04]);
        assert_eq!(t.robots(), 2);
        assert_eq!((t.p[1][0], t.p_hat[0][0], t.v_c[0][0]), ([1.5, 2.0], [1.1, 2.0], [0.5, 0.0]));
        assert_eq!(t.at(0.03), 0);
        assert_eq!(t.at(1.0), 1);
    }

    #[test]
    fn ticks_are_never_negative_zero() {
        assert_eq!(tick(-0.00001, 0.05), "0.0000");
        assert_eq!(tick(-0.0, 1.0), "0.00");
        assert_eq!(tick(-0.02, 0.05), "-0.0200");
        assert_eq!(tick(12.0, 30.0), "12.0");
    }
}
