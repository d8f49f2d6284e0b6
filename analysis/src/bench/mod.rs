//! `swarm bench`: realtime swarms of M robots (end-to-end latency, world deadline misses, CPU per
//! simulated second) and the lock-step speed against the in-process reference, with the machine
//! the figures were measured on and its floor ([`super::floor`]) measured in the same bench: every
//! swarm figure beside the floor it cannot beat, and the ratio. One function per measurement
//! ([`realtime_row`], [`lockstep_speed`], [`floor::measure`]), so more can be added beside them.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use swarm_runtime::model::scenario::{Prepared, Scenario};
use swarm_runtime::report::latency;

use crate::floor::{self, Floor};
use crate::{report, BenchError};
use swarm_launch::RunOptions;
use swarm_runtime::model::Stepping;
use swarm_runtime::report::FileError;

/// Swarm sizes of a default bench.
pub const DEFAULT_ROBOTS: [usize; 6] = [1, 6, 10, 25, 50, 100];

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Swarm sizes M of the realtime runs.
    pub robots: Vec<usize>,
    /// Simulated (= wall) seconds of each realtime run.
    pub duration_s: f64,
    /// Simulated seconds of the lock-step comparison (`None`: paper-sim's own, 33 s).
    pub lockstep_duration_s: Option<f64>,
    /// How often the lock-step run and the reference are repeated (the median is reported).
    pub repeats: usize,
    /// Directory for the runs and `bench.json`.
    pub out: PathBuf,
    /// Prefix of the runs' iceoryx2 domains.
    pub domain: String,
    /// Where the process binaries are.
    pub bin_dir: PathBuf,
    /// Record every run to `record.mcap` (as `swarm run` does by default).
    pub record: bool,
    /// Seconds of each floor measurement (the bare loops, the hop pings).
    pub floor_s: f64,
    /// Real-time settings of the swarm runs (`--rt-priority`, `--cpus`); the floor loops run
    /// without them.
    pub realtime: swarm_launch::RealTime,
    /// CPU-bound busy processes of the bench's own beside the floor and every swarm run
    /// (`--background-load N`; [`BackgroundLoad`]).
    pub background_load: usize,
}

/// The machine the figures come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    /// `model name` of /proc/cpuinfo.
    pub cpu_model: String,
    /// CPUs this process may run on.
    pub cores: usize,
    /// /proc/sys/kernel/osrelease.
    pub kernel: String,
    /// MemTotal of /proc/meminfo (GiB).
    pub memory_gib: f64,
    /// 1-minute load average when the bench started (other work on the machine).
    pub load_average_at_start: f64,
}

impl Machine {
    /// This machine.
    pub fn here() -> Self {
        use procfs::Current;
        let cpu_model = procfs::CpuInfo::current()
            .ok()
            .and_then(|c| c.model_name(0).map(|m| m.trim().to_string()))
            .unwrap_or_else(|| "unknown".into());
        let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        // the release string as the kernel gives it (KernelVersion keeps only its numbers)
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default().trim().to_string();
        let memory_gib = procfs::Meminfo::current().map_or(0.0, |m| m.mem_total as f64 / (1024.0 * 1024.0 * 1024.0));
        let load_average_at_start = crate::floor::load_average();
        Self { cpu_model, cores, kernel, memory_gib, load_average_at_start }
    }
}

