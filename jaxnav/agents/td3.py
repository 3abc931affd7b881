"""TD3 (Fujimoto et al. 2018) as pure functions over pytrees.

DDPG plus three changes: two critics and the minimum of their targets (clipped
double Q), target policy smoothing, and actor + target updates only every
`policy_delay` critic updates. Same interface as `ddpg` (the `jaxnav.agents.base.Agent`
protocol):

    init(cfg, key, obs_space, action_space, num_envs) -> AgentState
    policy / act / observe / update / warmup_action / metrics

The two critics are one pytree with a leading axis of 2, evaluated with vmap,
so both run as one batched matmul. Exploration noise comes from `jaxnav.agents.explore`.
`update`'s optional `weights`, `demo_mask` and `per_sample` are those of
`ddpg.update` (TD errors, Q(s, pi(s)) and the Q filter use the first critic).
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxnav import networks as nets
from jaxnav import optim
from jaxnav.agents import base, ddpg, explore, presets
from jaxnav.agents.bc import bc_loss
from jaxnav.agents.ddpg import AgentState, metrics, observe, warmup_action  # noqa: F401  (shared with DDPG)
from jaxnav.replay import Transition

NAME = "td3"
ACTION_SPACE = ddpg.ACTION_SPACE
INFO_KEYS = ddpg.INFO_KEYS
INFO_WEIGHTS = ddpg.INFO_WEIGHTS


@dataclass(frozen=True)
class TD3Config(ddpg.DDPGConfig):
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    gamma: float = 0.99
    policy_delay: int = 2
    target_noise: float = 0.2  # target policy smoothing, times max action (1)
    target_noise_clip: float = 0.5
    use_target_actor: bool = True  # FastTD3 drops it and takes a' from the online actor
    # the min of the two target critics (TD3); False: their mean. On the corridor the min's
    # pessimism with narrow nets flattened Q and froze the actor (FastTD3's README: if stuck, try
    # turning clipped double Q off)
    clipped_double_q: bool = True
    # Distributional critics (C51, Bellemare et al. 2017; FastTD3's critic): num_atoms > 0 makes each
    # critic a categorical distribution over `num_atoms` returns evenly spaced on [v_min, v_max]
    # (reward_scale units), trained by cross-entropy to the projected target distribution; the
    # actor ascends its mean. 0: the usual scalar critics.
    num_atoms: int = 0
    v_min: float = -100.0
    v_max: float = 100.0

    def validate(self):
        super().validate()
        if self.num_atoms < 0 or self.num_atoms == 1:
            raise ValueError(f"num_atoms must be 0 (scalar critic) or >= 2, got {self.num_atoms}")
        if self.num_atoms and not self.v_min < self.v_max:
            raise ValueError(f"a distributional critic needs v_min < v_max, got {self.v_min}, {self.v_max}")
        if self.policy_delay < 1:
            raise ValueError(f"policy_delay must be >= 1, got {self.policy_delay}")
        if self.target_noise < 0 or self.target_noise_clip < 0:
            raise ValueError("target_noise and target_noise_clip must be >= 0")
        return self


# the studies' settings with TD3's three changes at their defaults (presets.py)
PRESETS = {name: TD3Config(**values) for name, values in presets.ACTOR_CRITIC.items()}
PRESETS.update({name: TD3Config(**values) for name, values in presets.TD3_ONLY.items()})


def make_config(preset: str, **overrides) -> TD3Config:
    return base.make_config(PRESETS, "TD3", preset, overrides)


def check_spaces(obs_space, action_space) -> None:
    ddpg.check_spaces(obs_space, action_space, NAME)


def _q_both(critic, params, obs, action):
    return jax.vmap(critic.apply, in_axes=(0, None, None))(params, obs, action)  # [2, B] (C51: [2, B, atoms])


def networks(cfg: TD3Config, obs_size: int, action_size: int):
    """(actor, critic): DDPG's, with `num_atoms` logits out of the critic when distributional."""
    actor, critic = ddpg.networks(cfg, obs_size, action_size)
    if cfg.num_atoms:
        if not isinstance(critic, nets.Critic):
            raise ValueError(f"a distributional critic needs activation 'relu' or critic_branch, got {cfg.activation!r}")
        critic = dataclasses.replace(critic, out_size=cfg.num_atoms)
    return actor, critic


