//! `swarm bench --background-load N`: N CPU-bound processes of the bench's own (the hidden
//! `swarm busy`), started before the floor and kept running beside every swarm run, so that the
//! floor and the swarm are measured under the same load; killed and reaped at the end (and
//! dead with the bench if it dies: each asks for SIGKILL when its parent goes).

use std::path::Path;
use std::process::{Child, Command, Stdio};

use crate::BenchError;

/// The most busy processes a bench starts (a typo such as `--background-load 1000` must not
/// fork-bomb the machine).
pub const MAX_BACKGROUND_LOAD: usize = 64;

/// The running busy processes; dropping it kills and reaps them.
#[derive(Debug, Default)]
pub struct BackgroundLoad {
    children: Vec<Child>,
}

impl BackgroundLoad {
    /// Starts `n` busy processes (`swarm_bin busy`). Refuses more than [`MAX_BACKGROUND_LOAD`].
    pub fn start(swarm_bin: &Path, n: usize) -> Result<Self, BenchError> {
        if n > MAX_BACKGROUND_LOAD {
            return Err(BenchError::BadBackgroundLoad(n));
        }
        let mut load = Self::default();
        for _ in 0..n {
            let child = Command::new(swarm_bin)
                .arg("busy")
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .map_err(|e| BenchError::Floor(format!("cannot start `{} busy`: {e}", swarm_bin.display())))?;
            load.children.push(child);
        }
        Ok(load)
    }

    /// How many run.
    pub fn len(&self) -> usize {
        self.children.len()
    }

    /// None runs.
    pub fn is_empty(&self) -> bool {
        self.children.is_empty()
    }
}

impl Drop for BackgroundLoad {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
        }
        for c in &mut self.children {
            let _ = c.wait();
        }
    }
}

/// The busy process itself (`swarm busy`): dies with its parent (SIGKILL), then burns CPU until
/// killed. Never returns.
pub fn busy() -> ! {
    // SAFETY: prctl and getppid take no pointers; the parent check closes the race with a
    // parent that died before the prctl.
    unsafe {
        let parent = libc::getppid();
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        if libc::getppid() != parent {
            libc::_exit(1);
        }
    }
    let mut x = 1u64;
    loop {
        for _ in 0..1_000_000 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407));
        }
    }
}