/// One realtime run of M robots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealtimeRow {
    pub robots: usize,
    /// Simulated time the world ran (s).
    pub simulated_s: f64,
    /// Wall time of the whole `swarm run` (spawn, connect, run, stop; s).
    pub wall_s: f64,
    pub end_to_end_p50_us: f64,
    pub end_to_end_p99_us: f64,
    pub end_to_end_max_us: f64,
    /// Sample → the first published state reflecting the command.
    pub end_to_state_p50_us: f64,
    pub end_to_state_p99_us: f64,
    pub sensor_to_command_p50_us: f64,
    pub sensor_to_command_p99_us: f64,
    pub command_to_actuation_p99_us: f64,
    pub compute_p99_us: f64,
    pub world_jitter_p99_us: f64,
    pub world_deadline_misses: u64,
    pub relative_sensor_deadline_misses: u64,
    pub agent_deadline_misses: u64,
    /// Commands the world applied (= the latency histograms' count).
    pub commands_applied: u64,
    /// CPU seconds of all children over their whole life (start-up included).
    pub cpu_s: f64,
    /// `cpu_s` per simulated second.
    pub cpu_s_per_sim_s: f64,
    /// CPU seconds of all children's loops only (from the common start on).
    pub loop_cpu_s: f64,
    /// `loop_cpu_s` per simulated second (= cores busy on average while running).
    pub loop_cpu_s_per_sim_s: f64,
    /// Start-up CPU per swarm process (world, sensor, agents: CPU over its life − its loop's), ms:
    /// mean and largest, and which process had the largest.
    pub startup_cpu_ms_mean: f64,
    pub startup_cpu_ms_max: f64,
    pub startup_cpu_max_process: String,
    /// 1-minute load average when the run started.
    pub load_average: f64,
    /// CPU of each loop per iteration (µs; its `loop_cpu_s` / its loops): the world per
    /// physics step, the relative sensor per truth sample sensed, the agents per control tick
    /// (mean over the agents). 0 in bench files from before these were measured.
    #[serde(default)]
    pub world_cpu_us_per_step: f64,
    #[serde(default)]
    pub sensor_cpu_us_per_step: f64,
    #[serde(default)]
    pub agent_cpu_us_per_tick: f64,
    pub run_dir: PathBuf,
}

/// CPU per loop iteration (µs) of the processes `pick` takes, mean over them.
fn cpu_per_loop_us(processes: &[swarm_runtime::report::ProcessStats], pick: impl Fn(&str) -> bool) -> f64 {
    let per: Vec<f64> = processes
        .iter()
        .filter(|p| pick(&p.name) && p.loops > 0)
        .map(|p| p.node.loop_cpu_s() / p.loops as f64 * 1e6)
        .collect();
    per.iter().sum::<f64>() / per.len().max(1) as f64
}

/// Start-up CPU of the swarm's processes (ms): (mean, max, name of the max). The recorder, which
/// measures no loop, is left out.
fn startup_cpu(processes: &[swarm_runtime::report::ProcessStats]) -> (f64, f64, String) {
    let costs: Vec<(f64, &str)> = processes
        .iter()
        .filter(|p| p.node.loop_cpu_s() > 0.0)
        .map(|p| ((report::cpu_s(p) - p.node.loop_cpu_s()).max(0.0) * 1e3, p.name.as_str()))
        .collect();
    let mean = costs.iter().map(|c| c.0).sum::<f64>() / costs.len().max(1) as f64;
    let max = costs.iter().copied().max_by(|a, b| a.0.total_cmp(&b.0)).unwrap_or((0.0, ""));
    (mean, max.0, max.1.to_string())
}

/// A swarm figure beside its floor on this machine.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VsFloor {
    pub swarm: f64,
    pub floor: f64,
    /// swarm / floor (`None` when the floor is 0).
    pub ratio: Option<f64>,
}

impl VsFloor {
    fn of(swarm: f64, floor: f64) -> Self {
        Self { swarm, floor, ratio: (floor > 0.0).then(|| swarm / floor) }
    }
}

/// A realtime row against the floor. The floors: `end_to_end` ≥ the 1 kHz loop's wake lateness
/// (the world publishing the state) + 2 hops (truth → sensor, neighbours → agent);
/// `sensor_to_command` ≥ 1 hop; the loops' CPU ≥ 2 bare 1 kHz loops (world, sensor) + M bare
/// 50 Hz loops (agents); world misses ≥ the bare 1 kHz loop's miss rate over the same time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowVsFloor {
    pub robots: usize,
    pub end_to_end_p50_us: VsFloor,
    pub end_to_end_p99_us: VsFloor,
    pub sensor_to_command_p50_us: VsFloor,
    pub sensor_to_command_p99_us: VsFloor,
    /// Cores busy with the loops.
    pub loop_cpu: VsFloor,
    pub world_deadline_misses: VsFloor,
}

