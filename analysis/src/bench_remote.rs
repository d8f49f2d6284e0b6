//! `swarm bench --remote`: the bridged path beside the shared-memory path, in the same run, on
//! this machine's loopback: the one-way hop of a command sample over iceoryx2 alone, over
//! iceoryx2 → bridge → Zenoh → bridge → iceoryx2, and Zenoh's own hop between two sessions of
//! one process (same payload size, same publisher settings as the bridge); then the lock-step
//! speed of `paper-sim` with every agent behind the bridge (`swarm agents` + `swarm run
//! --remote-agents` in two domains). Both the bridged hop and the lock-step run are measured
//! over plain TCP and over mutual TLS on QUIC, the documented transport off the host
//! (certificates made by `swarm_bridge::certs` under the output directory), in the same run.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use iceoryx2::service::port_factory::PortFactory;
use serde::Serialize;
use swarm_bridge::zenoh::{self, Wait};
use swarm_runtime::ipc;

use super::floor;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::report::latency::Histogram;
use swarm_runtime::wire::msg::Command as Cmd;

use swarm_launch::{remote::RemoteAgents, RunOptions};
use swarm_runtime::model::Stepping;

/// What `swarm bench --remote` is told.
#[derive(Debug, Clone)]
pub struct RemoteBenchOptions {
    pub out: PathBuf,
    pub domain: String,
    pub bin_dir: PathBuf,
    /// Samples per hop measurement (one per millisecond).
    pub samples: usize,
    /// Simulated seconds of the lock-step run (default: the scenario's).
    pub lockstep_duration_s: Option<f64>,
}

pub use super::bench::Hop;

/// The figures of `swarm bench --remote`.
#[derive(Debug, Clone, Serialize)]
pub struct RemoteBench {
    pub shm: Hop,
    pub zenoh: Hop,
    pub bridged: Hop,
    /// The same through two bridges over mutual TLS.
    pub bridged_tls: Hop,
    /// (bridged − shm) p50 / zenoh p50: what the bridge adds, in Zenoh hops (aim ≤ 2).
    pub added_over_zenoh_p50: f64,
    /// bridged_tls p50 / bridged p50 (aim ≤ 1.3).
    pub tls_over_tcp_p50: f64,
    pub lockstep_simulated_s: f64,
    pub lockstep_wall_s: f64,
    /// Simulated / wall seconds of the split lock-step run (aim ≥ 20).
    pub lockstep_realtime_factor: f64,
    /// The same run behind bridges over mutual TLS.
    pub lockstep_tls_wall_s: f64,
    pub lockstep_tls_realtime_factor: f64,
}

/// The endpoint and trust flags of one side (`me`, its peer `peer`) on loopback port `port`:
/// plain tcp, or mutual TLS with the certificates in `tls`.
fn side(tls: Option<&std::path::Path>, port: u16, me: &str, peer: &str) -> (String, Vec<String>) {
    let Some(dir) = tls else { return (format!("tcp/127.0.0.1:{port}"), Vec::new()) };
    let f = |n: String| dir.join(n).display().to_string();
    let args = [
        "--tls-cert".into(),
        f(format!("{me}.pem")),
        "--tls-key".into(),
        f(format!("{me}.key")),
        "--tls-ca".into(),
        f("ca.pem".into()),
        "--peer-name".into(),
        peer.into(),
    ];
    (format!("quic/127.0.0.1:{port}"), args.to_vec())
}

