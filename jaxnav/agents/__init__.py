"""Agents as modules of pure functions, by name: `get("td3")`, `make_config("td3", "parallel")`, and
built once for a task: `make("td3", cfg, observation_space, action_space)` (an `AgentFns` bundle of
pure functions closed over the agent's networks; what the trainer and the evaluator use).

| name   | module                 | action space | presets                    |
|--------|------------------------|--------------|----------------------------|
| `ddpg` | `jaxnav.agents.ddpg`   | Box [-1, 1]  | hrse, keras_rl, parallel   |
| `td3`  | `jaxnav.agents.td3`    | Box [-1, 1]  | hrse, keras_rl, parallel   |
| `dqn`  | `jaxnav.agents.dqn`    | Discrete     | robotis, sb3, parallel     |
| `qrdqn`| `jaxnav.agents.qrdqn`  | Discrete     | robotis, sb3, parallel     |

Every module follows `jaxnav.agents.base.Agent`. Adding an agent is one file and one
`register(name, "module.path")` line here (a module path is imported on first use).
"""
from __future__ import annotations

import importlib
from types import ModuleType
from typing import Union

from jaxnav.agents.base import Agent, AgentFns, OffPolicyConfig  # noqa: F401

_REGISTRY: dict[str, Union[str, ModuleType]] = {}
_REQUIRED = ("NAME", "ACTION_SPACE", "PRESETS", "make_config", "check_spaces", "init", "policy", "act",
             "observe", "update", "warmup_action", "metrics")


def register(name: str, module: Union[str, ModuleType], *, replace: bool = False) -> None:
    """Add an agent module (or its import path) under `name`."""
    if name in _REGISTRY and not replace:
        raise ValueError(f"agent {name!r} is already registered (pass replace=True to overwrite)")
    _REGISTRY[name] = module


def unregister(name: str) -> None:
    _REGISTRY.pop(name, None)


def list_agents() -> list[str]:
    return sorted(_REGISTRY)


def get(algo: str) -> ModuleType:
    """The agent module registered as `algo`."""
    if algo not in _REGISTRY:
        raise ValueError(f"unknown algorithm {algo!r}; known: {list_agents()}")
    module = _REGISTRY[algo]
    if isinstance(module, str):
        module = _REGISTRY[algo] = importlib.import_module(module)
    missing = [k for k in _REQUIRED if not hasattr(module, k)]
    if missing:
        raise TypeError(f"agent module {module.__name__} lacks {missing} of the Agent protocol")
    return module


def make_config(algo: str, preset: str, **overrides):
    return get(algo).make_config(preset, **overrides)


def make(name: str, cfg, observation_space, action_space) -> AgentFns:
    """Agent `name` built once for `cfg` (a config, or a preset name) and the task's spaces: the
    module's own `build(cfg, observation_space, action_space)` where it has one (networks built here,
    once), else its functions with `cfg` and the spaces bound (`base.from_module`). Checks the spaces
    first (ValueError naming both, before anything compiles)."""
    from jaxnav.agents import base
    module = get(name)
    if isinstance(cfg, str):
        cfg = module.make_config(cfg)
    module.check_spaces(observation_space, action_space)
    build = getattr(module, "build", None)
    if build is not None:
        return build(cfg, observation_space, action_space)
    return base.from_module(module, cfg, observation_space, action_space)


def check_spaces(algo: str, obs_space, action_space) -> None:
    """The agent's own check, before anything compiles (e.g. DDPG on a Discrete env raises)."""
    get(algo).check_spaces(obs_space, action_space)


register("ddpg", "jaxnav.agents.ddpg")
register("td3", "jaxnav.agents.td3")
register("dqn", "jaxnav.agents.dqn")
register("qrdqn", "jaxnav.agents.qrdqn")

