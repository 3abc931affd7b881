"""DDPG (Lillicrap et al. 2015) as pure functions over pytrees: the `jaxnav.agents.base.Agent` protocol.

    init(cfg, key, obs_space, action_space, num_envs) -> AgentState
    policy(cfg, state, obs)                          -> deterministic action in [-1, 1]
    act(cfg, state, obs, key, new_episode)           -> (exploratory action, state)
    observe(cfg, state, obs)                         -> state (normaliser statistics)
    update(cfg, state, batch, key)                   -> (state, info)   one gradient step
    warmup_action(cfg, key, action_space, n), metrics(state)

It acts in a continuous Box action space of [-1, 1] (brax's convention). `update` also
takes, for learning from demonstrations (`jaxnav.replay`), `weights` ([B] importance
weights on the critic loss), `demo_mask` ([B] 0/1, demonstration samples: the Q-filtered
behaviour cloning term of `jaxnav.agents.bc` when `bc_weight > 0`) and `per_sample=True`
(info gains `td_error` = Q(s, a) - y, `q_sa` = Q(s, a) and `q_pi` = Q(s, pi(s)), per sample,
for priorities). Their defaults keep plain DDPG.

`cfg` is a frozen dataclass (hashable: pass it as a static jit argument). Exploration
noise comes from `jaxnav.agents.explore` (shared with TD3); the presets' values from
`jaxnav.agents.presets`.
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from typing import Any, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import networks as nets
from jaxnav import optim, spaces
from jaxnav.agents import base, explore, presets
from jaxnav.agents.bc import bc_loss
from jaxnav.replay import Transition

PyTree = Any

NAME = "ddpg"
ACTION_SPACE = spaces.Box
INFO_KEYS = ("critic_loss", "actor_loss", "q_mean", "bc_loss", "bc_filter_pass")
# the actor's numbers average only over the updates that moved the actor (TD3's policy delay)
INFO_WEIGHTS = {"actor_loss": "actor_updated", "bc_loss": "actor_updated", "bc_filter_pass": "actor_updated"}


@dataclass(frozen=True)
class DDPGConfig(base.OffPolicyConfig, explore.NoiseConfig):
    # networks
    actor_hidden: Tuple[int, ...] = (256, 256)
    critic_hidden: Tuple[int, ...] = (256, 256)
    critic_branch: Optional[int] = None  # the study's split state/action first layer
    activation: str = "relu"
    layer_norm: bool = False
    # optimisation (the schedule fields come from OffPolicyConfig, the noise from NoiseConfig)
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    weight_decay: float = 0.0
    max_grad_norm: Optional[float] = None
    tau: float = 0.005
    normalize_obs: bool = False
    # Observation entries that are angles in radians (e.g. the corridor's angle to the target): the
    # networks see (cos, sin) of each in place of the value. The study wraps that angle to [-pi, pi],
    # so a target behind the robot sits at both ends of the input range; a target at +x seen from the
    # study's start (facing -x) is at +pi or -pi by the sign of its y. The env's observation, replay
    # and demonstrations stay as they are: only the networks' input changes. (): off.
    angle_inputs: Tuple[int, ...] = ()
    # learning from demonstrations (used only when update() gets a demo_mask)
    bc_weight: float = 0.0  # actor loss += bc_weight * mean over demos of |pi(s) - a|^2
    bc_q_filter: bool = True  # only where Q(s, a_demo) > Q(s, pi(s)) (Nair et al. 2018)
    # actor loss += preact_penalty * mean of the squared pre-tanh outputs. A tanh actor pushed into
    # saturation (|pre| ~ 10) gets no gradient from Q and stays there: measured on stalled corridor
    # runs, whose deterministic policy stopped short of every obstacle, median |pre| 3.8-7.8 and
    # 90th percentile 10-13 (against 2.6-4 and 4-6 in runs that solved). 0: off.
    preact_penalty: float = 0.0

    def validate(self):
        base.OffPolicyConfig.validate(self)
        explore.NoiseConfig.validate(self)
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.preact_penalty < 0:
            raise ValueError(f"preact_penalty must be >= 0, got {self.preact_penalty}")
        if self.bc_weight < 0:
            raise ValueError(f"bc_weight must be >= 0, got {self.bc_weight}")
        if len(set(self.angle_inputs)) != len(self.angle_inputs) or any(i < 0 for i in self.angle_inputs):
            raise ValueError(f"angle_inputs must be distinct indices >= 0, got {self.angle_inputs}")
        return self


PRESETS = {name: DDPGConfig(**values) for name, values in presets.ACTOR_CRITIC.items()}


def make_config(preset: str, **overrides) -> DDPGConfig:
    return base.make_config(PRESETS, "DDPG", preset, overrides)


def check_spaces(obs_space, action_space, name: str = NAME) -> None:
    """ValueError before anything compiles when DDPG (or TD3, `name`) cannot work with these spaces."""
    base.check_action_space(name, ACTION_SPACE, action_space)
    if len(action_space.shape) != 1 or not (np.all(action_space.low_array == -1.0)
                                            and np.all(action_space.high_array == 1.0)):
        raise ValueError(f"{name} acts in [-1, 1]^n (a tanh actor); this env has {action_space.describe()}: "
                         "rescale its actions to [-1, 1]")
    if len(getattr(obs_space, "shape", ())) != 1:
        raise ValueError(f"{name} needs flat observations (an MLP); this env has {obs_space.describe()}")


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
    explore: explore.ExploreState
    updates: jax.Array  # int32: gradient updates done


def input_size(cfg, obs_size: int) -> int:
    """The networks' input width: each of `angle_inputs` becomes two entries (cos, sin)."""
    return obs_size + len(cfg.angle_inputs)


