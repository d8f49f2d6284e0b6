//! What a process writes about itself: statistics, latency histograms, and the files that hold
//! them (written atomically).
//!
//! * [`stats`] — [`ProcessStats`] and the per-kind [`NodeStats`], CPU and memory figures;
//! * [`files`] — [`write_atomic`], [`FileWriter`]; [`FileError`], a file operation that failed;
//! * [`latency`] — latency histograms and the run's latency report.
//!
//! The launcher protocol (arguments, control frames) is [`crate::protocol`].

mod file_error;
pub mod files;
pub mod latency;
pub mod stats;

pub use file_error::FileError;
pub use files::{write_atomic, FileWriter};
#[cfg(feature = "ipc")]
pub use stats::{cpu_since, cpu_times, max_rss_kib};
pub use stats::{NodeStats, ProcessStats};
