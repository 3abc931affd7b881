"""Environment registry: `make(name, **overrides)`.

| name       | world                      | task                                          |
|------------|----------------------------|-----------------------------------------------|
| `corridor` | the study's T corridor     | DDPG collision avoidance, corridor target rule |
| `maze`     | the study's cluttered maze | the same task, maze target rule               |

Every override is a field of `jaxnav.envs.nav.NavConfig` (mode, robot, lidar, semantics, ...).
"""
from __future__ import annotations

import dataclasses

from jaxnav.envs.nav import NavConfig, NavEnv
from jaxnav.envs.wrappers import brax_wrap, wrap_for_training

_REGISTRY = {
    "corridor": dict(world="corridor", target_rule="corridor"),
    "maze": dict(world="maze", target_rule="maze"),
}


def list_envs() -> list[str]:
    return sorted(_REGISTRY)


def make(name: str, **overrides) -> NavEnv:
    """Build a registered env; `overrides` replace fields of its NavConfig."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}: registered envs are {list_envs()}")
    valid = {f.name for f in dataclasses.fields(NavConfig)}
    bad = sorted(set(overrides) - valid)
    if bad:
        raise ValueError(f"unknown override(s) {bad} for env {name!r}: valid overrides are {sorted(valid)}")
    return NavEnv(NavConfig(**{**_REGISTRY[name], **overrides}))


__all__ = ["NavConfig", "NavEnv", "make", "list_envs", "wrap_for_training", "brax_wrap"]
