"""The reward-shaping task: wheels, motion, the box, the rewards term by term, the CLIs' smoke runs."""
import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav import spaces
from jaxnav.envs import reward_shaping as rs
from jaxnav.envs.wrappers import ObservationHistory, wrap_for_training


@pytest.fixture(scope="module")
def env():
    return jaxnav.make("reward-shaping")


def test_wheel_table_and_motion(env):
    cfg = env.config
    np.testing.assert_allclose(np.asarray(rs.wheel_speeds(jnp.arange(9), cfg))[[0, 4, 8, 2]],
                               [[20, 20], [0, 0], [-20, -20], [20, -20]])
    s = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(s.obs), [0.056, 0.062], atol=1e-6)   # the gyro link, yaw 0
    s1 = env.step(s, jnp.int32(0))   # both forward: 0.035 * 20 = 0.7 m/s for 0.1 s
    np.testing.assert_allclose(np.asarray(s1.info["pose"]), [0.07, 0.0, 0.0], atol=1e-6)
    s2 = env.step(s, jnp.int32(6))   # left back, right forward: turn in place at 0.035 * 40 / 0.23 rad/s
    np.testing.assert_allclose(np.asarray(s2.info["pose"]), [0, 0, 0.035 * 40 / 0.23 * 0.1], atol=1e-6)
    assert env.observation_space.shape == (2,) and env.action_space.n == 9


def test_negative_reward_term_by_term(env):
    s = env.reset(jax.random.PRNGKey(0))
    s1 = env.step(s, jnp.int32(0))
    gx, gy = 0.07 + 0.056, 0.062
    d = math.hypot(5.5 - gx, 5.5 - gy)
    assert float(s1.reward) == pytest.approx(-d * d, rel=1e-5)
    terms = rs.reward_terms(jnp.float32(2.0), jnp.float32(2.5), jnp.asarray(False), jnp.asarray(True), env.config)
    assert {k: float(v) for k, v in terms.items()} == {"distance": -4.0, "end": -100.0}
    # the last step of the time limit carries the end penalty
    last = s.replace(info=dict(s.info, steps=jnp.int32(env.episode_length - 1)))
    assert float(env.step(last, jnp.int32(0)).reward) == pytest.approx(-d * d - 100, rel=1e-5)


def test_positive_reward_term_by_term_and_arrival():
    env = jaxnav.make("reward-shaping", reward="positive")
    cfg = env.config
    terms = rs.reward_terms(jnp.float32(2.0), jnp.float32(2.5), jnp.asarray(False), jnp.asarray(False), cfg)
    assert {k: float(v) for k, v in terms.items()} == {"progress": 5.0, "goal": 0.0, "end": 0.0}
    s = env.reset(jax.random.PRNGKey(0))
    near = jnp.array([5.5 - 0.056 - 0.3, 5.5 - 0.062, 0.0])   # gyro 0.3 m short of the target, facing it
    s = s.replace(info=dict(s.info, pose=near, distance=jnp.float32(0.3)))
    s1 = env.step(s, jnp.int32(0))   # 0.07 m on: within 0.3 m -> success, terminal
    assert float(s1.metrics["arrive"]) == 1 and float(s1.done) == 1
    assert float(s1.reward) == pytest.approx(10 * 0.07 + 100, rel=1e-4)
    out = s.replace(info=dict(s.info, pose=jnp.array([9.9, 0.0, 0.0])))
    s2 = env.step(out, jnp.int32(0))
    assert float(s2.metrics["out"]) == 1 and float(s2.done) == 1 and float(s2.reward) < -99


def test_box_blocks_without_ending_the_episode():
    env = jaxnav.make("reward-shaping", obstacle=True)
    s = env.reset(jax.random.PRNGKey(0))
    s = s.replace(info=dict(s.info, pose=jnp.array([-0.5, 0.2, math.pi])))   # 0.2 m from the box's face
    s1 = env.step(s, jnp.int32(0))   # would come within 0.175 m: blocked
    np.testing.assert_allclose(np.asarray(s1.info["pose"][:2]), [-0.5, 0.2], atol=1e-6)
    assert float(s1.metrics["collision"]) == 1 and float(s1.done) == 0
    free = jaxnav.make("reward-shaping").step(s, jnp.int32(0))
    assert float(free.info["pose"][0]) == pytest.approx(-0.57, abs=1e-6)


