//! The Foxglove pictures of a [`Frame`]: one `foxglove.SceneUpdate` (the tube's walls and
//! centre line, each robot as a flat disc of radius r_s coloured by its state, its estimate p̂
//! as a translucent ghost, an arrow for v_c) and one small JSON message per robot for the Plot
//! panel (d_t, drift ‖p̂ − p‖, latencies). The live server and the recorder send the same bytes.

use foxglove::schemas::{
    line_primitive, ArrowPrimitive, Color, CylinderPrimitive, LinePrimitive, Point3, Pose, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use serde_json::json;
use swarm_runtime::model::tube::CurveTube;

use super::frame::{Frame, RobotState, RobotView};

/// The frame every entity is drawn in.
pub const FRAME_ID: &str = "world";
/// Topic of the scene (the robots).
pub const SCENE_TOPIC: &str = "/swarm/scene";
/// Topic of the tube (static: sent now and then, so a client that joins or seeks has it).
pub const TUBE_TOPIC: &str = "/swarm/tube";
/// Most points of one tube wall line.
const WALL_POINTS: usize = 600;

/// Topic of robot `i`'s plot values.
pub fn robot_topic(i: usize) -> String {
    format!("/swarm/robot/{i}/live")
}

/// The tube's left wall γ + r_t·n, right wall γ − r_t·n and centre line γ, at most
/// [`WALL_POINTS`] points each (world frame, m): what every view draws of the tube.
pub fn tube_lines(tube: &CurveTube) -> [Vec<[f64; 2]>; 3] {
    let samples: Vec<_> = tube.samples().collect();
    let step = samples.len().div_ceil(WALL_POINTS).max(1);
    let mut walls = [Vec::new(), Vec::new(), Vec::new()];
    for s in samples.iter().step_by(step).chain(samples.last()) {
        let r_t = tube.half_width(s.s);
        for (k, side) in [1.0, -1.0, 0.0].into_iter().enumerate() {
            let p = s.point + s.normal * (side * r_t);
            walls[k].push([p.x, p.y]);
        }
    }
    walls
}

/// What does not change during a run: the tube lines and the safety radius.
pub struct SceneBase {
    tube: SceneEntity,
    /// r_s (m).
    r_s: f64,
    tube_geom: CurveTube,
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn pos(x: f64, y: f64, z: f64) -> Option<Vector3> {
    Some(Vector3 { x, y, z })
}

fn pose(x: f64, y: f64, yaw: f64) -> Option<Pose> {
    let q = Quaternion { x: 0.0, y: 0.0, z: (yaw / 2.0).sin(), w: (yaw / 2.0).cos() };
    Some(Pose { position: pos(x, y, 0.0), orientation: Some(q) })
}

/// RGBA of a robot state (blue active, green passed, red colliding, orange fallback).
pub fn state_rgba(s: RobotState) -> [f64; 4] {
    match s {
        RobotState::Active => [0.20, 0.45, 0.90, 0.9],
        RobotState::Passed => [0.20, 0.70, 0.30, 0.9],
        RobotState::Colliding => [0.90, 0.15, 0.15, 0.95],
        RobotState::Fallback => [0.95, 0.60, 0.10, 0.95],
    }
}

fn line(points: Vec<Point3>, thickness: f64, c: Option<Color>) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: pose(0.0, 0.0, 0.0),
        thickness,
        scale_invariant: true,
        points,
        color: c,
        ..Default::default()
    }
}

fn stamp(log_ns: u64) -> Timestamp {
    Timestamp::new((log_ns / 1_000_000_000) as u32, (log_ns % 1_000_000_000) as u32)
}

impl SceneBase {
    /// The tube's walls γ ± r_t·n and centre line γ, and r_s (m).
    pub fn new(tube: &CurveTube, r_s: f64) -> Self {
        let [left, right, centre] =
            tube_lines(tube).map(|l| l.into_iter().map(|[x, y]| Point3 { x, y, z: 0.0 }).collect());
        let wall = color(0.25, 0.25, 0.25, 1.0);
        let entity = SceneEntity {
            frame_id: FRAME_ID.into(),
            id: "tube".into(),
            lines: vec![line(left, 2.0, wall), line(right, 2.0, wall), line(centre, 1.0, color(0.6, 0.6, 0.6, 0.6))],
            ..Default::default()
        };
        SceneBase { tube: entity, r_s, tube_geom: tube.clone() }
    }

