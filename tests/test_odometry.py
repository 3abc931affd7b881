"""The Odometry wrapper: the clock and the pose after the task's own observation, restarted at a reset."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.envs.wrappers import Odometry, wrap_for_training


@pytest.fixture(scope="module")
def env():
    return jaxnav.make("robotis-stage3", noise_sigma=0.0)


def test_odometry_appends_the_clock_and_the_pose(env):
    odo = Odometry(env, time=True, pose=True)
    assert odo.observation_size == 28 + 5 and odo.observation_space.shape == (33,)
    np.testing.assert_allclose(odo.observation_space.low_array[28:30], [0.0, -np.inf])
    s0 = env.reset(jax.random.PRNGKey(3))
    s = odo.reset(jax.random.PRNGKey(3))
    np.testing.assert_allclose(np.asarray(s.obs[:28]), np.asarray(s0.obs))   # the study's state, unchanged
    np.testing.assert_allclose(np.asarray(s.obs[28:]), [0.0, 0.0, 0.0, 1.0, 0.0], atol=1e-6)   # t 0, at the origin, yaw 0
    for _ in range(3):
        s = odo.step(s, jnp.int32(0))           # 1.5 rad/s left at 0.15 m/s for 0.2 s each
    x, y, yaw = np.asarray(s.info["pose"])
    assert yaw == pytest.approx(3 * 1.5 * 0.2, abs=1e-5) and x > 0 and y > 0
    np.testing.assert_allclose(np.asarray(s.obs[28:]), [3 / 500, x / 2, y / 2, np.cos(yaw), np.sin(yaw)], atol=1e-6)
    assert float(s.reward) == pytest.approx(float(env.step(env.step(env.step(s0, 0), 0), 0).reward))


def test_odometry_time_restarts_at_an_auto_reset(env):
    benv = wrap_for_training(Odometry(env), num_envs=2, episode_length=2)
    step = jax.jit(benv.step)
    s = benv.reset(jax.random.PRNGKey(1))
    s = step(s, jnp.full(2, 2, jnp.int32))
    np.testing.assert_allclose(np.asarray(s.obs[:, -1]), 1 / 500)
    s = step(s, jnp.full(2, 2, jnp.int32))      # the time limit ends both episodes here
    assert np.all(np.asarray(s.done) == 1)
    np.testing.assert_allclose(np.asarray(s.obs[:, -1]), 0.0)                 # a fresh clock
    np.testing.assert_allclose(np.asarray(s.info["next_obs"][:, -1]), 2 / 500)   # s' before the reset


def test_odometry_refuses_bad_arguments(env):
    with pytest.raises(ValueError, match="adds nothing"):
        Odometry(env, time=False, pose=False)
    with pytest.raises(ValueError, match="pose_scale"):
        Odometry(env, pose=True, pose_scale=0.0)
    with pytest.raises(ValueError, match="info\\['pose'\\]"):
        Odometry(jaxnav.make("corridor"), time=False, pose=True).reset(jax.random.PRNGKey(0))
