"""Device replay buffer: a fixed-size ring of pytrees, jittable end to end.

Each env step of a batch of N environments inserts N transitions at once;
sampling is uniform over what has been written. `terminated` and `truncated`
are stored apart because only termination stops bootstrapping.
"""
from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.replay.base import Replay, Sampled, Transition, has_at_least, no_priorities, state_size

PyTree = Any


class ReplayState(NamedTuple):
    data: PyTree  # every leaf has leading dim `capacity`
    pos: jax.Array  # int32: next write index
    size: jax.Array  # int32: number of valid entries (<= capacity)


def capacity_of(state: ReplayState) -> int:
    return jax.tree.leaves(state.data)[0].shape[0]


def init(example: PyTree, capacity: int) -> ReplayState:
    """`example` is ONE item (no batch dim); only shapes and dtypes are used."""
    if capacity <= 0:
        raise ValueError(f"replay capacity must be > 0, got {capacity}")
    data = jax.tree.map(lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example)
    return ReplayState(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def add_batch(state: ReplayState, batch: PyTree) -> ReplayState:
    """Insert a batch (leading dim n <= capacity), overwriting the oldest entries."""
    cap = capacity_of(state)
    n = jax.tree.leaves(batch)[0].shape[0]
    if n > cap:
        raise ValueError(f"cannot insert {n} transitions into a buffer of capacity {cap}")
    idx = (state.pos + jnp.arange(n, dtype=jnp.int32)) % cap
    data = jax.tree.map(lambda d, b: d.at[idx].set(b.astype(d.dtype)), state.data, batch)
    return ReplayState(data, (state.pos + n) % cap, jnp.minimum(state.size + n, cap))


def sample_index(state: ReplayState, key, batch_size: int) -> jax.Array:
    """Uniform with replacement over the filled part. Caller ensures size > 0."""
    return jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))


def sample(state: ReplayState, key, batch_size: int) -> PyTree:
    idx = sample_index(state, key, batch_size)
    return jax.tree.map(lambda d: d[idx], state.data)


def _bundle_sample(batch_size: int, state: ReplayState, key, step=0):
    idx = sample_index(state, key, batch_size)
    return (jax.tree.map(lambda d: d[idx], state.data),
            Sampled(idx, jnp.zeros((batch_size,), jnp.float32), jnp.ones((batch_size,), jnp.float32)))


def nstep_capacity(capacity: int, stride: int) -> int:
    """The largest multiple of `stride` (transitions per vector step) not above `capacity`: n-step
    returns find an env's next transition `stride` slots on, so whole vector steps must fit."""
    cap = (int(capacity) // int(stride)) * int(stride)
    if cap <= 0:
        raise ValueError(f"replay capacity {capacity} is smaller than one vector step of {stride} transitions")
    return cap


def nstep_gather(state: ReplayState, idx, n: int, stride: int, gamma: float):
    """n-step transitions starting at slots `idx`: (Transition, discount [B]).

    The buffer holds whole vector steps of `stride` envs, so the same env's next transition is
    `stride` slots on. The return sums gamma^i r_i over up to `n` steps, stopping after a step that
    ended the episode (terminated: no bootstrap; truncated: bootstrap from its true s', the time limit
    is not terminal) and at the newest transition written; `next_obs` / `terminated` / `truncated` are
    those of the last step used and `discount` is gamma^k for k steps used.
    """
    cap = capacity_of(state)
    d = state.data
    first = jax.tree.map(lambda x: x[idx], d)
    ret = first.reward.astype(jnp.float32)
    next_obs, term, trunc = first.next_obs, first.terminated, first.truncated
    disc = jnp.full(ret.shape, gamma, jnp.float32)
    going = (1.0 - first.terminated) * (1.0 - first.truncated)
    newer = (state.pos - 1 - idx) % cap  # transitions written after slot idx
    for k in range(1, n):
        j = (idx + k * stride) % cap
        use = going * (newer >= k * stride).astype(jnp.float32)
        r, nt, tm, tr = d.reward[j], d.next_obs[j], d.terminated[j], d.truncated[j]
        ret = ret + use * disc * r
        on = use > 0
        next_obs = jnp.where(on.reshape(on.shape + (1,) * (nt.ndim - 1)), nt, next_obs)
        term, trunc = jnp.where(on, tm, term), jnp.where(on, tr, trunc)
        disc = jnp.where(on, disc * gamma, disc)
        going = use * (1.0 - tm) * (1.0 - tr)
    return first._replace(reward=ret, next_obs=next_obs, terminated=term, truncated=trunc), disc


def _bundle_sample_nstep(batch_size: int, n: int, stride: int, gamma: float, state: ReplayState, key, step=0):
    idx = sample_index(state, key, batch_size)
    batch, disc = nstep_gather(state, idx, n, stride, gamma)
    return batch, Sampled(idx, jnp.zeros((batch_size,), jnp.float32), jnp.ones((batch_size,), jnp.float32), disc)


def make(capacity: int, batch_size: int, n_step: int = 1, stride: int = 1, gamma: float = 0.99) -> Replay:
    """The uniform ring as a `Replay` bundle; with `n_step` > 1 it samples n-step returns
    (`nstep_gather`, `stride` envs per vector step; the capacity is rounded down to whole vector steps)."""
    if capacity <= 0:
        raise ValueError(f"replay capacity must be > 0, got {capacity}")
    if n_step > 1:
        cap = nstep_capacity(capacity, stride)
        return Replay(name="uniform", batch_size=int(batch_size), init=functools.partial(_init_example, cap),
                      add=add_batch, sample=functools.partial(_bundle_sample_nstep, int(batch_size), int(n_step),
                                                              int(stride), float(gamma)),
                      can_sample=has_at_least, update_priorities=no_priorities, size=state_size)
    return Replay(name="uniform", batch_size=int(batch_size), init=functools.partial(_init_example, capacity),
                  add=add_batch, sample=functools.partial(_bundle_sample, int(batch_size)),
                  can_sample=has_at_least, update_priorities=no_priorities, size=state_size)


def _init_example(capacity: int, example: Transition) -> ReplayState:
    return init(example, capacity)
