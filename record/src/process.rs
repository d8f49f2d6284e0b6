//! The `swarm record` process: its ports in the run's domain, the drain loop, and its
//! statistics.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, bail};
use iceoryx2::node::Node;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ServiceName;
use swarm_runtime::ipc::{self, services, Message, TopicPublisher, TopicSubscriber};
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::protocol;
use swarm_runtime::protocol::ChildArgs;
use swarm_runtime::report::stats::{NodeStats, RecorderStats};
use swarm_runtime::report::ProcessStats;
use swarm_runtime::wire::msg::{Command, Header, Neighbors, Odometry, RecorderProgress, RobotTruth, Truth};
use swarm_runtime::wire::schema;

use super::{McapRecorder, RecordError, Topic, FLUSH_EVERY, REALTIME_DRAIN, REALTIME_NICE, RECORD_FILE, WRITE_QUEUE_S};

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
}

/// Receives every sample waiting on `sub` and hands it to `f`; returns how many.
fn drain<T: Message>(
    sub: &Subscriber<IpcService, T, ()>,
    mut f: impl FnMut(&T) -> anyhow::Result<()>,
) -> anyhow::Result<u64> {
    let mut n = 0;
    while let Some(s) = sub.receive().map_err(|e| anyhow!("receiving a sample: {e:?}"))? {
        f(s.payload())?;
        n += 1;
    }
    Ok(n)
}

/// A sample copied out of shared memory for the writer thread: a truth sample in its wire form
/// (the valid robots only, what the recording holds: not the whole 128-robot table), the
/// neighbours boxed.
enum Owned {
    Truth(Header, Vec<u8>),
    Odometry(usize, Odometry),
    Neighbors(usize, Box<Neighbors>),
    Command(usize, Command),
}

/// What the writer has written so far, for the progress reports of the receiving thread.
#[derive(Default)]
struct Written {
    messages: AtomicU64,
    lost: AtomicU64,
}

/// Samples handed to the writer thread at once: the drain thread sends its samples in batches
/// of at most this many, a full batch at once and a partly filled one at the end of the first
/// pass [`REALTIME_DRAIN`] after the last batch went, so that the writer is woken once a batch,
/// not once a sample (in lock-step, a pass every control tick, once in several ticks).
const BATCH: usize = 1024;

/// The receiving side's end of the queue to the writer thread, filling one batch at a time.
/// Lock-step: a full queue blocks the receiver (it then reports no progress, so the world waits:
/// nothing is lost). Realtime: a full queue (the writer more than [`WRITE_QUEUE_S`] behind) drops
/// the batch, which the writer then counts as lost from the gaps in the publishers' sequence
/// numbers.
struct ToWriter {
    tx: SyncSender<Vec<Owned>>,
    block: bool,
    batch: Vec<Owned>,
    /// When the last batch went (CLOCK_MONOTONIC ns).
    sent_ns: u64,
}

impl ToWriter {
    fn new(tx: SyncSender<Vec<Owned>>, block: bool) -> Self {
        ToWriter { tx, block, batch: Vec::with_capacity(BATCH), sent_ns: ipc::monotonic_ns() }
    }

    /// The end of a drain pass: the batch so far goes if the last one went [`REALTIME_DRAIN`]
    /// ago or more.
    fn pass_done(&mut self, now_ns: u64) -> anyhow::Result<()> {
        if now_ns.saturating_sub(self.sent_ns) >= REALTIME_DRAIN.as_nanos() as u64 {
            self.flush()?;
        }
        Ok(())
    }

