//! Preflight: what a run of M robots needs of this host (processes, open files, shared memory)
//! against the host's limits, checked before anything is spawned (docs/PERFORMANCE.md,
//! "Resources per robot"). The open-file limit is raised to its hard limit when the soft one is
//! too low (children inherit it); anything else that does not fit is refused with a message
//! that names the limit and the fix.

use swarm_runtime::ipc;

/// Open files of the launcher: its own (domain lock, run directory, iceoryx2 node, the run-info
/// publisher and truth subscriber). Measured 65 with 13 children, 245 with 103
/// (docs/PERFORMANCE.md, "Resources per robot").
pub const FDS_LAUNCHER_BASE: u64 = 64;
/// Open files of the launcher per child (stdin and stdout pipes, log file: 2 measured, 4 asked).
pub const FDS_PER_CHILD_LAUNCHER: u64 = 4;
/// Open files of the world that do not depend on M.
pub const FDS_WORLD_BASE: u64 = 64;
/// Open files of the world per robot (the busiest process: each robot's odometry publisher and
/// command subscriber, their data segments, management objects and wake-up sockets): measured
/// 256 at 10 robots and 2 236 at 100, i.e. 22 per robot; 24 asked.
pub const FDS_WORLD_PER_ROBOT: u64 = 24;
/// Tasks (threads) per child: an agent runs 3 threads, and the launcher one stdout reader per
/// child (measured); 5 asked.
pub const TASKS_PER_CHILD: u64 = 5;
/// Shared memory beyond the data segments ([`ipc::estimated_shm_bytes`]): the management
/// objects of services, ports and connections, ≈ 15 % at 100 robots; a quarter is asked for.
pub const SHM_MANAGEMENT_NUM: u64 = 5;
/// See [`SHM_MANAGEMENT_NUM`]: the estimate is multiplied by 5/4.
pub const SHM_MANAGEMENT_DEN: u64 = 4;

/// What this launcher's part of a run needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Need {
    /// Robots of the run (all hosts).
    pub robots: usize,
    /// Children this launcher spawns.
    pub children: usize,
    /// Whether the world (and the relative sensor) run here.
    pub world_here: bool,
}

impl Need {
    /// Open files the busiest process of this host needs (the launcher or the world).
    pub fn open_files(&self) -> u64 {
        let launcher = FDS_LAUNCHER_BASE + FDS_PER_CHILD_LAUNCHER * self.children as u64;
        let world = if self.world_here { FDS_WORLD_BASE + FDS_WORLD_PER_ROBOT * self.robots as u64 } else { 0 };
        launcher.max(world)
    }

    /// Tasks (threads of the children) the run adds to the user's.
    pub fn tasks(&self) -> u64 {
        TASKS_PER_CHILD * self.children as u64
    }

    /// Bytes of `/dev/shm` the run's services take (on an agents host of a split run counted the
    /// same: its agents and bridge open their robots' services there, to be safe).
    pub fn shm_bytes(&self) -> u64 {
        ipc::estimated_shm_bytes(self.robots) as u64 * SHM_MANAGEMENT_NUM / SHM_MANAGEMENT_DEN
    }
}

/// A limit of this host the run does not fit in.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    /// `ulimit -n` (RLIMIT_NOFILE): even the hard limit is below the need.
    #[error(
        "{robots} robots need about {need} open files per process, but the open-file limit is {soft} (hard limit {hard}): raise it before `swarm run`, e.g. `ulimit -n {suggest}` (as root, or raise `nofile` in /etc/security/limits.conf or LimitNOFILE= of the service), or run fewer robots"
    )]
    OpenFiles { robots: usize, need: u64, soft: u64, hard: u64, suggest: u64 },
    /// `ulimit -u` (RLIMIT_NPROC) of a user other than root.
    #[error(
        "{robots} robots need {need} more processes/threads, but the user runs {running} of at most {limit} (`ulimit -u`): raise it, e.g. `ulimit -u {suggest}` (or `nproc` in /etc/security/limits.conf), or run fewer robots"
    )]
    Processes { robots: usize, need: u64, running: u64, limit: u64, suggest: u64 },
    /// The kernel's task table (`kernel.pid_max`, `kernel.threads-max`).
    #[error(
        "{robots} robots need {need} more processes/threads, but the system runs {running} of at most {limit} ({which}): raise it, e.g. `sysctl -w {which}={suggest}`, or run fewer robots"
    )]
    SystemTasks { robots: usize, need: u64, running: u64, limit: u64, which: &'static str, suggest: u64 },
    /// `/dev/shm` has not enough space.
    #[error(
        "{robots} robots need about {need_mb} MB of shared memory, but /dev/shm has {free_mb} MB free (of {size_mb} MB): enlarge it (`mount -o remount,size=<bytes> /dev/shm`; Docker: `--shm-size`), free it, or run fewer robots"
    )]
    SharedMemory { robots: usize, need_mb: u64, free_mb: u64, size_mb: u64 },
}

