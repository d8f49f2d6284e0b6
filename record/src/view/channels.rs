//! The Foxglove channels of `record.mcap`: beside the raw contract channels, the recorder writes
//! the same `foxglove.SceneUpdate` scene and tube (protobuf) and per-robot plot values (JSON) as the live
//! server ([`super::scene`]), at most [`SCENE_EVERY_NS`] apart in simulated time, so a stock
//! Foxglove layout draws a recording like a live run.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use foxglove::schemas::SceneUpdate;
use foxglove::Encode;
use mcap::records::MessageHeader;
use swarm_runtime::model::tube::CurveTube;
use swarm_runtime::wire::msg::{Command, Odometry, Truth};

use super::frame::Frame;
use super::scene::{robot_topic, SceneBase, SCENE_TOPIC, TUBE_TOPIC};
use super::ROBOT_VALUES_SCHEMA;

/// Simulated time between two recorded scenes (25 per second).
pub const SCENE_EVERY_NS: u64 = 40_000_000;
/// Simulated time between two recorded tube messages (a viewer that seeks gets the newest).
pub const TUBE_EVERY_NS: u64 = 10_000_000_000;

/// The Foxglove channels of a recording and the newest odometry and command of each robot.
pub struct SceneRecorder {
    base: SceneBase,
    r_s: f64,
    scene_channel: u16,
    tube_channel: u16,
    next_tube_ns: u64,
    robot_channels: Vec<u16>,
    odom: Vec<Option<Odometry>>,
    cmd: Vec<Option<Command>>,
    next_ns: u64,
    seq: u32,
    buf: Vec<u8>,
}

impl SceneRecorder {
    /// Adds the scene and the `robots` robot channels to `w`.
    pub fn new<W: Write + Seek>(
        w: &mut mcap::Writer<W>,
        tube: &CurveTube,
        r_s: f64,
        robots: usize,
    ) -> Result<Self, mcap::McapError> {
        let s = SceneUpdate::get_schema().expect("the SDK's SceneUpdate has its schema");
        let scene_schema = w.add_schema(&s.name, &s.encoding, &s.data)?;
        let scene_channel = w.add_channel(scene_schema, SCENE_TOPIC, "protobuf", &BTreeMap::new())?;
        let tube_channel = w.add_channel(scene_schema, TUBE_TOPIC, "protobuf", &BTreeMap::new())?;
        let robot_schema = w.add_schema("swarm.RobotLive", "jsonschema", ROBOT_VALUES_SCHEMA.as_bytes())?;
        let robot_channels = (0..robots)
            .map(|i| w.add_channel(robot_schema, &robot_topic(i), "json", &BTreeMap::new()))
            .collect::<Result<_, _>>()?;
        Ok(SceneRecorder {
            base: SceneBase::new(tube, r_s),
            r_s,
            scene_channel,
            tube_channel,
            next_tube_ns: 0,
            robot_channels,
            odom: vec![None; robots],
            cmd: vec![None; robots],
            next_ns: 0,
            seq: 0,
            buf: Vec::with_capacity(16 << 10),
        })
    }

    /// Notes robot `i`'s newest odometry.
    pub fn odometry(&mut self, i: usize, o: &Odometry) {
        if let Some(slot) = self.odom.get_mut(i) {
            *slot = Some(*o);
        }
    }

    /// Notes robot `i`'s newest command.
    pub fn command(&mut self, i: usize, c: &Command) {
        if let Some(slot) = self.cmd.get_mut(i) {
            *slot = Some(*c);
        }
    }

    /// Whether a truth sample of `sample_time_ns` is drawn ([`Self::truth`] writes nothing for
    /// the others).
    pub fn due(&self, sample_time_ns: u64) -> bool {
        sample_time_ns >= self.next_ns
    }

    /// Writes the scene and plot values of truth `t` when one is due; `log_ns` is its log time.
    pub fn truth<W: Write + Seek>(
        &mut self,
        w: &mut mcap::Writer<W>,
        t: &Truth,
        log_ns: u64,
    ) -> Result<(), mcap::McapError> {
        if !self.due(t.header.sample_time_ns) {
            return Ok(());
        }
        self.next_ns = t.header.sample_time_ns + SCENE_EVERY_NS;
        let header =
            |channel_id, sequence| MessageHeader { channel_id, sequence, log_time: log_ns, publish_time: log_ns };
        if t.header.sample_time_ns >= self.next_tube_ns {
            self.next_tube_ns = t.header.sample_time_ns + TUBE_EVERY_NS;
            self.buf.clear();
            self.base.tube(log_ns).encode(&mut self.buf).expect("a Vec grows");
            w.write_to_known_channel(&header(self.tube_channel, self.seq), &self.buf)?;
        }
        let frame = Frame::build(t, &self.odom, &self.cmd, self.r_s);
        self.buf.clear();
        self.base.scene(&frame, log_ns).encode(&mut self.buf).expect("a Vec grows");
        let header =
            |channel_id, sequence| MessageHeader { channel_id, sequence, log_time: log_ns, publish_time: log_ns };
        w.write_to_known_channel(&header(self.scene_channel, self.seq), &self.buf)?;
        for (i, &ch) in self.robot_channels.iter().enumerate().take(frame.robots.len()) {
            w.write_to_known_channel(&header(ch, self.seq), &self.base.robot_values(&frame, i))?;
        }
        self.seq += 1;
        Ok(())
    }
}
