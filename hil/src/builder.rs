//! [`HilBuilder`]: what a harness run launches (scenario, replaced streams, mode, domain).

use std::cell::{Cell, RefCell};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use swarm_launch::RunOptions;
use swarm_runtime::ipc::{self, RobotTopic};
use swarm_runtime::model::scenario::{Scenario, Source};
use swarm_runtime::model::Stepping;

use crate::{default_bin_dir, Hil, HilError, Ports};

/// Builder of a [`Hil`] run.
#[derive(Debug, Clone)]
pub struct HilBuilder {
    pub(crate) scenario: Scenario,
    pub(crate) mode: Stepping,
    pub(crate) domain: Option<String>,
    pub(crate) out: Option<PathBuf>,
    pub(crate) bin_dir: Option<PathBuf>,
    pub(crate) replaced: Vec<(RobotTopic, usize)>,
    pub(crate) timeout: Duration,
    pub(crate) record: bool,
}

impl HilBuilder {
    /// Also record the run to `record.mcap` in the run directory (off by default).
    pub fn record(mut self, on: bool) -> Self {
        self.record = on;
        self
    }

    /// Lock-step (the default) or realtime.
    pub fn mode(mut self, mode: Stepping) -> Self {
        self.mode = mode;
        self
    }

    /// The iceoryx2 domain (default: `hil-<pid>-<n>`, unique in the process).
    pub fn domain(mut self, domain: impl Into<String>) -> Self {
        self.domain = Some(domain.into());
        self
    }

    /// Keep the run directory here (default: a temporary one, removed on drop).
    pub fn out(mut self, dir: impl Into<PathBuf>) -> Self {
        self.out = Some(dir.into());
        self
    }

    /// Where the world, relative_sensor and robot_agent binaries are (default: next to the
    /// running executable, or its parent directory — `target/<profile>/` for a test).
    pub fn bin_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.bin_dir = Some(dir.into());
        self
    }

    /// The test publishes robot `robot`'s `stream` itself: neighbours (instead of the
    /// relative_sensor), odometry (instead of the world) or command (instead of robot_agent
    /// `robot`, which is then not started).
    pub fn replace(mut self, stream: RobotTopic, robot: usize) -> Self {
        self.replaced.push((stream, robot));
        self
    }

    /// How long a start-up, a tick or a wait may take before it is an error (default 60 s).
    pub fn timeout(mut self, t: Duration) -> Self {
        self.timeout = t;
        self
    }

    /// Launches the run and waits until every process is connected; the run starts at the
    /// first [`Hil::start`], [`Hil::next_tick`] or publish (the launcher waits for the replacing
    /// publishers, which the harness creates then), so subscribers made before it miss nothing.
    pub fn launch(self) -> Result<Hil, HilError> {
        static N: AtomicUsize = AtomicUsize::new(0);
        let domain =
            self.domain.unwrap_or_else(|| format!("hil-{}-{}", std::process::id(), N.fetch_add(1, Ordering::SeqCst)));
        let mut sc = self.scenario;
        for &(stream, robot) in &self.replaced {
            sc.set_source(stream, robot, Source::External);
        }
        let prep = sc.prepare()?;
        let cfg = ipc::domain_config(&domain)?;
        if ipc::domain_is_busy(&cfg)? {
            return Err(HilError::DomainInUse { domain });
        }
        let (out, temp_out) = match self.out {
            Some(d) => (d, false),
            None => (std::env::temp_dir().join(format!("swarm-hil-{domain}")), true),
        };
        let bin_dir = self.bin_dir.unwrap_or_else(default_bin_dir);
        let node = ipc::create_node(&cfg, "hil")?;
        let ports = Ports { truth: Some(ipc::truth_subscriber(&node)?), ..Default::default() };
        let opts = RunOptions {
            mode: self.mode,
            domain: domain.clone(),
            out: out.clone(),
            bin_dir,
            ready_timeout: self.timeout,
            stop_grace: Duration::from_secs(3),
            external_timeout: self.timeout,
            record: self.record,
            restarts: 0,
            realtime: Default::default(),
            ros2: None,
        };
        let stop = Arc::new(AtomicBool::new(false));
        let run = {
            let (prep, stop) = (prep.clone(), stop.clone());
            std::thread::spawn(move || swarm_launch::run(&prep, &opts, &stop))
        };
        let hil = Hil {
            domain,
            out,
            temp_out,
            prep,
            lockstep: self.mode == Stepping::Lockstep,
            timeout: self.timeout,
            ports: Some(ports),
            node: Some(node),
            stop,
            run: RefCell::new(Some(run)),
            last_tick: Cell::new(None),
            replaced: self.replaced,
            started: Cell::new(false),
        };
        // connected once every simulated publisher is there
        let deadline = Instant::now() + hil.timeout;
        loop {
            if hil.connected()? {
                return Ok(hil);
            }
            if hil.run_finished() {
                return Err(hil.run_error("the run ended before it was connected"));
            }
            if Instant::now() > deadline {
                return Err(HilError::NotConnected { domain: hil.domain.clone(), timeout: hil.timeout });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}
