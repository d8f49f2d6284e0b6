//! The world's guard on commands (docs/MODEL.md §8.7): a command crosses a process boundary, so
//! the world checks it like every other input before the plant sees it. A rejected command is
//! counted per robot and reason and never applied; the robot stays on its last good command
//! (which keeps ageing), then on the watchdog's fallback.

use swarm_runtime::model::counters::CommandRejections;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;
use swarm_runtime::wire::msg::{Command, FLAG_NO_COMMAND};

/// Why the world rejected a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CommandRejection {
    /// a_c is not finite (NaN, ±inf).
    NonFinite,
    /// |a_c| is above the scenario's a_max (`watchdog.a_max_mps2`).
    TooLarge,
    /// Stamped for a tick that does not exist: off the control-tick grid, ahead of the world's
    /// clock, or (lock-step, a robot the world waits for) not the current tick.
    WrongTick,
    /// Published by a process other than the one the launcher registered for the robot (its
    /// agent, the declared outside publisher, or the agent's restart): a stranger that took the
    /// command slot after its owner died. Found by the world's subscriber, not by [`CommandCheck`].
    Unauthorised,
}

impl CommandRejection {
    /// Every reason, in the order of [`CommandRejections`].
    pub const ALL: [CommandRejection; 4] = [Self::NonFinite, Self::TooLarge, Self::WrongTick, Self::Unauthorised];

    /// The reason as `stats.json` and `events.json` name it.
    pub fn key(self) -> &'static str {
        match self {
            Self::NonFinite => "nonfinite",
            Self::TooLarge => "too_large",
            Self::WrongTick => "wrong_tick",
            Self::Unauthorised => "unauthorised",
        }
    }

    /// Counts one rejection for this reason into `c`; returns the reason's count now.
    pub fn count(self, c: &mut CommandRejections) -> u64 {
        c.total += 1;
        let n = match self {
            Self::NonFinite => &mut c.nonfinite,
            Self::TooLarge => &mut c.too_large,
            Self::WrongTick => &mut c.wrong_tick,
            Self::Unauthorised => &mut c.unauthorised,
        };
        *n += 1;
        *n
    }
}

/// The checks and their bounds, from the scenario.
#[derive(Debug, Clone, Copy)]
pub struct CommandCheck {
    /// a_max (m/s²).
    a_max: f64,
    /// Control period (ns): every tick is a multiple of it.
    period_ns: u64,
    /// How far ahead of the world's clock a command's tick may be (ns): 0 in lock-step (the
    /// world is the clock), one control period in realtime (an agent acts on the inputs of tick t
    /// once the world has published them, so a later tick is not yet known).
    ahead_ns: u64,
    lockstep: bool,
}

impl CommandCheck {
    /// The checks of scenario `sc` in lock-step or realtime.
    pub fn new(sc: &Scenario, stepping: Stepping) -> Self {
        let lockstep = stepping.is_lockstep();
        let period_ns = sc.timing.control_period_ns();
        Self {
            a_max: sc.watchdog.a_max_mps2,
            period_ns: period_ns.max(1),
            ahead_ns: if lockstep { 0 } else { period_ns },
            lockstep,
        }
    }

    /// Checks command `c` at world time `now_ns`; `awaited`: lock-step waits for this robot's
    /// answer to the current tick. A `FLAG_NO_COMMAND` command's a_c is not used, so only its
    /// tick is checked. Returns why it is rejected, and a one-line detail.
    pub fn check(&self, c: &Command, now_ns: u64, awaited: bool) -> Result<(), (CommandRejection, String)> {
        let t = c.header.sample_time_ns;
        if self.lockstep && awaited && t != now_ns {
            let d = format!("answered t = {t} ns for the current tick t = {now_ns} ns");
            return Err((CommandRejection::WrongTick, d));
        }
        if !t.is_multiple_of(self.period_ns) {
            let d = format!("t = {t} ns is not a control tick (a multiple of {} ns)", self.period_ns);
            return Err((CommandRejection::WrongTick, d));
        }
        if t > now_ns.saturating_add(self.ahead_ns) {
            let d = format!("t = {t} ns is ahead of the world's time {now_ns} ns");
            return Err((CommandRejection::WrongTick, d));
        }
        if c.flags & FLAG_NO_COMMAND != 0 {
            return Ok(());
        }
        let [x, y] = c.a_c;
        if !(x.is_finite() && y.is_finite()) {
            return Err((CommandRejection::NonFinite, format!("a_c = [{x}, {y}]")));
        }
        let norm = x.hypot(y);
        if norm > self.a_max {
            let d = format!("|a_c| = {norm:.6e} m/s² > a_max = {} m/s²", self.a_max);
            return Err((CommandRejection::TooLarge, d));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_runtime::wire::msg::Header;

    fn cmd(t: u64, a: [f64; 2]) -> Command {
        Command { header: Header { sample_time_ns: t, ..Default::default() }, a_c: a, ..Default::default() }
    }

    #[test]
    fn each_reason_is_found() {
        let sc = Scenario::paper_sim();
        let tick = 20_000_000;
        let ls = CommandCheck::new(&sc, Stepping::Lockstep);
        let rt = CommandCheck::new(&sc, Stepping::Realtime);
        let reason = |k: &CommandCheck, c: &Command, awaited| k.check(c, 2 * tick, awaited).err().map(|e| e.0);
        use CommandRejection::*;
        for (c, awaited, want_ls, want_rt) in [
            (cmd(2 * tick, [1.0, -2.0]), true, None, None),
            (cmd(2 * tick, [f64::NAN, 0.0]), true, Some(NonFinite), Some(NonFinite)),
            (cmd(2 * tick, [0.0, f64::NEG_INFINITY]), true, Some(NonFinite), Some(NonFinite)),
            (cmd(2 * tick, [800.0, 800.0]), true, Some(TooLarge), Some(TooLarge)),
            (cmd(2 * tick, [1000.0, 0.0]), true, None, None),
            (cmd(2 * tick + 1, [0.0; 2]), true, Some(WrongTick), Some(WrongTick)),
            (cmd(tick, [0.0; 2]), true, Some(WrongTick), None),
            (cmd(tick, [0.0; 2]), false, None, None),
            (cmd(3 * tick, [0.0; 2]), false, Some(WrongTick), None),
            (cmd(4 * tick, [0.0; 2]), false, Some(WrongTick), Some(WrongTick)),
            (cmd(u64::MAX, [0.0; 2]), false, Some(WrongTick), Some(WrongTick)),
        ] {
            assert_eq!(reason(&ls, &c, awaited), want_ls, "lockstep {c:?}");
            assert_eq!(reason(&rt, &c, awaited), want_rt, "realtime {c:?}");
        }
        let mut none = cmd(2 * tick, [f64::NAN; 2]);
        none.flags = FLAG_NO_COMMAND;
        assert_eq!(ls.check(&none, 2 * tick, true), Ok(()));
    }
}
