"""ROS 2 message definitions and builders for the demonstration topics.

The definitions are the upstream ``.msg`` texts (Humble/Jazzy; unchanged for
these types), so files we write carry ``ros2msg`` schemas that Foxglove,
``ros2 bag`` and rosbags decode without a ROS install, and files whose schemas
are missing or in IDL can still be decoded with the same texts.
"""

from __future__ import annotations

import math

_RAW = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/msg/String": "string data\n",
    "std_msgs/msg/Float32": "float32 data\n",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/msg/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/msg/Twist": "Vector3 linear\nVector3 angular\n",
    "geometry_msgs/msg/TwistStamped": "std_msgs/Header header\nTwist twist\n",
    "geometry_msgs/msg/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
    "nav_msgs/msg/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n"
    ),
    "sensor_msgs/msg/LaserScan": (
        "std_msgs/Header header\n"
        "float32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\n"
        "float32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n"
    ),
}

_PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
    "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring",
}


def normalize_type(name: str) -> str:
    """``pkg/Name`` and ``pkg/msg/Name`` both name the same ROS 2 type."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def _deps(type_name: str) -> list[str]:
    pkg = type_name.split("/")[0]
    out = []
    for line in _RAW[type_name].splitlines():
        field_type = line.split()[0].split("[")[0]
        if field_type in _PRIMITIVES:
            continue
        full = normalize_type(field_type if "/" in field_type else f"{pkg}/{field_type}")
        out.append(full)
    return out


def _concatenated(type_name: str) -> str:
    # rosbag2's format: the top-level text, then every (transitive) dependency
    # once, each introduced by a line of 80 '=' and "MSG: pkg/Name".
    seen: list[str] = []
    stack = list(_deps(type_name))
    while stack:
        dep = stack.pop(0)
        if dep in seen:
            continue
        seen.append(dep)
        stack.extend(_deps(dep))
    parts = [_RAW[type_name]]
    for dep in seen:
        pkg, _, name = dep.split("/")
        parts.append("=" * 80 + f"\nMSG: {pkg}/{name}\n" + _RAW[dep])
    return "\n".join(parts)


MSGDEFS: dict[str, str] = {t: _concatenated(t) for t in _RAW}

LASER_SCAN = "sensor_msgs/msg/LaserScan"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
STRING = "std_msgs/msg/String"
FLOAT32 = "std_msgs/msg/Float32"


def _qos_yaml(reliability: int) -> str:
    # rosbag2 (Humble) spelling with integer enums; history 3 = UNKNOWN, as
    # rosbag2 itself records publishers' profiles, durability 2 = VOLATILE,
    # liveliness 1 = AUTOMATIC, durations "infinite".
    inf = "    sec: 2147483647\n    nsec: 4294967295\n"
    return (
        "- history: 3\n  depth: 0\n"
        f"  reliability: {reliability}\n  durability: 2\n"
        "  deadline:\n" + inf
        + "  lifespan:\n" + inf
        + "  liveliness: 1\n"
        "  liveliness_lease_duration:\n" + inf
        + "  avoid_ros_namespace_conventions: false"
    )


QOS_RELIABLE = _qos_yaml(1)
# Sensor data is published best-effort on a TurtleBot3 (sensor_data profile).
QOS_BEST_EFFORT = _qos_yaml(2)


def stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def header(t_ns: int, frame_id: str) -> dict:
    return {"stamp": stamp(t_ns), "frame_id": frame_id}


def quaternion_from_yaw(yaw: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}


def yaw_from_quaternion(q) -> float:
    """Heading of a (possibly tilted) orientation, as tf2's getYaw computes it."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def laser_scan(t_ns, ranges, angle_min, angle_increment, range_min, range_max,
               scan_time=0.1, frame_id="base_scan") -> dict:
    ranges = [float(r) for r in ranges]
    return {
        "header": header(t_ns, frame_id),
        "angle_min": float(angle_min),
        "angle_max": float(angle_min + angle_increment * (len(ranges) - 1)),
        "angle_increment": float(angle_increment),
        "time_increment": 0.0,
        "scan_time": float(scan_time),
        "range_min": float(range_min),
        "range_max": float(range_max),
        "ranges": ranges,
        "intensities": [],
    }


def twist(linear: float, angular: float) -> dict:
    return {
        "linear": {"x": float(linear), "y": 0.0, "z": 0.0},
        "angular": {"x": 0.0, "y": 0.0, "z": float(angular)},
    }


def pose(x: float, y: float, yaw: float) -> dict:
    return {"position": {"x": float(x), "y": float(y), "z": 0.0},
            "orientation": quaternion_from_yaw(float(yaw))}


def odometry(t_ns, x, y, yaw, linear=0.0, angular=0.0) -> dict:
    return {
        "header": header(t_ns, "odom"),
        "child_frame_id": "base_footprint",
        "pose": {"pose": pose(x, y, yaw), "covariance": [0.0] * 36},
        "twist": {"twist": twist(linear, angular), "covariance": [0.0] * 36},
    }


def pose_stamped(t_ns, x, y, yaw=0.0, frame_id="odom") -> dict:
    return {"header": header(t_ns, frame_id), "pose": pose(x, y, yaw)}
