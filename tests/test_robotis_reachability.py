"""The reachability search behind the stage-3 ceiling (experiments.robotis_reachability)."""
import numpy as np
import pytest

from experiments import robotis_reachability as reach
from jaxnav.envs.robotis import RobotisConfig, RobotisEnv


@pytest.fixture(scope="module")
def stage1():
    return RobotisEnv(RobotisConfig(stage=1, noise_sigma=0.0))


def test_a_straight_goal_is_reached_at_the_hand_computed_step_and_far_goals_never(stage1):
    # start (0, 0) facing +x at 0.15 m/s x 0.2 s = 0.03 m per step; the goal (0.6, 0) counts once
    # round(distance, 2) < 0.2: after 13 steps x = 0.39 (d 0.21), after 14 x = 0.42 (d 0.18).
    # (1.2, 1.2) is 1.70 m away, beyond 20 steps (0.6 m + 0.2 m); (5, 5) is outside the arena.
    goals = np.array([[0.6, 0.0], [1.2, 1.2], [5.0, 5.0], [0.0, 0.5]])
    first, counts = reach.reachable_goals(stage1, goals, horizon=20, cell=0.03, yaw_bins=36)
    assert first[0] == 14
    assert first[1] == -1 and first[2] == -1
    # (0, 0.5) is beside the robot: it must turn, so it takes longer than its 0.3 m / 0.03 m = 10 steps
    assert 10 < first[3] <= 20
    assert counts[0] == 5 and all(c > 0 for c in counts)


def test_obstacles_never_make_a_goal_reachable_sooner():
    env2 = RobotisEnv(RobotisConfig(stage=2, noise_sigma=0.0))
    env1 = RobotisEnv(RobotisConfig(stage=1, noise_sigma=0.0))
    goals = np.array([[1.0, 1.0], [0.9, 0.2], [0.0, -0.8]])
    f1, _ = reach.reachable_goals(env1, goals, horizon=45, cell=0.03, yaw_bins=36)
    f2, _ = reach.reachable_goals(env2, goals, horizon=45, cell=0.03, yaw_bins=36)
    assert np.all(f1 > 0)
    # behind the cylinder at (0.6, 0.6) the straight line is blocked: later or not within 45 steps
    assert f2[0] == -1 or f2[0] > f1[0]
    assert np.all((f2 == -1) | (f2 >= f1))


def test_bad_arguments_are_refused():
    with pytest.raises(SystemExit):
        reach.parse_args(["--cell", "0"])
    with pytest.raises(SystemExit):
        reach.parse_args(["--stage", "2", "--obstacle-rotation", "0.25"])


def test_first_per_cell_keeps_the_first_row_of_each_distinct_cell():
    rng = np.random.default_rng(0)
    cells = np.stack([rng.integers(-40_000, 40_000, 5000) // 997, rng.integers(-3, 3, 5000),
                      rng.integers(0, 72, 5000) // 9], -1).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)   # the slow row-wise oracle
    np.testing.assert_array_equal(reach._first_per_cell(cells), np.sort(first))
    assert len(reach._first_per_cell(np.zeros((0, 3), np.int64))) == 0
    with pytest.raises(OverflowError):
        reach._first_per_cell(np.array([[0, 0, 0], [2 ** 21, 2 ** 21, 2 ** 21]], np.int64))


def test_reachable_split_counts_success_on_reachable_missions_only():
    from experiments.robotis import reachable_split
    names = ("success", "collision", "timeout")
    table = {(0.6, 0.0): True, (1.2, 1.2): False, (-0.5, 0.3): True}
    goals = np.array([[0.6, 0.0], [1.2, 1.2], [-0.5, 0.3], [0.6, 0.0], [1.2, 1.2]], np.float32)
    positions = np.array([0, 0, 1, 2, 2])   # reached, reached (an unreachable goal), crash, timeout, timeout
    s = reachable_split(goals, positions, names, table)
    assert s["reachable_missions"] == 3 and s["reachable_share"] == pytest.approx(0.6)
    assert s["reached_reachable"] == 1 and s["reached_unreachable"] == 1
    assert s["success_rate_reachable"] == pytest.approx(1 / 3)
    assert reachable_split(goals[1:2], positions[1:2], names, table)["success_rate_reachable"] is None


def test_the_committed_stage3_map_covers_every_respawn_candidate_and_is_checked():
    from experiments.robotis import REACHABILITY, load_reachability
    env = RobotisEnv(RobotisConfig(stage=3))
    m = load_reachability(REACHABILITY[3], 3)
    cand = {(round(float(x), 3), round(float(y), 3)) for x, y in env.goal_candidates}
    assert cand == set(m["reachable"]) and 0 < m["reachable_share"] < 1
    with pytest.raises(ValueError, match="stage 3, not stage 2"):
        load_reachability(REACHABILITY[3], 2)
    with pytest.raises(ValueError, match="0.25 rad/s"):
        load_reachability(REACHABILITY[3], 3, 0.25)


class _Stream:
    def __init__(self, tty):
        self.text, self.tty = "", tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass

    def isatty(self):
        return self.tty


def test_progress_rewrites_one_line_on_a_terminal_and_writes_plain_lines_elsewhere():
    from experiments.robotis import ChunkStatus
    tty = _Stream(True)
    st = ChunkStatus(tty)
    for i in range(3):
        st.update(f"chunk {i}")
    st.close()
    assert tty.text.count("\r") == 3 and tty.text.endswith("\n") and tty.text.count("\n") == 1
    log = _Stream(False)
    st = ChunkStatus(log, interval_s=3600)
    for i in range(50):
        st.update(f"chunk {i}", last=i == 49)
    st.close()
    assert "\r" not in log.text and log.text.splitlines() == ["chunk 0", "chunk 49"]
    quiet = _Stream(False)
    ChunkStatus(quiet, enabled=False).update("x")
    assert quiet.text == ""