impl RowVsFloor {
    /// `x` against `f`.
    pub fn of(x: &RealtimeRow, f: &Floor) -> Self {
        let (fast, hop) = (&f.loop_1khz, &f.hop);
        Self {
            robots: x.robots,
            end_to_end_p50_us: VsFloor::of(x.end_to_end_p50_us, fast.lateness_p50_us + 2.0 * hop.p50_us),
            end_to_end_p99_us: VsFloor::of(x.end_to_end_p99_us, fast.lateness_p99_us + 2.0 * hop.p99_us),
            sensor_to_command_p50_us: VsFloor::of(x.sensor_to_command_p50_us, hop.p50_us),
            sensor_to_command_p99_us: VsFloor::of(x.sensor_to_command_p99_us, hop.p99_us),
            loop_cpu: VsFloor::of(
                x.loop_cpu_s_per_sim_s,
                2.0 * fast.cpu_s_per_s + x.robots as f64 * f.loop_50hz.cpu_s_per_s,
            ),
            world_deadline_misses: VsFloor::of(x.world_deadline_misses as f64, fast.misses_per_s * x.simulated_s),
        }
    }
}

/// Lock-step speed against the in-process reference (paper-sim).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LockstepSpeed {
    pub scenario: String,
    pub robots: usize,
    pub simulated_s: f64,
    pub repeats: usize,
    /// Median wall time of the world's loop in `swarm run --mode lockstep` (s).
    pub world_loop_wall_s: f64,
    /// Median wall time of the whole `swarm run --mode lockstep` (spawn … reap; s).
    pub run_wall_s: f64,
    /// Median wall time of `swarm sim` (in-process reference; s).
    pub sim_wall_s: f64,
    /// Simulated seconds per wall second: world loop, whole run, reference.
    pub lockstep_x: f64,
    pub lockstep_run_x: f64,
    pub sim_x: f64,
    /// Every lock-step run had the reference's trajectory digest.
    pub digests_equal: bool,
    /// Median lock-step exchange per control tick: end-to-end p50 (µs).
    pub exchange_p50_us: f64,
    /// 1-minute load average when the comparison started.
    pub load_average: f64,
}

/// `bench.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    pub machine: Machine,
    pub scenario: String,
    /// The runs were recorded to MCAP.
    pub record: bool,
    pub realtime_duration_s: f64,
    pub realtime: Vec<RealtimeRow>,
    pub lockstep: LockstepSpeed,
    /// The machine's floor, measured in this bench before the swarms.
    pub floor: Floor,
    /// Each realtime row against the floor.
    pub vs_floor: Vec<RowVsFloor>,
    /// The lock-step exchange per tick against 3 bare hops (world → sensor → agent → world).
    pub lockstep_exchange_vs_floor: VsFloor,
    /// The real-time settings of the swarm runs (`--rt-priority`, `--cpus`), or `none`.
    #[serde(default)]
    pub rt_settings: String,
    /// CPU-bound busy processes of the bench's own that ran beside the floor and the swarms
    /// (`--background-load N`).
    #[serde(default)]
    pub background_load: usize,
}

/// The realtime bench scenario: paper-sim with `robots` robots for `duration_s`. Its start grid
/// (3 across, 0.6 m apart, rows along the tube) holds the 100 robots of the default bench.
pub fn bench_scenario(robots: usize, duration_s: f64) -> Result<Prepared, BenchError> {
    let mut sc = Scenario::paper_sim();
    sc.robots = robots;
    sc.duration_s = duration_s;
    sc.prepare().map_err(|error| BenchError::Scenario { robots, error })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        0.0
    } else {
        v[v.len() / 2]
    }
}

/// Run `tag` (`rt<M>`, `ls<k>`) goes to domain `<prefix>-<tag>` (kept short: iceoryx2's event
/// socket paths grow with the domain name) and directory `<out>/<tag>`.
fn run_opts(o: &BenchOptions, mode: Stepping, tag: &str) -> RunOptions {
    RunOptions {
        mode,
        domain: format!("{}-{tag}", o.domain),
        out: o.out.join(tag),
        bin_dir: o.bin_dir.clone(),
        ready_timeout: Duration::from_secs(120),
        stop_grace: Duration::from_secs(5),
        external_timeout: Duration::from_secs(30),
        record: o.record,
        restarts: 0,
        realtime: o.realtime.clone(),
        ros2: None,
    }
}

