//! The `robot_agent --robot i` process side: iceoryx2 ports, the lock-step and realtime loops
//! that feed robot i's [`Agent`] from its subscribers and publish what it returns, and what only
//! a process measures (compute time, wake jitter, pacing, CPU) into `stats/robot_agent-<i>.json`
//! and `latency/`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{ensure, Context};
use swarm_runtime::faults::FaultKind;
use swarm_runtime::ipc::{self, IpcError, LatePolicy, Message, Pacer, PubSubFactory, TopicPublisher, TopicSubscriber};
use swarm_runtime::latency::{ProcessLatency, WakeJitter};
use swarm_runtime::launch::stats::{AgentStats, NodeStats};
use swarm_runtime::launch::{self, ChildArgs, InputPids, ProcessStats};
use swarm_runtime::msg::{Command, Neighbors, Odometry, FLAG_NO_COMMAND};
use swarm_runtime::scenario::{RobotTopic, Scenario};

use crate::task::Agent;

/// Lock-step: the wait for a simulated stream, which always comes (the world is the clock;
/// the wait still ends on a stop request).
const NO_DEADLINE: Duration = Duration::from_secs(24 * 3600);

/// Lock-step: how often a wait for an outside stream checks that the stream's publisher lives.
const LIVENESS_EVERY: Duration = Duration::from_millis(20);

