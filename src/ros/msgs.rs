//! The ROS 2 message types dmbd writes and reads, as serde structs whose field order is the
//! CDR wire order, with their `.msg` definitions (the `ros2msg` schemas MCAP readers and
//! Foxglove decode with).
//!
//! The definitions are those of ROS 2 Humble through Jazzy (`visualization_msgs/Marker`
//! with its texture and mesh fields); `tests/ros_mcap.py` checks every message against an
//! independent store of the Jazzy definitions.

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, `0 … 999 999 999`.
    pub nanosec: u32,
}

impl Time {
    /// `ns` nanoseconds since the epoch (clamped to what the message can hold).
    pub fn from_nanos(ns: u64) -> Self {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        Time {
            sec,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch (0 for a negative time).
    pub fn nanos(&self) -> u64 {
        u64::try_from(self.sec).unwrap_or(0) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the data holds.
    pub stamp: Time,
    /// The frame the data is expressed in.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// The rotation by `yaw` (rad) about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (yaw / 2.0).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The rotation's yaw about +z, in (−π, π].
    pub fn yaw(&self) -> f64 {
        let siny = 2.0 * (self.w * self.z + self.x * self.y);
        let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        let a = siny.atan2(cosy);
        if a <= -std::f64::consts::PI {
            a + std::f64::consts::TAU
        } else {
            a
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// `nav_msgs/msg/Path`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Stamp and frame of the path.
    pub header: Header,
    /// The poses, in time order.
    pub poses: Vec<PoseStamped>,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation (m).
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// Child frame in the parent frame.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    /// Red, 0 … 1.
    pub r: f32,
    /// Green, 0 … 1.
    pub g: f32,
    /// Blue, 0 … 1.
    pub b: f32,
    /// Opacity, 0 … 1.
    pub a: f32,
}

/// `sensor_msgs/msg/CompressedImage` (only as a marker's empty texture).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and frame.
    pub header: Header,
    /// Image format.
    pub format: String,
    /// Image bytes.
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile` (only as a marker's empty mesh).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name.
    pub filename: String,
    /// File bytes.
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker` (Humble and later).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace; with `id` it names the marker.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape ([`Marker::CUBE`], …).
    #[serde(rename = "type")]
    pub kind: i32,
    /// [`Marker::ADD`] or a deletion.
    pub action: i32,
    /// Pose of the shape's centre in `header.frame_id`.
    pub pose: Pose,
    /// Size (m): for a cube its edges, for a cylinder its diameters and height.
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// How long it stays (0: until replaced).
    pub lifetime: Duration,
    /// Whether it moves with its frame.
    pub frame_locked: bool,
    /// Points of line and list shapes.
    pub points: Vec<Point>,
    /// Per-point colours.
    pub colors: Vec<ColorRgba>,
    /// Texture URI (unused).
    pub texture_resource: String,
    /// Texture (unused).
    pub texture: CompressedImage,
    /// Texture coordinates (unused).
    pub uv_coordinates: Vec<UvCoordinate>,
    /// Text of text markers.
    pub text: String,
    /// Mesh URI (unused).
    pub mesh_resource: String,
    /// Mesh (unused).
    pub mesh_file: MeshFile,
    /// Mesh materials flag (unused).
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// A box.
    pub const CUBE: i32 = 1;
    /// A sphere.
    pub const SPHERE: i32 = 2;
    /// A cylinder along z.
    pub const CYLINDER: i32 = 3;
    /// A polyline through `points`.
    pub const LINE_STRIP: i32 = 4;
    /// Text facing the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Add or replace.
    pub const ADD: i32 = 0;
    /// Remove every marker (of the namespace).
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

/// `std_msgs/msg/String`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

/// A message type: its ROS name and `.msg` definition, and the types it uses.
struct Definition {
    name: &'static str,
    text: &'static str,
    uses: &'static [&'static str],
}

/// Every definition, by name (`package/Type`).
const DEFINITIONS: &[Definition] = &[
    Definition {
        name: "builtin_interfaces/Time",
        text: "int32 sec\nuint32 nanosec\n",
        uses: &[],
    },
    Definition {
        name: "builtin_interfaces/Duration",
        text: "int32 sec\nuint32 nanosec\n",
        uses: &[],
    },
    Definition {
        name: "std_msgs/Header",
        text: "builtin_interfaces/Time stamp\nstring frame_id\n",
        uses: &["builtin_interfaces/Time"],
    },
    Definition {
        name: "std_msgs/ColorRGBA",
        text: "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
        uses: &[],
    },
    Definition {
        name: "std_msgs/String",
        text: "string data\n",
        uses: &[],
    },
    Definition {
        name: "geometry_msgs/Point",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        uses: &[],
    },
    Definition {
        name: "geometry_msgs/Vector3",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        uses: &[],
    },
    Definition {
        name: "geometry_msgs/Quaternion",
        text: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        uses: &[],
    },
    Definition {
        name: "geometry_msgs/Pose",
        text: "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        uses: &["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    },
    Definition {
        name: "geometry_msgs/PoseStamped",
        text: "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        uses: &["std_msgs/Header", "geometry_msgs/Pose"],
    },
    Definition {
        name: "geometry_msgs/Transform",
        text: "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
        uses: &["geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
    },
    Definition {
        name: "geometry_msgs/TransformStamped",
        text: "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
        uses: &["std_msgs/Header", "geometry_msgs/Transform"],
    },
    Definition {
        name: "nav_msgs/Path",
        text: "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        uses: &["std_msgs/Header", "geometry_msgs/PoseStamped"],
    },
    Definition {
        name: "tf2_msgs/TFMessage",
        text: "geometry_msgs/TransformStamped[] transforms\n",
        uses: &["geometry_msgs/TransformStamped"],
    },
    Definition {
        name: "sensor_msgs/CompressedImage",
        text: "std_msgs/Header header\nstring format\nuint8[] data\n",
        uses: &["std_msgs/Header"],
    },
    Definition {
        name: "visualization_msgs/UVCoordinate",
        text: "float32 u\nfloat32 v\n",
        uses: &[],
    },
    Definition {
        name: "visualization_msgs/MeshFile",
        text: "string filename\nuint8[] data\n",
        uses: &[],
    },
    Definition {
        name: "visualization_msgs/Marker",
        text: "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\n\
               int32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\n\
               int32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\n\
               int32 TRIANGLE_LIST=11\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\n\
               int32 DELETEALL=3\n\
               std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
               geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
               builtin_interfaces/Duration lifetime\nbool frame_locked\n\
               geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\n\
               string texture_resource\nsensor_msgs/CompressedImage texture\n\
               visualization_msgs/UVCoordinate[] uv_coordinates\nstring text\n\
               string mesh_resource\nvisualization_msgs/MeshFile mesh_file\n\
               bool mesh_use_embedded_materials\n",
        uses: &[
            "std_msgs/Header",
            "geometry_msgs/Pose",
            "geometry_msgs/Vector3",
            "std_msgs/ColorRGBA",
            "builtin_interfaces/Duration",
            "geometry_msgs/Point",
            "sensor_msgs/CompressedImage",
            "visualization_msgs/UVCoordinate",
            "visualization_msgs/MeshFile",
        ],
    },
    Definition {
        name: "visualization_msgs/MarkerArray",
        text: "visualization_msgs/Marker[] markers\n",
        uses: &["visualization_msgs/Marker"],
    },
];

/// The `ros2msg` schema of `name` (`package/Type`): its definition, then every type it
/// uses, each after a line of 80 `=` and `MSG: package/Type` (the MCAP registry's layout).
/// `None` for a type not in this module.
pub fn schema(name: &str) -> Option<String> {
    let find = |n: &str| DEFINITIONS.iter().find(|d| d.name == n);
    let top = find(name)?;
    let mut order: Vec<&'static str> = Vec::new();
    let mut stack: Vec<&'static str> = top.uses.iter().rev().copied().collect();
    while let Some(n) = stack.pop() {
        if order.contains(&n) {
            continue;
        }
        order.push(n);
        if let Some(d) = find(n) {
            stack.extend(d.uses.iter().rev().copied());
        }
    }
    let mut s = top.text.to_string();
    for n in order {
        let d = find(n)?;
        s.push_str(&"=".repeat(80));
        s.push_str("\nMSG: ");
        s.push_str(d.name);
        s.push('\n');
        s.push_str(d.text);
    }
    Some(s)
}

/// The DDS-level `package/msg/Type` name of `package/Type`.
pub fn full_name(name: &str) -> String {
    match name.split_once('/') {
        Some((pkg, ty)) => format!("{pkg}/msg/{ty}"),
        None => name.to_string(),
    }
}

/// `msg` CDR-encoded as ROS 2 sends it: the 4-byte encapsulation header of little-endian
/// plain CDR (`00 01 00 00`), then the body.
pub fn to_cdr<T: Serialize>(msg: &T) -> Result<Vec<u8>, cdr_encoding::Error> {
    let mut out = vec![0u8, 1, 0, 0];
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, msg)?;
    Ok(out)
}

/// A message back from [`to_cdr`]'s encoding (little- or big-endian plain CDR).
pub fn from_cdr<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, cdr_encoding::Error> {
    let body = bytes.get(4..).unwrap_or(&[]);
    match bytes.get(1) {
        Some(0) => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body).map(|(m, _)| m),
        _ => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body).map(|(m, _)| m),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_use_is_defined_and_schemas_list_each_dependency_once() {
        for d in DEFINITIONS {
            let s = schema(d.name).expect("defined");
            for u in d.uses {
                assert!(DEFINITIONS.iter().any(|e| e.name == *u), "{u}");
                assert_eq!(s.matches(&format!("MSG: {u}\n")).count(), 1, "{}", d.name);
            }
        }
        let s = schema("visualization_msgs/MarkerArray").unwrap();
        assert!(s.starts_with("visualization_msgs/Marker[] markers\n"));
        assert!(s.contains("MSG: builtin_interfaces/Time\n"));
    }

    #[test]
    fn cdr_round_trips_and_aligns_doubles_after_the_header() {
        let p = PoseStamped {
            header: Header {
                stamp: Time { sec: 3, nanosec: 7 },
                frame_id: "map".into(),
            },
            pose: Pose {
                position: Point {
                    x: 1.5,
                    y: -2.0,
                    z: 0.25,
                },
                orientation: Quaternion::from_yaw(0.5),
            },
        };
        let b = to_cdr(&p).unwrap();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        // body: sec, nanosec, string length 4, "map\0" (16 bytes), then x at body offset 16
        assert_eq!(&b[12..16], &4u32.to_le_bytes());
        assert_eq!(&b[16..20], b"map\0");
        assert_eq!(f64::from_le_bytes(b[20..28].try_into().unwrap()), 1.5);
        assert_eq!(from_cdr::<PoseStamped>(&b).unwrap(), p);
    }

    #[test]
    fn yaw_round_trips_in_the_half_open_interval() {
        for y in [-3.0, -1.0, 0.0, 0.7, 3.1, std::f64::consts::PI] {
            assert!((Quaternion::from_yaw(y).yaw() - y).abs() < 1e-12, "{y}");
        }
    }
}
