//! The ROS 2 messages the bridge speaks, as serde types whose field order is the CDR order of
//! their `.msg` definitions (ROS 2 Jazzy's common_interfaces, and `swarm_msgs` of this
//! repository, `ros2/swarm_msgs/msg/`), and each one's definition text ([`RosMessage::DEF`]) for
//! rosbag2 schemas. `tests.rs` checks every type against its definition field by field.

use ros2_client::Message;
use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A ROS 2 message type: its package, name and `.msg` definition (without dependencies).
pub trait RosMessage: Message + Serialize + for<'de> Deserialize<'de> + Clone + 'static {
    /// `geometry_msgs`, …
    const PACKAGE: &'static str;
    /// `Vector3`, …
    const NAME: &'static str;
    /// The `.msg` text.
    const DEF: &'static str;
    /// The message types its definition refers to, each once, depth first (`pkg/Name`).
    fn deps() -> Vec<(&'static str, &'static str, &'static str)>;

    /// `pkg/msg/Name`, the ROS 2 type name.
    fn type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
}

macro_rules! ros_msg {
    ($t:ident, $pkg:literal, $def:expr, [$($dep:ident),*]) => {
        impl Message for $t {}
        impl RosMessage for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = stringify!($t);
            const DEF: &'static str = $def;
            fn deps() -> Vec<(&'static str, &'static str, &'static str)> {
                #[allow(unused_mut)]
                let mut v: Vec<(&'static str, &'static str, &'static str)> = Vec::new();
                $(
                    for d in <$dep as RosMessage>::deps().into_iter()
                        .chain([(<$dep as RosMessage>::PACKAGE, <$dep as RosMessage>::NAME, <$dep as RosMessage>::DEF)])
                    {
                        if !v.iter().any(|x| x.0 == d.0 && x.1 == d.1) {
                            v.push(d);
                        }
                    }
                )*
                v
            }
        }
    };
}

/// builtin_interfaces/Time.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}
ros_msg!(Time, "builtin_interfaces", "int32 sec\nuint32 nanosec\n", []);

impl Time {
    /// A time in ns on the run's clock (simulated time since the start); saturates past 2³¹ s.
    pub fn from_ns(ns: u64) -> Self {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        Time { sec, nanosec: (ns % 1_000_000_000) as u32 }
    }

    /// The time in ns, `None` if negative or the nanoseconds are out of range.
    pub fn to_ns(self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + self.nanosec as u64)
    }
}

/// builtin_interfaces/Duration.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}
ros_msg!(Duration, "builtin_interfaces", "int32 sec\nuint32 nanosec\n", []);

/// std_msgs/Header.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}
ros_msg!(Header, "std_msgs", "builtin_interfaces/Time stamp\nstring frame_id\n", [Time]);