/// Runs the measurements and writes `bench_remote.json`.
pub fn run(o: &RemoteBenchOptions, stop: &AtomicBool) -> anyhow::Result<RemoteBench> {
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create {}", o.out.display()))?;
    let shm_domain = format!("{}-s", o.domain);
    let shm = ipc_hop(&shm_domain, &shm_domain, o.samples);
    floor::clean(&shm_domain);
    let shm = Hop::of(&shm?);
    let zenoh = Hop::of(&zenoh_hop(o.samples)?);
    let certs = o.out.join("certs");
    swarm_bridge::certs::make(&certs, &["a".into(), "b".into()], 1, true)?;
    let bridged = Hop::of(&bridged_hop(o, None)?);
    let bridged_tls = Hop::of(&bridged_hop(o, Some(&certs))?);
    let (sim_s, wall_s) = split_lockstep(o, stop, None)?;
    let (_, tls_wall_s) = split_lockstep(o, stop, Some(&certs))?;
    let r = RemoteBench {
        added_over_zenoh_p50: (bridged.p50_us - shm.p50_us) / zenoh.p50_us.max(1e-9),
        tls_over_tcp_p50: bridged_tls.p50_us / bridged.p50_us.max(1e-9),
        shm,
        zenoh,
        bridged,
        bridged_tls,
        lockstep_simulated_s: sim_s,
        lockstep_wall_s: wall_s,
        lockstep_realtime_factor: sim_s / wall_s.max(1e-9),
        lockstep_tls_wall_s: tls_wall_s,
        lockstep_tls_realtime_factor: sim_s / tls_wall_s.max(1e-9),
    };
    let path = o.out.join("bench_remote.json");
    std::fs::write(&path, serde_json::to_string_pretty(&r)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(r)
}

/// The table `swarm bench --remote` prints.
pub fn table(r: &RemoteBench) -> String {
    let mut s = super::bench::hop_table(
        "one-way hop of a command (µs)",
        &[
            ("iceoryx2 (shared memory)", &r.shm),
            ("Zenoh alone (TCP loopback)", &r.zenoh),
            ("iceoryx2 → bridge → Zenoh → iceoryx2", &r.bridged),
            ("the same over mutual TLS (QUIC)", &r.bridged_tls),
        ],
    );
    s += &format!("  the bridge adds {:.2}× Zenoh's own p50 hop (aim ≤ 2)\n", r.added_over_zenoh_p50);
    s += &format!("  mutual TLS (QUIC) / plain TCP bridged hop p50: {:.2}× (aim ≤ 1.3)\n", r.tls_over_tcp_p50);
    s += &format!(
        "  lock-step, agents behind the bridge: {:.1} simulated s in {:.2} s wall = {:.1}× real time (aim ≥ 20)\n",
        r.lockstep_simulated_s, r.lockstep_wall_s, r.lockstep_realtime_factor
    );
    s += &format!(
        "  the same behind mutual TLS: {:.2} s wall = {:.1}× real time (aim ≥ 20)\n",
        r.lockstep_tls_wall_s, r.lockstep_tls_realtime_factor
    );
    s
}

/// One command per millisecond published in `pub_domain`, received in `sub_domain`: the hop
/// from its header's publish time to the subscriber's wake-up.
fn ipc_hop(pub_domain: &str, sub_domain: &str, n: usize) -> anyhow::Result<Histogram> {
    let hist = Arc::new(Mutex::new(Histogram::new()));
    let done = Arc::new(AtomicBool::new(false));
    let ready = Arc::new(AtomicBool::new(false));
    let (h2, d2, r2, sd) = (hist.clone(), done.clone(), ready.clone(), sub_domain.to_string());
    let rx = std::thread::spawn(move || -> anyhow::Result<()> {
        let node = ipc::create_node(&ipc::domain_config(&sd)?, "bench-sub")?;
        let sub = ipc::command_subscriber(&node, 0)?;
        r2.store(true, Ordering::SeqCst);
        while !d2.load(Ordering::SeqCst) {
            if sub.wait(Duration::from_millis(50))? {
                let now = ipc::monotonic_ns();
                sub.drain(|c| h2.lock().expect("hist").record_ns(now.saturating_sub(c.header.publish_time_ns)))?;
            }
        }
        Ok(())
    });
    let node = ipc::create_node(&ipc::domain_config(pub_domain)?, "bench-pub")?;
    let publ = ipc::command_publisher(&node, 0)?;
    while !ready.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(5));
    }
    // warm-up, then the measured samples
    for k in 0..(n + 50) {
        if k == 50 {
            *hist.lock().expect("hist") = Histogram::new();
        }
        // one command per control tick, ticks advancing: a bridge keeps only the newest
        // command per tick (bridge/src/gate.rs), so commands of one tick would be dropped
        let mut c = Cmd::default();
        c.header.sample_time_ns = (k as u64 + 1) * 20_000_000;
        publ.publish(c)?;
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(200));
    done.store(true, Ordering::SeqCst);
    rx.join().map_err(|_| anyhow::anyhow!("the bench subscriber panicked"))??;
    let h = hist.lock().expect("hist").clone();
    Ok(h)
}

