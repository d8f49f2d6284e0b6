//! Validation of a scenario's numbers: every error names the offending field.

use super::*;

impl Scenario {
    pub(super) fn validate_numbers(&self) -> Result<(), ScenarioError> {
        fn pos(field: &str, v: f64) -> Result<(), ScenarioError> {
            if !v.is_finite() {
                return Err(err(field, format!("must be a finite number, got {v}")));
            }
            if v <= 0.0 {
                return Err(err(field, format!("must be positive, got {v}")));
            }
            Ok(())
        }
        fn nonneg(field: &str, v: f64) -> Result<(), ScenarioError> {
            if !v.is_finite() || v < 0.0 {
                return Err(err(field, format!("must be a finite number ≥ 0, got {v}")));
            }
            Ok(())
        }
        if self.name.trim().is_empty() {
            return Err(err("name", "must not be empty"));
        }
        if self.robots == 0 {
            return Err(err("robots", "must be at least 1"));
        }
        if self.robots > crate::msg::MAX_ROBOTS {
            return Err(err(
                "robots",
                format!("at most {} robots are supported, got {}", crate::msg::MAX_ROBOTS, self.robots),
            ));
        }
        if self.seed > i64::MAX as u64 {
            return Err(err("seed", format!("must be at most {} (a TOML integer), got {}", i64::MAX, self.seed)));
        }
        pos("duration_s", self.duration_s)?;
        if self.duration_s > MAX_DURATION_S {
            return Err(err("duration_s", format!("must be at most {MAX_DURATION_S} s, got {} s", self.duration_s)));
        }
        for (k, st) in self.streams.iter().enumerate() {
            if st.robot >= self.robots {
                return Err(err(
                    format!("streams[{k}].robot"),
                    format!(
                        "robot {} does not exist: the scenario has {} robots (0..{})",
                        st.robot,
                        self.robots,
                        self.robots - 1
                    ),
                ));
            }
            if let Some(j) = self.streams[..k].iter().position(|o| o.robot == st.robot) {
                return Err(err(
                    format!("streams[{k}].robot"),
                    format!("robot {} is already listed in streams[{j}]; give each robot one entry", st.robot),
                ));
            }
        }
        let t = &self.timing;
        pos("timing.physics_dt_s", t.physics_dt_s)?;
        if t.physics_dt_s < MIN_PHYSICS_DT_S {
            return Err(err(
                "timing.physics_dt_s",
                format!("must be at least {MIN_PHYSICS_DT_S} s (1 µs), got {} s", t.physics_dt_s),
            ));
        }
        pos("timing.control_period_s", t.control_period_s)?;
        pos("timing.noise_period_s", t.noise_period_s)?;
        pos("timing.lockstep_input_timeout_s", t.lockstep_input_timeout_s)?;
        for (field, v) in [("timing.control_period_s", t.control_period_s), ("timing.noise_period_s", t.noise_period_s)]
        {
            let ratio = v / t.physics_dt_s;
            if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
                return Err(err(
                    field,
                    format!("must be a whole multiple of timing.physics_dt_s = {} s, got {v} s", t.physics_dt_s),
                ));
            }
        }
        if (t.physics_dt_s * 1e9 - (t.physics_dt_s * 1e9).round()).abs() > 1e-3 {
            return Err(err("timing.physics_dt_s", "must be a whole number of nanoseconds"));
        }
        let c = &self.controller;
        for (f, v) in
            [("controller.k2", c.k2), ("controller.k3", c.k3), ("controller.k4", c.k4), ("controller.k5", c.k5)]
        {
            nonneg(f, v)?;
        }
        for (f, v) in [
            ("controller.k_v", c.k_v),
            ("controller.r_s", c.r_s),
            ("controller.r_a", c.r_a),
            ("controller.r_c", c.r_c),
            ("controller.r_d", c.r_d),
            ("controller.v_m", c.v_m),
            ("controller.eps_m", c.eps_m),
            ("controller.eps_t", c.eps_t),
            ("controller.eps_s", c.eps_s),
        ] {
            pos(f, v)?;
        }
        if c.r_a <= c.r_s {
            return Err(err("controller.r_a", format!("must be greater than r_s = {} m, got {} m", c.r_s, c.r_a)));
        }
        if c.r_d <= c.r_c {
            return Err(err("controller.r_d", format!("must be greater than r_c = {} m, got {} m", c.r_c, c.r_d)));
        }
        if c.r_d < c.r_s + c.r_a {
            return Err(err(
                "controller.r_d",
                format!(
                    "must be at least r_s + r_a = {} m so every robot in avoidance range is sensed, got {} m",
                    c.r_s + c.r_a,
                    c.r_d
                ),
            ));
        }
        if c.eps_s >= 0.5 {
            return Err(err("controller.eps_s", format!("must be small (< 0.5), got {}", c.eps_s)));
        }
        nonneg("noise.sigma_p", self.noise.sigma_p)?;
        nonneg("noise.sigma_v", self.noise.sigma_v)?;
        for (i, w) in self.tube.waypoints.iter().enumerate() {
            if !w[0].is_finite() || !w[1].is_finite() {
                return Err(err(format!("tube.waypoints[{i}]"), "must be finite numbers"));
            }
        }
        if let Some(r) = self.tube.half_width {
            pos("tube.half_width", r)?;
            if r <= c.r_s {
                return Err(err(
                    "tube.half_width",
                    format!("must exceed r_s = {} m so a robot fits, got {r} m", c.r_s),
                ));
            }
        }
        if let Some(p) = &self.tube.half_width_profile {
            for (i, k) in p.iter().enumerate() {
                if !k[0].is_finite() {
                    return Err(err(format!("tube.half_width_profile[{i}]"), "arc length must be finite"));
                }
                pos(&format!("tube.half_width_profile[{i}]"), k[1])?;
            }
        }
        crate::faults::validate_watchdog(&self.watchdog).map_err(|(f, m)| err(f, m))?;
        crate::faults::validate_faults(&self.faults, self.robots, &self.timing).map_err(|(f, m)| err(f, m))?;
        Ok(())
    }
}
