"""DDPG (Lillicrap et al. 2015) as pure functions over pytrees.

    init(cfg, key, obs_size, action_size, num_envs) -> AgentState
    policy(cfg, state, obs)                        -> deterministic action in [-1, 1]
    act(cfg, state, obs, key, new_episode)         -> (exploratory action, state)
    observe(cfg, state, obs)                       -> state (normaliser statistics)
    update(cfg, state, batch, key)                 -> (state, info)   one gradient step

`update` also takes, for learning from demonstrations (`jaxnav.demo_replay`),
`weights` ([B] importance weights on the critic loss), `demo_mask` ([B] 0/1,
demonstration samples: the Q-filtered behaviour cloning term of Nair et al.
2018 when `bc_weight > 0`) and `per_sample=True` (info gains `td_error` =
Q(s, a) - y, `q_sa` = Q(s, a) and `q_pi` = Q(s, pi(s)), per sample, for
priorities). Their
defaults keep plain DDPG.

`cfg` is a frozen dataclass (hashable: pass it as a static jit argument).
The exploration noise lives here too and is shared with TD3.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp

from jaxnav import networks as nets
from jaxnav import optim
from jaxnav.replay import Transition

PyTree = Any

NOISE_KINDS = ("epsilon", "ou", "gaussian", "none")


@dataclass(frozen=True)
class DDPGConfig:
    # networks
    actor_hidden: Tuple[int, ...] = (256, 256)
    critic_hidden: Tuple[int, ...] = (256, 256)
    critic_branch: Optional[int] = None  # the study's split state/action first layer
    activation: str = "relu"
    layer_norm: bool = False
    # optimisation
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    weight_decay: float = 0.0
    max_grad_norm: Optional[float] = None
    gamma: float = 0.99
    tau: float = 0.005
    batch_size: int = 256
    buffer_size: int = 1_000_000
    reward_scale: float = 1.0
    normalize_obs: bool = False
    # schedule (in vector env steps; one vector step = num_envs transitions)
    learning_starts: int = 512  # transitions in replay before the first update
    random_steps: int = 0  # transitions of uniform random actions at the start
    update_every: int = 1  # vector steps between bursts of updates
    updates_per_step: int = 1  # gradient updates per burst
    # exploration
    noise: str = "gaussian"
    eps_start: float = 0.9  # 'epsilon': chance to perturb an action
    eps_decay: float = 0.99995  # per transition
    eps_min: float = 0.0
    eps_forward_dims: Tuple[int, ...] = (1,)  # one-sided (forward-speed) dims of 'epsilon'
    ou_theta: float = 0.15
    ou_sigma: float = 0.3
    ou_dt: float = 0.01
    sigma_min: float = 0.1  # 'gaussian': per-env sigma ~ U[sigma_min, sigma_max],
    sigma_max: float = 0.1  # redrawn when that env's episode ends
    # learning from demonstrations (used only when update() gets a demo_mask)
    bc_weight: float = 0.0  # actor loss += bc_weight * mean over demos of |pi(s) - a|^2
    bc_q_filter: bool = True  # only where Q(s, a_demo) > Q(s, pi(s)) (Nair et al. 2018)

    def validate(self):
        if self.noise not in NOISE_KINDS:
            raise ValueError(f"unknown noise {self.noise!r}; known: {NOISE_KINDS}")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.gamma < 1:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.batch_size <= 0:
            raise ValueError(f"batch_size must be > 0, got {self.batch_size}")
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size {self.batch_size} exceeds buffer_size {self.buffer_size}")
        if self.update_every < 1 or self.updates_per_step < 1:
            raise ValueError("update_every and updates_per_step must be >= 1")
        if not 0 <= self.sigma_min <= self.sigma_max:
            raise ValueError(f"need 0 <= sigma_min <= sigma_max, got {self.sigma_min}, {self.sigma_max}")
        if self.bc_weight < 0:
            raise ValueError(f"bc_weight must be >= 0, got {self.bc_weight}")
        return self


PRESETS = {
    # The collision-avoidance study (hrse_corridor.md): 500-500-500 actor, split
    # critic, Adam 1e-4 for both, gamma 0.9, tau 0.01, batch 512, 1e6 buffer, one
    # update every 5 env steps once 512 transitions are stored, epsilon noise.
    "hrse": DDPGConfig(
        actor_hidden=(500, 500, 500), critic_hidden=(500, 500), critic_branch=500,
        actor_lr=1e-4, critic_lr=1e-4, gamma=0.9, tau=0.01, batch_size=512,
        buffer_size=1_000_000, learning_starts=512, update_every=5, updates_per_step=1,
        noise="epsilon", eps_start=0.9, eps_decay=0.99995),
    # keras-rl DDPGAgent as configured in the SARAH biped study: OU noise
    # (theta 0.15, sigma 0.3, dt 0.01), 5000 warm-up steps, batch 32, gamma 0.9,
    # tau 5e-3, Adam 5e-4 / 5e-3, 100k replay, 16-32-32 tanh nets. The critic's
    # output stays linear: a tanh head would cap Q at 1 for rewards of +-100.
    "keras_rl": DDPGConfig(
        actor_hidden=(16, 32, 32), critic_hidden=(16, 32, 32), activation="tanh",
        actor_lr=5e-4, critic_lr=5e-3, gamma=0.9, tau=5e-3, batch_size=32,
        buffer_size=100_000, learning_starts=5000, update_every=1, updates_per_step=1,
        noise="ou", ou_theta=0.15, ou_sigma=0.3, ou_dt=0.01),
    # Thousands of envs on a 2-core CPU: the same schedule as td3's 'parallel'
    # preset (see its comment for the measurements): per-env sigma in
    # [0.05, 0.5] redrawn per episode, batch 1024, 2 updates per vector step
    # (replay ratio 2048 / num_envs), gamma 0.9, LayerNorm, normalised inputs.
    "parallel": DDPGConfig(
        actor_hidden=(256, 256), critic_hidden=(256, 256), layer_norm=True,
        actor_lr=3e-4, critic_lr=3e-4, gamma=0.9, tau=0.05, batch_size=1024,
        buffer_size=1_000_000, learning_starts=8192, update_every=1, updates_per_step=2,
        normalize_obs=True, max_grad_norm=10.0, reward_scale=0.1,
        noise="gaussian", sigma_min=0.05, sigma_max=0.5),
}


def make_config(preset: str, **overrides) -> DDPGConfig:
    if preset not in PRESETS:
        raise ValueError(f"unknown DDPG preset {preset!r}; known: {sorted(PRESETS)}")
    return dataclasses.replace(PRESETS[preset], **overrides).validate()


# ---------------------------------------------------------------------------
# Exploration (shared with TD3)

class ExploreState(NamedTuple):
    eps: jax.Array  # scalar: 'epsilon' perturbation probability
    ou: jax.Array  # [num_envs, action_size]: Ornstein-Uhlenbeck state
    sigma: jax.Array  # [num_envs]: per-env Gaussian sigma


def explore_init(cfg, key, num_envs: int, action_size: int) -> ExploreState:
    sigma = jax.random.uniform(key, (num_envs,), minval=cfg.sigma_min, maxval=cfg.sigma_max)
    return ExploreState(jnp.asarray(cfg.eps_start, jnp.float32),
                        jnp.zeros((num_envs, action_size)), sigma)


def explore(cfg, es: ExploreState, action, key, new_episode):
    """Perturb a batch of deterministic actions [N, A]; `new_episode` [N] marks
    envs whose observation starts a fresh episode (their noise state restarts)."""
    n, a_dim = action.shape
    k1, k2, k3 = jax.random.split(key, 3)
    if cfg.noise == "epsilon":
        # The study: with prob eps add (u - 0.5) * 0.4 to angular and u * 0.4 to
        # the sigmoid-scaled linear command, i.e. u * 0.8 in [-1, 1] units.
        u = jax.random.uniform(k1, (n, a_dim))
        fwd = jnp.zeros((a_dim,), bool).at[jnp.array(cfg.eps_forward_dims, jnp.int32)].set(True) \
            if cfg.eps_forward_dims else jnp.zeros((a_dim,), bool)
        noise = jnp.where(fwd, u * 0.8, (u - 0.5) * 0.4)
        hit = jax.random.uniform(k2, (n, 1)) < es.eps
        action = action + jnp.where(hit, noise, 0.0)
        eps = jnp.maximum(es.eps * cfg.eps_decay ** n, cfg.eps_min)
        es = es._replace(eps=eps)
    elif cfg.noise == "ou":
        x = jnp.where(new_episode[:, None], 0.0, es.ou)
        x = x + cfg.ou_theta * (0.0 - x) * cfg.ou_dt \
            + cfg.ou_sigma * jnp.sqrt(cfg.ou_dt) * jax.random.normal(k1, x.shape)
        action = action + x
        es = es._replace(ou=x)
    elif cfg.noise == "gaussian":
        fresh = jax.random.uniform(k3, (n,), minval=cfg.sigma_min, maxval=cfg.sigma_max)
        sigma = jnp.where(new_episode, fresh, es.sigma)
        action = action + sigma[:, None] * jax.random.normal(k1, action.shape)
        es = es._replace(sigma=sigma)
    return jnp.clip(action, -1.0, 1.0), es


# ---------------------------------------------------------------------------
# Agent

class AgentState(NamedTuple):
    actor: PyTree
    critic: PyTree
    target_actor: PyTree
    target_critic: PyTree
    actor_opt: optim.AdamState
    critic_opt: optim.AdamState
    norm: nets.NormState
    explore: ExploreState
    updates: jax.Array  # int32: gradient updates done


def networks(cfg, obs_size: int, action_size: int):
    actor = nets.MLP(obs_size, tuple(cfg.actor_hidden), action_size, cfg.activation, "tanh",
                     cfg.layer_norm)
    critic = nets.Critic(obs_size, action_size, tuple(cfg.critic_hidden), cfg.critic_branch,
                         cfg.layer_norm)
    if cfg.activation != "relu" and cfg.critic_branch is None:
        critic = _ActCritic(critic, cfg.activation)
    return actor, critic


@dataclass(frozen=True)
class _ActCritic:
    """Concat critic with a non-relu activation (the keras_rl preset's tanh)."""
    base: nets.Critic
    activation: str

    def _mlp(self):
        b = self.base
        return nets.MLP(b.obs_size + b.action_size, tuple(b.hidden), 1, self.activation, "linear",
                        b.layer_norm)

    def init(self, key):
        return {"trunk": self._mlp().init(key)}

    def apply(self, params, obs, action):
        return self._mlp().apply(params["trunk"], jnp.concatenate([obs, action], -1))[..., 0]


def optimisers(cfg):
    kw = dict(weight_decay=cfg.weight_decay, max_grad_norm=cfg.max_grad_norm)
    return optim.Adam(cfg.actor_lr, **kw), optim.Adam(cfg.critic_lr, **kw)


def init(cfg: DDPGConfig, key, obs_size: int, action_size: int, num_envs: int) -> AgentState:
    actor, critic = networks(cfg, obs_size, action_size)
    ka, kc, ke = jax.random.split(key, 3)
    pa, pc = actor.init(ka), critic.init(kc)
    oa, oc = optimisers(cfg)
    return AgentState(pa, pc, pa, pc, oa.init(pa), oc.init(pc), nets.norm_init(obs_size),
                      explore_init(cfg, ke, num_envs, action_size), jnp.zeros((), jnp.int32))


def _obs(cfg, st, obs):
    return nets.normalize(st.norm, obs) if cfg.normalize_obs else obs


def policy(cfg, st: AgentState, obs):
    actor, _ = networks(cfg, obs.shape[-1], st.explore.ou.shape[-1])
    return actor.apply(st.actor, _obs(cfg, st, obs))


def act(cfg, st: AgentState, obs, key, new_episode):
    a, es = explore(cfg, st.explore, policy(cfg, st, obs), key, new_episode)
    return a, st._replace(explore=es)


def observe(cfg, st: AgentState, obs) -> AgentState:
    if not cfg.normalize_obs:
        return st
    return st._replace(norm=nets.norm_update(st.norm, obs))


def td_target(cfg: DDPGConfig, st: AgentState, batch: Transition, key=None):
    """y = r + gamma (1 - terminated) Q'(s', mu'(s')), in reward_scale units."""
    actor, critic = networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    next_obs = _obs(cfg, st, batch.next_obs)
    q_next = critic.apply(st.target_critic, next_obs, actor.apply(st.target_actor, next_obs))
    # Bootstrap through truncation (time limits), never through termination.
    y = batch.reward * cfg.reward_scale + cfg.gamma * (1.0 - batch.terminated) * q_next
    return jax.lax.stop_gradient(y)


def weighted_mean(x, weights=None):
    return jnp.mean(x) if weights is None else jnp.mean(weights * x)


def bc_loss(cfg, q_fn, pi, obs, batch: Transition, demo_mask):
    """Q-filtered behaviour cloning (Nair et al. 2018): mean over the batch's
    demonstrations of |pi(s) - a|^2, counted only where Q(s, a) > Q(s, pi(s))
    when `cfg.bc_q_filter`. Returns (loss, share of demos that passed the filter)."""
    m = demo_mask.astype(jnp.float32)
    if cfg.bc_q_filter:
        better = q_fn(obs, batch.action) > q_fn(obs, pi)
        m = m * jax.lax.stop_gradient(better.astype(jnp.float32))
    n_demo = jnp.maximum(jnp.sum(demo_mask), 1.0)
    err = jnp.sum(jnp.square(pi - batch.action), axis=-1)
    return jnp.sum(m * err) / n_demo, jnp.sum(m) / n_demo


def update(cfg: DDPGConfig, st: AgentState, batch: Transition, key, weights=None,
           demo_mask=None, per_sample: bool = False):
    actor, critic = networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    opt_a, opt_c = optimisers(cfg)
    obs = _obs(cfg, st, batch.obs)
    y = td_target(cfg, st, batch, key)
    use_bc = cfg.bc_weight > 0 and demo_mask is not None

    def critic_loss(pc):
        q = critic.apply(pc, obs, batch.action)
        return weighted_mean(jnp.square(q - y), weights), q

    (c_loss, q), gc = jax.value_and_grad(critic_loss, has_aux=True)(st.critic)
    uc, critic_opt = opt_c.update(gc, st.critic_opt, st.critic)
    pc = optim.apply_updates(st.critic, uc)

    def actor_loss(pa):
        pi = actor.apply(pa, obs)
        q_pi = critic.apply(pc, obs, pi)
        loss, aux = -jnp.mean(q_pi), {"q_pi": q_pi}
        if use_bc:
            bc, passed = bc_loss(cfg, lambda o, a: critic.apply(pc, o, a), pi, obs, batch, demo_mask)
            loss = loss + cfg.bc_weight * bc
            aux.update(bc_loss=bc, bc_filter_pass=passed)
        return loss, aux

    (a_loss, a_aux), ga = jax.value_and_grad(actor_loss, has_aux=True)(st.actor)
    ua, actor_opt = opt_a.update(ga, st.actor_opt, st.actor)
    pa = optim.apply_updates(st.actor, ua)

    st = st._replace(actor=pa, critic=pc, actor_opt=actor_opt, critic_opt=critic_opt,
                     target_actor=nets.polyak(st.target_actor, pa, cfg.tau),
                     target_critic=nets.polyak(st.target_critic, pc, cfg.tau),
                     updates=st.updates + 1)
    # Q is reported in reward units (undoing reward_scale) so curves compare across presets.
    info = {"critic_loss": c_loss, "actor_loss": a_loss, "q_mean": jnp.mean(q) / cfg.reward_scale,
            "actor_updated": jnp.ones((), jnp.float32)}
    if use_bc:
        info.update(bc_loss=a_aux["bc_loss"], bc_filter_pass=a_aux["bc_filter_pass"])
    if per_sample:  # in the critic's units (reward_scale); q_pi: updated critic, pre-update actor
        info.update(td_error=jax.lax.stop_gradient(q - y), q_sa=jax.lax.stop_gradient(q),
                    q_pi=jax.lax.stop_gradient(a_aux["q_pi"]))
    return st, info
