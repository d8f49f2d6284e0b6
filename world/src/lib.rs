//! The world: plant (double integrator, docs/MODEL.md §2) and odometry drift model, as pure computation.
//! [`task::Plant`] owns the per-step behaviour (commands, watchdog, faults, metrics);
//! [`node`] runs it as the `world` process, and the in-process reference simulation runs the
//! same task.

mod deferred;
#[cfg(feature = "ipc")]
pub mod node;
pub mod task;
pub mod zoh;
pub use deferred::DeferredMetrics;

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_runtime::model::faults::{CommandWatchdog, FaultEvent};
use swarm_runtime::model::scenario::Prepared;
use swarm_runtime::model::tube::{CertifiedSkips, CurveTube};
use swarm_runtime::wire::msg::{RobotTruth, FLAG_ACTIVE};
use swarm_runtime::Vector2;

/// A per-robot stream of standard normal numbers with a specified algorithm: ChaCha8 (whose
/// output stream `rand_chacha` documents as reproducible) seeded with the 32 bytes
/// `seed.to_le_bytes() ‖ robot.to_le_bytes() ‖ 0…`, and the Box–Muller transform on 53-bit uniforms.
#[derive(Debug, Clone)]
pub struct NoiseStream {
    rng: ChaCha8Rng,
}

impl NoiseStream {
    /// The stream of robot `robot` in a run with seed `seed`.
    pub fn new(seed: u64, robot: u64) -> Self {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&seed.to_le_bytes());
        key[8..16].copy_from_slice(&robot.to_le_bytes());
        Self { rng: ChaCha8Rng::from_seed(key) }
    }

    fn uniform(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Two independent standard normal numbers.
    pub fn normal2(&mut self) -> Vector2<f64> {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let th = std::f64::consts::TAU * u2;
        Vector2::new(r * th.cos(), r * th.sin())
    }
}

/// One robot's physical and estimated state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    /// True position p (m).
    pub p: Vector2<f64>,
    /// True velocity v (m/s).
    pub v: Vector2<f64>,
    /// Acceleration command a_c held over the coming steps (m/s²).
    pub a: Vector2<f64>,
    /// Odometry position estimate p̂ (m).
    pub p_hat: Vector2<f64>,
    /// Current position-rate noise n_p (m/s), held over a noise period.
    pub n_p: Vector2<f64>,
    /// Current velocity noise n_v (m/s), held over a noise period.
    pub n_v: Vector2<f64>,
    /// Not yet passed the finishing line.
    pub active: bool,
}

/// The whole swarm's plant and drift.
#[derive(Debug, Clone)]
pub struct World {
    robots: Vec<Robot>,
    noise: Vec<NoiseStream>,
    /// Standard deviations √σ_p, √σ_v (0 when noise is off).
    std_p: f64,
    std_v: f64,
    dt: f64,
    dt_ns: u64,
    noise_every: u64,
    control_every: u64,
    step: u64,
    /// Per robot: the commands that became visible inside the current step (realtime), in the
    /// order they did ([`World::set_command_at`]); cleared by every integration.
    switches: Vec<Vec<zoh::Switch>>,
    /// The finishing-line test without a projection when certified not passed: the same
    /// answers as [`CurveTube::has_passed`].
    finish: CertifiedSkips,
}

impl World {
    /// A world at step 0, robots at rest at their start positions, p̂ = p.
    pub fn new(prep: &Prepared) -> Self {
        let sc = &prep.scenario;
        let (std_p, std_v) =
            if sc.noise.enabled { (sc.noise.sigma_p.sqrt(), sc.noise.sigma_v.sqrt()) } else { (0.0, 0.0) };
        let robots = prep
            .starts
            .iter()
            .map(|&p| Robot {
                p,
                v: Vector2::zeros(),
                a: Vector2::zeros(),
                p_hat: p,
                n_p: Vector2::zeros(),
                n_v: Vector2::zeros(),
                active: true,
            })
            .collect();
        let noise = (0..prep.starts.len()).map(|i| NoiseStream::new(sc.seed, i as u64)).collect();
        Self {
            robots,
            noise,
            std_p,
            std_v,
            dt: sc.timing.physics_dt_s,
            dt_ns: sc.timing.dt_ns(),
            noise_every: sc.timing.noise_every(),
            control_every: sc.timing.control_every(),
            step: 0,
            switches: vec![Vec::new(); prep.starts.len()],
            finish: CertifiedSkips::new(prep.starts.len()),
        }
    }

