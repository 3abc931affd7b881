"""The collision-avoidance study's human data (``human_data_1000.mat``).

Each row is one transition of the study's 28-D state: ``state 0-27, action
28-29 = (angular z rad/s, linear x m/s), reward 30, next state 31-58, done 59``.
Rows are independent (the file is not in time order), and the study's state
holds the action of the same row in its "last command" slots; both states are
kept as recorded, so this is the study's data, relabelled only in reward.
"""

from __future__ import annotations

import os

import numpy as np

from .convert import ScanLayout, beam_indices
from .mcap_io import DemoFileError

COLUMNS = 60
BEAMS = 24
RANGE_MAX = 3.5
# The study's lidar: 24 beams over the front 180 degrees, beam 0 to the right.
LAYOUT = ScanLayout(BEAMS, -1.5707, 2 * 1.5707 / (BEAMS - 1), RANGE_MAX)


def read_mat(path: str | os.PathLike, key: str = "data") -> np.ndarray:
    """The (N, 60) float64 table, checked."""
    import scipy.io

    path = os.fspath(path)
    try:
        table = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises ValueError/TypeError/OSError variously
        raise DemoFileError(f"{path}: not a readable MATLAB .mat file ({exc})") from exc
    if key not in table:
        keys = [k for k in table if not k.startswith("__")]
        raise DemoFileError(f"{path}: no variable {key!r} (has {keys})")
    data = np.asarray(table[key], dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != COLUMNS:
        raise DemoFileError(f"{path}: {key!r} has shape {data.shape}, expected (N, {COLUMNS}) "
                            f"rows of state(28), action(2), reward, next state(28), done")
    if not np.isfinite(data).all():
        raise DemoFileError(f"{path}: {key!r} holds NaN or inf values")
    return data


def check_fits(spec, path: str = "") -> None:
    """The .mat state is tied to the study's lidar; the env must use the same."""
    if spec.num_beams != BEAMS or abs(spec.range_max - RANGE_MAX) > 1e-6:
        raise DemoFileError(
            f"{path}: the study's data has {BEAMS} beams normalised by {RANGE_MAX} m; the env's "
            f"lidar has {spec.num_beams} beams and range_max {spec.range_max:g} m")
    idx = beam_indices(LAYOUT, spec.angles, spec.range_max, path)
    if not np.array_equal(idx, np.arange(BEAMS)):
        raise DemoFileError(f"{path}: the study's beams (front 180 deg, beam 0 to the right) "
                            f"are not the env's beam angles")


def transitions(path: str | os.PathLike, spec):
    """Transitions of a .mat file for the env described by ``spec``."""
    from . import Transitions

    path = os.fspath(path)
    data = read_mat(path)
    check_fits(spec, path)
    s, s2 = data[:, 0:28], data[:, 31:59]
    angular, linear = data[:, 28], data[:, 29]
    rmax = spec.range_max
    obs = spec.observation(s[:, :BEAMS] * rmax, s[:, 24], s[:, 25], s[:, 26], s[:, 27])
    next_obs = spec.observation(s2[:, :BEAMS] * rmax, s2[:, 24], s2[:, 25], s2[:, 26], s2[:, 27])
    action = spec.action_from_cmd(linear, angular)
    _, ang, sig = spec.commands(action)
    reward, crash, arrive = spec.reward(s2[:, :BEAMS] * rmax, s[:, 24], s2[:, 24], ang, sig)
    terminated = (crash | arrive).astype(np.float32)
    n = len(data)
    return Transitions(obs, action, reward, next_obs, terminated, np.zeros(n, np.float32))
