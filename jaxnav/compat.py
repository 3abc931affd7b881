"""Opt-in shims for running third-party trainers on the pinned jax.

brax 0.14.2 (the newest release) still calls `jax.device_put_replicated`, which jax 0.10
removed. `patch_brax()` puts back an equivalent built on `jax.device_put` with a named
sharding, so `brax.training.agents.{ppo,sac}.train` run on jaxnav envs. It changes the
`jax` module, so it is never applied on import: call it before using brax's trainers.
"""
from __future__ import annotations

import jax
import numpy as np


def _device_put_replicated(x, devices):
    devices = list(devices)
    mesh = jax.sharding.Mesh(np.array(devices), ("replica",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("replica"))
    return jax.tree.map(lambda a: jax.device_put(np.stack([np.asarray(a)] * len(devices)), sharding), x)


def patch_brax() -> None:
    """Make brax's pmap-based trainers work on jax >= 0.10 (idempotent)."""
    try:
        jax.device_put_replicated  # noqa: B018  (present on older jax)
    except AttributeError:
        jax.device_put_replicated = _device_put_replicated