    /// Current physics step k (the state describes t = k·dt).
    pub fn step(&self) -> u64 {
        self.step
    }
    /// Simulated time of the current state (ns).
    pub fn time_ns(&self) -> u64 {
        self.step * self.dt_ns
    }
    /// Is the current step a control tick?
    pub fn is_control_tick(&self) -> bool {
        self.step.is_multiple_of(self.control_every)
    }
    /// The robots.
    pub fn robots(&self) -> &[Robot] {
        &self.robots
    }
    /// Number of robots still active.
    pub fn active_count(&self) -> usize {
        self.robots.iter().filter(|r| r.active).count()
    }

    /// Canonical step 1: at a noise tick draw new n_p, n_v for every robot (robot order).
    pub fn begin_step(&mut self) {
        if !self.step.is_multiple_of(self.noise_every) {
            return;
        }
        for (r, s) in self.robots.iter_mut().zip(self.noise.iter_mut()) {
            let np = s.normal2();
            let nv = s.normal2();
            r.n_p = np * self.std_p;
            r.n_v = nv * self.std_v;
        }
    }

    /// Robot i's odometry now: (p̂, v̂ = v + n_v).
    pub fn odometry(&self, i: usize) -> (Vector2<f64>, Vector2<f64>) {
        let r = &self.robots[i];
        (r.p_hat, r.v + r.n_v)
    }

    /// Sets robot i's acceleration command (held until the next one). Ignored once retired.
    pub fn set_command(&mut self, i: usize, a_c: Vector2<f64>) {
        let r = &mut self.robots[i];
        if r.active {
            r.a = a_c;
        }
    }

    /// Robot i's command became visible `after_ns` into the current step (realtime): the step
    /// is integrated with the held acceleration up to that instant and `a_c` from it on
    /// ([`zoh::step`]); at 0 it is [`World::set_command`]. Ignored once retired.
    pub fn set_command_at(&mut self, i: usize, a_c: Vector2<f64>, after_ns: u64) {
        if after_ns == 0 {
            self.switches[i].clear();
            return self.set_command(i, a_c);
        }
        if self.robots[i].active {
            let sw = &mut self.switches[i];
            sw.push(zoh::Switch { after_ns: after_ns.min(self.dt_ns), a: a_c });
            // visible in order as a rule; a stable sort keeps equal instants in arrival order
            if sw.windows(2).any(|w| w[0].after_ns > w[1].after_ns) {
                sw.sort_by_key(|s| s.after_ns);
            }
        }
    }

    /// After the commands of a step (canonical step 2): runs the command watchdog at the current
    /// time and applies its fallback acceleration to every active robot under fallback.
    pub fn watchdog_step(&mut self, wd: &mut CommandWatchdog, events: &mut Vec<FaultEvent>) {
        let t = self.time_ns();
        let robots = &self.robots;
        wd.check(t, |i| robots[i].active, events);
        for (i, r) in self.robots.iter_mut().enumerate() {
            if r.active && wd.engaged(i) {
                if let Some(a) = wd.fallback_accel([r.v.x, r.v.y]) {
                    r.a = Vector2::new(a[0], a[1]);
                    self.switches[i].clear();
                }
            }
        }
    }

