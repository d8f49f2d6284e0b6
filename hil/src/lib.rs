//! Hardware-in-the-loop test harness: from a Rust test, launch a scenario as real processes in
//! a domain of its own, take over some publishers (be robot i's neighbour sensor, its odometry,
//! or its agent), step the run tick by tick in lock-step, read any service, assert, tear down.
//!
//! ```no_run
//! use swarm_runtime::ipc::RobotTopic;
//! use swarm_runtime::wire::msg::FLAG_FALLBACK_BRAKE;
//! use swarm_runtime::model::scenario::Scenario;
//! use swarm_hil::Hil;
//!
//! let hil = Hil::builder(Scenario::paper_sim())
//!     .replace(RobotTopic::Neighbors, 0) // the test is robot 0's neighbour sensor
//!     .launch()
//!     .unwrap();
//! let commands = hil.command_subscriber(0).unwrap();
//! for _ in 0..10 {
//!     let truth = hil.next_tick().unwrap(); // the world at the next control tick
//!     let nb = hil.sense(&truth, 0); // what the simulated sensor would say
//!     hil.publish_neighbors(0, nb).unwrap();
//!     let cmd = hil.wait_for(&commands, truth.header.sample_time_ns).unwrap();
//!     assert_eq!(cmd.flags & FLAG_FALLBACK_BRAKE, 0);
//! }
//! drop(commands); // subscribers borrow the harness
//! let out = hil.finish().unwrap(); // stops the run, reaps every process, removes the domain
//! assert_eq!(out.stats("robot_agent-0").unwrap().agent().unwrap().counters.neighbors.rejected, 0);
//! ```
//!
//! The harness runs [`swarm_launch::run`] on a thread of its own with the replaced streams set to
//! `external` in the scenario, so the run is exactly what `swarm run --external` starts.
//! [`HilBuilder::launch`] returns once every simulated process is connected; the harness's own
//! node (`hil`) creates the replacing publishers at [`Hil::start`] (or the first `next_tick` /
//! publish), and the launcher, which waits for them, then starts the run — so subscribers made
//! between launch and start see every sample (a subscriber that joins later gets the newest
//! sample only with the publisher's next one). In lock-step a replaced stream of an active robot
//! gates the world: it cannot pass a control tick before the test has published that tick's
//! sample (or command), which is what makes stepping possible. In realtime the harness observes
//! (`next_tick` returns the newest truth at or past the next tick).
//!
//! [`Drop`] (and [`Hil::finish`]) stop the run, reap every child, and leave no file of the
//! domain; the default run directory (under the system temp dir) is removed too.

use std::cell::{Cell, RefCell};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::service::ipc::Service as IpcService;
use swarm_runtime::ipc::{self, Message, RobotTopic, TopicPublisher, TopicSubscriber};
use swarm_runtime::model::scenario::{Prepared, Scenario};
use swarm_runtime::report::ProcessStats;
use swarm_runtime::wire::msg::{Command, Header, Neighbors, Odometry, Truth};

use swarm_launch::{LaunchError, RunOutcome};
use swarm_runtime::model::Stepping;

mod builder;
mod error;

pub use builder::HilBuilder;
pub use error::HilError;

pub(crate) fn default_bin_dir() -> PathBuf {
    let here = swarm_launch::default_bin_dir();
    // a test binary lives in target/<profile>/deps/, the process binaries in target/<profile>/
    if here.file_name().is_some_and(|n| n == "deps") && !here.join("world").is_file() {
        here.parent().map(Path::to_path_buf).unwrap_or(here)
    } else {
        here
    }
}

type Publishers<T> = RefCell<Vec<(usize, TopicPublisher<T>)>>;

#[derive(Default)]
struct Ports {
    truth: Option<TopicSubscriber<Truth>>,
    neighbors: Publishers<Neighbors>,
    odometry: Publishers<Odometry>,
    command: Publishers<Command>,
}

/// How long [`Hil::finish`] waits for the run's processes to stop before its own ports leave.
const HIL_STOP_WAIT: Duration = Duration::from_secs(3);

/// A running HIL scenario. Not `Send` (iceoryx2 ports belong to the thread that made them).
pub struct Hil {
    domain: String,
    out: PathBuf,
    temp_out: bool,
    prep: Prepared,
    lockstep: bool,
    timeout: Duration,
    ports: Option<Ports>,
    node: Option<Node<IpcService>>,
    stop: Arc<AtomicBool>,
    run: RefCell<Option<JoinHandle<Result<RunOutcome, LaunchError>>>>,
    last_tick: Cell<Option<u64>>,
    replaced: Vec<(RobotTopic, usize)>,
    started: Cell<bool>,
}