def support(cfg: TD3Config) -> jax.Array:
    return jnp.linspace(cfg.v_min, cfg.v_max, cfg.num_atoms)


def q_value(cfg: TD3Config, out: jax.Array) -> jax.Array:
    """A critic's output as Q: itself (scalar critic) or the mean of its distribution."""
    if not cfg.num_atoms:
        return out
    return jnp.sum(jax.nn.softmax(out, axis=-1) * support(cfg), axis=-1)


def project(cfg: TD3Config, probs: jax.Array, reward: jax.Array, discount: jax.Array) -> jax.Array:
    """C51's projection of the distribution of r + discount * Z (`probs` [B, atoms] over the support,
    `reward`, `discount` [B]) back onto the support: each shifted atom, clipped to [v_min, v_max], splits
    its mass between its two neighbouring atoms in proportion to closeness. Returns [B, atoms]."""
    z = support(cfg)
    dz = (cfg.v_max - cfg.v_min) / (cfg.num_atoms - 1)
    tz = jnp.clip(reward[:, None] + discount[:, None] * z[None, :], cfg.v_min, cfg.v_max)
    b = (tz - cfg.v_min) / dz
    lower = jnp.clip(jnp.floor(b), 0, cfg.num_atoms - 1)
    upper = jnp.clip(lower + 1, 0, cfg.num_atoms - 1)
    w_upper = b - lower  # 0 when tz sits on an atom: all its mass stays there
    rows = jnp.arange(probs.shape[0])[:, None]
    out = jnp.zeros_like(probs).at[rows, lower.astype(jnp.int32)].add(probs * (1.0 - w_upper))
    return out.at[rows, upper.astype(jnp.int32)].add(probs * w_upper)


def init(cfg: TD3Config, key, obs_space, action_space, num_envs: int) -> AgentState:
    check_spaces(obs_space, action_space)
    ddpg.check_angle_inputs(cfg, obs_space.size, NAME)
    obs_size, action_size = obs_space.size, action_space.size
    actor, critic = networks(cfg, obs_size, action_size)
    ka, kc, ke = jax.random.split(key, 3)
    pa = actor.init(ka)
    pc = jax.vmap(critic.init)(jax.random.split(kc, 2))
    oa, oc = ddpg.optimisers(cfg)
    return AgentState(pa, pc, pa, pc, oa.init(pa), oc.init(pc), nets.norm_init(obs_size),
                      explore.init(cfg, ke, num_envs, action_space), jnp.zeros((), jnp.int32))


policy = ddpg.policy
act = ddpg.act


