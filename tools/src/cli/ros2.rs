//! `swarm ros2`: the bridge between a run's iceoryx2 domain and a ROS 2 DDS domain
//! (`swarm run --ros2` starts it as a child; docs/ROS2.md).

use anyhow::anyhow;
use clap::Args;
use swarm_runtime::model::scenario::{ExternalOverride, Scenario, Source};
use swarm_runtime::protocol::{ChildArgs, RobotArg};

#[derive(Args)]
pub struct Ros2Args {
    /// Rate (Hz) of the state topics (odom, odom_estimate, neighbors, /tf, /clock), rounded to
    /// whole physics steps; commands go out as they come.
    #[arg(long = "ros2-rate", value_name = "HZ", default_value_t = swarm_ros2::map::DEFAULT_RATE_HZ)]
    pub rate: f64,
    /// ROS 2 (DDS) domain id, 0–232 [default: ROS_DOMAIN_ID, else 0].
    #[arg(long = "ros-domain-id", value_name = "N")]
    pub ros_domain_id: Option<u16>,
    /// The address of an interface DDS may use (repeatable; `all` for every interface)
    /// [default: 127.0.0.1, this host only].
    #[arg(long = "dds-interface", value_name = "ADDR|all")]
    pub dds_interface: Vec<String>,
    /// Take STREAM:ROBOTS from ROS 2 publishers (repeatable; `neighbors:0` reads
    /// /swarm/robot_0/neighbors_in): the bridge is those streams' outside publisher.
    #[arg(long = "ros2-external", value_name = "STREAM:ROBOTS")]
    pub ros2_external: Vec<ExternalOverride>,
    /// The process arguments: --scenario FILE|NAME [--domain NAME] [--mode realtime|lockstep]
    /// [--run-dir DIR] [--standalone] (`--standalone` to attach to a running `swarm run`).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

pub fn run(a: Ros2Args) -> anyhow::Result<()> {
    let args = ChildArgs::parse(a.args, RobotArg::Optional).map_err(|e| {
        anyhow!("{e}\n{}", ChildArgs::usage("swarm ros2 [--ros2-rate HZ] [--ros-domain-id N]", RobotArg::Optional))
    })?;
    let interfaces = swarm_ros2::dds::interfaces(&a.dds_interface)?;
    let ros_domain_id = swarm_ros2::dds::ros_domain_id(a.ros_domain_id)?;
    let robots = Scenario::load(&args.scenario)?.robots;
    let substitutes = swarm_ros2::substitute::streams(&a.ros2_external, robots).map_err(|e| anyhow!(e))?;
    swarm_ros2::run_bridge(
        &args,
        &swarm_ros2::BridgeOptions { rate_hz: a.rate, ros_domain_id, interfaces, substitutes },
    )
}

/// `swarm run`'s ROS 2 flags.
#[derive(Args, Clone)]
pub struct Ros2RunArgs {
    /// Publish the run as ROS 2 topics (a `swarm ros2` child; docs/ROS2.md).
    #[arg(long)]
    pub ros2: bool,
    /// With --ros2: rate (Hz) of the state topics [default: 50].
    #[arg(long = "ros2-rate", value_name = "HZ")]
    pub ros2_rate: Option<f64>,
    /// With --ros2: the ROS 2 (DDS) domain id, 0–232 [default: ROS_DOMAIN_ID, else 0].
    #[arg(long = "ros-domain-id", value_name = "N")]
    pub ros_domain_id: Option<u16>,
    /// With --ros2: an interface address DDS may use (repeatable; `all`) [default: 127.0.0.1].
    #[arg(long = "dds-interface", value_name = "ADDR|all")]
    pub dds_interface: Vec<String>,
    /// Take STREAM:ROBOTS from ROS 2 publishers (repeatable; implies --ros2): `neighbors:0`
    /// from /swarm/robot_0/neighbors_in, `odometry:2` from /swarm/robot_2/odom_in,
    /// `command:1` from /swarm/robot_1/cmd_in, under the rules of `--external`.
    #[arg(long = "ros2-external", value_name = "STREAM:ROBOTS")]
    pub ros2_external: Vec<ExternalOverride>,
}

impl Ros2RunArgs {
    /// Makes the `--ros2-external` streams external in `sc` (the bridge is their publisher).
    pub fn apply(&self, sc: &mut Scenario) -> anyhow::Result<()> {
        for s in swarm_ros2::substitute::streams(&self.ros2_external, sc.robots).map_err(|e| anyhow!(e))? {
            sc.set_source(s.stream, s.robot, Source::External);
        }
        Ok(())
    }

