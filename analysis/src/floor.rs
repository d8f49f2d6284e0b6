//! The machine's floor, measured by `swarm bench` in the same run as the swarm: what a bare
//! paced loop costs and how late it wakes (1 kHz like the world and the sensor, 50 Hz like an
//! agent), and what one iceoryx2 publish + event hop between two processes takes (on the very
//! services and QoS the swarm uses: robot 0's odometry out, its command back). Every swarm
//! figure is printed next to its floor and as a ratio ([`super::bench`]), so the figures of a
//! loaded, shared machine can still be judged.
//!
//! The second process of the hop is `swarm floor-echo` ([`serve_echo`]): woken by each odometry
//! sample, it answers with a command carrying the ping's publish stamp and its own wake time,
//! so both directions are measured one way, on the one CLOCK_MONOTONIC of the host.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command as Process, Stdio};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use swarm_runtime::ipc::{self, Pacer};
use swarm_runtime::report::latency::Histogram;
use swarm_runtime::wire::msg::{Command, Header, Odometry};

use super::BenchError;

/// The sample time of the ping that ends [`serve_echo`].
const END: u64 = u64::MAX;
/// Pings not recorded at the start (the echo's ports connect on the first samples).
const WARMUP: u64 = 50;
/// The echo ends when no ping came for this long (the bench is gone).
const ECHO_IDLE: Duration = Duration::from_secs(10);

/// A bare paced loop: absolute-deadline `clock_nanosleep` ([`Pacer`], 1 ns timer slack) and
/// nothing else.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopFloor {
    pub period_us: f64,
    pub wakes: u64,
    /// CPU seconds of the loop's thread per wall second (cores busy).
    pub cpu_s_per_s: f64,
    /// Wake − scheduled wake.
    pub lateness_p50_us: f64,
    pub lateness_p99_us: f64,
    pub lateness_max_us: f64,
    /// Wakes more than one period late ([`Pacer::misses`]).
    pub misses: u64,
    /// `misses` per second of loop.
    pub misses_per_s: f64,
}

/// One iceoryx2 publish + event notification → the other process awake with the sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HopFloor {
    /// Hops measured (two per ping: there and back).
    pub hops: u64,
    /// Pings whose answer did not come within 100 ms.
    pub lost: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

/// The floor of this machine, now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Floor {
    /// Seconds each loop ran.
    pub seconds: f64,
    pub loop_1khz: LoopFloor,
    pub loop_50hz: LoopFloor,
    pub hop: HopFloor,
    /// 1-minute load average when the floor was measured.
    pub load_average: f64,
}

/// CPU time of the calling thread (s).
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid pointer to a timespec; CLOCK_THREAD_CPUTIME_ID exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// The 1-minute load average (0 if unreadable).
pub fn load_average() -> f64 {
    use procfs::Current;
    procfs::LoadAverage::current().map_or(0.0, |l| (f64::from(l.one) * 100.0).round() / 100.0)
}

/// Runs a bare paced loop of `period` for `seconds` on the calling thread.
pub fn paced_loop(period: Duration, seconds: f64) -> Result<LoopFloor, BenchError> {
    let n = (seconds / period.as_secs_f64()).round().max(1.0) as u64;
    let start = ipc::monotonic_ns() + 1_000_000;
    let mut pacer = Pacer::new(start, period).map_err(|e| BenchError::Floor(e.to_string()))?;
    let mut late = Histogram::new();
    let cpu0 = thread_cpu_s();
    for _ in 0..n {
        let Some(t) = pacer.wait_next() else { return Err(BenchError::Floor("stopped".into())) };
        late.record_ns(t.jitter_ns);
    }
    let cpu = thread_cpu_s() - cpu0;
    let wall = (ipc::monotonic_ns() - start) as f64 * 1e-9;
    let us = |ns: u64| ns as f64 * 1e-3;
    Ok(LoopFloor {
        period_us: period.as_secs_f64() * 1e6,
        wakes: n,
        cpu_s_per_s: cpu / wall,
        lateness_p50_us: us(late.quantile_ns(0.5)),
        lateness_p99_us: us(late.quantile_ns(0.99)),
        lateness_max_us: us(late.max_ns()),
        misses: pacer.misses(),
        misses_per_s: pacer.misses() as f64 / wall,
    })
}

/// The whole floor: the 1 kHz and the 50 Hz loop side by side (two threads) for `seconds`,
/// then `seconds` of 1 kHz pings to `swarm floor-echo` (`swarm_bin`) in domain `domain`.
pub fn measure(swarm_bin: &Path, domain: &str, seconds: f64) -> Result<Floor, BenchError> {
    let load_average = load_average();
    let (fast, slow) = std::thread::scope(|s| {
        let slow = s.spawn(|| paced_loop(Duration::from_millis(20), seconds));
        let fast = paced_loop(Duration::from_millis(1), seconds);
        (fast, slow.join().unwrap_or_else(|_| Err(BenchError::Floor("the 50 Hz loop panicked".into()))))
    });
    let hop = event_hop(swarm_bin, domain, (seconds * 1000.0).round() as u64)?;
    Ok(Floor { seconds, loop_1khz: fast?, loop_50hz: slow?, hop, load_average })
}

/// `count` pings, 1 ms apart, to a `swarm floor-echo` child in `domain`; both directions of
/// each round trip are one hop.
pub fn event_hop(swarm_bin: &Path, domain: &str, count: u64) -> Result<HopFloor, BenchError> {
    let err = |e: ipc::IpcError| BenchError::Floor(e.to_string());
    let cfg = ipc::domain_config(domain).map_err(err)?;
    let result = ping_echo(swarm_bin, domain, &cfg, count);
    // both processes' ports are gone: nothing of the domain stays behind
    clean(domain);
    result
}

