//! The in-process reference simulation (`swarm sim`): a scheduler, not a model. It wires the very
//! task objects the processes run — the world's [`Plant`], the relative sensor's [`Sensor`] and
//! one [`Agent`] per robot — in the canonical step order (docs/MODEL.md §5), passing them the
//! messages a lockstep run passes over iceoryx2. Every decision is a call into a task, so a
//! lockstep run equals this simulation by construction.

pub mod compare;

use std::io::Write;

use swarm_relative_sensor::task::Sensor;
use swarm_robot_agent::task::Agent;
use swarm_runtime::faults::{sort_events, FaultCounters, FaultEvent};
use swarm_runtime::metrics::{Metrics, Summary};
use swarm_runtime::msg::{Command, Header, Neighbors, Odometry, Truth, SOURCE_SWARM};
use swarm_runtime::scenario::Prepared;
use swarm_world::task::{Plant, StepSamples};
use swarm_world::World;

/// Header of the `--trace` CSV (one row per robot per control tick).
pub const TRACE_HEADER: &str = "t,robot,active,px,py,vx,vy,px_hat,py_hat,vx_hat,vy_hat,vcx,vcy,ax,ay,d_t";

/// What fails a simulation step.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Plant(#[from] swarm_world::task::PlantError),
    #[error("writing the trace: {0}")]
    Trace(#[from] std::io::Error),
}

/// Stamps one stream's messages as its publisher does (sequence number, source robot); the
/// publish time stays 0 (there is no wall clock in the simulation).
#[derive(Debug, Default, Clone)]
struct Stamper {
    seq: u64,
}

impl Stamper {
    fn stamp(&mut self, h: &mut Header, source: u32) {
        h.seq = self.seq;
        h.source = source;
        self.seq += 1;
    }
}

/// Every message the tasks passed each other, per stream in publication order: the same shape
/// as a lockstep recording (`swarm_record::Recording`), for comparisons tick by tick.
#[derive(Debug, Clone, Default)]
pub struct Log {
    pub truth: Vec<Truth>,
    pub odometry: Vec<Vec<Odometry>>,
    pub neighbors: Vec<Vec<Neighbors>>,
    pub commands: Vec<Vec<Command>>,
}

/// A running reference simulation.
pub struct Sim<'a> {
    prep: &'a Prepared,
    plant: Plant<'a>,
    sensor: Sensor,
    agents: Vec<Agent<'a>>,
    samples: StepSamples,
    /// Per robot: the stamped odometry of this step, the newest command (for the trace).
    odometry: Vec<Option<Odometry>>,
    commands: Vec<Option<Command>>,
    truth_stamp: Stamper,
    odom_stamps: Vec<Stamper>,
    nbr_stamps: Vec<Stamper>,
    cmd_stamps: Vec<Stamper>,
    log: Option<Log>,
}

/// What the faults did during a run: counters (as in `stats.json`) and events (as in
/// `events.json`, sorted).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultReport {
    pub counters: FaultCounters,
    pub events: Vec<FaultEvent>,
}

impl<'a> Sim<'a> {
    /// A simulation at step 0. `keep_series` keeps the d_t,all series for plots.
    pub fn new(prep: &'a Prepared, keep_series: bool) -> Self {
        let n = prep.starts.len();
        Self {
            prep,
            plant: Plant::new(prep, true).keep_series(keep_series),
            sensor: Sensor::new(&prep.scenario, true),
            agents: (0..n).map(|i| Agent::new(prep, i, true)).collect(),
            samples: StepSamples::default(),
            odometry: vec![None; n],
            commands: vec![None; n],
            truth_stamp: Stamper::default(),
            odom_stamps: vec![Stamper::default(); n],
            nbr_stamps: vec![Stamper::default(); n],
            cmd_stamps: vec![Stamper::default(); n],
            log: None,
        }
    }

    /// Keeps every message passed ([`Sim::log`]).
    pub fn with_log(mut self) -> Self {
        let n = self.agents.len();
        self.log = Some(Log {
            truth: Vec::new(),
            odometry: vec![Vec::new(); n],
            neighbors: vec![Vec::new(); n],
            commands: vec![Vec::new(); n],
        });
        self
    }

    /// The world state.
    pub fn world(&self) -> &World {
        self.plant.world()
    }

    /// Has the run ended (duration reached, or every robot of an open tube passed)?
    pub fn done(&self) -> bool {
        self.plant.done()
    }

