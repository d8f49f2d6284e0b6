//! The built-in scenarios (`paper-sim`, `robotarium`).

use super::*;

impl Scenario {
    /// The paper's simulation (M = 6, r_t = 1 m, 33 s, σ_p = σ_v = 1) in an S-shaped open tube
    /// of 26.8 m. The feed-forward is the filtered backward difference (τ = 0.2 s): the plain
    /// backward difference feeds −k5·N·a back into a_c through u5 (a discrete recursion with gain
    /// k5·N ≥ 1, the robust controller chatters), and without feed-forward the robust swarm
    /// collides at M = 10 (docs/MODEL.md §4.6, docs/PAPER.md).
    pub fn paper_sim() -> Self {
        Scenario {
            name: "paper-sim".into(),
            seed: 1,
            robots: 6,
            duration_s: 33.0,
            timing: Timing {
                physics_dt_s: 0.001,
                control_period_s: 0.02,
                noise_period_s: 0.02,
                lockstep_input_timeout_s: default_input_timeout(),
            },
            controller: ControllerParams {
                kind: ControllerKind::Robust,
                k2: 1.0,
                k3: 1.0,
                k4: 2.0,
                k5: 1.0,
                k_v: 2.0,
                r_s: 0.2,
                r_a: 0.3,
                r_c: 1.0,
                r_d: 2.0,
                v_m: 1.0,
                eps_m: 1e-6,
                eps_t: 1e-6,
                eps_s: 1e-6,
                feedforward: FeedForward::Filtered,
                feedforward_tau_s: feedforward::default_tau_s(),
                terms: Terms::default(),
            },
            noise: Noise { sigma_p: 1.0, sigma_v: 1.0, enabled: true },
            tube: TubeSpec {
                waypoints: vec![[0.0, 0.0], [6.5, 1.2], [13.0, -0.8], [19.5, 0.8], [26.0, 0.0]],
                closed: false,
                half_width: Some(1.0),
                half_width_profile: None,
            },
            start: StartSpec::Grid { cols: 3, spacing_m: 0.6, s0_m: 0.5 },
            watchdog: WatchdogSpec::default(),
            faults: FaultSpec::default(),
            streams: Vec::new(),
            link: Default::default(),
            agent: AgentSpec::default(),
        }
    }

    /// The paper's Robotarium experiment (M = 10, closed tube, r_t = 0.25 m, 70 s) on a closed
    /// loop that fits the 3.2 m × 2 m arena.
    pub fn robotarium() -> Self {
        let waypoints = (0..12)
            .map(|k| {
                let th = (k as f64) * std::f64::consts::PI / 6.0;
                [1.25 * th.cos(), 0.7 * th.sin()]
            })
            .collect();
        Scenario {
            name: "robotarium".into(),
            seed: 1,
            robots: 10,
            duration_s: 70.0,
            timing: Timing {
                physics_dt_s: 0.001,
                control_period_s: 0.02,
                noise_period_s: 0.02,
                lockstep_input_timeout_s: default_input_timeout(),
            },
            controller: ControllerParams {
                kind: ControllerKind::Robust,
                k2: 1.0,
                k3: 1.0,
                k4: 2.0,
                k5: 1.0,
                k_v: 2.0,
                r_s: 0.075,
                r_a: 0.125,
                r_c: 0.3,
                r_d: 1.0,
                v_m: 0.1,
                eps_m: 1e-6,
                eps_t: 1e-6,
                eps_s: 1e-6,
                feedforward: FeedForward::Filtered,
                feedforward_tau_s: feedforward::default_tau_s(),
                terms: Terms::default(),
            },
            noise: Noise { sigma_p: 1e-5, sigma_v: 1e-5, enabled: true },
            tube: TubeSpec { waypoints, closed: true, half_width: Some(0.25), half_width_profile: None },
            start: StartSpec::Grid { cols: 2, spacing_m: 0.2, s0_m: 0.2 },
            watchdog: WatchdogSpec::default(),
            faults: FaultSpec::default(),
            streams: Vec::new(),
            link: Default::default(),
            agent: AgentSpec::default(),
        }
    }

    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "paper-sim" => Some(Self::paper_sim()),
            "robotarium" => Some(Self::robotarium()),
            _ => None,
        }
    }
}
