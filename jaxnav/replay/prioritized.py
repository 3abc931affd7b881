"""Prioritized replay whose first slots may hold demonstrations (DDPGfD, Vecerik et al. 2017).

One buffer: slots [0, n_demo) hold the demonstrations (never overwritten), the others are
the agent's ring. Sampling probability P(i) ~ p_i^alpha, importance weights
w_i = (N P(i))^-beta divided by their max (over the batch, PER's Algorithm 1, or over the
buffer with ``is_normalise="buffer"``). After each update the sampled entries get priority
``td_coef * (Q - y)^2 + q_coef * Q(s, pi(s))^2 + eps``, plus ``demo_bonus`` for
demonstrations (0.2, 0.2 and 0.4 in the collision-avoidance study); new agent transitions
enter at the largest priority seen so far, demonstrations at it too (plus the bonus)
before their first update. Priorities are in the critic's own units (rewards times the
agent's ``reward_scale``). `cfg` is a `jaxnav.replay.demos.DemoConfig` (its prioritized
fields); without demonstrations this is plain prioritized replay.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple, Optional

import jax
import jax.numpy as jnp

from jaxnav.replay.base import Replay, Sampled, Transition, has_at_least, prepare_demos, state_size

PyTree = Any


class PrioritizedState(NamedTuple):
    data: PyTree  # leading dim n_demo + agent capacity; [0, n_demo) are the demonstrations
    priority: jax.Array  # [capacity] float32 raw priority p_i (0 for empty slots)
    powered: jax.Array  # [capacity] float32 p_i^alpha, kept in step with `priority` (0 for empty)
    pos: jax.Array  # int32: next agent write offset in [0, agent capacity)
    size: jax.Array  # int32: valid transitions, demonstrations included
    n_demo: jax.Array  # int32
    max_priority: jax.Array  # float32: largest priority set so far (new entries get it)
    max_powered: jax.Array  # float32: max_priority^alpha


def init(cfg, example: Transition, agent_capacity: int, demos: Optional[Transition] = None) -> PrioritizedState:
    """`demos`: None, or checked against the example and cast to its dtypes (`prepare_demos`)."""
    n = 0 if demos is None else int(jnp.shape(demos.reward)[0])
    cap = n + agent_capacity
    data = jax.tree.map(lambda e: jnp.zeros((cap, *jnp.shape(e)), jnp.asarray(e).dtype), example)
    if n:
        data = jax.tree.map(lambda d, b: d.at[:n].set(b), data, demos)
    priority = jnp.zeros((cap,), jnp.float32).at[:n].set(1.0 + cfg.demo_bonus)
    powered = jnp.where(priority > 0, jnp.power(priority, cfg.alpha), 0.0)
    return PrioritizedState(data, priority, powered, jnp.zeros((), jnp.int32), jnp.asarray(n, jnp.int32),
                            jnp.asarray(n, jnp.int32), jnp.ones((), jnp.float32), jnp.ones((), jnp.float32))


def add_batch(state: PrioritizedState, batch: Transition) -> PrioritizedState:
    """Insert the agent's transitions (leading dim n <= agent capacity); the oldest agent
    entries are overwritten, demonstrations never."""
    cap = state.priority.shape[0]
    n = jax.tree.leaves(batch)[0].shape[0]
    agent_cap = cap - state.n_demo
    # static check where the demo count is concrete (outside jit)
    try:
        concrete = int(agent_cap)
    except Exception:  # noqa: BLE001  traced (inside jit): the trainer checked it already
        concrete = None
    if concrete is not None and n > concrete:
        raise ValueError(f"cannot insert {n} transitions into an agent buffer of capacity {concrete}")
    off = (state.pos + jnp.arange(n, dtype=jnp.int32)) % agent_cap
    idx = state.n_demo + off
    data = jax.tree.map(lambda d, b: d.at[idx].set(b.astype(d.dtype)), state.data, batch)
    priority = state.priority.at[idx].set(state.max_priority)
    powered = state.powered.at[idx].set(state.max_powered)
    size = jnp.minimum(state.size + n, cap)
    return state._replace(data=data, priority=priority, powered=powered,
                          pos=(state.pos + n) % agent_cap, size=size)


def probabilities(cfg, state: PrioritizedState) -> jax.Array:
    """P(i) = p_i^alpha / sum_j p_j^alpha over the valid slots (empty slots 0)."""
    return state.powered / jnp.sum(state.powered)


def with_priorities(cfg, state: PrioritizedState, priority) -> PrioritizedState:
    """Set every valid slot's raw priority (empty slots stay 0); for tests and tools."""
    valid = jnp.arange(state.priority.shape[0]) < state.size
    p = jnp.where(valid, jnp.asarray(priority, jnp.float32), 0.0)
    powered = jnp.where(p > 0, jnp.power(jnp.maximum(p, 1e-12), cfg.alpha), 0.0)
    mx = jnp.maximum(state.max_priority, jnp.max(p))
    return state._replace(priority=p, powered=powered, max_priority=mx,
                          max_powered=jnp.power(mx, cfg.alpha))


