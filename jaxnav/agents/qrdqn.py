"""QR-DQN (Dabney et al. 2018): DQN with N quantiles of the return per action.

Everything but the head and the loss is `jaxnav.agents.dqn` (exploration, target copies,
Double-DQN choice, presets' schedule fields). The network outputs [n_actions, N] quantiles
at the midpoints tau_i = (i + 0.5) / N; Q(s, a) is their mean, which picks the greedy and
the bootstrap action a' (from the target net, as sb3-contrib does). The loss is the
quantile Huber loss with kappa = 1, written as sb3-contrib's `quantile_huber_loss`::

    T_j = r + gamma (1 - terminated) theta'_j(s', a')          (target quantiles, j = 1..N)
    u_ij = T_j - theta_i(s, a)
    rho_ij = |tau_i - 1{u_ij < 0}| * huber_kappa(u_ij) / kappa
    loss = mean over batch and j of sum over i of rho_ij

Presets: ``sb3`` (sb3-contrib's QR-DQN defaults: lr 5e-5, Adam eps 0.01 / batch, buffer 1e6,
learning_starts 100, batch 32, gamma 0.99, train every 4 steps, one gradient step, target
copied every 10k steps, epsilon 1.0 -> 0.01 over the first 0.5 % of training (an experiment
sets `exploration_steps`), 200 quantiles, 64-64 MLP, gradient norm clip 10), ``robotis``
(the ROBOTIS DQN settings with a quantile head), ``robotis-fast`` and ``robotis-sb3like`` (DQN's, with a quantile head),
``parallel`` (as DQN's) and ``reward-shaping-fast`` (DQN's, 25 quantiles).
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxnav import optim, spaces
from jaxnav.agents import base, dqn
from jaxnav.agents.dqn import (AgentState, act, bootstrap_params, metrics, next_action, observe, policy,  # noqa: F401
                               sync_target, warmup_action)
from jaxnav.replay import Transition

NAME = "qrdqn"
ACTION_SPACE = spaces.Discrete
INFO_KEYS = dqn.INFO_KEYS
INFO_WEIGHTS: dict = {}


@dataclass(frozen=True)
class QRDQNConfig(dqn.DQNConfig):
    n_quantiles: int = 200
    kappa: float = 1.0

    def validate(self):
        dqn.DQNConfig.validate(self)
        if self.n_quantiles < 1:
            raise ValueError(f"n_quantiles must be >= 1, got {self.n_quantiles}")
        if not self.kappa > 0:
            raise ValueError(f"kappa must be > 0, got {self.kappa}")
        return self


SB3_CONTRIB = dict(dqn.SB3, lr=5e-5, adam_eps=0.01 / 32, exploration_steps=5_000, eps_end=0.01, n_quantiles=200)
PRESETS = {"sb3": QRDQNConfig(**SB3_CONTRIB),
           "robotis": QRDQNConfig(**{**dqn.ROBOTIS, "loss_scale": 1.0}),
           "robotis-fast": QRDQNConfig(**{**dqn.ROBOTIS_FAST, "loss_scale": 1.0}),
           "robotis-sb3like": QRDQNConfig(**dqn.ROBOTIS_SB3LIKE),
           "parallel": QRDQNConfig(**{**dqn.PARALLEL, "n_quantiles": 50}),
           "reward-shaping-fast": QRDQNConfig(**{**dqn.REWARD_SHAPING_FAST, "n_quantiles": 25})}


def make_config(preset: str, **overrides) -> QRDQNConfig:
    return base.make_config(PRESETS, "QR-DQN", preset, overrides)


def check_spaces(obs_space, action_space) -> None:
    dqn.check_spaces(obs_space, action_space, NAME)


def init(cfg, key, obs_space, action_space, num_envs: int) -> AgentState:
    check_spaces(obs_space, action_space)
    return dqn.init(cfg, key, obs_space, action_space, num_envs)


def taus(n: int) -> jax.Array:
    return (jnp.arange(n, dtype=jnp.float32) + 0.5) / n


def quantile_huber_loss_dense(current, target, kappa: float = 1.0):
    """current [B, N] quantiles of Q(s, a), target [B, N'] -> per-sample loss [B] (summed over
    the current quantiles, averaged over the target ones), the pairwise [B, N, N'] way."""
    u = target[:, None, :] - current[:, :, None]                     # [B, N, N']
    a = jnp.abs(u)
    m = jnp.minimum(a, kappa)
    huber = 0.5 * m * m + kappa * (a - m)                            # = Huber_kappa(u), fewer ops than a where
    tau = taus(current.shape[1])[None, :, None]
    weight = jnp.where(jax.lax.stop_gradient(u) < 0, 1.0 - tau, tau)  # = |tau - 1{u < 0}|
    return jnp.mean(jnp.sum(weight * huber, axis=1), axis=-1) / kappa


DENSE_MAX_PAIRS = 100 * 100   # up to this many (i, j) pairs per sample the dense form is as fast on CPU


def quantile_huber_loss(current, target, kappa: float = 1.0):
    """`quantile_huber_loss_dense` for few quantiles, `quantile_huber_loss_sorted` for many (the
    same values; forward + gradient at B 32: N 200: 16.4 -> 4.0 ms, N 50: dense 0.71, sorted 0.91 ms)."""
    if current.shape[1] * target.shape[1] <= DENSE_MAX_PAIRS:
        return quantile_huber_loss_dense(current, target, kappa)
    return quantile_huber_loss_sorted(current, target, kappa)


def quantile_huber_loss_sorted(current, target, kappa: float = 1.0):
    """The same loss as `quantile_huber_loss_dense` (the target is a constant: stop-gradient), in
    O(B N log N) rather than O(B N N'): sort the target quantiles once; for each current quantile
    theta_i the targets split into four runs by T_j < theta_i - kappa, < theta_i, <= theta_i + kappa
    (binary searches), where Huber is linear or quadratic in T_j, so each run's sum comes from
    prefix sums of T_j and T_j^2. Centred on the per-sample target mean (float32 cancellation).
    The dense [B, N, N'] tensor is what made a QR-DQN update (B 32, N 200) 70x DQN's on this CPU."""
    n_t = target.shape[1]
    target = jax.lax.stop_gradient(target)
    shift = jnp.mean(target, axis=1, keepdims=True)
    ts = jnp.sort(target - shift, axis=1)                                        # [B, N']
    th = current - shift                                                          # [B, N]
    zero = jnp.zeros_like(ts[:, :1])
    s1 = jnp.concatenate([zero, jnp.cumsum(ts, 1)], 1)                            # [B, N' + 1]
    s2 = jnp.concatenate([zero, jnp.cumsum(ts * ts, 1)], 1)
    q = jax.lax.stop_gradient(th)
    left = jax.vmap(lambda row, v: jnp.searchsorted(row, v, side="left"))
    right = jax.vmap(lambda row, v: jnp.searchsorted(row, v, side="right"))
    ia, ib, ic = left(ts, q - kappa), left(ts, q), right(ts, q + kappa)          # counts below each bound
    at = lambda x, i: jnp.take_along_axis(x, i, 1)                                # noqa: E731
    na, nb, nc = (i.astype(th.dtype) for i in (ia, ib, ic))
    s1a, s1b, s1c, s2a, s2b, s2c = at(s1, ia), at(s1, ib), at(s1, ic), at(s2, ia), at(s2, ib), at(s2, ic)

    def sq(s2_, s1_, n_):   # sum over a run of 0.5 (T_j - theta)^2
        return 0.5 * (s2_ - 2.0 * th * s1_ + n_ * th * th)

    n_d = n_t - nc
    below = kappa * (na * th - s1a) - 0.5 * kappa * kappa * na + sq(s2b - s2a, s1b - s1a, nb - na)   # u < 0
    above = sq(s2c - s2b, s1c - s1b, nc - nb) + kappa * ((s1[:, -1:] - s1c) - n_d * th) - 0.5 * kappa * kappa * n_d
    tau = taus(current.shape[1])[None]
    return jnp.sum((1.0 - tau) * below + tau * above, axis=1) / n_t / kappa


def _quantiles(cfg, params, obs, net=None, dropout_key=None):
    return dqn.q_network(cfg, params, obs.shape[-1], net).apply(params, obs, dropout_key)   # [B, A, N]


def target_quantiles(cfg, st: AgentState, batch: Transition, discount=None, net=None):
    tp = bootstrap_params(cfg, st)
    a_next = next_action(cfg, st, batch.next_obs, tp, net)
    theta = _quantiles(cfg, tp, batch.next_obs, net)
    theta = jnp.take_along_axis(theta, a_next[:, None, None], 1)[:, 0]          # [B, N]
    gamma = cfg.gamma if discount is None else discount[:, None]
    if cfg.value_rescale:   # quantiles commute with the monotonic h: the net holds h(quantiles)
        theta = dqn.h_inv(theta)
    y = batch.reward[:, None] * cfg.reward_scale + gamma * (1.0 - batch.terminated[:, None]) * theta
    if cfg.value_rescale:
        y = dqn.h(y)
    return jax.lax.stop_gradient(y)


def update(cfg: QRDQNConfig, st: AgentState, batch: Transition, key, weights=None, demo_mask=None,
           per_sample: bool = False, discount=None, net=None):
    net = dqn.q_network(cfg, st.q, batch.obs.shape[-1], net)
    st = sync_target(cfg, st)
    target = target_quantiles(cfg, st, batch, discount, net)
    drop_key = key if cfg.dropout > 0 else None
    action = batch.action.astype(jnp.int32)

    def loss_fn(params):
        theta = _quantiles(cfg, params, batch.obs, net, drop_key)
        cur = jnp.take_along_axis(theta, action[:, None, None], 1)[:, 0]
        per = cfg.loss_scale * quantile_huber_loss(cur, target, cfg.kappa)
        loss = jnp.mean(per) if weights is None else jnp.mean(weights * per)
        if cfg.demo_margin_weight > 0 and demo_mask is not None:   # DQfD's margin on the mean over quantiles
            loss = loss + cfg.demo_margin_weight * dqn.margin_loss(cfg, jnp.mean(theta, -1), action, demo_mask)
        return loss, (theta, cur)

    (loss, (theta, cur)), grads = jax.value_and_grad(loss_fn, has_aux=True)(st.q)
    upd, opt = dqn.optimiser(cfg).update(grads, st.opt, st.q)
    upd = jax.tree.map(lambda u: u * dqn.lr_factor(cfg, st), upd)
    st = st._replace(q=optim.apply_updates(st.q, upd), opt=opt, updates=st.updates + 1)
    q = jnp.mean(theta, -1)
    q_sa = jnp.mean(cur, -1)
    info = {"loss": loss, "q_mean": jnp.mean(q_sa) / cfg.reward_scale,
            "q_max": jnp.mean(jnp.max(q, -1)) / cfg.reward_scale}
    if per_sample:
        info.update(td_error=jax.lax.stop_gradient(q_sa - jnp.mean(target, -1)),
                    q_sa=jax.lax.stop_gradient(q_sa), q_pi=jax.lax.stop_gradient(jnp.max(q, -1)))
    return st, info


def build(cfg: QRDQNConfig, obs_space, action_space) -> base.AgentFns:
    """QR-DQN built once for these spaces (`jaxnav.agents.make`)."""
    check_spaces(obs_space, action_space)
    return dqn.bundle(sys.modules[__name__], cfg, obs_space, action_space)
