"""Replay with demonstrations, on the device and jittable end to end.

Two ways to learn from demonstrations (algorithms.md, "Learning from
demonstrations"), chosen by `DemoConfig.mode`:

* ``"mixed"`` (Nair et al. 2018, RLPD): the demonstrations sit in their own
  buffer, written once and never overwritten; every batch takes exactly
  ``round(f * batch_size)`` samples from it and the rest from the agent's ring
  buffer (`jaxnav.replay`). ``f`` is ``demo_fraction`` (default 0.5, RLPD's
  symmetric sampling), optionally annealed linearly to ``demo_fraction_end``
  over ``anneal_updates`` gradient updates. While the agent's buffer is still
  empty the whole batch comes from the demonstrations.
* ``"prioritized"`` (DDPGfD, Vecerik et al. 2017; the collision-avoidance
  study, hrse_corridor.md "Human experience"): one prioritized buffer whose
  first ``n_demo`` slots hold the demonstrations (never overwritten) and whose
  other slots are the agent's ring. Sampling probability P(i) ~ p_i^alpha
  (alpha 0.3), importance weights w_i = (N P(i))^-beta (beta 1) divided by
  their max (over the batch, PER's Algorithm 1, or over the buffer with
  ``is_normalise="buffer"``). After each update the sampled entries get
  priority ``td_coef * (Q - y)^2 + q_coef * Q(s, pi(s))^2 + eps`` plus
  ``demo_bonus`` for demonstrations (0.2, 0.2 and 0.4 in the study); new
  agent transitions enter at the largest priority seen so far, demonstrations
  at it too (plus the bonus) before their first update. Priorities are in the
  critic's own units (rewards times the agent's ``reward_scale``).

API (all pure, all jittable; `cfg` static):

    init(cfg, example, agent_capacity, demos)      -> state
    add_batch(state, batch)                         -> state   (agent transitions)
    sample(cfg, state, key, batch_size, step=0)     -> (batch, Sampled(index, is_demo, weight))
    update_priorities(cfg, state, sampled, td_error, q_pi) -> state  (prioritized only)
    demo_fraction(cfg, step)                        -> scalar (mixed mode's f at `step` updates)
    update_step(cfg, algo, acfg, agent, state, key) -> (agent, state, info)  one trainer update

`state.size` is the number of valid transitions, demonstrations included, so
the trainer's ``size >= learning_starts`` reads as in the study (one buffer
that already holds the human data). `update_step` calls the agent's
``update(..., weights=, demo_mask=, per_sample=)``: importance weights on the
critic loss (prioritized mode), the demo mask for the agent's optional
Q-filtered behaviour cloning (``bc_weight`` in the agent's config), and the
per-sample TD errors and Q(s, pi(s)) for the priorities. In prioritized mode
its `q_mean` is importance-weighted (sum w Q / sum w, w at the configured
beta), so with beta = 1 it estimates the buffer's mean Q like uniform replay's.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import replay
from jaxnav.replay import ReplayState, Transition

PyTree = Any
MODES = ("mixed", "prioritized")
IS_NORMALISE = ("batch", "buffer")


@dataclass(frozen=True)
class DemoConfig:
    mode: str = "mixed"
    # mixed
    demo_fraction: float = 0.5  # share of every batch drawn from the demonstrations
    demo_fraction_end: Optional[float] = None  # linear anneal target (None: constant)
    anneal_updates: int = 0  # gradient updates over which f goes to demo_fraction_end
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


# ---------------------------------------------------------------------------
# States

class MixedState(NamedTuple):
    agent: ReplayState  # the agent's ring buffer
    demo: ReplayState  # the demonstrations, full, never written again
    size: jax.Array  # int32: valid transitions, demonstrations included


class PrioritizedState(NamedTuple):
    data: PyTree  # leading dim n_demo + agent capacity; [0, n_demo) are the demonstrations
    priority: jax.Array  # [capacity] float32 raw priority p_i (0 for empty slots)
    powered: jax.Array  # [capacity] float32 p_i^alpha, kept in step with `priority` (0 for empty)
    pos: jax.Array  # int32: next agent write offset in [0, agent capacity)
    size: jax.Array  # int32: valid transitions, demonstrations included
    n_demo: jax.Array  # int32
    max_priority: jax.Array  # float32: largest priority set so far (new entries get it)
    max_powered: jax.Array  # float32: max_priority^alpha


class Sampled(NamedTuple):
    index: jax.Array  # [B] int32: slot of each sample (mixed: into its own buffer)
    is_demo: jax.Array  # [B] float32 0/1
    weight: jax.Array  # [B] float32 importance weight (1 in mixed mode)


def _as_transition(demos) -> Transition:
    if isinstance(demos, Transition):
        return demos
    fields = Transition._fields
    if hasattr(demos, "_fields") and tuple(demos._fields) == fields:
        return Transition(*demos)
    if isinstance(demos, dict):
        return Transition(**{k: demos[k] for k in fields})
    raise TypeError(f"demos must be a Transition-like tuple with fields {fields}, got {type(demos)}")


def _check_demos(example, demos: Transition) -> int:
    n = int(np.shape(demos.reward)[0])
    if n == 0:
        raise ValueError("no demonstration transitions given")
    ex, dm = jax.tree.leaves(example), jax.tree.leaves(demos)
    for name, e, d in zip(Transition._fields, ex, dm):
        if tuple(np.shape(d)) != (n, *np.shape(e)):
            raise ValueError(f"demonstration field {name!r} has shape {tuple(np.shape(d))}, "
                             f"expected {(n, *np.shape(e))}")
    return n


def init(cfg: DemoConfig, example: Transition, agent_capacity: int, demos) -> PyTree:
    """`example`: ONE transition (no batch dim, shapes and dtypes only);
    `demos`: a batch of demonstration transitions (e.g. `jaxnav.demos.load`'s)."""
    cfg.validate()
    demos = _as_transition(demos)
    n = _check_demos(example, demos)
    if agent_capacity <= 0:
        raise ValueError(f"agent replay capacity must be > 0, got {agent_capacity}")
    demos = jax.tree.map(lambda e, d: jnp.asarray(d, jnp.asarray(e).dtype), example, demos)
    if cfg.mode == "mixed":
        dbuf = replay.add_batch(replay.init(example, n), demos)
        abuf = replay.init(example, agent_capacity)
        return MixedState(abuf, dbuf, jnp.asarray(n, jnp.int32))
    cap = n + agent_capacity
    data = jax.tree.map(lambda e: jnp.zeros((cap, *jnp.shape(e)), jnp.asarray(e).dtype), example)
    data = jax.tree.map(lambda d, b: d.at[:n].set(b), data, demos)
    priority = jnp.zeros((cap,), jnp.float32).at[:n].set(1.0 + cfg.demo_bonus)
    powered = jnp.where(priority > 0, jnp.power(priority, cfg.alpha), 0.0)
    return PrioritizedState(data, priority, powered, jnp.zeros((), jnp.int32), jnp.asarray(n, jnp.int32),
                            jnp.asarray(n, jnp.int32), jnp.ones((), jnp.float32), jnp.ones((), jnp.float32))


def capacity_of(state) -> int:
    if isinstance(state, MixedState):
        return replay.capacity_of(state.agent) + replay.capacity_of(state.demo)
    return state.priority.shape[0]


def add_batch(state, batch: Transition):
    """Insert the agent's transitions (leading dim n <= agent capacity); the
    oldest agent entries are overwritten, demonstrations never."""
    if isinstance(state, MixedState):
        agent = replay.add_batch(state.agent, batch)
        return state._replace(agent=agent, size=agent.size + state.demo.size)
    cap = state.priority.shape[0]
    n = jax.tree.leaves(batch)[0].shape[0]
    agent_cap = cap - state.n_demo
    # static check where the demo count is concrete (outside jit)
    try:
        concrete = int(agent_cap)
    except Exception:  # noqa: BLE001  traced (inside jit): the trainer checked it already
        concrete = None
    if concrete is not None and n > concrete:
        raise ValueError(f"cannot insert {n} transitions into an agent buffer of capacity "
                         f"{concrete}")
    off = (state.pos + jnp.arange(n, dtype=jnp.int32)) % agent_cap
    idx = state.n_demo + off
    data = jax.tree.map(lambda d, b: d.at[idx].set(b.astype(d.dtype)), state.data, batch)
    priority = state.priority.at[idx].set(state.max_priority)
    powered = state.powered.at[idx].set(state.max_powered)
    size = jnp.minimum(state.size + n, cap)
    return state._replace(data=data, priority=priority, powered=powered,
                          pos=(state.pos + n) % agent_cap, size=size)


def demo_fraction(cfg: DemoConfig, step) -> jax.Array:
    """Mixed mode's demo share after `step` gradient updates (linear anneal)."""
    f0 = jnp.asarray(cfg.demo_fraction, jnp.float32)
    if cfg.demo_fraction_end is None or cfg.anneal_updates == 0:
        return f0
    t = jnp.clip(jnp.asarray(step, jnp.float32) / cfg.anneal_updates, 0.0, 1.0)
    return f0 + (cfg.demo_fraction_end - cfg.demo_fraction) * t


def probabilities(cfg: DemoConfig, state: PrioritizedState) -> jax.Array:
    """P(i) = p_i^alpha / sum_j p_j^alpha over the valid slots (empty slots 0)."""
    pa = _powered(cfg, state)
    return pa / jnp.sum(pa)


def _powered(cfg, state):
    # kept up to date on every write: no power over the whole buffer per sample
    return state.powered


def with_priorities(cfg: DemoConfig, state: PrioritizedState, priority) -> PrioritizedState:
    """Set every valid slot's raw priority (empty slots stay 0); for tests and tools."""
    valid = jnp.arange(state.priority.shape[0]) < state.size
    p = jnp.where(valid, jnp.asarray(priority, jnp.float32), 0.0)
    powered = jnp.where(p > 0, jnp.power(jnp.maximum(p, 1e-12), cfg.alpha), 0.0)
    mx = jnp.maximum(state.max_priority, jnp.max(p))
    return state._replace(priority=p, powered=powered, max_priority=mx,
                          max_powered=jnp.power(mx, cfg.alpha))


def _sample_index(key, weights, batch_size):
    """i.i.d. draws with P(i) ~ weights[i] by inverse CDF in two levels (blocks
    of ~sqrt(capacity)), so float32 partial sums stay accurate for 1e6 slots."""
    cap = weights.shape[0]
    bs = max(1, int(math.ceil(math.sqrt(cap))))
    nb = int(math.ceil(cap / bs))
    w = jnp.pad(weights, (0, nb * bs - cap)).reshape(nb, bs)
    block_cdf = jnp.cumsum(jnp.sum(w, axis=1))
    k1, k2 = jax.random.split(key)
    u = jax.random.uniform(k1, (batch_size,)) * block_cdf[-1]
    # side="right": the first block whose cumulative sum exceeds u, which is never
    # empty; u == total (float rounding) is clipped to the last non-empty block
    b = jnp.minimum(jnp.searchsorted(block_cdf, u, side="right"),
                    jnp.argmax(block_cdf >= block_cdf[-1]))
    rows = w[b]  # [B, bs]
    row_cdf = jnp.cumsum(rows, axis=1)
    v = jax.random.uniform(k2, (batch_size,)) * row_cdf[:, -1]
    j = jax.vmap(lambda c, x: jnp.searchsorted(c, x, side="right"))(row_cdf, v)
    j = jnp.minimum(j, jnp.argmax(row_cdf >= row_cdf[:, -1:], axis=1))
    return (b * bs + j).astype(jnp.int32)


def sample(cfg: DemoConfig, state, key, batch_size: int, step=0):
    """A batch (`Transition`) and its `Sampled` bookkeeping. Mixed: exactly
    round(demo_fraction(step) * batch_size) demonstrations (all of the batch
    while the agent buffer is empty), uniform within each buffer. Prioritized:
    i.i.d. with P(i) ~ p_i^alpha over every valid slot."""
    if isinstance(state, MixedState):
        kd, ka = jax.random.split(key)
        f = jnp.where(state.agent.size > 0, demo_fraction(cfg, step), 1.0)
        n_demo = jnp.round(f * batch_size).astype(jnp.int32)
        i_d = jax.random.randint(kd, (batch_size,), 0, jnp.maximum(state.demo.size, 1))
        i_a = jax.random.randint(ka, (batch_size,), 0, jnp.maximum(state.agent.size, 1))
        is_demo = jnp.arange(batch_size) < n_demo
        batch = jax.tree.map(
            lambda d, a: jnp.where(is_demo.reshape((-1,) + (1,) * (d.ndim - 1)), d[i_d], a[i_a]),
            state.demo.data, state.agent.data)
        idx = jnp.where(is_demo, i_d, i_a).astype(jnp.int32)
        return batch, Sampled(idx, is_demo.astype(jnp.float32), jnp.ones((batch_size,), jnp.float32))
    pa = _powered(cfg, state)
    idx = _sample_index(key, pa, batch_size)
    prob = pa[idx] / jnp.sum(pa)
    n = state.size.astype(jnp.float32)
    w = jnp.power(n * prob, -cfg.beta)
    if cfg.is_normalise == "batch":
        w = w / jnp.max(w)
    else:
        p_min = jnp.min(jnp.where(pa > 0, pa, jnp.inf)) / jnp.sum(pa)
        w = w / jnp.power(n * p_min, -cfg.beta)
    batch = jax.tree.map(lambda d: d[idx], state.data)
    is_demo = (idx < state.n_demo).astype(jnp.float32)
    return batch, Sampled(idx, is_demo, w.astype(jnp.float32))


def priority_of(cfg: DemoConfig, td_error, q_pi, is_demo):
    """The study's priority: td (Q - y)^2 + q Q(s, pi(s))^2 + eps (+ bonus if demo)."""
    return (cfg.td_coef * jnp.square(td_error) + cfg.q_coef * jnp.square(q_pi) + cfg.eps
            + cfg.demo_bonus * is_demo)


def update_priorities(cfg: DemoConfig, state, sampled: Sampled, td_error, q_pi):
    """Prioritized mode: set the sampled slots' priorities (a slot drawn twice
    keeps one of its values). Mixed mode: unchanged."""
    if isinstance(state, MixedState):
        return state
    p = priority_of(cfg, td_error, q_pi, sampled.is_demo).astype(jnp.float32)
    p = jnp.where(jnp.isfinite(p), p, state.max_priority)
    priority = state.priority.at[sampled.index].set(p)
    powered = state.powered.at[sampled.index].set(jnp.power(p, cfg.alpha))
    mx = jnp.maximum(state.max_priority, jnp.max(p))
    return state._replace(priority=priority, powered=powered, max_priority=mx,
                          max_powered=jnp.power(mx, cfg.alpha))


def update_step(cfg: DemoConfig, algo, acfg, agent, state, key):
    """One gradient update from the demo-augmented replay: sample, update the
    agent (importance weights, demo mask, per-sample outputs), set priorities.
    Returns (agent, state, info) with scalar info, `demo_frac` (the batch's
    demonstration share) included."""
    k_s, k_u = jax.random.split(key)
    batch, smp = sample(cfg, state, k_s, acfg.batch_size, agent.updates)
    prioritized = cfg.mode == "prioritized"
    weights = smp.weight if prioritized and cfg.importance_weights else None
    agent, info = algo.update(acfg, agent, batch, k_u, weights=weights, demo_mask=smp.is_demo,
                              per_sample=prioritized)
    info = dict(info)
    if prioritized:
        state = update_priorities(cfg, state, smp, info.pop("td_error"), info.pop("q_pi"))
        # prioritized batches over-sample large |Q|: report the self-normalised
        # importance-weighted mean, an estimate of the buffer's mean Q as uniform
        # replay reports it (exactly so in expectation at beta = 1)
        w = smp.weight
        info["q_mean"] = jnp.sum(w * info.pop("q_sa")) / jnp.sum(w) / acfg.reward_scale
    info["demo_frac"] = jnp.mean(smp.is_demo)
    return agent, state, info


def updates(cfg: DemoConfig, algo, acfg, agent, state, key, ready):
    """The trainer's burst: `acfg.updates_per_step` `update_step`s when `ready`
    (a traced bool), else nothing; info averaged over the burst (zeros when skipped)."""
    def run(args):
        def one(c, k):
            a, s, info = update_step(cfg, algo, acfg, c[0], c[1], k)
            return (a, s), info

        (a, s), info = jax.lax.scan(one, args, jax.random.split(key, acfg.updates_per_step))
        return a, s, jax.tree.map(jnp.mean, info)

    shapes = jax.eval_shape(run, (agent, state))[2]

    def skip(args):
        return args[0], args[1], jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

    return jax.lax.cond(ready, run, skip, (agent, state))
