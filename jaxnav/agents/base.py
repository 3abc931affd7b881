"""What the trainer needs from an agent: a module of pure functions (the `Agent` protocol).

An agent is a module (ddpg.py, td3.py, ...) registered in `jaxnav.agents` that offers::

    NAME, ACTION_SPACE, PRESETS, INFO_KEYS, INFO_WEIGHTS   (module constants, see `Agent`)
    make_config(preset, **overrides)                 -> a frozen config (an `OffPolicyConfig`)
    check_spaces(obs_space, action_space)            -> None, or ValueError naming both
    init(cfg, key, obs_space, action_space, num_envs) -> state (a pytree)
    policy(cfg, st, obs)                             -> deterministic actions for a batch
    act(cfg, st, obs, key, new_episode)              -> (exploratory actions, st)
    observe(cfg, st, obs)                            -> st   (e.g. normaliser statistics)
    update(cfg, st, batch, key, weights=None, demo_mask=None, per_sample=False) -> (st, info)
    warmup_action(cfg, key, action_space, n)         -> n actions before learning (default: uniform)
    metrics(st)                                      -> dict of scalars to log (e.g. {"eps": ...})

`update` takes one `jaxnav.replay.Transition` batch. `info` holds scalars to log (the
trainer averages them over a chunk's updates, an INFO_WEIGHTS entry naming the info key
that weights one, e.g. TD3's actor loss by "actor_updated"); with `per_sample=True` it
also holds, per sample, `td_error` (Q(s, a) - y), `q_sa` (Q(s, a)) and `q_pi` (Q(s, pi(s)),
greedy for a value-based agent), in the critic's units, for prioritized replay. A scalar
`q_mean` in reward units is what the progress bar shows. `weights` are importance weights
on the critic loss, `demo_mask` marks demonstrations (for an agent's optional behaviour
cloning). `discount` ([B], with `n_step` > 1) replaces gamma per sample: the bootstrap factor
gamma^k of an n-step return over k steps.

The trainer's schedule comes from the `OffPolicyConfig` fields every agent config has.
An agent rejects an action space it cannot act in before anything compiles: the trainer
calls the module's `check_spaces(obs_space, action_space)` first (`check_action_space`
helps write it).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Protocol

import jax

from jaxnav import spaces

PyTree = Any


@dataclass(frozen=True)
class OffPolicyConfig:
    """The fields the trainer reads from every agent config (one vector step = num_envs transitions)."""
    gamma: float = 0.99
    batch_size: int = 256
    buffer_size: int = 1_000_000
    reward_scale: float = 1.0            # rewards are multiplied by this inside the losses
    learning_starts: int = 512           # transitions in replay before the first update
    random_steps: int = 0                # transitions of warm-up actions (`warmup_action`) at the start
    update_every: int = 1                # vector steps between bursts of updates
    updates_per_step: int = 1            # gradient updates per burst
    n_step: int = 1                      # n-step returns sampled from replay (1: one-step TD targets)

    def validate(self):
        if not 0 <= self.gamma < 1:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        if self.batch_size <= 0:
            raise ValueError(f"batch_size must be > 0, got {self.batch_size}")
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size {self.batch_size} exceeds buffer_size {self.buffer_size}")
        if self.update_every < 1 or self.updates_per_step < 1:
            raise ValueError("update_every and updates_per_step must be >= 1")
        if self.learning_starts < 0 or self.random_steps < 0:
            raise ValueError("learning_starts and random_steps must be >= 0")
        if self.n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {self.n_step}")
        return self


class Agent(Protocol):
    NAME: str                            # "ddpg"
    ACTION_SPACE: type                   # spaces.Box or spaces.Discrete: what it can act in
    PRESETS: Mapping[str, OffPolicyConfig]
    INFO_KEYS: tuple[str, ...]           # update-info keys logged first (others follow)
    INFO_WEIGHTS: Mapping[str, str]      # info key -> info key of its per-update weight

    def make_config(self, preset: str, **overrides) -> OffPolicyConfig: ...
    def check_spaces(self, obs_space, action_space) -> None: ...
    def init(self, cfg, key, obs_space, action_space, num_envs: int) -> PyTree: ...
    def policy(self, cfg, st, obs) -> jax.Array: ...
    def act(self, cfg, st, obs, key, new_episode) -> tuple[jax.Array, PyTree]: ...
    def observe(self, cfg, st, obs) -> PyTree: ...
    def update(self, cfg, st, batch, key, weights=None, demo_mask=None,
               per_sample: bool = False, discount=None) -> tuple[PyTree, dict]: ...
    def warmup_action(self, cfg, key, action_space, n: int) -> jax.Array: ...
    def metrics(self, st) -> dict: ...


def check_action_space(name: str, wanted: type, action_space) -> None:
    """ValueError naming the agent and the env's space when `action_space` is not a `wanted` space."""
    if not isinstance(action_space, wanted):
        raise ValueError(f"{name} needs a {spaces.kind_of_type(wanted)} ({wanted.__name__}) action space; "
                         f"this env has {spaces.kind(action_space)} actions, {action_space.describe()}")


