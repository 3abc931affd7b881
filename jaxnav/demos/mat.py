"""The collision-avoidance study's human data (``human_data_1000.mat``).

    python -m jaxnav.demos.mat human_data_1000.mat demos/human.mcap   # to MCAP


Each row is one transition of the study's 28-D state: ``state 0-27, action
28-29 = (angular z rad/s, linear x m/s), reward 30, next state 31-58, done 59``.
Rows are independent (the file is not in time order), and the study's state
holds the action of the same row in its "last command" slots. Both states are
kept as recorded except that those slots are clipped to the env's command
range; rewards and terminations are relabelled by the env.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from jaxnav.sim.lidar import HRSE

from .convert import ScanLayout, beam_indices
from .mcap_io import DemoFileError, DemoFileNotFoundError

# The study's lidar (`jaxnav.sim.lidar.HRSE`): 24 beams over the front 180 degrees, beam 0 to the right.
BEAMS = HRSE.num_beams
RANGE_MAX = HRSE.range_max
LAYOUT = ScanLayout(BEAMS, HRSE.angle_min, (HRSE.angle_max - HRSE.angle_min) / (BEAMS - 1), RANGE_MAX)
STATE = BEAMS + 4                 # ranges, distance, bearing, last linear and angular command
DIST, BEARING, LAST_LIN, LAST_ANG = BEAMS, BEAMS + 1, BEAMS + 2, BEAMS + 3   # within a state
ANG, LIN, REWARD = STATE, STATE + 1, STATE + 2       # the row's action (angular, linear) and reward
NEXT, DONE = STATE + 3, 2 * STATE + 3                # the next state's first column, done
COLUMNS = DONE + 1


def read_mat(path: str | os.PathLike, key: str = "data") -> np.ndarray:
    """The (N, 60) float64 table, checked."""
    import scipy.io

    path = os.fspath(path)
    if not os.path.exists(path):
        raise DemoFileNotFoundError(f"{path}: no such file")
    if os.path.isdir(path):
        raise DemoFileError(f"{path}: is a directory, not a .mat file")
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
                            f"rows of state({STATE}), action(2), reward, next state({STATE}), done")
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
    from jaxnav.replay import Transition

    path = os.fspath(path)
    data = read_mat(path)
    check_fits(spec, path)
    s, s2 = data[:, :STATE], data[:, NEXT:NEXT + STATE]
    angular, linear = data[:, ANG], data[:, LIN]
    rmax = spec.range_max
    action = spec.action_from_cmd(linear, angular)
    lin, ang, sig = spec.commands(action)
    # the "last command" slots hold what the env would show: the command after
    # its action range (the study's human turned at up to 1.6 rad/s; the env's
    # actions reach 1 rad/s)
    cmd_s = spec.commands(spec.action_from_cmd(s[:, LAST_LIN], s[:, LAST_ANG]))
    cmd_s2 = spec.commands(spec.action_from_cmd(s2[:, LAST_LIN], s2[:, LAST_ANG]))
    obs = spec.observation(s[:, :BEAMS] * rmax, s[:, DIST], s[:, BEARING], cmd_s[0], cmd_s[1])
    next_obs = spec.observation(s2[:, :BEAMS] * rmax, s2[:, DIST], s2[:, BEARING], cmd_s2[0], cmd_s2[1])
    reward, crash, arrive = spec.reward(s2[:, :BEAMS] * rmax, s[:, DIST], s2[:, DIST], ang, sig)
    terminated = (crash | arrive).astype(np.float32)
    n = len(data)
    return Transition(obs, action, reward, next_obs, terminated, np.zeros(n, np.float32))


def mat_to_mcap(src: str | os.PathLike, dst: str | os.PathLike, env_name: str = "corridor") -> int:
    """Write the table as a jaxnav MCAP recording: one one-step episode per row.

    The rows hold no poses, so each is placed in a frame of its own: the robot
    at the origin facing +x with the target at the recorded distance and
    bearing, and the next pose where the next distance and bearing hold for the
    same target. The row's action is also published just before its state,
    because the study's state already holds it as the "last command".
    ``load`` of the result equals ``load`` of the .mat. Returns the row count.
    """
    import math
    import types

    from .mcap_io import DemoWriter

    src = os.fspath(src)
    data = read_mat(src)
    lidar = types.SimpleNamespace(
        angles=LAYOUT.angle_min + LAYOUT.angle_increment * np.arange(BEAMS),
        range_min=HRSE.range_min, range_max=RANGE_MAX)
    settings = {"source": os.path.basename(src), "note": "rows of the study's human data; "
                "poses are synthetic, one frame per row"}
    with DemoWriter(dst, env_name, settings) as w:
        t = 0.0
        for row in data:
            s, s2 = row[:STATE], row[NEXT:NEXT + STATE]
            angular, linear, reward, done = row[ANG], row[LIN], row[REWARD], row[DONE]
            d0, b0, d1, b1 = s[DIST], s[BEARING], s2[DIST], s2[BEARING]
            target = (d0 * math.cos(b0), d0 * math.sin(b0))
            pose1 = (target[0] - d1 * math.cos(b1), target[1] - d1 * math.sin(b1), 0.0)
            w.begin_episode(t)
            w.command(t, linear, angular)  # in effect before the state (see above)
            t += 0.1
            w.goal(t, target)
            w.observation(t, s[:BEAMS] * RANGE_MAX, lidar, (0.0, 0.0, 0.0))
            w.command(t, linear, angular)
            t += 0.1
            w.reward(t, reward)
            w.observation(t, s2[:BEAMS] * RANGE_MAX, lidar, pose1)
            w.end_episode(t, bool(done), False, "done" if done else "row")
            t += 1.0
    return len(data)


def _check_output(src: str, dst: str) -> None:
    if os.path.isdir(dst):
        raise DemoFileError(f"{dst}: is a directory; give the output file's name, e.g. "
                            f"{os.path.join(dst, 'human.mcap')}")
    if not dst.lower().endswith(".mcap"):
        # load() tells a .mat from an MCAP file by its name
        raise DemoFileError(f"{dst}: the output is an MCAP recording; name it *.mcap")
    if os.path.exists(dst) and os.path.exists(src) and os.path.samefile(src, dst):
        raise DemoFileError(f"{dst}: is the input file itself")


def main(argv=None) -> int:
    import jaxnav
    from jaxnav import cli

    p = cli.ArgumentParser(prog="python -m jaxnav.demos.mat",
                           description="Convert the study's human data (.mat) to MCAP.")
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--env", default="corridor", choices=jaxnav.list_envs(), help="env name stored in the metadata")
    a = p.parse_args(argv)
    try:
        _check_output(a.src, a.dst)
        read_mat(a.src)  # before anything is written or imported
        n = mat_to_mcap(a.src, a.dst, a.env)
    except (DemoFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {n} transitions to {a.dst}")
    return 0


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
