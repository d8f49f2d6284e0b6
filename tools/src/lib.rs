//! Library side of the `swarm` command: the in-process reference simulation and the pieces the
//! sub-commands share.

pub mod analysis;
pub mod hil;
pub mod inspect;
pub mod launcher;
pub mod recorder;
pub mod sim;

// The paths of before the split into folders.
pub use analysis::{bench, export, plot, report, soak};
pub use launcher::external;
pub use recorder as record;
