"""Replay with demonstrations: the config of both ways and a mode-dispatching front.

Two ways to learn from demonstrations (algorithms.md, "Learning from demonstrations"),
chosen by `DemoConfig.mode`:

* ``"mixed"`` (Nair et al. 2018, RLPD; `jaxnav.replay.mixed`): the demonstrations sit in
  their own buffer and every batch takes a fixed share of them.
* ``"prioritized"`` (DDPGfD, Vecerik et al. 2017; the collision-avoidance study,
  hrse_corridor.md "Human experience"; `jaxnav.replay.prioritized`): one prioritized
  buffer whose first slots hold the demonstrations.

`make(cfg, capacity, batch_size, demos)` gives the trainer's `Replay` bundle. `state.size`
counts demonstrations too, so the trainer's ``size >= learning_starts`` reads as in the
study (one buffer that already holds the human data). With a prioritized bundle the
trainer passes the importance weights to the agent's update, sets priorities from its
per-sample TD errors and Q(s, pi(s)), and reports the importance-weighted mean Q (sum w Q /
sum w, w at the configured beta: with beta = 1 an estimate of the buffer's mean Q, as
uniform replay reports it).

The functions below take the config first and dispatch on the state's kind, for tests and
tools: ``init(cfg, example, agent_capacity, demos)``, ``add_batch(state, batch)``,
``sample(cfg, state, key, batch_size, step=0) -> (batch, Sampled)``,
``update_priorities(cfg, state, sampled, td_error, q_pi)``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

from jaxnav.replay import mixed, prioritized, uniform
from jaxnav.replay.base import Replay, Sampled, Transition, as_transition, prepare_demos  # noqa: F401
from jaxnav.replay.mixed import MixedState, demo_fraction  # noqa: F401
from jaxnav.replay.prioritized import PrioritizedState, priority_of, probabilities, with_priorities  # noqa: F401

MODES = ("mixed", "prioritized")
IS_NORMALISE = ("batch", "buffer")


@dataclass(frozen=True)
class DemoConfig:
    mode: str = "mixed"
    # mixed
    demo_fraction: float = 0.5  # share of every batch drawn from the demonstrations
    demo_fraction_end: Optional[float] = None  # linear anneal target (None: constant)
    anneal_updates: int = 0  # gradient updates over which f goes to demo_fraction_end
    # gradient updates on the demonstrations alone before the first env step (mixed only; the
    # anneal's clock starts after them)
    pretrain_updates: int = 0
    # prioritized (defaults: the study's values)
    alpha: float = 0.3  # P(i) ~ p_i^alpha
    beta: float = 1.0  # importance weights (N P(i))^-beta
    td_coef: float = 1.0  # p = td_coef (Q - y)^2
    q_coef: float = 0.2  #     + q_coef Q(s, pi(s))^2
    eps: float = 0.2  #     + eps
    demo_bonus: float = 0.4  #     + demo_bonus for demonstrations
    importance_weights: bool = True  # weight the critic loss by w_i
    is_normalise: str = "batch"  # divide w by its max over the batch or over the buffer

    def validate(self):
        if self.mode not in MODES:
            raise ValueError(f"unknown demo replay mode {self.mode!r}; known: {MODES}")
        for name in ("demo_fraction", "demo_fraction_end"):
            v = getattr(self, name)
            if v is not None and not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        if self.anneal_updates < 0:
            raise ValueError(f"anneal_updates must be >= 0, got {self.anneal_updates}")
        if self.demo_fraction_end is not None and self.anneal_updates == 0:
            raise ValueError("demo_fraction_end needs anneal_updates > 0")
        if self.pretrain_updates < 0:
            raise ValueError(f"pretrain_updates must be >= 0, got {self.pretrain_updates}")
        if self.pretrain_updates and self.mode != "mixed":
            raise ValueError(f"pretrain_updates needs the mixed demo replay (its demonstrations sit in their own "
                             f"buffer), not mode={self.mode!r}")
        if self.alpha < 0 or self.beta < 0:
            raise ValueError(f"alpha and beta must be >= 0, got {self.alpha}, {self.beta}")
        if self.eps <= 0:
            raise ValueError(f"eps must be > 0 (every transition stays sampleable), got {self.eps}")
        if self.td_coef < 0 or self.q_coef < 0 or self.demo_bonus < 0:
            raise ValueError("td_coef, q_coef and demo_bonus must be >= 0")
        if self.is_normalise not in IS_NORMALISE:
            raise ValueError(f"unknown is_normalise {self.is_normalise!r}; known: {IS_NORMALISE}")
        return self


PRESETS = {
    # RLPD-style symmetric sampling: half of every batch from the demonstrations.
    "mixed": DemoConfig(mode="mixed", demo_fraction=0.5),
    # Nair et al. 2018: 128 of every 1024 samples from the demo buffer; pair it
    # with the agent's Q-filtered behaviour cloning (agent config bc_weight > 0).
    "nair": DemoConfig(mode="mixed", demo_fraction=128 / 1024),
    # The collision-avoidance study (hrse_corridor.md): one prioritized buffer,
    # p = (Q - y)^2 + 0.2 Q(s, pi(s))^2 + 0.2 (+ 0.4 for human transitions),
    # P ~ p^0.3, importance weights with beta = 1, no behaviour cloning.
    "hrse": DemoConfig(mode="prioritized", alpha=0.3, beta=1.0, td_coef=1.0, q_coef=0.2,
                       eps=0.2, demo_bonus=0.4, importance_weights=True),
}


def make_config(preset: str = "hrse", **overrides) -> DemoConfig:
    if preset not in PRESETS:
        raise ValueError(f"unknown demo replay preset {preset!r}; known: {sorted(PRESETS)}")
    return dataclasses.replace(PRESETS[preset], **overrides).validate()


def samples_n_step(mode: str) -> bool:
    """Whether demo replay `mode` can serve n-step returns (n_step > 1); the others sample 1-step
    transitions only (the study's prioritized buffer)."""
    return mode == "mixed"


def make(cfg: DemoConfig, capacity: int, batch_size: int, demos, n_step: int = 1, stride: int = 1,
         gamma: float = 0.99) -> Replay:
    """The replay bundle of `cfg.mode` holding `demos` (checked against the example at `init`);
    `n_step` > 1 (n-step returns of the agent's samples) only with the mixed mode."""
    cfg.validate()
    if capacity <= 0:
        raise ValueError(f"agent replay capacity must be > 0, got {capacity}")
    demos = as_transition(demos)
    if n_step > 1 and not samples_n_step(cfg.mode):
        raise ValueError(f"n_step={n_step} needs uniform or mixed replay; demo replay mode {cfg.mode!r} "
                         "samples 1-step transitions only (use n_step=1 or mode 'mixed')")
    if cfg.mode == "mixed":
        return mixed.make(cfg, capacity, batch_size, demos, n_step, stride, gamma)
    return prioritized.make(cfg, capacity, batch_size, demos)


def init(cfg: DemoConfig, example: Transition, agent_capacity: int, demos):
    """`example`: ONE transition (no batch dim, shapes and dtypes only);
    `demos`: a batch of demonstration transitions (e.g. `jaxnav.demos.load`'s)."""
    return make(cfg, agent_capacity, 1, demos).init(example)


def capacity_of(state) -> int:
    if isinstance(state, MixedState):
        return uniform.capacity_of(state.agent) + uniform.capacity_of(state.demo)
    return state.priority.shape[0]


def add_batch(state, batch: Transition):
    """Insert the agent's transitions; the oldest agent entries are overwritten, demonstrations never."""
    if isinstance(state, MixedState):
        return mixed.add_batch(state, batch)
    return prioritized.add_batch(state, batch)


def sample(cfg: DemoConfig, state, key, batch_size: int, step=0):
    """A batch and its `Sampled` bookkeeping. Mixed: exactly round(demo_fraction(step) * batch_size)
    demonstrations (all of the batch while the agent buffer is empty), uniform within each buffer.
    Prioritized: i.i.d. with P(i) ~ p_i^alpha over every valid slot."""
    if isinstance(state, MixedState):
        return mixed.sample(cfg, state, key, batch_size, step)
    return prioritized.sample(cfg, state, key, batch_size, step)


def update_priorities(cfg: DemoConfig, state, sampled: Sampled, td_error, q_pi):
    """Prioritized: set the sampled slots' priorities. Mixed: unchanged."""
    if isinstance(state, MixedState):
        return state
    return prioritized.update_priorities(cfg, state, sampled, td_error, q_pi)
