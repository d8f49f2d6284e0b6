//! The mapping of the swarm's contract messages onto ROS 2 topics and types: one place, used by
//! the live bridge ([`crate::bridge`]) and the rosbag2 export ([`crate::rosbag2`]), so that a
//! bag and a live run carry the same messages. The table is in docs/ROS2.md.
//!
//! [`Mapper`] takes the contract samples in the order they arrive and says what goes out
//! ([`Out`]): truth-derived topics (`odom`, `/tf`, `/clock`) and the estimate (`odom_estimate`)
//! and neighbours at the samples whose time is a multiple of the ROS 2 period
//! ([`Rates`]), commands as they come (one per control tick), markers at most 10 times a second.

use swarm_record::view::frame::{Frame, RobotState};
use swarm_record::view::scene::state_rgba;
use swarm_runtime::wire::msg as wire;

use crate::msg::*;

/// The frame every pose is in.
pub const WORLD_FRAME: &str = "world";
/// Default `--ros2-rate` (Hz): the control rate of the built-in scenarios (T = 20 ms).
pub const DEFAULT_RATE_HZ: f64 = 50.0;
/// Most markers messages per second of simulated time.
pub const MARKERS_MAX_HZ: f64 = 10.0;

/// Robot `i`'s frame (`robot_<i>`).
pub fn robot_frame(i: usize) -> String {
    format!("robot_{i}")
}

/// ROS 2 topic `/swarm/robot_<i>/<leaf>`.
pub fn robot_topic(i: usize, leaf: &str) -> String {
    format!("/swarm/robot_{i}/{leaf}")
}

/// Header of a sample of time `t_ns` on the run's clock.
pub fn header(t_ns: u64, frame: &str) -> Header {
    Header { stamp: Time::from_ns(t_ns), frame_id: frame.to_string() }
}

fn odometry(i: usize, t_ns: u64, p: [f64; 2], v: [f64; 2]) -> Odometry {
    Odometry {
        header: header(t_ns, WORLD_FRAME),
        child_frame_id: robot_frame(i),
        pose: PoseWithCovariance {
            pose: Pose { position: Point { x: p[0], y: p[1], z: 0.0 }, orientation: Quaternion::default() },
            covariance: Covariance::default(),
        },
        twist: TwistWithCovariance {
            twist: Twist { linear: Vector3 { x: v[0], y: v[1], z: 0.0 }, angular: Vector3::default() },
            covariance: Covariance::default(),
        },
    }
}

/// `/swarm/robot_<i>/odom`: robot `i`'s true state at `t_ns`.
pub fn truth_odometry(i: usize, t_ns: u64, r: &wire::RobotTruth) -> Odometry {
    odometry(i, t_ns, r.p, r.v)
}

/// `/swarm/robot_<i>/odom_estimate`: robot `i`'s own estimate p̂, v̂.
pub fn estimate_odometry(i: usize, o: &wire::Odometry) -> Odometry {
    odometry(i, o.header.sample_time_ns, o.p_hat, o.v_hat)
}

/// `/swarm/robot_<i>/cmd`: the commanded acceleration a_c, stamped with its control tick.
pub fn command(c: &wire::Command) -> AccelStamped {
    AccelStamped {
        header: header(c.header.sample_time_ns, WORLD_FRAME),
        accel: Accel { linear: Vector3 { x: c.a_c[0], y: c.a_c[1], z: 0.0 }, angular: Vector3::default() },
    }
}

/// `/swarm/robot_<i>/neighbors`: the neighbour set, its `count` entries.
pub fn neighbors(n: &wire::Neighbors) -> Neighbors {
    let count = (n.count as usize).min(wire::NEIGHBOR_CAPACITY);
    Neighbors {
        header: header(n.header.sample_time_ns, WORLD_FRAME),
        robot: n.header.source,
        truncated: n.truncated,
        neighbors: n.rel[..count].iter().map(|r| Neighbor { p: r.p, v: r.v }).collect(),
    }
}

/// `/tf`: world → robot_<i> for every robot of a truth sample.
pub fn tf(t_ns: u64, robots: &[wire::RobotTruth]) -> TFMessage {
    let transforms = robots
        .iter()
        .enumerate()
        .map(|(i, r)| TransformStamped {
            header: header(t_ns, WORLD_FRAME),
            child_frame_id: robot_frame(i),
            transform: Transform {
                translation: Vector3 { x: r.p[0], y: r.p[1], z: 0.0 },
                rotation: Quaternion::default(),
            },
        })
        .collect();
    TFMessage { transforms }
}