/// A subscriber the harness made; it borrows the [`Hil`], so it is gone before the run is torn
/// down (drop it before [`Hil::finish`]). Derefs to [`TopicSubscriber`].
pub struct HilSubscriber<'h, T: Message> {
    inner: TopicSubscriber<T>,
    _hil: PhantomData<&'h Hil>,
}

impl<T: Message> std::ops::Deref for HilSubscriber<'_, T> {
    type Target = TopicSubscriber<T>;
    fn deref(&self) -> &TopicSubscriber<T> {
        &self.inner
    }
}

/// What a finished HIL run left: the launcher's outcome and every process's statistics.
#[derive(Debug, Clone)]
pub struct HilOutcome {
    pub run: RunOutcome,
    pub stats: Vec<ProcessStats>,
}

impl HilOutcome {
    /// The statistics of process `name` (`world`, `relative_sensor`, `robot_agent-3`).
    pub fn stats(&self, name: &str) -> Option<&ProcessStats> {
        self.stats.iter().find(|s| s.name == name)
    }
}

impl Hil {
    /// A builder for `scenario` (lock-step, nothing replaced yet).
    pub fn builder(scenario: Scenario) -> HilBuilder {
        HilBuilder {
            scenario,
            mode: Stepping::Lockstep,
            domain: None,
            out: None,
            bin_dir: None,
            replaced: Vec::new(),
            timeout: Duration::from_secs(60),
            record: false,
        }
    }

    /// The run's domain.
    pub fn domain(&self) -> &str {
        &self.domain
    }

    /// The run directory.
    pub fn run_dir(&self) -> &Path {
        &self.out
    }

    /// The scenario as run (replaced streams external), its tube and start positions.
    pub fn prepared(&self) -> &Prepared {
        &self.prep
    }

    fn node(&self) -> &Node<IpcService> {
        self.node.as_ref().expect("node lives until drop")
    }

    fn run_finished(&self) -> bool {
        self.run.borrow().as_ref().is_some_and(|r| r.is_finished())
    }

    fn ports(&self) -> &Ports {
        self.ports.as_ref().expect("ports live until drop")
    }

