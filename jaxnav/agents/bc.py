"""Q-filtered behaviour cloning (Nair et al. 2018), the actor-side loss of learning from demonstrations.

An actor-critic agent adds `bc_weight * bc_loss(...)` to its actor loss when the batch
carries a demonstration mask (`update(..., demo_mask=)`) and its config has bc_weight > 0.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def bc_loss(cfg, q_fn, pi, obs, batch, demo_mask):
    """Mean over the batch's demonstrations of |pi(s) - a|^2, counted only where
    Q(s, a) > Q(s, pi(s)) when `cfg.bc_q_filter`. Returns (loss, share of demos that passed the filter)."""
    m = demo_mask.astype(jnp.float32)
    if cfg.bc_q_filter:
        better = q_fn(obs, batch.action) > q_fn(obs, pi)
        m = m * jax.lax.stop_gradient(better.astype(jnp.float32))
    n_demo = jnp.maximum(jnp.sum(demo_mask), 1.0)
    err = jnp.sum(jnp.square(pi - batch.action), axis=-1)
    return jnp.sum(m * err) / n_demo, jnp.sum(m) / n_demo