/// `/swarm/robot_states` (`swarm_msgs/RobotStates`): which robots of a truth sample are active
/// (have not passed the finishing line), what the standard odometry cannot carry — so that a
/// ROS 2 sensor node applies the neighbour rule exactly for the whole run. Goes out with the
/// truth's other topics ([`Out::States`], at [`Rates::due`] sample times), live and in a bag.
pub const ROBOT_STATES_TOPIC: &str = "/swarm/robot_states";

/// The [`ROBOT_STATES_TOPIC`] message of the truth sample `t`.
pub fn robot_states(t: &wire::Truth) -> RobotStates {
    let n = (t.count as usize).min(wire::MAX_ROBOTS);
    RobotStates {
        header: header(t.header.sample_time_ns, WORLD_FRAME),
        active: t.robots[..n].iter().map(|r| r.active & wire::FLAG_ACTIVE != 0).collect(),
    }
}

/// `/clock`: the run's simulated time.
pub fn clock(t_ns: u64) -> Clock {
    Clock { clock: Time::from_ns(t_ns) }
}

fn rgba(c: [f64; 4]) -> ColorRGBA {
    ColorRGBA { r: c[0] as f32, g: c[1] as f32, b: c[2] as f32, a: c[3] as f32 }
}

/// `/swarm/markers`: the tube (left and right wall, centre line: namespace `tube`, ids 0–2) and
/// each robot as a disc of diameter 2 r_s coloured by its state (namespace `robots`, id i), as
/// the Foxglove scene colours them.
pub struct Markers {
    tube: Vec<Marker>,
    r_s: f64,
}

impl Markers {
    /// The tube's lines from `swarm_record::view::scene::tube_lines`.
    pub fn new(tube: &swarm_runtime::model::tube::CurveTube, r_s: f64) -> Self {
        let lines = swarm_record::view::scene::tube_lines(tube);
        let tube = lines
            .iter()
            .enumerate()
            .map(|(k, line)| Marker {
                ns: "tube".into(),
                id: k as i32,
                type_: marker::LINE_STRIP,
                action: marker::ADD,
                scale: Vector3 { x: if k < 2 { 0.05 } else { 0.02 }, y: 0.0, z: 0.0 },
                color: if k < 2 { rgba([0.25, 0.25, 0.25, 1.0]) } else { rgba([0.6, 0.6, 0.6, 0.6]) },
                points: line.iter().map(|&[x, y]| Point { x, y, z: 0.0 }).collect(),
                ..Default::default()
            })
            .collect();
        Markers { tube, r_s }
    }

    /// The markers of `frame` at `t_ns`.
    pub fn of(&self, t_ns: u64, frame: &Frame) -> MarkerArray {
        let h = header(t_ns, WORLD_FRAME);
        let d = 2.0 * self.r_s;
        let tube = self.tube.iter().map(|m| Marker { header: h.clone(), ..m.clone() });
        let robots = frame.robots.iter().enumerate().map(|(i, r)| Marker {
            header: h.clone(),
            ns: "robots".into(),
            id: i as i32,
            type_: marker::CYLINDER,
            action: marker::ADD,
            pose: Pose { position: Point { x: r.p[0], y: r.p[1], z: 0.0 }, orientation: Quaternion::default() },
            scale: Vector3 { x: d, y: d, z: 0.02 },
            color: rgba(state_rgba(r.state)),
            text: state_name(r.state).into(),
            ..Default::default()
        });
        MarkerArray { markers: tube.chain(robots).collect() }
    }
}

/// The state's name, as the Foxglove scene's JSON names it (a marker's `text`).
pub fn state_name(s: RobotState) -> &'static str {
    match s {
        RobotState::Active => "active",
        RobotState::Passed => "passed",
        RobotState::Colliding => "colliding",
        RobotState::Fallback => "fallback",
    }
}

/// The decimation: which sample times go out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rates {
    /// Period of the state topics (odom, odom_estimate, neighbors, /tf, /clock), a multiple of
    /// dt (ns).
    pub period_ns: u64,
    /// Period of `/swarm/markers`, a multiple of `period_ns`.
    pub markers_ns: u64,
}

