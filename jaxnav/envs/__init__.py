"""Environment registry: `register(name, factory, default_config, **defaults)`, `make(name, **overrides)`.

| name       | task                                                    | world (models/worlds/) |
|------------|---------------------------------------------------------|------------------------|
| `corridor` | `nav.NavEnv`: DDPG collision avoidance (hrse_corridor.md) | `corridor.xml`         |
| `maze`     | the same task                                           | `maze.xml`             |
| `reward-shaping` | `reward_shaping.RewardShapingEnv`: Kobuki-like drive to (5.5, 5.5) (reward_shaping.md) | none (analytic) |
| `robotis-stage1`..`4` | `robotis.RobotisEnv`: the ROBOTIS DQN stages (robotis_dqn.md) | `robotis_stage<N>.xml` |
| `biped`    | `biped.BipedEnv`: SARAH-like biped balance (sarah_biped.md) | `robots/sarah.xml` (own floor) |

A world's task data (start pose, target region, target radius) lives in its MJCF file.

An entry is a factory and, optionally, a default config: a frozen dataclass (or a
callable returning one). `make(name, **overrides)` replaces fields of that config (dotted
keys reach into nested dataclasses: `make("corridor", **{"lidar.noise_sigma": 0.0})`,
where `lidar` is a preset name or a LidarConfig) and calls `factory(config)`. Without a
default config, `make` calls `factory(**defaults, **overrides)`. `factory` and
`default_config` may be given as "module:attribute" strings, imported on first use.
`make` returns the bare env: batch it with `wrap_for_training` (the trainer does).

Adding a task is one file with its env class and one line here, for example
`register("corridor", NavEnv, NavConfig, world="corridor")`.
"""
from __future__ import annotations

import dataclasses
import importlib
import inspect
from typing import Any, Callable, NamedTuple, Union

from jaxnav.envs.base import BALANCE, NAVIGATION, JaxnavEnv, TaskOutcomes
from jaxnav.envs.nav import NavConfig, NavEnv
from jaxnav.envs.wrappers import DiscreteActions, brax_wrap, wrap_for_training


class _Entry(NamedTuple):
    factory: Union[Callable, str]
    default_config: Any            # None, a dataclass instance or class, a callable, or "module:attr"
    defaults: dict


_REGISTRY: dict[str, _Entry] = {}
# called as listener(name, registered) after every register / unregister (jaxnav.gym keeps gymnasium's registry in step)
_LISTENERS: list[Callable[[str, bool], None]] = []


def add_listener(listener: Callable[[str, bool], None]) -> None:
    """Call `listener(name, True)` after each `register` and `listener(name, False)` after each `unregister`."""
    if listener not in _LISTENERS:
        _LISTENERS.append(listener)


def _resolve(obj):
    if isinstance(obj, str):
        module, _, attr = obj.partition(":")
        if not attr:
            raise ValueError(f"expected 'module:attribute', got {obj!r}")
        return getattr(importlib.import_module(module), attr)
    return obj


def register(name: str, factory: Union[Callable, str], default_config: Any = None, *,
             replace: bool = False, **defaults) -> None:
    """Add an env under `name` (see the module docstring). `replace=True` overwrites an entry."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"env name must be a non-empty string, got {name!r}")
    if name in _REGISTRY and not replace:
        raise ValueError(f"env {name!r} is already registered (pass replace=True to overwrite)")
    if not (callable(factory) or isinstance(factory, str)):
        raise ValueError(f"factory for {name!r} must be callable or 'module:attribute', got {factory!r}")
    _REGISTRY[name] = _Entry(factory, default_config, dict(defaults))
    for listener in _LISTENERS:
        listener(name, True)


def unregister(name: str) -> None:
    if _REGISTRY.pop(name, None) is not None:
        for listener in _LISTENERS:
            listener(name, False)


def list_envs() -> list[str]:
    return sorted(_REGISTRY)


def _entry(name: str) -> _Entry:
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}: registered envs are {list_envs()}")
    return _REGISTRY[name]


def _base_config(name: str):
    cfg = _resolve(_entry(name).default_config)
    if cfg is None:
        return None
    if isinstance(cfg, type) or (callable(cfg) and not dataclasses.is_dataclass(cfg)):
        cfg = cfg()
    if not dataclasses.is_dataclass(cfg):
        raise TypeError(f"default config of env {name!r} must be a dataclass instance, got {type(cfg).__name__}")
    return cfg


def _apply(cfg, overrides: dict, name: str):
    """dataclasses.replace with checked (and dotted) keys."""
    valid = {f.name for f in dataclasses.fields(cfg)}
    flat, nested = {}, {}
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if head not in valid:
            raise ValueError(f"unknown override(s) {[key]} for env {name!r}: valid overrides are {sorted(valid)}")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            flat[head] = value
    for head, sub in nested.items():
        inner = flat.get(head, getattr(cfg, head))
        inner = _nested_value(cfg, head, inner)
        if not dataclasses.is_dataclass(inner):
            raise ValueError(f"override {head}.{next(iter(sub))} for env {name!r}: {head} is not a nested config")
        flat[head] = _apply(inner, sub, f"{name}.{head}")
    return dataclasses.replace(cfg, **flat)


def _nested_value(cfg, field: str, value):
    """A preset name standing for a nested config (NavConfig.lidar="hrse") resolved to that config,
    through the `<field>_config` property the config offers for it."""
    if dataclasses.is_dataclass(value):
        return value
    resolved = getattr(dataclasses.replace(cfg, **{field: value}), f"{field}_config", None)
    return resolved if dataclasses.is_dataclass(resolved) else value


def default_config(name: str):
    """The config `make(name)` builds the env from: the registered one with its defaults applied
    (a dict of keyword arguments for an entry without a config class)."""
    entry = _entry(name)
    cfg = _base_config(name)
    if cfg is None:
        return dict(entry.defaults)
    return _apply(cfg, entry.defaults, name)


def make(name: str, **overrides):
    """Build a registered env; `overrides` replace fields of its config (see the module docstring)."""
    entry = _entry(name)
    factory = _resolve(entry.factory)
    cfg = _base_config(name)
    if cfg is None:
        kwargs = {**entry.defaults, **overrides}
        _check_kwargs(factory, kwargs, name)
        return factory(**kwargs)
    return factory(_apply(_apply(cfg, entry.defaults, name), overrides, name))


def _check_kwargs(factory, kwargs: dict, name: str) -> None:
    """ValueError, listing what is valid, for keywords the factory does not take."""
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a builtin without a signature: let the call decide
        return
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return
    valid = sorted(k for k, p in params.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))
    bad = sorted(set(kwargs) - set(valid))
    if bad:
        raise ValueError(f"unknown override(s) {bad} for env {name!r}: valid overrides are {valid}")


register("corridor", NavEnv, NavConfig, world="corridor")
register("maze", NavEnv, NavConfig, world="maze")
for _stage in (1, 2, 3, 4):
    register(f"robotis-stage{_stage}", "jaxnav.envs.robotis:RobotisEnv", "jaxnav.envs.robotis:RobotisConfig",
             stage=_stage)
register("reward-shaping", "jaxnav.envs.reward_shaping:RewardShapingEnv",
         "jaxnav.envs.reward_shaping:RewardShapingConfig")
register("biped", "jaxnav.envs.biped:BipedEnv", "jaxnav.envs.biped:BipedConfig")


__all__ = ["NavConfig", "NavEnv", "register", "unregister", "make", "list_envs", "default_config", "JaxnavEnv", "TaskOutcomes",
           "NAVIGATION", "BALANCE", "wrap_for_training", "brax_wrap", "DiscreteActions"]
