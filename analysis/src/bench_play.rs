//! `swarm bench --play`: what a replay costs, on a recorded lock-step `paper-sim` run of 6
//! robots (recorded first, by the launcher):
//!
//! * the lock-step controller regression (`swarm play --lockstep --agents`: 6 live agents,
//!   tick by tick), as simulated seconds per wall second (× real time);
//! * a realtime `--rate 1` replay's timing: per pair of consecutive truth samples (the 1 kHz
//!   stream), |replayed interval − recorded interval|, from the replay's own publish stamps as a
//!   subscriber receives them; beside it the machine's floor in the same run — a bare 1 kHz
//!   paced loop's wake lateness ([`crate::floor::paced_loop`]) on another thread while the replay
//!   plays. The replay keeps the recorded timing when its p99 error is within the floor's p99.
//!
//! The figures are the integrator's to take on a quiet machine; the load average is printed
//! with them.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context;
use serde::Serialize;
use swarm_launch::RunOptions;
use swarm_replay::play::{self, PlayOptions};
use swarm_replay::Source;
use swarm_runtime::ipc;
use swarm_runtime::model::scenario::Scenario;
use swarm_runtime::model::Stepping;
use swarm_runtime::report::latency::Histogram;

use crate::floor::{self, LoopFloor};

/// What to measure, where.
#[derive(Debug, Clone)]
pub struct PlayBenchOptions {
    /// Simulated seconds of the recorded run (default: paper-sim's).
    pub duration_s: Option<f64>,
    /// The runs' directory (the recording, the replays).
    pub out: PathBuf,
    /// Prefix of the runs' iceoryx2 domains.
    pub domain: String,
    pub bin_dir: PathBuf,
}

/// The lock-step regression's speed.
#[derive(Debug, Clone, Serialize)]
pub struct LockstepPlay {
    pub simulated_s: f64,
    pub wall_s: f64,
    /// Simulated seconds per wall second.
    pub speed_x_realtime: f64,
    pub ticks: u64,
    pub commands: u64,
    /// Commands waited for in vain (0 in a sound run).
    pub missing: usize,
}

/// The realtime replay's inter-sample timing error.
#[derive(Debug, Clone, Serialize)]
pub struct RealtimePlay {
    pub simulated_s: f64,
    /// Consecutive truth-sample pairs measured.
    pub pairs: u64,
    /// Truth samples the subscriber did not see (overflowed while it was not scheduled).
    pub unseen: u64,
    pub error_p50_us: f64,
    pub error_p99_us: f64,
    pub error_max_us: f64,
}

/// `swarm bench --play`'s figures.
#[derive(Debug, Clone, Serialize)]
pub struct PlayBench {
    pub scenario: String,
    pub robots: usize,
    pub recording: PathBuf,
    pub lockstep: LockstepPlay,
    pub realtime: RealtimePlay,
    /// The bare 1 kHz loop's wake lateness, measured while the realtime replay played.
    pub floor_1khz: LoopFloor,
    /// The realtime replay's p99 error over the floor's p99 lateness.
    pub error_over_floor_p99: f64,
    pub load_average: f64,
}