/// Zenoh alone: two peer sessions of this process over TCP loopback, 128-byte payloads (a
/// command's size) carrying their send time.
fn zenoh_hop(n: usize) -> anyhow::Result<Histogram> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let session = |key: &str| -> anyhow::Result<zenoh::Session> {
        let mut c = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(|e| anyhow::anyhow!("{e}"));
        set(&mut c, "mode", "\"peer\"")?;
        set(&mut c, "scouting/multicast/enabled", "false")?;
        set(&mut c, key, &format!("[\"tcp/127.0.0.1:{port}\"]"))?;
        zenoh::open(c).wait().map_err(|e| anyhow::anyhow!("{e}"))
    };
    let a = session("listen/endpoints")?;
    let b = session("connect/endpoints")?;
    let hist = Arc::new(Mutex::new(Histogram::new()));
    let h2 = hist.clone();
    let _sub = b
        .declare_subscriber("bench/hop")
        .callback(move |s| {
            let now = ipc::monotonic_ns();
            let p = s.payload().to_bytes();
            if p.len() >= 8 {
                let sent = u64::from_le_bytes(p[..8].try_into().expect("8 bytes"));
                h2.lock().expect("hist").record_ns(now.saturating_sub(sent));
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let publ = a
        .declare_publisher("bench/hop")
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    std::thread::sleep(Duration::from_millis(500));
    for k in 0..(n + 50) {
        if k == 50 {
            *hist.lock().expect("hist") = Histogram::new();
        }
        let mut p = vec![0u8; core::mem::size_of::<Cmd>()];
        p[..8].copy_from_slice(&ipc::monotonic_ns().to_le_bytes());
        publ.put(p).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(200));
    let h = hist.lock().expect("hist").clone();
    Ok(h)
}

fn swarm_bridge(o: &RemoteBenchOptions, args: &[&str]) -> anyhow::Result<Child> {
    Command::new(o.bin_dir.join("swarm"))
        .arg("bridge")
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start swarm bridge")
}

fn end(mut c: Child) {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let _ = c.wait();
}

/// Waits up to `limit` for a child that ends by itself, then stops it.
fn wait_or_end(mut c: Child, limit: Duration) {
    let t = Instant::now();
    while t.elapsed() < limit {
        if let Ok(Some(_)) = c.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    end(c);
}

/// Through two bridges (two domains, one key domain, loopback; mutual TLS with `tls`).
fn bridged_hop(o: &RemoteBenchOptions, tls: Option<&std::path::Path>) -> anyhow::Result<Histogram> {
    let (d1, d2, key) = (format!("{}-b1", o.domain), format!("{}-b2", o.domain), format!("{}-bk", o.domain));
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let (ep, ta) = side(tls, port, "a", "b");
    let (_, tb) = side(tls, port, "b", "a");
    let with = |v: &[&str], t: &[String]| v.iter().map(|s| s.to_string()).chain(t.iter().cloned()).collect::<Vec<_>>();
    let a = with(&["--domain", &d1, "--zenoh-domain", &key, "--listen", &ep, "--export", "command:0"], &ta);
    let b = with(&["--domain", &d2, "--zenoh-domain", &key, "--connect", &ep, "--import", "command:0"], &tb);
    let out = swarm_bridge(o, &a.iter().map(String::as_str).collect::<Vec<_>>())?;
    let inn = swarm_bridge(o, &b.iter().map(String::as_str).collect::<Vec<_>>())?;
    let result = (|| {
        // the publisher must be there before the importing bridge takes its slot
        let node = ipc::create_node(&ipc::domain_config(&d1)?, "bench-owner")?;
        let _p = ipc::command_publisher(&node, 0)?;
        let node2 = ipc::create_node(&ipc::domain_config(&d2)?, "bench-probe")?;
        let t = Instant::now();
        while ipc::open_command(&node2, 0)?.dynamic_config().number_of_publishers() == 0 {
            if t.elapsed() > Duration::from_secs(30) {
                bail!("the bridges did not connect within 30 s");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        drop(_p);
        let h = ipc_hop(&d1, &d2, o.samples)?;
        // a bridge that forwards nothing must not read as a 0 µs hop
        if h.count() < (o.samples / 2) as u64 {
            bail!(
                "the bridged hop{} delivered {} of {} commands; the bridges dropped the rest (run the two `swarm bridge` commands by hand to see their counters)",
                if tls.is_some() { " over mutual TLS" } else { "" },
                h.count(),
                o.samples
            );
        }
        Ok(h)
    })();
    end(out);
    end(inn);
    floor::clean(&d1);
    floor::clean(&d2);
    result
}

/// `paper-sim` in lock-step with every agent behind the bridge (mutual TLS with `tls`):
/// (simulated s, wall s).
fn split_lockstep(
    o: &RemoteBenchOptions,
    stop: &AtomicBool,
    tls: Option<&std::path::Path>,
) -> anyhow::Result<(f64, f64)> {
    let tag = if tls.is_some() { "-tls" } else { "" };
    let mut sc = Scenario::load("paper-sim")?;
    if let Some(d) = o.lockstep_duration_s {
        sc.apply(&swarm_runtime::model::scenario::Overrides { duration_s: Some(d), ..Default::default() });
    }
    let robots: Vec<usize> = (0..sc.robots).collect();
    let (dw, da, key) = (format!("{}-lw", o.domain), format!("{}-la", o.domain), format!("{}-lk", o.domain));
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let (ep, ta) = side(tls, port, "a", "b");
    let (_, tw) = side(tls, port, "b", "a");
    let list = format!("0-{}", sc.robots - 1);
    let mut agents = Command::new(o.bin_dir.join("swarm"));
    agents.args(["agents", "paper-sim", "--robots", &list, "--mode", "lockstep", "--domain", &da]);
    agents.args(["--zenoh-domain", &key, "--listen", &ep]).args(&ta);
    if let Some(d) = o.lockstep_duration_s {
        agents.args(["--duration", &d.to_string()]);
    }
    agents.arg("--out").arg(o.out.join(format!("lockstep-agents{tag}")));
    let agents = agents.stdout(Stdio::null()).stderr(Stdio::null()).spawn().context("cannot start swarm agents")?;
    let mut args = ["--zenoh-domain", &key, "--connect", &ep].map(String::from).to_vec();
    args.extend(tw);
    let remote = RemoteAgents { robots, bridge_args: args, ..Default::default() };
    remote.apply(&mut sc);
    let prep = sc.prepare()?;
    let opts = RunOptions {
        mode: Stepping::Lockstep,
        domain: dw,
        out: o.out.join(format!("lockstep-world{tag}")),
        bin_dir: o.bin_dir.clone(),
        record: false,
        ..Default::default()
    };
    let t = Instant::now();
    let outcome = swarm_launch::run_split(&prep, &opts, &remote, stop);
    let wall = t.elapsed().as_secs_f64();
    wait_or_end(agents, Duration::from_secs(30));
    let outcome = outcome?;
    let stats = std::fs::read_to_string(opts.out.join("stats.json")).unwrap_or_default();
    let wall_s =
        serde_json::from_str::<serde_json::Value>(&stats).ok().and_then(|v| v["wall_s"].as_f64()).unwrap_or(wall);
    Ok((outcome.summary.duration_s, wall_s))
}