/// One realtime run of `m` robots.
pub fn realtime_row(o: &BenchOptions, m: usize, stop: &AtomicBool) -> Result<RealtimeRow, BenchError> {
    let prep = bench_scenario(m, o.duration_s)?;
    let opts = run_opts(o, Stepping::Realtime, &format!("rt{m}"));
    let load_average = floor::load_average();
    let t = Instant::now();
    let out = swarm_launch::run(&prep, &opts, stop).map_err(|error| BenchError::RealtimeRun { robots: m, error })?;
    let wall_s = t.elapsed().as_secs_f64();
    let run = report::load(&out.run_dir)?;
    let lat = run.latency.ok_or_else(|| BenchError::NoLatency(out.run_dir.clone()))?;
    let world = run.processes.iter().find(|p| p.name == "world").ok_or(BenchError::NoWorldStatistics)?;
    let simulated_s = world.world().map_or(0.0, |w| w.plant.simulated_s);
    let cpu_s: f64 = run.processes.iter().map(report::cpu_s).sum();
    let loop_cpu_s: f64 = run.processes.iter().map(|p| p.node.loop_cpu_s()).sum();
    let per = |x: f64| if simulated_s > 0.0 { x / simulated_s } else { 0.0 };
    let (startup_cpu_ms_mean, startup_cpu_ms_max, startup_cpu_max_process) = startup_cpu(&run.processes);
    Ok(RealtimeRow {
        robots: m,
        simulated_s,
        wall_s,
        end_to_end_p50_us: lat.end_to_end.p50_us,
        end_to_end_p99_us: lat.end_to_end.p99_us,
        end_to_end_max_us: lat.end_to_end.max_us,
        end_to_state_p50_us: lat.end_to_state.p50_us,
        end_to_state_p99_us: lat.end_to_state.p99_us,
        sensor_to_command_p50_us: lat.sensor_to_command.p50_us,
        sensor_to_command_p99_us: lat.sensor_to_command.p99_us,
        command_to_actuation_p99_us: lat.command_to_actuation.p99_us,
        compute_p99_us: lat.compute.p99_us,
        world_jitter_p99_us: lat.jitter.get("world").map_or(0.0, |f| f.p99_us),
        world_deadline_misses: lat.deadline_misses.get("world").copied().unwrap_or(0),
        relative_sensor_deadline_misses: lat.deadline_misses.get("relative_sensor").copied().unwrap_or(0),
        agent_deadline_misses: lat.deadline_misses.get(latency::AGENTS).copied().unwrap_or(0),
        commands_applied: lat.end_to_end.count,
        cpu_s,
        cpu_s_per_sim_s: per(cpu_s),
        loop_cpu_s,
        loop_cpu_s_per_sim_s: per(loop_cpu_s),
        startup_cpu_ms_mean,
        startup_cpu_ms_max,
        startup_cpu_max_process,
        load_average,
        world_cpu_us_per_step: cpu_per_loop_us(&run.processes, |n| n == "world"),
        sensor_cpu_us_per_step: cpu_per_loop_us(&run.processes, |n| n == "relative_sensor"),
        agent_cpu_us_per_tick: cpu_per_loop_us(&run.processes, |n| n.starts_with("robot_agent")),
        run_dir: out.run_dir,
    })
}

/// Lock-step `swarm run` against `swarm sim` for paper-sim, `o.repeats` times each.
pub fn lockstep_speed(o: &BenchOptions, stop: &AtomicBool) -> Result<LockstepSpeed, BenchError> {
    let mut sc = Scenario::paper_sim();
    if let Some(d) = o.lockstep_duration_s {
        sc.duration_s = d;
    }
    let prep = sc.prepare()?;
    let load_average = floor::load_average();
    let (mut world_walls, mut run_walls, mut sim_walls, mut exchange) = (vec![], vec![], vec![], vec![]);
    let mut digests_equal = true;
    let mut simulated_s = 0.0;
    for k in 0..o.repeats.max(1) {
        let t = Instant::now();
        let (reference, _) = swarm_sim::run(&prep, None, false)?;
        sim_walls.push(t.elapsed().as_secs_f64());
        let opts = run_opts(o, Stepping::Lockstep, &format!("ls{k}"));
        let t = Instant::now();
        let out = swarm_launch::run(&prep, &opts, stop).map_err(BenchError::LockstepRun)?;
        run_walls.push(t.elapsed().as_secs_f64());
        digests_equal &= out.summary.trajectory_digest == reference.trajectory_digest;
        simulated_s = out.summary.duration_s;
        let run = report::load(&out.run_dir)?;
        let world = run.processes.iter().find(|p| p.name == "world").ok_or(BenchError::NoWorldStatistics)?;
        world_walls.push(world.wall_s);
        if let Some(l) = &run.latency {
            exchange.push(l.end_to_end.p50_us);
        }
    }
    let (w, r, s) = (median(world_walls), median(run_walls), median(sim_walls));
    let x = |wall: f64| if wall > 0.0 { simulated_s / wall } else { 0.0 };
    Ok(LockstepSpeed {
        scenario: sc.name.clone(),
        robots: sc.robots,
        simulated_s,
        repeats: o.repeats.max(1),
        world_loop_wall_s: w,
        run_wall_s: r,
        sim_wall_s: s,
        lockstep_x: x(w),
        lockstep_run_x: x(r),
        sim_x: x(s),
        digests_equal,
        exchange_p50_us: median(exchange),
        load_average,
    })
}