    /// Runs one physics step in the canonical order; trace rows go to `trace` at control ticks.
    pub fn step(&mut self, trace: Option<&mut dyn Write>) -> Result<(), SimError> {
        // 1. noise; the world's odometry and truth of this step
        self.plant.begin_step(&mut self.samples);
        let (t, n) = (self.samples.t_ns, self.agents.len());
        self.truth_stamp.stamp(&mut self.samples.truth.header, SOURCE_SWARM);
        for i in 0..n {
            self.odometry[i] = self.samples.odometry[i].map(|mut o| {
                self.odom_stamps[i].stamp(&mut o.header, i as u32);
                o
            });
            // every step's odometry reaches the agent, as the process drains each one (a tick
            // whose sample the link lost then uses the step's before it)
            if let Some(o) = &self.odometry[i] {
                self.agents[i].offer_odometry(o);
            }
        }
        let truth = &self.samples.truth;
        if let Some(log) = self.log.as_mut() {
            log.truth.push(*truth);
            for (i, o) in self.odometry.iter().enumerate() {
                log.odometry[i].extend(o);
            }
        }
        // 2. at a control tick: sense truth(t), each agent acts on odometry(t) and neighbours(t)
        if self.samples.control_tick {
            if self.sensor.accepts(t) {
                let (agents, stamps, log) = (&mut self.agents, &mut self.nbr_stamps, &mut self.log);
                self.sensor.tick(t, &truth.robots[..n], |i, nb| {
                    let mut nb = *nb;
                    stamps[i].stamp(&mut nb.header, i as u32);
                    if let Some(log) = log.as_mut() {
                        log.neighbors[i].push(nb);
                    }
                    agents[i].offer_neighbors(&nb);
                });
            }
            for i in 0..n {
                self.commands[i] = None;
                // the agent acts when its inputs announce tick t, as in the process
                if self.agents[i].pending_tick() == Some(t) {
                    if let Some(c) = self.agents[i].tick(t) {
                        let mut c = c;
                        self.cmd_stamps[i].stamp(&mut c.header, i as u32);
                        if let Some(log) = self.log.as_mut() {
                            log.commands[i].push(c);
                        }
                        self.plant.command(i, &c)?;
                        self.commands[i] = Some(c);
                    }
                }
            }
            if let Some(w) = trace {
                self.trace_rows(w)?;
            }
        }
        // 3. the world's watchdog, integration, retirement and metrics
        self.plant.end_step();
        self.plant.observe_pending();
        if self.plant.done() {
            if let (Some(last), Some(log)) = (self.plant.final_truth(), self.log.as_mut()) {
                let mut last = last;
                self.truth_stamp.stamp(&mut last.header, SOURCE_SWARM);
                log.truth.push(last);
            }
        }
        Ok(())
    }

    fn trace_rows(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let t = self.samples.t_ns as f64 * 1e-9;
        for (i, r) in self.plant.world().robots().iter().enumerate() {
            let (p_hat, v_hat) = self.odometry[i].map_or(([0.0; 2], [0.0; 2]), |o| (o.p_hat, o.v_hat));
            let (v_c, a_c) = self.commands[i].map_or(([0.0; 2], [0.0; 2]), |c| (c.v_c, c.a_c));
            let d_t = self.prep.tube.project(&r.p).d_t;
            writeln!(
                w,
                "{t},{i},{},{},{},{},{},{},{},{},{},{},{},{},{},{d_t}",
                r.active as u8,
                r.p.x,
                r.p.y,
                r.v.x,
                r.v.y,
                p_hat[0],
                p_hat[1],
                v_hat[0],
                v_hat[1],
                v_c[0],
                v_c[1],
                a_c[0],
                a_c[1]
            )?;
        }
        Ok(())
    }

    /// Every message passed so far, if [`Sim::with_log`] asked for it.
    pub fn log(&self) -> Option<&Log> {
        self.log.as_ref()
    }

    /// The metrics so far.
    pub fn metrics(&self) -> &Metrics {
        self.plant.metrics()
    }

    /// What the faults did so far (counters and sorted events).
    pub fn fault_report(&self) -> FaultReport {
        let mut counters = self.plant.fault_counters();
        counters.add(self.sensor.counters());
        let mut events = self.plant.events().to_vec();
        for a in &self.agents {
            counters.add(&a.fault_counters());
            events.extend_from_slice(a.events());
        }
        sort_events(&mut events);
        FaultReport { counters, events }
    }

    /// The summary of the run so far.
    pub fn summary(&self, mode: &str) -> Summary {
        self.plant.summary(mode)
    }
}

/// Runs a prepared scenario to its end; returns the summary and the d_t,all series if asked for.
pub fn run(
    prep: &Prepared,
    trace: Option<&mut dyn Write>,
    keep_series: bool,
) -> Result<(Summary, Option<Vec<f64>>), SimError> {
    run_report(prep, trace, keep_series).map(|(s, series, _)| (s, series))
}

/// [`run`], also returning what the faults did.
pub fn run_report(
    prep: &Prepared,
    mut trace: Option<&mut dyn Write>,
    keep_series: bool,
) -> Result<(Summary, Option<Vec<f64>>, FaultReport), SimError> {
    if let Some(w) = trace.as_deref_mut() {
        writeln!(w, "{TRACE_HEADER}")?;
    }
    let mut sim = Sim::new(prep, keep_series);
    while !sim.done() {
        sim.step(trace.as_mut().map(|w| &mut **w as &mut dyn Write))?;
    }
    let series = sim.metrics().series().map(|s| s.to_vec());
    Ok((sim.summary("sim"), series, sim.fault_report()))
}