/// std_msgs/ColorRGBA.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}
ros_msg!(ColorRGBA, "std_msgs", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n", []);

/// geometry_msgs/Point.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_msg!(Point, "geometry_msgs", "float64 x\nfloat64 y\nfloat64 z\n", []);

/// geometry_msgs/Vector3.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_msg!(Vector3, "geometry_msgs", "float64 x\nfloat64 y\nfloat64 z\n", []);

/// geometry_msgs/Quaternion.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}
ros_msg!(Quaternion, "geometry_msgs", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n", []);

impl Default for Quaternion {
    /// The identity (the `.msg` defaults).
    fn default() -> Self {
        Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

/// geometry_msgs/Pose.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}
ros_msg!(Pose, "geometry_msgs", "Point position\nQuaternion orientation\n", [Point, Quaternion]);

/// A row-major 6×6 covariance (`float64[36]`: a CDR array, no length).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Covariance([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(36)?;
        for x in &self.0 {
            t.serialize_element(x)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (k, x) in c.iter_mut().enumerate() {
                    *x = seq.next_element()?.ok_or_else(|| de::Error::invalid_length(k, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// geometry_msgs/PoseWithCovariance.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}
ros_msg!(PoseWithCovariance, "geometry_msgs", "Pose pose\nfloat64[36] covariance\n", [Pose]);

/// geometry_msgs/Twist.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}
ros_msg!(Twist, "geometry_msgs", "Vector3 linear\nVector3 angular\n", [Vector3]);

/// geometry_msgs/TwistWithCovariance.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}
ros_msg!(TwistWithCovariance, "geometry_msgs", "Twist twist\nfloat64[36] covariance\n", [Twist]);

/// geometry_msgs/Accel.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Accel {
    pub linear: Vector3,
    pub angular: Vector3,
}
ros_msg!(Accel, "geometry_msgs", "Vector3 linear\nVector3 angular\n", [Vector3]);

/// geometry_msgs/AccelStamped.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct AccelStamped {
    pub header: Header,
    pub accel: Accel,
}
ros_msg!(AccelStamped, "geometry_msgs", "std_msgs/Header header\nAccel accel\n", [Header, Accel]);

/// geometry_msgs/Transform.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}
ros_msg!(Transform, "geometry_msgs", "Vector3 translation\nQuaternion rotation\n", [Vector3, Quaternion]);

/// geometry_msgs/TransformStamped.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}
ros_msg!(
    TransformStamped,
    "geometry_msgs",
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    [Header, Transform]
);

/// nav_msgs/Odometry.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}
ros_msg!(
    Odometry,
    "nav_msgs",
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    [Header, PoseWithCovariance, TwistWithCovariance]
);

/// tf2_msgs/TFMessage.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}
ros_msg!(TFMessage, "tf2_msgs", "geometry_msgs/TransformStamped[] transforms\n", [TransformStamped]);

/// rosgraph_msgs/Clock.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Clock {
    pub clock: Time,
}
ros_msg!(Clock, "rosgraph_msgs", "builtin_interfaces/Time clock\n", [Time]);

/// sensor_msgs/CompressedImage (inside a Marker: its texture).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}
ros_msg!(CompressedImage, "sensor_msgs", "std_msgs/Header header\nstring format\nuint8[] data\n", [Header]);

/// visualization_msgs/UVCoordinate.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}
ros_msg!(UVCoordinate, "visualization_msgs", "float32 u\nfloat32 v\n", []);

/// visualization_msgs/MeshFile.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}
ros_msg!(MeshFile, "visualization_msgs", "string filename\nuint8[] data\n", []);

/// visualization_msgs/Marker (ROS 2 Jazzy: with texture, UV coordinates and mesh file).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub type_: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}
ros_msg!(
    Marker,
    "visualization_msgs",
    "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n",
    [Header, Pose, Vector3, ColorRGBA, Duration, Point, CompressedImage, UVCoordinate, MeshFile]
);

/// Marker types and actions used here.
pub mod marker {
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const ADD: i32 = 0;
}

/// visualization_msgs/MarkerArray.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}
ros_msg!(MarkerArray, "visualization_msgs", "Marker[] markers\n", [Marker]);

/// swarm_msgs/Neighbor (`ros2/swarm_msgs/msg/Neighbor.msg`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Neighbor {
    pub p: [f64; 2],
    pub v: [f64; 2],
}
ros_msg!(Neighbor, "swarm_msgs", include_str!("../swarm_msgs/msg/Neighbor.msg"), []);

/// swarm_msgs/Neighbors (`ros2/swarm_msgs/msg/Neighbors.msg`).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Neighbors {
    pub header: Header,
    pub robot: u32,
    pub truncated: u32,
    pub neighbors: Vec<Neighbor>,
}
ros_msg!(Neighbors, "swarm_msgs", include_str!("../swarm_msgs/msg/Neighbors.msg"), [Header, Neighbor]);

/// swarm_msgs/RobotStates (`ros2/swarm_msgs/msg/RobotStates.msg`).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct RobotStates {
    pub header: Header,
    pub active: Vec<bool>,
}
ros_msg!(RobotStates, "swarm_msgs", include_str!("../swarm_msgs/msg/RobotStates.msg"), [Header]);

/// The rosbag2 `ros2msg` schema text of `M`: its definition, then every dependency's after a
/// line of 80 `=` and `MSG: pkg/Name` (as rosbag2 writes it).
pub fn schema_text<M: RosMessage>() -> String {
    let mut s = M::DEF.to_string();
    for (pkg, name, def) in M::deps() {
        s.push_str(&"=".repeat(80));
        s.push_str(&format!("\nMSG: {pkg}/{name}\n{def}"));
    }
    s
}
