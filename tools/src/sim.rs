//! The in-process reference simulation: the canonical step order of SPEC §5, literally, calling
//! the same world, relative_sensor and robot_agent functions the processes call.

use std::io::Write;

use swarm_relative_sensor::sense;
use swarm_robot_agent::{control_tick, Controller};
use swarm_runtime::metrics::{Metrics, Summary};
use swarm_runtime::msg::{Neighbors, RobotTruth};
use swarm_runtime::scenario::Prepared;
use swarm_world::World;

/// Header of the `--trace` CSV (one row per robot per control tick).
pub const TRACE_HEADER: &str = "t,robot,active,px,py,vx,vy,px_hat,py_hat,vx_hat,vy_hat,vcx,vcy,ax,ay,d_t";

/// A running reference simulation.
pub struct Sim<'a> {
    prep: &'a Prepared,
    world: World,
    agents: Vec<Controller>,
    truth: Vec<RobotTruth>,
    neighbors: Neighbors,
    scratch: Vec<(f64, usize)>,
    metrics: Metrics,
    total_steps: u64,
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
            scratch: Vec::with_capacity(n),
            metrics: Metrics::new(n, sc.controller.r_s, sc.timing.physics_dt_s, keep_series),
            total_steps: sc.total_steps(),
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
        // 2. sense truth(t), agents compute from odometry(t) and neighbours(t); commands apply now
        if self.world.is_control_tick() {
            self.world.truth_table(&mut self.truth);
            let t = self.world.time_ns() as f64 * 1e-9;
            for i in 0..self.truth.len() {
                let active = self.world.robots()[i].active;
                let (p_hat, v_hat) = self.world.odometry(i);
                let (v_c, a_c) = if active {
                    sense(&self.truth, i, sc.controller.r_d, &mut self.scratch, &mut self.neighbors);
                    let out = control_tick(&mut self.agents[i], tube, p_hat, v_hat, self.neighbors.valid(), active);
                    self.world.set_command(i, out.a_c);
                    (out.v_c, out.a_c)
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

    /// The summary of the run so far.
    pub fn summary(&self, mode: &str) -> Summary {
        let sc = &self.prep.scenario;
        self.metrics.summary(&sc.name, sc.controller.kind.as_str(), sc.seed, self.truth.len(), mode)
    }
}

/// Runs a prepared scenario to its end; returns the summary and the d_t,all series if asked for.
pub fn run(
    prep: &Prepared,
    mut trace: Option<&mut dyn Write>,
    keep_series: bool,
) -> std::io::Result<(Summary, Option<Vec<f64>>)> {
    if let Some(w) = trace.as_deref_mut() {
        writeln!(w, "{TRACE_HEADER}")?;
    }
    let mut sim = Sim::new(prep, keep_series);
    while !sim.done() {
        sim.step(trace.as_mut().map(|w| &mut **w as &mut dyn Write))?;
    }
    let series = sim.metrics().series().map(|s| s.to_vec());
    Ok((sim.summary("sim"), series))
}
