//! The `robot_agent --robot i` process side: iceoryx2 ports, the lock-step and realtime loops
//! that feed robot i's [`Agent`] from its subscribers and publish what it returns, and what only
//! a process measures (compute time, wake jitter, pacing, CPU) into `stats/robot_agent-<i>.json`
//! and `latency/`.

use std::io::Write;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{ensure, Context};
use swarm_runtime::ipc::{self, IpcError, LatePolicy, Message, Pacer, PubSubFactory, TopicPublisher, TopicSubscriber};
use swarm_runtime::model::faults::FaultKind;
use swarm_runtime::model::scenario::{RobotTopic, Scenario};
use swarm_runtime::protocol;
use swarm_runtime::protocol::{ChildArgs, InputPids, RobotArg};
use swarm_runtime::report;
use swarm_runtime::report::latency::{ProcessLatency, WakeJitter};
use swarm_runtime::report::stats::{AgentStats, NodeStats};
use swarm_runtime::report::ProcessStats;
use swarm_runtime::wire::msg::{Command, Neighbors, Odometry, FLAG_NO_COMMAND};

use crate::law::Factory;
use crate::task::{Agent, Input, WaitAction, Wake};

/// Lock-step: the wait for a simulated stream, which always comes (the world is the clock;
/// the wait still ends on a stop request).
const NO_DEADLINE: Duration = Duration::from_secs(24 * 3600);

/// The whole `main` of an agent binary named `bin` whose control law `make` builds (the built-in
/// `robot_agent`: [`crate::law::builtin`]; a controller of one's own: `examples/my_controller/`):
/// parses the child arguments the launcher passes, runs the agent, and turns an error into one
/// line on stderr and a non-zero exit status.
pub fn main(bin: &str, make: Factory) -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if protocol::wants_help(&argv) {
        println!("{}", ChildArgs::usage(bin, RobotArg::Required));
        return ExitCode::SUCCESS;
    }
    let args = match ChildArgs::parse(argv, RobotArg::Required) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{bin}: {e}\n{}", ChildArgs::usage(bin, RobotArg::Required));
            return ExitCode::from(2);
        }
    };
    match run_with(&args, make) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // (stderr may be a log on a full disk: a failed write must not panic)
            let _ = writeln!(std::io::stderr(), "{bin} {}: error: {e:#}", args.robot.unwrap_or(0));
            ExitCode::FAILURE
        }
    }
}

/// Runs robot `args.robot`'s agent with the scenario's built-in controller until the run ends
/// or a stop is requested, then writes its statistics and latency files.
pub fn run(args: &ChildArgs) -> anyhow::Result<()> {
    run_with(args, crate::law::builtin)
}

