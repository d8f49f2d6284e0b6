//! One picture of the swarm at one instant, as the live views draw it: each robot's true
//! position, its estimate p̂, its commanded velocity v_c and its state. Built from the contract
//! messages (truth, odometry, command) by [`Frame::build`], the same for a live run and a
//! recording.

use serde::Serialize;
use swarm_runtime::wire::msg::{
    Command, Odometry, Truth, FLAG_ACTIVE, FLAG_FALLBACK_BRAKE, FLAG_FALLBACK_HOLD, MAX_ROBOTS,
};

/// What a robot is doing, for its colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotState {
    /// Moving along the tube.
    Active,
    /// Passed the finishing line.
    Passed,
    /// Closer than 2 r_s to another active robot.
    Colliding,
    /// Its last command was a fallback (brake or hold), not the controller's output.
    Fallback,
}

/// One robot in a [`Frame`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RobotView {
    /// True position p (m).
    pub p: [f64; 2],
    /// Estimated position p̂ (m) from its odometry, if heard.
    pub p_hat: Option<[f64; 2]>,
    /// Commanded velocity v_c (m/s) of its last command, if heard.
    pub v_c: Option<[f64; 2]>,
    /// Odometry drift ‖p̂ − p‖ (m).
    pub drift: f64,
    pub state: RobotState,
    /// Controller compute time of its last command (µs).
    pub compute_us: Option<f64>,
    /// Its last command's publish time minus the publish time of the odometry it used (µs).
    pub sensor_to_command_us: Option<f64>,
}

/// The swarm at one instant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Simulated time (s) since the start.
    pub t_s: f64,
    pub robots: Vec<RobotView>,
}

impl Frame {
    /// The frame of a truth sample, with the newest odometry and command of each robot (`None`
    /// where not heard); `r_s` is the safety radius (m).
    pub fn build(truth: &Truth, odom: &[Option<Odometry>], cmd: &[Option<Command>], r_s: f64) -> Self {
        let n = (truth.count as usize).min(MAX_ROBOTS);
        let table = &truth.robots[..n];
        let robots = table
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let active = r.active & FLAG_ACTIVE != 0;
                let c = cmd.get(i).copied().flatten();
                let fallback = c.is_some_and(|c| c.flags & (FLAG_FALLBACK_BRAKE | FLAG_FALLBACK_HOLD) != 0);
                let colliding = active
                    && table
                        .iter()
                        .enumerate()
                        .any(|(j, o)| j != i && o.active & FLAG_ACTIVE != 0 && dist(r.p, o.p) < 2.0 * r_s);
                let state = match () {
                    _ if !active => RobotState::Passed,
                    _ if colliding => RobotState::Colliding,
                    _ if fallback => RobotState::Fallback,
                    _ => RobotState::Active,
                };
                RobotView {
                    p: r.p,
                    p_hat: odom.get(i).copied().flatten().map(|o| o.p_hat),
                    v_c: c.map(|c| c.v_c),
                    drift: (r.drift[0].powi(2) + r.drift[1].powi(2)).sqrt(),
                    state,
                    compute_us: c.map(|c| c.compute_ns as f64 * 1e-3),
                    sensor_to_command_us: c
                        .map(|c| c.header.publish_time_ns.saturating_sub(c.odom_publish_time_ns) as f64 * 1e-3),
                }
            })
            .collect();
        Frame { t_s: truth.header.sample_time_ns as f64 * 1e-9, robots }
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_from_flags_and_distances() {
        let mut t = Truth { count: 4, ..Default::default() };
        for (i, x) in [0.0, 0.1, 5.0, 9.0].into_iter().enumerate() {
            t.robots[i].p = [x, 0.0];
            t.robots[i].active = FLAG_ACTIVE;
        }
        t.robots[3].active = 0;
        t.robots[2].drift = [0.3, 0.4];
        t.header.sample_time_ns = 3_500_000_000;
        let brake = Command { flags: FLAG_FALLBACK_BRAKE, v_c: [1.0, 2.0], ..Default::default() };
        let cmds = [None, None, Some(brake), None];
        let f = Frame::build(&t, &[], &cmds, 0.1);
        let states: Vec<_> = f.robots.iter().map(|r| r.state).collect();
        use RobotState::*;
        assert_eq!(states, [Colliding, Colliding, Fallback, Passed]);
        assert_eq!(f.t_s, 3.5);
        assert_eq!(f.robots[2].v_c, Some([1.0, 2.0]));
        assert!((f.robots[2].drift - 0.5).abs() < 1e-12);
        assert_eq!(f.robots[0].p_hat, None);
    }
}
