//! `ros2msg` schema texts for the types the project writes into bags: the message's
//! definition, then each type it uses after a line of 80 '=' and `MSG: pkg/Type`, as
//! rosbag2 writes them (../shared/FIELD-NOTES.md).

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const STRING: &str = "string data\n";
const FLOAT64: &str = "float64 data\n";
const CLOCK: &str = "builtin_interfaces/Time clock\n";
const IMAGE: &str = "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n";
const JOINT_STATE: &str = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n";
const ANSWER: &str = include_str!("../../msg/msg/TargetAreaLikelihoodArray.msg");
const AREA: &str = include_str!("../../msg/msg/TargetAreaLikelihood.msg");
const UNSCORED: &str = include_str!("../../msg/msg/UnscoredArea.msg");

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(&"=".repeat(80));
        s.push_str(&format!("\nMSG: {name}\n{text}"));
    }
    s
}

/// The schema text of a ROS type name (`pkg/msg/Type`), or None for a type the
/// project does not know.
pub fn schema(type_name: &str) -> Option<String> {
    let header = [
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ];
    Some(match type_name {
        "std_msgs/msg/String" => STRING.to_string(),
        "std_msgs/msg/Float64" => FLOAT64.to_string(),
        "builtin_interfaces/msg/Time" => TIME.to_string(),
        "rosgraph_msgs/msg/Clock" => with_deps(CLOCK, &header[1..]),
        "sensor_msgs/msg/Image" => with_deps(IMAGE, &header),
        "sensor_msgs/msg/JointState" => with_deps(JOINT_STATE, &header),
        "mmcgan_msgs/msg/TargetAreaLikelihoodArray" => with_deps(
            ANSWER,
            &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                ("mmcgan_msgs/TargetAreaLikelihood", AREA),
                ("mmcgan_msgs/UnscoredArea", UNSCORED),
            ],
        ),
        _ => return None,
    })
}
