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


def make(capacity: int, batch_size: int) -> Replay:
    """The uniform ring as a `Replay` bundle."""
    if capacity <= 0:
        raise ValueError(f"replay capacity must be > 0, got {capacity}")
    return Replay(name="uniform", batch_size=int(batch_size), init=functools.partial(_init_example, capacity),
                  add=add_batch, sample=functools.partial(_bundle_sample, int(batch_size)),
                  can_sample=has_at_least, update_priorities=no_priorities, size=state_size)


def _init_example(capacity: int, example: Transition) -> ReplayState:
    return init(example, capacity)
