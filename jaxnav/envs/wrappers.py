"""Batching, time limits and auto-reset with fresh draws.

brax's stock `AutoResetWrapper` swaps a finished env back to the state it had after the
very first reset, so every episode of that env would chase the same target. Here a
finished env is reset with a new key: new target, new sensor noise.

For our trainer::

    benv = wrap_for_training(env, num_envs=4096, episode_length=500)
    state = benv.reset(jax.random.PRNGKey(0))        # one key -> a batch of 4096 envs
    state = benv.step(state, actions)                # (4096, 2)
    # state.obs: what to act on next (already reset where an episode ended)
    # state.info['next_obs']: s' reached by this step, before any reset (store it in replay)
    # state.info['terminated'], state.info['truncated']: why it ended (bootstrap through truncation)

For brax's own trainers pass `wrap_env_fn=brax_wrap` (same signature as
`brax.envs.wrappers.training.wrap`).
"""
from __future__ import annotations

from typing import Callable, Optional

import jax
import jax.numpy as jnp
from brax.envs.base import Env, Wrapper
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

# info entries that describe the transition just taken, or belong to a wrapper: an
# auto-reset keeps them instead of taking the fresh episode's values
_TRANSITION_KEYS = ("terminated", "truncated", "truncation", "episode_done", "episode_metrics",
                    "next_obs")


class TimeLimit(Wrapper):
    """Ends an episode after `episode_length` steps as a truncation (not a termination)."""

    def __init__(self, env: Env, episode_length: int):
        super().__init__(env)
        if int(episode_length) < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        self.episode_length = int(episode_length)

    def reset(self, rng):
        state = self.env.reset(rng)
        state.info["steps"] = jnp.zeros(jnp.shape(state.done), jnp.int32)
        state.info["truncation"] = state.info["truncated"]
        return state

    def step(self, state, action):
        steps = state.info["steps"] + 1
        state = self.env.step(state, action)
        state.info["steps"] = steps
        out_of_time = steps >= self.episode_length
        truncated = jnp.where(out_of_time, 1.0 - state.info["terminated"], 0.0)
        state.info["truncated"] = truncated
        state.info["truncation"] = truncated   # brax's name for the same flag
        return state.replace(done=jnp.maximum(state.done, out_of_time.astype(state.done.dtype)))


def _select(done, fresh, current):
    def where(a, b):
        d = jnp.reshape(done, done.shape + (1,) * (a.ndim - done.ndim)) > 0
        return jnp.where(d, a, b)
    return jax.tree.map(where, fresh, current)


class FreshAutoReset(Wrapper):
    """Resets each finished env of a batch with its own new key (a drop-in for brax's AutoResetWrapper).

    In a batch only a few envs finish at any step, so the reset is computed for at most
    1/16 of the batch, gathered by index, and scattered back; a step where more envs
    finish at once (e.g. all hit the time limit together) takes the full-batch path.
    """

    reset_budget_fraction = 16

    def reset(self, rng):
        state = self.env.reset(rng)
        state.info["next_obs"] = state.obs
        return state

    def step(self, state, action):
        nstate = self.env.step(state, action)
        done = nstate.done > 0
        budget = done.shape[0] // self.reset_budget_fraction if done.ndim == 1 else 0
        if budget < 1:
            return self._reset_where(nstate, done)
        return jax.lax.cond(jnp.sum(done) > budget, lambda s: self._reset_where(s, done),
                            lambda s: self._reset_some(s, done, budget), nstate)

    # The reset is drawn from the env's own next key. Where the env goes on instead,
    # that key's draws for the reset are thrown away and its state keeps the key, so
    # no random number is ever used twice; this saves a second key stream per env.

    def _merge(self, nstate, fresh, put):
        fields = getattr(self.unwrapped, "reset_fields", lambda: None)()
        if fields is None:
            pipeline_state = put(fresh.pipeline_state, nstate.pipeline_state)
        else:  # only what a step changes needs replacing; the rest is identical in both
            pipeline_state = nstate.pipeline_state.replace(**{
                f: put(getattr(fresh.pipeline_state, f), getattr(nstate.pipeline_state, f)) for f in fields})
        info = dict(nstate.info)
        for key, value in fresh.info.items():
            if key not in _TRANSITION_KEYS and key in info:
                info[key] = put(value, info[key])
        info["next_obs"] = nstate.obs
        return nstate.replace(pipeline_state=pipeline_state, obs=put(fresh.obs, nstate.obs), info=info)

    def _reset_where(self, nstate, done):
        fresh = self.env.reset(nstate.info["rng"])
        return self._merge(nstate, fresh, lambda new, cur: _select(done, new, cur))

    def _reset_some(self, nstate, done, budget):
        n = done.shape[0]
        idx = jnp.nonzero(done, size=budget, fill_value=n)[0]   # n: out of range, dropped below
        fresh = self.env.reset(jnp.take(nstate.info["rng"], idx, axis=0, mode="clip"))
        scatter = lambda new, cur: jax.tree.map(lambda a, b: b.at[idx].set(a.astype(b.dtype), mode="drop"), new, cur)
        return self._merge(nstate, fresh, scatter)


class SplitReset(Wrapper):
    """`reset(rng)` with one key for a batch of `num_envs` (what the trainer calls)."""

    def __init__(self, env: Env, num_envs: int):
        super().__init__(env)
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)

    def reset(self, rng):
        return self.env.reset(jax.random.split(rng, self.num_envs))


def wrap_for_training(env: Env, num_envs: int, episode_length: int | None = None) -> Wrapper:
    """vmap over `num_envs`, time limit (default: the env's episode_length), fresh auto-reset."""
    if episode_length is None:
        episode_length = getattr(getattr(env, "config", None), "episode_length", 1000)
    return SplitReset(FreshAutoReset(TimeLimit(VmapWrapper(env), episode_length)), num_envs)


def brax_wrap(env: Env, episode_length: int = 1000, action_repeat: int = 1,
              randomization_fn: Optional[Callable] = None) -> Wrapper:
    """`brax.envs.wrappers.training.wrap` with fresh auto-resets: pass as `wrap_env_fn=` to brax trainers."""
    if randomization_fn is not None:
        raise ValueError("jaxnav envs have no brax System to randomise; pass randomization_fn=None")
    return FreshAutoReset(EpisodeWrapper(VmapWrapper(env), episode_length, action_repeat))