/// [`run`] with the control law `make` builds.
pub fn run_with(args: &ChildArgs, make: Factory) -> anyhow::Result<()> {
    args.apply_realtime(&format!("robot_agent {}", args.robot.unwrap_or(0)))?; // before any thread: every thread inherits it
    let stop = ipc::install_stop_handler()?;
    let i = args.robot.context("--robot is required")?;
    let sc = Scenario::load(&args.scenario)?;
    let prep = sc.prepare()?;
    ensure!(i < sc.robots, "--robot {i} is out of range: the scenario has {} robots (0..{})", sc.robots, sc.robots);
    let name = format!("robot_agent-{i}");
    let node = ipc::create_node(&args.ipc_config()?, &name)?;
    let ports = Ports {
        odom: ipc::odometry_subscriber(&node, i)?,
        nbr: ipc::neighbors_subscriber(&node, i)?,
        cmd: ipc::command_publisher(&node, i)?,
    };
    let mut connect = || -> Result<(), String> {
        let r = ports.odom.connect().and_then(|()| ports.nbr.connect()).and_then(|()| ports.cmd.connect());
        r.map_err(|e| e.to_string())
    };
    // everything that does not need the start is set up before it (the launcher chooses the
    // start time once every process is connected and waits on nothing else)
    let services = (ipc::open_odometry(&node, i)?, ipc::open_neighbors(&node, i)?);
    let mut agent = Agent::with_controller(&prep, i, args.stepping, make(&prep, i));
    let (t0, publishers) = protocol::ready_and_wait_agent_start(args, ipc::monotonic_ns, &mut connect)?;
    // launched: each input stream only from the process the launcher registered for it
    let ports = match publishers {
        Some(p) => ports.guarded(p, services.0, services.1),
        None => ports,
    };
    let _inbox = (!args.standalone).then(protocol::ControlInbox::spawn);
    let loop_cpu = report::cpu_times();
    let started = ipc::monotonic_ns();
    let period_ns = sc.timing.control_period_ns();
    // (stderr is the agent's log: a failed write must not fail the run)
    let _ = writeln!(std::io::stderr(), "{name}: control law `{}`", agent.controller_name());
    let mut m = Meter::new(&name, period_ns, !args.standalone);
    if args.stepping.is_lockstep() {
        lockstep(&ports, &mut agent, &mut m, stop)?;
    } else {
        realtime(&ports, &mut agent, &mut m, t0, period_ns)?;
    }
    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    m.finish(&agent, &args.run_dir, report::cpu_since(loop_cpu))?;
    m.stats.finish(wall);
    m.stats.write(&args.stats_path(&name)).context("cannot write statistics")?;
    Ok(())
}

/// Robot i's iceoryx2 ports.
struct Ports {
    odom: TopicSubscriber<Odometry>,
    nbr: TopicSubscriber<Neighbors>,
    cmd: TopicPublisher<Command>,
}

impl Ports {
    /// The input subscribers guarded ([`TopicSubscriber::guarded`]; `odom` and `nbr`: their
    /// services): the odometry and the neighbours are taken only from the processes in `p`
    /// (docs/CONTRACT.md "Who may feed an agent"); a stranger's samples are counted as
    /// `unauthorised` ([`count_strangers`]).
    fn guarded(self, p: InputPids, odom: PubSubFactory<Odometry>, nbr: PubSubFactory<Neighbors>) -> Self {
        let (odom, nbr) = (self.odom.guarded(odom), self.nbr.guarded(nbr));
        odom.admit(p.odometry);
        nbr.admit(p.neighbors);
        Self { odom, nbr, cmd: self.cmd }
    }
}

/// What the process measures: its statistics, the wake jitter, compute times, pacer skips.
struct Meter {
    stats: ProcessStats,
    wake: WakeJitter,
    compute_sum: u64,
    compute_max: u64,
    skipped_ticks: u64,
    /// Tell the launcher about the agent's input events as they happen (not standalone).
    live: bool,
    /// The agent's events up to here were looked at by [`Meter::announce`].
    announced: usize,
}

impl Meter {
    fn new(name: &str, period_ns: u64, live: bool) -> Self {
        let stats = ProcessStats::new(name, NodeStats::Agent(AgentStats::default()));
        let wake = WakeJitter::new(period_ns);
        Self { stats, wake, compute_sum: 0, compute_max: 0, skipped_ticks: 0, live, announced: 0 }
    }

    /// Sends the launcher the agent's new input events (a stream lost or silent, a stranger's
    /// samples), to print as they happen; the others reach it with the statistics only.
    fn announce(&mut self, agent: &Agent) {
        let new = &agent.events()[self.announced.min(agent.events().len())..];
        self.announced = agent.events().len();
        let live = [FaultKind::StreamLost, FaultKind::StreamSilent, FaultKind::InputRejected];
        for e in new.iter().filter(|e| self.live && live.contains(&e.event)) {
            // stdout is the launcher's channel; a launcher gone does not matter here
            let _ = protocol::announce_event(&e.to_string());
        }
    }

