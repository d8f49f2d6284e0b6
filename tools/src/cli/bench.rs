//! `swarm bench`: realtime swarms of M robots and the lock-step speed.

use std::path::PathBuf;

use clap::Args;

use super::timestamped_run_dir;
use swarm_analysis::bench;

#[derive(Args)]
pub struct BenchArgs {
    /// Swarm sizes of the realtime runs.
    #[arg(long, value_delimiter = ',', default_values_t = bench::DEFAULT_ROBOTS)]
    pub robots: Vec<usize>,
    /// Seconds of each realtime run.
    #[arg(long, default_value_t = 3.0)]
    pub duration: f64,
    /// Simulated seconds of the lock-step comparison (default: paper-sim's 33 s).
    #[arg(long)]
    pub lockstep_duration: Option<f64>,
    /// Repeats of the lock-step comparison (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Directory of the runs and bench.json (default: runs/bench-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Prefix of the runs' iceoryx2 domains.
    #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN, env = "SWARM_DOMAIN")]
    pub domain: String,
    /// Do not record the runs to record.mcap.
    #[arg(long)]
    pub no_record: bool,
    /// Seconds of each floor measurement (bare 1 kHz / 50 Hz loops, iceoryx2 hop pings).
    #[arg(long, default_value_t = 3.0)]
    pub floor_duration: f64,
    #[command(flatten)]
    pub realtime: super::run::RealTimeArgs,
    /// Start N CPU-bound busy processes of the bench's own beside the floor and every swarm
    /// run (killed at the end; bench.json records N): the figures under a known load.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub background_load: usize,
    /// Print the report as one JSON object (bench.json) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Instead of the bench: M robots without and with a Foxglove live view (world deadline
    /// misses, jitter, CPU), to check that the live view does not slow the world.
    #[arg(long, value_name = "M")]
    pub live_overhead: Option<usize>,
    /// Instead: the bridged path beside the shared-memory path (one-way hops of a command over
    /// iceoryx2, Zenoh alone, iceoryx2 → bridge → Zenoh → iceoryx2) and the lock-step speed with
    /// every agent behind the bridge, on loopback.
    #[arg(long)]
    pub remote: bool,
    /// Instead: the ROS 2 bridge against its floors (a command's hop into Cyclone DDS vs a bare
    /// DDS hop; lock-step with a Cyclone DDS sensor node; realtime 10 robots with and without
    /// --ros2), in ROS 2 domain ROS_DOMAIN_ID (else 0); docs/ROS2.md.
    #[arg(long)]
    pub ros2: bool,
    /// Instead: the replay's speed and timing (swarm play of a recorded paper-sim run, 6 robots):
    /// lock-step with 6 live agents (× real time; --lockstep-duration sets the run's length), and
    /// a realtime --rate 1 replay's inter-sample error beside the 1 kHz floor (docs/REPLAY.md).
    #[arg(long)]
    pub play: bool,
}

pub fn run(b: BenchArgs) -> anyhow::Result<()> {
    let stop = super::stop_flag()?;
    if b.remote {
        return remote(b, stop);
    }
    if b.ros2 {
        return super::ros2::bench(b.out, b.domain, b.lockstep_duration, b.duration, !b.no_record, stop);
    }
    if b.play {
        let out = b.out.unwrap_or_else(|| timestamped_run_dir("bench-play"));
        let o = swarm_analysis::bench_play::PlayBenchOptions {
            duration_s: b.lockstep_duration,
            out,
            domain: b.domain,
            bin_dir: swarm_launch::default_bin_dir(),
        };
        let r = swarm_analysis::bench_play::run(&o, stop)?;
        match b.json {
            true => println!("{}", serde_json::to_string(&r)?),
            false => print!("{}", swarm_analysis::bench_play::table(&r)),
        }
        return Ok(());
    }
    let o = bench::BenchOptions {
        robots: b.robots,
        duration_s: b.duration,
        lockstep_duration_s: b.lockstep_duration,
        repeats: b.repeats,
        out: b.out.unwrap_or_else(|| timestamped_run_dir("bench")),
        domain: b.domain,
        bin_dir: swarm_launch::default_bin_dir(),
        record: !b.no_record,
        floor_s: b.floor_duration,
        realtime: b.realtime.settings()?,
        background_load: b.background_load,
    };
    if let Some(m) = b.live_overhead {
        let r = swarm_analysis::live_bench::foxglove_overhead(&o, m, stop)?;
        if b.json {
            println!("{}", serde_json::to_string(&r).expect("serialises"));
        } else {
            print!("{}", swarm_analysis::live_bench::table(&r));
        }
        return Ok(());
    }
    let watch = swarm_live::dirs::DirWatch::start(o.out.clone(), !b.json && swarm_live::progress::stdout_is_terminal());
    let r = bench::run(&o, stop);
    watch.finish();
    let r = r?;
    if b.json {
        println!("{}", serde_json::to_string(&r).expect("serialises"));
        return Ok(());
    }
    print!("{}", bench::table(&r));
    println!("\nwritten: {}", o.out.join("bench.json").display());
    Ok(())
}

/// `swarm bench --remote` (`analysis::bench_remote`).
fn remote(b: BenchArgs, stop: &std::sync::atomic::AtomicBool) -> anyhow::Result<()> {
    use swarm_analysis::bench_remote;
    let o = bench_remote::RemoteBenchOptions {
        out: b.out.unwrap_or_else(|| timestamped_run_dir("bench-remote")),
        domain: b.domain,
        bin_dir: swarm_launch::default_bin_dir(),
        samples: 2000,
        lockstep_duration_s: b.lockstep_duration,
    };
    let r = bench_remote::run(&o, stop)?;
    print!("{}", bench_remote::table(&r));
    println!("\nwritten: {}", o.out.join("bench_remote.json").display());
    Ok(())
}

#[derive(Args)]
pub struct FloorEchoArgs {
    /// iceoryx2 domain of the ping.
    #[arg(long)]
    pub domain: String,
}

/// `swarm busy` (hidden): one CPU-bound process of `swarm bench --background-load N`; runs until
/// killed (or its parent dies).
pub fn busy() -> anyhow::Result<()> {
    bench::busy()
}

/// `swarm floor-echo` (hidden): the far end of the bench's hop floor.
pub fn floor_echo(a: FloorEchoArgs) -> anyhow::Result<()> {
    Ok(swarm_analysis::floor::serve_echo(&a.domain)?)
}
