//! `swarm view` in a real browser: headless Chromium (Debian's `chromium`, installed by
//! scripts/test-deps) loads the page, replaying a recording and following a live run, and the
//! test reads from the page's DOM (attributes the page sets on its canvas each time it draws)
//! that M robots are drawn and that they move.

mod support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn swarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarm"))
}

/// Starts `swarm view ARGS --addr 127.0.0.1:0` (with `SWARM_DOMAIN` set to `env_domain`, if
/// given) and returns it with the page's URL.
fn start_view(args: &[&str], env_domain: Option<&str>) -> (Child, String) {
    let mut cmd = swarm();
    if let Some(d) = env_domain {
        cmd.env("SWARM_DOMAIN", d);
    }
    let mut child = cmd.arg("view").args(args).args(["--addr", "127.0.0.1:0"]).stdout(Stdio::piped()).spawn().unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let url = line.split_whitespace().find(|w| w.starts_with("http://")).expect("the view prints its URL").to_string();
    (child, url)
}

/// The canvas attributes of the page at `url` after `budget_ms` of the browser's virtual time.
fn canvas_after(url: &str, budget_ms: u64, tag: &str) -> std::collections::BTreeMap<String, String> {
    support::require_tool("chromium");
    let profile = support::fresh_dir(&format!("chromium-{tag}"));
    let o = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg("--dump-dom")
        .arg(url)
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&o.stdout).into_owned();
    let at = dom.find("<canvas").unwrap_or_else(|| panic!("no canvas in the page:\n{dom}"));
    let tag_text = &dom[at..at + dom[at..].find('>').unwrap()];
    let mut attrs = std::collections::BTreeMap::new();
    for part in tag_text.split("\" ").map(|p| p.trim_start_matches("<canvas ")) {
        if let Some((k, v)) = part.split_once("=\"") {
            attrs.insert(k.trim().to_string(), v.trim_end_matches('"').to_string());
        }
    }
    let _ = std::fs::remove_dir_all(&profile);
    attrs
}

fn num(a: &std::collections::BTreeMap<String, String>, k: &str) -> f64 {
    a.get(k).and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("no numeric {k} in {a:?}"))
}

#[test]
fn the_page_replays_a_recording_with_every_robot_moving() {
    support::bin_dir();
    let out = support::run_dir("view-replay");
    let domain = support::domain("view-replay");
    let st = swarm()
        .args(["run", "--robots", "3", "--duration", "3", "--mode", "lockstep", "--domain", &domain, "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    // an exported SWARM_DOMAIN does not turn the replay into a live view
    let (mut view, url) = start_view(&[out.to_str().unwrap()], Some(&domain));
    let a = canvas_after(&url, 8000, "replay");
    assert_eq!(num(&a, "data-robots"), 3.0, "{a:?}");
    assert!(num(&a, "data-frame") >= 50.0, "the replay advanced (25 frames per simulated second): {a:?}");
    assert!(num(&a, "data-moved") > 0.1, "the robots moved on the page: {a:?}");
    assert_eq!(a["data-positions"].split(';').count(), 3, "{a:?}");
    // axes in metres: ticks along both, at a 1-2-5 step
    let ticks: Vec<f64> = a["data-ticks"].split(',').map(|t| t.parse().unwrap()).collect();
    assert!(ticks.len() == 2 && ticks.iter().all(|&n| n >= 2.0), "{a:?}");
    let step = num(&a, "data-tick-step");
    let mantissa = step / 10f64.powf(step.log10().floor());
    assert!([1.0, 2.0, 5.0].iter().any(|m| (mantissa - m).abs() < 1e-9), "step {step}");
    // the replay stopped at its end (3 s = 75 frames in 8 s), ready to restart
    assert_eq!(a["data-ended"], "1", "{a:?}");
    assert_eq!(a["data-restarts"], "0", "{a:?}");
    // the pointer on robot 2's disc names it
    let px = a["data-pixels"].split(';').nth(2).unwrap().to_string();
    let h = canvas_after(&format!("{url}?hover={px}"), 8000, "replay-hover");
    assert_eq!(h["data-hover"], "robot 2", "{h:?}");
    assert_eq!(canvas_after(&format!("{url}?hover=1,1"), 8000, "replay-nohover")["data-hover"], "", "nobody there");
    // ?loop: at the end the replay starts again from its first frame
    let l = canvas_after(&format!("{url}?loop"), 8000, "replay-loop");
    assert!(num(&l, "data-restarts") >= 1.0, "{l:?}");
    let _ = view.kill();
    let _ = view.wait();
}

#[test]
fn view_says_what_it_needs_and_live_takes_swarm_domain() {
    let o = swarm().arg("view").env("SWARM_DOMAIN", "somewhere").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("needs what to show") && err.contains("--live"), "{err}");
    let dir = support::fresh_dir("view-no-runs");
    let o = swarm().current_dir(&dir).args(["view", "--live"]).env("SWARM_DOMAIN", "t-view-env").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("domain `t-view-env`"), "--live took SWARM_DOMAIN: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Waits until `path` exists.
fn wait_for(path: &Path) {
    let t = Instant::now();
    while !path.exists() {
        assert!(t.elapsed() < Duration::from_secs(120), "{} never appeared", path.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_page_follows_a_live_run() {
    support::bin_dir();
    let out = support::run_dir("view-live");
    let domain = support::domain("view-live");
    let mut run = swarm()
        .args(["run", "--robots", "3", "--duration", "8", "--no-record", "--domain", &domain, "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(&out.join("scenario.toml"));
    let sc = out.join("scenario.toml");
    let (mut view, url) = start_view(&["--live", "--scenario", sc.to_str().unwrap()], Some(&domain));
    // the page long-polls: each poll waits (in real time) for the next frame
    let a = canvas_after(&url, 20_000, "live");
    let st = run.wait().unwrap();
    let _ = view.kill();
    let _ = view.wait();
    assert!(st.success());
    assert_eq!(num(&a, "data-robots"), 3.0, "{a:?}");
    assert!(num(&a, "data-drawn") >= 5.0, "several live frames were drawn: {a:?}");
    assert!(num(&a, "data-moved") > 0.0, "the robots moved on the page: {a:?}");
}
