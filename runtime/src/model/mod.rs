//! The model of a run, pure and without any I/O: the scenario (every parameter, validated), the
//! curve virtual tube, the run metrics and the fault logic (watchdog, injection, events). Builds
//! without iceoryx2.

pub mod faults;
pub mod link;
pub mod metrics;
pub mod progress;
pub mod scenario;
pub mod tube;
