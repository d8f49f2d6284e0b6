//! The replay itself: options checked against the recording, ports made, the events published
//! in realtime or tick by tick ([`super`] says how).

use std::collections::{BTreeSet, HashSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use iceoryx2::prelude::ipc::Service as Ipc;
use iceoryx2::prelude::Node;
use swarm_record::{McapRecorder, Topic};
use swarm_runtime::ipc::{self, Sleep, TopicPublisher, TopicSubscriber};
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::wire::msg::{Command, Message, Truth};

use super::agents::AgentProc;
use super::controllers::Controllers;
use super::keys::{hold, Keys};
use super::plan::{self, Event, Kind, Selection};
use super::ports::Publishers;
use super::PlayError;
use crate::Source;

/// What to play and how.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    pub domain: String,
    /// Realtime speed (1 = as recorded; 0 = without pacing).
    pub rate: f64,
    pub lockstep: bool,
    /// Topics played (`None`: truth, odometry, neighbours, and the commands unless lock-step).
    pub kinds: Option<BTreeSet<Kind>>,
    /// Robots whose streams are played (`None`: all).
    pub robots: Option<BTreeSet<usize>>,
    pub start_s: f64,
    pub end_s: Option<f64>,
    pub looped: bool,
    /// Start today's agents (lock-step).
    pub agents: bool,
    /// Robots whose controller is an outside program (lock-step).
    pub external: Vec<usize>,
    /// Where `robot_agent` is.
    pub bin_dir: PathBuf,
    /// The replay's run directory (lock-step: its recording, the agents' logs).
    pub out: Option<PathBuf>,
    /// Longest wait for a tick's command (lock-step); a command still missing then is counted.
    pub tick_timeout: Duration,
}

impl PlayOptions {
    /// Whether live controllers answer the replay (`--agents`, `--external`).
    pub fn controlled(&self) -> bool {
        self.agents || !self.external.is_empty()
    }
}

/// What a replay did.
#[derive(Debug, Clone, Default)]
pub struct PlayOutcome {
    pub published: u64,
    pub ticks: u64,
    /// Commands received from the live controllers (lock-step).
    pub commands: u64,
    /// (robot, tick time in ns) of commands waited for in vain.
    pub missing: Vec<(usize, u64)>,
    /// Simulated time played (s: from the first message to the last one published) and the
    /// wall time it took (s).
    pub simulated_s: f64,
    pub wall_s: f64,
    /// The recording's instant (s) of the last message published (where a stopped replay
    /// stopped).
    pub last_s: f64,
    pub recording: Option<PathBuf>,
    /// Agents that did not end cleanly.
    pub agent_ends: Vec<String>,
}

fn usage(s: impl Into<String>) -> PlayError {
    PlayError::Usage(s.into())
}

/// The recording's scenario (its attachment).
fn scenario(src: &Source) -> Result<Scenario, PlayError> {
    let text = src
        .rec
        .scenario_toml
        .as_deref()
        .ok_or_else(|| PlayError::Scenario(format!("{} has no scenario.toml attachment", src.path.display())))?;
    Scenario::from_toml_str(text, "record.mcap attachment").map_err(|e| PlayError::Scenario(e.to_string()))
}