/// The host's figures the check compares with (read by [`Host::read`]; tests build their own).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Host {
    /// RLIMIT_NOFILE soft and hard.
    pub nofile: (u64, u64),
    /// RLIMIT_NPROC soft limit, `None` if unlimited or not applicable (root).
    pub nproc: Option<u64>,
    /// Tasks (threads) the real user runs now.
    pub user_tasks: u64,
    /// Tasks of the whole system now.
    pub system_tasks: u64,
    /// `kernel.pid_max`, `kernel.threads-max`.
    pub pid_max: u64,
    pub threads_max: u64,
    /// `/dev/shm`: bytes free (for unprivileged users) and its size.
    pub shm_free: u64,
    pub shm_size: u64,
}

fn rlimit(resource: libc::__rlimit_resource_t) -> (u64, u64) {
    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct it is given.
    if unsafe { libc::getrlimit(resource, &mut r) } != 0 {
        return (u64::MAX, u64::MAX);
    }
    let f = |v: libc::rlim_t| if v == libc::RLIM_INFINITY { u64::MAX } else { v };
    (f(r.rlim_cur), f(r.rlim_max))
}

fn statvfs(path: &str) -> Option<(u64, u64)> {
    let c = std::ffi::CString::new(path).ok()?;
    // SAFETY: statvfs(3) fills the zeroed struct we own from a NUL-terminated path.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return None;
    }
    let frsize = st.f_frsize as u64;
    Some(((st.f_bavail as u64).saturating_mul(frsize), (st.f_blocks as u64).saturating_mul(frsize)))
}

impl Host {
    /// This host's figures now. What cannot be read counts as unlimited (the check is a
    /// preflight courtesy, not a guarantee).
    pub fn read() -> Host {
        // SAFETY: getuid/geteuid cannot fail.
        let (uid, euid) = unsafe { (libc::getuid(), libc::geteuid()) };
        let (nproc_soft, _) = rlimit(libc::RLIMIT_NPROC);
        // the kernel does not apply RLIMIT_NPROC to root
        let nproc = (euid != 0 && nproc_soft != u64::MAX).then_some(nproc_soft);
        let mut user_tasks = 0;
        if nproc.is_some() {
            if let Ok(all) = procfs::process::all_processes() {
                for p in all.flatten() {
                    if let Ok(st) = p.status() {
                        if st.ruid == uid {
                            user_tasks += st.threads;
                        }
                    }
                }
            }
        }
        use procfs::Current;
        let system_tasks = procfs::LoadAverage::current().map(|l| l.max as u64).unwrap_or(0);
        let known = |v: Option<u64>| v.unwrap_or(u64::MAX);
        let (shm_free, shm_size) = statvfs(ipc::SHM_DIR).unwrap_or((u64::MAX, u64::MAX));
        Host {
            nofile: rlimit(libc::RLIMIT_NOFILE),
            nproc,
            user_tasks,
            system_tasks,
            pid_max: known(procfs::sys::kernel::pid_max().ok().and_then(|v| u64::try_from(v).ok())),
            threads_max: known(procfs::sys::kernel::threads_max().ok().map(u64::from)),
            shm_free,
            shm_size,
        }
    }
}

/// A round figure above `need` to suggest.
fn suggest(need: u64) -> u64 {
    need.saturating_mul(2).checked_next_power_of_two().unwrap_or(u64::MAX)
}

/// Whether `more` tasks fit beside the `running` ones under `limit`; if not, the error `refuse`
/// makes of `running` and the limit to suggest.
fn tasks_fit(
    running: u64,
    more: u64,
    limit: u64,
    refuse: impl FnOnce(u64, u64) -> LimitError,
) -> Result<(), LimitError> {
    let total = running.saturating_add(more);
    if total > limit {
        return Err(refuse(running, suggest(total)));
    }
    Ok(())
}

/// Checks `need` against `host` (no side effects). Ok if it fits, or if only the soft open-file
/// limit is too low (then [`raise_open_files`] raises it).
pub fn check(need: &Need, host: &Host) -> Result<(), LimitError> {
    let robots = need.robots;
    let files = need.open_files();
    if host.nofile.1 < files {
        return Err(LimitError::OpenFiles {
            robots,
            need: files,
            soft: host.nofile.0,
            hard: host.nofile.1,
            suggest: suggest(files),
        });
    }
    let need_tasks = need.tasks();
    if let Some(limit) = host.nproc {
        tasks_fit(host.user_tasks, need_tasks, limit, |running, suggest| LimitError::Processes {
            robots,
            need: need_tasks,
            running,
            limit,
            suggest,
        })?;
    }
    for (which, limit) in [("kernel.pid_max", host.pid_max), ("kernel.threads-max", host.threads_max)] {
        tasks_fit(host.system_tasks, need_tasks, limit, |running, suggest| LimitError::SystemTasks {
            robots,
            need: need_tasks,
            running,
            limit,
            which,
            suggest,
        })?;
    }
    if host.shm_free < need.shm_bytes() {
        let mb = |b: u64| b.div_ceil(1 << 20);
        return Err(LimitError::SharedMemory {
            robots,
            need_mb: mb(need.shm_bytes()),
            free_mb: mb(host.shm_free),
            size_mb: mb(host.shm_size),
        });
    }
    Ok(())
}

