//! Validation of a scenario's numbers: every error names the offending field. Every number has
//! a bound, named below and listed in docs/FAULTS.md, so that no value of a file
//! or a command line can make a process panic, allocate without bound or run without end.

use super::*;

/// Longest scenario `name` (bytes). The name becomes part of the run directory's name.
pub const MAX_NAME_LEN: usize = 64;
/// Longest wall-clock wait a scenario or a command line may ask for (s, one day):
/// `timing.lockstep_input_timeout_s`, `watchdog.lockstep_wait_s`, `--external-timeout`.
pub const MAX_WAIT_S: f64 = 86_400.0;
/// Largest |coordinate| of a waypoint or start position (m).
pub const MAX_COORD_M: f64 = 1e6;
/// Longest tube (m, along the waypoints' polyline): the tube is tabulated every 1 cm, so this
/// bounds its memory (≈ 5·10⁵ samples) and build time (≈ 1 s).
pub const MAX_TUBE_PATH_M: f64 = 5_000.0;
/// Most waypoints of a tube, and knots of a half-width profile.
pub const MAX_WAYPOINTS: usize = 10_000;

/// A scenario name that is safe as part of a directory name: 1..=[`MAX_NAME_LEN`] bytes of
/// ASCII letters, digits, `_`, `-` and `.`, not starting with `.` (so no `..`, no `/`, no
/// control characters).
pub fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("must not be empty".into());
    }
    if name.len() > MAX_NAME_LEN {
        return Err(format!("must be at most {MAX_NAME_LEN} bytes, got {}", name.len()));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))) {
        return Err(format!("may hold only ASCII letters, digits, `_`, `-` and `.`; found {c:?}"));
    }
    if name.starts_with('.') {
        return Err(format!("must not start with `.`, got {name:?}"));
    }
    Ok(())
}

/// A wait in seconds: positive, finite, at most [`MAX_WAIT_S`].
pub fn check_wait_s(v: f64) -> Result<(), String> {
    if !(v.is_finite() && v > 0.0 && v <= MAX_WAIT_S) {
        return Err(format!("must be a positive number of seconds ≤ {MAX_WAIT_S} (one day), got {v}"));
    }
    Ok(())
}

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
        check_name(&self.name).map_err(|m| err("name", m))?;
        if self.robots == 0 {
            return Err(err("robots", "must be at least 1"));
        }
        if self.robots > crate::wire::msg::MAX_ROBOTS {
            return Err(err(
                "robots",
                format!("at most {} robots are supported, got {}", crate::wire::msg::MAX_ROBOTS, self.robots),
            ));
        }
        if self.seed > i64::MAX as u64 {
            return Err(err("seed", format!("must be at most {} (a TOML integer), got {}", i64::MAX, self.seed)));
        }
        pos("duration_s", self.duration_s)?;
        if self.duration_s > MAX_DURATION_S {
            return Err(err("duration_s", format!("must be at most {MAX_DURATION_S} s, got {} s", self.duration_s)));
        }
        if self.timing.physics_dt_s.is_finite() && self.total_steps() == 0 {
            return Err(err(
                "duration_s",
                format!(
                    "must be at least one physics step (timing.physics_dt_s = {} s), got {} s",
                    self.timing.physics_dt_s, self.duration_s
                ),
            ));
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
        check_wait_s(t.lockstep_input_timeout_s).map_err(|m| err("timing.lockstep_input_timeout_s", m))?;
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
        self.validate_extent()?;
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
                // the profile is monotone between knots (smoothstep): its narrowest point is a knot
                if k[1] <= c.r_s {
                    return Err(err(
                        format!("tube.half_width_profile[{i}]"),
                        format!(
                            "half-width {} m at s = {} m must exceed r_s = {} m so a robot fits; widen that knot or lower controller.r_s",
                            k[1], k[0], c.r_s
                        ),
                    ));
                }
            }
        }
        crate::model::faults::validate_watchdog(&self.watchdog).map_err(|(f, m)| err(f, m))?;
        crate::model::faults::validate_faults(&self.faults, self.robots, &self.timing).map_err(|(f, m)| err(f, m))?;
        Ok(())
    }
}

