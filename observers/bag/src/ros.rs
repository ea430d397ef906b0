//! The ROS 2 message types `run.mcap` carries: standard types only (`geometry_msgs`,
//! `nav_msgs`, `visualization_msgs`, `std_msgs`, `rcl_interfaces`, `rosgraph_msgs`), as
//! serde structs in the field order of their `.msg` definitions, so that `cdr-encoding`
//! writes exactly the CDR a ROS 2 publisher would. Each type's schema is its definition
//! in the `ros2msg` encoding rosbag2 writes: the type's own text, then every type it
//! uses, each after a line of `=` and `MSG: pkg/Name`, so that a reader without these
//! packages installed (Foxglove, `rosbags`) decodes the bag from the bag alone.

use serde::ser::SerializeTuple;
use serde::{Serialize, Serializer};

/// `builtin_interfaces/msg/Time`
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Time {
    /// seconds
    pub sec: i32,
    /// nanoseconds within the second
    pub nanosec: u32,
}

impl Time {
    /// Simulated time `t` seconds from the start of the run (ROS sim time starts at 0).
    pub fn from_secs(t: f64) -> Self {
        let ns = (t * 1e9).round().max(0.0) as u64;
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds, the MCAP log time.
    pub fn nanos(&self) -> u64 {
        self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// `builtin_interfaces/msg/Duration`
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct RosDuration {
    /// seconds
    pub sec: i32,
    /// nanoseconds
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Header {
    /// when
    pub stamp: Time,
    /// the frame the data is in
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Point {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
    /// z
    pub z: f64,
}

/// `geometry_msgs/msg/Vector3`
pub type Vector3 = Point;

/// `geometry_msgs/msg/Quaternion`
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Quaternion {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
    /// z
    pub z: f64,
    /// w
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity: what an agent without a vehicle carries (a point has no attitude).
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Pose {
    /// where
    pub position: Point,
    /// attitude (the identity for a point agent)
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseArray`
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct PoseArray {
    /// stamp and frame
    pub header: Header,
    /// index = agent id
    pub poses: Vec<Pose>,
}

/// `float64[36]`: serde derives arrays up to 32 only, and CDR writes a fixed array as its
/// elements, with no length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct PoseWithCovariance {
    /// pose
    pub pose: Pose,
    /// zero: the simulator's states are exact
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/Twist`
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Twist {
    /// velocity
    pub linear: Vector3,
    /// angular velocity (zero for a point agent)
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct TwistWithCovariance {
    /// twist
    pub twist: Twist,
    /// zero
    pub covariance: Covariance,
}

/// `nav_msgs/msg/Odometry`: an agent's true state, or its quadrotor's.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Odometry {
    /// stamp and frame (`world`)
    pub header: Header,
    /// the agent's own frame name (`agent-3`)
    pub child_frame_id: String,
    /// position and attitude, in the header's frame (`world`)
    pub pose: PoseWithCovariance,
    /// velocity and body rates in the child frame, the body's (ROS's convention): a
    /// vehicle's `R^T v` and `w`; a double integrator's world velocity (its frame has the
    /// world's axes) and zero
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/msg/Vector3Stamped`: an agent's applied input `sat(u_i)`.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Vector3Stamped {
    /// stamp and frame
    pub header: Header,
    /// the vector
    pub vector: Vector3,
}

/// `std_msgs/msg/MultiArrayDimension`
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct MultiArrayDimension {
    /// what the entries are
    pub label: String,
    /// entries
    pub size: u32,
    /// stride
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct MultiArrayLayout {
    /// dimensions
    pub dim: Vec<MultiArrayDimension>,
    /// offset of the first entry
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`: an agent's internal values, labelled in the layout.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Float64MultiArray {
    /// the labels
    pub layout: MultiArrayLayout,
    /// the values
    pub data: Vec<f64>,
}

/// `std_msgs/msg/ColorRGBA`
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct ColorRGBA {
    /// red, 0 to 1
    pub r: f32,
    /// green
    pub g: f32,
    /// blue
    pub b: f32,
    /// alpha
    pub a: f32,
}

/// `sensor_msgs/msg/CompressedImage` (a Marker's texture; empty here)
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct CompressedImage {
    /// header
    pub header: Header,
    /// format
    pub format: String,
    /// bytes
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct UVCoordinate {
    /// u
    pub u: f32,
    /// v
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile` (empty here)
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct MeshFile {
    /// name
    pub filename: String,
    /// bytes
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker` (the ROS 2 Humble and later definition)
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Marker {
    /// stamp and frame
    pub header: Header,
    /// namespace
    pub ns: String,
    /// id within the namespace
    pub id: i32,
    /// `Marker::*` shape
    #[serde(rename = "type")]
    pub kind: i32,
    /// 0 = add or modify
    pub action: i32,
    /// pose
    pub pose: Pose,
    /// size
    pub scale: Vector3,
    /// colour
    pub color: ColorRGBA,
    /// zero: until replaced
    pub lifetime: RosDuration,
    /// false
    pub frame_locked: bool,
    /// points of list markers
    pub points: Vec<Point>,
    /// per-point colours
    pub colors: Vec<ColorRGBA>,
    /// none
    pub texture_resource: String,
    /// none
    pub texture: CompressedImage,
    /// none
    pub uv_coordinates: Vec<UVCoordinate>,
    /// text of TEXT_VIEW_FACING
    pub text: String,
    /// none
    pub mesh_resource: String,
    /// none
    pub mesh_file: MeshFile,
    /// false
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// `visualization_msgs/msg/Marker` LINE_LIST
    pub const LINE_LIST: i32 = 5;
    /// SPHERE_LIST
    pub const SPHERE_LIST: i32 = 7;
    /// TEXT_VIEW_FACING
    pub const TEXT_VIEW_FACING: i32 = 9;
}

/// `visualization_msgs/msg/MarkerArray`
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct MarkerArray {
    /// the markers
    pub markers: Vec<Marker>,
}

/// `rcl_interfaces/msg/Log`: what `/rosout` carries; the run's events.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Log {
    /// when
    pub stamp: Time,
    /// 20 info, 30 warn, 40 error
    pub level: u8,
    /// the logger: `plant-sim`
    pub name: String,
    /// the event
    pub msg: String,
    /// source file (none)
    pub file: String,
    /// function (none)
    pub function: String,
    /// line (none)
    pub line: u32,
}

/// `rosgraph_msgs/msg/Clock`: simulated time, for `ros2 bag play --clock` consumers.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Clock {
    /// now
    pub clock: Time,
}

/// A message's CDR bytes as ROS 2 puts them on the wire and in a bag: the little-endian
/// encapsulation header (`00 01 00 00`), then the body.
pub fn cdr<T: Serialize>(msg: &T) -> Result<Vec<u8>, cdr_encoding::Error> {
    let body = cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg)?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0, 1, 0, 0]);
    out.extend_from_slice(&body);
    Ok(out)
}

const SEP: &str =
    "================================================================================\n";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const DURATION: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const POSE_ARRAY: &str = "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n";
const POSE_COV: &str = "Pose pose\nfloat64[36] covariance\n";
const TWIST: &str = "Vector3  linear\nVector3  angular\n";
const TWIST_COV: &str = "Twist twist\nfloat64[36] covariance\n";
const ODOMETRY: &str = "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n";
const VECTOR3_STAMPED: &str = "std_msgs/Header header\nVector3 vector\n";
const MULTI_DIM: &str = "string label\nuint32 size\nuint32 stride\n";
const MULTI_LAYOUT: &str = "MultiArrayDimension[] dim\nuint32 data_offset\n";
const F64_MULTI: &str = "MultiArrayLayout  layout\nfloat64[]         data\n";
const COLOR: &str = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const UV: &str = "float32 u\nfloat32 v\n";
const MESH_FILE: &str = "string filename\nuint8[] data\n";
const MARKER: &str = "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n";
const MARKER_ARRAY: &str = "Marker[] markers\n";
const LOG: &str = "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\nbuiltin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n";
const CLOCK: &str = "builtin_interfaces/Time clock\n";

/// A type's full schema: its text, then its dependencies'.
fn schema(own: &str, deps: &[(&str, &str)]) -> String {
    let mut s = own.to_string();
    for (name, text) in deps {
        s.push_str(SEP);
        s.push_str(&format!("MSG: {name}\n"));
        s.push_str(text);
    }
    s
}

/// `(type name, ros2msg schema)` of every type the bag writes.
pub fn schemas() -> Vec<(&'static str, String)> {
    let header = ("std_msgs/Header", HEADER);
    let time = ("builtin_interfaces/Time", TIME);
    let pose = [
        ("geometry_msgs/Pose", POSE),
        ("geometry_msgs/Point", POINT),
        ("geometry_msgs/Quaternion", QUATERNION),
    ];
    vec![
        (
            "geometry_msgs/msg/PoseArray",
            schema(POSE_ARRAY, &[header, time, pose[0], pose[1], pose[2]]),
        ),
        (
            "nav_msgs/msg/Odometry",
            schema(
                ODOMETRY,
                &[
                    header,
                    time,
                    ("geometry_msgs/PoseWithCovariance", POSE_COV),
                    pose[0],
                    pose[1],
                    pose[2],
                    ("geometry_msgs/TwistWithCovariance", TWIST_COV),
                    ("geometry_msgs/Twist", TWIST),
                    ("geometry_msgs/Vector3", VECTOR3),
                ],
            ),
        ),
        (
            "geometry_msgs/msg/Vector3Stamped",
            schema(
                VECTOR3_STAMPED,
                &[header, time, ("geometry_msgs/Vector3", VECTOR3)],
            ),
        ),
        (
            "std_msgs/msg/Float64MultiArray",
            schema(
                F64_MULTI,
                &[
                    ("std_msgs/MultiArrayLayout", MULTI_LAYOUT),
                    ("std_msgs/MultiArrayDimension", MULTI_DIM),
                ],
            ),
        ),
        (
            "visualization_msgs/msg/MarkerArray",
            schema(
                MARKER_ARRAY,
                &[
                    ("visualization_msgs/Marker", MARKER),
                    header,
                    time,
                    pose[0],
                    pose[1],
                    pose[2],
                    ("geometry_msgs/Vector3", VECTOR3),
                    ("std_msgs/ColorRGBA", COLOR),
                    ("builtin_interfaces/Duration", DURATION),
                    ("sensor_msgs/CompressedImage", COMPRESSED_IMAGE),
                    ("visualization_msgs/UVCoordinate", UV),
                    ("visualization_msgs/MeshFile", MESH_FILE),
                ],
            ),
        ),
        ("rcl_interfaces/msg/Log", schema(LOG, &[time])),
        ("rosgraph_msgs/msg/Clock", schema(CLOCK, &[time])),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_of_a_header_is_the_ros_bytes() {
        // what rclcpp writes for Header{stamp: 1 s 2 ns, frame_id: "w"}: encapsulation,
        // sec, nanosec, string length 2 (with its NUL), "w\0"
        let h = Header {
            stamp: Time { sec: 1, nanosec: 2 },
            frame_id: "w".into(),
        };
        assert_eq!(
            cdr(&h).unwrap(),
            vec![0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, b'w', 0]
        );
    }

    #[test]
    fn doubles_after_a_string_are_aligned_to_8_from_the_body_start() {
        // Header "" is 4 + 4 + 4 + 1 = 13 bytes; the first float64 of a Pose then starts
        // at body offset 16
        let a = PoseArray {
            header: Header::default(),
            poses: vec![Pose::default()],
        };
        let b = cdr(&a).unwrap();
        // 13 header + pad to 16 + u32 count 1 (16..20) + pad to 24 + 7 doubles
        assert_eq!(b.len(), 4 + 24 + 7 * 8);
        assert_eq!(&b[4 + 16..4 + 20], &[1, 0, 0, 0]);
        assert_eq!(
            f64::from_le_bytes(b[4 + 24 + 48..].try_into().unwrap()),
            1.0
        );
    }

    #[test]
    fn sim_time_converts_exactly() {
        let t = Time::from_secs(30.06);
        assert_eq!((t.sec, t.nanosec), (30, 60_000_000));
        assert_eq!(t.nanos(), 30_060_000_000);
    }

    #[test]
    fn every_schema_names_each_type_it_uses() {
        for (name, s) in schemas() {
            for line in s
                .lines()
                .filter(|l| !l.starts_with('=') && !l.starts_with("MSG:"))
            {
                let ty = line.split_whitespace().next().unwrap_or("");
                let ty = ty.trim_end_matches("[]").trim_end_matches("[36]");
                if ty.contains('/') {
                    let dep = format!("MSG: {ty}\n");
                    assert!(s.contains(&dep), "{name} uses {ty} without its definition");
                }
            }
        }
    }
}
