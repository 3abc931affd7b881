"""A central pattern generator (CPG) for the SARAH-like biped: 3 agent values -> 6 joint targets.

The study's agent set 3 parameters of a CPG that produced the joint trajectories
(sarah_biped.md; its equations were not published). This one is ours.

Parameters p = (F, A, O), targets from the action a in [-1, 1]^3 (`mapping="stand"`, the
default: the centre of the action space, a = 0, stands still at the reward's best frequency):

    F* = f_c + (f_c if a[0] < 0 else f_max - f_c) a[0]
                                       oscillation frequency, Hz, in [0, f_max], piecewise linear
                                       with F*(0) = f_c (f_c 3 Hz, where the study's reward peaks;
                                       f_max 5 Hz; the reward pays the same for any F < 0.5)
    A* = max(a[1], 0)                  amplitude in [0, 1] (scales every oscillation below); every
                                       a[1] <= 0 stands still
    O* = o_max * a[2]                  hip pitch offset, rad, in [-o_max, o_max] (o_max 0.3): leans
                                       the legs under the body, the push-recovery lever

`mapping="linear"` (the first design): F* = f_max (a[0] + 1) / 2, A* = (a[1] + 1) / 2, O* as
above; there the centre a = 0 walks at A = 0.5, which topples this robot (a gait above A ~ 0.3
does), so a freshly initialised actor (outputs near 0) and its exploration noise fell within
about 30 steps and an agent had to learn to saturate a[1] at -1 before anything else. With
"stand" the actor starts at the standing action and learns to move away from it.

Each parameter converges to its target as a critically damped second-order system
(no overshoot, no jump in the joint targets when the agent's action jumps):

    p'' = w^2 (p* - p) - 2 w p'        w = `omega` rad/s (default 10: 90 % settled in 0.39 s)

integrated exactly over a control step dt for a target held constant during it, with
e = p - p*:  e(t) = (e0 + (e0' + w e0) t) exp(-w t),  e'(t) = (e0' - w (e0' + w e0) t) exp(-w t).

The phase advances with the frequency, phi <- phi + 2 pi F dt (wrapped to [0, 2 pi)), and the
joint targets are (s = sin phi, c = cos phi):

    hip pitch  L = O + A h s,           R = O - A h s            (legs swing in anti-phase, h 0.25 rad)
    leg length L = -A l max(s, 0),      R = -A l max(-s, 0)      (each leg shortens, i.e. steps,
                                                                  in its half of the cycle, l 0.06 m)
    abduction  L = R = A b c                                     (the body sways over the stance
                                                                  leg a quarter cycle ahead, b 0.08 rad)

clipped to the joint ranges. With A = 0 the robot stands (legs straight at nominal length)
whatever F is; O then pitches both hips together. The state is a pytree (`CPGState`) that
lives in the env's `state.info`.
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp


MAPPINGS = ("stand", "linear")


@dataclasses.dataclass(frozen=True)
class CPGConfig:
    f_max: float = 5.0          # Hz at a[0] = 1
    o_max: float = 0.3          # rad of hip offset at a[2] = +-1
    f_center: float = 3.0       # Hz at a[0] = 0 (mapping "stand")
    mapping: str = "stand"      # "stand" (a = 0 stands at f_center) or "linear" (the first design)
    omega: float = 10.0         # rad/s, the parameters' critically damped convergence rate
    hip_swing: float = 0.25     # rad of hip pitch swing at A = 1
    leg_lift: float = 0.06      # m of leg shortening at A = 1
    sway: float = 0.08          # rad of abduction sway at A = 1
    # joint ranges of models/robots/sarah.xml: abduction, hip pitch, leg slide
    abduction_range: tuple = (-0.35, 0.35)
    hip_range: tuple = (-0.6, 0.6)
    leg_range: tuple = (-0.10, 0.05)

    def __post_init__(self):
        if self.mapping not in MAPPINGS:
            raise ValueError(f"CPGConfig.mapping={self.mapping!r} is not valid: use one of {list(MAPPINGS)}")
        if not 0 < self.f_center < self.f_max:
            raise ValueError(f"CPGConfig.f_center must be in (0, f_max={self.f_max}), got {self.f_center}")
        for name in ("f_max", "omega"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CPGConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("o_max", "hip_swing", "leg_lift", "sway"):
            if getattr(self, name) < 0:
                raise ValueError(f"CPGConfig.{name} must be >= 0, got {getattr(self, name)}")


class CPGState(NamedTuple):
    params: jax.Array   # [3] current (F, A, O)
    rates: jax.Array    # [3] their time derivatives
    phase: jax.Array    # scalar, rad in [0, 2 pi)


def init() -> CPGState:
    """Standing still: F = A = O = 0, at rest, phase 0."""
    return CPGState(jnp.zeros(3), jnp.zeros(3), jnp.zeros(()))


def targets(cfg: CPGConfig, action) -> jax.Array:
    """(F*, A*, O*) for an action in [-1, 1]^3 (clipped)."""
    a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
    if cfg.mapping == "linear":
        return jnp.stack([cfg.f_max * 0.5 * (a[..., 0] + 1.0), 0.5 * (a[..., 1] + 1.0), cfg.o_max * a[..., 2]], -1)
    a0 = a[..., 0]
    freq = cfg.f_center + jnp.where(a0 < 0, cfg.f_center, cfg.f_max - cfg.f_center) * a0
    return jnp.stack([freq, jnp.maximum(a[..., 1], 0.0), cfg.o_max * a[..., 2]], -1)


def converge(p, v, target, omega: float, dt: float):
    """Exact step of p'' = w^2 (target - p) - 2 w p' over dt (target constant)."""
    e0 = p - target
    k = v + omega * e0
    decay = math.exp(-omega * dt)
    e = (e0 + k * dt) * decay
    return target + e, (v - omega * k * dt) * decay


