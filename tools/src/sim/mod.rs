//! The in-process reference simulation: the canonical step order of SPEC §5, literally, calling
//! the same world, relative_sensor and robot_agent functions the processes call.

use std::io::Write;

use swarm_relative_sensor::sense_faulty;
use swarm_robot_agent::inputs::{self, Decision, StreamGuard};
use swarm_robot_agent::{control_tick, Controller};
use swarm_runtime::faults::{
    sort_events, CommandWatchdog, FaultCounters, FaultEvent, OdometryFaults, SensorFaults, Windows,
};
use swarm_runtime::metrics::{Metrics, Summary};
use swarm_runtime::msg::{Header, Neighbors, Odometry, RobotTruth, FLAG_ACTIVE};
use swarm_runtime::scenario::Prepared;
use swarm_runtime::Vector2;
use swarm_world::World;

/// Header of the `--trace` CSV (one row per robot per control tick).
pub const TRACE_HEADER: &str = "t,robot,active,px,py,vx,vy,px_hat,py_hat,vx_hat,vy_hat,vcx,vcy,ax,ay,d_t";

/// A running reference simulation.
pub struct Sim<'a> {
    prep: &'a Prepared,
    world: World,
    agents: Vec<Controller>,
    truth: Vec<RobotTruth>,
    /// Per robot: the neighbour set being sensed (scratch).
    neighbors: Neighbors,
    /// Per robot: its agent's input guards (validation, deadline), as in the process.
    odom_guards: Vec<StreamGuard<Odometry>>,
    nbr_guards: Vec<StreamGuard<Neighbors>>,
    /// Per robot: its odometry (p̂, v̂) at the current step, as the world publishes it.
    odom: Vec<([f64; 2], [f64; 2])>,
    scratch: Vec<(f64, usize)>,
    metrics: Metrics,
    total_steps: u64,
    watchdog: CommandWatchdog,
    sensor_faults: SensorFaults,
    odometry_faults: OdometryFaults,
    stalls: Windows,
    stalled_ticks: u64,
    events: Vec<FaultEvent>,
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
        let sc = &prep.scenario;
        let n = prep.starts.len();
        Self {
            prep,
            world: World::new(prep),
            agents: (0..n).map(|_| Controller::new(sc.controller, sc.timing.control_period_s)).collect(),
            truth: vec![RobotTruth::default(); n],
            neighbors: Neighbors::default(),
            odom_guards: (0..n).map(StreamGuard::new).collect(),
            nbr_guards: (0..n).map(StreamGuard::new).collect(),
            odom: vec![([0.0; 2], [0.0; 2]); n],
            scratch: Vec::with_capacity(n),
            metrics: Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, keep_series),
            total_steps: sc.total_steps(),
            watchdog: CommandWatchdog::new(&sc.watchdog, &sc.timing, sc.controller.k_v, n),
            sensor_faults: SensorFaults::new(&sc.faults, sc.seed, &sc.timing),
            odometry_faults: OdometryFaults::new(&sc.faults, n),
            stalls: Windows::agent_stalls(&sc.faults, n),
            stalled_ticks: 0,
            events: Vec::new(),
        }
    }

    /// The world state.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Has the run ended (duration reached, or every robot of an open tube passed)?
    pub fn done(&self) -> bool {
        self.world.step() >= self.total_steps || self.world.active_count() == 0
    }

    /// Runs one physics step in the canonical order; trace rows go to `trace` at control ticks.
    pub fn step(&mut self, mut trace: Option<&mut dyn Write>) -> std::io::Result<()> {
        let sc = &self.prep.scenario;
        let tube = &self.prep.tube;
        // 1. noise
        self.world.begin_step();
        let t_ns = self.world.time_ns();
        // the odometry every robot's agent would read now (faults: freeze)
        for i in 0..self.odom.len() {
            let (p, v) = self.world.odometry(i);
            self.odom[i] = self.odometry_faults.apply(i, t_ns, [p.x, p.y], [v.x, v.y], &mut self.events);
        }
        // 2. sense truth(t), agents compute from odometry(t) and neighbours(t); commands apply now
        if self.world.is_control_tick() {
            self.world.truth_table(&mut self.truth);
            self.sensor_faults.push_truth(t_ns, &self.truth);
            let t = t_ns as f64 * 1e-9;
            for i in 0..self.truth.len() {
                let active = self.world.robots()[i].active;
                let (p_hat, v_hat) = (Vector2::from(self.odom[i].0), Vector2::from(self.odom[i].1));
                let (v_c, a_c) = if active {
                    // the agent's inputs, through the same guards as in the process: this
                    // tick's odometry, and the neighbour sample unless the faults drop it
                    let head = |sample_time_ns| Header { sample_time_ns, source: i as u32, ..Default::default() };
                    let odom = Odometry {
                        header: head(t_ns),
                        p_hat: self.odom[i].0,
                        v_hat: self.odom[i].1,
                        flags: FLAG_ACTIVE,
                        _pad: 0,
                    };
                    let _ = self.odom_guards[i].offer(&odom);
                    if sense_faulty(
                        &mut self.sensor_faults,
                        &self.truth,
                        i,
                        t_ns,
                        sc.controller.r_d,
                        &mut self.scratch,
                        &mut self.neighbors,
                    ) {
                        self.neighbors.header = head(t_ns - self.sensor_faults.delay_ns());
                        let _ = self.nbr_guards[i].offer(&self.neighbors);
                    }
                    if self.stalls.observe(i, t_ns, &mut self.events) {
                        self.stalled_ticks += 1;
                        (Default::default(), self.world.robots()[i].a)
                    } else {
                        let nbr_time = t_ns.saturating_sub(self.sensor_faults.delay_ns());
                        let os = self.odom_guards[i].end_tick(t_ns, Some(t_ns));
                        let ns = self.nbr_guards[i].end_tick(t_ns, Some(nbr_time));
                        let nb = self.nbr_guards[i].newest().copied().unwrap_or_default();
                        let agent = &mut self.agents[i];
                        let out = match inputs::decide(os, ns) {
                            Decision::Control => control_tick(agent, tube, p_hat, v_hat, nb.valid(), active),
                            Decision::Brake => {
                                agent.reset();
                                inputs::brake(sc.controller.k_v, v_hat)
                            }
                            Decision::Hold => {
                                agent.reset();
                                inputs::hold()
                            }
                        };
                        if self.watchdog.command(i, t_ns, t_ns, &mut self.events) {
                            self.world.set_command(i, out.a_c);
                        }
                        (out.v_c, out.a_c)
                    }
                } else {
                    (Default::default(), Default::default())
                };
                if let Some(w) = trace.as_deref_mut() {
                    let r = &self.world.robots()[i];
                    let d_t = tube.project(&r.p).d_t;
                    writeln!(
                        w,
                        "{t},{i},{},{},{},{},{},{},{},{},{},{},{},{},{},{d_t}",
                        active as u8,
                        r.p.x,
                        r.p.y,
                        r.v.x,
                        r.v.y,
                        p_hat.x,
                        p_hat.y,
                        v_hat.x,
                        v_hat.y,
                        v_c.x,
                        v_c.y,
                        a_c.x,
                        a_c.y
                    )?;
                }
            }
        }
        // command timeout → fallback, as the world does after the commands of a step
        self.world.watchdog_step(&mut self.watchdog, &mut self.events);
        // 3. integrate plant and drift, retire robots that crossed the finishing line
        self.world.integrate(tube);
        self.world.truth_table(&mut self.truth);
        self.metrics.observe(&self.truth, tube);
        Ok(())
    }

    /// The metrics so far.
    pub fn metrics(&self) -> &Metrics {
        &self.metrics
    }

    /// What the faults did so far (counters and sorted events).
    pub fn fault_report(&self) -> FaultReport {
        let mut counters = *self.watchdog.counters();
        counters.add(self.sensor_faults.counters());
        counters.odometry_frozen_steps = self.odometry_faults.frozen_steps();
        counters.agent_stalled_ticks = self.stalled_ticks;
        let mut events = self.events.clone();
        sort_events(&mut events);
        FaultReport { counters, events }
    }

    /// The summary of the run so far.
    pub fn summary(&self, mode: &str) -> Summary {
        let sc = &self.prep.scenario;
        self.metrics.summary(&sc.name, sc.controller.kind.as_str(), sc.seed, self.truth.len(), mode)
    }
}

/// Runs a prepared scenario to its end; returns the summary and the d_t,all series if asked for.
pub fn run(
    prep: &Prepared,
    trace: Option<&mut dyn Write>,
    keep_series: bool,
) -> std::io::Result<(Summary, Option<Vec<f64>>)> {
    run_report(prep, trace, keep_series).map(|(s, series, _)| (s, series))
}

/// [`run`], also returning what the faults did.
pub fn run_report(
    prep: &Prepared,
    mut trace: Option<&mut dyn Write>,
    keep_series: bool,
) -> std::io::Result<(Summary, Option<Vec<f64>>, FaultReport)> {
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
