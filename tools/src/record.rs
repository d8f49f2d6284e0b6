//! Recording a run to MCAP (`record.mcap` in the run directory) and reading it back.
//!
//! The recorder (`swarm record`, started by `swarm run` like the other children) subscribes to
//! truth and to every robot's odometry, neighbours and command, and writes each sample's bytes
//! straight from shared memory into the MCAP chunk: encoding `ros1`, schemas `ros1msg` from
//! [`swarm_runtime::schema`], one channel per service (topic = service name). A message's
//! `log_time` is the sample time (simulated ns since the start, as a rosbag recorded with
//! `use_sim_time` would have it), its `publish_time` the publisher's CLOCK_MONOTONIC stamp and its
//! `sequence` the publisher's sequence number. A metadata record `swarm` describes the run, the
//! resolved scenario is attached as `scenario.toml`, and a metadata record `recorder` at the end
//! gives what was recorded and lost.
//!
//! Keeping up: every queue it drains is latest-value with safe overflow, so the recorder never
//! blocks a publisher. In realtime it drains every [`REALTIME_DRAIN`] (the per-step queues hold
//! 64 ms) at a lowered CPU priority; in lockstep the world waits for its progress reports
//! ([`swarm_runtime::ipc::RecorderGate`]) so that nothing is lost. Gaps in a publisher's sequence
//! numbers are counted as lost and reported.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::Duration;

use iceoryx2::port::subscriber::Subscriber;
use mcap::records::MessageHeader;
use swarm_runtime::ipc::{self, services, Message};
use swarm_runtime::launch::{self, ChildArgs, ProcessStats};
use swarm_runtime::msg::{Command, Header, Neighbors, Odometry, RecorderProgress, RobotTruth};
use swarm_runtime::scenario::Scenario;
use swarm_runtime::schema::{self, MsgDef};

/// File name of the recording in the run directory.
pub const RECORD_FILE: &str = "record.mcap";
/// How often a realtime recorder drains its queues.
pub const REALTIME_DRAIN: Duration = Duration::from_millis(10);
/// CPU niceness of a realtime recorder (it yields to the world, the sensor and the agents).
pub const REALTIME_NICE: i32 = 10;

/// Which channel a message belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Topic {
    Truth,
    Odometry(usize),
    Neighbors(usize),
    Command(usize),
}

impl Topic {
    /// The service name (= MCAP topic).
    pub fn name(self) -> String {
        use services::{robot_service_str, RobotTopic};
        match self {
            Topic::Truth => services::TRUTH_SERVICE.to_string(),
            Topic::Odometry(i) => robot_service_str(RobotTopic::Odometry, i),
            Topic::Neighbors(i) => robot_service_str(RobotTopic::Neighbors, i),
            Topic::Command(i) => robot_service_str(RobotTopic::Command, i),
        }
    }

    /// Parses a service name.
    pub fn parse(name: &str) -> Option<Topic> {
        if name == services::TRUTH_SERVICE {
            return Some(Topic::Truth);
        }
        let rest = name.strip_prefix("swarm/robot/")?;
        let (i, kind) = rest.split_once('/')?;
        let i: usize = i.parse().ok()?;
        match kind {
            "odometry" => Some(Topic::Odometry(i)),
            "neighbors" => Some(Topic::Neighbors(i)),
            "command" => Some(Topic::Command(i)),
            _ => None,
        }
    }

    /// The schema of its messages.
    pub fn def(self) -> &'static MsgDef {
        match self {
            Topic::Truth => &schema::TRUTH,
            Topic::Odometry(_) => &schema::ODOMETRY,
            Topic::Neighbors(_) => &schema::NEIGHBORS,
            Topic::Command(_) => &schema::COMMAND,
        }
    }
}

/// Per-channel bookkeeping of the recorder.
#[derive(Debug, Clone, Default)]
struct ChannelState {
    id: u16,
    next_seq: u64,
    messages: u64,
    lost: u64,
}

impl ChannelState {
    fn saw(&mut self, seq: u64) {
        if seq > self.next_seq {
            self.lost += seq - self.next_seq;
        }
        self.next_seq = seq + 1;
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
}

fn mcap_err(what: &str) -> impl Fn(mcap::McapError) -> String + '_ {
    move |e| format!("{what}: {e}")
}