    /// The end of the loop (`loop_cpu_s`: CPU seconds of the loop): the agent's counters into
    /// the statistics, the latency file written.
    fn finish(&mut self, agent: &Agent, run_dir: &std::path::Path, loop_cpu_s: f64) -> anyhow::Result<()> {
        let counters = agent.counters();
        let s = &mut self.stats;
        s.loops = counters.ticks;
        s.faults.add(&agent.fault_counters());
        let compute_mean_us = if s.published > 0 { self.compute_sum as f64 / s.published as f64 * 1e-3 } else { 0.0 };
        s.node = NodeStats::Agent(AgentStats {
            counters,
            compute_mean_us,
            compute_max_us: self.compute_max as f64 * 1e-3,
            skipped_ticks: self.skipped_ticks,
            loop_cpu_s,
        });
        s.events = agent.events().to_vec();
        Ok(ProcessLatency::new(&s.name, &self.wake.hist, self.wake.misses).write(run_dir)?)
    }
}

/// One control tick: the agent's command (timed: `compute_ns`), published.
fn act(agent: &mut Agent, t: u64, cmd: &TopicPublisher<Command>, m: &mut Meter) -> anyhow::Result<()> {
    let begin = ipc::monotonic_ns();
    let Some(mut c) = agent.tick(t) else {
        m.announce(agent);
        return Ok(());
    };
    if c.flags & FLAG_NO_COMMAND == 0 {
        let compute = ipc::monotonic_ns() - begin;
        c.compute_ns = compute;
        m.compute_sum += compute;
        m.compute_max = m.compute_max.max(compute);
        m.stats.published += 1;
    }
    cmd.publish_with(c, true).context("publishing the command")?;
    m.announce(agent);
    Ok(())
}

/// Lock-step, event driven: a control tick starts when either stream brings a valid sample of a
/// new tick time t ([`Agent::pending_tick`]); then each stream is waited for as the agent says
/// ([`wait_for`]).
fn lockstep(io: &Ports, agent: &mut Agent, m: &mut Meter, stop: &AtomicBool) -> anyhow::Result<()> {
    // A tick's simulated odometry is published before the truth its neighbours are computed
    // from, so an agent fed by the world and the relative sensor sleeps on its neighbours alone:
    // one wake-up per tick instead of two (the odometry's wake-ups are only consumed). With an
    // outside stream either stream may start a tick (or be lost), so it wakes on both.
    let simulated = !agent.is_outside(RobotTopic::Odometry) && !agent.is_outside(RobotTopic::Neighbors);
    let waitset = ipc::AnyWaitSet::new()?;
    let any_input = match simulated {
        true => waitset.attach(&[io.nbr.listener()])?,
        false => waitset.attach(&[io.odom.listener(), io.nbr.listener()])?,
    };
    while !stop.load(Ordering::SeqCst) {
        any_input.wait(ipc::STOP_POLL)?;
        let woke = ipc::monotonic_ns();
        if simulated {
            io.odom.wait(Duration::ZERO)?; // the odometry's wake-ups nobody slept on
        }
        m.stats.received += io.ingest(&io.odom, agent)? + io.ingest(&io.nbr, agent)?;
        m.announce(agent);
        let Some(t) = agent.pending_tick() else { continue };
        let (n_o, stop_o) = wait_for(io, &io.odom, agent, t)?;
        let (n_n, stop_n) = wait_for(io, &io.nbr, agent, t)?;
        m.stats.received += n_o + n_n;
        if stop_o || stop_n {
            break;
        }
        if let Some(nb) = agent.neighbors_of_tick(t) {
            m.wake.woke(nb.header.publish_time_ns, woke);
        }
        act(agent, t, &io.cmd, m)?;
    }
    Ok(())
}