impl Scenario {
    /// Coordinates, waypoint count and tube length within their bounds.
    fn validate_extent(&self) -> Result<(), ScenarioError> {
        let wps = &self.tube.waypoints;
        if wps.len() > MAX_WAYPOINTS {
            return Err(err("tube.waypoints", format!("at most {MAX_WAYPOINTS} waypoints, got {}", wps.len())));
        }
        if self.tube.half_width_profile.as_ref().is_some_and(|p| p.len() > MAX_WAYPOINTS) {
            return Err(err("tube.half_width_profile", format!("at most {MAX_WAYPOINTS} knots")));
        }
        let coord = |field: String, w: &[f64; 2]| {
            if !(w[0].is_finite() && w[1].is_finite()) {
                return Err(err(field, "must be finite numbers"));
            }
            if w[0].abs() > MAX_COORD_M || w[1].abs() > MAX_COORD_M {
                return Err(err(
                    field,
                    format!("coordinates must be within ±{MAX_COORD_M} m, got [{}, {}]", w[0], w[1]),
                ));
            }
            Ok(())
        };
        for (i, w) in wps.iter().enumerate() {
            coord(format!("tube.waypoints[{i}]"), w)?;
        }
        if let StartSpec::Positions { positions } = &self.start {
            for (i, p) in positions.iter().enumerate() {
                coord(format!("start.positions[{i}]"), p)?;
            }
        }
        let mut path: f64 = wps.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
        if let (true, Some(a), Some(b)) = (self.tube.closed, wps.first(), wps.last()) {
            path += (a[0] - b[0]).hypot(a[1] - b[1]);
        }
        if path > MAX_TUBE_PATH_M {
            return Err(err(
                "tube.waypoints",
                format!("the tube is {path:.0} m long along its waypoints; at most {MAX_TUBE_PATH_M} m"),
            ));
        }
        Ok(())
    }
}

/// Samples of the overlap check at most (the spacing grows beyond it).
const OVERLAP_SAMPLES_MAX: usize = 200_000;

/// Checks that the tube does not overlap itself: two cross-sections far apart along the curve —
/// arc separation Δs ≥ (π/2)·(r_t(a) + r_t(b)), circular for a closed tube — are at least
/// r_t(a) + r_t(b) apart. Nearer pairs are the same bend: on an arc of curvature radius ≥ r_t
/// (the curvature check) their chord is never shorter than that (Jordan's inequality). The curve
/// is sampled at a spacing of half the narrowest half-width; a spatial hash of cells 2·r_max
/// finds the candidate pairs.
pub(super) fn check_overlap(tube: &CurveTube) -> Result<(), ScenarioError> {
    let len = tube.length();
    let (mut r_min, mut r_max) = (f64::INFINITY, 0.0f64);
    for k in 0..=1000 {
        let r = tube.half_width(len * k as f64 / 1000.0);
        (r_min, r_max) = (r_min.min(r), r_max.max(r));
    }
    let n = ((len / (0.5 * r_min)).ceil() as usize).clamp(2, OVERLAP_SAMPLES_MAX);
    let ds = len / n as f64;
    let pts: Vec<(f64, Vector2<f64>, f64)> =
        (0..=n).map(|k| k as f64 * ds).map(|s| (s, tube.point(s), tube.half_width(s))).collect();
    let cell = 2.0 * r_max;
    let key = |p: &Vector2<f64>| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = std::collections::HashMap::new();
    for (i, (_, p, _)) in pts.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i);
    }
    for (i, &(s1, p1, r1)) in pts.iter().enumerate() {
        let (cx, cy) = key(&p1);
        for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
            for &j in grid.get(&(cx + dx, cy + dy)).into_iter().flatten().filter(|&&j| j > i) {
                let (s2, p2, r2) = pts[j];
                let mut sep = s2 - s1;
                if tube.closed() {
                    sep = sep.min(len - sep);
                }
                let d = (p2 - p1).norm();
                if sep >= std::f64::consts::FRAC_PI_2 * (r1 + r2) && d < r1 + r2 {
                    return Err(err(
                        "tube",
                        format!(
                            "the tube overlaps itself: its axis at s = {s1:.3} m and s = {s2:.3} m is {d:.3} m apart, \
                             less than r_t + r_t = {:.3} m (robots in one part would meet robots in the other)",
                            r1 + r2
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::msg::MAX_ROBOTS;

    #[test]
    fn more_robots_than_a_truth_sample_carries_are_refused_naming_the_maximum() {
        let sc = Scenario { robots: MAX_ROBOTS + 1, ..Scenario::paper_sim() };
        let e = sc.validate_numbers().unwrap_err();
        assert_eq!(e.field, "robots");
        assert_eq!(e.message, format!("at most {MAX_ROBOTS} robots are supported, got {}", MAX_ROBOTS + 1));
        assert!(e.message.contains("at most 1024 robots"), "{}", e.message);
        // the maximum itself passes the numbers' check (its layout is the start's business)
        Scenario { robots: MAX_ROBOTS, ..Scenario::paper_sim() }.validate_numbers().unwrap();
    }

    #[test]
    fn the_thousand_robot_example_prepares_and_paper_sim_names_why_it_cannot() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/scenarios/thousand.toml");
        let sc = Scenario::load(path).unwrap();
        assert_eq!(sc.robots, 1000);
        let prep = sc.prepare().unwrap();
        assert_eq!(prep.starts.len(), 1000);
        // paper-sim's own tube is too short for a thousand on its grid: a clear error, no panic
        let e = Scenario { robots: 1000, ..Scenario::paper_sim() }.prepare().unwrap_err();
        assert_eq!(e.field, "start", "{e:?}");
    }
}