def test_accuracy_definitions():
    acc = rs.accuracy([0.2, 7.78 / 2, 0.1], [7.78, 7.78, 7.78])
    assert acc["accuracy"] == pytest.approx(np.mean([1 - 0.2 / 7.78, 0.5, 1 - 0.1 / 7.78]))
    assert acc["within_radius"] == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="reward='shaped'"):
        jaxnav.make("reward-shaping", reward="shaped")


def _run(args, cwd):
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=900)


def test_reward_shaping_cli_smoke(tmp_path):
    out = tmp_path / "rs"
    r = _run(["experiments.reward_shaping", "--algos", "qrdqn", "--rewards", "positive", "--scenarios", "obstacle",
              "--steps", "40", "--num-envs", "2", "--seeds", "0", "1", "--chunk-steps", "20", "--out", str(out),
              "--history", "3", "--no-progress"], None)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["history"] == 3 and summary["observation"] == "x, y"
    res = summary["results"]["qrdqn"]["positive"]["obstacle"]
    assert len(res["final_distance"]) == 2 and -3 < res["accuracy"] <= 1 and 0 <= res["within_0.3m"] <= 1
    assert (out / "curves.png").exists() and (out / "results.md").exists()
    bad = _run(["experiments.reward_shaping", "--rewards", "shaped"], None)
    assert bad.returncode == 2 and "--rewards 'shaped'" in bad.stderr
    bad = _run(["experiments.reward_shaping", "--history", "0"], None)
    assert bad.returncode == 2 and "--history" in bad.stderr


def test_the_memoryless_agent_gets_its_recipe_and_the_others_keep_theirs():
    """--history 1 with reward-shaping-fast: the 256-256 net, 3-step returns for both rewards and the first
    greedy arrival kept (docs/reward-shaping.md); --history 8 and --preset sb3 unchanged."""
    from experiments import reward_shaping as rs
    one, eight = rs.parse_args(["--history", "1"]), rs.parse_args([])
    assert one.until_solved and one.chunk_steps == rs.MEMORYLESS_CHUNK
    assert not eight.until_solved and eight.chunk_steps == rs.DEFAULT_CHUNK
    assert not rs.parse_args(["--history", "1", "--no-until-solved"]).until_solved
    assert not rs.parse_args(["--history", "1", "--preset", "sb3"]).until_solved
    for algo in ("dqn", "qrdqn"):
        for shaped in (False, True):
            c1 = rs.agent_config(algo, 96_000, shaped=shaped, history=1)
            c8 = rs.agent_config(algo, 96_000, shaped=shaped, history=8)
            assert (c1.hidden, c1.n_step) == ((256, 256), 3)
            assert (c8.hidden, c8.n_step) == ((64, 64), 3)   # 3-step returns for both rewards
            assert rs.agent_config(algo, 96_000, preset="sb3", shaped=shaped).n_step == (3 if shaped else 1)
            assert c1.gamma == c8.gamma and c1.lr == c8.lr   # the discount (and so the optimum) is the same
    assert rs.agent_config("dqn", 96_000, preset="sb3", history=1).hidden == (64, 64)


def test_set_overrides_the_learner_and_refuses_unknown_fields():
    """--set KEY=VALUE on both discrete CLIs: typed like the preset's field, applied on top of the recipe,
    checked at parse time (nothing compiles)."""
    from jaxnav import cli
    from experiments import reward_shaping as rs_cli
    from experiments import robotis
    a = rs_cli.parse_args(["--algos", "qrdqn", "--set", "n_step=5", "kappa=2"])
    assert a.agent_overrides == {"qrdqn": {"n_step": 5, "kappa": 2.0}}
    assert rs_cli.parse_args([]).agent_overrides == {"dqn": {}, "qrdqn": {}}
    with pytest.raises(cli.UsageError, match="kappa"):   # DQN has no kappa: refused for that algo
        rs_cli.parse_args(["--algos", "dqn", "--set", "kappa=2"])
    b = robotis.parse_args(["--stage", "3", "--set", "hidden=256,256", "n_step=3", "--history", "4",
                            "--delta-scale", "10", "--explore-fraction", "0.3"])
    assert b.agent_overrides == {"hidden": (256, 256), "n_step": 3}
    assert (b.history, b.delta_scale, b.explore_fraction) == (4, 10.0, 0.3)
    for bad, msg in ((["--set", "widths=3"], "no field"), (["--delta-scale", "10"], "--history"),
                     (["--explore-fraction", "0"], "--explore-fraction")):
        with pytest.raises(cli.UsageError, match=msg):
            robotis.parse_args(["--stage", "3", *bad])


