//! Working with finished runs and measuring them: figures ([`plot`]), CSV export ([`export`]),
//! a run directory's report ([`report`]), the benchmark ([`bench`]) with the machine's floor ([`floor`]), the replay's ([`bench_play`]) and the soak ([`soak`]).

pub mod bench;
pub mod bench_play;
pub mod bench_remote;
pub mod bench_ros2;
mod error;
pub mod floor;
pub mod live_bench;
pub mod paper_figs;
pub mod plot;
pub mod report;
pub mod soak;
pub mod sweep;
pub mod sweep_lockstep;
pub mod sweep_plot;
mod table;

pub use error::{BenchError, PlotError, ReportError, SoakError};
