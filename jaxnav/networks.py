"""Networks as plain pytrees of arrays, with explicit initialisation.

A network is described by a frozen dataclass (sizes, activations: static,
hashable) whose `init(key)` returns the parameter pytree and whose
`apply(params, ...)` is a pure function of it. No flax: parameters are nested
dicts / lists of jnp arrays, so optimisers, Polyak averaging and checkpoints
treat them like any other pytree.

Also here: a running mean / variance observation normaliser and Polyak averaging.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp

PyTree = Any

ACTIVATIONS = {
    "relu": jax.nn.relu,
    "tanh": jnp.tanh,
    "sigmoid": jax.nn.sigmoid,
    "elu": jax.nn.elu,
    "linear": lambda x: x,
}


def _act(name: str):
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; known: {sorted(ACTIVATIONS)}") from None


def dense_init(key, fan_in: int, fan_out: int, final_scale: Optional[float] = None):
    """Glorot-uniform weights, zero bias (Keras' default, which the study used).

    `final_scale` gives U[-s, s] instead: DDPG's small output layer, so the
    initial policy and Q are near zero and the tanh is not saturated.
    """
    if final_scale is None:
        limit = (6.0 / (fan_in + fan_out)) ** 0.5
    else:
        limit = final_scale
    w = jax.random.uniform(key, (fan_in, fan_out), jnp.float32, -limit, limit)
    return {"w": w, "b": jnp.zeros((fan_out,), jnp.float32)}


def dense(p, x):
    return x @ p["w"] + p["b"]


def layer_norm(p, x, eps: float = 1e-5):
    mean = jnp.mean(x, axis=-1, keepdims=True)
    var = jnp.var(x, axis=-1, keepdims=True)
    return (x - mean) * jax.lax.rsqrt(var + eps) * p["scale"] + p["bias"]


@dataclass(frozen=True)
class MLP:
    """in -> hidden[0] act -> ... -> out final_activation (LayerNorm before each hidden act)."""
    in_size: int
    hidden: Sequence[int]
    out_size: int
    activation: str = "relu"
    final_activation: str = "linear"
    layer_norm: bool = False
    final_scale: Optional[float] = 3e-3

    def init(self, key) -> list:
        sizes = [self.in_size, *self.hidden, self.out_size]
        keys = jax.random.split(key, len(sizes) - 1)
        layers = []
        for i, (k, a, b) in enumerate(zip(keys, sizes[:-1], sizes[1:])):
            last = i == len(sizes) - 2
            layer = dense_init(k, a, b, self.final_scale if last else None)
            if self.layer_norm and not last:
                layer["ln"] = {"scale": jnp.ones((b,)), "bias": jnp.zeros((b,))}
            layers.append(layer)
        return layers

    def apply(self, params: list, x):
        act = _act(self.activation)
        for layer in params[:-1]:
            x = dense(layer, x)
            if "ln" in layer:
                x = layer_norm(layer["ln"], x)
            x = act(x)
        return _act(self.final_activation)(dense(params[-1], x))


@dataclass(frozen=True)
class Critic:
    """Q(s, a).

    branch=None: plain MLP on concat(s, a).
    branch=H (the study's shape): s -> H relu and a -> H linear, concatenated,
    then `hidden` relu layers -> 1. Keeping the action off the first nonlinearity
    of a 28-wide state is what the study's Keras model did.
    """
    obs_size: int
    action_size: int
    hidden: Sequence[int]
    branch: Optional[int] = None
    layer_norm: bool = False
    out_size: int = 1  # > 1: a vector per (s, a), e.g. the logits of a distributional critic

    def _trunk(self, in_size):
        return MLP(in_size, tuple(self.hidden), self.out_size, "relu", "linear", self.layer_norm)

    def init(self, key) -> dict:
        k1, k2, k3 = jax.random.split(key, 3)
        if self.branch is None:
            return {"trunk": self._trunk(self.obs_size + self.action_size).init(k3)}
        return {"obs": dense_init(k1, self.obs_size, self.branch),
                "act": dense_init(k2, self.action_size, self.branch),
                "trunk": self._trunk(2 * self.branch).init(k3)}

    def apply(self, params: dict, obs, action):
        if self.branch is None:
            x = jnp.concatenate([obs, action], axis=-1)
        else:
            x = jnp.concatenate([jax.nn.relu(dense(params["obs"], obs)),
                                 dense(params["act"], action)], axis=-1)
        out = self._trunk(0).apply(params["trunk"], x)
        return out[..., 0] if self.out_size == 1 else out


def actor_net(obs_size: int, action_size: int, hidden: Sequence[int],
              layer_norm: bool = False) -> MLP:
    # tanh on every output: the env's a[1] in [-1, 1] maps to the study's
    # sigmoid head as (a + 1) / 2, and tanh(x) = 2 sigmoid(2x) - 1.
    return MLP(obs_size, tuple(hidden), action_size, "relu", "tanh", layer_norm)


def polyak(target: PyTree, online: PyTree, tau) -> PyTree:
    """theta' <- tau * theta + (1 - tau) * theta'."""
    return jax.tree.map(lambda t, o: (tau * o + (1.0 - tau) * t).astype(t.dtype), target, online)


# ---------------------------------------------------------------------------
# Running observation normaliser (Chan et al. parallel mean / variance merge).

class NormState(NamedTuple):
    count: jax.Array  # float32 scalar (float: counts pass 2^31 at scale)
    mean: jax.Array
    m2: jax.Array  # sum of squared deviations


def norm_init(size: int) -> NormState:
    return NormState(jnp.zeros(()), jnp.zeros((size,)), jnp.zeros((size,)))


def norm_update(state: NormState, batch) -> NormState:
    """Merge a batch [..., size] into the running statistics."""
    x = batch.reshape(-1, batch.shape[-1]).astype(jnp.float32)
    n = jnp.asarray(x.shape[0], jnp.float32)
    b_mean = jnp.mean(x, axis=0)
    b_m2 = jnp.sum(jnp.square(x - b_mean), axis=0)
    tot = state.count + n
    delta = b_mean - state.mean
    mean = state.mean + delta * n / tot
    m2 = state.m2 + b_m2 + jnp.square(delta) * state.count * n / tot
    return NormState(tot, mean, m2)


def norm_std(state: NormState, eps: float = 1e-6):
    var = state.m2 / jnp.maximum(state.count, 1.0)
    return jnp.sqrt(var + eps)


def normalize(state: NormState, x, clip: float = 10.0):
    # Until data arrives the statistics are (0, 0): pass inputs through
    # unchanged rather than dividing by sqrt(eps).
    std = jnp.where(state.count > 0, norm_std(state), 1.0)
    return jnp.clip((x - state.mean) / std, -clip, clip)
