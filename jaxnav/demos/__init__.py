"""Human and scripted demonstrations: ROS 2 MCAP recordings in, transitions out.

``load(paths, env)`` rebuilds every step of the given recordings in ``env``'s
terms (observation from the recorded scan, odometry and target; action from
``/cmd_vel``; reward, crash and arrival from the env's own reward) and returns
a :class:`Transitions` of NumPy arrays whose fields match
:class:`jaxnav.replay.Transition`, so ``jaxnav.replay.add_batch(buf,
jaxnav.replay.Transition(*demos))`` inserts them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, NamedTuple

import numpy as np

from .mcap_io import DemoFileError, DemoWriter, Recording, read_recording

__all__ = ["DemoFileError", "DemoWriter", "Recording", "Transitions", "load",
           "read_recording"]


class Transitions(NamedTuple):
    obs: np.ndarray         # (N, obs_size) float32
    action: np.ndarray      # (N, 2) float32, env units in [-1, 1]
    reward: np.ndarray      # (N,) float32, the env's reward
    next_obs: np.ndarray    # (N, obs_size) float32, the state reached (never a reset)
    terminated: np.ndarray  # (N,) float32 0/1: crash or arrival, do not bootstrap
    truncated: np.ndarray   # (N,) float32 0/1: the recorded episode stops here otherwise

    def __len__(self) -> int:  # number of transitions, not of fields
        return int(self.reward.shape[0])

    @staticmethod
    def concatenate(parts: "Iterable[Transitions]") -> "Transitions":
        parts = list(parts)
        return Transitions(*(np.concatenate(f, axis=0) for f in zip(*parts)))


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
            raise FileNotFoundError(f"{p}: no such demonstration file")
        else:
            out.append(p)
    if not out:
        raise ValueError("load() needs at least one demonstration file")
    return out


def _segment_transitions(seg, idx, spec) -> Transitions:
    from .convert import clean_ranges

    ranges = clean_ranges(seg.scans[:, idx], spec.range_max)
    action = spec.action_from_cmd(seg.cmd[:, 0], seg.cmd[:, 1])
    lin, ang, sig = spec.commands(action)
    dist, angle = spec.geometry(seg.pose, seg.target)
    # the reward's progress is measured to the target the step was driven toward,
    # even where the next tick shows a newly drawn one
    dist_same, _ = spec.geometry(seg.pose[1:], seg.target[:-1])
    lin0, ang0, _ = spec.commands(spec.action_from_cmd(seg.cmd_before[:1], seg.cmd_before[1:]))
    last_lin, last_ang = np.concatenate([lin0, lin[:-1]]), np.concatenate([ang0, ang[:-1]])
    obs = spec.observation(ranges[:-1], dist[:-1], angle[:-1], last_lin, last_ang)
    next_obs = spec.observation(ranges[1:], dist[1:], angle[1:], lin, ang)
    reward, crash, arrive = spec.reward(ranges[1:], dist[:-1], dist_same, ang, sig)
    terminated = (crash | arrive).astype(np.float32)
    truncated = np.zeros_like(terminated)
    if not terminated[-1]:
        truncated[-1] = 1.0
    return Transitions(obs, action, reward, next_obs, terminated, truncated)


def load(paths, env, target=None) -> Transitions:
    """Demonstration transitions for ``env`` from MCAP / rosbag2 / .mat files.

    paths: one path or several; a directory means its ``*.mcap`` files (a rosbag2
        bag). ``.mat`` files are read as the study's human data table.
    env: a jaxnav navigation env (wrappers allowed), e.g. ``jaxnav.make('corridor')``.
    target: (x, y) in the odometry frame, for files without a ``/goal_pose``
        topic; default: the last odometry position of each such file.

    Raises DemoFileError (a ValueError) naming the file when a file is unreadable
    or cannot fit the env, and when files disagree on their lidar layout.
    """
    from . import mat
    from .convert import beam_indices, segments
    from .envspec import spec_of

    spec = spec_of(env)
    parts: list[Transitions] = []
    first_layout = None  # (layout, path)
    for path in _expand(paths):
        if path.suffix.lower() == ".mat":
            layout = mat.LAYOUT
            part = mat.transitions(path, spec)
        else:
            rec = read_recording(path)
            segs, layout = segments(rec, spec.dt, target)
            idx = beam_indices(layout, spec.angles, spec.range_max, str(path))
            part = Transitions.concatenate(_segment_transitions(s, idx, spec) for s in segs)
        if first_layout is None:
            first_layout = (layout, path)
        elif not layout.same_as(first_layout[0]):
            raise DemoFileError(
                f"{path}: its lidar ({layout.describe()}) differs from that of "
                f"{first_layout[1]} ({first_layout[0].describe()}); load them separately")
        parts.append(part)
    return Transitions.concatenate(parts)
