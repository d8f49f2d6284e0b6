//! `swarm`: run, compare and inspect swarm scenarios.

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use swarm_runtime::faults::{FaultCounters, FaultEvent};
use swarm_runtime::scenario::{ControllerKind, Overrides, Scenario, BUILTIN_NAMES};
use swarm_tools::launcher::{self, Mode, RunOptions};
use swarm_tools::sim;

#[derive(Parser)]
#[command(name = "swarm", version, about = "Zero-copy shared-memory runtime for robot swarms in a curve virtual tube")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Scenario selection and overrides shared by every sub-command that runs a swarm.
#[derive(Args, Clone)]
struct ScenarioArgs {
    /// Built-in scenario name (paper-sim, robotarium) or a TOML file.
    #[arg(default_value = "paper-sim")]
    scenario: String,
    /// Controller: original (u1+u2+u3) or robust (u1..u5).
    #[arg(long)]
    controller: Option<ControllerKind>,
    /// Seed of the noise streams.
    #[arg(long)]
    seed: Option<u64>,
    /// Number of robots.
    #[arg(long)]
    robots: Option<usize>,
    /// Simulated duration (s).
    #[arg(long)]
    duration: Option<f64>,
    /// Turn odometry noise off.
    #[arg(long)]
    no_noise: bool,
    /// Take a stream from an outside publisher instead of the simulation (repeatable):
    /// STREAM:ROBOTS with STREAM = odometry | neighbors | command and ROBOTS = 0 | 0,2 | 1-3 | all,
    /// e.g. `--external neighbors:0`. Same as `[[streams]]` in the scenario. `swarm sim` has no
    /// outside publishers and ignores it.
    #[arg(long, value_name = "STREAM:ROBOTS")]
    external: Vec<swarm_runtime::scenario::ExternalOverride>,
}