    /// After the stop request: waits (at most `limit`) until the world's truth publisher and
    /// every subscriber of the streams the harness replaced are gone. A process killed without
    /// cleanup may stay listed: the wait then ends at `limit`.
    fn wait_for_readers_to_stop(&self, limit: Duration) {
        use iceoryx2::service::port_factory::PortFactory;
        let Some(node) = self.node.as_ref() else { return };
        let gone = || -> Result<bool, HilError> {
            if ipc::open_truth(node)?.dynamic_config().number_of_publishers() > 0 {
                return Ok(false);
            }
            for &(stream, robot) in &self.replaced {
                let readers = match stream {
                    RobotTopic::Odometry => ipc::open_odometry(node, robot)?.dynamic_config().number_of_subscribers(),
                    RobotTopic::Neighbors => ipc::open_neighbors(node, robot)?.dynamic_config().number_of_subscribers(),
                    RobotTopic::Command => ipc::open_command(node, robot)?.dynamic_config().number_of_subscribers(),
                };
                if readers > 0 {
                    return Ok(false);
                }
            }
            Ok(true)
        };
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline && !gone().unwrap_or(true) && !self.run_finished() {
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Every simulated publisher of the run exists (truth, and each robot's streams that are
    /// not replaced).
    fn connected(&self) -> Result<bool, HilError> {
        use iceoryx2::service::port_factory::PortFactory;
        let node = self.node();
        let truth = ipc::open_truth(node)?;
        if truth.dynamic_config().number_of_publishers() == 0 {
            return Ok(false);
        }
        for robot in 0..self.prep.scenario.robots {
            for stream in [RobotTopic::Odometry, RobotTopic::Neighbors, RobotTopic::Command] {
                if !self.replaced.contains(&(stream, robot))
                    && swarm_launch::external::publisher_count(node, stream, robot)? == 0
                {
                    return Ok(false);
                }
            }
        }
        Ok(true)
    }

    /// Starts the run (once; later calls do nothing): creates the replacing publishers — the
    /// launcher then sends the common start time — and waits for the world's first truth.
    pub fn start(&self) -> Result<(), HilError> {
        if self.started.replace(true) {
            return Ok(());
        }
        {
            let node = self.node();
            let ports = self.ports.as_ref().expect("ports");
            for &(stream, robot) in &self.replaced {
                match stream {
                    RobotTopic::Neighbors => {
                        ports.neighbors.borrow_mut().push((robot, ipc::neighbors_publisher(node, robot)?))
                    }
                    RobotTopic::Odometry => {
                        ports.odometry.borrow_mut().push((robot, ipc::odometry_publisher(node, robot)?))
                    }
                    RobotTopic::Command => {
                        ports.command.borrow_mut().push((robot, ipc::command_publisher(node, robot)?))
                    }
                }
            }
        }
        let deadline = Instant::now() + self.timeout;
        let truth = self.ports().truth.as_ref().expect("truth");
        loop {
            if truth.has_sample_time(0)? {
                return Ok(());
            }
            if self.run_finished() {
                return Err(self.run_error("the run ended before it started"));
            }
            if Instant::now() > deadline {
                return Err(HilError::NotStarted { domain: self.domain.clone(), timeout: self.timeout });
            }
            truth.wait(Duration::from_millis(50))?;
        }
    }

    fn run_error(&self, what: &str) -> HilError {
        let handle = self.run.borrow_mut().take();
        let what = what.to_string();
        match handle.map(|h| h.join()) {
            Some(Ok(Err(error))) => HilError::RunFailed { what, error: Box::new(error) },
            Some(Ok(Ok(_))) => HilError::RunEnded { what },
            Some(Err(_)) => HilError::LauncherPanicked { what: Some(what) },
            None => HilError::NoRun(what),
        }
    }

    /// Control period (ns).
    pub fn period_ns(&self) -> u64 {
        (self.prep.scenario.timing.control_period_s * 1e9).round() as u64
    }

    /// Waits for the truth of the next control tick (t = 0 first, then +1 control period) and
    /// returns it. Lock-step: exactly that tick's sample (the world waits there for the replaced
    /// streams); realtime: the newest sample at or past it. Fails if the run ended or nothing
    /// came within the timeout.
    pub fn next_tick(&self) -> Result<Truth, HilError> {
        self.start()?;
        let period = self.period_ns();
        let want = self.last_tick.get().map_or(0, |t| t + period);
        let deadline = Instant::now() + self.timeout;
        loop {
            let truth = self.ports().truth.as_ref().expect("truth");
            if truth.has_sample_time(want)? {
                let t = truth.last().expect("has a sample");
                let at = t.header.sample_time_ns;
                if self.lockstep && at != want {
                    return Err(HilError::TickJumped { want, at });
                }
                self.last_tick.set(Some(at / period * period));
                return Ok(t);
            }
            if self.run_finished() {
                return Err(self.run_error(&format!("the run ended before tick t = {want} ns")));
            }
            if Instant::now() > deadline {
                return Err(HilError::NoTick { want, timeout: self.timeout });
            }
            truth.wait(Duration::from_millis(50))?;
        }
    }

    /// Robot `robot`'s neighbour set in `truth`, as the simulated relative sensor computes it
    /// (header: sample time of the truth, source robot).
    pub fn sense(&self, truth: &Truth, robot: usize) -> Neighbors {
        let mut out = Neighbors::default();
        let n = (truth.count as usize).min(self.prep.scenario.robots);
        swarm_relative_sensor::sense(
            &truth.robots[..n],
            robot,
            self.prep.scenario.controller.r_d,
            &mut Vec::new(),
            &mut out,
        );
        out.header = Header { sample_time_ns: truth.header.sample_time_ns, source: robot as u32, ..Default::default() };
        out
    }

    fn with_publisher<T: Message>(
        &self,
        list: &Publishers<T>,
        robot: usize,
        what: &'static str,
        f: impl FnOnce(&TopicPublisher<T>) -> Result<usize, ipc::IpcError>,
    ) -> Result<(), HilError> {
        self.start()?;
        let list = list.borrow();
        let p = list.iter().find(|(r, _)| *r == robot).map(|(_, p)| p).ok_or(HilError::NotReplaced { robot, what })?;
        f(p)?;
        Ok(())
    }

    /// Publishes robot `robot`'s neighbours (replaced stream): `seq`, `source` and publish time
    /// are stamped, `header.sample_time_ns` is yours; then wakes the agent.
    pub fn publish_neighbors(&self, robot: usize, n: Neighbors) -> Result<(), HilError> {
        self.with_publisher(&self.ports().neighbors, robot, "Neighbors", |p| p.publish(n))
    }

    /// Publishes robot `robot`'s neighbours exactly as given (no stamping: wrong sources, times
    /// going backwards, …).
    pub fn publish_neighbors_raw(&self, robot: usize, n: Neighbors) -> Result<(), HilError> {
        self.with_publisher(&self.ports().neighbors, robot, "Neighbors", |p| p.publish_raw(n))
    }

    /// Publishes robot `robot`'s odometry (replaced stream), stamped like
    /// [`Hil::publish_neighbors`].
    pub fn publish_odometry(&self, robot: usize, o: Odometry) -> Result<(), HilError> {
        self.with_publisher(&self.ports().odometry, robot, "Odometry", |p| p.publish(o))
    }

    /// Publishes robot `robot`'s odometry exactly as given.
    pub fn publish_odometry_raw(&self, robot: usize, o: Odometry) -> Result<(), HilError> {
        self.with_publisher(&self.ports().odometry, robot, "Odometry", |p| p.publish_raw(o))
    }

    /// Publishes robot `robot`'s command (replaced agent). In lock-step the world applies it to
    /// the tick `header.sample_time_ns` names, which must be the current tick.
    pub fn publish_command(&self, robot: usize, c: Command) -> Result<(), HilError> {
        self.with_publisher(&self.ports().command, robot, "Command", |p| p.publish(c))
    }

    fn wrap<T: Message>(&self, r: Result<TopicSubscriber<T>, ipc::IpcError>) -> Result<HilSubscriber<'_, T>, HilError> {
        Ok(r.map(|inner| HilSubscriber { inner, _hil: PhantomData })?)
    }

    /// A subscriber to robot `robot`'s commands.
    pub fn command_subscriber(&self, robot: usize) -> Result<HilSubscriber<'_, Command>, HilError> {
        self.wrap(ipc::command_subscriber(self.node(), robot))
    }

    /// A subscriber to robot `robot`'s odometry.
    pub fn odometry_subscriber(&self, robot: usize) -> Result<HilSubscriber<'_, Odometry>, HilError> {
        self.wrap(ipc::odometry_subscriber(self.node(), robot))
    }

