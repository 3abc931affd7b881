"""The node's logic, without ROS: messages in, a clipped (v, w) command out, with a safety stop.

`Controller(policy)` takes decoded messages of any source (rclpy's, mcap_ros2's, jaxnav's fast
CDR decoder: they share field names) with the time each arrived:

    ctl.scan(laser_scan, t_ns); ctl.odom(odometry, t_ns); ctl.goal(pose_stamped)
    cmd = ctl.command(now_ns)          # Command(v, w, status)

The observation comes from `jaxnav.demos.observe` (the one message -> observation path, shared
with `jaxnav.demos.load`) and `jaxnav.policy.build_observation`; the last command term is the
command this controller sent last (what the env's observation holds: the applied command).
The command is clipped to the robot's limits. It is zero (a stop), with the reason in `status`:

* `no-scan` / `no-odom` / `no-goal`: nothing to act on yet;
* `stale-scan`: the latest scan arrived more than `stale_after_s` (0.5 s) before `now`;
* `collision`: a beam of the policy's layout reads inside the env's collision distance (ROBOTIS'
  rule: readings of 0, i.e. NaN cleaned to 0, do not count);
* `arrived`: the goal is within the env's arrival distance.

Otherwise `status` is "ok" and the command is the policy's.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from jaxnav import policy as policy_lib
from jaxnav.demos import observe

STALE_AFTER_S = 0.5


class Command(NamedTuple):
    v: float
    w: float
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class Controller:
    def __init__(self, policy: policy_lib.Policy, stale_after_s: float = STALE_AFTER_S, goal=None,
                 stop_on_arrival: bool = True):
        self.policy = policy
        self.stale_after_ns = int(round(stale_after_s * 1e9))
        layout = policy.observation
        self.layout = layout
        self.resampler = observe.ScanResampler(policy.beam_angles, layout["range_max"], "/scan")
        self.collision_distance = policy.collision_distance
        self.arrive_distance = float(policy.meta["safety"].get("arrive_distance", 0.0)) if stop_on_arrival else 0.0
        self.ranges = None
        self.scan_ns = None
        self.pose = None
        self.target = None if goal is None else observe.goal_of(goal)
        self.last = (0.0, 0.0)
        self.last_obs = None

    # ------------------------------------------------------------ inputs
    def scan(self, msg, t_ns: int) -> None:
        """A LaserScan (ValueError, naming why, for a scan that cannot serve the policy's beams)."""
        self.ranges = self.resampler(msg)
        self.scan_ns = int(t_ns)

    def odom(self, msg, t_ns: int | None = None) -> None:
        self.pose = observe.pose_of(msg)

    def goal(self, msg) -> None:
        x, y = observe.goal_of(msg)
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"goal ({x}, {y}) is not finite")
        self.target = (x, y)

    # ------------------------------------------------------------ output
    def observation(self) -> np.ndarray:
        return policy_lib.build_observation(self.layout, self.ranges, self.pose, self.target, self.last)

    def _stop(self, status: str) -> Command:
        self.last = (0.0, 0.0)
        return Command(0.0, 0.0, status)

    def command(self, now_ns: int) -> Command:
        if self.ranges is None:
            return self._stop("no-scan")
        if self.pose is None:
            return self._stop("no-odom")
        if self.target is None:
            return self._stop("no-goal")
        if int(now_ns) - self.scan_ns > self.stale_after_ns:
            return self._stop("stale-scan")
        r = self.ranges
        if np.any((r > 0) & (r < self.collision_distance)):
            return self._stop("collision")
        obs = self.observation()
        self.last_obs = obs
        if self.arrive_distance and math.hypot(self.target[0] - self.pose[0], self.target[1] - self.pose[1]) \
                < self.arrive_distance:
            return self._stop("arrived")
        v, w = self.policy(obs)
        self.last = (v, w)
        return Command(v, w, "ok")


__all__ = ["Controller", "Command", "STALE_AFTER_S"]
