//! The Foxglove view of a run, as the recorder writes it beside the contract channels and the
//! live views show it: one [`frame::Frame`] per state, the [`scene`] (`foxglove.SceneUpdate`:
//! tube, robots, safety circles) and the per-robot plot values ([`channels`]).

pub mod channels;
pub mod frame;
pub mod scene;

/// JSON schema of a robot's plot values (see [`SceneBase::robot_values`]).
pub const ROBOT_VALUES_SCHEMA: &str = r#"{"type":"object","properties":{"t_s":{"type":"number"},"d_t":{"type":"number"},"drift":{"type":"number"},"state":{"type":"string"},"compute_us":{"type":["number","null"]},"sensor_to_command_us":{"type":["number","null"]}}}"#;