/// Removes the files of a domain a bench made once its nodes are gone (a warning if not).
pub fn clean(domain: &str) {
    let leave = std::time::Duration::from_secs(3);
    if let Err(e) = swarm_launch::external::remove_domain_files_when_empty(domain, leave) {
        eprintln!("swarm bench: warning: could not remove every file of domain `{domain}`: {e}");
    }
}

fn ping_echo(
    swarm_bin: &Path,
    domain: &str,
    cfg: &iceoryx2::config::Config,
    count: u64,
) -> Result<HopFloor, BenchError> {
    let err = |e: ipc::IpcError| BenchError::Floor(e.to_string());
    let node = ipc::create_node(cfg, "floor-ping").map_err(err)?;
    let ping = ipc::odometry_publisher(&node, 0).map_err(err)?;
    let pong = ipc::command_subscriber(&node, 0).map_err(err)?;
    let mut child = spawn_echo(swarm_bin, domain)?;
    let result = ping_loop(&ping, &pong, count);
    let end = Odometry { header: Header { sample_time_ns: END, ..Default::default() }, ..Default::default() };
    let _ = ping.publish(end);
    reap(&mut child);
    result
}

fn spawn_echo(swarm_bin: &Path, domain: &str) -> Result<Child, BenchError> {
    let mut child = Process::new(swarm_bin)
        .args(["floor-echo", "--domain", domain])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| BenchError::Floor(format!("cannot start {} floor-echo: {e}", swarm_bin.display())))?;
    let mut line = String::new();
    let stdout = child.stdout.take().expect("piped");
    let _ = BufReader::new(stdout).read_line(&mut line);
    if line.trim() != "ready" {
        reap(&mut child);
        return Err(BenchError::Floor(format!("swarm floor-echo did not start (said {:?})", line.trim())));
    }
    Ok(child)
}

/// Waits up to 5 s for the echo to end, then kills it.
fn reap(child: &mut Child) {
    for _ in 0..50 {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    let _ = child.wait();
}

fn ping_loop(
    ping: &ipc::TopicPublisher<Odometry>,
    pong: &ipc::TopicSubscriber<Command>,
    count: u64,
) -> Result<HopFloor, BenchError> {
    let err = |e: ipc::IpcError| BenchError::Floor(e.to_string());
    let mut pacer = Pacer::starting_now(Duration::from_millis(1)).map_err(err)?;
    let (mut h, mut lost) = (Histogram::new(), 0);
    for k in 0..count + WARMUP {
        pacer.wait_next().ok_or_else(|| BenchError::Floor("stopped".into()))?;
        ping.publish(Odometry { header: Header { sample_time_ns: k, ..Default::default() }, ..Default::default() })
            .map_err(err)?;
        let w = ipc::wait_for_sample_time(&[pong], k, Duration::from_millis(100)).map_err(err)?;
        let woke = ipc::monotonic_ns();
        match pong.last().filter(|c| w.all_ready() && c.header.sample_time_ns == k) {
            Some(c) if k >= WARMUP => {
                h.record_ns(c.nbr_publish_time_ns.saturating_sub(c.odom_publish_time_ns));
                h.record_ns(woke.saturating_sub(c.header.publish_time_ns));
            }
            Some(_) => {}
            None => lost += (k >= WARMUP) as u64,
        }
    }
    let us = |ns: u64| ns as f64 * 1e-3;
    Ok(HopFloor {
        hops: h.count(),
        lost,
        p50_us: us(h.quantile_ns(0.5)),
        p99_us: us(h.quantile_ns(0.99)),
        max_us: us(h.max_ns()),
    })
}

/// `swarm floor-echo`: in `domain`, answers every odometry ping of robot 0 with a command on
/// robot 0's command service (`odom_publish_time_ns` = the ping's publish stamp,
/// `nbr_publish_time_ns` = when this process woke with it). Prints `ready` once its ports
/// exist; ends on the end ping, a stop signal, or 10 s without a ping.
pub fn serve_echo(domain: &str) -> Result<(), ipc::IpcError> {
    let stop = ipc::install_stop_handler()?;
    let node = ipc::create_node(&ipc::domain_config(domain)?, "floor-echo")?;
    let sub = ipc::odometry_subscriber(&node, 0)?;
    let out = ipc::command_publisher(&node, 0)?;
    println!("ready");
    let mut idle_since = ipc::monotonic_ns();
    let mut answers = Vec::new();
    while !stop.load(std::sync::atomic::Ordering::SeqCst) {
        sub.wait(Duration::from_millis(100))?;
        let woke = ipc::monotonic_ns();
        let mut end = false;
        answers.clear();
        sub.drain(|o| {
            end |= o.header.sample_time_ns == END;
            answers.push(*o);
        })?;
        for o in answers.iter().filter(|o| o.header.sample_time_ns != END) {
            let header = Header { sample_time_ns: o.header.sample_time_ns, ..Default::default() };
            out.publish(Command {
                header,
                odom_publish_time_ns: o.header.publish_time_ns,
                nbr_publish_time_ns: woke,
                ..Default::default()
            })?;
        }
        if !answers.is_empty() {
            idle_since = woke;
        }
        if end || woke - idle_since > ECHO_IDLE.as_nanos() as u64 {
            break;
        }
    }
    Ok(())
}