impl Rates {
    /// `rate_hz` (> 0, ≤ 1/dt) rounded to a period that is a whole number of physics steps
    /// `dt_ns`; the markers' at most [`MARKERS_MAX_HZ`].
    pub fn new(rate_hz: f64, dt_ns: u64) -> Result<Self, String> {
        let max = 1e9 / dt_ns as f64;
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= max * (1.0 + 1e-9)) {
            return Err(format!(
                "--ros2-rate {rate_hz}: give a rate in Hz above 0 and at most the physics rate {max} Hz (1/dt)"
            ));
        }
        let steps = ((1e9 / rate_hz) / dt_ns as f64).round().max(1.0) as u64;
        let period_ns = steps * dt_ns;
        let per_marker = ((1e9 / MARKERS_MAX_HZ) / period_ns as f64).ceil().max(1.0) as u64;
        Ok(Rates { period_ns, markers_ns: per_marker * period_ns })
    }

    /// Does a state sample of time `t_ns` go out?
    pub fn due(&self, t_ns: u64) -> bool {
        t_ns.is_multiple_of(self.period_ns)
    }

    /// Does the markers message of time `t_ns` go out?
    pub fn markers_due(&self, t_ns: u64) -> bool {
        t_ns.is_multiple_of(self.markers_ns)
    }
}

/// One outgoing ROS 2 message.
#[derive(Debug, Clone, PartialEq)]
pub enum Out {
    Odom(usize, Odometry),
    Estimate(usize, Odometry),
    Cmd(usize, AccelStamped),
    Neighbors(usize, Neighbors),
    Tf(TFMessage),
    Clock(Clock),
    Markers(MarkerArray),
    /// [`ROBOT_STATES_TOPIC`].
    States(RobotStates),
}

impl Out {
    /// Its ROS 2 topic.
    pub fn topic(&self) -> String {
        match self {
            Out::Odom(i, _) => robot_topic(*i, "odom"),
            Out::Estimate(i, _) => robot_topic(*i, "odom_estimate"),
            Out::Cmd(i, _) => robot_topic(*i, "cmd"),
            Out::Neighbors(i, _) => robot_topic(*i, "neighbors"),
            Out::Tf(_) => "/tf".into(),
            Out::Clock(_) => "/clock".into(),
            Out::Markers(_) => "/swarm/markers".into(),
            Out::States(_) => ROBOT_STATES_TOPIC.into(),
        }
    }
}

/// Turns contract samples into the ROS 2 messages that go out (see the module documentation).
pub struct Mapper {
    rates: Rates,
    markers: Markers,
    r_s: f64,
    odom: Vec<Option<wire::Odometry>>,
    cmd: Vec<Option<wire::Command>>,
}

impl Mapper {
    /// For `robots` robots, the scenario's tube and r_s.
    pub fn new(rates: Rates, robots: usize, tube: &swarm_runtime::model::tube::CurveTube, r_s: f64) -> Self {
        Mapper { rates, markers: Markers::new(tube, r_s), r_s, odom: vec![None; robots], cmd: vec![None; robots] }
    }

    /// The rates in use.
    pub fn rates(&self) -> Rates {
        self.rates
    }

    /// A truth sample: the robots' states first (a sensor node waits for them and every robot's
    /// odometry of a time), then `/clock`, odom per robot, `/tf` when due, markers when theirs is.
    pub fn truth(&self, t: &wire::Truth, out: &mut impl FnMut(Out)) {
        let t_ns = t.header.sample_time_ns;
        if !self.rates.due(t_ns) {
            return;
        }
        let n = (t.count as usize).min(wire::MAX_ROBOTS).min(self.odom.len());
        out(Out::States(robot_states(t)));
        out(Out::Clock(clock(t_ns)));
        for (i, r) in t.robots[..n].iter().enumerate() {
            out(Out::Odom(i, truth_odometry(i, t_ns, r)));
        }
        out(Out::Tf(tf(t_ns, &t.robots[..n])));
        if self.rates.markers_due(t_ns) {
            let frame = Frame::build(t, &self.odom, &self.cmd, self.r_s);
            out(Out::Markers(self.markers.of(t_ns, &frame)));
        }
    }

    /// Robot `i`'s odometry (kept for the markers' states; goes out when due).
    pub fn odometry(&mut self, i: usize, o: &wire::Odometry, out: &mut impl FnMut(Out)) {
        let Some(slot) = self.odom.get_mut(i) else { return };
        *slot = Some(*o);
        if self.rates.due(o.header.sample_time_ns) {
            out(Out::Estimate(i, estimate_odometry(i, o)));
        }
    }

    /// Robot `i`'s command (always goes out: one per control tick).
    pub fn command(&mut self, i: usize, c: &wire::Command, out: &mut impl FnMut(Out)) {
        let Some(slot) = self.cmd.get_mut(i) else { return };
        *slot = Some(*c);
        out(Out::Cmd(i, command(c)));
    }

    /// Robot `i`'s neighbours (go out when due).
    pub fn neighbors(&self, i: usize, n: &wire::Neighbors, out: &mut impl FnMut(Out)) {
        if i < self.odom.len() && self.rates.due(n.header.sample_time_ns) {
            out(Out::Neighbors(i, neighbors(n)));
        }
    }
}
