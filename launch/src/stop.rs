//! Stopping the children: `stop` on stdin, SIGTERM, SIGKILL after the grace; the recorder last.

use std::time::{Duration, Instant};

use super::child::{send_stop, Proc};
use super::RECORDER;

/// Stops every child, the recorder last: it then has every sample the others published.
pub(super) fn stop_all(procs: &mut [Proc], grace: Duration) {
    stop_some(procs, grace, |p| p.name != RECORDER);
    stop_some(procs, grace, |p| p.name == RECORDER);
}

fn signal(p: &Proc, sig: i32) {
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(p.child.id() as i32, sig) };
}

fn stop_some(procs: &mut [Proc], grace: Duration, which: impl Fn(&Proc) -> bool) {
    // a child still waiting for its `Start` frame sees end of input and exits at once; a running
    // one reads `stop` first, so it knows the launcher is not gone
    for p in procs.iter_mut().filter(|p| which(p)) {
        if let Some(s) = p.stdin.take() {
            send_stop(s);
        }
    }
    // world first, so it can finish its summary while the others still run
    for p in procs.iter().filter(|p| p.status.is_none() && which(p)) {
        signal(p, libc::SIGTERM);
    }
    wait_or_kill(procs, grace, &which);
    for p in procs.iter_mut().filter(|p| which(p)) {
        p.stdin = None;
        if p.status.is_none() {
            p.status = p.child.wait().ok();
        }
    }
}

/// The longest a stop waits in all, in graces: a swarm whose children keep exiting gets up to
/// this many, one after each child reaped.
const MAX_GRACES: u32 = 10;

/// Reaps the chosen children as they exit; SIGKILL for those still alive after `grace` without
/// any of them exiting (or after [`MAX_GRACES`] graces in all): on two cores 128 agents writing
/// their statistics take longer than one grace to exit, and each one killed loses its figures.
fn wait_or_kill(procs: &mut [Proc], grace: Duration, which: &impl Fn(&Proc) -> bool) {
    let began = Instant::now();
    let mut deadline = began + grace;
    loop {
        let mut alive = false;
        for p in procs.iter_mut().filter(|p| which(p)) {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(st)) => {
                        p.status = Some(st);
                        deadline = (Instant::now() + grace).min(began + grace * MAX_GRACES);
                    }
                    Ok(None) => alive = true,
                    Err(_) => {}
                }
            }
        }
        if !alive {
            return;
        }
        if Instant::now() > deadline {
            for p in procs.iter_mut().filter(|p| which(p)) {
                if p.status.is_none() {
                    eprintln!("swarm: {} did not stop within {:?} of the last exit; killing it", p.name, grace);
                    signal(p, libc::SIGKILL);
                    p.status = p.child.wait().ok();
                }
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::child::Role;
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};

    /// A child that exits `exit_after_s` after SIGTERM (never: it ignores it).
    fn child(k: usize, exit_after_s: Option<f64>) -> Proc {
        let on_term = exit_after_s.map_or("''".to_string(), |s| format!("'sleep {s}; exit 0'"));
        let script = format!("trap {on_term} TERM; echo up; while :; do sleep 0.05; done");
        let mut c = Command::new("sh").args(["-c", &script]).stdout(Stdio::piped()).spawn().unwrap();
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(c.stdout.take().unwrap()), &mut line).unwrap();
        assert_eq!(line, "up\n", "the trap is set");
        Proc {
            name: format!("robot_agent-{k}"),
            role: Role::Agent(k),
            child: c,
            stdin: None,
            status: None,
            log: std::path::PathBuf::new(),
            generation: 0,
            restarts: 0,
            pending_since: None,
        }
    }

    #[test]
    fn children_that_keep_exiting_are_waited_for_a_stuck_one_is_killed() {
        // one after the other, 0.4 s apart: 1.6 s in all, more than the 1.2 s grace, but never
        // 1.2 s without an exit
        let mut procs: Vec<Proc> = (0..4).map(|k| child(k, Some(0.4 * (k + 1) as f64))).collect();
        procs.push(child(4, None));
        stop_some(&mut procs, Duration::from_millis(1200), |_| true);
        for p in &procs[..4] {
            assert_eq!(p.status.unwrap().code(), Some(0), "{} was waited for", p.name);
        }
        assert_eq!(procs[4].status.unwrap().signal(), Some(libc::SIGKILL), "the stuck one is killed");
    }
}
