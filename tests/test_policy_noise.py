"""RobotNoise: dropped beams, one step of latency, wheel-speed noise (training options for deployment)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.envs.wrappers import RobotNoise


@pytest.fixture(scope="module")
def env():
    return jaxnav.make("corridor", **{"lidar.noise_sigma": 0.0})


def rollout(env, actions, key=0):
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    s = reset(jax.random.PRNGKey(key))
    out = [s]
    for a in actions:
        s = step(s, jnp.asarray(a, jnp.float32))
        out.append(s)
    return out


ACTIONS = [(0.5, 1.0), (-0.3, 0.2), (1.0, -0.5), (0.0, 1.0)] * 3


def test_off_is_the_plain_env(env):
    plain, wrapped = rollout(env, ACTIONS), rollout(RobotNoise(env), ACTIONS)
    for a, b in zip(plain, wrapped):
        assert np.array_equal(np.asarray(a.obs), np.asarray(b.obs))


def test_latency_applies_the_previous_command(env):
    stop = (0.0, -1.0)
    plain = rollout(env, [stop] + ACTIONS[:-1])
    late = rollout(RobotNoise(env, latency_steps=1), ACTIONS)
    for a, b, chosen in zip(plain[1:], late[1:], ACTIONS):
        assert np.allclose(np.asarray(a.pipeline_state.qpos), np.asarray(b.pipeline_state.qpos), atol=1e-6)
        assert np.allclose(np.asarray(a.obs[:26]), np.asarray(b.obs[:26]), atol=1e-6)
        # the command terms: what the agent chose, as the ROS node's observation holds
        assert np.allclose(np.asarray(b.obs[26:]), [0.13 * (chosen[1] + 1), chosen[0]], atol=1e-6)


def test_dropped_beams_read_range_max(env):
    plain, noisy = rollout(env, ACTIONS * 5), rollout(RobotNoise(env, drop_prob=0.3), ACTIONS * 5)
    p = np.stack([np.asarray(s.obs[:24]) for s in plain])
    q = np.stack([np.asarray(s.obs[:24]) for s in noisy])
    changed = p != q
    assert np.all(q[changed] == 1.0)
    assert 0.2 < changed[p < 1].mean() < 0.4
    assert np.array_equal(np.asarray(plain[-1].pipeline_state.qpos), np.asarray(noisy[-1].pipeline_state.qpos))


def test_wheel_noise_moves_the_robot_otherwise(env):
    plain, noisy = rollout(env, ACTIONS), rollout(RobotNoise(env, wheel_noise=0.1), ACTIONS)
    d = np.linalg.norm(np.asarray(plain[-1].pipeline_state.qpos[:2]) - np.asarray(noisy[-1].pipeline_state.qpos[:2]))
    assert 1e-4 < d < 0.05
    with pytest.raises(ValueError, match="latency_steps"):
        RobotNoise(env, latency_steps=2)
    with pytest.raises(ValueError, match="needs a NavEnv"):
        RobotNoise(jaxnav.make("robotis-stage1"))