/// Records the run, then measures both replays.
pub fn run(o: &PlayBenchOptions, stop: &AtomicBool) -> anyhow::Result<PlayBench> {
    let mut sc = Scenario::paper_sim();
    if let Some(d) = o.duration_s {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--play-duration {d}: give a positive number of seconds");
        sc.duration_s = d;
    }
    let prep = sc.prepare()?;
    let ro = RunOptions {
        mode: Stepping::Lockstep,
        domain: format!("{}-rec", o.domain),
        out: o.out.join("recorded"),
        bin_dir: o.bin_dir.clone(),
        ready_timeout: Duration::from_secs(120),
        stop_grace: Duration::from_secs(5),
        external_timeout: Duration::from_secs(30),
        record: true,
        restarts: 0,
        realtime: Default::default(),
        ros2: None,
    };
    let recorded = swarm_launch::run(&prep, &ro, stop).context("recording the run to replay")?;
    let src = Source::open(&recorded.run_dir)?;
    let base = PlayOptions {
        domain: format!("{}-play", o.domain),
        rate: 1.0,
        lockstep: true,
        kinds: None,
        robots: None,
        start_s: 0.0,
        end_s: None,
        looped: false,
        agents: true,
        external: Vec::new(),
        bin_dir: o.bin_dir.clone(),
        out: Some(o.out.join("play-lockstep")),
        tick_timeout: Duration::from_secs(10),
    };
    let r = play::play(&src, &base, stop, None).context("the lock-step replay")?;
    let lockstep = LockstepPlay {
        simulated_s: r.simulated_s,
        wall_s: r.wall_s,
        speed_x_realtime: if r.wall_s > 0.0 { r.simulated_s / r.wall_s } else { 0.0 },
        ticks: r.ticks,
        commands: r.commands,
        missing: r.missing.len(),
    };
    let rt = PlayOptions { lockstep: false, agents: false, out: None, ..base };
    let (realtime, floor_1khz) = realtime(&src, &rt, stop)?;
    let error_over_floor_p99 =
        if floor_1khz.lateness_p99_us > 0.0 { realtime.error_p99_us / floor_1khz.lateness_p99_us } else { f64::NAN };
    let r = PlayBench {
        scenario: sc.name.clone(),
        robots: sc.robots,
        recording: src.path.clone(),
        lockstep,
        realtime,
        floor_1khz,
        error_over_floor_p99,
        load_average: floor::load_average(),
    };
    let path = o.out.join("bench-play.json");
    std::fs::write(&path, serde_json::to_string_pretty(&r)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(r)
}

/// The realtime replay (every stream, as recorded) with a truth subscriber measuring it and the
/// bare 1 kHz loop beside it, each on its own thread.
fn realtime(src: &Source, o: &PlayOptions, stop: &AtomicBool) -> anyhow::Result<(RealtimePlay, LoopFloor)> {
    let cfg = ipc::domain_config(&o.domain)?;
    let node = ipc::create_node(&cfg, "bench_play")?;
    let truth = ipc::truth_subscriber(&node)?;
    let span_s = src.rec.truth.last().map_or(0.0, |t| t.header.sample_time_ns as f64 * 1e-9);
    let done = AtomicBool::new(false);
    let (played, floor, got) = std::thread::scope(|s| {
        let player = s.spawn(|| {
            let r = play::play(src, o, stop, None);
            done.store(true, std::sync::atomic::Ordering::SeqCst);
            r
        });
        let floor = s.spawn(|| floor::paced_loop(Duration::from_millis(1), span_s.max(0.1)));
        let mut got: Vec<(u64, u64, u64)> = Vec::with_capacity(src.rec.truth.len());
        while !done.load(std::sync::atomic::Ordering::SeqCst) {
            truth.drain(|t| got.push((t.header.seq, t.header.sample_time_ns, t.header.publish_time_ns)))?;
            std::thread::sleep(Duration::from_micros(500));
        }
        truth.drain(|t| got.push((t.header.seq, t.header.sample_time_ns, t.header.publish_time_ns)))?;
        let played = player.join().map_err(|_| anyhow::anyhow!("the replay thread panicked"))?;
        let floor = floor.join().map_err(|_| anyhow::anyhow!("the floor thread panicked"))?;
        anyhow::Ok((played, floor, got))
    })?;
    let played = played.context("the realtime replay")?;
    let mut h = Histogram::new();
    let mut pairs = 0;
    for w in got.windows(2) {
        let ((s0, t0, p0), (s1, t1, p1)) = (w[0], w[1]);
        if s1 != s0 + 1 {
            continue;
        }
        let err = (p1 as i128 - p0 as i128) - (t1 as i128 - t0 as i128);
        h.record_ns(err.unsigned_abs() as u64);
        pairs += 1;
    }
    let us = |ns: u64| ns as f64 * 1e-3;
    let r = RealtimePlay {
        simulated_s: played.simulated_s,
        pairs,
        unseen: (src.rec.truth.len() as u64).saturating_sub(got.len() as u64),
        error_p50_us: us(h.quantile_ns(0.5)),
        error_p99_us: us(h.quantile_ns(0.99)),
        error_max_us: us(h.max_ns()),
    };
    Ok((r, floor?))
}

/// The figures as the bench's table prints them.
pub fn table(r: &PlayBench) -> String {
    let mut s =
        format!("swarm bench --play: {} with {} robots (load average {:.2})\n", r.scenario, r.robots, r.load_average);
    let l = &r.lockstep;
    s += &format!(
        "  lock-step replay, {} live agents   {:.1}× real time ({:.3} s simulated in {:.3} s; {} ticks, {} commands, {} missing)\n",
        r.robots, l.speed_x_realtime, l.simulated_s, l.wall_s, l.ticks, l.commands, l.missing
    );
    let t = &r.realtime;
    s += &format!(
        "  realtime --rate 1 inter-sample error   p50 {:.1} µs  p99 {:.1} µs  max {:.1} µs  ({} pairs, {} unseen)\n",
        t.error_p50_us, t.error_p99_us, t.error_max_us, t.pairs, t.unseen
    );
    let f = &r.floor_1khz;
    s += &format!(
        "  floor: bare 1 kHz wake lateness       p50 {:.1} µs  p99 {:.1} µs  max {:.1} µs  (same run)\n",
        f.lateness_p50_us, f.lateness_p99_us, f.lateness_max_us
    );
    s += &format!("  replay p99 / floor p99                {:.2}\n", r.error_over_floor_p99);
    s
}