def test_robotis_cli_smoke(tmp_path):
    out = tmp_path / "rb"
    r = _run(["experiments.robotis", "--stage", "3", "--steps", "40", "--chunk-steps", "20", "--seeds", "0", "1",
              "--eval-missions", "2", "--eval-episodes", "1", "--out", str(out)], None)  # progress on, to a pipe
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert 0 <= s["eval"]["success_rate"] <= 1 and len(s["per_seed"]) == 2
    # stage 3 at the study's speed: success also over the missions the reachability search marks reachable
    assert 0 <= s["eval"]["reachable_share"] <= 1 and 0 < s["eval"]["ceiling_all_goals"] < 1
    for p in s["per_seed"]:
        assert p["reachable_missions"] == round(p["reachable_share"] * 2)
        assert p["success_rate_reachable"] is None or 0 <= p["success_rate_reachable"] <= 1
    for kind in ("random", "scripted"):
        assert 0 <= s["baselines"][kind]["success_rate"] <= 1 and len(s["baselines"][kind]["per_seed"]) == 2
    assert "\r" not in r.stdout and "\r" not in r.stderr and "chunk 2/2" in r.stderr   # plain lines on stderr
    for f in ("reward_curve.png", "q_curve.png", "trajectories.png", "seed0/metrics.csv", "seed1/checkpoint.npz"):
        assert (out / f).exists(), f
    bad = _run(["experiments.robotis", "--stage", "5"], None)
    assert bad.returncode == 2 and "--stage 5" in bad.stderr


def test_observe_heading_option():
    env = jaxnav.make("reward-shaping", observe_heading=True)
    assert env.observation_space.shape == (4,)
    s = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(s.obs), [0.056, 0.062, 1.0, 0.0], atol=1e-6)
    s1 = env.step(s, jnp.int32(6))   # turn in place by 0.6087 rad
    yaw = 0.035 * 40 / 0.23 * 0.1
    np.testing.assert_allclose(np.asarray(s1.obs[2:]), [math.cos(yaw), math.sin(yaw)], atol=1e-6)


def test_observation_history_stacks_newest_first_and_starts_full(env):
    hist = ObservationHistory(env, 3)
    assert hist.observation_space.shape == (6,) and hist.observation_size == 6
    np.testing.assert_allclose(hist.observation_space.low_array, -10.0)
    s = hist.reset(jax.random.PRNGKey(0))
    p0 = [0.056, 0.062]                        # the gyro link at the start, yaw 0
    np.testing.assert_allclose(np.asarray(s.obs), p0 * 3, atol=1e-6)
    s1 = hist.step(s, jnp.int32(0))            # both wheels forward: +0.07 m along x
    p1 = [0.126, 0.062]
    np.testing.assert_allclose(np.asarray(s1.obs), p1 + p0 + p0, atol=1e-6)
    s2 = hist.step(s1, jnp.int32(0))
    np.testing.assert_allclose(np.asarray(s2.obs), [0.196, 0.062] + p1 + p0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(s.obs), p0 * 3, atol=1e-6)   # the input state is untouched


def test_observation_history_as_moves_shows_the_heading(env):
    hist = ObservationHistory(env, 3, delta_scale=10.0)
    s = hist.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(s.obs), [0.056, 0.062, 0, 0, 0, 0], atol=1e-6)
    # turn in place: the base stays at the origin, the off-centre gyro link swings through the yaw
    yaw = 0.035 * 40 / 0.23 * 0.1
    g = [0.056 * math.cos(yaw) - 0.062 * math.sin(yaw), 0.056 * math.sin(yaw) + 0.062 * math.cos(yaw)]
    s1 = hist.step(s, jnp.int32(6))
    move = [10 * (g[0] - 0.056), 10 * (g[1] - 0.062)]
    np.testing.assert_allclose(np.asarray(s1.obs), g + move + [0, 0], atol=1e-5)
    s2 = hist.step(s1, jnp.int32(4))            # both wheels stopped: no move, the last one shifts back
    np.testing.assert_allclose(np.asarray(s2.obs), g + [0, 0] + move, atol=1e-5)
    np.testing.assert_allclose(hist.observation_space.high_array[2:], 10 * 20.0)   # a move spans the box at most


