"""Turn decoded recordings into per-step arrays on the env's control grid.

Pure functions over :class:`~jaxnav.demos.mcap_io.Recording`: no env, no JAX.
A *segment* is a run of control steps with one continuous stream of scans and
odometry: an episode of a jaxnav recording, or a stretch of a foreign rosbag
between gaps.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from . import rosmsg
from .mcap_io import (CMD_TOPIC, EPISODE_TOPIC, GOAL_TOPIC, ODOM_TOPIC, SCAN_TOPIC,
                      DemoFileError, Recording)

# A foreign bag's stream that goes silent this long starts a new segment:
# longer than a 5 Hz LDS-01 period with a dropped scan, shorter than a pause.
MAX_STALE_S = 0.5


@dataclass(frozen=True)
class ScanLayout:
    """The beam layout of a file's LaserScans (must not change within a load)."""

    num_beams: int
    angle_min: float
    angle_increment: float
    range_max: float

    def same_as(self, other: "ScanLayout") -> bool:
        return (self.num_beams == other.num_beams
                and abs(self.angle_min - other.angle_min) < 1e-4
                and abs(self.angle_increment - other.angle_increment) < 1e-6
                and abs(self.range_max - other.range_max) < 1e-4)

    def describe(self) -> str:
        return (f"{self.num_beams} beams from {math.degrees(self.angle_min):.1f} deg "
                f"every {math.degrees(self.angle_increment):.3f} deg, range_max "
                f"{self.range_max:g} m")


@dataclass
class Segment:
    """Steps k = 0..T-1 go from tick k to tick k+1 (arrays have T+1 ticks)."""

    source: str
    t_ns: np.ndarray        # (T+1,) int64
    scans: np.ndarray       # (T+1, num_beams) raw ranges as recorded
    pose: np.ndarray        # (T+1, 3) x, y, yaw
    target: np.ndarray      # (T+1, 2)
    cmd: np.ndarray         # (T, 2) linear m/s, angular rad/s
    cmd_before: np.ndarray  # (2,) the command in effect before tick 0 (0 at a reset)
    ended: bool             # True if the recording closed the episode itself
    terminated: bool        # ... and said it terminated (crash/arrival)
    truncated: bool = True  # ... or said it was cut short (time limit, stop)

    @property
    def steps(self) -> int:
        return len(self.cmd)


def scan_layout(path: str, msgs) -> ScanLayout:
    layouts = {}
    for _, _, m in msgs:
        lay = ScanLayout(len(m.ranges), float(m.angle_min), float(m.angle_increment),
                         float(m.range_max))
        layouts.setdefault((lay.num_beams, round(lay.angle_min, 4),
                            round(lay.angle_increment, 6), round(lay.range_max, 4)), lay)
    if len(layouts) != 1:
        raise DemoFileError(
            f"{path}: the lidar layout changes within the file ("
            + "; ".join(l.describe() for l in layouts.values()) + ")")
    return next(iter(layouts.values()))


def beam_indices(layout: ScanLayout, env_angles, env_range_max: float, path: str = "",
                 max_error: float = math.radians(1.0)) -> np.ndarray:
    """Index of the recorded beam nearest to each env beam angle.

    Raises if the recorded scan does not cover an env angle (e.g. a front-only
    scan for a 360 degree env), has no beam within ``max_error`` rad of one (the
    LDS-01's 1 degree by default), or cannot see as far as the env's lidar.
    """
    env_angles = np.asarray(env_angles, dtype=np.float64)
    n, a0, inc = layout.num_beams, layout.angle_min, layout.angle_increment
    if n < 1:
        raise DemoFileError(f"{path}: LaserScan has no beams")
    if layout.range_max + 1e-6 < env_range_max:
        raise DemoFileError(
            f"{path}: the recorded lidar reaches only {layout.range_max:g} m but the env's "
            f"lidar reports up to {env_range_max:g} m; its far readings cannot be rebuilt")
    if n == 1 or inc == 0.0:
        rel = np.zeros_like(env_angles)
        idx = np.zeros(len(env_angles), dtype=np.int64)
        ok = np.abs(np.angle(np.exp(1j * (env_angles - a0)))) < 1e-3
    else:
        full_circle = abs(abs(inc) * n - 2 * np.pi) < abs(inc) * 0.51
        rel = (env_angles - a0) / inc
        if full_circle:
            rel = np.mod(rel, n)
            idx = np.mod(np.rint(rel), n).astype(np.int64)
            ok = np.ones(len(env_angles), dtype=bool)
        else:
            # an angle may be expressed modulo 2 pi relative to the scan start
            rel = np.where(rel < -0.5, (env_angles + 2 * np.pi - a0) / inc, rel)
            rel = np.where(rel > n - 0.5, (env_angles - 2 * np.pi - a0) / inc, rel)
            idx = np.rint(rel).astype(np.int64)
            ok = (rel >= -0.51) & (rel <= n - 1 + 0.51)
    if not ok.all():
        bad = np.degrees(env_angles[~ok])
        raise DemoFileError(
            f"{path}: the recorded lidar ({layout.describe()}) does not cover the env's "
            f"beam angles {np.round(bad, 1).tolist()} deg")
    idx = np.clip(idx, 0, n - 1)
    # a coarser scan would hand the env readings from the wrong direction
    err = np.abs(np.angle(np.exp(1j * (a0 + idx * inc - env_angles))))
    if err.max() > max_error:
        k = int(np.argmax(err))
        raise DemoFileError(
            f"{path}: the recorded lidar ({layout.describe()}) has no beam within "
            f"{math.degrees(max_error):.1f} deg of the env's beam at "
            f"{math.degrees(env_angles[k]):.1f} deg (nearest is "
            f"{math.degrees(err[k]):.1f} deg away); record with a finer lidar")
    return idx


