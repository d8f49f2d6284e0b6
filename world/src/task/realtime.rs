//! Realtime: when a command acts (docs/MODEL.md §5.1). The world integrates step k, the span
//! [t_k, t_{k+1}] of CLOCK_MONOTONIC, once it woke at t_{k+1}; a command acts from its visible
//! instant, its publish stamp: a stamp before the step counts as its start; one after the
//! step's end but not after the world's drain (the world woke late) waits for the step it
//! belongs to; one later than the drain (a foreign publisher's clock is off) acts from the end of
//! the step. A command of another host arrives with its stamp already on this host's clock (the
//! importing bridge converted it with its offset estimate); its visible instant is that stamp,
//! but not before the newest input the command used was published ([`visible_stamp`]): on one
//! host a no-op, across hosts it keeps the estimate's error from letting a command act before
//! it could exist. The wall-clock wait is the process's; it tells the task when it drained.

use swarm_runtime::wire::msg::Command;

use super::{CommandOutcome, Plant, PlantError};

/// The wall-clock span of the step being integrated: [t_k, t_{k+1}] (ns of CLOCK_MONOTONIC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepSpan {
    pub start_ns: u64,
    pub end_ns: u64,
}

/// Where a realtime command acts ([`visibility`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Visibility {
    /// Inside the step being integrated, from wall time `at_ns` (in [start, end]).
    At { at_ns: u64 },
    /// In a later step: it became visible after this one ended (kept for its own step).
    Later,
}

/// The instant command `c` became visible as far as its stamps tell: its publish stamp, but not
/// before the newest input it used was published (causality; docs/MODEL.md §5.1).
pub fn visible_stamp(c: &Command) -> u64 {
    c.header.publish_time_ns.max(c.odom_publish_time_ns).max(c.nbr_publish_time_ns)
}

/// Where a command published at `stamp_ns` acts in step `span`, the world having drained its
/// subscribers at `drained_ns` (every stamp of a sample received is at most that, unless the
/// publisher's clock is off).
pub fn visibility(stamp_ns: u64, span: StepSpan, drained_ns: u64) -> Visibility {
    if (span.end_ns..=drained_ns).contains(&stamp_ns) {
        return Visibility::Later;
    }
    // a stamp in the future cannot be true: it acts from the end of this step
    let at_ns = if stamp_ns > drained_ns { span.end_ns } else { stamp_ns.max(span.start_ns) };
    Visibility::At { at_ns }
}

impl Plant<'_> {
    /// Realtime, at the end of the step `span`: robot `robot`'s commands, those kept from an
    /// earlier drain ([`Visibility::Later`]) first, then `received` (drained at `drained_ns`),
    /// in order. Each that acts in this step is taken as by [`Plant::command_at`], from its
    /// visible instant; `acted(c, at_ns)` is told of each applied (or stale) one, `at_ns` its
    /// actuation instant. The others are kept for their own step.
    pub fn take_realtime(
        &mut self,
        robot: usize,
        received: &[Command],
        span: StepSpan,
        drained_ns: u64,
        mut acted: impl FnMut(&Command, u64),
    ) -> Result<(), PlantError> {
        if robot >= self.deferred.len() {
            return Err(PlantError::NoSuchRobot { robot, robots: self.deferred.len() });
        }
        // (the two buffers swap: no allocation once they have grown)
        let earlier = std::mem::replace(&mut self.deferred[robot], std::mem::take(&mut self.deferred_spare));
        let mut result = Ok(());
        for c in earlier.iter().chain(received) {
            match visibility(visible_stamp(c), span, drained_ns) {
                Visibility::Later => self.deferred[robot].push(*c),
                Visibility::At { at_ns } if result.is_ok() => match self.command_at(robot, c, at_ns - span.start_ns) {
                    Ok(CommandOutcome::Applied | CommandOutcome::Stale) => acted(c, at_ns),
                    Ok(_) => {}
                    Err(e) => result = Err(e),
                },
                Visibility::At { .. } => {}
            }
        }
        self.deferred_spare = earlier;
        self.deferred_spare.clear();
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPAN: StepSpan = StepSpan { start_ns: 1_000_000, end_ns: 2_000_000 };

    #[test]
    fn a_command_acts_from_its_stamp_inside_the_step() {
        assert_eq!(visibility(1_400_000, SPAN, 2_050_000), Visibility::At { at_ns: 1_400_000 });
        assert_eq!(visibility(1_000_000, SPAN, 2_050_000), Visibility::At { at_ns: 1_000_000 });
    }

    #[test]
    fn a_stamp_before_the_step_counts_as_its_start() {
        assert_eq!(visibility(400_000, SPAN, 2_050_000), Visibility::At { at_ns: 1_000_000 });
        assert_eq!(visibility(0, SPAN, 2_050_000), Visibility::At { at_ns: 1_000_000 });
    }

    #[test]
    fn a_stamp_after_the_step_but_before_the_drain_waits_for_its_own_step() {
        assert_eq!(visibility(2_000_000, SPAN, 2_050_000), Visibility::Later, "the end belongs to the next step");
        assert_eq!(visibility(2_050_000, SPAN, 2_050_000), Visibility::Later);
        let next = StepSpan { start_ns: 2_000_000, end_ns: 3_000_000 };
        assert_eq!(visibility(2_050_000, next, 3_010_000), Visibility::At { at_ns: 2_050_000 });
    }

    #[test]
    fn a_command_is_not_visible_before_its_inputs() {
        let mut c = Command::default();
        (c.header.publish_time_ns, c.odom_publish_time_ns, c.nbr_publish_time_ns) = (1_300_000, 1_100_000, 1_200_000);
        assert_eq!(visible_stamp(&c), 1_300_000, "after its inputs: its stamp");
        c.header.publish_time_ns = 1_150_000; // a converted stamp a little early
        assert_eq!(visible_stamp(&c), 1_200_000);
        assert_eq!(visibility(visible_stamp(&c), SPAN, 2_050_000), Visibility::At { at_ns: 1_200_000 });
        c.nbr_publish_time_ns = 0;
        assert_eq!(visible_stamp(&c), 1_150_000);
    }

    #[test]
    fn a_stamp_later_than_the_drain_acts_from_the_end_of_the_step() {
        assert_eq!(visibility(2_050_001, SPAN, 2_050_000), Visibility::At { at_ns: 2_000_000 });
        assert_eq!(visibility(u64::MAX, SPAN, 2_050_000), Visibility::At { at_ns: 2_000_000 });
    }
}