def networks(cfg, obs_size: int, action_size: int):
    """(actor, critic) for observations of `obs_size` entries (the env's, before `_obs`)."""
    obs_size = input_size(cfg, obs_size)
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


def check_angle_inputs(cfg, obs_size: int, name: str = NAME) -> None:
    bad = [i for i in cfg.angle_inputs if i >= obs_size]
    if bad:
        raise ValueError(f"{name}: angle_inputs {bad} are outside the observation's {obs_size} entries")


def init(cfg: DDPGConfig, key, obs_space, action_space, num_envs: int) -> AgentState:
    check_spaces(obs_space, action_space)
    check_angle_inputs(cfg, obs_space.size)
    obs_size, action_size = obs_space.size, action_space.size
    actor, critic = networks(cfg, obs_size, action_size)
    ka, kc, ke = jax.random.split(key, 3)
    pa, pc = actor.init(ka), critic.init(kc)
    oa, oc = optimisers(cfg)
    return AgentState(pa, pc, pa, pc, oa.init(pa), oc.init(pc), nets.norm_init(obs_size),
                      explore.init(cfg, ke, num_envs, action_space), jnp.zeros((), jnp.int32))


def _obs(cfg, st, obs):
    """The networks' input: normalised (normalize_obs), angles (angle_inputs) as (cos, sin)."""
    x = nets.normalize(st.norm, obs) if cfg.normalize_obs else obs
    if not cfg.angle_inputs:
        return x
    angles = obs[..., list(cfg.angle_inputs)]
    keep = [i for i in range(obs.shape[-1]) if i not in cfg.angle_inputs]
    return jnp.concatenate([x[..., keep], jnp.cos(angles), jnp.sin(angles)], -1)


def policy(cfg, st: AgentState, obs, actor=None):
    """Deterministic actions; `actor`: the network (`build` passes the one built from the spaces; the
    module form builds it here: MLP.apply takes its sizes from the parameters)."""
    actor = actor or networks(cfg, obs.shape[-1], 1)[0]
    return actor.apply(st.actor, _obs(cfg, st, obs))


def act(cfg, st: AgentState, obs, key, new_episode, actor=None):
    a, es = explore.explore(cfg, st.explore, policy(cfg, st, obs, actor), key, new_episode)
    return a, st._replace(explore=es)