/// Runs the whole bench, writes `<out>/bench.json` and returns the report.
pub fn run(o: &BenchOptions, stop: &AtomicBool) -> Result<BenchReport, BenchError> {
    if o.robots.is_empty() {
        return Err(BenchError::NoSizes);
    }
    if !(o.duration_s.is_finite() && o.duration_s > 0.0) {
        return Err(BenchError::BadDuration(o.duration_s));
    }
    if !(o.floor_s.is_finite() && o.floor_s > 0.0) {
        return Err(BenchError::BadFloorDuration(o.floor_s));
    }
    for &m in &o.robots {
        bench_scenario(m, o.duration_s)?;
    }
    let machine = Machine::here();
    std::fs::create_dir_all(&o.out).map_err(FileError::to("cannot create", &o.out))?;
    // the same load beside the floor and the swarms; killed when this function returns
    let load = BackgroundLoad::start(&o.bin_dir.join("swarm"), o.background_load)?;
    if !load.is_empty() {
        eprintln!("swarm bench: {} CPU-bound busy process(es) run beside the floor and the swarms", load.len());
    }
    eprintln!("swarm bench: the floor: bare 1 kHz and 50 Hz loops, iceoryx2 hops, {} s each …", o.floor_s);
    let fl = floor::measure(&o.bin_dir.join("swarm"), &format!("{}-fl", o.domain), o.floor_s)?;
    let mut rows = Vec::new();
    for &m in &o.robots {
        eprintln!("swarm bench: realtime, {m} robot(s), {} s …", o.duration_s);
        rows.push(realtime_row(o, m, stop)?);
    }
    eprintln!("swarm bench: lock-step vs in-process reference, {} time(s) …", o.repeats.max(1));
    let lockstep = lockstep_speed(o, stop)?;
    let r = BenchReport {
        machine,
        scenario: "paper-sim".into(),
        record: o.record,
        realtime_duration_s: o.duration_s,
        vs_floor: rows.iter().map(|x| RowVsFloor::of(x, &fl)).collect(),
        lockstep_exchange_vs_floor: VsFloor::of(lockstep.exchange_p50_us, 3.0 * fl.hop.p50_us),
        realtime: rows,
        lockstep,
        floor: fl,
        rt_settings: o.realtime.to_string(),
        background_load: load.len(),
    };
    drop(load);
    let p = o.out.join("bench.json");
    std::fs::write(&p, serde_json::to_string_pretty(&r).expect("serialises"))
        .map_err(FileError::to("cannot write", &p))?;
    Ok(r)
}

mod common;
mod load;
mod markdown;

pub use common::{bench_run_options, hop_table, Hop};
pub use load::{busy, BackgroundLoad, MAX_BACKGROUND_LOAD};
pub use markdown::{floor_table, table};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bench_scenario_holds_every_default_swarm_size() {
        for m in DEFAULT_ROBOTS {
            let p = bench_scenario(m, 3.0).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(p.starts.len(), m);
        }
    }

    #[test]
    fn machine_is_described() {
        let m = Machine::here();
        assert!(m.cores >= 1);
        assert!(!m.cpu_model.is_empty());
    }
}
