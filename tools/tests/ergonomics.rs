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

#[test]
fn man_writes_one_page_per_sub_command_with_environment_and_exit_status() {
    let dir = support::fresh_dir("man");
    let o = support::swarm(&["man", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut pages: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    pages.sort();
    for want in ["swarm.1", "swarm-run.1", "swarm-view.1", "swarm-hz.1", "swarm-scenario.1", "swarm-scenario-show.1"] {
        assert!(pages.iter().any(|p| p == want), "no {want} in {pages:?}");
    }
    for hidden in ["swarm-record.1", "swarm-floor-echo.1", "swarm-architecture.1", "swarm-help.1"] {
        assert!(!pages.iter().any(|p| p == hidden), "{hidden} written: {pages:?}");
    }
    // every page the top page refers to exists
    let top = std::fs::read_to_string(dir.join("swarm.1")).unwrap();
    for p in &pages {
        let text = std::fs::read_to_string(dir.join(p)).unwrap();
        // (roff quotes a heading with a space)
        let exit = text.contains(".SH EXIT STATUS") || text.contains(".SH \"EXIT STATUS\"");
        assert!(exit && text.contains("130"), "{p} has no EXIT STATUS");
        assert!(text.contains(".SH ENVIRONMENT") && text.contains("RUST_LOG"), "{p} has no ENVIRONMENT");
    }
    let run = std::fs::read_to_string(dir.join("swarm-run.1")).unwrap();
    let titled = run.contains(".TH swarm-run 1") || run.contains(".TH swarm\\-run 1");
    assert!(titled && run.contains("SWARM_DOMAIN") && run.contains("ROS_DOMAIN_ID"), "{run}");
    let scenario = std::fs::read_to_string(dir.join("swarm-scenario-show.1")).unwrap();
    assert!(!scenario.contains("SWARM_DOMAIN"), "scenario show reads no domain");
    assert!(top.contains("swarm\\-run(1)") || top.contains("swarm-run(1)"), "{top}");
    assert!(top.contains("SWARM_DOMAIN"));
    // one page to stdout, the top one by default
    let o = support::swarm(&["man", "run"]);
    assert_eq!(String::from_utf8_lossy(&o.stdout), run);
    let o = support::swarm(&["man"]);
    assert_eq!(String::from_utf8_lossy(&o.stdout), top);
    let o = support::swarm(&["man", "nope"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("no man page `swarm-nope`") && err.contains("run"), "{err}");
}

/// The words the bash completion offers for the last of `words` (a bash running the generated
/// script's function as `complete -F` would).
fn bash_complete(script: &std::path::Path, words: &[&str]) -> Vec<String> {
    let quoted: Vec<String> = words.iter().map(|w| format!("'{w}'")).collect();
    let cmd = format!(
        "source '{}'; COMP_WORDS=({}); COMP_CWORD={}; COMP_LINE='{}'; COMP_POINT=${{#COMP_LINE}}; \
         _swarm swarm '{}' '{}' 2>/dev/null; printf '%s\\n' \"${{COMPREPLY[@]}}\"",
        script.display(),
        quoted.join(" "),
        words.len() - 1,
        words.join(" "),
        words[words.len() - 1],
        words[words.len() - 2],
    );
    let o = std::process::Command::new("bash").arg("-c").arg(cmd).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).lines().map(str::to_string).filter(|l| !l.is_empty()).collect()
}

#[test]
fn completions_offer_values_and_no_hidden_sub_commands() {
    let o = support::swarm(&["completions", "bash"]);
    assert!(o.status.success());
    let script = support::temp_file("swarm.bash");
    std::fs::write(&script, &o.stdout).unwrap();
    let top = bash_complete(&script, &["swarm", ""]);
    for sub in ["run", "sim", "view", "hz", "man", "scenario"] {
        assert!(top.iter().any(|w| w == sub), "no `{sub}` in {top:?}");
    }
    for hidden in ["record", "floor-echo", "architecture"] {
        assert!(!top.iter().any(|w| w == hidden), "hidden `{hidden}` offered: {top:?}");
    }
    assert_eq!(bash_complete(&script, &["swarm", "run", "--controller", ""]), ["original", "robust"]);
    assert_eq!(bash_complete(&script, &["swarm", "run", "--mode", ""]), ["realtime", "lockstep"]);
    let sc = bash_complete(&script, &["swarm", "sim", ""]);
    assert!(sc.iter().any(|w| w == "paper-sim") && sc.iter().any(|w| w == "robotarium"), "{sc:?}");
    assert_eq!(bash_complete(&script, &["swarm", "sim", "rob"]), ["robotarium"]);
    // zsh and fish list the values too
    for shell in ["zsh", "fish"] {
        let o = support::swarm(&["completions", shell]);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("original") && text.contains("paper-sim"), "{shell}: {text}");
        assert!(!text.contains("floor-echo"), "{shell} offers a hidden sub-command");
    }
}
