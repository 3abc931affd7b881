"""The transition type shared by demonstrations, replay and the trainer, and the replay bundle type.

A replay kind (`uniform`, `mixed`, `prioritized`) is a `Replay` bundle of pure functions
with one signature, so the trainer has one path::

    state = replay.init(example)                   # example: ONE Transition (no batch dim)
    state = replay.add(state, batch)               # a batch of the agent's transitions
    batch, sampled = replay.sample(state, key, step)   # `batch_size` transitions; step: updates done
    ready = replay.can_sample(state, min_size)
    state = replay.update_priorities(state, sampled, info)   # info: the agent's per-sample outputs
    replay.size(state)                             # valid transitions (demonstrations included)

and three static flags telling the trainer what the batches carry: `demos` (pass
`sampled.is_demo` to the agent as `demo_mask`), `weighted` (pass `sampled.weight` as
importance weights) and `per_sample` (the agent must return per-sample `td_error`, `q_sa`,
`q_pi`; priorities are set from them).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

PyTree = Any


class Transition(NamedTuple):
    """One transition, or a batch of them (leading dimension), as JAX or NumPy arrays."""
    obs: Any
    action: Any            # float actions of a Box space, int32 indices of a Discrete one
    reward: Any
    next_obs: Any          # the true s' reached, before any auto-reset
    terminated: Any        # float 0/1: s' is terminal, do not bootstrap
    truncated: Any         # float 0/1: time limit (or a recording cut short), bootstrap through it

    @property
    def count(self) -> int:
        """Number of transitions in a batch (the leading dimension)."""
        return int(np.shape(self.reward)[0])


def concatenate(parts) -> Transition:
    """Batches joined along their leading dimension (NumPy)."""
    parts = list(parts)
    return Transition(*(np.concatenate(f, axis=0) for f in zip(*parts)))


def as_transition(data) -> Transition:
    """A `Transition` from any tuple with its fields (in order) or a dict of them."""
    if isinstance(data, Transition):
        return data
    fields = Transition._fields
    if hasattr(data, "_fields") and tuple(data._fields) == fields:
        return Transition(*data)
    if isinstance(data, dict):
        return Transition(**{k: data[k] for k in fields})
    raise TypeError(f"expected a Transition-like tuple with fields {fields}, got {type(data)}")


def prepare_demos(example: Transition, demos) -> Transition:
    """Demonstrations checked against one example transition and cast to its dtypes."""
    demos = as_transition(demos)
    n = int(np.shape(demos.reward)[0])
    if n == 0:
        raise ValueError("no demonstration transitions given")
    for name, e, d in zip(Transition._fields, example, demos):
        if tuple(np.shape(d)) != (n, *np.shape(e)):
            raise ValueError(f"demonstration field {name!r} has shape {tuple(np.shape(d))}, "
                             f"expected {(n, *np.shape(e))}")
    return jax.tree.map(lambda e, d: jnp.asarray(d, jnp.asarray(e).dtype), example, demos)


class Sampled(NamedTuple):
    index: jax.Array    # [B] int32: slot of each sample (mixed: into its own buffer)
    is_demo: jax.Array  # [B] float32 0/1
    weight: jax.Array   # [B] float32 importance weight (1 where unweighted)
    # [B] float32 bootstrap discount of each sample (gamma^k of an n-step return over k steps), or None:
    # 1-step transitions, the agent's own gamma
    discount: Any = None


@dataclass(frozen=True)
class Replay:
    """A replay kind with its static sizes bound in (see the module docstring)."""
    name: str
    batch_size: int
    init: Callable[[Transition], PyTree]
    add: Callable[[PyTree, Transition], PyTree]
    sample: Callable[[PyTree, jax.Array, Any], tuple[Transition, Sampled]]
    can_sample: Callable[[PyTree, int], jax.Array]
    update_priorities: Callable[[PyTree, Sampled, dict], PyTree]
    size: Callable[[PyTree], jax.Array]
    demos: bool = False
    weighted: bool = False
    per_sample: bool = False


def no_priorities(state, sampled: Sampled, info: dict):
    return state


def state_size(state) -> jax.Array:
    return state.size


def has_at_least(state, min_size: int) -> jax.Array:
    return state.size >= min_size
