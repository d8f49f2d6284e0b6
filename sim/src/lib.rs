//! The in-process reference simulation (`swarm sim`): a scheduler, not a model. It wires the very
//! task objects the processes run — the world's [`Plant`], the relative sensor's [`Sensor`] and
//! one [`Agent`] per robot — in the canonical step order (docs/MODEL.md §5, the world's
//! [`Schedule`], which the lock-step world process runs too), passing them the
//! messages a lockstep run passes over iceoryx2. Every decision is a call into a task, so a
//! lockstep run equals this simulation by construction.

pub mod compare;

use std::io::Write;

use swarm_relative_sensor::task::Sensor;
use swarm_robot_agent::task::{Agent, Input};
use swarm_runtime::model::faults::{sort_events, FaultCounters, FaultEvent};
use swarm_runtime::model::metrics::{Metrics, Summary};
use swarm_runtime::model::scenario::Prepared;
use swarm_runtime::model::Stepping;
use swarm_runtime::wire::msg::{Command, Header, Neighbors, Odometry, Truth, SOURCE_SWARM};
use swarm_world::task::{Plant, Runner, Schedule, StepSamples, Take};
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
    #[error("writing the trace: {0}")]
    TraceCsv(#[from] csv::Error),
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
            plant: Plant::new(prep, Stepping::Lockstep).keep_series(keep_series),
            sensor: Sensor::new(&prep.scenario, Stepping::Lockstep),
            agents: (0..n).map(|i| Agent::new(prep, i, Stepping::Lockstep)).collect(),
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

    /// Runs one physics step in the canonical order ([`Schedule`], the order of the lock-step
    /// world); trace rows go to `trace` at control ticks.
    pub fn step(&mut self, trace: Option<&mut dyn Write>) -> Result<(), SimError> {
        Schedule::step(&mut InProcess { sim: self, trace })?;
        if self.plant.done() {
            self.plant.observe_pending();
            if let (Some(last), Some(log)) = (self.plant.final_truth(), self.log.as_mut()) {
                let mut last = last;
                self.truth_stamp.stamp(&mut last.header, SOURCE_SWARM);
                log.truth.push(last);
            }
        }
        Ok(())
    }

    fn trace_rows(&self, w: &mut dyn Write) -> Result<(), SimError> {
        let mut out = csv::WriterBuilder::new().has_headers(false).from_writer(w);
        let t = self.samples.t_ns as f64 * 1e-9;
        for (i, r) in self.plant.world().robots().iter().enumerate() {
            let (p_hat, v_hat) = self.odometry[i].map_or(([0.0; 2], [0.0; 2]), |o| (o.p_hat, o.v_hat));
            let (v_c, a_c) = self.commands[i].map_or(([0.0; 2], [0.0; 2]), |c| (c.v_c, c.a_c));
            let d_t = self.prep.tube.project(&r.p).d_t;
            let row = (t, i, r.active as u8, [r.p.x, r.p.y, r.v.x, r.v.y], p_hat, v_hat, v_c, a_c, d_t);
            out.serialize(row)?;
        }
        out.flush()?;
        Ok(())
    }

    /// Every message passed so far, if [`Sim::with_log`] asked for it.
    pub fn log(&self) -> Option<&Log> {
        self.log.as_ref()
    }

    /// The metrics observed so far: up to the last control tick, and all at the end of the run
    /// (as the lock-step world observes them).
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

/// One step of a [`Sim`]: the tasks called in-process where the lock-step processes pass
/// messages over iceoryx2.
struct InProcess<'s, 'a, 't> {
    sim: &'s mut Sim<'a>,
    trace: Option<&'t mut dyn Write>,
}

impl<'a> Runner<'a> for InProcess<'_, 'a, '_> {
    type Error = SimError;

    fn parts(&mut self) -> (&mut Plant<'a>, &mut StepSamples) {
        (&mut self.sim.plant, &mut self.sim.samples)
    }

    /// The world's odometry and truth of this step, stamped; every step's odometry reaches the
    /// agent, as the process drains each one (a tick whose sample the link lost then uses the
    /// step's before it).
    fn publish(&mut self) -> Result<bool, SimError> {
        let s = &mut *self.sim;
        s.truth_stamp.stamp(&mut s.samples.truth.header, SOURCE_SWARM);
        for i in 0..s.agents.len() {
            s.odometry[i] = s.samples.odometry[i].map(|mut o| {
                s.odom_stamps[i].stamp(&mut o.header, i as u32);
                o
            });
            if let Some(o) = &s.odometry[i] {
                s.agents[i].offer(Input::Odometry(o));
            }
        }
        if let Some(log) = s.log.as_mut() {
            log.truth.push(s.samples.truth);
            for (i, o) in s.odometry.iter().enumerate() {
                log.odometry[i].extend(o);
            }
        }
        Ok(true)
    }

    /// The sensor senses truth(t); each agent acts when its inputs announce tick t, as in the
    /// process.
    fn sense_and_act(&mut self) -> Result<bool, SimError> {
        let s = &mut *self.sim;
        let (t, n) = (s.samples.t_ns, s.agents.len());
        if s.sensor.accepts(t) {
            let (agents, stamps, log) = (&mut s.agents, &mut s.nbr_stamps, &mut s.log);
            s.sensor.tick(t, &s.samples.truth.robots[..n], |i, nb| {
                let mut nb = *nb;
                stamps[i].stamp(&mut nb.header, i as u32);
                if let Some(log) = log.as_mut() {
                    log.neighbors[i].push(nb);
                }
                agents[i].offer(Input::Neighbors(&nb));
            });
        }
        for i in 0..n {
            s.commands[i] = None;
            if s.agents[i].pending_tick() != Some(t) {
                continue;
            }
            if let Some(mut c) = s.agents[i].tick(t) {
                s.cmd_stamps[i].stamp(&mut c.header, i as u32);
                if let Some(log) = s.log.as_mut() {
                    log.commands[i].push(c);
                }
                s.commands[i] = Some(c);
            }
        }
        Ok(true)
    }

    /// The world takes each robot's command of the tick; then the trace rows.
    fn collect(&mut self) -> Result<(), SimError> {
        let s = &mut *self.sim;
        for (i, c) in s.commands.iter().enumerate() {
            // (no agent is given up in-process: each answers its tick)
            if let (Take::Last | Take::Newest, Some(c)) = (s.plant.lockstep_take(i), c) {
                s.plant.command(i, c)?;
            }
        }
        if let Some(w) = self.trace.as_mut() {
            s.trace_rows(&mut **w)?;
        }
        Ok(())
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
        let mut out = csv::Writer::from_writer(w);
        out.write_record(TRACE_HEADER.split(','))?;
        out.flush()?;
    }
    let mut sim = Sim::new(prep, keep_series);
    while !sim.done() {
        sim.step(trace.as_mut().map(|w| &mut **w as &mut dyn Write))?;
    }
    let series = sim.metrics().series().map(|s| s.to_vec());
    Ok((sim.summary("sim"), series, sim.fault_report()))
}