def test_observation_history_restarts_at_an_auto_reset(env):
    benv = wrap_for_training(ObservationHistory(env, 3), num_envs=2, episode_length=2)
    s = benv.reset(jax.random.PRNGKey(1))
    step = jax.jit(benv.step)
    s = step(s, jnp.zeros(2, jnp.int32))
    s = step(s, jnp.zeros(2, jnp.int32))       # the time limit ends both episodes here
    assert np.all(np.asarray(s.done) == 1)
    np.testing.assert_allclose(np.asarray(s.obs), [[0.056, 0.062] * 3] * 2, atol=1e-6)   # fresh, full of the start
    np.testing.assert_allclose(np.asarray(s.info["next_obs"])[:, :2], [[0.196, 0.062]] * 2, atol=1e-6)
    np.testing.assert_allclose(np.asarray(s.info["next_obs"])[:, 2:4], [[0.126, 0.062]] * 2, atol=1e-6)


def test_observation_history_refuses_bad_arguments(env):
    with pytest.raises(ValueError, match="history length"):
        ObservationHistory(env, 0)
    with pytest.raises(ValueError, match="delta_scale"):
        ObservationHistory(env, 2, delta_scale=0.0)
    with pytest.raises(ValueError, match="flat Box"):
        ObservationHistory(_DiscreteObs(env), 2)


class _DiscreteObs:
    """An env stub whose observation is a discrete index (nothing to stack as a vector)."""

    def __init__(self, env):
        self.env = env

    observation_space = property(lambda self: spaces.Discrete(4))


def test_stay_value_shaping_keeps_every_policys_rank():
    # Phi(s) = -d^2 / (1 - gamma): each step adds gamma (1 - terminated) Phi(s') - Phi(s), so the shaped
    # discounted return of any episode is the study's minus Phi(start) (Ng et al. 1999), whatever the actions
    gamma = 0.95
    raw = jaxnav.make("reward-shaping", obstacle=True)
    shaped = rs.StayValueShaping(raw, gamma)
    with pytest.raises(ValueError, match="gamma"):
        rs.StayValueShaping(raw, 1.0)
    s = shaped.reset(jax.random.PRNGKey(0))
    d0 = float(s.info["distance"])
    s1 = shaped.step(s, jnp.int32(0))
    d1 = float(s1.info["distance"])
    assert float(s1.reward) == pytest.approx(-d1 ** 2 + (d0 ** 2 - gamma * d1 ** 2) / (1 - gamma), rel=1e-5)
    step_raw, step_shaped = jax.jit(raw.step), jax.jit(shaped.step)
    for seed, drive in ((0, False), (1, True)):   # random actions (time limit); straight to the target (arrives)
        acts = np.asarray(jax.random.randint(jax.random.PRNGKey(seed), (raw.episode_length,), 0, 9))
        sr = ss = raw.reset(jax.random.PRNGKey(0))
        g_raw = g_shaped = 0.0
        for t, a in enumerate(acts):
            if drive:   # steer toward (5.5, 5.5): one wheel stopped while the bearing is off by > 0.3 rad
                x, y, yaw = (float(v) for v in sr.info["pose"])
                err = (math.atan2(5.5 - y, 5.5 - x) - yaw + math.pi) % (2 * math.pi) - math.pi
                a = 3 if err > 0.3 else (1 if err < -0.3 else 0)
            sr, ss = step_raw(sr, jnp.int32(a)), step_shaped(ss, jnp.int32(a))
            g_raw += gamma ** t * float(sr.reward)
            g_shaped += gamma ** t * float(ss.reward)
            if float(sr.done) or t + 1 == raw.episode_length:
                break
        end = 0.0 if float(sr.done) else gamma ** (t + 1) * -float(sr.info["distance"]) ** 2 / (1 - gamma)
        assert bool(sr.metrics["arrive"]) == drive
        # truncated (not terminal): the return still holds gamma^T Phi(s_T), which the learner bootstraps
        assert g_shaped == pytest.approx(g_raw + end + d0 ** 2 / (1 - gamma), rel=1e-4, abs=1e-2)
