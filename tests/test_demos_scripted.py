"""jaxnav.demos.scripted: a scripted controller's transitions, recorded the way the trainer records its own."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.demos import scripted

STEPS, ENVS, LENGTH = 60, 4, 25


@pytest.fixture(scope="module")
def env():
    return jaxnav.make("corridor")


@pytest.fixture(scope="module")
def straight(env):
    """Full speed ahead with a slight turn: envs crash into walls or run out of time."""
    def policy(obs):
        return jnp.tile(jnp.asarray([0.2, 1.0], jnp.float32), (obs.shape[0], 1))
    return scripted.record(env, policy, num_envs=ENVS, steps=STEPS, key=jax.random.PRNGKey(3), episode_length=LENGTH)


def test_shapes_and_flags(env, straight):
    tr = straight
    assert tr.count == STEPS * ENVS
    assert tr.obs.shape == (STEPS * ENVS, env.observation_space.shape[0]) == tr.next_obs.shape
    assert tr.action.shape == (STEPS * ENVS, 2) and tr.action.dtype == np.float32
    np.testing.assert_array_equal(tr.action, np.tile([0.2, 1.0], (STEPS * ENVS, 1)).astype(np.float32))
    term, trunc = tr.terminated.reshape(STEPS, ENVS), tr.truncated.reshape(STEPS, ENVS)
    assert set(np.unique(term)) <= {0.0, 1.0} and set(np.unique(trunc)) <= {0.0, 1.0}
    assert not np.any((term > 0) & (trunc > 0))
    assert np.sum(term) + np.sum(trunc) > 0   # episodes end within 60 steps of 25-step episodes


def test_next_obs_is_the_next_obs_until_an_episode_ends(straight):
    """s' of step t is s of step t + 1 inside an episode; after an end the next s is a fresh start."""
    obs, nxt = straight.obs.reshape(STEPS, ENVS, -1), straight.next_obs.reshape(STEPS, ENVS, -1)
    ended = (straight.terminated + straight.truncated).reshape(STEPS, ENVS) > 0
    inside = ~ended[:-1]
    np.testing.assert_array_equal(nxt[:-1][inside], obs[1:][inside])
    assert np.any(ended[:-1])
    # at an end s' is what the step reached, not the reset's observation
    assert not np.allclose(nxt[:-1][ended[:-1]], obs[1:][ended[:-1]])


def test_time_limit_truncates(straight):
    """An env that lives 25 steps is truncated at its 25th (bootstrap through it), never terminated there."""
    term, trunc = straight.terminated.reshape(STEPS, ENVS), straight.truncated.reshape(STEPS, ENVS)
    for i in range(ENVS):
        ends = np.flatnonzero(term[:, i] + trunc[:, i])
        starts = np.concatenate([[0], ends[:-1] + 1])
        for s, e in zip(starts, ends):
            assert e - s + 1 <= LENGTH
            if trunc[e, i]:
                assert e - s + 1 == LENGTH


def test_noise_is_clipped_and_seeded(env):
    def still(obs):
        return jnp.zeros((obs.shape[0], 2), jnp.float32)
    a = scripted.record(env, still, num_envs=2, steps=30, key=jax.random.PRNGKey(0), noise_std=(0.0, 5.0))
    b = scripted.record(env, still, num_envs=2, steps=30, key=jax.random.PRNGKey(0), noise_std=(0.0, 5.0))
    np.testing.assert_array_equal(a.action, b.action)
    assert np.all(a.action[:, 0] == 0.0)           # no noise on the first dimension
    assert np.all(np.abs(a.action[:, 1]) <= 1.0) and np.any(np.abs(a.action[:, 1]) == 1.0)   # clipped
    assert len(np.unique(a.action[:, 1])) > 5
    c = scripted.record(env, still, num_envs=2, steps=30, key=jax.random.PRNGKey(1), noise_std=(0.0, 5.0))
    assert not np.array_equal(a.action, c.action)


def test_bad_inputs(env):
    with pytest.raises(ValueError, match="shape"):
        scripted.record(env, lambda obs: jnp.zeros((obs.shape[0], 3)), num_envs=2, steps=2, key=jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match=">= 1"):
        scripted.record(env, lambda obs: jnp.zeros((obs.shape[0], 2)), num_envs=0, steps=2, key=jax.random.PRNGKey(0))