impl ScenarioArgs {
    fn load(&self) -> Result<Scenario, String> {
        let mut sc = Scenario::load(&self.scenario).map_err(|e| e.to_string())?;
        sc.apply(&Overrides {
            controller: self.controller,
            seed: self.seed,
            robots: self.robots,
            duration_s: self.duration,
            no_noise: self.no_noise,
            external: self.external.clone(),
        });
        Ok(sc)
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario in one process (the reference simulation, canonical step order).
    Sim {
        #[command(flatten)]
        sc: ScenarioArgs,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// Write one CSV row per robot per control tick to this file.
        #[arg(long, value_name = "FILE.csv")]
        trace: Option<PathBuf>,
    },
    /// Run the swarm as separate processes over iceoryx2 (world, relative_sensor, one
    /// robot_agent per robot). With no arguments: the built-in default scenario in realtime.
    Run {
        #[command(flatten)]
        sc: ScenarioArgs,
        /// realtime: wall clock, commands apply when they arrive; lockstep: the world waits
        /// for every agent each control tick (deterministic, bit-identical to `swarm sim`).
        #[arg(long, value_enum, default_value_t = Mode::Realtime)]
        mode: Mode,
        /// iceoryx2 domain of the run (outside programs join it by this name).
        #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN)]
        domain: String,
        /// Run directory (default: runs/<scenario>-<controller>-<mode>-<unix time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// Seconds the start waits for the outside publisher of each external stream.
        #[arg(long, value_name = "S", default_value_t = 30.0)]
        external_timeout: f64,
        /// Do not record the run's topics to <run directory>/record.mcap.
        #[arg(long)]
        no_record: bool,
        /// Restart a robot's agent when its process dies (the new one resumes control on the
        /// newest inputs); without it the robot stays on the world's fallback.
        #[arg(long)]
        restart: bool,
        /// With --restart: restarts per robot at most.
        #[arg(long, default_value_t = 3, value_name = "N")]
        max_restarts: u32,
    },
    /// A long realtime run (default: robotarium, 10 robots, 600 s) that reports every child's
    /// memory and the controllers' latency and schedule lag window by window, and whether
    /// memory grew or latency drifted (soak.json, soak.csv in the run directory).
    Soak {
        /// Built-in scenario name or a TOML file (a closed tube keeps every robot running).
        #[arg(default_value = "robotarium")]
        scenario: String,
        /// Controller: original or robust.
        #[arg(long)]
        controller: Option<ControllerKind>,
        /// Seed of the noise streams.
        #[arg(long)]
        seed: Option<u64>,
        /// Number of robots.
        #[arg(long)]
        robots: Option<usize>,
        /// Length of the soak (s).
        #[arg(long, default_value_t = 600.0)]
        duration: f64,
        /// Turn odometry noise off.
        #[arg(long)]
        no_noise: bool,
        /// Length of one reporting window (s).
        #[arg(long, default_value_t = 10.0)]
        every: f64,
        /// iceoryx2 domain of the run.
        #[arg(long, default_value = "soak")]
        domain: String,
        /// Run directory (default: runs/soak-<unix time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
        /// Also record the soak's topics to record.mcap (large: the truth alone is ≈ 9 MB/s).
        #[arg(long)]
        record: bool,
    },
    /// Original vs robust over several seeds (the paper's comparison).
    Compare {
        #[command(flatten)]
        sc: ScenarioArgs,
        /// Number of seeds (seed, seed+1, …).
        #[arg(long, default_value_t = 10)]
        seeds: u64,
        /// Print the per-seed results as JSON.
        #[arg(long)]
        json: bool,
        /// Draw d_t,all over time of both controllers (first seed) into DIR as
        /// compare_dt_all.png and .svg.
        #[arg(long, value_name = "DIR")]
        plot: Option<PathBuf>,
    },
    /// Draw a run's figures (PNG and SVG) from its record.mcap and scenario.toml: snapshots of
    /// the tube with trajectories and safety circles, d_t,all, drift, latency.
    Plot {
        /// The run directory.
        run_dir: PathBuf,
        /// Where the figures go (default: RUN_DIR/plots).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Snapshot times in seconds (three, comma-separated; default: 1/6, 1/2, 5/6 of the run).
        #[arg(long, value_delimiter = ',', value_name = "T1,T2,T3")]
        snapshots: Option<Vec<f64>>,
    },
    /// Export a run's recording.
    Export {
        /// The run directory.
        run_dir: PathBuf,
        /// One CSV per channel (header row of field names).
        #[arg(long)]
        csv: bool,
        /// Where the files go (default: RUN_DIR/csv).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Record a run's topics to <run-dir>/record.mcap (started by `swarm run`; takes the
    /// process arguments --scenario --domain --mode --run-dir [--standalone]).
    #[command(hide = true)]
    Record {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// List the services of a domain with their publishers and subscribers (like
    /// `ros2 topic list -v`).
    List {
        /// The run's domain.
        #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN)]
        domain: String,
        /// Print the list as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print the decoded samples of a service as they arrive (like `ros2 topic echo`), until
    /// --count samples, Ctrl-C, or its publisher leaves.
    Echo {
        /// swarm/world/truth or swarm/robot/I/odometry|neighbors|command.
        service: String,
        /// The run's domain.
        #[arg(long, default_value = swarm_runtime::ipc::DEFAULT_DOMAIN)]
        domain: String,
        /// Stop after N samples.
        #[arg(long, value_name = "N")]
        count: Option<u64>,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
    },
    /// Print the message contract generated from the Rust types: the C header, the Python ctypes
    /// module or the tables of docs/CONTRACT.md.
    Contract {
        /// The C/C++ header (contract/swarm_msgs.h).
        #[arg(long = "c", group = "format")]
        c: bool,
        /// The Python ctypes module (examples/python/swarm_msgs.py).
        #[arg(long, group = "format")]
        python: bool,
        /// The tables of docs/CONTRACT.md.
        #[arg(long, group = "format")]
        markdown: bool,
    },
    /// Show a run directory: swarm metrics, latency table, per-process statistics.
    Report {
        /// A run directory written by `swarm run`.
        run_dir: PathBuf,
    },
    /// Realtime swarms of M robots (latency, deadline misses, CPU) and the lock-step speed.
    Bench(BenchArgs),
    /// Print or check a scenario.
    Scenario {
        #[command(subcommand)]
        cmd: ScenarioCmd,
    },
}

#[derive(Args)]
struct BenchArgs {
    /// Swarm sizes of the realtime runs.
    #[arg(long, value_delimiter = ',', default_values_t = swarm_tools::bench::DEFAULT_ROBOTS)]
    robots: Vec<usize>,
    /// Seconds of each realtime run.
    #[arg(long, default_value_t = 3.0)]
    duration: f64,
    /// Simulated seconds of the lock-step comparison (default: paper-sim's 33 s).
    #[arg(long)]
    lockstep_duration: Option<f64>,
    /// Repeats of the lock-step comparison (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Directory of the runs and bench.json (default: runs/bench-<unix time>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Prefix of the runs' iceoryx2 domains.
    #[arg(long, default_value = "bench")]
    domain: String,
    /// Do not record the runs to record.mcap.
    #[arg(long)]
    no_record: bool,
}

#[derive(Subcommand)]
enum ScenarioCmd {
    /// Print the resolved scenario as TOML.
    Show {
        #[command(flatten)]
        sc: ScenarioArgs,
    },
    /// Check a scenario file (or built-in) and report the first problem.
    Validate {
        #[command(flatten)]
        sc: ScenarioArgs,
    },
    /// List the built-in scenarios.
    List,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("swarm: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.cmd {
        Cmd::Sim { sc, json, trace } => cmd_sim(&sc, json, trace),
        Cmd::Compare { sc, seeds, json, plot } => cmd_compare(&sc, seeds, json, plot),
        Cmd::Plot { run_dir, out, snapshots } => cmd_plot(&run_dir, out, snapshots),
        Cmd::Export { run_dir, csv, out } => cmd_export(&run_dir, csv, out),
        Cmd::Run { sc, mode, domain, out, json, external_timeout, no_record, restart, max_restarts } => {
            cmd_run(&sc, mode, domain, out, json, external_timeout, !no_record, if restart { max_restarts } else { 0 })
        }
        Cmd::Soak { scenario, controller, seed, robots, duration, no_noise, every, domain, out, json, record } => {
            let sc = ScenarioArgs {
                scenario,
                controller,
                seed,
                robots,
                duration: Some(duration),
                no_noise,
                external: Vec::new(),
            };
            cmd_soak(&sc, every, domain, out, json, record)
        }
        Cmd::Record { args } => {
            let a = swarm_runtime::launch::ChildArgs::parse(args, false)
                .map_err(|e| format!("{e}\n{}", swarm_runtime::launch::ChildArgs::usage("swarm record", false)))?;
            swarm_tools::record::run_recorder(&a).map_err(|e| e.to_string())
        }
        Cmd::List { domain, json } => {
            let rows = swarm_tools::inspect::list_services(&domain)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rows).expect("serialises"));
            } else if rows.is_empty() {
                println!("no services in domain `{domain}` (no run there?)");
            } else {
                print!("{}", swarm_tools::inspect::format_list(&rows));
            }
            Ok(())
        }
        Cmd::Echo { service, domain, count, json } => {
            let stop = swarm_runtime::ipc::install_stop_handler().map_err(|e| e.to_string())?;
            let o = swarm_tools::inspect::EchoOptions { domain, count, json };
            swarm_tools::inspect::echo(&service, &o, stop, &mut std::io::stdout().lock())?;
            Ok(())
        }
        Cmd::Contract { c, python, markdown } => {
            use swarm_runtime::contract;
            let text = match (c, python, markdown) {
                (true, _, _) => contract::c_header(),
                (_, true, _) => contract::python_module(),
                (_, _, true) => contract::markdown(),
                _ => return Err("say which: swarm contract --c | --python | --markdown".into()),
            };
            print!("{text}");
            Ok(())
        }
        Cmd::Report { run_dir } => {
            let run = swarm_tools::report::load(&run_dir)?;
            print_summary(&run.summary);
            print!("{}", swarm_tools::report::render(&run));
            Ok(())
        }
        Cmd::Bench(b) => cmd_bench(b),
        Cmd::Scenario { cmd } => match cmd {
            ScenarioCmd::Show { sc } => {
                let s = sc.load()?;
                s.prepare().map_err(|e| e.to_string())?;
                print!("{}", s.to_toml());
                Ok(())
            }
            ScenarioCmd::Validate { sc } => {
                let s = sc.load()?;
                let p = s.prepare().map_err(|e| e.to_string())?;
                println!(
                    "{}: ok ({} robots, {} tube of {:.2} m, {} controller, {} s)",
                    sc.scenario,
                    s.robots,
                    if s.tube.closed { "closed" } else { "open" },
                    p.tube.length(),
                    s.controller.kind.as_str(),
                    s.duration_s
                );
                Ok(())
            }
            ScenarioCmd::List => {
                for n in BUILTIN_NAMES {
                    let s = Scenario::builtin(n).expect("built-in");
                    println!(
                        "{n}\t{} robots, {} tube, {} s",
                        s.robots,
                        if s.tube.closed { "closed" } else { "open" },
                        s.duration_s
                    );
                }
                Ok(())
            }
        },
    }
}

fn cmd_sim(args: &ScenarioArgs, json: bool, trace: Option<PathBuf>) -> Result<(), String> {
    let sc = args.load()?;
    let prep = sc.prepare().map_err(|e| e.to_string())?;
    let mut file = match &trace {
        Some(p) => Some(BufWriter::new(
            std::fs::File::create(p).map_err(|e| format!("cannot create trace file {}: {e}", p.display()))?,
        )),
        None => None,
    };
    let started = std::time::Instant::now();
    let (summary, _, report) = sim::run_report(&prep, file.as_mut().map(|f| f as &mut dyn Write), false)
        .map_err(|e| format!("writing the trace failed: {e}"))?;
    if let Some(mut f) = file {
        f.flush().map_err(|e| format!("writing the trace failed: {e}"))?;
    }
    let wall = started.elapsed().as_secs_f64();
    if json {
        println!("{}", serde_json::to_string(&summary).expect("summary serialises"));
    } else {
        print_summary(&summary);
        print_faults(&report.counters, &report.events, "");
        println!("  wall time           {wall:.3} s");
    }
    Ok(())
}

fn fmt_opt(v: Option<f64>, unit: &str) -> String {
    v.map(|x| format!("{x:.3} {unit}")).unwrap_or_else(|| "—".into())
}

fn print_summary(s: &swarm_runtime::metrics::Summary) {
    println!("{} · {} controller · seed {} · {} robots · {} mode", s.scenario, s.controller, s.seed, s.robots, s.mode);
    println!("  simulated           {:.3} s", s.duration_s);
    println!("  passed              {}/{}  (all passed at {})", s.passed, s.robots, fmt_opt(s.all_passed_at_s, "s"));
    println!("  collisions          {}", s.collisions);
    println!("  min separation      {}", fmt_opt(s.min_separation_m, "m"));
    println!("  ∫|d_t,all| dt       {:.4} m·s", s.dt_all_integral);
    println!("  min d_t,all         {:.4} m", s.dt_all_min);
    println!("  boundary violation  {:.2} % of robot-steps", 100.0 * s.boundary_violation_fraction);
    println!("  trajectory digest   {}", s.trajectory_digest);
}

fn cmd_soak(
    args: &ScenarioArgs,
    every: f64,
    domain: String,
    out: Option<PathBuf>,
    json: bool,
    record: bool,
) -> Result<(), String> {
    if !(every.is_finite() && every > 0.0) {
        return Err(format!("--every must be a positive number of seconds, got {every}"));
    }
    let stop = swarm_runtime::ipc::install_stop_handler().map_err(|e| e.to_string())?;
    let sc = args.load()?;
    let prep = sc.prepare().map_err(|e| e.to_string())?;
    let out = out.unwrap_or_else(|| {
        let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        PathBuf::from("runs").join(format!("soak-{secs}"))
    });
    let opts = RunOptions {
        mode: Mode::Realtime,
        domain,
        out,
        bin_dir: launcher::default_bin_dir(),
        ready_timeout: std::time::Duration::from_secs(30),
        stop_grace: std::time::Duration::from_millis(1000),
        external_timeout: std::time::Duration::from_secs(30),
        restarts: 0,
        record,
    };
    if !json {
        eprintln!(
            "swarm: soak of {} ({} robots) for {} s in realtime, domain `{}`, run directory {}",
            sc.name,
            sc.robots,
            sc.duration_s,
            opts.domain,
            opts.out.display()
        );
        println!(
            "{:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>6} {:>10} {:>10}  (latency, lag in µs)",
            "t (s)", "cmds", "lat p50", "lat p99", "lag p50", "lag max", "cpu %", "misses", "rss MiB", "anon MiB"
        );
    }
    let (report, outcome) =
        swarm_tools::soak::soak(&prep, &opts, stop, std::time::Duration::from_secs_f64(every), |w| {
            if !json {
                let rss: u64 = w.memory.values().map(|m| m.rss_kib).sum();
                let anon: u64 = w.memory.values().map(|m| m.anon_kib).sum();
                println!(
                    "{:>8.1} {:>4}/{:<4} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>7.1} {:>6} {:>10.1} {:>10.1}",
                    w.t_s,
                    w.commands,
                    w.expected,
                    w.latency_p50_us,
                    w.latency_p99_us,
                    w.lag_p50_us,
                    w.lag_max_us,
                    w.cpu_percent,
                    w.world_misses,
                    rss as f64 / 1024.0,
                    anon as f64 / 1024.0
                );
            }
        })?;
    if json {
        println!("{}", serde_json::to_string(&report).expect("report serialises"));
        return Ok(());
    }
    println!("memory growth (RssAnon, first → last window):");
    for (name, g) in &report.anon_growth_kib {
        println!("  {name:<18} {g:+} KiB");
    }
    println!(
        "latency drift {:+.2} µs/min, lag drift {:+.2} µs/min, commands delivered {:.2} %",
        report.latency_slope_us_per_min,
        report.lag_slope_us_per_min,
        100.0 * report.delivery
    );
    println!("verdict: {}", report.verdict);
    println!("run directory {} (soak.json, soak.csv)", outcome.run_dir.display());
    if outcome.interrupted {
        println!("(stopped early by a signal)");
    }
    Ok(())
}

/// Prints the non-zero fault counters and the fault events (at most 40 of them).
fn print_faults(faults: &FaultCounters, events: &[FaultEvent], file: &str) {
    if !faults.is_zero() {
        let parts: Vec<String> =
            faults.entries().iter().filter(|(_, v)| *v > 0).map(|(k, v)| format!("{k} {v}")).collect();
        println!("  faults              {}", parts.join(", "));
    }
    if !events.is_empty() {
        println!("  events ({}{file}):", events.len());
        for e in events.iter().take(40) {
            println!("    {e}");
        }
        if events.len() > 40 {
            println!("    … {} more", events.len() - 40);
        }
    }
}

fn cmd_compare(args: &ScenarioArgs, seeds: u64, json: bool, plot: Option<PathBuf>) -> Result<(), String> {
    if seeds == 0 {
        return Err("--seeds must be at least 1".into());
    }
    let base = args.load()?;
    base.prepare().map_err(|e| e.to_string())?;
    let bar = indicatif::ProgressBar::new(seeds * 2);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {elapsed} (eta {eta})")
            .expect("static template"),
    );
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for k in 0..seeds {
        let mut pair = Vec::new();
        for kind in [ControllerKind::Original, ControllerKind::Robust] {
            let mut sc = base.clone();
            sc.seed = base.seed + k;
            sc.controller.kind = kind;
            let prep = sc.prepare().map_err(|e| e.to_string())?;
            let (s, d) = sim::run(&prep, None, plot.is_some() && k == 0).map_err(|e| e.to_string())?;
            series.extend(d);
            pair.push(s);
            bar.inc(1);
        }
        rows.push(pair);
    }
    bar.finish_and_clear();
    if let (Some(dir), [o, r]) = (&plot, &series[..]) {
        let title = format!("{} · seed {} · {} robots", base.name, base.seed, base.robots);
        let files =
            swarm_tools::plot::plot_compare((o, &rows[0][0]), (r, &rows[0][1]), base.timing.physics_dt_s, &title, dir)?;
        for f in files {
            eprintln!("swarm: wrote {}", f.display());
        }
    }
    if json {
        let v: Vec<_> = rows.iter().map(|p| serde_json::json!({"original": p[0], "robust": p[1]})).collect();
        println!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
        return Ok(());
    }
    println!(
        "{} · {} seeds · ∫|d_t,all| dt (m·s), collisions, boundary violation %, all passed at (s)",
        base.name, seeds
    );
    println!(
        "{:>6} | {:>10} {:>4} {:>7} {:>8} | {:>10} {:>4} {:>7} {:>8} | robust better",
        "seed", "original", "col", "viol%", "passed", "robust", "col", "viol%", "passed"
    );
    let mut better = 0;
    let (mut mo, mut mr) = (0.0, 0.0);
    for p in &rows {
        let (o, r) = (&p[0], &p[1]);
        let b = r.dt_all_integral < o.dt_all_integral;
        better += b as u64;
        mo += o.dt_all_integral;
        mr += r.dt_all_integral;
        let at = |s: &swarm_runtime::metrics::Summary| {
            s.all_passed_at_s.map(|x| format!("{x:.2}")).unwrap_or_else(|| format!("{}/{}", s.passed, s.robots))
        };
        println!(
            "{:>6} | {:>10.4} {:>4} {:>7.2} {:>8} | {:>10.4} {:>4} {:>7.2} {:>8} | {}",
            o.seed,
            o.dt_all_integral,
            o.collisions,
            100.0 * o.boundary_violation_fraction,
            at(o),
            r.dt_all_integral,
            r.collisions,
            100.0 * r.boundary_violation_fraction,
            at(r),
            if b { "yes" } else { "no" }
        );
    }
    let n = seeds as f64;
    println!(
        "{:>6} | {:>10.4} {:>4} {:>7} {:>8} | {:>10.4} {:>4} {:>7} {:>8} | {}/{}",
        "mean",
        mo / n,
        "",
        "",
        "",
        mr / n,
        "",
        "",
        "",
        better,
        seeds
    );
    Ok(())
}

