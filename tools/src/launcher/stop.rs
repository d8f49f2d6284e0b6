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

/// Reaps the chosen children as they exit; SIGKILL for those still alive after `grace`.
fn wait_or_kill(procs: &mut [Proc], grace: Duration, which: &impl Fn(&Proc) -> bool) {
    let deadline = Instant::now() + grace;
    loop {
        let mut alive = false;
        for p in procs.iter_mut().filter(|p| which(p)) {
            if p.status.is_none() {
                match p.child.try_wait() {
                    Ok(Some(st)) => p.status = Some(st),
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
                    eprintln!("swarm: {} did not stop within {:?}; killing it", p.name, grace);
                    signal(p, libc::SIGKILL);
                    p.status = p.child.wait().ok();
                }
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
