//! Working with finished runs and measuring them: figures ([`plot`]), CSV export ([`export`]),
//! a run directory's report ([`report`]), the benchmark ([`bench`]) and the soak ([`soak`]).

pub mod bench;
mod error;
pub mod export;
pub mod live_bench;
pub mod paper_figs;
pub mod plot;
pub mod report;
pub mod soak;

pub use error::{BenchError, ExportError, PlotError, ReportError, SoakError};