    /// Adds `s` to the batch; a full batch goes to the writer.
    fn send(&mut self, s: Owned) -> anyhow::Result<()> {
        self.batch.push(s);
        if self.batch.len() >= BATCH {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands the batch so far to the writer (a full batch, a due one at a pass's end, the last
    /// one at the stop).
    fn flush(&mut self) -> anyhow::Result<()> {
        if self.batch.is_empty() {
            return Ok(());
        }
        self.sent_ns = ipc::monotonic_ns();
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let gone = || anyhow!("the recorder's writer thread stopped");
        if self.block {
            return self.tx.send(batch).map_err(|_| gone());
        }
        match self.tx.try_send(batch) {
            Ok(()) | Err(TrySendError::Full(_)) => Ok(()),
            Err(TrySendError::Disconnected(_)) => Err(gone()),
        }
    }
}

/// Queue length (samples) for [`WRITE_QUEUE_S`] of the run's traffic: per physics step one
/// truth, one odometry and one neighbours sample per robot, and the commands of the control
/// ticks.
fn queue_len(sc: &Scenario) -> usize {
    let steps = (WRITE_QUEUE_S / sc.timing.physics_dt_s).ceil().max(1.0) as usize;
    let ticks = (WRITE_QUEUE_S / sc.timing.control_period_s).ceil().max(1.0) as usize;
    steps * (1 + 2 * sc.robots) + ticks * sc.robots
}

/// Batches the writer's queue holds: [`queue_len`] samples in full batches, and one partly
/// filled batch for each [`REALTIME_DRAIN`] of [`WRITE_QUEUE_S`] (at most one goes that often),
/// so that it holds at least [`WRITE_QUEUE_S`] of the run's traffic.
fn queue_batches(sc: &Scenario) -> usize {
    let passes = (WRITE_QUEUE_S / REALTIME_DRAIN.as_secs_f64()).ceil() as usize;
    queue_len(sc).div_ceil(BATCH) + passes
}

/// Bytes of a truth sample's wire form before its robot table.
const TRUTH_WIRE_HEAD: usize = std::mem::offset_of!(Truth, robots);

/// The writer thread: writes every queued sample into the MCAP file, ends and flushes a chunk
/// every [`FLUSH_EVERY`], until the receiving side hangs up; returns the recorder to finish.
/// `nice`: lower this thread's CPU priority (realtime: the writing, chunk compression included,
/// yields to the swarm; the receiving thread does not, so a busy machine delays the file, not
/// the draining of the shared-memory queues).
fn spawn_writer(
    mut rec: FileRecorder,
    rx: Receiver<Vec<Owned>>,
    written: Arc<Written>,
    nice: bool,
) -> std::io::Result<JoinHandle<anyhow::Result<FileRecorder>>> {
    std::thread::Builder::new().name("recorder-writer".into()).spawn(move || {
        if nice {
            // SAFETY: plain setpriority(2); with who = 0 Linux applies it to the calling thread.
            unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, REALTIME_NICE) };
        }
        let mut next_flush = ipc::monotonic_ns() + FLUSH_EVERY.as_nanos() as u64;
        let mut since_count = 0usize;
        loop {
            match rx.recv_timeout(FLUSH_EVERY) {
                Ok(batch) => {
                    for s in &batch {
                        write_owned(&mut rec, s)?;
                    }
                    since_count += batch.len();
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            let now = ipc::monotonic_ns();
            if since_count >= 256 || now >= next_flush {
                written.messages.store(rec.messages(), Ordering::Relaxed);
                written.lost.store(rec.lost(), Ordering::Relaxed);
                since_count = 0;
            }
            if now >= next_flush {
                rec.flush()?;
                next_flush = now + FLUSH_EVERY.as_nanos() as u64;
            }
        }
        rec.flush()?;
        Ok(rec)
    })
}

fn write_owned(rec: &mut FileRecorder, s: &Owned) -> Result<(), RecordError> {
    match s {
        Owned::Truth(h, wire) => rec.write_truth_wire(h, wire),
        Owned::Odometry(i, m) => rec.write(Topic::Odometry(*i), m),
        Owned::Neighbors(i, m) => rec.write(Topic::Neighbors(*i), m.as_ref()),
        Owned::Command(i, m) => rec.write(Topic::Command(*i), m),
    }
}

/// The `swarm record` process: see the module documentation.
pub fn run_recorder(args: &ChildArgs) -> anyhow::Result<()> {
    let stop = ipc::install_stop_handler()?;
    let sc = Scenario::load(&args.scenario)?;
    sc.prepare()?;
    let n = sc.robots;
    let ports = Ports::open(&args.domain, n)?;
    let mode = if args.stepping.is_lockstep() { "lockstep" } else { "realtime" };
    let path = args.run_dir.join(RECORD_FILE);
    let file = File::create(&path).map_err(|err| anyhow!("cannot create {}: {err}", path.display()))?;
    let mut rec = McapRecorder::new(BufWriter::with_capacity(1 << 20, file), &sc, n, mode)?;
    tracing::info!("recording {} robots' topics to {}", n, path.display());

    let t0 = protocol::ready_and_wait_start(args, ipc::monotonic_ns)?;
    rec.set_log_anchor(swarm_runtime::ipc::unix_ns_at(t0));
    let written = Arc::new(Written::default());
    let (tx, rx) = mpsc::sync_channel(queue_batches(&sc));
    let writer = spawn_writer(rec, rx, written.clone(), !args.stepping.is_lockstep())
        .map_err(|e| anyhow!("cannot start the recorder's writer thread: {e}"))?;
    let started = ipc::monotonic_ns();
    let mut stats = ProcessStats::new("recorder", NodeStats::Recorder(RecorderStats::default()));
    let timeout = if args.stepping.is_lockstep() { ipc::STOP_POLL } else { REALTIME_DRAIN };
    let mut passes = Passes::default();
    let mut to = ToWriter::new(tx, args.stepping.is_lockstep());
    let received = ports.record_until(stop, timeout, &mut to, &written, &mut stats, &mut passes);
    drop(to); // the writer writes what is queued, then ends
    let rec = match writer.join() {
        Ok(r) => r.map_err(|e| on_file(e, &path))?,
        Err(_) => bail!("the recorder's writer thread panicked"),
    };
    received?; // a receive error once the file is safe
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

    /// Drains every queue into the writer's queue each time the world wakes the recorder (or
    /// every `timeout`) until the stop flag, then once more; reports its progress after each
    /// pass (the newest truth taken off shared memory; what the writer has written so far).
    fn record_until(
        &self,
        stop: &AtomicBool,
        timeout: Duration,
        to: &mut ToWriter,
        written: &Written,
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
            stats.received += self.pass(to, p)?;
            let took = ipc::monotonic_ns() - begin;
            p.max_ns = p.max_ns.max(took);
            p.sum_ns += took;
            stats.loops += 1;
            if p.newest_truth.is_some() && p.newest_truth != p.reported {
                let progress = RecorderProgress {
                    header: Header { sample_time_ns: p.newest_truth.unwrap_or(0), ..Default::default() },
                    messages: written.messages.load(Ordering::Relaxed),
                    lost: written.lost.load(Ordering::Relaxed),
                };
                self.progress.publish(progress)?;
                stats.published += 1;
                p.reported = p.newest_truth;
            }
            if stopping {
                return to.flush();
            }
        }
    }

    /// One pass over every queue; returns how many samples it took.
    fn pass(&self, to: &mut ToWriter, p: &mut Passes) -> anyhow::Result<u64> {
        // truth first: a report for its newest sample time covers everything published before
        let newest = &mut p.newest_truth;
        let mut got = drain(self.truth.subscriber(), |t| {
            *newest = Some(t.header.sample_time_ns);
            let mut wire = Vec::with_capacity(TRUTH_WIRE_HEAD + t.count as usize * size_of::<RobotTruth>());
            schema::encode_truth(t, &mut wire);
            to.send(Owned::Truth(t.header, wire))
        })?;
        p.truth_backlog_max = p.truth_backlog_max.max(got);
        for i in 0..self.odom.len() {
            got += drain(self.odom[i].subscriber(), |m: &Odometry| to.send(Owned::Odometry(i, *m)))?;
            got += drain(self.nbrs[i].subscriber(), |m: &Neighbors| to.send(Owned::Neighbors(i, Box::new(*m))))?;
            got += drain(self.cmds[i].subscriber(), |m: &Command| to.send(Owned::Command(i, *m)))?;
        }
        to.pass_done(ipc::monotonic_ns())?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn odom(seq: u64) -> Owned {
        Owned::Odometry(0, Odometry { header: Header { seq, ..Default::default() }, ..Default::default() })
    }

    #[test]
    fn the_writer_queue_holds_half_a_second_of_the_runs_traffic() {
        let mut sc = Scenario::paper_sim();
        sc.robots = 10;
        // 500 physics steps (truth + 10 odometry + 10 neighbours) and 25 control ticks of 10 commands
        assert_eq!(queue_len(&sc), 500 * 21 + 25 * 10);
    }

    #[test]
    fn the_writer_queue_holds_half_a_second_in_batches() {
        let mut sc = Scenario::paper_sim();
        sc.robots = 10;
        // 10 750 samples in full batches, and the partial batch of each of 50 drain periods
        assert_eq!(queue_batches(&sc), 10_750usize.div_ceil(BATCH) + 50);
    }

    fn seqs(rx: &mpsc::Receiver<Vec<Owned>>) -> Vec<Vec<u64>> {
        let seq = |s: &Owned| if let Owned::Odometry(_, o) = s { o.header.seq } else { 99 };
        rx.try_iter().map(|b| b.iter().map(seq).collect()).collect()
    }

    #[test]
    fn samples_go_in_batches_realtime_drops_when_the_writer_is_behind_lockstep_waits() {
        let (tx, rx) = mpsc::sync_channel(2);
        let mut rt = ToWriter::new(tx, false);
        rt.send(odom(0)).unwrap();
        rt.send(odom(1)).unwrap();
        assert!(seqs(&rx).is_empty(), "nothing goes before the pass ends or the batch is full");
        rt.pass_done(rt.sent_ns + REALTIME_DRAIN.as_nanos() as u64 - 1).unwrap();
        assert!(seqs(&rx).is_empty(), "a pass soon after the last batch keeps its samples");
        rt.pass_done(rt.sent_ns + REALTIME_DRAIN.as_nanos() as u64).unwrap();
        rt.flush().unwrap(); // an empty batch is not sent
        assert_eq!(seqs(&rx), [vec![0, 1]]);
        for k in 2..2 + 3 * BATCH as u64 {
            rt.send(odom(k)).unwrap(); // the 3rd full batch finds the queue full: dropped, no error
        }
        let got = seqs(&rx);
        assert_eq!(got.len(), 2, "{got:?}");
        assert_eq!(got[0], (2..2 + BATCH as u64).collect::<Vec<_>>());
        assert_eq!(got[1][0], 2 + BATCH as u64, "the writer sees a gap after it: a batch lost");

        let (tx, rx) = mpsc::sync_channel(1);
        let mut ls = ToWriter::new(tx, true);
        let reader = std::thread::spawn(move || rx.iter().map(|b| b.len()).sum::<usize>());
        for k in 0..10 * BATCH as u64 + 3 {
            ls.send(odom(k)).unwrap(); // blocks until the writer took the previous batch
        }
        ls.flush().unwrap();
        drop(ls);
        assert_eq!(reader.join().unwrap(), 10 * BATCH + 3, "lock-step loses nothing");

        let (tx, rx) = mpsc::sync_channel(1);
        drop(rx);
        let mut gone = ToWriter::new(tx, false);
        gone.send(odom(0)).unwrap();
        let err = gone.flush().unwrap_err();
        assert!(err.to_string().contains("writer thread stopped"), "{err}");
    }
}
