//! `swarm plot --compare RUN_A RUN_B`: two recordings in one set of figures — both runs'
//! trajectories over the tube (A solid, B dashed, each robot in its colour), d_t,all of both, and
//! the command difference over time: per robot ‖a_c(B) − a_c(A)‖ of the commands of the same
//! control tick (paired by their sample time, the tick they are for).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use swarm_record::Recording;
use swarm_runtime::model::tube::CurveTube;
use swarm_runtime::report::FileError;

use super::data::RunData;
use super::figures::{draw_tube, extent, legend_strip, thin, tube_lines, TimeSeries, LEGEND_W};
use super::render::{de, render, robot_color, Figure, FONT};
use crate::PlotError;

/// Per robot, ‖a_c(B) − a_c(A)‖ (m/s²) at every control tick both recordings have a command of.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CommandDifference {
    /// per\[i\]: (tick time s, difference) of robot i, in tick order.
    pub per: Vec<Vec<(f64, f64)>>,
    /// Commands of A whose tick has no command of B, and the other way round.
    pub only_a: usize,
    pub only_b: usize,
    /// The largest difference: (value, robot, tick time s), if any tick was paired.
    pub max: Option<(f64, usize, f64)>,
}

impl CommandDifference {
    /// Pairs the two recordings' commands robot by robot (robots both have).
    pub fn new(a: &Recording, b: &Recording) -> Self {
        let mut d = CommandDifference::default();
        for i in 0..a.robots().min(b.robots()) {
            let none = Vec::new();
            let (ca, cb) = (a.commands.get(i).unwrap_or(&none), b.commands.get(i).unwrap_or(&none));
            let of_b: HashMap<u64, [f64; 2]> = cb.iter().map(|c| (c.header.sample_time_ns, c.a_c)).collect();
            let mut pts = Vec::with_capacity(ca.len());
            for c in ca {
                let Some(ab) = of_b.get(&c.header.sample_time_ns) else {
                    d.only_a += 1;
                    continue;
                };
                let t = c.header.sample_time_ns as f64 * 1e-9;
                let v = (ab[0] - c.a_c[0]).hypot(ab[1] - c.a_c[1]);
                if d.max.is_none_or(|m| v > m.0) {
                    d.max = Some((v, i, t));
                }
                pts.push((t, v));
            }
            d.only_b += cb.len() - pts.len();
            d.per.push(pts);
        }
        d
    }
}

/// Both runs' trajectories over the tube of A.
pub struct Overlay<'a> {
    pub a: &'a RunData,
    pub b: &'a RunData,
    pub tube: &'a CurveTube,
    /// The legend's names of A and B.
    pub names: [String; 2],
}

impl Overlay<'_> {
    fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let lines = tube_lines(self.tube);
        let pts = self.a.positions.iter().chain(&self.b.positions).flatten().map(|p| (p[0], p[1]));
        let all: Vec<(f64, f64)> = lines.iter().flatten().copied().chain(pts).collect();
        let (x0, x1) = extent(all.iter().map(|p| p.0));
        let (y0, y1) = extent(all.iter().map(|p| p.1));
        let m = self.a.r_s;
        ((x0 - m, x1 + m), (y0 - m, y1 + m))
    }
}

/// A trajectory of robot `i`, thinned to at most ~3000 points.
fn trajectory(d: &RunData, i: usize) -> Vec<(f64, f64)> {
    thin(d.positions.iter().filter_map(|p| p.get(i)).map(|p| (p[0], p[1])).collect(), 3000)
}

const W: u32 = 1400;

impl Figure for Overlay<'_> {
    fn size(&self) -> (u32, u32) {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let h = ((W as f64 - 130.0) * (y1 - y0) / (x1 - x0) + 120.0).clamp(300.0, 1400.0);
        (W + LEGEND_W, h as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        let ((x0, x1), (y0, y1)) = self.bounds();
        let (area, legend) = root.split_horizontally(W);
        let n = self.a.positions.first().map_or(0, Vec::len).max(self.b.positions.first().map_or(0, Vec::len));
        let mut entries = vec![
            (format!("A (solid): {}", self.names[0]), RGBColor(40, 40, 40)),
            (format!("B (dashed): {}", self.names[1]), RGBColor(150, 150, 150)),
        ];
        entries.extend((0..n).map(|i| (format!("robot {i}"), robot_color(i))));
        legend_strip(&legend, &entries)?;
        let mut chart = ChartBuilder::on(&area)
            .caption("Trajectories — A solid, B dashed", (FONT, 24))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(de)?;
        draw_tube(&mut chart, &tube_lines(self.tube))?;
        for i in 0..n {
            let c = robot_color(i);
            chart.draw_series(LineSeries::new(trajectory(self.a, i), c.stroke_width(2))).map_err(de)?;
            let style: ShapeStyle = c.mix(0.7).stroke_width(2);
            chart.draw_series(DashedLineSeries::new(trajectory(self.b, i), 6, 5, style)).map_err(de)?;
        }
        Ok(())
    }
}