def step(cfg: CPGConfig, st: CPGState, action, dt: float) -> CPGState:
    """Advance the CPG by one control step of dt seconds under `action`."""
    params, rates = converge(st.params, st.rates, targets(cfg, action), cfg.omega, dt)
    # a frequency below zero would run the phase backwards: the overshoot-free convergence
    # keeps F in [0, f_max] already; the clip guards float round-off
    freq = jnp.clip(params[0], 0.0, cfg.f_max)
    phase = jnp.mod(st.phase + 2.0 * jnp.pi * freq * dt, 2.0 * jnp.pi)
    return CPGState(params, rates, phase)


def joint_targets(cfg: CPGConfig, st: CPGState) -> jax.Array:
    """[6] targets in the model's actuator order: L abduction, L hip, L leg, R abduction, R hip, R leg."""
    _, amp, offset = st.params[0], jnp.clip(st.params[1], 0.0, 1.0), st.params[2]
    s, c = jnp.sin(st.phase), jnp.cos(st.phase)
    abd = amp * cfg.sway * c
    hip_l, hip_r = offset + amp * cfg.hip_swing * s, offset - amp * cfg.hip_swing * s
    leg_l, leg_r = -amp * cfg.leg_lift * jnp.maximum(s, 0.0), -amp * cfg.leg_lift * jnp.maximum(-s, 0.0)
    lo_a, hi_a = cfg.abduction_range
    lo_h, hi_h = cfg.hip_range
    lo_l, hi_l = cfg.leg_range
    return jnp.stack([jnp.clip(abd, lo_a, hi_a), jnp.clip(hip_l, lo_h, hi_h), jnp.clip(leg_l, lo_l, hi_l),
                      jnp.clip(abd, lo_a, hi_a), jnp.clip(hip_r, lo_h, hi_h), jnp.clip(leg_r, lo_l, hi_l)])
