"""NavEnv: motion, rewards, targets, resets, determinism, batching and errors."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.envs import nav, wrap_for_training
from jaxnav.sim import lidar

FORWARD = jnp.array([0.0, 1.0])     # full linear (0.26 m/s), no turn
STOP = jnp.array([0.0, -1.0])


@pytest.fixture(scope="module")
def corridor():
    env = jaxnav.make("corridor")
    return env, jax.jit(env.reset), jax.jit(env.step)


def set_pose(state, x, y, yaw):
    return state.replace(pipeline_state=state.pipeline_state.replace(qpos=jnp.array([x, y, yaw], jnp.float32)))


def test_spaces_and_layout(corridor):
    env, reset, _ = corridor
    s = reset(jax.random.PRNGKey(0))
    assert env.observation_size == 28 and env.action_size == 2 and s.obs.shape == (28,)
    assert env.mj_model.nq == 3 and env.backend == "mjx"
    # start: (0, 0) facing -x, nothing commanded yet
    np.testing.assert_allclose(s.pipeline_state.qpos, [0, 0, math.pi], atol=1e-6)
    np.testing.assert_allclose(s.obs[26:], [0.0, 0.0])
    target = np.asarray(s.info["target"])
    np.testing.assert_allclose(s.obs[24], np.hypot(*target), rtol=1e-5)
    np.testing.assert_allclose(s.obs[25], nav.wrap_angle(np.arctan2(target[1], target[0]) - math.pi), atol=1e-5)
    assert np.all((s.obs[:24] > 0) & (s.obs[:24] <= 1.0))
    for key in ("crash", "crash_lidar", "crash_overlap", "arrive", "distance"):
        assert key in s.metrics


def test_kinematic_straight_line_and_arc(corridor):
    _, reset, step = corridor
    s = set_pose(reset(jax.random.PRNGKey(1)), 0.0, 0.0, 0.0)
    for _ in range(10):   # 1 s at 0.26 m/s
        s = step(s, FORWARD)
    np.testing.assert_allclose(s.pipeline_state.qpos, [0.26, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(s.obs[26:], [0.26, 0.0], atol=1e-6)
    # a full circle at v = 0.13 m/s, w = 1 rad/s returns to the start (exact arcs, not Euler)
    s = set_pose(s, 0.0, 0.0, 0.0)
    steps = int(round(2 * math.pi / 0.1))
    for _ in range(steps):
        s = step(s, jnp.array([1.0, 0.0]))
    x, y, yaw = np.asarray(s.pipeline_state.qpos)
    assert abs(yaw - nav.wrap_angle(steps * 0.1)) < 1e-4
    radius = 0.13
    expect = radius * np.array([np.sin(steps * 0.1), 1 - np.cos(steps * 0.1)])
    np.testing.assert_allclose([x, y], expect, atol=1e-4)


def test_velocity_limits_clip():
    env = jaxnav.make("corridor", robot="burger", max_angular_cmd=5.0)
    s = set_pose(env.reset(jax.random.PRNGKey(0)), 0.0, 0.0, 0.0)
    s = env.step(s, jnp.array([1.0, 1.0]))
    np.testing.assert_allclose(s.info["velocity"], [0.22, 2.84], rtol=1e-6)   # burger limits
    env = jaxnav.make("corridor", max_angular_cmd=5.0)
    s = env.step(env.reset(jax.random.PRNGKey(0)), jnp.array([-1.0, 3.0]))   # actions clip to [-1, 1] first
    np.testing.assert_allclose(s.info["velocity"], [0.26, -1.82], rtol=1e-6)


def test_wheel_acceleration_limit():
    env = jaxnav.make("corridor", wheel_acceleration=1.0)
    s = set_pose(env.reset(jax.random.PRNGKey(0)), 0.0, 0.0, 0.0)
    speeds = []
    for _ in range(4):
        s = env.step(s, FORWARD)
        speeds.append(float(s.info["velocity"][0]))
    np.testing.assert_allclose(speeds, [0.1, 0.2, 0.26, 0.26], atol=1e-6)


def test_reward_terms_hand_computed():
    cfg = nav.NavConfig()
    ranges = jnp.full(24, 3.5).at[5].set(0.4)
    terms, crash, arrive = nav.reward_terms(ranges, 5.0, 4.9, 0.9, 0.1, cfg, 3.5)
    expect = {"progress": 420 * 0.1, "laser": (23 + 0.4 / 3.5) - 24, "collision": -80.0, "angular": -1.0,
              "linear": -2.0, "arrive": 0.0}
    for k, v in expect.items():
        assert float(terms[k]) == pytest.approx(v, abs=1e-4), k
    assert not bool(crash) and not bool(arrive)
    ranges = jnp.full(24, 2.0).at[0].set(0.2)
    terms, crash, arrive = nav.reward_terms(ranges, 1.05, 0.95, -0.5, 0.5, cfg, 3.5)
    assert bool(crash) and bool(arrive)
    assert float(terms["collision"]) == -200.0 and float(terms["arrive"]) == 100.0
    assert float(terms["angular"]) == 0.0 and float(terms["linear"]) == 0.0
    assert float(terms["laser"]) == pytest.approx(23 * 2.0 / 3.5 + 0.2 / 3.5 - 24, abs=1e-4)
    assert float(terms["progress"]) == pytest.approx(42.0, abs=1e-3)


def test_step_reward_is_the_sum_of_terms(corridor):
    env, reset, step = corridor
    s0 = reset(jax.random.PRNGKey(3))
    action = jnp.array([0.9, -0.7])
    s1 = step(s0, action)
    lin, ang, sig = nav.action_to_command(action, env.config)
    terms, _, _ = nav.reward_terms(s1.info["ranges"], s0.info["prev_distance"], s1.metrics["distance"], ang, sig,
                                   env.config, 3.5)
    assert float(s1.reward) == pytest.approx(float(sum(terms.values())), abs=1e-3)
    assert float(terms["angular"]) == -1.0 and float(terms["linear"]) == -2.0


def test_crash_by_lidar_and_by_overlap(corridor):
    env, reset, step = corridor
    s = reset(jax.random.PRNGKey(0))
    # unit_box_0 spans x in [-2.59, -1.59] at y = -0.6: the scan site 0.2 m from it, the base 0.07 m short: a lidar crash only
    s1 = step(set_pose(s, -1.45, -0.6, math.pi), STOP)
    assert float(s1.metrics["crash_lidar"]) == 1.0 and float(s1.metrics["crash_overlap"]) == 0.0
    assert float(s1.done) == 1.0 and float(s1.info["terminated"]) == 1.0
    assert float(s1.reward) < -200
    # inside the box: both
    s2 = step(set_pose(s, -2.0, -0.6, 0.0), STOP)
    assert float(s2.metrics["crash_overlap"]) == 1.0
    # open corridor: neither
    s3 = step(set_pose(s, 0.0, 0.8, math.pi), STOP)
    assert float(s3.metrics["crash"]) == 0.0 and float(s3.done) == 0.0


def test_trial_semantics_reset_robot_and_continue():
    env = jaxnav.make("corridor", semantics="trial")
    s = env.reset(jax.random.PRNGKey(0))
    s1 = env.step(set_pose(s, -1.45, -0.6, math.pi), STOP)
    assert float(s1.done) == 0.0 and float(s1.info["terminated"]) == 1.0 and float(s1.metrics["crash"]) == 1.0
    np.testing.assert_allclose(s1.pipeline_state.qpos, [0, 0, math.pi], atol=1e-6)
    # arrival draws a new target and the trial goes on
    tgt = s.info["target"]
    s2 = env.step(set_pose(s, float(tgt[0]) + 0.5, float(tgt[1]), 0.0), STOP)
    assert float(s2.metrics["arrive"]) == 1.0 and float(s2.done) == 0.0
    assert not np.allclose(s2.info["target"], tgt)
    assert float(s2.info["terminated"]) == 1.0
    # trial_bootstrap: the same resets, no termination marks (the learner bootstraps through them)
    env_b = jaxnav.make("corridor", semantics="trial", trial_bootstrap=True)
    s = env_b.reset(jax.random.PRNGKey(0))
    b1 = env_b.step(set_pose(s, -1.45, -0.6, math.pi), STOP)
    assert float(b1.metrics["crash"]) == 1.0 and float(b1.info["terminated"]) == 0.0 and float(b1.done) == 0.0
    np.testing.assert_allclose(b1.pipeline_state.qpos, [0, 0, math.pi], atol=1e-6)
    np.testing.assert_allclose(b1.obs, s1.obs, atol=1e-6)
    assert float(b1.reward) == float(s1.reward)


def test_target_sampling_ranges():
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    corridor, maze = (jaxnav.make(name).target_rule for name in ("corridor", "maze"))
    t = np.asarray(jax.vmap(lambda k: nav.sample_target(k, corridor))(keys))
    assert np.all(np.abs(np.abs(t[:, 0]) - 14) <= 2.5) and np.all(np.abs(t[:, 1]) <= 1.5)
    assert 0.4 < np.mean(t[:, 0] > 0) < 0.6 and np.std(t[:, 1]) > 0.8
    m = np.asarray(jax.vmap(lambda k: nav.sample_target(k, maze))(keys))
    assert np.all(np.abs(np.abs(m[:, 0]) - 12) <= 2.5) and np.all(np.abs(np.abs(m[:, 1]) - 12) <= 2.5)
    quadrants = {(bool(a), bool(b)) for a, b in zip(m[:, 0] > 0, m[:, 1] > 0)}
    assert len(quadrants) == 4


@pytest.fixture(scope="module")
def batched():
    env = jaxnav.make("corridor", episode_length=5)
    benv = wrap_for_training(env, num_envs=1024)
    return benv, jax.jit(benv.reset), jax.jit(benv.step)


def test_batched_1024_truncation_and_fresh_targets(batched):
    benv, reset, step = batched
    s = reset(jax.random.PRNGKey(0))
    assert s.obs.shape == (1024, 28)
    targets = [np.asarray(s.info["target"])]
    assert len(np.unique(targets[0][:, 0])) > 1000  # each env its own target
    stop = jnp.tile(STOP, (1024, 1))
    for t in range(5):
        prev = s
        s = step(s, stop)
    # the 5th step hits the time limit: a truncation, not a termination, and every env resets fresh
    assert np.all(np.asarray(s.info["truncated"]) == 1.0) and np.all(np.asarray(s.info["terminated"]) == 0.0)
    assert np.all(np.asarray(s.done) == 1.0)
    new_targets = np.asarray(s.info["target"])
    assert np.all(np.abs(new_targets - targets[0]).sum(-1) > 0)
    np.testing.assert_array_equal(np.asarray(s.info["steps"]), 0)
    # next_obs is the s' of the last step (target of the old episode), obs is the new episode's start
    np.testing.assert_allclose(s.info["next_obs"][:, 24], prev.obs[:, 24], atol=1e-5)  # stood still
    np.testing.assert_allclose(s.obs[:, 24], np.hypot(new_targets[:, 0], new_targets[:, 1]), rtol=1e-5)
    s = step(s, stop)
    assert np.all(np.asarray(s.done) == 0.0)


def test_a_mass_reset_starts_each_env_from_its_own_key(batched):
    """Every env hits the time limit at once (more than the gathered reset's budget of 1/16 of the
    batch, reset group by group): each starts the episode `env.reset` draws from the key its step left."""
    benv, reset, step = batched
    env = benv.unwrapped
    s = reset(jax.random.PRNGKey(7))
    stop = jnp.tile(STOP, (1024, 1))
    for _ in range(4):
        s = step(s, stop)
    keys = jax.vmap(lambda k: jax.random.split(k)[1])(s.info["rng"])  # the step's own next key (nav._draws)
    s = step(s, stop)
    assert np.all(np.asarray(s.done) == 1.0)
    fresh = jax.jit(jax.vmap(env.reset))(keys)
    np.testing.assert_array_equal(np.asarray(s.info["target"]), np.asarray(fresh.info["target"]))
    np.testing.assert_array_equal(np.asarray(s.obs), np.asarray(fresh.obs))
    np.testing.assert_array_equal(np.asarray(s.info["rng"]), np.asarray(fresh.info["rng"]))


def test_determinism(batched):
    _, reset, step = batched
    def run(seed):
        s = reset(jax.random.PRNGKey(seed))
        a = jnp.tile(jnp.array([0.3, 0.5]), (1024, 1))
        for _ in range(7):
            s = step(s, a)
        return np.asarray(s.obs), np.asarray(s.reward)
    o1, r1 = run(1)
    o2, r2 = run(1)
    o3, _ = run(2)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    assert not np.array_equal(o1, o3)


def test_bad_input_is_rejected_clearly(corridor):
    with pytest.raises(ValueError, match="unknown env 'hallway'.*corridor"):
        jaxnav.make("hallway")
    with pytest.raises(ValueError, match="unknown override.*speed.*valid overrides"):
        jaxnav.make("corridor", speed=3)
    with pytest.raises(ValueError, match="mode='fast'.*kinematic"):
        jaxnav.make("corridor", mode="fast")
    with pytest.raises(ValueError, match="lidar"):
        jaxnav.make("corridor", lidar="velodyne")
    with pytest.raises(ValueError, match="episode_length"):
        jaxnav.make("corridor", episode_length=0)
    env, reset, _ = corridor
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(reset(jax.random.PRNGKey(0)), jnp.zeros(3))
    with pytest.raises(ValueError, match="num_envs"):
        wrap_for_training(env, num_envs=0)
    assert {"corridor", "maze"} <= set(jaxnav.list_envs())   # other tasks register too (robotis, biped, ...)


def test_custom_lidar_and_maze():
    env = jaxnav.make("maze", lidar=lidar.LidarConfig(num_beams=8, noise_sigma=0.0))
    s = env.reset(jax.random.PRNGKey(0))
    assert env.observation_size == 12 and s.obs.shape == (12,)
    assert abs(abs(float(s.info["target"][0])) - 12) <= 2.5


@pytest.fixture(scope="module")
def dynamic_envs():
    envs = {p: jaxnav.make("corridor", mode="dynamic", physics=p) for p in ("mjx", "native")}
    return {p: (e, jax.jit(e.reset), jax.jit(e.step)) for p, e in envs.items()}


@pytest.mark.parametrize("physics", ["mjx", "native"])
def test_dynamic_mode_tracks_commanded_velocity(physics, dynamic_envs):
    """Wheel-floor contact physics: after 1-2 s the base moves at the commanded (v, w) within 5 % / 8 %."""
    env, reset, step = dynamic_envs[physics]
    s = reset(jax.random.PRNGKey(0))
    for _ in range(20):
        s = step(s, FORWARD)
    qvel = np.asarray(s.pipeline_state.qvel)
    assert np.hypot(qvel[0], qvel[1]) == pytest.approx(0.26, rel=0.05)
    turn = jnp.array([1.0, 2 * 0.2 / 0.26 - 1])   # 0.2 m/s, 1 rad/s
    for _ in range(20):
        s = step(s, turn)
    qvel = np.asarray(s.pipeline_state.qvel)
    assert np.hypot(qvel[0], qvel[1]) == pytest.approx(0.2, rel=0.08)
    assert qvel[5] == pytest.approx(1.0, rel=0.08)
    x, y, yaw = (float(v) for v in env.base_pose(s.pipeline_state))
    assert abs(float(s.pipeline_state.qpos[2])) < 0.01   # stays on the floor
    np.testing.assert_allclose(s.obs[24], np.hypot(*(np.asarray(s.info["target"]) - [x, y])), rtol=1e-4)


def test_per_step_draws_are_standard_normal_and_uniform():
    keys = jax.random.split(jax.random.PRNGKey(7), 5000)
    _, noise, uniform = jax.vmap(lambda k: nav._draws(k, 24))(keys)
    noise, uniform = np.asarray(noise), np.asarray(uniform)
    assert abs(noise.mean()) < 0.01 and abs(noise.std() - 1) < 0.01
    assert abs(np.mean(np.abs(noise) > 1.96) - 0.05) < 0.005          # Gaussian tails
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 0.05       # beams independent
    assert uniform.min() > 0 and uniform.max() < 1 and abs(uniform.mean() - 0.5) < 0.01


def test_forward_matches_cpu_mujoco(corridor):
    env, reset, step = corridor
    s = step(set_pose(reset(jax.random.PRNGKey(0)), 1.0, -0.5, 0.3), FORWARD)
    assert int(s.info["step_count"]) == 1
    data = jax.jit(env.forward)(s.pipeline_state)
    import mujoco
    d = mujoco.MjData(env.mj_model)
    d.qpos[:] = np.asarray(s.pipeline_state.qpos)
    mujoco.mj_kinematics(env.mj_model, d)
    sid = env.mj_model.site("base_scan").id
    np.testing.assert_allclose(np.asarray(data.site_xpos[sid]), d.site_xpos[sid], atol=1e-5)


def test_mjx_physics_matches_cpu_mujoco(dynamic_envs):
    """MJX's dynamic step against MuJoCo's C mj_step (the native backend) on the same model and commands."""
    states = {p: reset(jax.random.PRNGKey(0)) for p, (_, reset, _) in dynamic_envs.items()}
    steps = {p: step for p, (_, _, step) in dynamic_envs.items()}
    actions = [jnp.array([0.0, 1.0])] * 5 + [jnp.array([0.8, 0.2])] * 5
    for a in actions:
        states = {p: steps[p](states[p], a) for p in states}
        np.testing.assert_allclose(states["mjx"].pipeline_state.qpos, states["native"].pipeline_state.qpos, atol=1e-4)
    np.testing.assert_allclose(states["mjx"].obs, states["native"].obs, atol=1e-3)


def test_auto_reset_of_a_few_envs_in_a_large_batch(batched):
    """Few envs finish: the gathered reset path resets exactly those, with fresh targets."""
    benv, reset, step = batched
    s = reset(jax.random.PRNGKey(5))
    crashed = np.array([3, 500, 1023])
    qpos = np.asarray(s.pipeline_state.qpos).copy()
    qpos[crashed] = [-1.45, -0.6, math.pi]       # facing unit_box_0 from 0.2 m: a lidar crash
    s = s.replace(pipeline_state=s.pipeline_state.replace(qpos=jnp.asarray(qpos)))
    before = np.asarray(s.info["target"])
    s1 = step(s, jnp.tile(STOP, (1024, 1)))
    done = np.asarray(s1.done) > 0
    assert set(np.flatnonzero(done)) == set(crashed)
    np.testing.assert_allclose(np.asarray(s1.pipeline_state.qpos)[crashed], np.tile([0, 0, math.pi], (3, 1)), atol=1e-6)
    after = np.asarray(s1.info["target"])
    assert np.all(np.abs(after[crashed] - before[crashed]).sum(-1) > 0)
    keep = np.setdiff1d(np.arange(1024), crashed)
    np.testing.assert_array_equal(after[keep], before[keep])
    np.testing.assert_array_equal(np.asarray(s1.info["step_count"])[crashed], 0)
    assert np.all(np.asarray(s1.info["step_count"])[keep] == 1)
    np.testing.assert_allclose(np.asarray(s1.info["next_obs"])[crashed, :24].min(-1) * 3.5, 0.2, atol=0.05)


def test_random_training_starts_are_free_poses_and_keep_the_study_stream(corridor):
    """random_start_fraction: that share of resets starts at a free pose of the table (footprint clear,
    every beam beyond near_range, the scan equal to a fresh cast there); targets, noise and the rest
    of the stream are those of the study's env, and the study's start otherwise."""
    env0, reset0, _ = corridor
    env = jaxnav.make("corridor", random_start_fraction=0.5)
    keys = jax.random.split(jax.random.PRNGKey(3), 400)
    s = jax.jit(jax.vmap(env.reset))(keys)
    s0 = jax.jit(jax.vmap(env0.reset))(keys)
    np.testing.assert_array_equal(np.asarray(s.info["target"]), np.asarray(s0.info["target"]))
    q = np.asarray(s.pipeline_state.qpos)
    at_start = np.all(q == np.asarray(env.start_pose, np.float32), axis=1)
    assert 0.4 < at_start.mean() < 0.6, at_start.mean()
    np.testing.assert_allclose(np.asarray(s.obs)[at_start], np.asarray(s0.obs)[at_start], atol=1e-5)
    moved = ~at_start
    rule = env.target_rule
    assert q[moved, 0].min() >= -14 - rule.size[0] / 2 and q[moved, 0].max() <= 14 + rule.size[0] / 2
    assert np.abs(q[moved, 1]).max() <= rule.size[1] / 2 and len(np.unique(q[moved, 0])) > 100
    # the stored scan is the cast at that pose (noise off: the same finalised ranges)
    quiet = jaxnav.make("corridor", random_start_fraction=1.0, lidar=lidar.LidarConfig(noise_sigma=0.0))
    sq = jax.jit(jax.vmap(quiet.reset))(keys[:32])
    ranges = np.asarray(sq.info["ranges"])
    cast = jax.jit(jax.vmap(lambda st: quiet.step(st, STOP)))(sq)  # STOP: the pose barely changes
    assert ranges.min() > quiet.config.near_range
    np.testing.assert_allclose(ranges, np.asarray(cast.info["ranges"]), atol=1e-5)
    for k in range(32):
        x, y, yaw = np.asarray(sq.pipeline_state.qpos[k])
        assert not bool(nav.footprint.overlaps(x, y, yaw, quiet.robot.footprint_center, quiet.robot.footprint_half,
                                               quiet._rects, quiet._circles))
    # "world": the box grows to every obstacle's extent (the corridor's side branch reaches y = 17)
    world_poses, _ = jaxnav.make("corridor", random_start_fraction=0.5, random_start_region="world").random_starts
    assert world_poses[:, 1].max() > 10 and world_poses[:, 1].max() < 17.6
    for bad, match in ((dict(random_start_fraction=1.5), "random_start_fraction"),
                       (dict(random_start_fraction=0.5, random_start_region="moon"), "random_start_region"),
                       (dict(random_start_fraction=0.5, semantics="trial"), "episodic"),
                       (dict(random_start_fraction=0.5, random_start_clearance=-1.0), "clearance")):
        with pytest.raises(ValueError, match=match):
            jaxnav.make("corridor", **bad)
