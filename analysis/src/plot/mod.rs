//! Figures of a run (PNG and SVG, with plotters): `swarm plot RUN_DIR` and `swarm compare --plot`.
//!
//! [`data`] takes what the figures show from a recording (no drawing), [`figures`] draws each
//! figure from its data, [`render`] writes a figure as PNG and SVG; this module puts them
//! together for a run and for a comparison.
//!
//! * `snapshots` — the tube (boundaries and generating curve), every robot's trajectory so far
//!   and its safety circle (radius r_s) at three instants (the paper's snapshot figure);
//! * `dt_all` — d_t,all over time, recomputed from the recorded truth with the run metrics;
//! * `drift` — ‖p̂ − p‖ per robot over time (the recorded truth's drift);
//! * `latency` — histogram and CDF of what the command stamps tell: `sensor_to_command` (newest
//!   input's publish → command publish) and `compute` (controller step);
//! * `compare_dt_all` — d_t,all of the original and the robust controller (the paper's
//!   comparison figure);
//! * [`overlay`] — `swarm plot --compare RUN_A RUN_B`: two runs' trajectories, d_t,all and
//!   command difference over time.

pub mod data;
pub mod figures;
pub mod overlay;
pub mod render;

use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use swarm_runtime::model::metrics::Summary;
use swarm_runtime::model::tube::CurveTube;
use swarm_runtime::report::FileError;

pub use data::{metrics_from_recording, sensor_to_command_ns, RunData};
pub(crate) use figures::{extent, legend_strip, thin, tube_lines, LEGEND_W};
pub use figures::{tick, Latency, Snapshots, TimeSeries};
pub use overlay::{plot_overlay, CommandDifference};
pub(crate) use render::{de, robot_color, FONT};
pub use render::{register_fonts, render, Figure};

use crate::PlotError;

/// Draws the four run figures into `out`; returns the files written.
pub fn plot_run(
    data: &RunData,
    tube: &CurveTube,
    out: &Path,
    snapshots: Option<[usize; 3]>,
    mut tick: impl FnMut(&str),
) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(out).map_err(FileError::to("cannot create", out))?;
    let mut files = Vec::new();
    let at = snapshots.unwrap_or_else(|| Snapshots::default_times(data));
    files.extend(render(&Snapshots { data, tube, at }, &out.join("snapshots"))?);
    tick("snapshots");

    let dt: Vec<(f64, f64)> =
        data.dt_all.iter().enumerate().map(|(k, &v)| (data.t.get(k + 1).copied().unwrap_or(0.0), v)).collect();
    let note = format!(
        "∫|d_t,all| dt = {:.4} m·s, min d_t,all = {:.4} m (recomputed from the recorded truth)",
        data.summary.dt_all_integral, data.summary.dt_all_min
    );
    let fig = TimeSeries {
        title: format!("d_t,all over time — {}", data.title),
        y_desc: "d_t,all (m)".into(),
        lines: vec![("d_t,all".into(), RGBColor(200, 40, 40), dt)],
        note: Some(&note),
    };
    files.extend(render(&fig, &out.join("dt_all"))?);
    tick("dt_all");

    let n = data.drift.first().map_or(0, Vec::len);
    let lines = (0..n)
        .map(|i| {
            let pts = data.t.iter().zip(&data.drift).map(|(&t, d)| (t, d[i])).collect();
            (format!("robot {i}"), robot_color(i), pts)
        })
        .collect();
    let fig = TimeSeries {
        title: format!("odometry drift ‖p_hat − p‖ — {}", data.title),
        y_desc: "drift (m)".into(),
        lines,
        note: None,
    };
    files.extend(render(&fig, &out.join("drift"))?);
    tick("drift");

    let fig = Latency {
        title: format!("latency from the command stamps — {}", data.title),
        sets: vec![
            ("sensor_to_command".into(), RGBColor(30, 100, 200), data.latencies.iter().map(|l| l.0).collect()),
            ("compute".into(), RGBColor(230, 120, 20), data.latencies.iter().map(|l| l.1).collect()),
        ],
    };
    files.extend(render(&fig, &out.join("latency"))?);
    tick("latency");
    Ok(files)
}

/// The paper's comparison figure: d_t,all of original vs robust, each with its run summary
/// (`dt` = physics step, s).
pub fn plot_compare(
    original: (&[f64], &Summary),
    robust: (&[f64], &Summary),
    dt: f64,
    title: &str,
    out: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(out).map_err(FileError::to("cannot create", out))?;
    let line = |v: &[f64]| v.iter().enumerate().map(|(k, &d)| ((k + 1) as f64 * dt, d)).collect::<Vec<_>>();
    let label = |name: &str, s: &Summary| format!("{name} (∫|d_t,all| dt = {:.4} m·s)", s.dt_all_integral);
    let fig = TimeSeries {
        title: format!("d_t,all — original vs robust — {title}"),
        y_desc: "d_t,all (m)".into(),
        lines: vec![
            (label("original", original.1), RGBColor(220, 50, 50), line(original.0)),
            (label("robust", robust.1), RGBColor(30, 110, 210), line(robust.0)),
        ],
        note: None,
    };
    render(&fig, &out.join("compare_dt_all"))
}