fn check(src: &Source, o: &PlayOptions, robots: usize) -> Result<Selection, PlayError> {
    if !(o.rate.is_finite() && o.rate >= 0.0) {
        return Err(usage(format!("--rate {}: give a finite speed ≥ 0 (1 = as recorded, 0 = unpaced)", o.rate)));
    }
    if o.controlled() && !o.lockstep {
        if o.rate != 1.0 {
            return Err(usage(format!(
                "--rate {} with --agents/--external in realtime: the controllers keep real time (--rate 1), or use --lockstep",
                o.rate
            )));
        }
        if o.start_s != 0.0 {
            return Err(usage(
                "--start with --agents/--external in realtime: the controllers' clock starts at the recording's t = 0 (use --lockstep to start later)",
            ));
        }
    }
    if o.looped && (o.lockstep || o.controlled()) {
        return Err(usage("--loop is for realtime replays without controllers: an agent takes no tick twice"));
    }
    let end_s = o.end_s.unwrap_or(f64::MAX);
    if !(o.start_s >= 0.0 && o.start_s.is_finite() && end_s > o.start_s) {
        return Err(usage(format!("--start {} --end {end_s}: give 0 ≤ start < end (seconds)", o.start_s)));
    }
    for &i in o.robots.iter().flatten().chain(&o.external) {
        if i >= robots {
            return Err(usage(format!(
                "robot {i}: the recording has {robots} robots (0..{})",
                robots.saturating_sub(1)
            )));
        }
    }
    let mut kinds = o.kinds.clone().unwrap_or_else(|| Kind::ALL.into());
    if o.lockstep || o.controlled() {
        if o.kinds.as_ref().is_some_and(|k| k.contains(&Kind::Command)) {
            return Err(usage(
                "--topics command with --lockstep, --agents or --external: the replay's commands are the live controllers'",
            ));
        }
        kinds.remove(&Kind::Command);
    }
    let ns = |s: f64| if s >= u64::MAX as f64 * 1e-9 { u64::MAX } else { (s * 1e9).round() as u64 };
    let sel = Selection { kinds, robots: o.robots.clone(), start_ns: ns(o.start_s), end_ns: ns(end_s) };
    let _ = src;
    Ok(sel)
}

struct Player<'a> {
    src: &'a Source,
    pubs: Publishers,
    period_ns: u64,
    out: Option<McapRecorder<BufWriter<File>>>,
    published: u64,
    /// The instant of the last event published (ns).
    last_ns: u64,
    /// The truth sample being published, kept between events: a `Truth` holds a table of
    /// `MAX_ROBOTS` entries (74 KB), too large to build and move for every 1 ms sample.
    truth: Box<Truth>,
}

impl Player<'_> {
    /// Publishes `e` (and records it as published); wakes the listeners when `notify`.
    fn publish(&mut self, e: &Event, notify: bool) -> Result<(), PlayError> {
        let rec = &self.src.rec;
        let (pubs, out) = (&self.pubs, &mut self.out);
        let sent = match e.kind {
            Kind::Truth => {
                let (s, t) = (&rec.truth[e.index], &mut *self.truth);
                let (n, was) = (s.robots.len(), t.count as usize);
                t.header = s.header;
                t.count = n as u32;
                t.robots[..n].copy_from_slice(&s.robots);
                if was > n {
                    t.robots[n..was].fill(Default::default()); // the contract's unused entries are zero
                }
                send(&pubs.truth, out, Topic::Truth, t, notify)?
            }
            Kind::Odometry => send(
                &pubs.odometry[e.robot],
                out,
                Topic::Odometry(e.robot),
                &mut { rec.odometry[e.robot][e.index] },
                notify,
            )?,
            Kind::Neighbors => send(
                &pubs.neighbors[e.robot],
                out,
                Topic::Neighbors(e.robot),
                &mut { rec.neighbors[e.robot][e.index] },
                notify,
            )?,
            Kind::Command => send(
                &pubs.commands[e.robot],
                out,
                Topic::Command(e.robot),
                &mut { rec.commands[e.robot][e.index] },
                notify,
            )?,
        };
        self.published += sent as u64;
        self.last_ns = e.at_ns;
        Ok(())
    }

    /// Whether `e` wakes its listeners in realtime: truth, neighbours and commands every sample,
    /// odometry at control ticks (as the world does).
    fn wakes(&self, e: &Event) -> bool {
        e.kind != Kind::Odometry || e.at_ns % self.period_ns == 0
    }
}

/// Publishes `v` on `p` (if the stream is played) and records the published copy in `out`.
fn send<T: Message>(
    p: &Option<TopicPublisher<T>>,
    out: &mut Option<McapRecorder<BufWriter<File>>>,
    topic: Topic,
    v: &mut T,
    notify: bool,
) -> Result<bool, PlayError> {
    let Some(p) = p else { return Ok(false) };
    let stamp = p.publish_replayed(v, notify).map_err(PlayError::Ipc)?;
    v.header_mut().publish_time_ns = stamp;
    if let Some(w) = out.as_mut() {
        w.write(topic, v)?;
    }
    Ok(true)
}

