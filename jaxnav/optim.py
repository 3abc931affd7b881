"""Adam / AdamW with bias correction, RMSprop, and clip-by-global-norm, over any pytree.

Pure functions: an optimiser is a frozen (hashable) dataclass holding only
hyper-parameters, so it can be a static argument of a jitted function; its
state is a pytree of arrays that travels with the parameters.

Equations (the ones optax implements, see shared/spec/algorithms.md):

    g <- g * max_norm / ||g||  if ||g|| > max_norm          (optional, before Adam)
    m <- b1 m + (1 - b1) g;   v <- b2 v + (1 - b2) g^2;   t <- t + 1
    m_hat = m / (1 - b1^t);   v_hat = v / (1 - b2^t)
    Adam:  update = -lr * m_hat / (sqrt(v_hat + eps_root) + eps)
    AdamW: update = -lr * (m_hat / (sqrt(v_hat + eps_root) + eps) + wd * param)

    RMSprop (optax.rmsprop without momentum / centring; Keras' and PyTorch's with
    eps_in_sqrt=False, the ROBOTIS DQN's optimiser):
    nu <- rho nu + (1 - rho) g^2       (nu starts at initial_scale)
    update = -lr * g / (sqrt(nu) + eps)          eps_in_sqrt=False
    update = -lr * g / sqrt(nu + eps)            eps_in_sqrt=True (optax's default)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Optional

import jax
import jax.numpy as jnp

PyTree = Any


class AdamState(NamedTuple):
    count: jax.Array  # int32 scalar: number of updates applied so far
    mu: PyTree
    nu: PyTree


def global_norm(tree: PyTree) -> jax.Array:
    leaves = jax.tree.leaves(tree)
    if not leaves:
        return jnp.zeros(())
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in leaves))


def clip_by_global_norm(tree: PyTree, max_norm: float) -> PyTree:
    norm = global_norm(tree)
    # where() rather than min(1, max_norm / norm): avoids 0/0 for all-zero grads
    # and leaves gradients under the threshold bit-exact, as optax does.
    scale = jnp.where(norm > max_norm, max_norm / jnp.maximum(norm, 1e-30), 1.0)
    return jax.tree.map(lambda g: (g * scale).astype(g.dtype), tree)


@dataclass(frozen=True)
class Adam:
    lr: float = 1e-3
    b1: float = 0.9
    b2: float = 0.999
    eps: float = 1e-8
    eps_root: float = 0.0
    weight_decay: float = 0.0  # > 0 makes this AdamW (decoupled decay)
    max_grad_norm: Optional[float] = None

    def __post_init__(self):
        if not self.lr > 0:
            raise ValueError(f"learning rate must be > 0, got {self.lr}")
        if not (0.0 <= self.b1 < 1.0 and 0.0 <= self.b2 < 1.0):
            raise ValueError(f"betas must be in [0, 1), got b1={self.b1}, b2={self.b2}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0, got {self.max_grad_norm}")

    def init(self, params: PyTree) -> AdamState:
        zeros = jax.tree.map(jnp.zeros_like, params)
        return AdamState(count=jnp.zeros((), jnp.int32), mu=zeros,
                         nu=jax.tree.map(jnp.zeros_like, params))

    def update(self, grads: PyTree, state: AdamState, params: PyTree):
        """Returns (updates, new_state); apply with `apply_updates`."""
        if self.max_grad_norm is not None:
            grads = clip_by_global_norm(grads, self.max_grad_norm)
        b1, b2 = self.b1, self.b2
        mu = jax.tree.map(lambda m, g: b1 * m + (1 - b1) * g, state.mu, grads)
        nu = jax.tree.map(lambda v, g: b2 * v + (1 - b2) * jnp.square(g), state.nu, grads)
        count = state.count + 1
        t = count.astype(jnp.result_type(float))
        c1 = 1 - b1 ** t
        c2 = 1 - b2 ** t

        def leaf(m, v, p):
            m_hat = m / c1.astype(m.dtype)
            v_hat = v / c2.astype(v.dtype)
            u = m_hat / (jnp.sqrt(v_hat + self.eps_root) + self.eps)
            if self.weight_decay:
                u = u + self.weight_decay * p
            return (-self.lr * u).astype(p.dtype)

        updates = jax.tree.map(leaf, mu, nu, params)
        return updates, AdamState(count=count, mu=mu, nu=nu)


class RMSpropState(NamedTuple):
    count: jax.Array  # int32 scalar: number of updates applied so far
    nu: PyTree


@dataclass(frozen=True)
class RMSprop:
    lr: float = 1e-3
    rho: float = 0.9             # optax's `decay`
    eps: float = 1e-6
    eps_in_sqrt: bool = False    # False: Keras / PyTorch (eps outside the root); True: optax's default
    initial_scale: float = 0.0
    max_grad_norm: Optional[float] = None

    def __post_init__(self):
        if not self.lr > 0:
            raise ValueError(f"learning rate must be > 0, got {self.lr}")
        if not 0.0 <= self.rho < 1.0:
            raise ValueError(f"rho must be in [0, 1), got {self.rho}")
        if not self.eps >= 0:
            raise ValueError(f"eps must be >= 0, got {self.eps}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0, got {self.max_grad_norm}")

    def init(self, params: PyTree) -> RMSpropState:
        return RMSpropState(count=jnp.zeros((), jnp.int32),
                            nu=jax.tree.map(lambda p: jnp.full_like(p, self.initial_scale), params))

    def update(self, grads: PyTree, state: RMSpropState, params: PyTree):
        """Returns (updates, new_state); apply with `apply_updates`."""
        if self.max_grad_norm is not None:
            grads = clip_by_global_norm(grads, self.max_grad_norm)
        rho = self.rho
        nu = jax.tree.map(lambda v, g: rho * v + (1 - rho) * jnp.square(g), state.nu, grads)

        def leaf(g, v, p):
            denom = jnp.sqrt(v + self.eps) if self.eps_in_sqrt else jnp.sqrt(v) + self.eps
            return (-self.lr * g / denom).astype(p.dtype)

        return jax.tree.map(leaf, grads, nu, params), RMSpropState(count=state.count + 1, nu=nu)


def rmsprop(lr: float, **kw) -> RMSprop:
    return RMSprop(lr=lr, **kw)


def adam(lr: float, **kw) -> Adam:
    return Adam(lr=lr, **kw)


def adamw(lr: float, weight_decay: float = 1e-4, **kw) -> Adam:
    # 1e-4 is optax.adamw's default, so adamw(lr) means the same in both.
    return Adam(lr=lr, weight_decay=weight_decay, **kw)


def apply_updates(params: PyTree, updates: PyTree) -> PyTree:
    return jax.tree.map(lambda p, u: (p + u).astype(p.dtype), params, updates)
