//! The MCAP writer of a recording: schemas, one channel per service, sequence-gap bookkeeping,
//! the `swarm` and `recorder` metadata and the scenario attachment.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use mcap::records::MessageHeader;
use swarm_runtime::ipc::Message;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::report::stats::{RecordedCounts, TopicCounts};
use swarm_runtime::wire::msg::Header;
use swarm_runtime::wire::schema;

use super::{RecordError, Topic};

/// Per-channel bookkeeping of the recorder. Gaps in the sequence numbers count as lost only on
/// the swarm's own publishers (an outside program numbers its samples as it likes), and never
/// more than the physics steps between the two samples' times allow (no stream publishes faster
/// than once a step), so a forged sequence jump cannot report millions of lost samples.
#[derive(Debug, Clone, Default)]
struct ChannelState {
    id: u16,
    /// The swarm's own publisher (not an external stream): its gaps are counted.
    own: bool,
    /// Physics step (ns).
    dt_ns: u64,
    next_seq: u64,
    last_time_ns: Option<u64>,
    messages: u64,
    lost: u64,
}

impl ChannelState {
    fn saw(&mut self, seq: u64, time_ns: u64) {
        if self.own && seq > self.next_seq {
            let dt = self.dt_ns.max(1);
            let steps = self.last_time_ns.map_or(time_ns / dt + 1, |t| time_ns.saturating_sub(t) / dt);
            self.lost += (seq - self.next_seq).min(steps.saturating_sub(1));
        }
        self.next_seq = seq.saturating_add(1);
        self.last_time_ns = Some(time_ns);
        self.messages += 1;
    }
}

/// An MCAP writer with the run's schemas and channels.
pub struct McapRecorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    truth: ChannelState,
    odometry: Vec<ChannelState>,
    neighbors: Vec<ChannelState>,
    command: Vec<ChannelState>,
    scratch: Vec<u8>,
    /// The Foxglove view channels (scene, plot values) beside the raw ones.
    scene: Option<crate::view::channels::SceneRecorder>,
    /// Unix ns of the run's start: a message's log time is this plus its sample time.
    log_anchor_ns: u64,
}

/// The MCAP profile of a recording: none. The contract channels are `ros1`-encoded, but the
/// Foxglove view channels beside them are protobuf and JSON, and the MCAP `ros1` profile
/// requires every channel to be `ros1`; readers (Foxglove, the `mcap` libraries) decode each
/// channel by its own message encoding, which an empty profile leaves them to.
pub const PROFILE: &str = "";