/// Plays `src` as `o` says; `keys`: the terminal's pause and step keys, if any. At the end the
/// domain's files are removed once no process of it lives any more (as `swarm run` does).
pub fn play(src: &Source, o: &PlayOptions, stop: &AtomicBool, keys: Option<&Keys>) -> Result<PlayOutcome, PlayError> {
    let r = play_in(src, o, stop, keys);
    if let Ok(cfg) = ipc::domain_config(&o.domain) {
        if ipc::domain_is_busy(&cfg).is_ok_and(|busy| !busy) {
            let _ = ipc::remove_domain_files(&o.domain);
        }
    }
    r
}

fn play_in(src: &Source, o: &PlayOptions, stop: &AtomicBool, keys: Option<&Keys>) -> Result<PlayOutcome, PlayError> {
    let robots = src.rec.robots();
    let sel = check(src, o, robots)?;
    let sc = scenario(src);
    let period_ns = match &sc {
        Ok(s) => s.timing.control_period_ns(),
        Err(_) => 20_000_000,
    };
    let events = plan::events(&src.rec, &sel);
    if events.is_empty() {
        return Err(usage("nothing to play: no recorded message of the chosen topics, robots and time span"));
    }
    ipc::validate_domain(&o.domain).map_err(PlayError::Ipc)?;
    let cfg = ipc::domain_config(&o.domain).map_err(PlayError::Ipc)?;
    ipc::cleanup_stale(&cfg).map_err(PlayError::Ipc)?;
    let node = ipc::create_node(&cfg, "swarm_play").map_err(PlayError::Ipc)?;
    let on: Vec<bool> = (0..robots).map(|i| sel.robots.as_ref().is_none_or(|r| r.contains(&i))).collect();
    let kinds: Vec<Kind> = sel.kinds.iter().copied().collect();
    let pubs = Publishers::create(&node, &o.domain, &kinds, &on)?;
    let mut outcome = PlayOutcome::default();
    let mut p = Player { src, pubs, period_ns, out: None, published: 0, last_ns: 0, truth: Box::default() };
    let began = Instant::now();
    if o.lockstep || o.controlled() {
        let sc = sc?;
        let out = o.out.clone().ok_or_else(|| usage("a regression replay needs its run directory (--out)"))?;
        regression(&mut p, &node, &sc, &events, o, &out, stop, keys, &mut outcome)?;
    } else {
        let t0 = ipc::monotonic_ns();
        realtime(&mut p, &events, o, stop, keys, t0, None)?;
    }
    outcome.published = p.published;
    outcome.last_s = p.last_ns as f64 * 1e-9;
    outcome.wall_s = began.elapsed().as_secs_f64();
    // (a replay stopped or ended by its key: up to where it stopped)
    let (first, last) = (events[0].at_ns, p.last_ns.max(events[0].at_ns));
    outcome.simulated_s = (last - first) as f64 * 1e-9;
    Ok(outcome)
}

