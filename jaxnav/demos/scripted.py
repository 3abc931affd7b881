"""Demonstrations from a scripted controller, recorded in-process as `Transition`s.

Any jittable `policy(obs [N, D]) -> actions [N, A]` (in the env's action space) runs in
`num_envs` auto-resetting copies of the env, the same wrapping the trainer uses, so the
transitions carry what the agent's own would: s' before the reset, and the terminal and
time-limit flags kept apart. They go to `jaxnav.trainer.train(..., demos=...)`.

    demos = scripted.record(env, policy, num_envs=16, steps=2000, key=jax.random.PRNGKey(7))
"""
from __future__ import annotations

from typing import Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.envs import base as env_base
from jaxnav.envs import keys
from jaxnav.replay.base import Transition


def record(env, policy: Callable, num_envs: int, steps: int, key, episode_length: Optional[int] = None,
           noise_std=0.0) -> Transition:
    """`steps` vector steps of `policy` in `num_envs` envs: a NumPy `Transition` batch of
    num_envs x steps transitions (step-major). `noise_std` (a scalar or one value per action
    dimension): Gaussian noise added to the controller's action, clipped to the action space,
    so the recording also covers states the controller itself would not reach; the stored
    action is the one taken."""
    from jaxnav.envs.wrappers import wrap_for_training

    if num_envs < 1 or steps < 1:
        raise ValueError(f"num_envs and steps must be >= 1, got {num_envs} and {steps}")
    space = env_base.action_space(env)
    length = episode_length or env_base.episode_length(env)
    if length is None:
        raise ValueError(f"{type(env).__name__} states no episode_length: pass episode_length")
    benv = wrap_for_training(env, num_envs=num_envs, episode_length=int(length))
    low, high = jnp.asarray(space.low_array, jnp.float32), jnp.asarray(space.high_array, jnp.float32)
    std = jnp.broadcast_to(jnp.asarray(noise_std, jnp.float32), space.shape)

    def body(state, k):
        action = policy(state.obs)
        if action.shape != (num_envs,) + space.shape:
            raise ValueError(f"policy gave actions of shape {action.shape}, the env needs "
                             f"{(num_envs,) + space.shape}")
        action = jnp.clip(action + std * jax.random.normal(k, action.shape), low, high)
        ns = benv.step(state, action)
        info = ns.info
        return ns, Transition(obs=state.obs, action=action, reward=ns.reward, next_obs=info[keys.NEXT_OBS],
                              terminated=info[keys.TERMINATED], truncated=info[keys.TRUNCATED])

    @jax.jit
    def run(key):
        k_reset, k_noise = jax.random.split(key)
        _, out = jax.lax.scan(body, benv.reset(k_reset), jax.random.split(k_noise, steps))
        return out

    out = jax.device_get(run(key))
    return Transition(*(np.asarray(x).reshape((steps * num_envs,) + np.shape(x)[2:]) for x in out))
