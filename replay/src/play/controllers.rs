//! The live controllers of a regression replay (`--agents`, `--external command:I`, and any
//! that publishes already): today's agents started ([`agents`]), outside ones waited for, one
//! command subscriber per controller, and what they publish drained into the replay's recording.

use std::collections::BTreeSet;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::{Duration, Instant};

use iceoryx2::prelude::ipc::Service as Ipc;
use iceoryx2::prelude::Node;
use swarm_record::{McapRecorder, Topic};
use swarm_runtime::ipc::{self, TopicSubscriber};
use swarm_runtime::wire::msg::Command;

use super::agents::{self, AgentProc};
use super::{ports, PlayError, PlayOptions, PlayOutcome};

/// How long an outside controller may take to open its command publisher.
const EXTERNAL_WAIT: Duration = Duration::from_secs(30);

/// The controllers the replay waits for.
pub(super) struct Controllers {
    pub procs: Vec<AgentProc>,
    pub subs: Vec<(usize, TopicSubscriber<Command>)>,
}

impl Controllers {
    /// Starts today's agents (`o.agents`) in `mode` and waits for their `Ready` and for the
    /// outside controllers' publishers; `robots`: the recording's robot count.
    pub fn setup(
        node: &Node<Ipc>,
        sc_path: &Path,
        o: &PlayOptions,
        out: &Path,
        robots: usize,
        mode: &str,
    ) -> Result<Self, PlayError> {
        let selected = |i: &usize| o.robots.as_ref().is_none_or(|r| r.contains(i));
        let mut procs: Vec<AgentProc> = Vec::new();
        if o.agents {
            for i in (0..robots).filter(|i| selected(i) && !o.external.contains(i)) {
                procs.push(agents::spawn(&o.bin_dir, sc_path, &o.domain, out, i, mode)?);
            }
        }
        let mut waited: BTreeSet<usize> = procs.iter().map(|a| a.robot).collect();
        waited.extend(o.external.iter().copied());
        for i in (0..robots).filter(|i| selected(i)) {
            if !waited.contains(&i) && !ipc::command_publisher_pids(node, i).map_err(PlayError::Ipc)?.is_empty() {
                waited.insert(i);
            }
        }
        let waited: Vec<usize> = waited.into_iter().collect();
        let subs = ports::command_subscribers(node, &waited)?;
        let mut c = Controllers { procs, subs };
        for a in &mut c.procs {
            a.wait_ready(out)?;
        }
        for &i in &o.external {
            let t = Instant::now();
            while ipc::command_publisher_pids(node, i).map_err(PlayError::Ipc)?.is_empty() {
                if ipc::stop_requested() {
                    return Err(PlayError::Stopped);
                }
                if t.elapsed() > EXTERNAL_WAIT {
                    return Err(PlayError::Usage(format!(
                        "no outside controller publishes on swarm/robot/{i}/command (waited {EXTERNAL_WAIT:?})"
                    )));
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        Ok(c)
    }

    /// Starts the agents at `t0_ns` (CLOCK_MONOTONIC: their simulated time 0).
    pub fn start(&mut self, t0_ns: u64) -> Result<(), PlayError> {
        self.procs.iter_mut().try_for_each(|a| a.start(t0_ns))
    }

    /// Takes every command that arrived into `out` (counted in `outcome`); calls `got(k, c)`
    /// for each, `k` the index of its subscriber.
    pub fn drain(
        &self,
        out: &mut Option<McapRecorder<BufWriter<File>>>,
        outcome: &mut PlayOutcome,
        got: impl FnMut(usize, &Command),
    ) -> Result<(), PlayError> {
        Self::drain_subs(&self.subs, out, outcome, got)
    }

    /// [`Controllers::drain`] of `subs` (beside a borrow of the agents).
    pub fn drain_subs(
        subs: &[(usize, TopicSubscriber<Command>)],
        out: &mut Option<McapRecorder<BufWriter<File>>>,
        outcome: &mut PlayOutcome,
        mut got: impl FnMut(usize, &Command),
    ) -> Result<(), PlayError> {
        for (k, (i, s)) in subs.iter().enumerate() {
            let mut cmds = Vec::new();
            s.drain(|c| cmds.push(*c)).map_err(PlayError::Ipc)?;
            for c in cmds {
                got(k, &c);
                outcome.commands += 1;
                if let Some(w) = out.as_mut() {
                    w.write(Topic::Command(*i), &c)?;
                }
            }
        }
        Ok(())
    }

    /// An agent that ended during the replay, as an error.
    pub fn check_alive(&mut self) -> Result<(), PlayError> {
        Self::check_procs(&mut self.procs)
    }

    /// [`Controllers::check_alive`] of `procs` (beside a borrow of the subscribers).
    pub fn check_procs(procs: &mut [AgentProc]) -> Result<(), PlayError> {
        for a in procs.iter_mut() {
            if let Some(how) = a.ended() {
                return Err(PlayError::Agent { robot: a.robot, what: format!("{how} during the replay"), log: None });
            }
        }
        Ok(())
    }

    /// Stops the agents; how those that did not end cleanly ended goes into `outcome`.
    pub fn stop(self, outcome: &mut PlayOutcome) {
        for a in self.procs {
            let robot = a.robot;
            if let Some(how) = a.stop() {
                outcome.agent_ends.push(format!("robot_agent-{robot} {how}"));
            }
        }
    }
}