/// Realtime: each event at its instant from `t0` (CLOCK_MONOTONIC), `--rate` times as fast;
/// with `ctl`, the live controllers' commands drained into the replay's recording as they come.
#[allow(clippy::too_many_arguments)]
fn realtime(
    p: &mut Player<'_>,
    events: &[Event],
    o: &PlayOptions,
    stop: &AtomicBool,
    keys: Option<&Keys>,
    t0: u64,
    mut ctl: Option<(&mut Controllers, &mut PlayOutcome)>,
) -> Result<(), PlayError> {
    let first = events[0].at_ns;
    let mut t0 = t0;
    loop {
        let mut tick = None;
        for (k, e) in events.iter().enumerate() {
            let boundary = tick != Some(e.at_ns / p.period_ns);
            tick = Some(e.at_ns / p.period_ns);
            let paused_at = ipc::monotonic_ns();
            if !hold(keys, stop, boundary) {
                return Ok(());
            }
            // time spent paused does not count
            t0 += ipc::monotonic_ns() - paused_at;
            if o.rate > 0.0 {
                let due = t0 + ((e.at_ns - first) as f64 / o.rate) as u64;
                if ipc::sleep_until(due, stop) == Sleep::Stopped {
                    return Ok(());
                }
            }
            let wake = p.wakes(e);
            p.publish(e, wake)?;
            let instant_done = events.get(k + 1).is_none_or(|n| n.at_ns != e.at_ns);
            if let (Some((c, outcome)), true) = (ctl.as_mut(), instant_done) {
                c.drain(&mut p.out, outcome, |_, _| {})?;
                c.check_alive()?;
            }
        }
        if let Some((c, outcome)) = ctl {
            // the commands of the last tick (or of the newest tick an agent did not skip)
            let last = events[events.len() - 1].at_ns / p.period_ns * p.period_ns;
            let mut newest: Vec<u64> = vec![0; c.subs.len()];
            let began = Instant::now();
            while newest.iter().any(|&t| t < last) && began.elapsed() < o.tick_timeout {
                c.drain(&mut p.out, outcome, |k, cmd| newest[k] = newest[k].max(cmd.header.sample_time_ns))?;
                if stop.load(std::sync::atomic::Ordering::SeqCst) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            return Ok(());
        }
        if !o.looped {
            return Ok(());
        }
        t0 = ipc::monotonic_ns();
    }
}

/// The tick (index) an event belongs to in lock-step: the first control tick at or after its
/// instant.
fn tick_of(e: &Event, period_ns: u64) -> u64 {
    e.at_ns.div_ceil(period_ns)
}

/// How long realtime agents get between their start message and the replay's t = 0.
const REALTIME_LEAD: Duration = Duration::from_millis(200);

/// A replay answered by live controllers (lock-step, or realtime at `--rate 1`): their commands
/// and the published inputs recorded into `out/record.mcap`.
#[allow(clippy::too_many_arguments)]
fn regression(
    p: &mut Player<'_>,
    node: &Node<Ipc>,
    sc: &Scenario,
    events: &[Event],
    o: &PlayOptions,
    out: &Path,
    stop: &AtomicBool,
    keys: Option<&Keys>,
    outcome: &mut PlayOutcome,
) -> Result<(), PlayError> {
    let file_err = |path: &Path| {
        let path = path.to_path_buf();
        move |e: std::io::Error| PlayError::File { path: path.clone(), error: e.to_string() }
    };
    let mode = if o.lockstep { "lockstep" } else { "realtime" };
    std::fs::create_dir_all(out).map_err(file_err(out))?;
    let sc_path = out.join("scenario.toml");
    std::fs::write(&sc_path, sc.to_toml()).map_err(file_err(&sc_path))?;
    let rec_path = out.join(swarm_record::RECORD_FILE);
    let file = File::create(&rec_path).map_err(file_err(&rec_path))?;
    let robots = p.src.rec.robots();
    let mut w = McapRecorder::new(BufWriter::with_capacity(1 << 20, file), sc, robots, mode)?;
    w.set_log_anchor(ipc::unix_ns_at(ipc::monotonic_ns()));
    p.out = Some(w);
    let mut ctl = Controllers::setup(node, &sc_path, o, out, robots, mode)?;
    let result = if o.lockstep {
        ctl.start(ipc::monotonic_ns()).and_then(|_| {
            let recorded: Vec<Option<HashSet<u64>>> = (0..robots)
                .map(|i| {
                    let c = p.src.rec.commands.get(i).filter(|c| !c.is_empty())?;
                    Some(c.iter().map(|c| c.header.sample_time_ns).collect())
                })
                .collect();
            ticks(p, events, &mut ctl, &recorded, o, stop, keys, outcome)
        })
    } else {
        // the agents' clock and the replay's: t = 0 of the recording at t0
        let t0 = ipc::monotonic_ns() + REALTIME_LEAD.as_nanos() as u64;
        ctl.start(t0).and_then(|_| realtime(p, events, o, stop, None, t0, Some((&mut ctl, &mut *outcome))))
    };
    ctl.stop(outcome);
    result?;
    let w = p.out.take().expect("made above");
    w.finish(Default::default())?;
    outcome.recording = Some(rec_path);
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn ticks(
    p: &mut Player<'_>,
    events: &[Event],
    ctl: &mut Controllers,
    recorded: &[Option<HashSet<u64>>],
    o: &PlayOptions,
    stop: &AtomicBool,
    keys: Option<&Keys>,
    outcome: &mut PlayOutcome,
) -> Result<(), PlayError> {
    // one WaitSet for the whole replay: building one costs more than a hop
    let ws = ipc::AnyWaitSet::new().map_err(PlayError::Ipc)?;
    let listeners: Vec<_> = ctl.subs.iter().map(|(_, s)| s.listener()).collect();
    let commands = ws.attach(&listeners).map_err(PlayError::Ipc)?;
    let mut k = 0;
    while k < events.len() {
        let tick = tick_of(&events[k], p.period_ns);
        if !hold(keys, stop, true) {
            return Ok(());
        }
        let end = k + events[k..].iter().take_while(|e| tick_of(e, p.period_ns) == tick).count();
        // the tick's samples, then one wake-up per service (as the world wakes at control ticks)
        for e in &events[k..end] {
            p.publish(e, false)?;
        }
        let mut woken = BTreeSet::new();
        for e in &events[k..end] {
            if woken.insert((e.kind, e.robot)) {
                notify(p, e)?;
            }
        }
        let t = tick * p.period_ns;
        outcome.ticks += 1;
        wait_commands(p, (&ctl.subs, &mut ctl.procs), &commands, recorded, t, o, stop, outcome)?;
        k = end;
    }
    Ok(())
}

fn notify(p: &Player<'_>, e: &Event) -> Result<(), PlayError> {
    let r = match e.kind {
        Kind::Truth => p.pubs.truth.as_ref().map(|x| x.notify()),
        Kind::Odometry => p.pubs.odometry[e.robot].as_ref().map(|x| x.notify()),
        Kind::Neighbors => p.pubs.neighbors[e.robot].as_ref().map(|x| x.notify()),
        Kind::Command => p.pubs.commands[e.robot].as_ref().map(|x| x.notify()),
    };
    r.transpose().map_err(PlayError::Ipc).map(drop)
}

/// Waits for the command of tick `t` of every waited robot that has one in the recording (all
/// of them without recorded commands), recording what arrives.
#[allow(clippy::too_many_arguments)]
fn wait_commands(
    p: &mut Player<'_>,
    (subs, procs): (&[(usize, TopicSubscriber<Command>)], &mut [AgentProc]),
    commands: &ipc::AttachedListeners<'_, '_>,
    recorded: &[Option<HashSet<u64>>],
    t: u64,
    o: &PlayOptions,
    stop: &AtomicBool,
    outcome: &mut PlayOutcome,
) -> Result<(), PlayError> {
    let mut need: Vec<bool> =
        subs.iter().map(|(i, _)| recorded.get(*i).and_then(|r| r.as_ref()).is_none_or(|r| r.contains(&t))).collect();
    let began = Instant::now();
    while need.iter().any(|n| *n) {
        if stop.load(std::sync::atomic::Ordering::SeqCst) {
            return Ok(());
        }
        Controllers::drain_subs(subs, &mut p.out, outcome, |k, c| {
            if c.header.sample_time_ns == t {
                need[k] = false;
            }
        })?;
        if !need.iter().any(|n| *n) {
            break;
        }
        Controllers::check_procs(procs)?;
        if began.elapsed() > o.tick_timeout {
            let late: Vec<usize> = (0..need.len()).filter(|k| need[*k]).collect();
            for k in late {
                let i = subs[k].0;
                eprintln!(
                    "swarm play: no command of robot {i} for t = {:.3} s within {:?}",
                    t as f64 * 1e-9,
                    o.tick_timeout
                );
                outcome.missing.push((i, t));
                need[k] = false;
            }
            break;
        }
        commands.wait(ipc::STOP_POLL).map_err(PlayError::Ipc)?;
    }
    Ok(())
}
