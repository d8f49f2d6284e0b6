//! The order of one lock-step physics step (docs/MODEL.md §5), written once: [`Schedule::step`]
//! drives the world's [`Plant`] through it and asks a [`Runner`] for what happens between the
//! world's steps. `swarm sim` is one runner (the sensor and agent tasks in-process); the
//! lock-step `world` process is the other (iceoryx2 publications, and the wait for the other
//! processes' answers). So the two cannot order a tick differently.
//!
//! Physics step k, t = k·dt:
//!
//! 1. **begin step** ([`Plant::begin_step`]): noise, odometry(t) and truth(t);
//!    [`Runner::publish`]: every robot's odometry(t), then truth(t) (an agent woken by its
//!    neighbours, which are computed from the truth, finds its odometry already there);
//! 2. at a **control tick** (k a multiple of T/dt): the metrics of the steps since the last tick
//!    are observed ([`Plant::observe_pending`]: the lock-step world does it while the others
//!    compute); [`Runner::sense_and_act`]: the sensor senses truth(t), each agent acts on
//!    odometry(t) and neighbours(t); [`Runner::collect`]: the world takes the tick's commands
//!    ([`Plant::command`], in robot order, as [`Plant::lockstep_take`] says), which act from
//!    step k on;
//! 3. **end step** ([`Plant::end_step`]): watchdog, integration over dt, retirement, and the new
//!    state for the metrics.
//!
//! The realtime world follows the wall clock instead (docs/MODEL.md §5.1):
//! [`Schedule::realtime_step`] writes its order once too, with a [`RealtimeRunner`] (the realtime
//! `world` process) for the sleeping and the draining:
//!
//! 1. **begin step** k at t_k ([`Plant::begin_step`]); [`RealtimeRunner::publish`]: the state
//!    of t_k goes out (odometry, then truth);
//! 2. the step passes ([`RealtimeRunner::wait_step_end`]: sleep to the absolute deadline
//!    t_{k+1});
//! 3. [`RealtimeRunner::take_commands`]: every command that became visible during
//!    [t_k, t_{k+1}], each acting from its instant ([`Plant::take_realtime`]);
//! 4. **end step** ([`Plant::end_step`]), the integration split at those instants.

use super::{Plant, StepSamples};

/// What happens between the world's steps, for [`Schedule::step`]: a runner owns the world's
/// [`Plant`] and the step's [`StepSamples`] ([`Runner::parts`]). Each hook returns `false` to stop
/// the run (a stop request while the runner waited).
pub trait Runner<'a> {
    type Error;

    /// The plant and the scratch of the current step.
    fn parts(&mut self) -> (&mut Plant<'a>, &mut StepSamples);

    /// Step 1's publications: every robot's odometry of the step (those the world publishes),
    /// then its truth, each stamped as its publisher stamps it.
    fn publish(&mut self) -> Result<bool, Self::Error>;

    /// Control tick, steps 2.1–2.2: the sensor senses the step's truth and each agent decides
    /// on its inputs of the tick (the lock-step world: waits until every robot of
    /// [`Plant::awaited`] has answered, or gives it up, [`Plant::wait_ran_out`]).
    fn sense_and_act(&mut self) -> Result<bool, Self::Error>;

    /// Control tick, step 2.3: hands the plant every robot's command of the tick, in robot
    /// order ([`Plant::command`]; which command of a robot: [`Plant::lockstep_take`]).
    fn collect(&mut self) -> Result<(), Self::Error>;
}

/// What happens during a realtime physics step, for [`Schedule::realtime_step`]: the runner owns
/// the plant and the step's scratch ([`RealtimeRunner::parts`]), sleeps and drains.
pub trait RealtimeRunner<'a> {
    type Error;

    /// The plant and the scratch of the current step.
    fn parts(&mut self) -> (&mut Plant<'a>, &mut StepSamples);

    /// Step 1's publications at t_k: every robot's odometry (those the world publishes), then
    /// the truth, describing the step's grid instant.
    fn publish(&mut self) -> Result<(), Self::Error>;

    /// Sleeps until the step's end, t_{k+1} (an absolute deadline). False to stop.
    fn wait_step_end(&mut self) -> bool;

    /// Every robot's commands that became visible during the step, handed to
    /// [`Plant::take_realtime`] with the instant each became visible.
    fn take_commands(&mut self) -> Result<(), Self::Error>;
}

/// The canonical order of a physics step (see the module documentation).
#[derive(Debug, Clone, Copy, Default)]
pub struct Schedule;

impl Schedule {
    /// Runs one physics step with `runner`. False if a hook stopped the run (the step then
    /// does not end: nothing is integrated).
    pub fn step<'a, R: Runner<'a>>(runner: &mut R) -> Result<bool, R::Error> {
        let (plant, samples) = runner.parts();
        plant.begin_step(samples);
        let tick = samples.control_tick;
        if !runner.publish()? {
            return Ok(false);
        }
        if tick {
            // the metrics of the steps since the last tick, while the others compute
            runner.parts().0.observe_pending();
            if !runner.sense_and_act()? {
                return Ok(false);
            }
            runner.collect()?;
        }
        runner.parts().0.end_step();
        Ok(true)
    }

    /// Runs one realtime physics step with `runner`. False if the run was stopped while the step
    /// passed (it then does not end: nothing is integrated).
    pub fn realtime_step<'a, R: RealtimeRunner<'a>>(runner: &mut R) -> Result<bool, R::Error> {
        let (plant, samples) = runner.parts();
        plant.begin_step(samples);
        runner.publish()?;
        if !runner.wait_step_end() {
            return Ok(false);
        }
        runner.take_commands()?;
        runner.parts().0.end_step();
        Ok(true)
    }
}

/// Which of a robot's received commands the lock-step world takes at a control tick
/// ([`Plant::lockstep_take`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Take {
    /// None: the robot has passed (its agent's commands are not taken).
    Nothing,
    /// The last command received: the answer to this tick the world waited for.
    Last,
    /// The newest command not taken yet, else the last received: a given-up agent is not
    /// waited for, and what it sent is taken as it comes (a restarted agent answers again).
    Newest,
}

impl Plant<'_> {
    /// Lock-step, step 2.3: which command of robot `robot` the world takes at this tick.
    pub fn lockstep_take(&self, robot: usize) -> Take {
        match self.world.robots().get(robot) {
            Some(r) if r.active && self.is_given_up(robot) => Take::Newest,
            Some(r) if r.active => Take::Last,
            _ => Take::Nothing,
        }
    }

    /// Lock-step: the wait at this tick ran out after `waited_s` of wall time with robots
    /// `missing` (of [`Plant::awaited`]) still silent: each is reported unresponsive and not
    /// waited for any more (until it answers again, docs/MODEL.md §8.2).
    pub fn wait_ran_out(&mut self, missing: impl IntoIterator<Item = usize>, waited_s: f64) {
        for i in missing {
            self.agent_unresponsive(i, waited_s);
        }
    }
}
