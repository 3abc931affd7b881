"""Demonstrations from the reachability search (experiments.robotis_reachability.goal_paths,
experiments.robotis_demos) and the robotis CLI's --demos flags."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav import cli
from experiments import robotis, robotis_demos
from experiments import robotis_reachability as reach
from jaxnav.envs.robotis import RobotisConfig, RobotisEnv


@pytest.fixture(scope="module")
def stage2():
    return RobotisEnv(RobotisConfig(stage=2, noise_sigma=0.0))


def _run(env, goal, actions):
    """Replay `actions` from the start at time 0 toward `goal`: ('goal' | 'crash' | 'none', steps)."""
    s = env.reset(jax.random.PRNGKey(0))
    s = s.replace(info=dict(s.info, goal=jnp.asarray(goal, jnp.float32)))
    step = jax.jit(env.step)
    for i, a in enumerate(actions):
        s = step(s, jnp.int32(a))
        if float(s.metrics["crash"]) > 0:
            return "crash", i + 1
        if float(s.metrics["goal"]) > 0:
            return "goal", i + 1
    return "none", len(actions)


def test_the_straight_goal_is_driven_straight_and_far_goals_have_no_path():
    env = RobotisEnv(RobotisConfig(stage=1, noise_sigma=0.0))
    # as in test_robotis_reachability: (0.6, 0) straight ahead is in range after 14 steps of 0.03 m at the
    # soonest (13 straight steps leave it 0.21 m away), so its path has 14 actions and mostly no turn
    # (action 2); (5, 5) lies outside the arena
    paths, first = reach.goal_paths(env, np.array([[0.6, 0.0], [5.0, 5.0]]), horizon=20, cell=0.03, yaw_bins=36)
    assert first.tolist() == [14, -1] and paths[1] is None
    assert len(paths[0]) == 14 and np.sum(paths[0] == 2) >= 10
    assert _run(env, (0.6, 0.0), paths[0]) == ("goal", 14)


def test_paths_replay_to_the_goal_in_the_env_around_obstacles_and_agree_with_the_reachability(stage2):
    goals = np.array([[1.0, 1.0], [0.9, 0.2], [0.0, -0.8], [-1.0, 0.5]])
    paths, first = reach.goal_paths(stage2, goals, horizon=45, cell=0.03, yaw_bins=36)
    ref, _ = reach.reachable_goals(stage2, goals, horizon=45, cell=0.03, yaw_bins=36)
    assert any(p is not None for p in paths)
    for g, p, f, r in zip(goals, paths, first, ref):
        if p is None:
            assert f == -1
            continue
        assert len(p) == f and r != -1 and f >= r   # collision-free hits only: never before the permissive search
        # the sequence replays without a collision into the goal range by its last step (the search tests one
        # state per 5 mm square for the goal, so a state before the last may already be within range)
        outcome, steps = _run(stage2, g, p)
        assert outcome == "goal" and f - 2 <= steps <= f
    # a clearance keeps the scan further from the walls: never a sooner path, every one still replays
    safe, sfirst = reach.goal_paths(stage2, goals, horizon=45, cell=0.03, yaw_bins=36, clearance=0.05)
    for g, p, f, f0 in zip(goals, safe, sfirst, first):
        assert f == -1 or (f0 != -1 and f >= f0)
        if p is not None:
            outcome, steps = _run(stage2, g, p)
            assert outcome == "goal" and steps <= f


def test_search_demos_records_the_env_transitions_up_to_the_first_goal(stage2):
    env = jaxnav.make("robotis-stage2")   # lidar noise on, as in training
    demos, info = robotis_demos.search_demos(env, stage2, 6, horizon=60, cell=0.05, yaw_bins=24, clearance=0.03)
    assert info["episodes"] + info["replay_collisions"] == info["episodes_replayed"] == 6
    n = demos.count
    assert n == info["transitions"] > 0 and demos.action.dtype == np.int32 and demos.obs.shape == (n, 28)
    # each kept episode ends at its goal (the goal reward once per episode), none terminates
    assert np.sum(demos.reward == env.goal_reward) == info["episodes"] and np.all(demos.terminated == 0)
    # consecutive transitions chain: next_obs of one is the obs of the next, except across episodes
    chained = np.all(np.isclose(demos.next_obs[:-1], demos.obs[1:]), -1)
    ends = demos.reward[:-1] == env.goal_reward
    assert np.all(chained | ends) and not np.any(chained & ends)
    # every episode starts from its reset: the start pose at time 0, the same scan up to the lidar noise
    starts = np.concatenate([[0], np.flatnonzero(ends) + 1])
    assert len(starts) == info["episodes"]
    np.testing.assert_allclose(demos.obs[starts, :24], np.broadcast_to(demos.obs[0, :24], (len(starts), 24)), atol=0.1)
    assert np.all(demos.obs[starts, 25] > env.config.goal_range)


def test_demo_flags_set_the_margin_and_stay_off_by_default():
    plain = robotis.parse_args(["--stage", "3"])
    assert plain.demos == "none" and "demo_margin_weight" not in plain.agent_overrides
    on = robotis.parse_args(["--stage", "3", "--demos", "search", "--demo-margin", "0.5", "3"])
    assert on.agent_overrides["demo_margin_weight"] == 0.5 and on.agent_overrides["demo_margin"] == 3
    assert robotis.parse_args(["--stage", "3", "--demos", "search"]).agent_overrides["demo_margin_weight"] == 20
    # an explicit --set wins over the flag
    both = robotis.parse_args(["--stage", "3", "--demos", "search", "--set", "demo_margin_weight=2"])
    assert both.agent_overrides["demo_margin_weight"] == 2


def test_the_shipped_stage3_paths_load_and_reach_their_goals_in_the_noise_free_env(tmp_path):
    # docs/discrete/robotis-stage3-paths.json: python -m experiments.robotis_demos --stage 3 --out FILE
    stage3 = RobotisEnv(RobotisConfig(stage=3, noise_sigma=0.0))
    paths, settings = robotis_demos.load_paths("docs/discrete/robotis-stage3-paths.json", stage3)
    assert len(paths) == len(stage3.goal_candidates) and settings["clearance_m"] > 0
    have = [i for i, p in enumerate(paths) if p is not None]
    assert have and all(len(paths[i]) <= settings["horizon"] for i in have)
    # a handful of goals (the shortest, the longest and some between) replay into their goal range
    # without a collision within the path's length
    order = sorted(have, key=lambda i: len(paths[i]))
    for i in {order[0], order[len(order) // 3], order[2 * len(order) // 3], order[-1]}:
        outcome, steps = _run(stage3, stage3.goal_candidates[i], paths[i])
        assert outcome == "goal" and steps <= len(paths[i])
    # a file for other goal candidates is refused; save_paths writes what load_paths reads
    with pytest.raises(ValueError):
        robotis_demos.load_paths("docs/discrete/robotis-stage3-paths.json", RobotisEnv(RobotisConfig(stage=1)))
    f = tmp_path / "p.json"
    robotis_demos.save_paths(str(f), stage3, paths, {k: settings[k] for k in ("horizon", "cell_m", "yaw_bins", "clearance_m")})
    again, _ = robotis_demos.load_paths(str(f), stage3)
    assert all((a is None and b is None) or np.array_equal(a, b) for a, b in zip(again, paths))


def test_demo_paths_flag_needs_an_existing_file():
    args = robotis.parse_args(["--stage", "3", "--demos", "search", "--demo-paths", "docs/discrete/robotis-stage3-paths.json"])
    assert args.demo_paths.endswith("robotis-stage3-paths.json")
    with pytest.raises(cli.UsageError, match="no such file"):
        robotis.parse_args(["--stage", "3", "--demos", "search", "--demo-paths", "no/such/paths.json"])


def test_a_goal_step_may_collide_only_with_final_step_any(stage2):
    goals = np.array([[1.0, 1.0], [0.9, 0.2], [0.0, -0.8], [-1.0, 0.5]])
    strict, f_strict = reach.goal_paths(stage2, goals, horizon=45, cell=0.03, yaw_bins=36, clearance=0.05)
    loose, f_loose = reach.goal_paths(stage2, goals, horizon=45, cell=0.03, yaw_bins=36, clearance=0.05,
                                      final_step_any=True)
    # the looser goal test can only reach a goal sooner, and every path still ends in its goal range
    assert all(fl != -1 and fl <= fs for fs, fl in zip(f_strict, f_loose) if fs != -1)
    for g, p in zip(goals, loose):
        if p is not None:
            assert _run(stage2, g, p)[0] == "goal"


def test_safest_paths_probabilities_are_what_their_replays_under_the_noise_score(stage2):
    goals = np.array([[1.0, 1.0], [0.9, 0.2], [0.0, -0.8], [-1.0, 0.5], [5.0, 5.0]])
    paths, prob, length = reach.safest_paths(stage2, goals, horizon=45, cell=0.03, yaw_bins=36, sigma=0.01)
    assert paths[-1] is None and prob[-1] == 0 and length[-1] == -1      # outside the arena
    have = [i for i, p in enumerate(paths) if p is not None]
    assert len(have) >= 3 and all(len(paths[i]) == length[i] for i in have)
    for i in have:   # noise-free, each path reaches its goal (a collision only at the goal step)
        assert _run(stage2, goals[i], paths[i])[0] == "goal"
    # the oracle: replays under the env's own lidar noise (0.01 m) reach each goal as often as the search's
    # product of per-step passing probabilities says (binomial sd <= 0.025 at 400 trials)
    noisy = jaxnav.make("robotis-stage2")
    idx = np.repeat(np.asarray(have), 400)
    keys = jax.random.split(jax.random.PRNGKey(5), len(idx))
    reached, crashed = robotis_demos.mission_replay(noisy, keys, idx, paths, goal_xy=goals[idx])
    freq = reached.reshape(len(have), 400).mean(1)
    np.testing.assert_allclose(freq, prob[have], atol=0.08)
    assert np.all(reached | crashed)   # a path either reaches its goal or collides on the way
    # with a tolerance: per goal a path no longer than the safest one, within the tolerance of its probability
    short, sprob, slen = reach.safest_paths(stage2, goals, horizon=45, cell=0.03, yaw_bins=36, sigma=0.01, tolerance=0.1)
    assert [p is None for p in short] == [p is None for p in paths]
    assert np.all(slen[have] <= length[have]) and np.all(sprob[have] >= prob[have] - 0.1 - 1e-9)
    assert np.all(sprob[have] <= prob[have] + 1e-9)
    # the first collision-free path with no clearance is no more likely to survive than the safest one
    first, _ = reach.goal_paths(stage2, goals[have], horizon=45, cell=0.03, yaw_bins=36)
    idx2 = np.repeat(np.arange(len(have)), 400)
    r2, _ = robotis_demos.mission_replay(noisy, keys, idx2, first, goal_xy=goals[have][idx2])
    assert np.all(r2.reshape(len(have), 400).mean(1) <= prob[have] + 0.08)


def test_a_mission_without_a_path_is_neither_reached_nor_crashed(stage2):
    paths = [None, np.asarray([2] * 14, np.int32)]
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    env = RobotisEnv(RobotisConfig(stage=1, noise_sigma=0.0))
    reached, crashed = robotis_demos.mission_replay(env, keys, np.array([0, 1]), paths,
                                                    goal_xy=np.array([[0.6, 0.0], [0.6, 0.0]]))
    assert reached.tolist() == [False, True] and not crashed.any()


def test_the_planner_baseline_replays_the_shipped_safest_paths_on_the_missions():
    # docs/discrete/robotis-stage3-safest-paths.json: python -m experiments.robotis_demos --stage 3 --safest --out FILE
    env = jaxnav.make("robotis-stage3")
    planner = robotis.load_planner(robotis.SAFEST_PATHS[3], env)
    prob = planner["probability"]
    assert len(prob) == len(env.goal_candidates) and np.all((prob >= 0) & (prob <= 1))
    assert planner["goals_with_path"] == int(np.sum(prob > 0)) and planner["mean_probability"] == pytest.approx(prob.mean())
    key = jax.random.PRNGKey(1000)   # seed 0's evaluation missions
    pos, mission_prob = robotis.planner_outcomes(env, key, 20, planner)
    names = list(env.outcomes.names)
    won = pos == names.index("success")
    assert np.all(mission_prob[won] > 0)                          # only a goal with a path is ever reached
    assert np.all(pos[mission_prob == 0] == names.index("timeout"))
    assert robotis.parse_args(["--stage", "3"]).planner["path"] == robotis.SAFEST_PATHS[3]
    assert robotis.parse_args(["--stage", "3", "--obstacle-rotation", "0.25"]).planner is None   # not the study's speed
    # a paths file of the first-path search carries no probabilities: refused as a planner
    with pytest.raises(ValueError, match="safest"):
        robotis.load_planner("docs/discrete/robotis-stage3-paths.json", env)
