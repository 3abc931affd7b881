"""Fast decoders for the bulk of a demonstration: LaserScan and Odometry.

mcap_ros2's generic decoder reads every field, float arrays included, one
element at a time in Python; these read the fixed layouts with ``struct`` and
``np.frombuffer``. The reader checks them against the generic decoder on the
first message of every channel and keeps the generic one on any disagreement.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np


@dataclass
class Stamp:
    sec: int
    nanosec: int


@dataclass
class Header:
    stamp: Stamp
    frame_id: str


@dataclass
class LaserScan:
    header: Header
    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    intensities: np.ndarray


def _align(offset: int, size: int) -> int:
    # CDR aligns relative to the end of the 4-byte encapsulation header
    rem = (offset - 4) % size
    return offset + (size - rem if rem else 0)


def _read_header(data: bytes):
    """CDR encapsulation + std_msgs/Header -> (byte order, Header, offset after it)."""
    if len(data) < 4:
        raise ValueError("CDR data shorter than its 4-byte header")
    end = "<" if data[1] & 1 else ">"
    sec, nsec, flen = struct.unpack_from(end + "iII", data, 4)
    o = 16
    frame_id = data[o:o + flen].rstrip(b"\0").decode("utf-8")
    return end, Header(Stamp(sec, nsec), frame_id), _align(o + flen, 4)


def decode_laser_scan(data: bytes) -> LaserScan:
    end, header, o = _read_header(data)
    floats = struct.unpack_from(end + "7f", data, o)
    o += 28
    (n,) = struct.unpack_from(end + "I", data, o)
    o += 4
    ranges = np.frombuffer(data, dtype=end + "f4", count=n, offset=o)
    o += 4 * n
    (m,) = struct.unpack_from(end + "I", data, o)
    o += 4
    intensities = np.frombuffer(data, dtype=end + "f4", count=m, offset=o)
    return LaserScan(header, *floats, ranges, intensities)


def same_scan(a, b) -> bool:
    """Whether two decoded scans agree field by field (NaN equal to NaN)."""
    fields = ("angle_min", "angle_max", "angle_increment", "time_increment", "scan_time",
              "range_min", "range_max")
    if any(not np.isclose(getattr(a, f), getattr(b, f), rtol=0, atol=0, equal_nan=True)
           for f in fields):
        return False
    if (a.header.stamp.sec, a.header.stamp.nanosec, a.header.frame_id) != (
            b.header.stamp.sec, b.header.stamp.nanosec, b.header.frame_id):
        return False
    return (np.array_equal(np.asarray(a.ranges, np.float32), np.asarray(b.ranges, np.float32),
                           equal_nan=True)
            and np.array_equal(np.asarray(a.intensities, np.float32),
                               np.asarray(b.intensities, np.float32), equal_nan=True))


@dataclass
class Vec:
    x: float
    y: float
    z: float


@dataclass
class Quat:
    x: float
    y: float
    z: float
    w: float


@dataclass
class Pose:
    position: Vec
    orientation: Quat


@dataclass
class Twist:
    linear: Vec
    angular: Vec


@dataclass
class WithCovariance:
    pose: Pose | None
    twist: Twist | None
    covariance: np.ndarray


@dataclass
class Odometry:
    header: Header
    child_frame_id: str
    pose: WithCovariance
    twist: WithCovariance


def decode_odometry(data: bytes) -> Odometry:
    end, header, o = _read_header(data)
    (clen,) = struct.unpack_from(end + "I", data, o)
    o += 4
    child = data[o:o + clen].rstrip(b"\0").decode("utf-8")
    o = _align(o + clen, 8)
    v = np.frombuffer(data, dtype=end + "f8", count=85, offset=o)
    p = [float(x) for x in v[:7]]
    t = [float(x) for x in v[43:49]]
    pose = WithCovariance(Pose(Vec(*p[:3]), Quat(*p[3:7])), None, v[7:43])
    twist = WithCovariance(None, Twist(Vec(*t[:3]), Vec(*t[3:6])), v[49:85])
    return Odometry(header, child, pose, twist)


def same_odometry(a, b) -> bool:
    pa, pb = a.pose.pose, b.pose.pose
    ta, tb = a.twist.twist, b.twist.twist
    va = [pa.position.x, pa.position.y, pa.position.z, pa.orientation.x, pa.orientation.y,
          pa.orientation.z, pa.orientation.w, ta.linear.x, ta.linear.y, ta.linear.z,
          ta.angular.x, ta.angular.y, ta.angular.z]
    vb = [pb.position.x, pb.position.y, pb.position.z, pb.orientation.x, pb.orientation.y,
          pb.orientation.z, pb.orientation.w, tb.linear.x, tb.linear.y, tb.linear.z,
          tb.angular.x, tb.angular.y, tb.angular.z]
    return (np.array_equal(va, vb, equal_nan=True)
            and (a.header.stamp.sec, a.header.stamp.nanosec, a.header.frame_id,
                 a.child_frame_id) == (b.header.stamp.sec, b.header.stamp.nanosec,
                                       b.header.frame_id, b.child_frame_id)
            and np.array_equal(np.asarray(a.pose.covariance), np.asarray(b.pose.covariance),
                               equal_nan=True)
            and np.array_equal(np.asarray(a.twist.covariance),
                               np.asarray(b.twist.covariance), equal_nan=True))


# type name -> (fast decoder, agreement check against the generic decoder)
FAST = {
    "sensor_msgs/msg/LaserScan": (decode_laser_scan, same_scan),
    "nav_msgs/msg/Odometry": (decode_odometry, same_odometry),
}