def warmup_action(cfg, key, action_space, n: int) -> jax.Array:
    """`n` actions drawn from the action space (uniform over a bounded Box, every index of a Discrete)."""
    return action_space.sample(key, (n,))


def make_config(presets: Mapping[str, OffPolicyConfig], label: str, preset: str,
                overrides: Optional[dict] = None):
    if preset not in presets:
        raise ValueError(f"unknown {label} preset {preset!r}; known: {sorted(presets)}")
    return dataclasses.replace(presets[preset], **(overrides or {})).validate()


@dataclass(frozen=True, eq=False)
class AgentFns:
    """An agent built once for its config and spaces (`jaxnav.agents.make`): pure functions closed over
    its networks, as brax builds its losses around the network. No function reads a shape back from a
    state: the networks' sizes come from the spaces given to `make`. Hashable by identity, so a jitted
    function may close over it.

        init(key, num_envs)                      -> state
        policy(state, obs)                       -> deterministic actions for a batch
        act(state, obs, key, new_episode)        -> (exploratory actions, state)
        observe(state, obs)                      -> state
        update(state, batch, key, weights=None, demo_mask=None, per_sample=False, discount=None)
                                                 -> (state, info)
        warmup_action(key, n)                    -> n actions before learning
        metrics(state)                           -> dict of scalars to log
    """
    name: str
    cfg: Any
    obs_space: Any
    action_space: Any
    init: Callable
    policy: Callable
    act: Callable
    observe: Callable
    update: Callable
    warmup_action: Callable
    metrics: Callable
    info_keys: tuple = ()
    info_weights: Mapping = dataclasses.field(default_factory=dict)


def from_module(module, cfg, obs_space, action_space, nets: Optional[Mapping] = None,
                update_nets: Optional[Mapping] = None) -> AgentFns:
    """The bundle of an agent module: its functions (`Agent` protocol) with `cfg` and the spaces bound,
    and, for a module's own `build`, the networks it built once: `nets` passed by keyword to `policy`
    and `act`, `update_nets` to `update` (None: the module makes them from the shapes it is given)."""
    nets, update_nets = dict(nets or {}), dict(update_nets or {})

    def update(st, batch, key, **kwargs):
        return module.update(cfg, st, batch, key, **update_nets, **kwargs)

    return AgentFns(
        name=module.NAME, cfg=cfg, obs_space=obs_space, action_space=action_space,
        init=lambda key, num_envs: module.init(cfg, key, obs_space, action_space, num_envs),
        policy=lambda st, obs: module.policy(cfg, st, obs, **nets),
        act=lambda st, obs, key, new_episode: module.act(cfg, st, obs, key, new_episode, **nets),
        observe=lambda st, obs: module.observe(cfg, st, obs),
        update=update,
        warmup_action=lambda key, n: module.warmup_action(cfg, key, action_space, n),
        metrics=module.metrics,
        info_keys=tuple(getattr(module, "INFO_KEYS", ())), info_weights=dict(getattr(module, "INFO_WEIGHTS", {})))