    /// Canonical step 3: integrates plant and drift exactly over dt (split at the commands that
    /// became visible inside the step, [`zoh::step`]), retires robots that crossed the finishing
    /// line (a retired robot coasts with zero acceleration), advances k.
    /// Returns how many robots were retired by this step.
    pub fn integrate(&mut self, tube: &CurveTube) -> usize {
        let dt = self.dt;
        let mut retired = 0;
        for (i, (r, sw)) in self.robots.iter_mut().zip(&mut self.switches).enumerate() {
            let dp = zoh::step(&mut r.p, &mut r.v, &mut r.a, sw, dt, self.dt_ns);
            sw.clear();
            // p̂ follows ṗ̂ = v + n_p; integrated exactly, so p̂ − p is a random walk of n_p·dt.
            r.p_hat += dp + r.n_p * dt;
            if r.active && self.finish.has_passed(tube, i, &r.p) {
                r.active = false;
                r.a = Vector2::zeros();
                retired += 1;
            }
        }
        self.step += 1;
        retired
    }

    /// Fills `out[..n]` with every robot's truth (the `swarm/world/truth` robot table).
    pub fn truth_table(&self, out: &mut [RobotTruth]) {
        for (o, r) in out.iter_mut().zip(&self.robots) {
            *o = RobotTruth {
                p: [r.p.x, r.p.y],
                v: [r.v.x, r.v.y],
                a: [r.a.x, r.a.y],
                drift: [r.p_hat.x - r.p.x, r.p_hat.y - r.p.y],
                active: if r.active { FLAG_ACTIVE } else { 0 },
                _pad: 0,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_stream_is_reproducible_and_per_robot() {
        let a: Vec<_> = (0..5)
            .map({
                let mut s = NoiseStream::new(7, 0);
                move |_| s.normal2()
            })
            .collect();
        let b: Vec<_> = (0..5)
            .map({
                let mut s = NoiseStream::new(7, 0);
                move |_| s.normal2()
            })
            .collect();
        let c: Vec<_> = (0..5)
            .map({
                let mut s = NoiseStream::new(7, 1);
                move |_| s.normal2()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        // Pin the first value so a change of algorithm or dependency is noticed.
        let first = NoiseStream::new(1, 0).normal2();
        assert_eq!((first.x.to_bits(), first.y.to_bits()), (0xbfd179a6c502aaf5, 0x3fee2058ff347ce7));
    }

    /// Retirement through the certified skips is the projection's `has_passed`, step by step:
    /// robots driven along the tube and across the finishing line, one of them weaving.
    #[test]
    fn robots_retire_exactly_when_the_projection_says_they_passed() {
        let prep = swarm_runtime::model::scenario::Scenario::paper_sim().prepare().unwrap();
        let tube = &prep.tube;
        let mut world = World::new(&prep);
        let n = prep.starts.len();
        let mut retired_at = vec![None; n];
        for k in 0..40_000u64 {
            world.begin_step();
            for i in 0..n {
                let r = world.robots()[i];
                let pr = tube.project(&r.p);
                // towards 1.2 m/s along the tube, robot 0 weaving across it
                let side = if i == 0 { 0.8 * (k as f64 * 2e-3).sin() } else { 0.0 };
                let v_c = pr.t_c * 1.2 + pr.n * side;
                world.set_command(i, (v_c - r.v) * 2.0);
            }
            world.integrate(tube);
            for (i, r) in world.robots().iter().enumerate() {
                if retired_at[i].is_none() && tube.has_passed(&r.p) {
                    retired_at[i] = Some(k);
                }
                assert_eq!(r.active, retired_at[i].is_none(), "robot {i} at step {k}");
            }
            if world.active_count() == 0 {
                return;
            }
        }
        panic!("not every robot passed: {retired_at:?}");
    }

    #[test]
    fn noise_stream_is_standard_normal() {
        let mut s = NoiseStream::new(3, 2);
        let n = 200_000;
        let (mut m, mut v, mut cxy) = (0.0, 0.0, 0.0);
        for _ in 0..n / 2 {
            let z = s.normal2();
            m += z.x + z.y;
            v += z.x * z.x + z.y * z.y;
            cxy += z.x * z.y;
        }
        let (m, v, cxy) = (m / n as f64, v / n as f64, cxy / (n / 2) as f64);
        assert!(m.abs() < 0.01, "mean {m}");
        assert!((v - 1.0).abs() < 0.02, "variance {v}");
        assert!(cxy.abs() < 0.02, "x/y correlation {cxy}");
    }
}
