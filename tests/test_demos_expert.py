"""The scripted demonstrator (gap follower) and its recording."""

import subprocess
import sys

import numpy as np
import pytest

import jaxnav.demos as demos
from jaxnav.demos.expert import GapFollower, run
from jaxnav.sim.lidar import HRSE

ANGLES = HRSE.angles   # the study's 24 beams over the front 180 deg
POL = GapFollower(angles=ANGLES)


def obs(ranges, bearing, distance=5.0):
    return np.concatenate([np.asarray(ranges) / 3.5, [distance, bearing, 0.0, 0.0]])


def test_open_space_target_ahead_full_speed_straight():
    a = POL(obs(np.full(24, 3.5), 0.0))
    assert a[1] == pytest.approx(1.0) and a[0] == pytest.approx(0.0, abs=1e-6)


def test_turns_toward_the_target_side():
    assert POL(obs(np.full(24, 3.5), 0.4))[0] > 0.3
    assert POL(obs(np.full(24, 3.5), -0.4))[0] < -0.3


def test_wall_ahead_with_a_gap_on_the_left_steers_into_the_gap_and_slows():
    r = np.full(24, 0.6)
    r[18:] = 3.5  # free from about +47 deg leftwards
    a = POL(obs(r, 0.0))
    assert a[0] > 0.5            # turns left although the target is straight ahead
    assert a[1] < 0.0            # below half speed: (a1 + 1) / 2 < 0.5


def test_target_behind_turns_on_the_spot_its_way():
    for bearing, sign in ((3.0, 1), (-3.0, -1)):
        a = POL(obs(np.full(24, 3.5), bearing))
        assert np.sign(a[0]) == sign and abs(a[0]) == pytest.approx(1.0)
        assert (a[1] + 1) / 2 <= 0.2 + 1e-6


def test_expert_arrives_without_crashing_given_time(tmp_path):
    out = tmp_path / "expert.mcap"
    c = run("corridor", episodes=4, out=str(out), seed=3, max_steps=1000, quiet=True)
    assert c["episodes"] == 4 and c["arrive"] + c["crash"] + c["timeout"] == 4
    assert c["crash"] == 0 and c["arrive"] >= 3
    from jaxnav.demos.record import make_env

    tr = demos.load(out, make_env("corridor"))
    assert tr.count == c["steps"]
    assert tr.terminated.sum() == c["arrive"]  # the env's relabelled arrivals agree
    assert tr.truncated.sum() == c["timeout"]


def test_cli_rejects_bad_episode_count():
    r = subprocess.run([sys.executable, "-m", "jaxnav.demos.expert", "--episodes", "0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--episodes 0: must be > 0" in r.stderr and "Traceback" not in r.stderr