def td_target(cfg: TD3Config, st: AgentState, batch: Transition, key, discount=None, nets_=None):
    """y = r + gamma (1 - terminated) min_i Q'_i(s', smoothed mu'(s')) (mean_i with
    `clipped_double_q=False`; n-step: `discount` = gamma^k). Distributional critics: the projected
    target distribution [B, atoms] (of the target critic with the smaller mean, or the two averaged).
    `nets_`: (actor, critic) built once (`build`); None: built here from the batch's shapes."""
    actor, critic = nets_ or networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    next_obs = ddpg._obs(cfg, st, batch.next_obs)
    # Target policy smoothing: a' = clip(mu'(s') + clip(N(0, 0.2), -0.5, 0.5)).
    next_actor = st.target_actor if cfg.use_target_actor else st.actor
    a_next = actor.apply(next_actor, next_obs)
    noise = jnp.clip(cfg.target_noise * jax.random.normal(key, a_next.shape),
                     -cfg.target_noise_clip, cfg.target_noise_clip)
    a_next = jnp.clip(a_next + noise, -1.0, 1.0)
    # Clipped double Q; bootstrap through truncation, never through termination.
    q_both = _q_both(critic, st.target_critic, next_obs, a_next)
    disc = ddpg.bootstrap_discount(cfg, discount) * (1.0 - batch.terminated)
    reward = batch.reward * cfg.reward_scale
    if cfg.num_atoms:
        probs = jax.nn.softmax(q_both, axis=-1)  # [2, B, atoms]
        if cfg.clipped_double_q:
            first = q_value(cfg, q_both[0]) <= q_value(cfg, q_both[1])
            probs = jnp.where(first[:, None], probs[0], probs[1])
        else:
            probs = jnp.mean(probs, axis=0)
        return jax.lax.stop_gradient(project(cfg, probs, reward, jnp.broadcast_to(disc, reward.shape)))
    q_next = jnp.min(q_both, axis=0) if cfg.clipped_double_q else jnp.mean(q_both, axis=0)
    return jax.lax.stop_gradient(reward + disc * q_next)


def update(cfg: TD3Config, st: AgentState, batch: Transition, key, weights=None,
           demo_mask=None, per_sample: bool = False, discount=None, nets_=None):
    actor, critic = nets_ or networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    opt_a, opt_c = ddpg.optimisers(cfg)
    obs = ddpg._obs(cfg, st, batch.obs)
    y = td_target(cfg, st, batch, key, discount, (actor, critic))  # C51: the target distribution [B, atoms]
    use_bc = cfg.bc_weight > 0 and demo_mask is not None
    zero = jnp.zeros((), jnp.float32)

    def critic_loss(pc):
        out = _q_both(critic, pc, obs, batch.action)
        w = 1.0 if weights is None else weights[None]
        if cfg.num_atoms:  # cross-entropy to the projected target, per critic
            per = -jnp.sum(y[None] * jax.nn.log_softmax(out, axis=-1), axis=-1)
            return jnp.sum(jnp.mean(w * per, axis=1)), q_value(cfg, out)
        return jnp.sum(jnp.mean(w * jnp.square(out - y[None]), axis=1)), out

    (c_loss, q), gc = jax.value_and_grad(critic_loss, has_aux=True)(st.critic)
    uc, critic_opt = opt_c.update(gc, st.critic_opt, st.critic)
    pc = optim.apply_updates(st.critic, uc)
    updates = st.updates + 1

    pc1 = jax.tree.map(lambda x: x[0], pc)
    q1 = lambda o, a: q_value(cfg, critic.apply(pc1, o, a))  # noqa: E731  (the first critic as Q)
    y_q = jnp.sum(y * support(cfg), axis=-1) if cfg.num_atoms else y

    def actor_step(_):
        def actor_loss(pa):
            pi, penalty = ddpg.actor_outputs(cfg, actor, pa, obs)
            loss = -jnp.mean(q1(obs, pi)) + penalty
            bc = passed = zero
            if use_bc:
                bc, passed = bc_loss(cfg, q1, pi, obs, batch, demo_mask)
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
        q_pi = q1(obs, actor.apply(st.actor, obs))
        info.update(td_error=jax.lax.stop_gradient(q[0] - y_q), q_sa=jax.lax.stop_gradient(q[0]),
                    q_pi=jax.lax.stop_gradient(q_pi))
    return st, info


def build(cfg: TD3Config, obs_space, action_space) -> base.AgentFns:
    """TD3 built once for these spaces (`jaxnav.agents.make`)."""
    check_spaces(obs_space, action_space)
    ddpg.check_angle_inputs(cfg, obs_space.size, NAME)
    return ddpg.bundle(sys.modules[__name__], cfg, obs_space, action_space,
                       *networks(cfg, obs_space.size, action_space.size))