/// Lock-step: waits for what tick `t` needs of `sub`'s stream, as the agent says
/// ([`Agent::begin_wait`], [`Agent::waited`]; an outside stream found without a living
/// publisher is marked lost there, its `stream_lost` event going to the launcher with the tick's
/// command). Returns the samples received and whether a stop was requested.
fn wait_for<T: Stream>(io: &Ports, sub: &TopicSubscriber<T>, agent: &mut Agent, t: u64) -> anyhow::Result<(u64, bool)> {
    let (w, mut next) = agent.begin_wait(T::TOPIC, t, || sub.publisher_alive());
    // (the clock is read only for a wait with a deadline)
    let began = matches!(next, WaitAction::Wait { for_ns: Some(_) }).then(std::time::Instant::now);
    let mut got = 0;
    while let WaitAction::Wait { for_ns } = next {
        let timeout = for_ns.map_or(NO_DEADLINE, Duration::from_nanos);
        let (n, stopped) = wait_input(io, sub, agent, t, timeout)?;
        got += n;
        if stopped {
            return Ok((got, true));
        }
        let waited_ns = began.map_or(0, |b| b.elapsed().as_nanos() as u64);
        next = agent.waited(&w, waited_ns, || sub.publisher_alive());
    }
    Ok((got, false))
}

impl Ports {
    /// Offers every newly received sample of `sub`'s stream; in lock-step an outside stream's
    /// each after the agent's simulated stream was read ([`Agent::clock_stream`],
    /// [`ingest_after`]). Returns how many samples of both streams were received.
    fn ingest<T: Stream>(&self, sub: &TopicSubscriber<T>, agent: &mut Agent) -> Result<u64, IpcError> {
        match agent.clock_stream(T::TOPIC) {
            None => ingest(sub, agent),
            Some(RobotTopic::Odometry) => ingest_after(sub, agent, &self.odom),
            Some(_) => ingest_after(sub, agent, &self.nbr),
        }
    }
}

/// Each sample of `sub` offered after `clock`'s new samples were (the agent's simulated
/// stream, the world's clock as the agent knows it). Returns how many samples of both streams
/// were received.
fn ingest_after<T: Stream, C: Stream>(
    sub: &TopicSubscriber<T>,
    agent: &mut Agent,
    clock: &TopicSubscriber<C>,
) -> Result<u64, IpcError> {
    let mut ticked = 0;
    let mut failed = None;
    let n = sub.drain(|s| {
        match ingest(clock, agent) {
            Ok(k) => ticked += k,
            Err(e) => drop(failed.get_or_insert(e)),
        }
        T::offer(agent, s)
    })?;
    count_strangers(sub, agent);
    match failed {
        Some(e) => Err(e),
        None => Ok(n as u64 + ticked),
    }
}

/// Realtime: paced on the control grid from the common start `t0`, the agent's timer lead
/// early ([`Agent::timer_lead_ns`]); at each wake-up for tick k·T it does what the agent says
/// ([`Agent::on_timer`]): nothing, act at once, or wait for the neighbours of the tick, read the
/// odometry and act on the newest valid inputs.
fn realtime(io: &Ports, agent: &mut Agent, m: &mut Meter, t0: u64, period_ns: u64) -> anyhow::Result<()> {
    let start = t0.checked_sub(agent.timer_lead_ns()).context("the start time lies before the agent's lead")?;
    let mut pacer = Pacer::new(start, Duration::from_nanos(period_ns))?.with_policy(LatePolicy::Skip);
    let mut jitter_sum = 0u64;
    while let Some(tick) = pacer.wait_next() {
        let t = tick.index * period_ns;
        let wake = agent.on_timer(t);
        if wake == Wake::Idle {
            continue;
        }
        jitter_sum += tick.jitter_ns;
        m.wake.hist.record_ns(tick.jitter_ns);
        if let Wake::Read { for_ns } = wake {
            // the agent's clock at each read (the stamp window is measured from it)
            let since_start = || ipc::monotonic_ns().saturating_sub(t0);
            let mut got = 0;
            let w = ipc::wait_until_all(&[io.nbr.listener()], Duration::from_nanos(for_ns), |_| {
                agent.on_time(since_start());
                got += io.ingest(&io.nbr, agent)?;
                Ok(agent.ready(RobotTopic::Neighbors, t))
            })?;
            if w.stopped {
                break;
            }
            agent.on_time(since_start());
            m.stats.received += got + io.ingest(&io.odom, agent)?;
        }
        act(agent, t, &io.cmd, m)?;
    }
    put_pacing(m, &pacer, jitter_sum);
    Ok(())
}

