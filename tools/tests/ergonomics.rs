//! ROS-style ergonomics: `swarm hz`, `swarm bw` and `swarm echo --field` on a running swarm,
//! one default domain and `SWARM_DOMAIN`, shell completions and the man page.

mod support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn swarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarm"))
}

#[test]
fn completions_and_the_man_page_come_from_the_command_line() {
    let o = support::swarm(&["completions", "bash"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("_swarm()"), "{text}");
    for sub in ["run", "view", "hz", "bw", "echo"] {
        assert!(text.contains(sub), "no `{sub}` in the bash completions");
    }
    let o = support::swarm(&["man"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains(".TH swarm 1"), "{text}");
    let o = support::swarm(&["completions", "tcsh"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("invalid value"));
}

#[test]
fn swarm_domain_is_the_default_domain_of_every_sub_command() {
    let d = support::domain("env-domain");
    // (echo and hz wait for their service: here at most 0.2 s)
    for args in [
        &["list"][..],
        &["echo", "swarm/world/truth", "--count", "1", "--timeout", "0.2"][..],
        &["hz", "swarm/world/truth", "--timeout", "0.2"][..],
    ] {
        let o = swarm().args(args).env("SWARM_DOMAIN", &d).output().unwrap();
        let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(all.contains(&format!("`{d}`")), "{args:?} did not use SWARM_DOMAIN: {all}");
    }
    // the monitors of a domain nobody runs in leave none of its files behind
    support::assert_clean(&d);
}

/// Output of `swarm ARGS` run while the swarm `run` runs in `domain` (retried until the run's
/// services are there); fails at once, with the run's stderr (`run_err`), if the run ended.
fn while_running(run: &mut std::process::Child, run_err: &std::path::Path, domain: &str, args: &[&str]) -> String {
    let t = Instant::now();
    loop {
        let o = swarm().args(args).args(["--domain", domain]).output().unwrap();
        if o.status.success() {
            return String::from_utf8_lossy(&o.stdout).into_owned();
        }
        if let Some(st) = run.try_wait().unwrap() {
            panic!(
                "the run ended ({st}) before {args:?} could read it: {}",
                std::fs::read_to_string(run_err).unwrap_or_default()
            );
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "{args:?}: {}\nthe run so far: {}",
            String::from_utf8_lossy(&o.stderr),
            std::fs::read_to_string(run_err).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn hz_bw_and_echo_field_read_a_running_swarm() {
    support::bin_dir();
    let domain = support::domain("hz");
    let out = support::run_dir("hz");
    let run_err = support::temp_file("hz.stderr");
    let mut run = swarm()
        .args(["run", "--robots", "2", "--duration", "60", "--no-record", "--domain", &domain, "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&run_err).unwrap())
        .spawn()
        .unwrap();
    let hz = while_running(&mut run, &run_err, &domain, &["hz", "swarm/robot/0/command", "--count", "2"]);
    let bw = while_running(&mut run, &run_err, &domain, &["bw", "swarm/world/truth", "--count", "1"]);
    let seq = while_running(
        &mut run,
        &run_err,
        &domain,
        &["echo", "swarm/robot/1/odometry", "--field", "header.seq", "--count", "3"],
    );
    let bad = swarm()
        .args(["echo", "swarm/robot/1/odometry", "--field", "header.nope", "--count", "1", "--domain", &domain])
        .output()
        .unwrap();
    // done: Ctrl-C ends the run early (the launcher stops and reaps every child), exit 130
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    assert_eq!(run.wait().unwrap().code(), Some(130));
    support::assert_clean(&domain);
    // rates depend on the machine's load: only their form is checked
    assert_eq!(hz.matches("average rate: ").count(), 2, "{hz}");
    assert!(hz.contains("min: ") && hz.contains("std dev: "), "{hz}");
    let size = std::mem::size_of::<swarm_runtime::wire::msg::Truth>();
    assert!(bw.contains("B/s from ") && bw.contains(&format!("message size: {size} B")), "{bw}");
    let seqs: Vec<u64> = seq.lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(seqs.len(), 3, "{seq}");
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "sequence numbers grow: {seqs:?}");
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("no `nope`") && err.contains("seq"), "{err}");
}
