"""ROS 2 messages -> a navigation env's observation, in NumPy (no JAX): the one implementation
that `jaxnav.demos.load` (recordings) and `jaxnav.ros2` (the node, replay, the closed loop) use.

* LaserScan: any beam count and angle range; each env beam reads the recorded beam nearest its
  angle (`convert.beam_indices`: within 1 degree, the scan must cover every env angle and reach
  the env's range_max), and readings are cleaned as the studies do on the real robot
  (`clean_ranges`: inf (no return) -> range_max, NaN -> 0, beyond range_max -> range_max).
* Odometry: the base pose (x, y, yaw by tf2's getYaw).
* geometry_msgs/PoseStamped (the goal): its (x, y) in the odometry frame.

`jaxnav.policy.build_observation` then assembles the env's vector (nav: ranges / range_max,
distance, angle, last command; robotis: ranges, rounded heading and distance, minimum range and
its index); tests check it against the env's own JAX functions.
"""
from __future__ import annotations

import numpy as np

from . import rosmsg
from .convert import ScanLayout, beam_indices, clean_ranges


def layout_of_scan(msg) -> ScanLayout:
    return ScanLayout(len(msg.ranges), float(msg.angle_min), float(msg.angle_increment), float(msg.range_max))


def scan_ranges(ranges, idx: np.ndarray, range_max: float) -> np.ndarray:
    """Recorded ranges ([..., n] raw, as published) -> the env's beams ([..., B]), cleaned."""
    return clean_ranges(np.asarray(ranges)[..., idx], range_max)


class ScanResampler:
    """A LaserScan's ranges on the env's beams: indices worked out once per scan layout."""

    def __init__(self, env_angles, range_max: float, source: str = "/scan"):
        self.env_angles = np.asarray(env_angles, np.float64)
        self.range_max = float(range_max)
        self.source = source
        self._layout: ScanLayout | None = None
        self._idx: np.ndarray | None = None

    def indices(self, msg) -> np.ndarray:
        layout = layout_of_scan(msg)
        if self._layout is None or not layout.same_as(self._layout):
            self._idx = beam_indices(layout, self.env_angles, self.range_max, self.source)
            self._layout = layout
        return self._idx

    def __call__(self, msg) -> np.ndarray:
        return scan_ranges(msg.ranges, self.indices(msg), self.range_max)


def pose_of(odom) -> tuple[float, float, float]:
    """nav_msgs/Odometry -> (x, y, yaw) of the base."""
    p = odom.pose.pose
    return float(p.position.x), float(p.position.y), rosmsg.yaw_from_quaternion(p.orientation)


def goal_of(pose_stamped) -> tuple[float, float]:
    """geometry_msgs/PoseStamped (or Pose, or an (x, y) pair) -> (x, y)."""
    if isinstance(pose_stamped, (tuple, list, np.ndarray)):
        return float(pose_stamped[0]), float(pose_stamped[1])
    pose = getattr(pose_stamped, "pose", pose_stamped)
    return float(pose.position.x), float(pose.position.y)


__all__ = ["ScanResampler", "scan_ranges", "pose_of", "goal_of", "layout_of_scan", "clean_ranges", "beam_indices"]