/// The MCAP options of a recording (and of a repaired one): [`PROFILE`], zstd chunks.
pub(super) fn write_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .profile(PROFILE)
        .library(format!("swarm {}", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(1)
        .compression_threads(0)
}

fn mcap_err(what: &'static str) -> impl Fn(mcap::McapError) -> RecordError {
    move |error| RecordError::Mcap { what, error }
}

impl<W: Write + Seek> McapRecorder<W> {
    /// Starts a recording of `robots` robots on `w`: header, schemas, channels, the `swarm`
    /// metadata and the scenario attachment.
    pub fn new(w: W, sc: &Scenario, robots: usize, mode: &str) -> Result<Self, RecordError> {
        let mut writer = write_options().create(w).map_err(mcap_err("starting the MCAP file"))?;
        let mut schema_ids = BTreeMap::new();
        for def in schema::RECORDED {
            let id = writer
                .add_schema(def.name, schema::SCHEMA_ENCODING, def.definition().as_bytes())
                .map_err(mcap_err("writing a schema"))?;
            schema_ids.insert(def.name, id);
        }
        let dt_ns = sc.timing.dt_ns();
        let mut channel = |topic: Topic| -> Result<ChannelState, RecordError> {
            let id = writer
                .add_channel(schema_ids[topic.def().name], &topic.name(), schema::MESSAGE_ENCODING, &BTreeMap::new())
                .map_err(mcap_err("writing a channel"))?;
            let own = match topic {
                Topic::Truth => true,
                Topic::Odometry(i) => !sc.is_external(swarm_runtime::model::scenario::RobotTopic::Odometry, i),
                Topic::Neighbors(i) => !sc.is_external(swarm_runtime::model::scenario::RobotTopic::Neighbors, i),
                Topic::Command(i) => !sc.is_external(swarm_runtime::model::scenario::RobotTopic::Command, i),
            };
            Ok(ChannelState { id, own, dt_ns, ..Default::default() })
        };
        let truth = channel(Topic::Truth)?;
        let odometry = (0..robots).map(|i| channel(Topic::Odometry(i))).collect::<Result<Vec<_>, _>>()?;
        let neighbors = (0..robots).map(|i| channel(Topic::Neighbors(i))).collect::<Result<Vec<_>, _>>()?;
        let command = (0..robots).map(|i| channel(Topic::Command(i))).collect::<Result<Vec<_>, _>>()?;
        let scene = match sc.build_tube() {
            Ok(tube) => Some(
                crate::view::channels::SceneRecorder::new(&mut writer, &tube, sc.controller.r_s, robots)
                    .map_err(mcap_err("writing the Foxglove channels"))?,
            ),
            Err(_) => None,
        };
        let meta = BTreeMap::from([
            ("scenario".to_string(), sc.name.clone()),
            ("controller".to_string(), sc.controller.kind.as_str().to_string()),
            ("seed".to_string(), sc.seed.to_string()),
            ("robots".to_string(), robots.to_string()),
            ("mode".to_string(), mode.to_string()),
            ("physics_dt_ns".to_string(), sc.timing.dt_ns().to_string()),
            ("control_every".to_string(), sc.timing.control_every().to_string()),
            ("r_s".to_string(), sc.controller.r_s.to_string()),
            ("log_time".to_string(), "Unix ns: the run's wall-clock start + the sample time".to_string()),
            ("publish_time".to_string(), "publisher's CLOCK_MONOTONIC (ns)".to_string()),
        ]);
        writer
            .write_metadata(&mcap::records::Metadata { name: "swarm".into(), metadata: meta })
            .map_err(mcap_err("writing the run metadata"))?;
        writer
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: "scenario.toml".into(),
                media_type: "application/toml".into(),
                data: sc.to_toml().into_bytes().into(),
            })
            .map_err(mcap_err("attaching the scenario"))?;
        Ok(Self {
            writer,
            truth,
            odometry,
            neighbors,
            command,
            scratch: Vec::with_capacity(16 << 10),
            scene,
            log_anchor_ns: 0,
        })
    }

    /// Anchors the log times: a message's log time is `unix_ns_at_start` + its sample time, so
    /// that a viewer's timeline reads as the date of the run.
    pub fn set_log_anchor(&mut self, unix_ns_at_start: u64) {
        self.log_anchor_ns = unix_ns_at_start;
    }

    fn state(&mut self, topic: Topic) -> Result<&mut ChannelState, RecordError> {
        let s = match topic {
            Topic::Truth => Some(&mut self.truth),
            Topic::Odometry(i) => self.odometry.get_mut(i),
            Topic::Neighbors(i) => self.neighbors.get_mut(i),
            Topic::Command(i) => self.command.get_mut(i),
        };
        s.ok_or_else(|| RecordError::NoChannel(topic.name()))
    }

    fn write_bytes(&mut self, topic: Topic, h: &Header, bytes: &[u8]) -> Result<(), RecordError> {
        let st = self.state(topic)?;
        st.saw(h.seq, h.sample_time_ns);
        let header = MessageHeader {
            channel_id: st.id,
            sequence: h.seq as u32,
            log_time: self.log_anchor_ns + h.sample_time_ns,
            publish_time: h.publish_time_ns,
        };
        self.writer.write_to_known_channel(&header, bytes).map_err(mcap_err("writing a message"))
    }

    /// Hands an odometry or command sample to the Foxglove view channels (a truth sample goes
    /// through [`Self::write_truth_wire`]).
    fn view(&mut self, topic: Topic, v: &dyn std::any::Any) {
        use swarm_runtime::wire::msg::{Command, Odometry};
        let Some(scene) = self.scene.as_mut() else { return };
        match topic {
            Topic::Odometry(i) => scene.odometry(i, v.downcast_ref::<Odometry>().expect("odometry")),
            Topic::Command(i) => scene.command(i, v.downcast_ref::<Command>().expect("command")),
            Topic::Truth | Topic::Neighbors(_) => {}
        }
    }

    /// Records one sample of `topic` (a truth sample in its compact wire form, the others as
    /// their bytes).
    pub fn write<T: Message>(&mut self, topic: Topic, v: &T) -> Result<(), RecordError> {
        if let Some(t) = (v as &dyn std::any::Any).downcast_ref::<swarm_runtime::wire::msg::Truth>() {
            let mut buf = std::mem::take(&mut self.scratch);
            buf.clear();
            schema::encode_truth(t, &mut buf);
            let r = self.write_truth_wire(v.header(), &buf);
            self.scratch = buf;
            return r;
        }
        self.view(topic, v as &dyn std::any::Any);
        self.write_bytes(topic, v.header(), schema::as_bytes(v))
    }

    /// Records one truth sample given in its wire form (`wire`, [`schema::encode_truth`]; `h` its
    /// header): what [`Self::write`] records of the sample, without the whole sample at hand. It
    /// is decoded only when the Foxglove scene draws it.
    pub fn write_truth_wire(&mut self, h: &Header, wire: &[u8]) -> Result<(), RecordError> {
        if let Some(scene) = self.scene.as_mut() {
            if scene.due(h.sample_time_ns) {
                let t = schema::decode_truth(wire).ok_or(RecordError::BadTruth)?;
                let log = self.log_anchor_ns + h.sample_time_ns;
                scene.truth(&mut self.writer, &t, log).map_err(mcap_err("writing the scene"))?;
            }
        }
        self.write_bytes(Topic::Truth, h, wire)
    }

    /// Ends the current chunk and hands it, and everything before it, to the file: a recorder
    /// killed later leaves all of it readable (see [`super::repair`]).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush().map_err(mcap_err("writing a chunk"))
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.all().map(|c| c.messages).sum()
    }

    /// Messages found missing so far.
    pub fn lost(&self) -> u64 {
        self.all().map(|c| c.lost).sum()
    }

    fn all(&self) -> impl Iterator<Item = &ChannelState> {
        std::iter::once(&self.truth).chain(&self.odometry).chain(&self.neighbors).chain(&self.command)
    }

    /// Messages recorded and lost, in all and per kind (the recorder's statistics).
    pub fn recorded(&self) -> RecordedCounts {
        let kind = |v: &[ChannelState]| TopicCounts {
            messages: v.iter().map(|c| c.messages).sum(),
            lost: v.iter().map(|c| c.lost).sum(),
        };
        RecordedCounts {
            messages: self.messages(),
            lost: self.lost(),
            truth: kind(std::slice::from_ref(&self.truth)),
            odometry: kind(&self.odometry),
            neighbors: kind(&self.neighbors),
            command: kind(&self.command),
        }
    }

    /// [`Self::recorded`] under the keys of the `recorder` metadata (`messages`, `lost`,
    /// `truth_messages`, `odometry_lost`, …).
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let r = self.recorded();
        let mut out = BTreeMap::from([("messages".to_string(), r.messages), ("lost".to_string(), r.lost)]);
        for (kind, c) in
            [("truth", r.truth), ("odometry", r.odometry), ("neighbors", r.neighbors), ("command", r.command)]
        {
            out.insert(format!("{kind}_messages"), c.messages);
            out.insert(format!("{kind}_lost"), c.lost);
        }
        out
    }

    /// Writes the `recorder` metadata ([`Self::counts`] and `extra`) and the summary; returns
    /// the writer's output.
    pub fn finish(mut self, extra: BTreeMap<String, String>) -> Result<W, RecordError> {
        let mut meta: BTreeMap<String, String> = self.counts().into_iter().map(|(k, v)| (k, v.to_string())).collect();
        meta.extend(extra);
        self.writer
            .write_metadata(&mcap::records::Metadata { name: "recorder".into(), metadata: meta })
            .map_err(mcap_err("writing the recorder metadata"))?;
        self.writer.finish().map_err(mcap_err("finishing the MCAP file"))?;
        Ok(self.writer.into_inner())
    }
}