    /// The ROS 2 child of the run, checked (`None` without --ros2; its flags alone are refused).
    pub fn child(&self, dt_s: f64) -> anyhow::Result<Option<swarm_launch::Ros2Child>> {
        if !self.ros2 && self.ros2_external.is_empty() {
            if self.ros2_rate.is_some() || self.ros_domain_id.is_some() || !self.dds_interface.is_empty() {
                anyhow::bail!("--ros2-rate, --ros-domain-id and --dds-interface need --ros2");
            }
            return Ok(None);
        }
        let rate_hz = self.ros2_rate.unwrap_or(swarm_ros2::map::DEFAULT_RATE_HZ);
        swarm_ros2::map::Rates::new(rate_hz, (dt_s * 1e9).round() as u64).map_err(|e| anyhow!(e))?;
        swarm_ros2::dds::interfaces(&self.dds_interface)?;
        let ros_domain_id = swarm_ros2::dds::ros_domain_id(self.ros_domain_id)?;
        let externals = self.ros2_external.iter().map(external_arg).collect();
        Ok(Some(swarm_launch::Ros2Child {
            rate_hz,
            ros_domain_id,
            dds_interfaces: self.dds_interface.clone(),
            externals,
        }))
    }
}

/// `swarm agents --ros2` / `--ros2-external`: refused, naming the layout that works.
pub const NOT_ON_AGENTS_HOST: &str = "swarm agents: --ros2 and --ros2-external are not taken on the agents host: the ROS 2 \
bridge runs beside the world. Give them to `swarm run --remote-agents …` on the world host (also for the remote robots' \
neighbours and odometry) and let a ROS 2 node on this host reach that bridge over DDS: `--dds-interface <world host's \
address>` there, the same ROS_DOMAIN_ID here (docs/ROS2.md, \"Split runs\")";

impl Ros2RunArgs {
    /// A split run (`--remote-agents`): a ROS 2 controller (`command:i`) cannot drive a robot
    /// whose agent runs on the other host.
    pub fn check_split(&self, remote: &[usize], robots: usize) -> anyhow::Result<()> {
        for s in swarm_ros2::substitute::streams(&self.ros2_external, robots).map_err(|e| anyhow!(e))? {
            if s.stream == swarm_runtime::ipc::RobotTopic::Command && remote.contains(&s.robot) {
                anyhow::bail!(
                    "--ros2-external command:{0}: robot {0}'s agent runs on the agents host (--remote-agents): a ROS 2 \
                     controller can drive only a robot of this host; leave robot {0} out of --remote-agents \
                     (docs/ROS2.md, \"Split runs\")",
                    s.robot
                );
            }
        }
        Ok(())
    }
}

/// `neighbors:0,2` again (the child's `--ros2-external` value).
fn external_arg(e: &ExternalOverride) -> String {
    use swarm_runtime::model::scenario::RobotSet;
    let robots = match &e.robots {
        RobotSet::All => "all".to_string(),
        RobotSet::List(v) => v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(","),
    };
    format!("{}:{robots}", e.stream.suffix())
}

/// `swarm bench --ros2` (`swarm_analysis::bench_ros2`).
pub fn bench(
    out: Option<std::path::PathBuf>,
    domain: String,
    lockstep_duration_s: Option<f64>,
    realtime_duration_s: f64,
    record: bool,
    stop: &std::sync::atomic::AtomicBool,
) -> anyhow::Result<()> {
    use swarm_analysis::bench_ros2;
    let o = bench_ros2::Ros2BenchOptions {
        out: out.unwrap_or_else(|| super::timestamped_run_dir("bench-ros2")),
        domain,
        bin_dir: swarm_launch::default_bin_dir(),
        ros_domain_id: swarm_ros2::dds::ros_domain_id(None)?,
        samples: 2000,
        lockstep_duration_s,
        realtime_duration_s,
        record,
    };
    let r = bench_ros2::run(&o, stop)?;
    print!("{}", bench_ros2::table(&r));
    println!("\nwritten: {}", o.out.join("bench.json").display());
    Ok(())
}
