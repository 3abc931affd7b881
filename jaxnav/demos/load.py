"""Demonstration files in, transitions out: ``load(paths, env)``.

``load`` rebuilds every step of the given recordings in ``env``'s terms (observation
from the recorded scan, odometry and target; action from ``/cmd_vel``; reward, crash
and arrival from the env's own reward) and returns a :class:`jaxnav.replay.Transition`
of NumPy arrays (obs (N, obs_size), action (N, 2) in [-1, 1], reward (N,), next_obs (the
state reached, never a reset), terminated (crash or arrival), truncated (the recorded
episode stops here otherwise)), ready for any replay buffer.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .mcap_io import (CMD_TOPIC, EPISODE_TOPIC, GOAL_TOPIC, ODOM_TOPIC, SCAN_TOPIC,
                      DemoFileError, DemoFileNotFoundError, read_recording)


# what load() decodes; the rest of a bag (images, tf, ...) is skipped undecoded
_TOPICS = (SCAN_TOPIC, ODOM_TOPIC, CMD_TOPIC, GOAL_TOPIC, EPISODE_TOPIC)


def _expand(paths) -> list[Path]:
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    out: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            # a rosbag2 directory: its storage files, in order
            found = sorted(p.glob("*.mcap"))
            if not found:
                raise DemoFileError(f"{p}: directory holds no .mcap file")
            out.extend(found)
        elif not p.exists():
            raise DemoFileNotFoundError(f"{p}: no such demonstration file")
        else:
            out.append(p)
    if not out:
        raise ValueError("load() needs at least one demonstration file")
    return out


def _segment_arrays(seg, idx, range_max: float) -> dict:
    """The raw per-step arrays of one segment, ready to batch with others."""
    from .observe import scan_ranges

    ranges = scan_ranges(seg.scans, idx, range_max)
    # the last step is a truncation unless the recording closed the episode
    # saying it was not cut short (one-step episodes converted from .mat rows)
    last = np.zeros(seg.steps, bool)
    last[-1] = seg.truncated or not seg.ended
    return {
        "r0": ranges[:-1], "r1": ranges[1:], "pose0": seg.pose[:-1], "pose1": seg.pose[1:],
        "target0": seg.target[:-1], "target1": seg.target[1:], "cmd": seg.cmd,
        "cmd_prev": np.concatenate([seg.cmd_before[None], seg.cmd[:-1]]), "last": last,
    }


def _relabel(a: dict, spec) -> Transition:
    """Every step at once through the env's functions (one batch: the JAX ops
    compile once instead of once per segment length)."""
    from jaxnav.replay import Transition

    action = spec.action_from_cmd(a["cmd"][:, 0], a["cmd"][:, 1])
    lin, ang, sig = spec.commands(action)
    prev_lin, prev_ang, _ = spec.commands(spec.action_from_cmd(a["cmd_prev"][:, 0],
                                                               a["cmd_prev"][:, 1]))
    d0, ang0 = spec.geometry(a["pose0"], a["target0"])
    d1, ang1 = spec.geometry(a["pose1"], a["target1"])
    # progress is measured to the target the step was driven toward, even where
    # the next tick shows a newly drawn one
    d1_same, _ = spec.geometry(a["pose1"], a["target0"])
    obs = spec.observation(a["r0"], d0, ang0, prev_lin, prev_ang)
    next_obs = spec.observation(a["r1"], d1, ang1, lin, ang)
    reward, crash, arrive = spec.reward(a["r1"], d0, d1_same, ang, sig)
    terminated = (crash | arrive).astype(np.float32)
    truncated = (a["last"] & ~(crash | arrive)).astype(np.float32)
    return Transition(obs, action, reward, next_obs, terminated, truncated)


def load(paths, env, target=None) -> Transition:
    """Demonstration transitions for ``env`` from MCAP / rosbag2 / .mat files.

    paths: one path or several; a directory means its ``*.mcap`` files (a rosbag2
        bag). ``.mat`` files are read as the study's human data table.
    env: a jaxnav navigation env (wrappers allowed), e.g. ``jaxnav.make('corridor')``.
    target: (x, y) in the odometry frame, for files without a ``/goal_pose``
        topic; default: the last odometry position of each such file.

    Raises DemoFileError (a ValueError) naming the file when a file is unreadable
    or cannot fit the env, and when files disagree on their lidar layout.
    """
    from jaxnav.replay import concatenate

    from . import mat
    from .convert import beam_indices, segments
    from .envspec import spec_of

    files = _expand(paths)  # a bad path fails before the env is looked at
    spec = spec_of(env)
    parts: list[Transition] = []
    first_layout = None  # (layout, path)
    for path in files:
        if path.suffix.lower() == ".mat":
            layout = mat.LAYOUT
            part = mat.transitions(path, spec)
        else:
            rec = read_recording(path, topics=_TOPICS)
            segs, layout = segments(rec, spec.dt, target)
            idx = beam_indices(layout, spec.angles, spec.range_max, str(path))
            arrays = [_segment_arrays(s, idx, spec.range_max) for s in segs]
            part = _relabel({k: np.concatenate([a[k] for a in arrays]) for k in arrays[0]}, spec)
        if first_layout is None:
            first_layout = (layout, path)
        elif not layout.same_as(first_layout[0]):
            raise DemoFileError(
                f"{path}: its lidar ({layout.describe()}) differs from that of "
                f"{first_layout[1]} ({first_layout[0].describe()}); load them separately")
        parts.append(part)
    return concatenate(parts)
