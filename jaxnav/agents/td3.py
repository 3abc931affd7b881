"""TD3 (Fujimoto et al. 2018) as pure functions over pytrees.

DDPG plus three changes: two critics and the minimum of their targets (clipped
double Q), target policy smoothing, and actor + target updates only every
`policy_delay` critic updates. Same interface as `ddpg`:

    init(cfg, key, obs_size, action_size, num_envs) -> AgentState
    policy / act / observe / update

The two critics are one pytree with a leading axis of 2, evaluated with vmap,
so both run as one batched matmul. Exploration noise comes from `ddpg`.
`update`'s optional `weights`, `demo_mask` and `per_sample` are those of
`ddpg.update` (TD errors, Q(s, pi(s)) and the Q filter use the first critic).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional, Tuple

import jax
import jax.numpy as jnp

from jaxnav import networks as nets
from jaxnav import optim
from jaxnav.agents import ddpg
from jaxnav.agents.ddpg import AgentState, explore, explore_init, observe  # noqa: F401
from jaxnav.replay import Transition


@dataclass(frozen=True)
class TD3Config(ddpg.DDPGConfig):
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    gamma: float = 0.99
    policy_delay: int = 2
    target_noise: float = 0.2  # target policy smoothing, times max action (1)
    target_noise_clip: float = 0.5
    use_target_actor: bool = True  # FastTD3 drops it and takes a' from the online actor

    def validate(self):
        super().validate()
        if self.policy_delay < 1:
            raise ValueError(f"policy_delay must be >= 1, got {self.policy_delay}")
        if self.target_noise < 0 or self.target_noise_clip < 0:
            raise ValueError("target_noise and target_noise_clip must be >= 0")
        return self


PRESETS = {
    # The study's nets and schedule (hrse_corridor.md) with TD3's three changes.
    "hrse": TD3Config(
        actor_hidden=(500, 500, 500), critic_hidden=(500, 500), critic_branch=500,
        actor_lr=1e-4, critic_lr=1e-4, gamma=0.9, tau=0.01, batch_size=512,
        buffer_size=1_000_000, learning_starts=512, update_every=5, updates_per_step=1,
        noise="epsilon", eps_start=0.9, eps_decay=0.99995),
    # keras-rl style exploration and sizes (see ddpg.PRESETS['keras_rl']).
    "keras_rl": TD3Config(
        actor_hidden=(16, 32, 32), critic_hidden=(16, 32, 32), activation="tanh",
        actor_lr=5e-4, critic_lr=5e-3, gamma=0.9, tau=5e-3, batch_size=32,
        buffer_size=100_000, learning_starts=5000, update_every=1, updates_per_step=1,
        noise="ou", ou_theta=0.15, ou_sigma=0.3, ou_dt=0.01),
    # Thousands of envs on a 2-core CPU, after FastTD3 (algorithms.md) shrunk to
    # what 2 cores update quickly. Measured on the corridor (issue 3 report):
    # the env step (~50 us per robot) dominates, so data is cheap relative to
    # updates only up to a point. Per-env sigma in [0.05, 0.5] redrawn per
    # episode; batch 1024 and 2 updates per vector step, i.e. a replay ratio of
    # 2048 / num_envs samples per new transition (4 at the default 512 envs);
    # clipped double Q, smoothing 0.2 / 0.5, policy delay 2. gamma 0.9 as in the
    # study: with its always-negative laser term, gamma 0.97 made crashing (-200,
    # terminal) worth more than living and the agent learned to crash or stop.
    # LayerNorm critic and normalised inputs (distance is in metres, lidar in
    # [0, 1]); reward x 0.1 keeps Q near O(1-10) under +100 / -200 events.
    "parallel": TD3Config(
        actor_hidden=(256, 256), critic_hidden=(256, 256), layer_norm=True,
        actor_lr=3e-4, critic_lr=3e-4, gamma=0.9, tau=0.05, batch_size=1024,
        buffer_size=1_000_000, learning_starts=8192, update_every=1, updates_per_step=2,
        normalize_obs=True, max_grad_norm=10.0, reward_scale=0.1,
        noise="gaussian", sigma_min=0.05, sigma_max=0.5,
        policy_delay=2, target_noise=0.2, target_noise_clip=0.5),
}


def make_config(preset: str, **overrides) -> TD3Config:
    if preset not in PRESETS:
        raise ValueError(f"unknown TD3 preset {preset!r}; known: {sorted(PRESETS)}")
    return dataclasses.replace(PRESETS[preset], **overrides).validate()


def _q_both(critic, params, obs, action):
    return jax.vmap(critic.apply, in_axes=(0, None, None))(params, obs, action)  # [2, B]


def init(cfg: TD3Config, key, obs_size: int, action_size: int, num_envs: int) -> AgentState:
    actor, critic = ddpg.networks(cfg, obs_size, action_size)
    ka, kc, ke = jax.random.split(key, 3)
    pa = actor.init(ka)
    pc = jax.vmap(critic.init)(jax.random.split(kc, 2))
    oa, oc = ddpg.optimisers(cfg)
    return AgentState(pa, pc, pa, pc, oa.init(pa), oc.init(pc), nets.norm_init(obs_size),
                      explore_init(cfg, ke, num_envs, action_size), jnp.zeros((), jnp.int32))


policy = ddpg.policy
act = ddpg.act


def td_target(cfg: TD3Config, st: AgentState, batch: Transition, key):
    """y = r + gamma (1 - terminated) min_i Q'_i(s', smoothed mu'(s'))."""
    actor, critic = ddpg.networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    next_obs = ddpg._obs(cfg, st, batch.next_obs)
    # Target policy smoothing: a' = clip(mu'(s') + clip(N(0, 0.2), -0.5, 0.5)).
    next_actor = st.target_actor if cfg.use_target_actor else st.actor
    a_next = actor.apply(next_actor, next_obs)
    noise = jnp.clip(cfg.target_noise * jax.random.normal(key, a_next.shape),
                     -cfg.target_noise_clip, cfg.target_noise_clip)
    a_next = jnp.clip(a_next + noise, -1.0, 1.0)
    # Clipped double Q; bootstrap through truncation, never through termination.
    q_next = jnp.min(_q_both(critic, st.target_critic, next_obs, a_next), axis=0)
    y = batch.reward * cfg.reward_scale + cfg.gamma * (1.0 - batch.terminated) * q_next
    return jax.lax.stop_gradient(y)


def update(cfg: TD3Config, st: AgentState, batch: Transition, key, weights=None,
           demo_mask=None, per_sample: bool = False):
    actor, critic = ddpg.networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    opt_a, opt_c = ddpg.optimisers(cfg)
    obs = ddpg._obs(cfg, st, batch.obs)
    y = td_target(cfg, st, batch, key)
    use_bc = cfg.bc_weight > 0 and demo_mask is not None
    zero = jnp.zeros((), jnp.float32)

    def critic_loss(pc):
        q = _q_both(critic, pc, obs, batch.action)
        w = 1.0 if weights is None else weights[None]
        return jnp.sum(jnp.mean(w * jnp.square(q - y[None]), axis=1)), q

    (c_loss, q), gc = jax.value_and_grad(critic_loss, has_aux=True)(st.critic)
    uc, critic_opt = opt_c.update(gc, st.critic_opt, st.critic)
    pc = optim.apply_updates(st.critic, uc)
    updates = st.updates + 1

    pc1 = jax.tree.map(lambda x: x[0], pc)

    def actor_step(_):
        def actor_loss(pa):
            pi = actor.apply(pa, obs)
            loss = -jnp.mean(critic.apply(pc1, obs, pi))
            bc = passed = zero
            if use_bc:
                bc, passed = ddpg.bc_loss(cfg, lambda o, a: critic.apply(pc1, o, a), pi, obs,
                                          batch, demo_mask)
                loss = loss + cfg.bc_weight * bc
            return loss, (bc, passed)

        (a_loss, bc_aux), ga = jax.value_and_grad(actor_loss, has_aux=True)(st.actor)
        ua, actor_opt = opt_a.update(ga, st.actor_opt, st.actor)
        pa = optim.apply_updates(st.actor, ua)
        return (pa, actor_opt, nets.polyak(st.target_actor, pa, cfg.tau),
                nets.polyak(st.target_critic, pc, cfg.tau), a_loss, bc_aux)

    def skip(_):
        return (st.actor, st.actor_opt, st.target_actor, st.target_critic, zero, (zero, zero))

    # Policy delay: actor and both targets move every `policy_delay` critic updates.
    pa, actor_opt, ta, tc, a_loss, (bc, passed) = jax.lax.cond(updates % cfg.policy_delay == 0,
                                                                actor_step, skip, None)
    st = st._replace(actor=pa, critic=pc, target_actor=ta, target_critic=tc,
                     actor_opt=actor_opt, critic_opt=critic_opt, updates=updates)
    info = {"critic_loss": c_loss, "actor_loss": a_loss, "q_mean": jnp.mean(q) / cfg.reward_scale,
            "actor_updated": (updates % cfg.policy_delay == 0).astype(jnp.float32)}
    if use_bc:  # 0 on updates where the actor did not move
        info.update(bc_loss=bc, bc_filter_pass=passed)
    if per_sample:  # first critic, critic units; q_pi: updated critic, pre-update actor
        q_pi = critic.apply(pc1, obs, actor.apply(st.actor, obs))
        info.update(td_error=jax.lax.stop_gradient(q[0] - y), q_sa=jax.lax.stop_gradient(q[0]),
                    q_pi=jax.lax.stop_gradient(q_pi))
    return st, info