warmup_action = base.warmup_action


def metrics(st: AgentState) -> dict:
    """Exploration's epsilon (the 'epsilon' noise's perturbation chance; eps_start otherwise)."""
    return {"eps": st.explore.eps}


def observe(cfg, st: AgentState, obs) -> AgentState:
    if not cfg.normalize_obs:
        return st
    return st._replace(norm=nets.norm_update(st.norm, obs))


def bootstrap_discount(cfg, discount=None):
    """gamma, or the per-sample gamma^k of n-step returns (`jaxnav.replay.uniform.nstep_gather`)."""
    return cfg.gamma if discount is None else discount


def td_target(cfg: DDPGConfig, st: AgentState, batch: Transition, key=None, discount=None, nets_=None):
    """y = r + gamma (1 - terminated) Q'(s', mu'(s')), in reward_scale units (n-step: `discount` = gamma^k).
    `nets_`: (actor, critic) built once (`build`); None: built here from the batch's shapes."""
    actor, critic = nets_ or networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    next_obs = _obs(cfg, st, batch.next_obs)
    q_next = critic.apply(st.target_critic, next_obs, actor.apply(st.target_actor, next_obs))
    # Bootstrap through truncation (time limits), never through termination.
    y = batch.reward * cfg.reward_scale + bootstrap_discount(cfg, discount) * (1.0 - batch.terminated) * q_next
    return jax.lax.stop_gradient(y)


def actor_outputs(cfg, actor, params, obs):
    """(pi(s), the actor-loss term `preact_penalty` * mean(pre-tanh outputs ^ 2) (0.0 when off))."""
    if not cfg.preact_penalty:
        return actor.apply(params, obs), 0.0
    pre = dataclasses.replace(actor, final_activation="linear").apply(params, obs)
    return jnp.tanh(pre), cfg.preact_penalty * jnp.mean(jnp.square(pre))


def weighted_mean(x, weights=None):
    return jnp.mean(x) if weights is None else jnp.mean(weights * x)


def update(cfg: DDPGConfig, st: AgentState, batch: Transition, key, weights=None,
           demo_mask=None, per_sample: bool = False, discount=None, nets_=None):
    actor, critic = nets_ or networks(cfg, batch.obs.shape[-1], batch.action.shape[-1])
    opt_a, opt_c = optimisers(cfg)
    obs = _obs(cfg, st, batch.obs)
    y = td_target(cfg, st, batch, key, discount, (actor, critic))
    use_bc = cfg.bc_weight > 0 and demo_mask is not None

    def critic_loss(pc):
        q = critic.apply(pc, obs, batch.action)
        return weighted_mean(jnp.square(q - y), weights), q

    (c_loss, q), gc = jax.value_and_grad(critic_loss, has_aux=True)(st.critic)
    uc, critic_opt = opt_c.update(gc, st.critic_opt, st.critic)
    pc = optim.apply_updates(st.critic, uc)

    def actor_loss(pa):
        pi, penalty = actor_outputs(cfg, actor, pa, obs)
        q_pi = critic.apply(pc, obs, pi)
        loss, aux = -jnp.mean(q_pi) + penalty, {"q_pi": q_pi}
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


def bundle(module, cfg, obs_space, action_space, actor, critic) -> base.AgentFns:
    """DDPG's or TD3's (`module`) functions closed over networks built once from the spaces."""
    return base.from_module(module, cfg, obs_space, action_space, nets={"actor": actor},
                            update_nets={"nets_": (actor, critic)})


def build(cfg: DDPGConfig, obs_space, action_space) -> base.AgentFns:
    """DDPG built once for these spaces (`jaxnav.agents.make`)."""
    check_spaces(obs_space, action_space)
    check_angle_inputs(cfg, obs_space.size)
    return bundle(sys.modules[__name__], cfg, obs_space, action_space,
                  *networks(cfg, obs_space.size, action_space.size))