/// Draws the comparison figures of A and B into `out` (`compare_trajectories`, `compare_dt_all`,
/// `compare_command`, each PNG and SVG); returns the files written.
pub fn plot_overlay(
    (a, rec_a): (&RunData, &Recording),
    (b, rec_b): (&RunData, &Recording),
    tube: &CurveTube,
    names: [String; 2],
    out: &Path,
) -> Result<(Vec<PathBuf>, CommandDifference), PlotError> {
    std::fs::create_dir_all(out).map_err(FileError::to("cannot create", out))?;
    let mut files = render(&Overlay { a, b, tube, names: names.clone() }, &out.join("compare_trajectories"))?;
    let dt = |d: &RunData| -> Vec<(f64, f64)> {
        d.dt_all.iter().enumerate().map(|(k, &v)| (d.t.get(k + 1).copied().unwrap_or(0.0), v)).collect()
    };
    let label =
        |which: &str, name: &str, d: &RunData| format!("{which} {name} (∫ {:.4} m·s)", d.summary.dt_all_integral);
    let fig = TimeSeries {
        title: format!("d_t,all — A: {} · B: {}", a.title, b.title),
        y_desc: "d_t,all (m)".into(),
        lines: vec![
            (label("A", &names[0], a), RGBColor(220, 50, 50), dt(a)),
            (label("B", &names[1], b), RGBColor(30, 110, 210), dt(b)),
        ],
        note: None,
    };
    files.extend(render(&fig, &out.join("compare_dt_all"))?);
    let diff = CommandDifference::new(rec_a, rec_b);
    let note = match diff.max {
        Some((v, i, t)) => format!(
            "largest ‖Δa_c‖ = {v:.6} m/s² (robot {i}, t = {t:.3} s); commands of A without a tick of B: {}, of B without A: {}",
            diff.only_a, diff.only_b
        ),
        None => "no control tick has a command in both recordings".into(),
    };
    let lines = diff.per.iter().enumerate().map(|(i, p)| (format!("robot {i}"), robot_color(i), p.clone())).collect();
    let fig = TimeSeries {
        title: "command difference ‖a_c(B) − a_c(A)‖ per control tick".into(),
        y_desc: "‖Δa_c‖ (m/s²)".into(),
        lines,
        note: Some(&note),
    };
    files.extend(render(&fig, &out.join("compare_command"))?);
    Ok((files, diff))
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::{Command, Header};

    fn cmd(t_ms: u64, ax: f64) -> Command {
        Command {
            header: Header { sample_time_ns: t_ms * 1_000_000, ..Default::default() },
            a_c: [ax, 0.0],
            ..Default::default()
        }
    }

    #[test]
    fn commands_pair_by_tick_and_the_largest_difference_is_named() {
        let mut a = Recording::default();
        let mut b = Recording::default();
        for r in [&mut a, &mut b] {
            r.metadata.insert("swarm".into(), [("robots".to_string(), "2".to_string())].into());
        }
        a.commands = vec![vec![cmd(0, 1.0), cmd(20, 1.0), cmd(40, 1.0)], vec![cmd(0, 0.0)]];
        b.commands = vec![vec![cmd(0, 1.0), cmd(40, 4.0), cmd(60, 0.0)], vec![cmd(0, -2.0)]];
        let d = CommandDifference::new(&a, &b);
        assert_eq!(d.per[0], vec![(0.0, 0.0), (0.04, 3.0)]);
        assert_eq!(d.per[1], vec![(0.0, 2.0)]);
        assert_eq!((d.only_a, d.only_b), (1, 1));
        assert_eq!(d.max, Some((3.0, 0, 0.04)));
    }
}
