//! The `swarm record` process: its ports in the run's domain, the drain loop, and its
//! statistics.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{anyhow, bail};
use iceoryx2::node::Node;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ServiceName;
use swarm_runtime::ipc::{self, services, Message, TopicPublisher, TopicSubscriber};
use swarm_runtime::launch::stats::{NodeStats, RecorderStats};
use swarm_runtime::launch::{self, ChildArgs, ProcessStats};
use swarm_runtime::msg::{Command, Header, Neighbors, Odometry, RecorderProgress, Truth};
use swarm_runtime::scenario::Scenario;

use super::{McapRecorder, RecordError, Topic, FLUSH_EVERY, REALTIME_DRAIN, REALTIME_NICE, RECORD_FILE};

type IpcService = iceoryx2::prelude::ipc::Service;
type FileRecorder = McapRecorder<BufWriter<File>>;

/// The recorder's ports: every topic's subscriber, the progress publisher, the wake listener.
struct Ports {
    truth: TopicSubscriber<Truth>,
    odom: Vec<TopicSubscriber<Odometry>>,
    nbrs: Vec<TopicSubscriber<Neighbors>>,
    cmds: Vec<TopicSubscriber<Command>>,
    progress: TopicPublisher<RecorderProgress>,
    wake: Listener<IpcService>,
    wake_name: ServiceName,
    _node: Node<IpcService>,
}

/// Bookkeeping of the drain passes.
#[derive(Default)]
struct Passes {
    /// Sample time of the newest truth sample recorded, and the one last reported.
    newest_truth: Option<u64>,
    reported: Option<u64>,
    max_ns: u64,
    sum_ns: u64,
    truth_backlog_max: u64,
    /// When the next chunk goes to the file (CLOCK_MONOTONIC ns).
    next_flush_ns: u64,
}

/// Receives every sample waiting on `sub`, zero-copy, and hands it to `f`; returns how many.
fn drain<T: Message>(
    sub: &Subscriber<IpcService, T, ()>,
    mut f: impl FnMut(&T) -> Result<(), RecordError>,
) -> anyhow::Result<u64> {
    let mut n = 0;
    while let Some(s) = sub.receive().map_err(|e| anyhow!("receiving a sample: {e:?}"))? {
        f(s.payload())?;
        n += 1;
    }
    Ok(n)
}

/// The `swarm record` process: see the module documentation.
pub fn run_recorder(args: &ChildArgs) -> anyhow::Result<()> {
    let stop = ipc::install_stop_handler()?;
    let sc = Scenario::load(&args.scenario)?;
    sc.prepare()?;
    let n = sc.robots;
    let ports = Ports::open(&args.domain, n)?;
    let mode = if args.lockstep { "lockstep" } else { "realtime" };
    let path = args.run_dir.join(RECORD_FILE);
    let file = File::create(&path).map_err(|err| anyhow!("cannot create {}: {err}", path.display()))?;
    let mut rec = McapRecorder::new(BufWriter::with_capacity(1 << 20, file), &sc, n, mode)?;
    tracing::info!("recording {} robots' topics to {}", n, path.display());

    let t0 = launch::ready_and_wait_start(args, ipc::monotonic_ns)?;
    rec.set_log_anchor(crate::live::unix_ns_at(t0));
    if !args.lockstep {
        // SAFETY: plain setpriority(2) on this process.
        unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, REALTIME_NICE) };
    }
    let started = ipc::monotonic_ns();
    let mut stats = ProcessStats::new("recorder", NodeStats::Recorder(RecorderStats::default()));
    let timeout = if args.lockstep { ipc::STOP_POLL } else { REALTIME_DRAIN };
    let mut passes = Passes::default();
    ports.record_until(stop, timeout, &mut rec, &mut stats, &mut passes).map_err(|e| on_file(e, &path))?;
    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    finish(rec, &path, mode, stats, &passes, wall, args).map_err(|e| on_file(e, &path))
}

impl Ports {
    fn open(domain: &str, n: usize) -> anyhow::Result<Self> {
        let cfg = ipc::domain_config(domain)?;
        let node = ipc::create_node(&cfg, "recorder")?;
        let truth = ipc::truth_subscriber(&node)?;
        let odom = (0..n).map(|i| ipc::odometry_subscriber(&node, i)).collect::<Result<Vec<_>, _>>()?;
        let nbrs = (0..n).map(|i| ipc::neighbors_subscriber(&node, i)).collect::<Result<Vec<_>, _>>()?;
        let cmds = (0..n).map(|i| ipc::command_subscriber(&node, i)).collect::<Result<Vec<_>, _>>()?;
        let progress = ipc::recorder_progress_publisher(&node)?;
        let wake_name = services::recorder_wake_service()?;
        let wake = services::open_event(&node, &wake_name)?
            .listener_builder()
            .create()
            .map_err(|err| anyhow!("creating the listener on {}: {err:?}", wake_name.as_str()))?;
        Ok(Ports { truth, odom, nbrs, cmds, progress, wake, wake_name, _node: node })
    }

