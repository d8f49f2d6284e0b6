//! The world's command watchdog.

use super::*;

/// The world's command timeout and fallback, per robot.
///
/// Ages are measured in simulated time against the sample time of the newest command (the
/// control tick it is for, `Command::header.sample_time_ns`), in both modes, so realtime and
/// lockstep mean the same thing. Initially every robot counts as commanded at t = 0.
#[derive(Debug, Clone)]
pub struct CommandWatchdog {
    timeout_ns: u64,
    fallback: Fallback,
    k_v: f64,
    period_s: f64,
    last_ns: Vec<u64>,
    engaged: Vec<bool>,
    /// Set by [`CommandWatchdog::agent_died`]: the next command counts as resumed.
    orphaned: Vec<bool>,
    counters: FaultCounters,
}

impl CommandWatchdog {
    /// A watchdog for `robots` robots; `k_v` is the controller's velocity gain (brake).
    pub fn new(spec: &WatchdogSpec, timing: &Timing, k_v: f64, robots: usize) -> Self {
        let period_ns = timing.control_period_ns();
        Self {
            timeout_ns: period_ns * spec.command_timeout_periods.max(1) as u64,
            fallback: spec.fallback,
            k_v,
            period_s: timing.control_period_s,
            last_ns: vec![0; robots],
            engaged: vec![false; robots],
            orphaned: vec![false; robots],
            counters: FaultCounters::default(),
        }
    }

    /// A command of robot `i` for control tick `sample_ns` (its `header.sample_time_ns`) arrived at
    /// world time `now_ns`. Returns whether the world applies it (it is not older than the newest
    /// applied one). Ends the fallback (event `command_resumed`).
    pub fn command(&mut self, i: usize, sample_ns: u64, now_ns: u64, events: &mut Vec<FaultEvent>) -> bool {
        let sample = sample_ns.min(now_ns);
        if sample < self.last_ns[i] {
            return false;
        }
        let waiting = self.engaged[i] || self.orphaned[i];
        if waiting && now_ns.saturating_sub(sample) >= self.timeout_ns {
            // a command already a timeout old (e.g. the first of an agent that was frozen while
            // the world went on) is as good as none: it does not end the fallback
            return false;
        }
        if waiting {
            let gap = (now_ns.saturating_sub(self.last_ns[i])) as f64 * 1e-9;
            let why = if self.engaged[i] { "fallback ended" } else { "new agent" };
            events.push(FaultEvent::at(
                now_ns,
                Some(i),
                FaultKind::CommandResumed,
                format!("{why}; {gap:.3} s after the previous command"),
            ));
            self.counters.commands_resumed += 1;
            self.engaged[i] = false;
            self.orphaned[i] = false;
        }
        self.last_ns[i] = sample;
        true
    }

    /// The launcher reported robot `i`'s agent dead: its next command counts as resumed.
    pub fn agent_died(&mut self, i: usize) {
        if i < self.orphaned.len() {
            self.orphaned[i] = true;
        }
    }

    /// At world time `now_ns`: engages the fallback of every active robot whose newest command is
    /// a timeout old (event `fallback`) and counts the robot-steps under fallback.
    pub fn check(&mut self, now_ns: u64, active: impl Fn(usize) -> bool, events: &mut Vec<FaultEvent>) {
        for i in 0..self.last_ns.len() {
            if !active(i) {
                continue;
            }
            if !self.engaged[i] && now_ns.saturating_sub(self.last_ns[i]) >= self.timeout_ns {
                self.engaged[i] = true;
                self.counters.fallbacks += 1;
                let periods = self.timeout_ns as f64 * 1e-9 / self.period_s;
                events.push(FaultEvent::at(
                    now_ns,
                    Some(i),
                    FaultKind::Fallback,
                    format!(
                        "{}: no command for {periods:.0} control periods (newest from t = {:.3} s)",
                        self.fallback.as_str(),
                        self.last_ns[i] as f64 * 1e-9
                    ),
                ));
            }
            if self.engaged[i] {
                self.counters.fallback_steps += 1;
            }
        }
    }

    /// Is robot `i` under the fallback?
    pub fn engaged(&self, i: usize) -> bool {
        self.engaged[i]
    }

    /// Sample time of robot `i`'s newest applied command (ns).
    pub fn last_command_ns(&self, i: usize) -> u64 {
        self.last_ns[i]
    }

    /// The acceleration the fallback applies to a robot of true velocity `v` (m/s); `None` for
    /// [`Fallback::Hold`] (the held command stays).
    pub fn fallback_accel(&self, v: [f64; 2]) -> Option<[f64; 2]> {
        match self.fallback {
            Fallback::Brake => Some([-self.k_v * v[0], -self.k_v * v[1]]),
            Fallback::Coast => Some([0.0, 0.0]),
            Fallback::Hold => None,
        }
    }

    /// Counters so far (fallbacks, fallback steps, resumed).
    pub fn counters(&self) -> &FaultCounters {
        &self.counters
    }
}
