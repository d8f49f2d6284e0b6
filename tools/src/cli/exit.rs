//! How `swarm` ends: the exit codes beyond 0 (success) and 1 (`swarm: error: …`), and a closed
//! standard output. [`EXIT_STATUS`] is the one table of them: `swarm --help` and the man
//! pages' EXIT STATUS print it, docs/USE.md has it too (tools/tests/docs.rs compares).
//!
//! A closed standard output (`swarm sim | head -1`) ends the process quietly (SIGPIPE's default
//! action) instead of panicking in `println!`.

/// Every exit status of `swarm`: (code, meaning).
pub const EXIT_STATUS: &[(u8, &str)] = &[
    (0, "success; `swarm run --expect`: every expectation held"),
    (1, "an error (`swarm: error: <message>` on stderr); `swarm run/soak --expect`: an expectation failed; `swarm diff`: the recordings differ"),
    (2, "a command-line usage error, including an unusable `--expect` gate (empty, malformed, an unknown field, a value that is not a finite number: refused before anything starts); `swarm run`: the run does not fit the host's limits (open files, processes, /dev/shm; refused before anything starts); `swarm diff`: an input is unusable"),
    (3, "`swarm soak`: the run finished but its verdict is not `ok`"),
    (4, "`swarm run`: the run finished but lost recorded samples, or its recording is incomplete (the recorder died), without `--allow-loss`"),
    (130, "stopped by Ctrl-C / SIGINT / SIGTERM (the results so far are written; the verdict says the run was stopped)"),
];

/// [`EXIT_STATUS`] as the text under `swarm --help`.
pub fn exit_status_help() -> String {
    let mut s = String::from("Exit status:\n");
    for (code, what) in EXIT_STATUS {
        s.push_str(&format!("  {code:>3}  {what}\n"));
    }
    s
}

/// Stopped by a signal (128 + SIGINT, the shell's convention).
pub const EXIT_INTERRUPTED: u8 = 130;
/// `swarm diff`: the recordings differ.
pub const EXIT_DIFFERENT: u8 = 1;
/// `swarm diff`: an input is unusable; `--expect`: the gate is unusable (the usage-error code).
pub const EXIT_UNUSABLE: u8 = 2;
/// `swarm soak`: the verdict is not `ok`.
pub const EXIT_VERDICT: u8 = 3;
/// `swarm run`: recorded samples were lost, or the recording is incomplete.
pub const EXIT_LOSS: u8 = 4;

/// An end with a specific exit code; `main` prints the message (if any) as `swarm: <message>`.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct ExitWith {
    pub code: u8,
    pub message: String,
}

impl ExitWith {
    /// Ends with `code`, printing `message`.
    pub fn new(code: u8, message: impl Into<String>) -> Self {
        Self { code, message: message.into() }
    }
}

/// The exit code of an error: its own for [`ExitWith`], 130 for a launch interrupted by a
/// signal, 1 for the rest.
pub fn code_of(e: &anyhow::Error) -> u8 {
    if let Some(x) = e.downcast_ref::<ExitWith>() {
        return x.code;
    }
    match e.downcast_ref::<swarm_launch::LaunchError>() {
        Some(swarm_launch::LaunchError::Interrupted { .. }) => EXIT_INTERRUPTED,
        // the run does not fit the host's limits: refused before anything started
        Some(swarm_launch::LaunchError::Limits(_)) => EXIT_UNUSABLE,
        _ => 1,
    }
}

/// Gives SIGPIPE back its default action (end the process quietly), so that printing to a closed
/// pipe does not panic. Only where no child's pipe is written any more: the launcher writes to
/// its children's stdin and must see `EPIPE` from a dead child instead of dying.
pub fn quiet_on_closed_stdout() {
    // SAFETY: setting a signal's disposition to SIG_DFL has no memory effects.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
