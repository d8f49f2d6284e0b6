//! The monitors of a running domain, like ROS 2's `topic` verbs: [`list`] (`swarm list`), [`echo`]
//! (`swarm echo`: decoded samples), [`hz`] (`swarm hz`, `swarm bw`: rate and bandwidth). None of
//! them creates a service.

pub mod decode;
pub mod echo;
pub mod hz;
pub mod list;
pub mod wait;

pub use echo::open_sub;