    fn robot(&self, i: usize, r: &RobotView, ts: Option<Timestamp>) -> SceneEntity {
        let [cr, cg, cb, ca] = state_rgba(r.state);
        let d = 2.0 * self.r_s;
        let disc = CylinderPrimitive {
            pose: pose(r.p[0], r.p[1], 0.0),
            size: pos(d, d, 0.02),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: color(cr, cg, cb, ca),
        };
        let ghost = r.p_hat.map(|q| SpherePrimitive {
            pose: pose(q[0], q[1], 0.0),
            size: pos(0.5 * d, 0.5 * d, 0.5 * d),
            color: color(cr, cg, cb, 0.35),
        });
        let arrow = r.v_c.filter(|v| v[0].hypot(v[1]) > 1e-9).map(|v| {
            let len = v[0].hypot(v[1]);
            ArrowPrimitive {
                pose: pose(r.p[0], r.p[1], v[1].atan2(v[0])),
                shaft_length: len,
                shaft_diameter: 0.15 * self.r_s,
                head_length: 0.5 * self.r_s,
                head_diameter: 0.4 * self.r_s,
                color: color(0.1, 0.1, 0.1, 0.9),
            }
        });
        SceneEntity {
            timestamp: ts,
            frame_id: FRAME_ID.into(),
            id: format!("robot/{i}"),
            cylinders: vec![disc],
            spheres: ghost.into_iter().collect(),
            arrows: arrow.into_iter().collect(),
            ..Default::default()
        }
    }

    /// The scene of `frame` at log time `log_ns` (Unix ns): every robot.
    pub fn scene(&self, frame: &Frame, log_ns: u64) -> SceneUpdate {
        let ts = Some(stamp(log_ns));
        let entities = frame.robots.iter().enumerate().map(|(i, r)| self.robot(i, r, ts)).collect();
        SceneUpdate { deletions: Vec::new(), entities }
    }

    /// The tube's scene at log time `log_ns` (Unix ns).
    pub fn tube(&self, log_ns: u64) -> SceneUpdate {
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity { timestamp: Some(stamp(log_ns)), ..self.tube.clone() }],
        }
    }

    /// Robot `i`'s plot values as JSON: t (s), d_t (m), drift (m), latencies (µs).
    pub fn robot_values(&self, frame: &Frame, i: usize) -> Vec<u8> {
        let r = &frame.robots[i];
        let d_t = self.tube_geom.project(&r.p.into()).d_t;
        json!({
            "t_s": frame.t_s, "d_t": d_t, "drift": r.drift, "state": r.state,
            "compute_us": r.compute_us, "sensor_to_command_us": r.sensor_to_command_us,
        })
        .to_string()
        .into_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::view::frame::RobotView;

    #[test]
    fn a_scene_has_the_tube_and_every_robot() {
        let prep = swarm_runtime::model::scenario::Scenario::load("paper-sim").unwrap().prepare().unwrap();
        let base = SceneBase::new(&prep.tube, prep.scenario.controller.r_s);
        let r = RobotView {
            p: [1.0, 2.0],
            p_hat: Some([1.1, 2.0]),
            v_c: Some([0.0, 1.0]),
            drift: 0.1,
            state: RobotState::Active,
            compute_us: None,
            sensor_to_command_us: None,
        };
        let f = Frame { t_s: 1.0, robots: vec![r; 3] };
        let s = base.scene(&f, 1_700_000_000_123_456_789);
        assert_eq!(s.entities.len(), 3);
        let tube = base.tube(0);
        assert_eq!(tube.entities[0].lines.len(), 3);
        assert!(tube.entities[0].lines[0].points.len() > 10);
        let robot = &s.entities[1];
        assert_eq!((robot.cylinders.len(), robot.spheres.len(), robot.arrows.len()), (1, 1, 1));
        let yaw = robot.arrows[0].pose.unwrap().orientation.unwrap();
        assert!((yaw.z - (std::f64::consts::FRAC_PI_4).sin()).abs() < 1e-12, "v_c along +y: yaw 90°");
        assert_eq!(robot.timestamp.unwrap().sec(), 1_700_000_000);
        let v: serde_json::Value = serde_json::from_slice(&base.robot_values(&f, 1)).unwrap();
        assert!(v["d_t"].as_f64().is_some());
    }
}
