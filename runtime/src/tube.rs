//! Curve virtual tube (SPEC §3): a smooth generating curve γ(s) through waypoints (arc length s),
//! open or closed, with a half-width r_t(s); projection of a point to its cross-section.
//!
//! API CONTRACT (other crates are written against it; keep the signatures):

use nalgebra::Vector2;

/// Half-width r_t(s) of the tube.
#[derive(Debug, Clone, PartialEq)]
pub enum HalfWidth {
    /// Constant half-width (m).
    Constant(f64),
    /// Knots (s in m of arc length, r_t in m), s strictly increasing; smooth between knots,
    /// constant before the first and after the last knot.
    Profile(Vec<(f64, f64)>),
}

/// Why a tube could not be built.
#[derive(Debug, Clone, PartialEq)]
pub struct TubeError {
    /// Which input is wrong: "waypoints", "half_width", "half_width_profile".
    pub field: &'static str,
    pub message: String,
}

/// The cross-section through a point p (SPEC §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the nearest curve point s(p) (m); < 0 or > length beyond an open end.
    pub s: f64,
    /// Unit tangent t_c(p) there, pointing towards the finishing line.
    pub t_c: Vector2<f64>,
    /// Left unit normal n = R(+90°)·t_c.
    pub n: Vector2<f64>,
    /// Middle point m(p) = γ(s(p)) (m).
    pub m: Vector2<f64>,
    /// Half-width r_t(p) (m).
    pub r_t: f64,
    /// p − m(p) (m).
    pub offset: Vector2<f64>,
    /// Distance to the wall inside the cross-section, d_t = r_t − ‖p − m‖ (m); negative outside.
    pub d_t: f64,
}

/// A curve virtual tube.
#[derive(Debug, Clone)]
pub struct CurveTube {
    _todo: (),
}

impl CurveTube {
    /// Builds the tube through `waypoints` (≥ 2 distinct for open, ≥ 3 for closed).
    pub fn new(waypoints: &[Vector2<f64>], closed: bool, half_width: HalfWidth) -> Result<Self, TubeError> {
        let _ = (waypoints, closed, half_width);
        todo!()
    }
    /// Total arc length L (m).
    pub fn length(&self) -> f64 {
        todo!()
    }
    /// Closed loop?
    pub fn closed(&self) -> bool {
        todo!()
    }
    /// γ(s) (m); s is wrapped for a closed tube, extended straight beyond an open end.
    pub fn point(&self, s: f64) -> Vector2<f64> {
        let _ = s;
        todo!()
    }
    /// Unit tangent at s.
    pub fn tangent(&self, s: f64) -> Vector2<f64> {
        let _ = s;
        todo!()
    }
    /// Left unit normal at s.
    pub fn normal(&self, s: f64) -> Vector2<f64> {
        let _ = s;
        todo!()
    }
    /// Signed curvature κ_r(s) (1/m, positive turning left).
    pub fn curvature(&self, s: f64) -> f64 {
        let _ = s;
        todo!()
    }
    /// r_t(s) (m).
    pub fn half_width(&self, s: f64) -> f64 {
        let _ = s;
        todo!()
    }
    /// Cross-section through p.
    pub fn project(&self, p: &Vector2<f64>) -> Projection {
        let _ = p;
        todo!()
    }
    /// Has a robot at true position p crossed the finishing line (open tubes only; false if closed)?
    pub fn has_passed(&self, p: &Vector2<f64>) -> bool {
        let _ = p;
        todo!()
    }
    /// Checks r_t(s) < curvature radius 1/|κ(s)| everywhere; Err names the first s where not.
    pub fn check_curvature(&self) -> Result<(), TubeError> {
        todo!()
    }
}
