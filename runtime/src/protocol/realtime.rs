//! Real-time settings of a process binary, as a lab would use them (`swarm run --rt-priority N
//! --cpus LIST`; the launcher passes each child its share as the hidden child flags
//! `--rt-priority N` and `--cpus LIST`):
//!
//! * `--rt-priority N`: the process runs under SCHED_FIFO at priority N (1..=99) and locks every
//!   page it has and will map in memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`), so no page fault
//!   or time-sharing decision delays its loop;
//! * `--cpus LIST`: the process may run only on these CPUs (its affinity mask).
//!
//! A process applies them itself at its very start ([`apply`]), before its node, its ports and
//! its threads exist, so every thread it creates later inherits the policy and the mask. When the
//! system refuses, the error says what to do (root, capabilities, limits.conf).

use std::fmt;
use std::str::FromStr;

/// The SCHED_FIFO priorities Linux accepts.
pub const RT_PRIORITIES: std::ops::RangeInclusive<u8> = 1..=99;

/// The highest CPU number a list may name (the size of glibc's `cpu_set_t`).
pub const MAX_CPUS: usize = 1024;

/// A list of CPUs in the order given (`0`, `0,2`, `1-3`, `0,2-3`): no CPU twice.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CpuList(pub Vec<usize>);

/// Why a real-time setting is invalid or was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RtError {
    /// `--cpus` does not parse.
    #[error("--cpus `{list}`: {why} (a list such as 0, 0,1 or 0-3)")]
    BadCpus { list: String, why: String },
    /// `--rt-priority` is out of range.
    #[error("--rt-priority `{0}`: must be a number in {min}..={max} (SCHED_FIFO priorities)", min = RT_PRIORITIES.start(), max = RT_PRIORITIES.end())]
    BadPriority(String),
    /// A CPU of `--cpus` is not one this process may use.
    #[error("--cpus {cpus}: CPU {cpu} is not available here (this process may run on CPUs {available})")]
    UnavailableCpu { cpus: String, cpu: usize, available: String },
    /// `sched_setaffinity` failed.
    #[error("--cpus {cpus}: sched_setaffinity failed: {error}")]
    Affinity { cpus: String, error: String },
    /// SCHED_FIFO was refused for lack of privilege.
    #[error(
        "--rt-priority {priority}: SCHED_FIFO is not permitted (EPERM; RLIMIT_RTPRIO is {rlimit}): run as root, give \
         the binaries CAP_SYS_NICE (sudo setcap cap_sys_nice,cap_ipc_lock+ep target/release/world \
         target/release/relative_sensor), or allow real-time priorities to your user (`@realtime - rtprio 99` and \
         `@realtime - memlock unlimited` in /etc/security/limits.conf, then log in again); or run without --rt-priority"
    )]
    FifoNotPermitted { priority: u8, rlimit: String },
    /// `sched_setscheduler` failed otherwise.
    #[error("--rt-priority {priority}: sched_setscheduler(SCHED_FIFO) failed: {error}")]
    Sched { priority: u8, error: String },
    /// `mlockall` failed.
    #[error(
        "--rt-priority: mlockall(MCL_CURRENT | MCL_FUTURE) failed: {error} (the memory-lock limit RLIMIT_MEMLOCK is \
         {rlimit}): run as root, give the binaries CAP_IPC_LOCK (sudo setcap cap_sys_nice,cap_ipc_lock+ep …), or \
         raise the limit (`@realtime - memlock unlimited` in /etc/security/limits.conf, or `ulimit -l unlimited`)"
    )]
    Mlock { error: String, rlimit: String },
}

impl FromStr for CpuList {
    type Err = RtError;

