"""Replay on the device, jittable end to end: one `Transition` type, three kinds of buffer.

| module        | what                                                               |
|---------------|--------------------------------------------------------------------|
| `base`        | `Transition` (demos, replay and trainer), `Sampled`, the `Replay` bundle |
| `uniform`     | a ring buffer sampled uniformly                                     |
| `mixed`       | demonstrations beside the agent's ring, a fixed share of every batch |
| `prioritized` | prioritized replay, optionally with demonstrations in its first slots |
| `demos`       | `DemoConfig` and presets of the two ways to learn from demonstrations |

Every kind is a `Replay` bundle with one signature (init / add / sample / can_sample /
update_priorities / size), so the trainer has one path. `make(agent_cfg, demos, demo_cfg)`
picks the one a run needs.
"""
from __future__ import annotations

from typing import Optional

from jaxnav.replay import demos as demo_replay  # noqa: F401  (the config of replay with demonstrations)
from jaxnav.replay import mixed, prioritized, uniform  # noqa: F401
from jaxnav.replay.base import Replay, Sampled, Transition, as_transition, concatenate, prepare_demos
from jaxnav.replay.demos import DemoConfig
from jaxnav.replay.uniform import ReplayState


def make(agent_cfg, demos=None, demo_cfg: Optional[DemoConfig] = None, num_envs: int = 1) -> Replay:
    """The trainer's replay: uniform over `agent_cfg.buffer_size` transitions, or with `demos`
    the `demo_cfg` kind (default: mixed, half of every batch from the demonstrations).
    `agent_cfg.n_step` > 1 samples n-step returns of the agent's transitions (`num_envs`
    transitions per vector step; `uniform.nstep_gather`)."""
    n = int(getattr(agent_cfg, "n_step", 1))
    nkw = dict(n_step=n, stride=int(num_envs), gamma=float(agent_cfg.gamma)) if n > 1 else {}
    if demos is None:
        return uniform.make(agent_cfg.buffer_size, agent_cfg.batch_size, **nkw)
    return demo_replay.make(demo_cfg or DemoConfig(), agent_cfg.buffer_size, agent_cfg.batch_size, demos, **nkw)


__all__ = ["Transition", "Sampled", "Replay", "ReplayState", "DemoConfig", "make", "as_transition",
           "concatenate", "prepare_demos", "uniform", "mixed", "prioritized", "demo_replay"]