    /// A subscriber to robot `robot`'s neighbours.
    pub fn neighbors_subscriber(&self, robot: usize) -> Result<HilSubscriber<'_, Neighbors>, HilError> {
        self.wrap(ipc::neighbors_subscriber(self.node(), robot))
    }

    /// Another subscriber to the world's truth.
    pub fn truth_subscriber(&self) -> Result<HilSubscriber<'_, Truth>, HilError> {
        self.wrap(ipc::truth_subscriber(self.node()))
    }

    /// Tries to create a second publisher on robot `robot`'s `stream` (from a node of its own,
    /// as a misconfigured or intruding program would): every per-robot service takes exactly
    /// one, so this fails with an error naming the service while the run goes on.
    pub fn try_second_publisher(&self, stream: RobotTopic, robot: usize) -> Result<(), HilError> {
        let cfg = ipc::domain_config(&self.domain)?;
        let node = ipc::create_node(&cfg, "hil-intruder")?;
        let r = match stream {
            RobotTopic::Odometry => ipc::odometry_publisher(&node, robot).map(drop),
            RobotTopic::Neighbors => ipc::neighbors_publisher(&node, robot).map(drop),
            RobotTopic::Command => ipc::command_publisher(&node, robot).map(drop),
        };
        Ok(r?)
    }

    /// Waits (up to the timeout) until `sub` has a sample of time `t_ns` or later and returns
    /// the newest one.
    pub fn wait_for<T: Message>(&self, sub: &TopicSubscriber<T>, t_ns: u64) -> Result<T, HilError> {
        let w = ipc::wait_for_sample_time(&[sub], t_ns, self.timeout)?;
        if w.timed_out {
            return Err(HilError::NoSample { t_ns, service: sub.service().to_string(), timeout: self.timeout });
        }
        Ok(sub.last().expect("waited for it"))
    }

    /// Stops the run now (the world writes its summary of the time so far), reaps every
    /// process, removes the domain's files and returns the outcome with every process's
    /// statistics.
    pub fn finish(mut self) -> Result<HilOutcome, HilError> {
        let out = self.teardown()?;
        let mut stats = Vec::new();
        if let Ok(rd) = std::fs::read_dir(out.run_dir.join("stats")) {
            for e in rd.flatten() {
                if let Some(s) =
                    std::fs::read_to_string(e.path()).ok().and_then(|t| serde_json::from_str::<ProcessStats>(&t).ok())
                {
                    stats.push(s);
                }
            }
        }
        stats.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(HilOutcome { run: out, stats })
    }

    fn teardown(&mut self) -> Result<RunOutcome, HilError> {
        self.stop.store(true, Ordering::SeqCst);
        // our publishers stay until the run's processes that read them have stopped (an agent
        // would otherwise see its outside stream lost and report it), then our ports and node
        // leave the domain: the launcher removes its files only once no outside node is left
        self.wait_for_readers_to_stop(HIL_STOP_WAIT);
        self.ports = None;
        self.node = None;
        let handle = self.run.get_mut().take();
        let result = match handle.map(|h| h.join()) {
            Some(Ok(r)) => r.map_err(HilError::from),
            Some(Err(_)) => Err(HilError::LauncherPanicked { what: None }),
            None => Err(HilError::NoRun("the run was already torn down".into())),
        };
        let _ = ipc::remove_domain_files(&self.domain);
        result
    }
}

impl Drop for Hil {
    fn drop(&mut self) {
        if self.run.get_mut().is_some() {
            let _ = self.teardown();
        }
        if self.temp_out {
            let _ = std::fs::remove_dir_all(&self.out);
        }
    }
}