/// Raises the soft open-file limit of this process (and so of every child it spawns) to what
/// `need` asks for, within the hard limit; [`check`] has made sure the hard limit suffices.
pub fn raise_open_files(need: &Need, host: &Host) {
    let want = need.open_files();
    if host.nofile.0 >= want {
        return;
    }
    let r = libc::rlimit { rlim_cur: want.min(host.nofile.1) as libc::rlim_t, rlim_max: host.nofile.1 as libc::rlim_t };
    // SAFETY: setrlimit reads the struct it is given; lowering nothing, raising within the hard limit.
    unsafe {
        libc::setrlimit(libc::RLIMIT_NOFILE, &r);
    }
}

/// Preflight of this host: reads it, checks `need`, raises the soft open-file limit if needed.
pub fn preflight(need: &Need) -> Result<(), LimitError> {
    let host = Host::read();
    check(need, &host)?;
    raise_open_files(need, &host);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roomy() -> Host {
        Host {
            nofile: (1024, 1 << 20),
            nproc: Some(100_000),
            user_tasks: 100,
            system_tasks: 300,
            pid_max: 32768,
            threads_max: 100_000,
            shm_free: 8 << 30,
            shm_size: 8 << 30,
        }
    }

    fn run(robots: usize) -> Need {
        Need { robots, children: robots + 3, world_here: true }
    }

    #[test]
    fn a_roomy_host_fits_a_thousand_robots() {
        assert_eq!(check(&run(1000), &roomy()), Ok(()));
    }

    #[test]
    fn a_low_hard_open_file_limit_is_refused_with_the_fix() {
        let host = Host { nofile: (64, 64), ..roomy() };
        let e = check(&run(10), &host).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, LimitError::OpenFiles { soft: 64, hard: 64, .. }), "{msg}");
        assert!(msg.contains("ulimit -n"), "{msg}");
        // a low soft limit alone is raised, not refused
        assert_eq!(check(&run(10), &Host { nofile: (64, 4096), ..roomy() }), Ok(()));
    }

    #[test]
    fn the_need_grows_with_the_robots() {
        assert!(run(1000).open_files() > run(100).open_files());
        assert!(run(1000).open_files() > 1024, "1000 robots exceed the common default of 1024");
        assert!(run(1000).shm_bytes() > run(10).shm_bytes());
    }

    #[test]
    fn processes_and_shared_memory_are_checked() {
        let host = Host { nproc: Some(200), user_tasks: 150, ..roomy() };
        assert!(matches!(check(&run(100), &host), Err(LimitError::Processes { .. })));
        // root: no RLIMIT_NPROC
        assert_eq!(check(&run(100), &Host { nproc: None, user_tasks: 150, ..roomy() }), Ok(()));
        let host = Host { system_tasks: 32700, ..roomy() };
        assert!(matches!(check(&run(100), &host), Err(LimitError::SystemTasks { which: "kernel.pid_max", .. })));
        // both task checks name what runs, the limit and a round figure above the total
        let host = Host { nproc: Some(200), user_tasks: 150, ..roomy() };
        let want = LimitError::Processes { robots: 100, need: 515, running: 150, limit: 200, suggest: 2048 };
        assert_eq!(check(&run(100), &host), Err(want));
        let host = Host { threads_max: 1000, system_tasks: 700, ..roomy() };
        let e = check(&run(100), &host).unwrap_err();
        let want = LimitError::SystemTasks {
            robots: 100,
            need: 515,
            running: 700,
            limit: 1000,
            which: "kernel.threads-max",
            suggest: 4096,
        };
        assert_eq!(e, want);
        assert!(e.to_string().contains("sysctl -w kernel.threads-max=4096"), "{e}");
        assert_eq!(suggest(u64::MAX), u64::MAX, "no overflow");
        let host = Host { shm_free: 1 << 20, shm_size: 64 << 20, ..roomy() };
        let msg = check(&run(100), &host).unwrap_err().to_string();
        assert!(msg.contains("/dev/shm") && msg.contains("--shm-size"), "{msg}");
    }
}