fn cmd_bench(b: BenchArgs) -> Result<(), String> {
    let stop = swarm_runtime::ipc::install_stop_handler().map_err(|e| e.to_string())?;
    let out = b.out.unwrap_or_else(|| {
        let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        PathBuf::from("runs").join(format!("bench-{secs}"))
    });
    let o = swarm_tools::bench::BenchOptions {
        robots: b.robots,
        duration_s: b.duration,
        lockstep_duration_s: b.lockstep_duration,
        repeats: b.repeats,
        out,
        domain: b.domain,
        bin_dir: launcher::default_bin_dir(),
        record: !b.no_record,
    };
    let r = swarm_tools::bench::run(&o, stop)?;
    print!("{}", swarm_tools::bench::table(&r));
    println!("\nwritten: {}", o.out.join("bench.json").display());
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn cmd_run(
    args: &ScenarioArgs,
    mode: Mode,
    domain: String,
    out: Option<PathBuf>,
    json: bool,
    external_timeout_s: f64,
    record: bool,
    restarts: u32,
) -> Result<(), String> {
    if !(external_timeout_s.is_finite() && external_timeout_s > 0.0) {
        return Err(format!("--external-timeout must be a positive number of seconds, got {external_timeout_s}"));
    }
    let stop = swarm_runtime::ipc::install_stop_handler().map_err(|e| e.to_string())?;
    let sc = args.load()?;
    let prep = sc.prepare().map_err(|e| e.to_string())?;
    let out = out.unwrap_or_else(|| {
        let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        PathBuf::from("runs").join(format!("{}-{}-{}-{secs}", sc.name, sc.controller.kind.as_str(), mode.as_str()))
    });
    let opts = RunOptions {
        mode,
        domain,
        out,
        bin_dir: launcher::default_bin_dir(),
        ready_timeout: std::time::Duration::from_secs(30),
        stop_grace: std::time::Duration::from_millis(1000),
        external_timeout: std::time::Duration::from_secs_f64(external_timeout_s),
        record,
        restarts,
    };
    if !json {
        eprintln!(
            "swarm: running {} ({} robots, {} controller) in {} mode, domain `{}`, run directory {}",
            sc.name,
            sc.robots,
            sc.controller.kind.as_str(),
            mode.as_str(),
            opts.domain,
            opts.out.display()
        );
    }
    let outcome = launcher::run(&prep, &opts, stop)?;
    if json {
        println!("{}", serde_json::to_string(&outcome.summary).expect("summary serialises"));
    } else {
        print_summary(&outcome.summary);
        print_faults(&outcome.faults, &outcome.events, ", see events.json");
        println!("  run directory       {}", outcome.run_dir.display());
        let rec = outcome.run_dir.join(swarm_tools::record::RECORD_FILE);
        if let Ok(m) = std::fs::metadata(&rec) {
            println!("  recording           {} ({:.1} MB)", rec.display(), m.len() as f64 * 1e-6);
        }
        if outcome.interrupted {
            println!("  (stopped early by a signal)");
        }
        for line in &outcome.input_report {
            println!("  inputs              {line}");
        }
    }
    Ok(())
}

fn cmd_plot(run_dir: &std::path::Path, out: Option<PathBuf>, snapshots: Option<Vec<f64>>) -> Result<(), String> {
    use swarm_tools::plot;
    let rec_path = run_dir.join(swarm_tools::record::RECORD_FILE);
    if !rec_path.is_file() {
        return Err(format!(
            "{} has no {} (was the run made with --no-record?)",
            run_dir.display(),
            swarm_tools::record::RECORD_FILE
        ));
    }
    let sc_path = run_dir.join("scenario.toml");
    let bar = indicatif::ProgressBar::new(6);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}  {elapsed}").expect("static template"),
    );
    bar.set_message("reading the recording");
    let rec = swarm_tools::record::Recording::read(&rec_path, |_, _| bar.tick())?;
    bar.inc(1);
    let sc = match Scenario::load(&sc_path.to_string_lossy()) {
        Ok(s) => s,
        Err(e) => match &rec.scenario_toml {
            Some(t) => Scenario::from_toml_str(t, "record.mcap attachment").map_err(|e| e.to_string())?,
            None => return Err(e.to_string()),
        },
    };
    let prep = sc.prepare().map_err(|e| e.to_string())?;
    if rec.truth.is_empty() {
        return Err(format!("{} holds no truth samples", rec_path.display()));
    }
    bar.set_message("computing d_t,all");
    let data = plot::RunData::new(&rec, &prep);
    bar.inc(1);
    let at = match snapshots {
        None => None,
        Some(v) if v.len() != 3 || v.iter().any(|t| !t.is_finite()) => {
            return Err(format!("--snapshots takes three times in seconds, like 5,15,25; got {v:?}"))
        }
        Some(v) => {
            let idx = |t: f64| data.t.iter().position(|&x| x >= t - 1e-9).unwrap_or(data.t.len() - 1);
            Some([idx(v[0]), idx(v[1]), idx(v[2])])
        }
    };
    let out = out.unwrap_or_else(|| run_dir.join("plots"));
    let files = plot::plot_run(&data, &prep.tube, &out, at, |what| {
        bar.set_message(format!("drew {what}"));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}

fn cmd_export(run_dir: &std::path::Path, csv: bool, out: Option<PathBuf>) -> Result<(), String> {
    if !csv {
        return Err("choose a format: --csv".into());
    }
    let out = out.unwrap_or_else(|| run_dir.join("csv"));
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {pos} messages  {elapsed}").expect("static template"),
    );
    let files = swarm_tools::export::export_csv(run_dir, &out, |n| bar.set_position(n))?;
    bar.finish_and_clear();
    for (f, rows) in files {
        println!("{}\t{rows} rows", f.display());
    }
    Ok(())
}