    /// Drains every queue each time the world wakes the recorder (or every `timeout`) until
    /// the stop flag, then once more; reports its progress after each pass.
    fn record_until(
        &self,
        stop: &AtomicBool,
        timeout: Duration,
        rec: &mut FileRecorder,
        stats: &mut ProcessStats,
        p: &mut Passes,
    ) -> anyhow::Result<()> {
        loop {
            let stopping = stop.load(Ordering::SeqCst);
            if !stopping {
                match ipc::listener_timed_wait(&self.wake, timeout) {
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                    Err(err) => bail!("waiting on {}: {err:?}", self.wake_name.as_str()),
                }
            }
            let begin = ipc::monotonic_ns();
            stats.received += self.pass(rec, p)?;
            let took = ipc::monotonic_ns() - begin;
            p.max_ns = p.max_ns.max(took);
            p.sum_ns += took;
            stats.loops += 1;
            let now = ipc::monotonic_ns();
            if now >= p.next_flush_ns {
                rec.flush()?;
                p.next_flush_ns = now + FLUSH_EVERY.as_nanos() as u64;
            }
            if p.newest_truth.is_some() && p.newest_truth != p.reported {
                let progress = RecorderProgress {
                    header: Header { sample_time_ns: p.newest_truth.unwrap_or(0), ..Default::default() },
                    messages: rec.messages(),
                    lost: rec.lost(),
                };
                self.progress.publish(progress)?;
                stats.published += 1;
                p.reported = p.newest_truth;
            }
            if stopping {
                return Ok(());
            }
        }
    }

    /// One pass over every queue; returns how many samples it recorded.
    fn pass(&self, rec: &mut FileRecorder, p: &mut Passes) -> anyhow::Result<u64> {
        // truth first: a report for its newest sample time covers everything published before
        let newest = &mut p.newest_truth;
        let mut got = drain(self.truth.subscriber(), |t| {
            *newest = Some(t.header.sample_time_ns);
            rec.write(Topic::Truth, t)
        })?;
        p.truth_backlog_max = p.truth_backlog_max.max(got);
        for i in 0..self.odom.len() {
            got += drain(self.odom[i].subscriber(), |m: &Odometry| rec.write(Topic::Odometry(i), m))?;
            got += drain(self.nbrs[i].subscriber(), |m: &Neighbors| rec.write(Topic::Neighbors(i), m))?;
            got += drain(self.cmds[i].subscriber(), |m: &Command| rec.write(Topic::Command(i), m))?;
        }
        Ok(got)
    }
}

/// A write error of the recording names the file, and a full disk as such (`no space left on
/// device writing runs/…/record.mcap`); other errors pass unchanged.
fn on_file(e: anyhow::Error, path: &Path) -> anyhow::Error {
    let io = match e.downcast_ref::<RecordError>() {
        Some(RecordError::Mcap { error: mcap::McapError::Io(io), .. }) => io,
        _ => match e.downcast_ref::<std::io::Error>() {
            Some(io) => io,
            None => return e,
        },
    };
    match io.raw_os_error() {
        Some(libc::ENOSPC) => anyhow!("no space left on device writing {}", path.display()),
        _ => anyhow!("{io} writing {}", path.display()),
    }
}

/// Finishes the file and writes the recorder's statistics.
fn finish(
    rec: FileRecorder,
    path: &Path,
    mode: &str,
    mut stats: ProcessStats,
    p: &Passes,
    wall: f64,
    args: &ChildArgs,
) -> anyhow::Result<()> {
    let (messages, lost) = (rec.messages(), rec.lost());
    let recorded = rec.recorded();
    let mut w = rec.finish(BTreeMap::from([("mode".to_string(), mode.to_string())]))?;
    w.flush()?;
    drop(w);
    if lost > 0 {
        eprintln!("recorder: {lost} of {} messages were lost (gaps in the sequence numbers)", messages + lost);
    }
    stats.node = NodeStats::Recorder(RecorderStats {
        recorded,
        pass_max_us: p.max_ns as f64 * 1e-3,
        pass_mean_us: if stats.loops > 0 { p.sum_ns as f64 / stats.loops as f64 * 1e-3 } else { 0.0 },
        truth_backlog_max: p.truth_backlog_max,
        queue_capacity: services::STEP_TOPIC_BUFFER as u64,
        file_bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
    });
    stats.finish(wall);
    stats.write(&args.stats_path("recorder")).map_err(|err| anyhow!("cannot write statistics: {err}"))?;
    Ok(())
}