/// The realtime pacer's figures into the statistics.
fn put_pacing(m: &mut Meter, pacer: &Pacer, jitter_sum: u64) {
    let s = &mut m.stats;
    s.deadline_misses = pacer.misses();
    m.wake.misses = pacer.misses();
    s.late = pacer.late();
    s.jitter_max_us = pacer.max_jitter_ns() as f64 * 1e-3;
    if pacer.ticks() > 0 {
        s.jitter_mean_us = jitter_sum as f64 / pacer.ticks() as f64 * 1e-3;
    }
    m.skipped_ticks = pacer.skipped();
}

/// An input stream of the agent: how its samples reach the task.
trait Stream: Message {
    const TOPIC: RobotTopic;
    fn offer(agent: &mut Agent, s: &Self);
}

impl Stream for Odometry {
    const TOPIC: RobotTopic = RobotTopic::Odometry;
    fn offer(agent: &mut Agent, s: &Self) {
        agent.offer(Input::Odometry(s))
    }
}

impl Stream for Neighbors {
    const TOPIC: RobotTopic = RobotTopic::Neighbors;
    fn offer(agent: &mut Agent, s: &Self) {
        agent.offer(Input::Neighbors(s))
    }
}

/// Offers every newly received sample of `sub` to the agent; returns how many there were.
fn ingest<T: Stream>(sub: &TopicSubscriber<T>, agent: &mut Agent) -> Result<u64, IpcError> {
    let n = sub.drain(|s| T::offer(agent, s))? as u64;
    count_strangers(sub, agent);
    Ok(n)
}

/// The samples a guarded `sub` set aside since the last call (a stranger's, never offered to the
/// agent), counted by the agent as `unauthorised`.
fn count_strangers<T: Stream>(sub: &TopicSubscriber<T>, agent: &mut Agent) {
    let r = sub.take_refused();
    let n = r.strangers + r.retired;
    if n > 0 {
        agent.offer(Input::Strangers { stream: T::TOPIC, count: n, pid: r.stranger_pid, owner: sub.admitted() });
    }
}

/// Waits until `sub`'s stream has delivered what tick `t` needs (or a rejected sample), for at
/// most `timeout`, offering its samples as they come ([`Ports::ingest`]). Returns the samples
/// received and whether a stop was requested meanwhile.
fn wait_input<T: Stream>(
    io: &Ports,
    sub: &TopicSubscriber<T>,
    agent: &mut Agent,
    t: u64,
    timeout: Duration,
) -> anyhow::Result<(u64, bool)> {
    let mut got = 0;
    let w = ipc::wait_until_all(&[sub.listener()], timeout, |_| {
        got += io.ingest(sub, agent)?;
        Ok(agent.ready(T::TOPIC, t))
    })?;
    Ok((got, w.stopped))
}

#[cfg(test)]
mod tests {
    use crate::inputs::Rejection;
    use swarm_runtime::model::counters::StreamCounters;

    #[test]
    fn statistics_name_rejections_as_the_guard_does() {
        let c = StreamCounters {
            rejected_nonfinite: 1,
            rejected_over_capacity: 2,
            rejected_backwards: 3,
            rejected_wrong_source: 4,
            rejected_ahead: 5,
            rejected_unauthorised: 6,
            ..Default::default()
        };
        let by_reason = |r| match r {
            Rejection::NonFinite => 1,
            Rejection::CountAboveCapacity => 2,
            Rejection::TimeBackwards => 3,
            Rejection::WrongSource => 4,
            Rejection::Ahead => 5,
            Rejection::Unauthorised => 6,
        };
        let want: Vec<(&str, u64)> = Rejection::ALL.iter().map(|&r| (r.key(), by_reason(r))).collect();
        assert_eq!(c.rejections().to_vec(), want);
    }
}