def clean_ranges(ranges: np.ndarray, range_max: float) -> np.ndarray:
    """The studies' real-robot rule: no return (inf) reads range_max, NaN reads 0;
    readings beyond the env's range are clipped like the env's own filter."""
    r = np.asarray(ranges, dtype=np.float64)
    r = np.where(np.isinf(r), range_max, r)
    r = np.where(np.isnan(r), 0.0, r)
    return np.minimum(r, range_max)


def _cmd_of(type_name: str, msg) -> tuple[float, float]:
    tw = msg.twist if type_name == rosmsg.TWIST_STAMPED else msg
    return float(tw.linear.x), float(tw.angular.z)


def _pose_of(msg) -> tuple[float, float, float]:
    from .observe import pose_of   # the one Odometry -> pose rule (observe imports this module)

    return pose_of(msg)


def _latest(times: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Index of the last stamp <= each query (-1 if none)."""
    return np.searchsorted(times, query, side="right") - 1


def segments(rec: Recording, dt: float, target=None) -> tuple[list[Segment], ScanLayout]:
    """Cut a recording into segments of control steps ``dt`` seconds apart."""
    path = rec.path
    for topic, what in ((SCAN_TOPIC, "LaserScan"), (ODOM_TOPIC, "Odometry"),
                        (CMD_TOPIC, "Twist/TwistStamped")):
        if not rec.messages.get(topic):
            have = ", ".join(sorted(rec.messages)) or "none"
            raise DemoFileError(f"{path}: no {topic} ({what}) messages; topics present: {have}")
    types = rec.types
    expect = {SCAN_TOPIC: {rosmsg.LASER_SCAN}, ODOM_TOPIC: {rosmsg.ODOMETRY},
              CMD_TOPIC: {rosmsg.TWIST, rosmsg.TWIST_STAMPED}}
    for topic, ok in expect.items():
        if types.get(topic) not in ok:
            raise DemoFileError(f"{path}: {topic} has type {types.get(topic)}, expected "
                                f"{' or '.join(sorted(ok))}")
    scans = rec.messages[SCAN_TOPIC]
    layout = scan_layout(path, scans)
    scan_t = np.array([t for t, _, _ in scans], dtype=np.int64)
    scan_r = np.array([m.ranges for _, _, m in scans], dtype=np.float64)
    odom = rec.messages[ODOM_TOPIC]
    odom_t = np.array([t for t, _, _ in odom], dtype=np.int64)
    odom_p = np.array([_pose_of(m) for _, _, m in odom], dtype=np.float64)
    cmds = rec.messages[CMD_TOPIC]
    cmd_t = np.array([t for t, _, _ in cmds], dtype=np.int64)
    cmd_v = np.array([_cmd_of(ty, m) for _, ty, m in cmds], dtype=np.float64)
    from .observe import goal_of

    goals = rec.messages.get(GOAL_TOPIC, [])
    goal_t = np.array([t for t, _, _ in goals], dtype=np.int64)
    goal_p = np.array([goal_of(m) for _, _, m in goals],
                      dtype=np.float64).reshape(-1, 2)
    if len(goals) == 0:
        fixed = np.asarray(target if target is not None else odom_p[-1, :2], dtype=np.float64)
        if fixed.shape != (2,):
            raise ValueError(f"target must be (x, y), got shape {fixed.shape}")
    dt_ns = int(round(dt * 1e9))

    def build(ticks: np.ndarray, lo: int, ended: bool, terminated: bool,
              truncated: bool = True) -> Segment | None:
        """ticks: step times; lo: segment start (commands before it do not count)."""
        if len(ticks) < 2:
            return None
        si, oi = _latest(scan_t, ticks), _latest(odom_t, ticks)
        # the command in effect for most of step k: the latest one issued by its middle
        # (index -1 = the step before tick 0, whose command the first observation holds)
        ci = _latest(cmd_t, np.concatenate([ticks[:1] - dt_ns, ticks[:-1]]) + dt_ns // 2)
        cmd = np.where((ci >= 0)[:, None] & (cmd_t[np.maximum(ci, 0)] >= lo)[:, None],
                       cmd_v[np.maximum(ci, 0)], 0.0)
        if len(goals):
            gi = _latest(goal_t, ticks)
            if gi[0] < 0:
                # the first goal published shortly after the first scan still counts
                gi = np.maximum(gi, 0)
            tgt = goal_p[gi]
        else:
            tgt = np.broadcast_to(fixed, (len(ticks), 2)).copy()
        return Segment(path, ticks, scan_r[si], odom_p[oi], tgt, cmd[1:], cmd[0], ended,
                       terminated, truncated)

    out: list[Segment] = []
    episodes = rec.messages.get(EPISODE_TOPIC, [])
    if episodes:
        # jaxnav recording: one segment per episode, one step per scan.
        events = []
        for t, _, m in episodes:
            try:
                events.append((t, json.loads(m.data)))
            except (ValueError, TypeError) as exc:
                raise DemoFileError(f"{path}: unreadable {EPISODE_TOPIC} message "
                                    f"{m.data!r}") from exc
        starts = [(t, e) for t, e in events if e.get("event") == "start"]
        ends = [(t, e) for t, e in events if e.get("event") == "end"]
        for i, (t0, ev) in enumerate(starts):
            t_next = starts[i + 1][0] if i + 1 < len(starts) else np.iinfo(np.int64).max
            end = next(((t, e) for t, e in ends if t0 <= t < t_next), None)
            t1 = end[0] if end else t_next
            sel = (scan_t >= t0) & (scan_t <= t1)
            ticks = scan_t[sel]
            steps = np.diff(ticks)
            if len(steps) and np.abs(steps - dt_ns).max() > 0.01 * dt_ns:
                # one step per scan: a recording at another control period would
                # pass for this env's steps
                raise DemoFileError(
                    f"{path}: episode {ev.get('episode', i)} was recorded at "
                    f"{np.median(steps) / 1e9:g} s per step, the env steps {dt:g} s")
            seg = build(ticks, t0, end is not None,
                        bool(end and end[1].get("terminated", False)),
                        bool(end[1].get("truncated", True)) if end else True)
            if seg is not None:
                out.append(seg)
    else:
        # foreign bag: a dt grid wherever scan and odometry are both fresh
        t_start = max(scan_t[0], odom_t[0])
        grid = np.arange(t_start, scan_t[-1] + 1, dt_ns, dtype=np.int64)
        stale = int(MAX_STALE_S * 1e9)
        si, oi = _latest(scan_t, grid), _latest(odom_t, grid)

        def inside(times, i):
            # a tick counts only inside a stream: a recent message before it and,
            # unless it falls on the last one, another soon after it
            prev_ok = (i >= 0) & (grid - times[np.maximum(i, 0)] <= stale)
            on_last = (i >= 0) & (times[np.maximum(i, 0)] == grid)
            nxt = times[np.minimum(i + 1, len(times) - 1)]
            next_ok = (i + 1 < len(times)) & (nxt - grid <= stale)
            return prev_ok & (next_ok | on_last)

        fresh = inside(scan_t, si) & inside(odom_t, oi)
        k = 0
        while k < len(grid):
            if not fresh[k]:
                k += 1
                continue
            j = k
            while j + 1 < len(grid) and fresh[j + 1]:
                j += 1
            # a robot keeps executing its last /cmd_vel: hold it from the file's start
            seg = build(grid[k:j + 1], 0, False, False)
            if seg is not None:
                out.append(seg)
            k = j + 1
    if not out:
        raise DemoFileError(f"{path}: no complete control step (needs two consecutive "
                            f"scans with odometry {dt:g} s apart)")
    return out, layout
