"""What every jaxnav task states about itself, on top of brax's `Env`.

A task subclasses `JaxnavEnv` and keeps brax's contract: pure `reset(rng)` and
`step(state, action)` on a single env, batched by `jax.vmap` or the wrappers of
`jaxnav.envs.wrappers`. It also declares:

* `observation_space`, `action_space` (`jaxnav.spaces.Box` / `Discrete`); brax's
  `observation_size` and `action_size` follow from them.
* `dt` (simulated seconds per step) and `episode_length` (steps before the training
  wrapper truncates an episode).
* `outcomes`: how an episode can end (`TaskOutcomes`), and which `state.metrics` flag each
  ending. Evaluation, the progress bar, metrics.csv and summary.json use these names.
* `state.info[keys.TERMINATED]` / `[keys.TRUNCATED]` on every step and `[keys.RNG]`, the
  env's own key (`jaxnav.envs.keys`).
* optionally `reset_fields()` (the pipeline_state fields a step changes, so an auto-reset
  replaces only those), `position(state)` / `target_position(state)` (planar positions for
  evaluation paths and plots) and `world_outline(ax)` (obstacles for plots).
"""
from __future__ import annotations

import dataclasses
from typing import Optional

from brax.envs.base import Env

from jaxnav import spaces


@dataclasses.dataclass(frozen=True)
class TaskOutcomes:
    """How an episode of a task can end.

    events: (outcome, metric) pairs in priority order. An episode's outcome is the first
        event whose `state.metrics[metric]` is set on a step; on a step that sets several,
        the earlier pair wins.
    otherwise: the outcome of an episode that ends with none of the events (a time limit).
    goal: the outcome that means the task was solved (None: no such outcome).

    Navigation: events (success <- arrive, collision <- crash), otherwise timeout, goal
    success. Balance: events (fell <- fall), otherwise survived, goal survived.
    """
    events: tuple[tuple[str, str], ...]
    otherwise: str = "timeout"
    goal: Optional[str] = None

    def __post_init__(self):
        events = tuple((str(name), str(metric)) for name, metric in self.events)
        object.__setattr__(self, "events", events)
        names = [n for n, _ in events] + [self.otherwise]
        if len(set(names)) != len(names):
            raise ValueError(f"outcome names must be distinct, got {names}")
        if self.goal is not None and self.goal not in names:
            raise ValueError(f"goal outcome {self.goal!r} is not one of {names}")

    @property
    def names(self) -> tuple[str, ...]:
        """Every outcome, the events' first and `otherwise` last."""
        return tuple(n for n, _ in self.events) + (self.otherwise,)

    @property
    def event_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.events)

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(m for _, m in self.events)


NAVIGATION = TaskOutcomes(events=(("success", "arrive"), ("collision", "crash")), otherwise="timeout",
                          goal="success")
BALANCE = TaskOutcomes(events=(("fell", "fall"),), otherwise="survived", goal="survived")
# a brax Env that states nothing: every episode simply ends
UNDECLARED = TaskOutcomes(events=(), otherwise="ended")


class JaxnavEnv(Env):
    """Base class of jaxnav tasks (see the module docstring)."""

    outcomes: TaskOutcomes = UNDECLARED

    @property
    def observation_space(self) -> spaces.Space:
        raise NotImplementedError

    @property
    def action_space(self) -> spaces.Space:
        raise NotImplementedError

    @property
    def observation_size(self) -> int:
        return self.observation_space.size

    @property
    def action_size(self) -> int:
        return self.action_space.size

    @property
    def dt(self) -> float:
        raise NotImplementedError

    @property
    def episode_length(self) -> int:
        raise NotImplementedError

    @property
    def backend(self) -> str:
        return "jax"

    def reset_fields(self) -> Optional[tuple[str, ...]]:
        """Names of pipeline_state fields that `step` changes; None: all of them."""
        return None

    def position(self, state):
        """Planar (x, y) of the robot in a single env state, or None where the task has none."""
        return None

    def target_position(self, state):
        """Planar (x, y) of the current target, or None."""
        return None

    def world_outline(self, ax) -> bool:
        """Draw the obstacles top-down on a matplotlib axis; False where there is nothing to draw."""
        return False


def unwrapped(env) -> Env:
    """The env under any brax wrappers."""
    return getattr(env, "unwrapped", env)


def observation_space(env) -> spaces.Space:
    """The env's observation space; for a plain brax Env, an unbounded box of its observation_size."""
    space = getattr(env, "observation_space", None)
    if isinstance(space, (spaces.Box, spaces.Discrete)):
        return space
    return spaces.Box(-float("inf"), float("inf"), (int(env.observation_size),))


def action_space(env) -> spaces.Space:
    """The env's action space; for a plain brax Env, brax's convention: [-1, 1]^action_size."""
    space = getattr(env, "action_space", None)
    if isinstance(space, (spaces.Box, spaces.Discrete)):
        return space
    return spaces.Box(-1.0, 1.0, (int(env.action_size),))


def outcomes(env) -> TaskOutcomes:
    found = getattr(env, "outcomes", None)
    return found if isinstance(found, TaskOutcomes) else UNDECLARED


def episode_length(env) -> Optional[int]:
    """The task's episode length, or None where the env does not state one."""
    try:
        value = getattr(unwrapped(env), "episode_length", None)
    except NotImplementedError:
        return None
    return None if value is None else int(value)