    fn from_str(s: &str) -> Result<Self, RtError> {
        let bad = |why: String| RtError::BadCpus { list: s.to_string(), why };
        let num = |t: &str| -> Result<usize, RtError> {
            let n: usize = t.trim().parse().map_err(|_| bad(format!("`{}` is not a CPU number", t.trim())))?;
            if n >= MAX_CPUS {
                return Err(bad(format!("CPU {n} is beyond the last possible CPU {}", MAX_CPUS - 1)));
            }
            Ok(n)
        };
        let mut out: Vec<usize> = Vec::new();
        for part in s.split(',') {
            let (a, b) = match part.split_once('-') {
                Some((a, b)) => (num(a)?, num(b)?),
                None => (num(part)?, num(part)?),
            };
            if b < a {
                return Err(bad(format!("range {} runs backwards", part.trim())));
            }
            for c in a..=b {
                if out.contains(&c) {
                    return Err(bad(format!("CPU {c} is listed twice")));
                }
                out.push(c);
            }
        }
        Ok(CpuList(out))
    }
}

impl fmt::Display for CpuList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s: Vec<String> = self.0.iter().map(usize::to_string).collect();
        f.write_str(&s.join(","))
    }
}

/// A checked `--rt-priority` value (clap value parser).
pub fn parse_priority(s: &str) -> Result<u8, RtError> {
    let n: Option<u8> = s.trim().parse().ok();
    n.filter(|p| RT_PRIORITIES.contains(p)).ok_or_else(|| RtError::BadPriority(s.to_string()))
}

#[cfg(feature = "ipc")]
pub use sys::{allowed_cpus, apply, check_cpus, scheduler_of, Applied};

#[cfg(feature = "ipc")]
mod sys {
    use super::{CpuList, RtError, MAX_CPUS};