def _sample_index(key, weights, batch_size, cumsum=jnp.cumsum):
    """i.i.d. draws with P(i) ~ weights[i] by inverse CDF in two levels (blocks
    of ~sqrt(capacity)), so float32 partial sums stay accurate for 1e6 slots.

    The buffer's non-empty slots (weight > 0) are a prefix: demonstrations, then the agent's
    slots in write order, every priority >= eps > 0. Never an empty slot, whatever the
    rounding of the prefix sums: inside a large jitted program XLA may sum the flat tail of
    the CDF (the empty slots past the last write) in an order that makes it creep up by an
    ulp, so searchsorted can land past the last non-empty block or slot (it did: an empty
    slot, P = 0, an infinite importance weight and a NaN loss at 683k steps). The draw is
    clamped to the last non-empty block / slot, which only the rounding-sized tail mass
    ever reaches; inside the prefix every block and slot is non-empty.
    `cumsum`: the prefix sum (a parameter so that tests can give it rounding)."""
    cap = weights.shape[0]
    bs = max(1, int(math.ceil(math.sqrt(cap))))
    nb = int(math.ceil(cap / bs))
    w = jnp.pad(weights, (0, nb * bs - cap)).reshape(nb, bs)
    block_sum = jnp.sum(w, axis=1)
    block_cdf = cumsum(block_sum)
    k1, k2 = jax.random.split(key)
    u = jax.random.uniform(k1, (batch_size,)) * block_cdf[-1]
    # side="right": the first block whose cumulative sum exceeds u
    b = jnp.searchsorted(block_cdf, u, side="right")
    last_block = nb - 1 - jnp.argmax(block_sum[::-1] > 0)
    b = jnp.minimum(b, last_block)  # past the last non-empty block: only the tail's rounding leads there
    rows = w[b]  # [B, bs]
    row_cdf = cumsum(rows, axis=1)
    v = jax.random.uniform(k2, (batch_size,)) * row_cdf[:, -1]
    j = jax.vmap(lambda c, x: jnp.searchsorted(c, x, side="right"))(row_cdf, v)
    last_slot = bs - 1 - jnp.argmax(rows[:, ::-1] > 0, axis=1)
    j = jnp.minimum(j, last_slot)
    return (b * bs + j).astype(jnp.int32)


def sample(cfg, state: PrioritizedState, key, batch_size: int, step=0):
    """i.i.d. with P(i) ~ p_i^alpha over every valid slot; importance weights as configured."""
    pa = state.powered  # kept up to date on every write: no power over the whole buffer per sample
    idx = _sample_index(key, pa, batch_size)
    prob = pa[idx] / jnp.sum(pa)
    n = state.size.astype(jnp.float32)
    w = jnp.power(n * prob, -cfg.beta)
    if cfg.is_normalise == "batch":
        w = w / jnp.max(w)
    else:
        p_min = jnp.min(jnp.where(pa > 0, pa, jnp.inf)) / jnp.sum(pa)
        w = w / jnp.power(n * p_min, -cfg.beta)
    batch = jax.tree.map(lambda d: d[idx], state.data)
    is_demo = (idx < state.n_demo).astype(jnp.float32)
    return batch, Sampled(idx, is_demo, w.astype(jnp.float32))


def priority_of(cfg, td_error, q_pi, is_demo):
    """The study's priority: td (Q - y)^2 + q Q(s, pi(s))^2 + eps (+ bonus if demo)."""
    return (cfg.td_coef * jnp.square(td_error) + cfg.q_coef * jnp.square(q_pi) + cfg.eps
            + cfg.demo_bonus * is_demo)


def update_priorities(cfg, state: PrioritizedState, sampled: Sampled, td_error, q_pi) -> PrioritizedState:
    """Set the sampled slots' priorities (a slot drawn twice keeps one of its values)."""
    p = priority_of(cfg, td_error, q_pi, sampled.is_demo).astype(jnp.float32)
    p = jnp.where(jnp.isfinite(p), p, state.max_priority)
    priority = state.priority.at[sampled.index].set(p)
    powered = state.powered.at[sampled.index].set(jnp.power(p, cfg.alpha))
    mx = jnp.maximum(state.max_priority, jnp.max(p))
    return state._replace(priority=priority, powered=powered, max_priority=mx,
                          max_powered=jnp.power(mx, cfg.alpha))


def make(cfg, capacity: int, batch_size: int, demos: Optional[Transition] = None) -> Replay:
    """Prioritized replay as a `Replay` bundle (`capacity`: the agent's slots, demos come on top)."""
    return Replay(name="prioritized", batch_size=int(batch_size),
                  init=lambda example: init(cfg, example, capacity, None if demos is None else prepare_demos(example, demos)), add=add_batch,
                  sample=lambda state, key, step=0: sample(cfg, state, key, batch_size, step),
                  can_sample=has_at_least,
                  update_priorities=lambda state, sampled, info: update_priorities(
                      cfg, state, sampled, info["td_error"], info["q_pi"]),
                  size=state_size, demos=demos is not None, weighted=bool(cfg.importance_weights),
                  per_sample=True)
