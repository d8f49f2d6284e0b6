//! Library side of the `swarm` command.
//!
//! - [`sim`]: the in-process reference simulation; [`hil`]: the hardware-in-the-loop harness.
//! - [`launcher`]: `swarm run`'s supervisor of the process swarm (and the outside publishers'
//!   preflight, [`launcher::external`]).
//! - [`recorder`]: recording a run to MCAP and reading it back.
//! - [`live`]: watching a run while it goes (status line, Foxglove, the browser view's frames).
//! - [`analysis`]: figures, CSV export, run reports, the benchmark and the soak.
//! - [`cli`]: the sub-commands of the `swarm` binary, one module each.

pub mod analysis;
pub mod cli;
pub mod error;
pub mod hil;
pub mod launcher;
pub mod live;
pub mod recorder;
pub mod sim;
pub mod verdict;

// The paths of before the split into folders.
pub use analysis::{bench, export, plot, report, soak};
pub use launcher::external;
pub use recorder as record;
