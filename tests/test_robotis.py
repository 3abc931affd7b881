"""The ROBOTIS stages: lidar against CPU MuJoCo's mj_ray with the moving cylinders at their
moved poses, the reward term by term, actions, goal respawn rules, obstacle motion."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.envs import robotis


@pytest.fixture(scope="module")
def envs():
    return {s: jaxnav.make(f"robotis-stage{s}", noise_sigma=0.0) for s in (1, 2, 3, 4)}


@pytest.mark.parametrize("stage", [1, 2, 3, 4])
def test_lidar_matches_mj_ray_with_obstacles_moved(envs, stage):
    env = envs[stage]
    rng = np.random.default_rng(stage)
    scan = jax.jit(env.scan)
    lim = 2.2 if stage == 4 else 1.7
    for _ in range(12):
        x, y = rng.uniform(-lim, lim, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        movers = rng.uniform(-lim, lim, (len(env.movers), 2)).astype(np.float32)
        ours = np.asarray(scan(jnp.float32(x), jnp.float32(y), jnp.float32(yaw), jnp.asarray(movers)))
        ref = robotis.mj_ray_oracle(env, x, y, yaw, movers)
        ref = np.clip(np.where(np.isinf(ref), 3.5, ref), 0.12, 3.5)
        np.testing.assert_allclose(ours, ref, atol=1e-4)
    if stage in (3, 4):   # the moved obstacles matter: the scan differs from the one at their start
        start = np.asarray(scan(jnp.float32(x), jnp.float32(y), jnp.float32(yaw), jnp.asarray(env._mover_xy0)))
        assert np.max(np.abs(start - ours)) > 0.05


def test_yaw_reward_by_hand():
    # heading 0: angle_a = pi/4 + pi/8 a; frac(0.25 + angle / 2pi) = 3/8 + a/16 -> yaw [.5, .75, 1, .75, .5]
    np.testing.assert_allclose(np.asarray(robotis.yaw_reward(jnp.float32(0.0))), [0.5, 0.75, 1, 0.75, 0.5],
                               atol=1e-6)
    # heading pi/4: frac = 1/2 + a/16 -> yaw = 1 - a/4: the hardest left turn (action 0) is best
    np.testing.assert_allclose(np.asarray(robotis.yaw_reward(jnp.float32(math.pi / 4))), [1, 0.75, 0.5, 0.25, 0],
                               atol=1e-6)
    # heading -pi/2: angle_4 = pi/4 -> 0.5; angle_0 = -pi/4 -> mod 2pi: frac(0.25 + 7/8) = 1/8 -> -0.5
    np.testing.assert_allclose(np.asarray(robotis.yaw_reward(jnp.float32(-math.pi / 2)))[[0, 4]], [-0.5, 0.5],
                               atol=1e-6)
    # r = round(yaw * 5, 2) * 2 ** (d / d0): straight at the goal, at the respawn distance: 5 * 2
    assert float(robotis.shaped_reward(jnp.float32(0.0), 1.0, 1.0, 2)) == pytest.approx(10.0)
    assert float(robotis.shaped_reward(jnp.float32(0.0), 0.5, 1.0, 1)) == pytest.approx(3.75 * 2 ** 0.5, rel=1e-6)
    assert float(robotis.shaped_reward(jnp.float32(0.1), 0.0, 1.0, 0)) == pytest.approx(round(5 * float(
        robotis.yaw_reward(jnp.float32(0.1))[0]), 2), rel=1e-6)


def test_actions_motion_and_state_layout(envs):
    cfg = envs[1].config
    np.testing.assert_allclose(np.asarray(robotis.angular_velocity(jnp.arange(5), cfg)), [1.5, 0.75, 0, -0.75, -1.5])
    s = envs[1].reset(jax.random.PRNGKey(0))
    assert s.obs.shape == (26,) and envs[2].reset(jax.random.PRNGKey(0)).obs.shape == (28,)
    s1 = envs[1].step(s, jnp.int32(2))   # straight: 0.15 m/s for 0.2 s
    np.testing.assert_allclose(np.asarray(s1.info["pose"]), [0.03, 0.0, 0.0], atol=1e-6)
    s2 = envs[1].step(s, jnp.int32(0))
    assert float(s2.info["pose"][2]) == pytest.approx(0.3, abs=1e-6)
    # heading and distance rounded to 0.01, the state's last two values in stage 1
    x, y = 0.03, 0.0
    gx, gy = np.asarray(s1.info["goal"])
    assert float(s1.obs[25]) == pytest.approx(round(math.hypot(gx - x, gy - y), 2), abs=1e-6)
    assert float(s1.obs[24]) == pytest.approx(round(math.atan2(gy - y, gx - x), 2), abs=1e-6)
    # stages 2-4: minimum range (rounded) and its beam index
    s = envs[2].reset(jax.random.PRNGKey(0))
    assert float(s.obs[26]) == pytest.approx(round(float(jnp.min(s.obs[:24])), 2), abs=1e-6)
    assert int(s.obs[27]) == int(jnp.argmin(s.obs[:24]))


def _at(env, state, x, y, yaw, goal):
    info = dict(state.info, pose=jnp.array([x, y, yaw], jnp.float32), goal=jnp.array(goal, jnp.float32),
                goal_distance=jnp.float32(1.0))
    return state.replace(info=info)


@pytest.mark.parametrize("stage, crash, goal", [(1, -200, 200), (2, -150, 200), (3, -150, 200), (4, -500, 1000)])
def test_collision_and_goal_rewards_per_stage(envs, stage, crash, goal):
    env = envs[stage]
    s = env.reset(jax.random.PRNGKey(1))
    wall = 1.925 - 0.075 if stage < 4 else 2.425 - 0.075
    # facing the +x wall, 0.1 m short of it after the step: collision (lidar < 0.13), terminal
    hit = env.step(_at(env, s, wall - 0.1 - 0.03 + 0.032, -0.9 if stage < 4 else 0.9, 0.0, (0.0, -1.0)), jnp.int32(2))
    assert float(hit.reward) == crash and float(hit.info["terminated"]) == 1 and float(hit.metrics["crash"]) == 1
    # 0.05 m before the goal: reached, +goal, the episode goes on and the goal respawns
    g0 = (0.5, -1.0) if stage < 4 else (0.5, -1.5)
    got = env.step(_at(env, s, g0[0] - 0.08, g0[1], 0.0, g0), jnp.int32(2))
    assert float(got.reward) == goal and float(got.done) == 0 and float(got.metrics["goal"]) == 1
    new = np.asarray(got.info["goal"])
    if stage < 4:
        assert not np.all(np.abs(new - g0) < 1.0)
    else:
        assert not np.allclose(new, g0)
    # an ordinary step: the shaped reward alone (plus -5 near an obstacle in stage 4)
    s = _at(env, s, 0.0 if stage < 4 else -0.7, 0.0, 0.0, (1.0, 0.0) if stage < 4 else (0.3, 0.0))
    ok = env.step(s, jnp.int32(2))
    _, heading, dist = env._observe(jnp.full(24, 3.5), *ok.info["pose"], ok.info["goal"])
    want = float(robotis.shaped_reward(heading, dist, 1.0, 2))
    near = env.near_reward if float(jnp.round(ok.metrics["min_range"] * 100) / 100) < env.near_range else 0.0
    assert float(ok.reward) == pytest.approx(want + near, rel=1e-6)


def test_goal_respawn_rules(envs):
    env = envs[2]
    pick = jax.jit(jax.vmap(env._pick_goal, in_axes=(0, None)))
    last = jnp.array([1.0, 1.0])
    goals = np.asarray(pick(jax.random.uniform(jax.random.PRNGKey(0), (4000,)), last))
    grid = np.round(goals * 10)
    assert np.all(np.abs(grid - goals * 10) < 1e-4) and np.all(np.abs(goals) <= 1.2 + 1e-6)
    for spot in [(0.6, 0.6), (0.6, -0.6), (-0.6, 0.6), (-0.6, -0.6), (0.0, 0.0)]:
        assert not np.any(np.all(np.abs(goals - spot) <= 0.4 + 1e-6, -1)), spot
    assert not np.any(np.all(np.abs(goals - np.asarray(last)) < 1.0, -1))
    # uniform over what the rules leave (rejection sampling's distribution)
    allowed = [g for g in env.goal_candidates if not np.all(np.abs(g - np.asarray(last)) < 1.0)]
    counts = np.unique(goals, axis=0, return_counts=True)[1]
    assert len(counts) == len(allowed) and counts.min() > 0.2 * 4000 / len(allowed)
    env4 = envs[4]
    g4 = np.asarray(jax.vmap(env4._pick_goal, in_axes=(0, None))(jnp.linspace(0, 0.999, 500), jnp.array([0.6, 0.0])))
    assert not np.any(np.all(np.isclose(g4, [0.6, 0.0]), -1)) and len(np.unique(g4, axis=0)) == 12


def test_moving_obstacles_follow_the_scripts(envs):
    s = envs[3].reset(jax.random.PRNGKey(0))
    s = envs[3].step(s, jnp.int32(2))   # 0.2 s at 0.5 rad/s: 0.1 rad about the origin
    c, n = math.cos(0.1), math.sin(0.1)
    np.testing.assert_allclose(np.asarray(s.info["movers"][0]), [0.6 * c - 0.6 * n, 0.6 * n + 0.6 * c], atol=1e-6)
    s = envs[4].reset(jax.random.PRNGKey(0))
    s = envs[4].step(s, jnp.int32(2))   # two 0.1 s ticks of the first legs
    np.testing.assert_allclose(np.asarray(s.info["movers"]), [[2 - 0.01, 2 - 0.024], [-2 + 0.014, -2 - 0.002]],
                               atol=1e-6)
    step = jax.jit(envs[4].move_obstacles)
    movers, legs = s.info["movers"], s.info["legs"]
    for i in range(3000):   # 600 s: both loops come round, legs advance and wrap
        movers, legs = step(movers, legs, 0.0)
    assert np.all(np.abs(np.asarray(movers)) < 2.5)


def test_obstacle_rotation_option_sets_stage_3s_speed(envs):
    assert envs[3].obstacle_rotation == 0.5 and envs[2].obstacle_rotation == 0.0
    slow = jaxnav.make("robotis-stage3", noise_sigma=0.0, obstacle_rotation=0.25)
    s = slow.step(slow.reset(jax.random.PRNGKey(0)), jnp.int32(2))   # 0.2 s at 0.25 rad/s: 0.05 rad
    c, n = math.cos(0.05), math.sin(0.05)
    np.testing.assert_allclose(np.asarray(s.info["movers"][0]), [0.6 * c - 0.6 * n, 0.6 * n + 0.6 * c], atol=1e-6)
    still = jaxnav.make("robotis-stage3", noise_sigma=0.0, obstacle_rotation=0.0)
    s = still.step(still.reset(jax.random.PRNGKey(0)), jnp.int32(2))
    np.testing.assert_allclose(np.asarray(s.info["movers"][0]), [0.6, 0.6], atol=1e-6)
    with pytest.raises(ValueError, match="do not rotate"):
        jaxnav.make("robotis-stage2", obstacle_rotation=0.25)
    with pytest.raises(ValueError, match="obstacle_rotation"):
        jaxnav.make("robotis-stage3", obstacle_rotation=-1.0)


def test_rotating_stages_are_the_worlds_with_a_rotation(envs):
    """RobotisConfig refuses obstacle_rotation for a stage outside ROTATING_STAGES before any build; that
    list must name exactly the stages whose world states a rotation."""
    from jaxnav.envs.robotis import ROTATING_STAGES, RobotisConfig
    for stage in (1, 2, 3, 4):
        have = {envs[stage].mj_model.numeric(i).name for i in range(envs[stage].mj_model.nnumeric)}
        assert ("obstacle_rotation" in have) == (stage in ROTATING_STAGES), stage
    with pytest.raises(ValueError, match="stage 4's obstacles do not rotate"):
        RobotisConfig(stage=4, obstacle_rotation=0.1)
    assert RobotisConfig(stage=3, obstacle_rotation=0.0).obstacle_rotation == 0.0


def test_bad_stage_is_rejected():
    with pytest.raises(ValueError, match="stage=5"):
        jaxnav.make("robotis-stage1", stage=5)


def test_build_robotis_reproduces_committed_worlds():
    import importlib.util
    from conftest import ROOT, SHARED, require
    spec = importlib.util.spec_from_file_location("build_robotis", ROOT / "models/tools/build_robotis.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.DATA = require(SHARED / "data" / "robotis")
    for s in (1, 2, 3, 4):
        assert mod.world(s) == (ROOT / f"models/worlds/robotis_stage{s}.xml").read_text(), s