/// Runs robot `args.robot`'s agent until the run ends or a stop is requested, then writes its
/// statistics and latency files.
pub fn run(args: &ChildArgs) -> anyhow::Result<()> {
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
    let (t0, publishers) = launch::ready_and_wait_agent_start(args, ipc::monotonic_ns)?;
    // launched: each input stream only from the process the launcher registered for it
    let ports = match publishers {
        Some(p) => ports.guarded(p, ipc::open_odometry(&node, i)?, ipc::open_neighbors(&node, i)?),
        None => ports,
    };
    let _inbox = (!args.standalone).then(launch::ControlInbox::spawn);
    let loop_cpu = launch::cpu_times();
    let started = ipc::monotonic_ns();
    let period_ns = ns(sc.timing.control_period_s);
    let mut agent = Agent::new(&prep, i, args.lockstep);
    let mut m = Meter::new(&name, period_ns, !args.standalone);
    if args.lockstep {
        lockstep(&ports, &mut agent, &mut m, &sc, stop)?;
    } else {
        let lead_ns = timer_lead_ns(sc.timing.dt_ns(), i, sc.robots);
        realtime(&ports, &mut agent, &mut m, t0, (period_ns, sc.timing.dt_ns(), lead_ns))?;
    }
    let wall = (ipc::monotonic_ns() - started) as f64 * 1e-9;
    m.finish(&agent, &args.run_dir, launch::cpu_since(loop_cpu))?;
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
            let _ = launch::announce_event(&e.to_string());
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
/// new tick time t; then each stream gets until its deadline to deliver what tick t needs.
fn lockstep(io: &Ports, agent: &mut Agent, m: &mut Meter, sc: &Scenario, stop: &AtomicBool) -> anyhow::Result<()> {
    let i = agent.robot();
    let waits = Waits {
        timeout: Duration::from_secs_f64(sc.timing.lockstep_input_timeout_s),
        external_odometry: sc.is_external(RobotTopic::Odometry, i),
        external_neighbors: sc.is_external(RobotTopic::Neighbors, i),
    };
    // A tick's simulated odometry is published before the truth its neighbours are computed
    // from, so an agent fed by the world and the relative sensor sleeps on its neighbours alone:
    // one wake-up per tick instead of two (the odometry's wake-ups are only consumed). With an
    // outside stream either stream may start a tick (or be lost), so it wakes on both.
    let simulated = !waits.external_odometry && !waits.external_neighbors;
    let waitset = ipc::AnyWaitSet::new()?;
    let any_input = match simulated {
        true => waitset.attach(&[io.nbr.listener()])?,
        false => waitset.attach(&[io.odom.listener(), io.nbr.listener()])?,
    };
    // the world's clock as this agent knows it: its simulated streams, read again before each
    // sample of an outside stream is judged (see `ingest_after`)
    let odom_clock = |agent: &mut Agent| if waits.external_odometry { Ok(0) } else { ingest(&io.odom, agent) };
    let nbr_clock = |agent: &mut Agent| if waits.external_neighbors { Ok(0) } else { ingest(&io.nbr, agent) };
    while !stop.load(Ordering::SeqCst) {
        any_input.wait(ipc::STOP_POLL)?;
        let woke = ipc::monotonic_ns();
        if simulated {
            io.odom.wait(Duration::ZERO)?; // the odometry's wake-ups nobody slept on
        }
        m.stats.received += waits.ingest(&io.odom, agent, &nbr_clock)? + waits.ingest(&io.nbr, agent, &odom_clock)?;
        m.announce(agent);
        let Some(t) = agent.pending_tick() else { continue };
        let (n_o, stop_o) = waits.input(&io.odom, agent, t, &nbr_clock)?;
        let (n_n, stop_n) = waits.input(&io.nbr, agent, t, &odom_clock)?;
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

/// How long a lock-step tick waits for each input stream: a simulated one until it comes (the
/// world is the clock); an outside one (a real sensor may die or hang) up to
/// `lockstep_input_timeout_s`, and only while it has a living publisher (a lost stream is not
/// waited for until a publisher is back). A living but silent one is waited for at every tick:
/// its resumption could not be told from a slow sample otherwise (docs/CONTRACT.md).
struct Waits {
    timeout: Duration,
    external_odometry: bool,
    external_neighbors: bool,
}

impl Waits {
    /// Waits for what tick `t` needs of `sub`'s stream. An outside stream found without a living
    /// publisher is marked lost (its `stream_lost` event goes to the launcher with the tick's
    /// command). Returns the samples received and whether a stop was requested.
    /// `clock` reads the agent's other input stream if it is simulated ([`Waits::ingest`]).
    fn input<T: Stream>(
        &self,
        sub: &TopicSubscriber<T>,
        agent: &mut Agent,
        t: u64,
        clock: Clock,
    ) -> anyhow::Result<(u64, bool)> {
        if !self.is_external::<T>() {
            return wait_input(sub, agent, t, NO_DEADLINE, None);
        }
        // lost and still without a living publisher: take what is there, no wait
        let gone = agent.is_lost(T::TOPIC) && !sub.publisher_alive();
        let timeout = if gone { Duration::ZERO } else { self.timeout };
        let began = std::time::Instant::now();
        let mut got = 0;
        loop {
            let left = timeout.saturating_sub(began.elapsed());
            let (n, stopped) = wait_input(sub, agent, t, left.min(LIVENESS_EVERY), Some(clock))?;
            got += n;
            if stopped || T::ready(agent, t) {
                return Ok((got, stopped));
            }
            if !sub.publisher_alive() {
                agent.stream_lost(T::TOPIC, t);
                return Ok((got, false));
            }
            if began.elapsed() >= timeout {
                if !timeout.is_zero() {
                    agent.input_timed_out(T::TOPIC);
                }
                return Ok((got, false));
            }
        }
    }

    /// Is `T`'s stream an outside one?
    fn is_external<T: Stream>(&self) -> bool {
        match T::TOPIC {
            RobotTopic::Odometry => self.external_odometry,
            _ => self.external_neighbors,
        }
    }

    /// Offers every newly received sample of `sub`'s stream: an outside one through
    /// [`ingest_after`] with `clock`, a simulated one as it comes.
    fn ingest<T: Stream>(&self, sub: &TopicSubscriber<T>, agent: &mut Agent, clock: Clock) -> Result<u64, IpcError> {
        if self.is_external::<T>() {
            ingest_after(sub, agent, clock)
        } else {
            ingest(sub, agent)
        }
    }
}

/// Reads the agent's simulated input stream (none: 0), the clock an outside stream's samples are
/// judged against in lock-step.
type Clock<'c> = &'c dyn Fn(&mut Agent) -> Result<u64, IpcError>;

/// Lock-step, an outside stream: each of its samples is offered after `clock` has read the
/// agent's simulated stream, so the stamp window (`Agent::horizon_ns`) is measured from the
/// world's clock as it was when the sample arrived, not as it was when a preempted agent last
/// looked. The world publishes a step's odometry before its truth, and an outside sensor answers
/// the truth, so its sample of tick t never finds the agent without the odometry of t — which
/// matters once the robot passed: the world no longer waits for its agent and may be ticks
/// ahead of it. (An outside odometry stream is judged against the simulated neighbours, which
/// the relative sensor publishes after the truth: that clock may lag by the sensor's latency.)
/// Returns how many samples of both streams were received.
fn ingest_after<T: Stream>(sub: &TopicSubscriber<T>, agent: &mut Agent, clock: Clock) -> Result<u64, IpcError> {
    let mut ticked = 0;
    let mut failed = None;
    let n = sub.drain(|s| {
        match clock(agent) {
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

/// How far (ns) robot `robot`'s realtime timer runs ahead of its control ticks, in a swarm of
/// `robots`: the agents' wake-ups are spread evenly over the middle half of the physics step
/// before each tick, dt/4 + robot·(dt/2)/robots, robot 0 last (docs/MODEL.md §5.1). Each agent is
/// then asleep on its neighbours before the world publishes the state they come from; its
/// timer's wake-up falls between two of the world's (and the sensor's), and not at the same
/// instant as the other agents' (which would take the cores in turn, the last ones close to the
/// tick).
pub fn timer_lead_ns(dt_ns: u64, robot: usize, robots: usize) -> u64 {
    let robots = robots.max(1) as u64;
    let robot = (robot as u64).min(robots - 1);
    dt_ns / 4 + robot * (dt_ns / 2) / robots
}

/// Realtime: paced on the control grid from the common start `t0`, `lead_ns` early
/// ([`timer_lead_ns`]); at each wake-up, for tick k·T: wait (until 2 physics steps after the
/// tick) for the neighbours computed from the world's state of that tick, then act on the newest
/// valid inputs.
fn realtime(
    io: &Ports,
    agent: &mut Agent,
    m: &mut Meter,
    t0: u64,
    (period_ns, dt_ns, lead_ns): (u64, u64, u64),
) -> anyhow::Result<()> {
    let start = t0.checked_sub(lead_ns).context("the start time lies before the agent's lead")?;
    let mut pacer = Pacer::new(start, Duration::from_nanos(period_ns))?.with_policy(LatePolicy::Skip);
    let mut jitter_sum = 0u64;
    while let Some(tick) = pacer.wait_next() {
        let t = tick.index * period_ns;
        // a tick at or past the end has no world step: the agent idles until it is stopped
        if !agent.in_run(t) {
            continue;
        }
        jitter_sum += tick.jitter_ns;
        m.wake.hist.record_ns(tick.jitter_ns);
        // a stalled agent does not even read its inputs
        if !agent.is_stalled(t) {
            // the stamp window is measured from the clock at each read: an agent woken late or
            // preempted on a loaded machine reads the world's newer samples, not the future
            let clock = |agent: &mut Agent| agent.set_clock(t.max(ipc::monotonic_ns().saturating_sub(t0)));
            let mut got = 0;
            let wait = Duration::from_nanos(lead_ns + 2 * dt_ns);
            let w = ipc::wait_until_all(&[io.nbr.listener()], wait, |_| {
                clock(agent);
                got += ingest(&io.nbr, agent)?;
                Ok(<Neighbors as Stream>::ready(agent, t))
            })?;
            if w.stopped {
                break;
            }
            clock(agent);
            m.stats.received += got + ingest(&io.odom, agent)?;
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

/// An input stream of the agent: how its samples reach the task and when a tick has them.
trait Stream: Message {
    const TOPIC: RobotTopic;
    fn offer(agent: &mut Agent, s: &Self);
    fn ready(agent: &Agent, t_ns: u64) -> bool;
}

impl Stream for Odometry {
    const TOPIC: RobotTopic = RobotTopic::Odometry;
    fn offer(agent: &mut Agent, s: &Self) {
        agent.offer_odometry(s)
    }
    fn ready(agent: &Agent, t_ns: u64) -> bool {
        agent.odometry_ready(t_ns)
    }
}

impl Stream for Neighbors {
    const TOPIC: RobotTopic = RobotTopic::Neighbors;
    fn offer(agent: &mut Agent, s: &Self) {
        agent.offer_neighbors(s)
    }
    fn ready(agent: &Agent, t_ns: u64) -> bool {
        agent.neighbors_ready(t_ns)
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
        agent.unauthorised(T::TOPIC, n, r.stranger_pid, sub.admitted());
    }
}

/// Waits until `sub`'s stream has delivered what tick `t` needs (or a rejected sample), for at
/// most `timeout` (a silent stream gets the full time, so a slow publisher is never skipped for
/// being slow); an outside stream's samples are judged against `clock` ([`ingest_after`]).
/// Returns the samples received and whether a stop was requested meanwhile.
fn wait_input<T: Stream>(
    sub: &TopicSubscriber<T>,
    agent: &mut Agent,
    t: u64,
    timeout: Duration,
    clock: Option<Clock>,
) -> anyhow::Result<(u64, bool)> {
    let mut got = 0;
    let w = ipc::wait_until_all(&[sub.listener()], timeout, |_| {
        got += match clock {
            Some(clock) => ingest_after(sub, agent, clock)?,
            None => ingest(sub, agent)?,
        };
        Ok(T::ready(agent, t))
    })?;
    Ok((got, w.stopped))
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

#[cfg(test)]
mod tests {
    use super::timer_lead_ns;
    use crate::inputs::Rejection;
    use swarm_runtime::node::stats::StreamCounters;

    #[test]
    fn the_agents_timers_spread_over_the_middle_half_of_the_step_before_the_tick() {
        let dt = 1_000_000;
        let leads: Vec<u64> = (0..10).map(|i| timer_lead_ns(dt, i, 10)).collect();
        assert_eq!(leads[0], 250_000);
        assert_eq!(leads[9], 700_000);
        assert!(leads.windows(2).all(|w| w[1] - w[0] == 50_000), "{leads:?}");
        for n in [1, 2, 6, 128] {
            for i in 0..n {
                let l = timer_lead_ns(dt, i, n);
                assert!((dt / 4..3 * dt / 4).contains(&l), "robot {i} of {n}: {l}");
            }
        }
        assert_eq!(timer_lead_ns(dt, 0, 1), 250_000);
    }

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
