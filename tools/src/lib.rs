//! Library side of the `swarm` command: the in-process reference simulation and the pieces the
//! sub-commands share.

pub mod bench;
pub mod export;
pub mod external;
pub mod hil;
pub mod inspect;
pub mod launcher;
pub mod plot;
pub mod record;
pub mod report;
pub mod sim;
pub mod soak;