    /// What [`apply`] did, for the process's log.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct Applied {
        pub priority: Option<u8>,
        pub cpus: Option<CpuList>,
    }

    impl std::fmt::Display for Applied {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            let mut parts = Vec::new();
            if let Some(p) = self.priority {
                parts.push(format!("SCHED_FIFO priority {p}, memory locked"));
            }
            if let Some(c) = &self.cpus {
                parts.push(format!("on CPU {c}"));
            }
            f.write_str(&parts.join(", "))
        }
    }

    fn errno() -> std::io::Error {
        std::io::Error::last_os_error()
    }

    /// A resource limit as text (`unlimited`, `0`, `8192 kB`).
    fn rlimit(resource: libc::__rlimit_resource_t, kib: bool) -> String {
        let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        // SAFETY: getrlimit writes the struct it is given.
        if unsafe { libc::getrlimit(resource, &mut r) } != 0 {
            return "unknown".into();
        }
        match r.rlim_cur {
            libc::RLIM_INFINITY => "unlimited".into(),
            n if kib => format!("{} kB", n / 1024),
            n => n.to_string(),
        }
    }

    /// The CPUs `pid` (0: this thread) may run on.
    fn affinity_of(pid: libc::pid_t) -> std::io::Result<Vec<usize>> {
        // SAFETY: cpu_set_t is plain data; sched_getaffinity fills it.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if libc::sched_getaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
                return Err(errno());
            }
            Ok((0..MAX_CPUS).filter(|&c| libc::CPU_ISSET(c, &set)).collect())
        }
    }

    /// The CPUs this process may run on (its affinity mask, within its cgroup's cpuset).
    pub fn allowed_cpus() -> Vec<usize> {
        affinity_of(0).unwrap_or_default()
    }

    /// Every CPU of `cpus` is one this process may run on (children inherit its mask).
    pub fn check_cpus(cpus: &CpuList) -> Result<(), RtError> {
        let allowed = allowed_cpus();
        match cpus.0.iter().find(|c| !allowed.contains(c)) {
            Some(&cpu) => {
                Err(RtError::UnavailableCpu { cpus: cpus.to_string(), cpu, available: CpuList(allowed).to_string() })
            }
            None => Ok(()),
        }
    }

    /// The scheduling policy, priority and CPUs of process `pid` (for checks and reports).
    pub fn scheduler_of(pid: u32) -> std::io::Result<(i32, i32, Vec<usize>)> {
        let pid = pid as libc::pid_t;
        // SAFETY: plain queries about another process.
        unsafe {
            let policy = libc::sched_getscheduler(pid);
            if policy < 0 {
                return Err(errno());
            }
            let mut p = libc::sched_param { sched_priority: 0 };
            if libc::sched_getparam(pid, &mut p) != 0 {
                return Err(errno());
            }
            Ok((policy, p.sched_priority, affinity_of(pid)?))
        }
    }

    fn set_affinity(cpus: &CpuList) -> Result<(), RtError> {
        check_cpus(cpus)?;
        // SAFETY: cpu_set_t is plain data; the CPUs are < CPU_SETSIZE (checked when parsed).
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in &cpus.0 {
                libc::CPU_SET(c, &mut set);
            }
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(RtError::Affinity { cpus: cpus.to_string(), error: errno().to_string() });
            }
        }
        Ok(())
    }

    fn set_fifo(priority: u8) -> Result<(), RtError> {
        let p = libc::sched_param { sched_priority: priority as i32 };
        // SAFETY: sets this thread's policy; every thread created later inherits it.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) } != 0 {
            let e = errno();
            if e.raw_os_error() == Some(libc::EPERM) {
                return Err(RtError::FifoNotPermitted { priority, rlimit: rlimit(libc::RLIMIT_RTPRIO, false) });
            }
            return Err(RtError::Sched { priority, error: e.to_string() });
        }
        Ok(())
    }

    fn lock_memory() -> Result<(), RtError> {
        // SAFETY: locks this process's pages; no memory is touched.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            return Err(RtError::Mlock { error: errno().to_string(), rlimit: rlimit(libc::RLIMIT_MEMLOCK, true) });
        }
        Ok(())
    }

    /// Applies the settings to this process: the CPUs first, then SCHED_FIFO at `priority` and
    /// `mlockall`. Call it first thing in `main`'s node, before any thread is created.
    pub fn apply(priority: Option<u8>, cpus: Option<&CpuList>) -> Result<Applied, RtError> {
        if let Some(c) = cpus {
            set_affinity(c)?;
        }
        if let Some(p) = priority {
            set_fifo(p)?;
            lock_memory()?;
        }
        Ok(Applied { priority, cpus: cpus.cloned() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_and_bad_ones_say_why() {
        assert_eq!("0".parse::<CpuList>().unwrap().0, vec![0]);
        assert_eq!("2,0".parse::<CpuList>().unwrap().0, vec![2, 0], "the order given");
        assert_eq!("0,2-4".parse::<CpuList>().unwrap().0, vec![0, 2, 3, 4]);
        assert_eq!("0,2-4".parse::<CpuList>().unwrap().to_string(), "0,2,3,4");
        for (bad, why) in [
            ("", "`` is not a CPU number"),
            ("a", "`a` is not a CPU number"),
            ("-1", "`` is not a CPU number"),
            ("3-1", "range 3-1 runs backwards"),
            ("0,0", "CPU 0 is listed twice"),
            ("1,0-2", "CPU 1 is listed twice"),
            ("1024", "CPU 1024 is beyond the last possible CPU 1023"),
        ] {
            let e = bad.parse::<CpuList>().unwrap_err().to_string();
            assert!(e.contains(why) && e.starts_with(&format!("--cpus `{bad}`")), "{bad}: {e}");
        }
    }

    #[test]
    fn priorities_are_those_of_sched_fifo() {
        assert_eq!(parse_priority("1"), Ok(1));
        assert_eq!(parse_priority("99"), Ok(99));
        for bad in ["0", "100", "-5", "256"] {
            let e = parse_priority(bad).unwrap_err().to_string();
            assert_eq!(e, format!("--rt-priority `{bad}`: must be a number in 1..=99 (SCHED_FIFO priorities)"));
        }
        assert!(parse_priority("x").is_err());
    }
}
