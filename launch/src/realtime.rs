//! Real-time settings of a launch (`swarm run --rt-priority N --cpus LIST`) and which child gets
//! which share of them, as the hidden child flags `--rt-priority N` / `--cpus LIST` that each
//! process applies at its start ([`swarm_runtime::protocol::realtime`]):
//!
//! | child | `--rt-priority N` | `--cpus LIST` = c0,c1,c2,… |
//! |---|---|---|
//! | world | SCHED_FIFO N + mlockall | c0 |
//! | relative_sensor | SCHED_FIFO N + mlockall | c1 (c0 if the list has one CPU) |
//! | robot_agent-i | — (time-shared) | c2,c3,… if the list has three or more CPUs, else not pinned |
//! | recorder, bridge | — | not pinned |

use swarm_runtime::protocol::realtime::{self, CpuList, RtError};

use super::child::Role;

/// The real-time settings of a launch (none by default).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealTime {
    /// SCHED_FIFO priority (with `mlockall`) of the world and the relative sensor.
    pub priority: Option<u8>,
    /// The CPUs of the run: world, sensor, then the agents' (see the module's table).
    pub cpus: Option<CpuList>,
}

impl RealTime {
    /// Every CPU of the list is one the launcher (and so its children) may run on.
    pub fn check(&self) -> Result<(), RtError> {
        match &self.cpus {
            Some(c) => realtime::check_cpus(c),
            None => Ok(()),
        }
    }

    /// The CPUs of `role` (the module's table).
    fn cpus_of(&self, role: Role) -> Option<CpuList> {
        let c = &self.cpus.as_ref()?.0;
        match role {
            Role::World => c.first().map(|&x| CpuList(vec![x])),
            Role::Sensor => c.get(1).or(c.first()).map(|&x| CpuList(vec![x])),
            Role::Agent(_) if c.len() > 2 => Some(CpuList(c[2..].to_vec())),
            _ => None,
        }
    }

    /// The child flags of `role`.
    pub(super) fn child_flags(&self, role: Role) -> Vec<String> {
        let mut out = Vec::new();
        if let (Some(p), Role::World | Role::Sensor) = (self.priority, role) {
            out.extend(["--rt-priority".to_string(), p.to_string()]);
        }
        if let Some(c) = self.cpus_of(role) {
            out.extend(["--cpus".to_string(), c.to_string()]);
        }
        out
    }
}

impl std::fmt::Display for RealTime {
    /// `none`, or e.g. `SCHED_FIFO 10 + mlockall for world and relative_sensor; --cpus 0,1`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        if let Some(p) = self.priority {
            parts.push(format!("SCHED_FIFO {p} + mlockall for world and relative_sensor"));
        }
        if let Some(c) = &self.cpus {
            parts.push(format!("--cpus {c}"));
        }
        f.write_str(if parts.is_empty() { "none" } else { "" })?;
        f.write_str(&parts.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flags(rt: &RealTime, role: Role) -> String {
        rt.child_flags(role).join(" ")
    }

    #[test]
    fn world_and_sensor_get_the_priority_and_the_first_cpus() {
        let none = RealTime::default();
        for r in [Role::World, Role::Sensor, Role::Agent(0), Role::Recorder] {
            assert_eq!(flags(&none, r), "");
        }
        let one = RealTime { priority: Some(10), cpus: Some(CpuList(vec![1])) };
        assert_eq!(flags(&one, Role::World), "--rt-priority 10 --cpus 1");
        assert_eq!(flags(&one, Role::Sensor), "--rt-priority 10 --cpus 1");
        assert_eq!(flags(&one, Role::Agent(3)), "");
        assert_eq!(flags(&one, Role::Recorder), "");
        let four = RealTime { priority: None, cpus: Some(CpuList(vec![3, 2, 0, 1])) };
        assert_eq!(flags(&four, Role::World), "--cpus 3");
        assert_eq!(flags(&four, Role::Sensor), "--cpus 2");
        assert_eq!(flags(&four, Role::Agent(0)), "--cpus 0,1");
        assert_eq!(flags(&four, Role::Bridge), "");
    }
}
