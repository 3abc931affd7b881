"""brax's own trainers and wrappers accept the env unchanged."""
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training
from brax.training.agents.ppo import train as ppo
from brax.training.agents.sac import train as sac

import jaxnav
from jaxnav import compat
from jaxnav.envs import brax_wrap


@pytest.fixture(scope="module")
def env():
    return jaxnav.make("corridor", lidar=jaxnav.envs.nav.lidar.LidarConfig(num_beams=8))


def test_stock_brax_wrap_runs(env):
    wrapped = brax_training.wrap(env, episode_length=20)
    s = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    s = jax.jit(wrapped.step)(s, jnp.zeros((4, 2)))
    assert s.obs.shape == (4, 12) and "truncation" in s.info


def test_brax_wrap_resets_with_fresh_targets(env):
    wrapped = brax_wrap(env, episode_length=3)
    s = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 8))
    first = np.asarray(s.info["target"])
    step = jax.jit(wrapped.step)
    for _ in range(3):
        s = step(s, jnp.tile(jnp.array([0.0, -1.0]), (8, 1)))
    assert np.all(np.asarray(s.done) == 1) and np.all(np.asarray(s.info["truncation"]) == 1)
    s = step(s, jnp.tile(jnp.array([0.0, -1.0]), (8, 1)))
    assert np.all(np.abs(np.asarray(s.info["target"]) - first).sum(-1) > 0)   # brax's own wrap would reuse `first`


def test_brax_ppo_short_run(env):
    compat.patch_brax()
    _, params, metrics = ppo.train(
        environment=env, num_timesteps=2048, episode_length=32, num_envs=16, batch_size=16,
        num_minibatches=2, unroll_length=8, num_updates_per_batch=1, num_evals=2, wrap_env_fn=brax_wrap, seed=0)
    assert np.isfinite(float(metrics["eval/episode_reward"]))


def test_brax_sac_short_run(env):
    compat.patch_brax()
    _, params, metrics = sac.train(
        environment=env, num_timesteps=1024, episode_length=32, num_envs=8, batch_size=32,
        min_replay_size=64, max_replay_size=4096, grad_updates_per_step=1, num_evals=2, wrap_env_fn=brax_wrap,
        seed=0)
    assert np.isfinite(float(metrics["eval/episode_reward"]))
