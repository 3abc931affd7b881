"""Mixed replay (Nair et al. 2018, RLPD): demonstrations in their own buffer beside the agent's ring.

The demonstrations are written once and never overwritten; every batch takes exactly
``round(f * batch_size)`` samples from them and the rest from the agent's ring buffer
(`jaxnav.replay.uniform`), uniform within each. ``f`` is the config's ``demo_fraction``,
optionally annealed linearly to ``demo_fraction_end`` over ``anneal_updates`` gradient
updates (`demo_fraction`); while the agent's buffer is empty the whole batch comes from
the demonstrations. `cfg` is a `jaxnav.replay.demos.DemoConfig`.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.replay import uniform
from jaxnav.replay.base import Replay, Sampled, Transition, has_at_least, prepare_demos, no_priorities, state_size
from jaxnav.replay.uniform import ReplayState


class MixedState(NamedTuple):
    agent: ReplayState  # the agent's ring buffer
    demo: ReplayState  # the demonstrations, full, never written again
    size: jax.Array  # int32: valid transitions, demonstrations included


def init(example: Transition, agent_capacity: int, demos: Transition) -> MixedState:
    """`demos`: checked against the example and cast to its dtypes (`prepare_demos`)."""
    n = int(jnp.shape(demos.reward)[0])
    dbuf = uniform.add_batch(uniform.init(example, n), demos)
    abuf = uniform.init(example, agent_capacity)
    return MixedState(abuf, dbuf, jnp.asarray(n, jnp.int32))


def add_batch(state: MixedState, batch: Transition) -> MixedState:
    agent = uniform.add_batch(state.agent, batch)
    return state._replace(agent=agent, size=agent.size + state.demo.size)


def demo_fraction(cfg, step) -> jax.Array:
    """The demo share after `step` gradient updates (linear anneal)."""
    f0 = jnp.asarray(cfg.demo_fraction, jnp.float32)
    if cfg.demo_fraction_end is None or cfg.anneal_updates == 0:
        return f0
    t = jnp.clip(jnp.asarray(step, jnp.float32) / cfg.anneal_updates, 0.0, 1.0)
    return f0 + (cfg.demo_fraction_end - cfg.demo_fraction) * t


def _draw(cfg, state: MixedState, key, batch_size: int, step):
    """Which rows come from the demonstrations (the first round(f * batch_size)) and the indices
    drawn into each buffer."""
    kd, ka = jax.random.split(key)
    f = jnp.where(state.agent.size > 0, demo_fraction(cfg, step), 1.0)
    n_demo = jnp.round(f * batch_size).astype(jnp.int32)
    i_d = jax.random.randint(kd, (batch_size,), 0, jnp.maximum(state.demo.size, 1))
    i_a = jax.random.randint(ka, (batch_size,), 0, jnp.maximum(state.agent.size, 1))
    is_demo = jnp.arange(batch_size) < n_demo
    return i_d, i_a, is_demo


def sample(cfg, state: MixedState, key, batch_size: int, step=0):
    i_d, i_a, is_demo = _draw(cfg, state, key, batch_size, step)
    batch = jax.tree.map(
        lambda d, a: jnp.where(is_demo.reshape((-1,) + (1,) * (d.ndim - 1)), d[i_d], a[i_a]),
        state.demo.data, state.agent.data)
    idx = jnp.where(is_demo, i_d, i_a).astype(jnp.int32)
    return batch, Sampled(idx, is_demo.astype(jnp.float32), jnp.ones((batch_size,), jnp.float32))


def sample_nstep(cfg, state: MixedState, key, batch_size: int, step, n: int, stride: int, gamma: float):
    """`sample` with n-step returns on the agent's samples (`uniform.nstep_gather`); demonstrations
    stay 1-step (discount gamma)."""
    i_d, i_a, is_demo = _draw(cfg, state, key, batch_size, step)
    agent_batch, agent_disc = uniform.nstep_gather(state.agent, i_a, n, stride, gamma)
    batch = jax.tree.map(lambda d, a: jnp.where(is_demo.reshape((-1,) + (1,) * (a.ndim - 1)), d[i_d], a),
                         state.demo.data, agent_batch)
    disc = jnp.where(is_demo, jnp.float32(gamma), agent_disc)
    idx = jnp.where(is_demo, i_d, i_a).astype(jnp.int32)
    return batch, Sampled(idx, is_demo.astype(jnp.float32), jnp.ones((batch_size,), jnp.float32), disc)


def make(cfg, capacity: int, batch_size: int, demos: Transition, n_step: int = 1, stride: int = 1,
         gamma: float = 0.99) -> Replay:
    """Mixed replay as a `Replay` bundle (`capacity`: the agent's ring; the demonstrations come on top).
    With `n_step` > 1 the agent's samples are n-step returns (`sample_nstep`)."""
    if n_step > 1:
        capacity = uniform.nstep_capacity(capacity, stride)

        def smp(state, key, step=0):
            return sample_nstep(cfg, state, key, batch_size, step, int(n_step), int(stride), float(gamma))
    else:
        def smp(state, key, step=0):
            return sample(cfg, state, key, batch_size, step)
    return Replay(name="mixed", batch_size=int(batch_size),
                  init=lambda example: init(example, capacity, prepare_demos(example, demos)), add=add_batch,
                  sample=smp, can_sample=has_at_least, update_priorities=no_priorities, size=state_size, demos=True)


__all__ = ["MixedState", "init", "add_batch", "demo_fraction", "sample", "sample_nstep", "make"]
