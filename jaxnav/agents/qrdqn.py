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
(the ROBOTIS DQN settings with a quantile head), ``robotis-fast`` (DQN's, with a quantile head)
and ``parallel`` (as DQN's).
"""
from __future__ import annotations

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
           "parallel": QRDQNConfig(**{**dqn.PARALLEL, "n_quantiles": 50})}


def make_config(preset: str, **overrides) -> QRDQNConfig:
    return base.make_config(PRESETS, "QR-DQN", preset, overrides)


def check_spaces(obs_space, action_space) -> None:
    dqn.check_spaces(obs_space, action_space, NAME)


def init(cfg, key, obs_space, action_space, num_envs: int) -> AgentState:
    check_spaces(obs_space, action_space)
    return dqn.init(cfg, key, obs_space, action_space, num_envs)


def taus(n: int) -> jax.Array:
    return (jnp.arange(n, dtype=jnp.float32) + 0.5) / n


def quantile_huber_loss(current, target, kappa: float = 1.0):
    """current [B, N] quantiles of Q(s, a), target [B, N'] -> per-sample loss [B] (summed over
    the current quantiles, averaged over the target ones)."""
    u = target[:, None, :] - current[:, :, None]                     # [B, N, N']
    a = jnp.abs(u)
    m = jnp.minimum(a, kappa)
    huber = 0.5 * m * m + kappa * (a - m)                            # = Huber_kappa(u), fewer ops than a where
    tau = taus(current.shape[1])[None, :, None]
    weight = jnp.where(jax.lax.stop_gradient(u) < 0, 1.0 - tau, tau)  # = |tau - 1{u < 0}|
    # on this CPU the [B, N, N'] tensor is what a QR-DQN update costs (13 ms at 32 x 200 x 200, 70x DQN's update)
    return jnp.mean(jnp.sum(weight * huber, axis=1), axis=-1) / kappa


def _quantiles(cfg, params, obs, n_actions, dropout_key=None):
    return dqn.network(cfg, obs.shape[-1], n_actions).apply(params, obs, dropout_key)   # [B, A, N]


def target_quantiles(cfg, st: AgentState, batch: Transition):
    tp = bootstrap_params(cfg, st)
    n_act = st.n_actions.shape[-1]
    a_next = next_action(cfg, st, batch.next_obs, tp)
    theta = _quantiles(cfg, tp, batch.next_obs, n_act)
    theta = jnp.take_along_axis(theta, a_next[:, None, None], 1)[:, 0]          # [B, N]
    y = batch.reward[:, None] * cfg.reward_scale + cfg.gamma * (1.0 - batch.terminated[:, None]) * theta
    return jax.lax.stop_gradient(y)


def update(cfg: QRDQNConfig, st: AgentState, batch: Transition, key, weights=None, demo_mask=None,
           per_sample: bool = False):
    st = sync_target(cfg, st)
    target = target_quantiles(cfg, st, batch)
    n_act = st.n_actions.shape[-1]
    drop_key = key if cfg.dropout > 0 else None
    action = batch.action.astype(jnp.int32)

    def loss_fn(params):
        theta = _quantiles(cfg, params, batch.obs, n_act, drop_key)
        cur = jnp.take_along_axis(theta, action[:, None, None], 1)[:, 0]
        per = cfg.loss_scale * quantile_huber_loss(cur, target, cfg.kappa)
        return (jnp.mean(per) if weights is None else jnp.mean(weights * per)), (theta, cur)

    (loss, (theta, cur)), grads = jax.value_and_grad(loss_fn, has_aux=True)(st.q)
    upd, opt = dqn.optimiser(cfg).update(grads, st.opt, st.q)
    st = st._replace(q=optim.apply_updates(st.q, upd), opt=opt, updates=st.updates + 1)
    q = jnp.mean(theta, -1)
    q_sa = jnp.mean(cur, -1)
    info = {"loss": loss, "q_mean": jnp.mean(q_sa) / cfg.reward_scale,
            "q_max": jnp.mean(jnp.max(q, -1)) / cfg.reward_scale}
    if per_sample:
        info.update(td_error=jax.lax.stop_gradient(q_sa - jnp.mean(target, -1)),
                    q_sa=jax.lax.stop_gradient(q_sa), q_pi=jax.lax.stop_gradient(jnp.max(q, -1)))
    return st, info