impl<W: Write + Seek> McapRecorder<W> {
    /// Starts a recording of `robots` robots on `w`: header, schemas, channels, the `swarm`
    /// metadata and the scenario attachment.
    pub fn new(w: W, sc: &Scenario, robots: usize, mode: &str) -> Result<Self, String> {
        let opts = mcap::WriteOptions::new()
            .profile("ros1")
            .library(format!("swarm {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(0);
        let mut writer = opts.create(w).map_err(mcap_err("starting the MCAP file"))?;
        let mut schema_ids = BTreeMap::new();
        for def in schema::RECORDED {
            let id = writer
                .add_schema(def.name, schema::SCHEMA_ENCODING, def.definition().as_bytes())
                .map_err(mcap_err("writing a schema"))?;
            schema_ids.insert(def.name, id);
        }
        let mut channel = |topic: Topic| -> Result<ChannelState, String> {
            let id = writer
                .add_channel(schema_ids[topic.def().name], &topic.name(), schema::MESSAGE_ENCODING, &BTreeMap::new())
                .map_err(mcap_err("writing a channel"))?;
            Ok(ChannelState { id, ..Default::default() })
        };
        let truth = channel(Topic::Truth)?;
        let odometry = (0..robots).map(|i| channel(Topic::Odometry(i))).collect::<Result<Vec<_>, _>>()?;
        let neighbors = (0..robots).map(|i| channel(Topic::Neighbors(i))).collect::<Result<Vec<_>, _>>()?;
        let command = (0..robots).map(|i| channel(Topic::Command(i))).collect::<Result<Vec<_>, _>>()?;
        let meta = BTreeMap::from([
            ("scenario".to_string(), sc.name.clone()),
            ("controller".to_string(), sc.controller.kind.as_str().to_string()),
            ("seed".to_string(), sc.seed.to_string()),
            ("robots".to_string(), robots.to_string()),
            ("mode".to_string(), mode.to_string()),
            ("physics_dt_ns".to_string(), sc.timing.dt_ns().to_string()),
            ("control_every".to_string(), sc.timing.control_every().to_string()),
            ("r_s".to_string(), sc.controller.r_s.to_string()),
            ("log_time".to_string(), "sample time (ns of simulated time)".to_string()),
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
        Ok(Self { writer, truth, odometry, neighbors, command, scratch: Vec::with_capacity(16 << 10) })
    }

    fn state(&mut self, topic: Topic) -> Result<&mut ChannelState, String> {
        let s = match topic {
            Topic::Truth => Some(&mut self.truth),
            Topic::Odometry(i) => self.odometry.get_mut(i),
            Topic::Neighbors(i) => self.neighbors.get_mut(i),
            Topic::Command(i) => self.command.get_mut(i),
        };
        s.ok_or_else(|| format!("no channel for {}", topic.name()))
    }

    fn write_bytes(&mut self, topic: Topic, h: &Header, bytes: &[u8]) -> Result<(), String> {
        let st = self.state(topic)?;
        st.saw(h.seq);
        let header = MessageHeader {
            channel_id: st.id,
            sequence: h.seq as u32,
            log_time: h.sample_time_ns,
            publish_time: h.publish_time_ns,
        };
        self.writer.write_to_known_channel(&header, bytes).map_err(mcap_err("writing a message"))
    }

    /// Records one sample of `topic` (a truth sample in its compact wire form, the others as
    /// their bytes).
    pub fn write<T: Message>(&mut self, topic: Topic, v: &T) -> Result<(), String> {
        if let Some(t) = (v as &dyn std::any::Any).downcast_ref::<swarm_runtime::msg::Truth>() {
            let mut buf = std::mem::take(&mut self.scratch);
            buf.clear();
            schema::encode_truth(t, &mut buf);
            let r = self.write_bytes(topic, v.header(), &buf);
            self.scratch = buf;
            return r;
        }
        self.write_bytes(topic, v.header(), schema::as_bytes(v))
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

    /// Messages recorded and lost, in all and per kind (`truth_messages`, `odometry_lost`, …).
    pub fn counts(&self) -> BTreeMap<String, u64> {
        let mut out = BTreeMap::from([("messages".to_string(), self.messages()), ("lost".to_string(), self.lost())]);
        for (kind, v) in [
            ("truth", std::slice::from_ref(&self.truth)),
            ("odometry", &self.odometry[..]),
            ("neighbors", &self.neighbors[..]),
            ("command", &self.command[..]),
        ] {
            out.insert(format!("{kind}_messages"), v.iter().map(|c| c.messages).sum());
            out.insert(format!("{kind}_lost"), v.iter().map(|c| c.lost).sum());
        }
        out
    }

    /// Writes the `recorder` metadata ([`Self::counts`] and `extra`) and the summary; returns
    /// the writer's output.
    pub fn finish(mut self, extra: BTreeMap<String, String>) -> Result<W, String> {
        let mut meta: BTreeMap<String, String> = self.counts().into_iter().map(|(k, v)| (k, v.to_string())).collect();
        meta.extend(extra);
        self.writer
            .write_metadata(&mcap::records::Metadata { name: "recorder".into(), metadata: meta })
            .map_err(mcap_err("writing the recorder metadata"))?;
        self.writer.finish().map_err(mcap_err("finishing the MCAP file"))?;
        Ok(self.writer.into_inner())
    }
}

/// Receives every sample waiting on `sub`, zero-copy, and hands it to `f`; returns how many.
fn drain<T: Message>(
    sub: &Subscriber<iceoryx2::prelude::ipc::Service, T, ()>,
    mut f: impl FnMut(&T) -> Result<(), String>,
) -> Result<u64, String> {
    let mut n = 0;
    while let Some(s) = sub.receive().map_err(|e| format!("receiving a sample: {e:?}"))? {
        f(s.payload())?;
        n += 1;
    }
    Ok(n)
}

/// The `swarm record` process: see the module documentation.
pub fn run_recorder(args: &ChildArgs) -> Result<(), String> {
    let stop = ipc::install_stop_handler().map_err(|e| e.to_string())?;
    let sc = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    sc.prepare().map_err(|e| e.to_string())?;
    let n = sc.robots;
    let cfg = ipc::domain_config(&args.domain).map_err(|e| e.to_string())?;
    let node = ipc::create_node(&cfg, "recorder").map_err(|e| e.to_string())?;
    let e = |e: ipc::IpcError| e.to_string();
    let truth = ipc::truth_subscriber(&node).map_err(e)?;
    let odom = (0..n).map(|i| ipc::odometry_subscriber(&node, i)).collect::<Result<Vec<_>, _>>().map_err(e)?;
    let nbrs = (0..n).map(|i| ipc::neighbors_subscriber(&node, i)).collect::<Result<Vec<_>, _>>().map_err(e)?;
    let cmds = (0..n).map(|i| ipc::command_subscriber(&node, i)).collect::<Result<Vec<_>, _>>().map_err(e)?;
    let progress = ipc::recorder_progress_publisher(&node).map_err(e)?;
    let wake_name = services::recorder_wake_service().map_err(e)?;
    let wake = services::open_event(&node, &wake_name)
        .map_err(e)?
        .listener_builder()
        .create()
        .map_err(|err| format!("creating the listener on {}: {err:?}", wake_name.as_str()))?;

    let mode = if args.lockstep { "lockstep" } else { "realtime" };
    let path = args.run_dir.join(RECORD_FILE);
    let file = File::create(&path).map_err(|err| format!("cannot create {}: {err}", path.display()))?;
    let mut rec = McapRecorder::new(BufWriter::with_capacity(1 << 20, file), &sc, n, mode)?;

    launch::ready_and_wait_start(args, ipc::monotonic_ns)?;
    if !args.lockstep {
        // SAFETY: plain setpriority(2) on this process.
        unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, REALTIME_NICE) };
    }
    let started = ipc::monotonic_ns();
    let mut stats = ProcessStats { name: "recorder".into(), ..Default::default() };
    let timeout = if args.lockstep { ipc::STOP_POLL } else { REALTIME_DRAIN };
    let mut newest_truth: Option<u64> = None;
    let mut reported: Option<u64> = None;
    let (mut pass_max_ns, mut pass_sum_ns, mut truth_backlog_max) = (0u64, 0u64, 0u64);

    let mut pass = |rec: &mut McapRecorder<_>, newest_truth: &mut Option<u64>| -> Result<u64, String> {
        // truth first: a report for its newest sample time covers everything published before
        let mut got = drain(truth.subscriber(), |t| {
            *newest_truth = Some(t.header.sample_time_ns);
            rec.write(Topic::Truth, t)
        })?;
        truth_backlog_max = truth_backlog_max.max(got);
        for i in 0..n {
            got += drain(odom[i].subscriber(), |m: &Odometry| rec.write(Topic::Odometry(i), m))?;
            got += drain(nbrs[i].subscriber(), |m: &Neighbors| rec.write(Topic::Neighbors(i), m))?;
            got += drain(cmds[i].subscriber(), |m: &Command| rec.write(Topic::Command(i), m))?;
        }
        Ok(got)
    };

    loop {
        let stopping = stop.load(Ordering::SeqCst);
        if !stopping {
            match ipc::listener_timed_wait(&wake, timeout) {
                Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {}
                Err(err) => return Err(format!("waiting on {}: {err:?}", wake_name.as_str())),
            }
        }
        let begin = ipc::monotonic_ns();
        stats.received += pass(&mut rec, &mut newest_truth)?;
        let took = ipc::monotonic_ns() - begin;
        pass_max_ns = pass_max_ns.max(took);
        pass_sum_ns += took;
        stats.loops += 1;
        if newest_truth.is_some() && newest_truth != reported {
            let p = RecorderProgress {
                header: Header { sample_time_ns: newest_truth.unwrap_or(0), ..Default::default() },
                messages: rec.messages(),
                lost: rec.lost(),
            };
            progress.publish(p).map_err(e)?;
            stats.published += 1;
            reported = newest_truth;
        }
        if stopping {
            break;
        }
    }

    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    let (messages, lost) = (rec.messages(), rec.lost());
    for (k, v) in rec.counts() {
        stats.extra.insert(k, v as f64);
    }
    let mut w = rec.finish(BTreeMap::from([("mode".to_string(), mode.to_string())]))?;
    w.flush().map_err(|err| format!("writing {}: {err}", path.display()))?;
    drop(w);
    if lost > 0 {
        eprintln!("recorder: {lost} of {} messages were lost (gaps in the sequence numbers)", messages + lost);
    }
    stats.extra.insert("pass_max_us".into(), pass_max_ns as f64 * 1e-3);
    if stats.loops > 0 {
        stats.extra.insert("pass_mean_us".into(), pass_sum_ns as f64 / stats.loops as f64 * 1e-3);
    }
    stats.extra.insert("truth_backlog_max".into(), truth_backlog_max as f64);
    stats.extra.insert("queue_capacity".into(), services::STEP_TOPIC_BUFFER as f64);
    stats.extra.insert("file_bytes".into(), std::fs::metadata(&path).map(|m| m.len() as f64).unwrap_or(0.0));
    stats.finish(wall);
    stats.write(&args.stats_path("recorder")).map_err(|err| format!("cannot write statistics: {err}"))?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Reading

/// One truth sample as recorded: the stamps and the valid robots.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSample {
    pub header: Header,
    pub robots: Vec<RobotTruth>,
}

/// A recording, decoded into the payload types (message order within a channel = file order).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub truth: Vec<TruthSample>,
    pub odometry: Vec<Vec<Odometry>>,
    pub neighbors: Vec<Vec<Neighbors>>,
    pub commands: Vec<Vec<Command>>,
    /// Metadata records by name (`swarm`, `recorder`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The scenario attachment, if present.
    pub scenario_toml: Option<String>,
    /// Messages per MCAP channel topic, as the file's statistics record gives them.
    pub channel_counts: BTreeMap<String, u64>,
}

/// Reads a whole MCAP file into memory.
pub fn read_file(path: &Path) -> Result<Vec<u8>, String> {
    std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
}

impl Recording {
    /// Reads `path` (calls `progress` with the bytes of the file consumed so far, now and then).
    pub fn read(path: &Path, mut progress: impl FnMut(u64, u64)) -> Result<Self, String> {
        let buf = read_file(path)?;
        let bad = |e: mcap::McapError| format!("{} is not a readable MCAP file: {e}", path.display());
        let summary = mcap::Summary::read(&buf).map_err(bad)?.ok_or_else(|| {
            format!("{} has no summary section (the recorder did not finish it; was it killed?)", path.display())
        })?;
        let mut rec = Recording::default();
        for idx in &summary.metadata_indexes {
            let m = mcap::read::metadata(&buf, idx).map_err(bad)?;
            rec.metadata.insert(m.name, m.metadata);
        }
        for idx in &summary.attachment_indexes {
            if idx.name == "scenario.toml" {
                let a = mcap::read::attachment(&buf, idx).map_err(bad)?;
                rec.scenario_toml = Some(String::from_utf8_lossy(&a.data).into_owned());
            }
        }
        if let Some(stats) = &summary.stats {
            for (id, count) in &stats.channel_message_counts {
                if let Some(ch) = summary.channels.get(id) {
                    rec.channel_counts.insert(ch.topic.clone(), *count);
                }
            }
        }
        let total = buf.len() as u64;
        fn grow<T>(v: &mut Vec<Vec<T>>, i: usize) {
            if v.len() <= i {
                v.resize_with(i + 1, Vec::new);
            }
        }
        for (k, m) in mcap::MessageStream::new(&buf).map_err(bad)?.enumerate() {
            let m = m.map_err(bad)?;
            let topic = Topic::parse(&m.channel.topic)
                .ok_or_else(|| format!("{}: unknown channel {}", path.display(), m.channel.topic))?;
            let wrong = || {
                format!("{}: a message on {} does not decode as {}", path.display(), m.channel.topic, topic.def().name)
            };
            match topic {
                Topic::Truth => {
                    let t = schema::decode_truth(&m.data).ok_or_else(wrong)?;
                    rec.truth.push(TruthSample { header: t.header, robots: t.robots[..t.count as usize].to_vec() });
                }
                Topic::Odometry(i) => {
                    grow(&mut rec.odometry, i);
                    rec.odometry[i].push(schema::from_bytes(&m.data).ok_or_else(wrong)?);
                }
                Topic::Neighbors(i) => {
                    grow(&mut rec.neighbors, i);
                    rec.neighbors[i].push(schema::from_bytes(&m.data).ok_or_else(wrong)?);
                }
                Topic::Command(i) => {
                    grow(&mut rec.commands, i);
                    rec.commands[i].push(schema::from_bytes(&m.data).ok_or_else(wrong)?);
                }
            }
            if k % 65536 == 0 {
                progress(0, total);
            }
        }
        progress(total, total);
        Ok(rec)
    }

    /// Number of robots (from the metadata, else from the channels seen).
    pub fn robots(&self) -> usize {
        self.metadata
            .get("swarm")
            .and_then(|m| m.get("robots"))
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| self.truth.first().map_or(self.odometry.len(), |t| t.robots.len()))
    }
}

/// Decodes every message of an MCAP file through its schema's definition (the generic path a
/// foreign reader takes, see [`schema::flatten`]) and calls `f(topic, log_time, flat)`.
pub fn for_each_flat(
    buf: &[u8],
    mut f: impl FnMut(&str, u64, &schema::Flat) -> Result<(), String>,
) -> Result<u64, String> {
    let bad = |e: mcap::McapError| format!("not a readable MCAP file: {e}");
    let mut n = 0;
    for m in mcap::MessageStream::new(buf).map_err(bad)? {
        let m = m.map_err(bad)?;
        let topic = Topic::parse(&m.channel.topic).ok_or_else(|| format!("unknown channel {}", m.channel.topic))?;
        let def = topic.def();
        if let Some(s) = &m.channel.schema {
            if s.name != def.name || s.encoding != schema::SCHEMA_ENCODING {
                return Err(format!(
                    "channel {} has schema {} ({}), expected {}",
                    m.channel.topic, s.name, s.encoding, def.name
                ));
            }
        }
        let flat = schema::flatten(def, &m.data).map_err(|e| format!("{}: {e}", m.channel.topic))?;
        f(&m.channel.topic, m.log_time, &flat)?;
        n += 1;
    }
    Ok(n)
}
