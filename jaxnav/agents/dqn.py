"""DQN (Mnih et al. 2015) as pure functions over pytrees: the `jaxnav.agents.base.Agent` protocol.

Reads top to bottom: config and presets, the Q-network, exploration (`act`), the TD target
and the update. It acts in a `Discrete(n)` action space; `jaxnav.agents.qrdqn` reuses
everything here but the network head and the loss.

Presets (`PRESETS`):

* ``robotis``: the ROBOTIS TurtleBot3 stages' Keras agent (robotis_dqn.md): 64 relu -> 64
  relu -> dropout 0.2 -> linear; RMSprop lr 2.5e-4, rho 0.9, eps 1e-6 (Keras: eps outside
  the root); gamma 0.99, batch 64, training from 64 transitions, one update per step, 1e6
  memory; the target net copied whenever an episode ends and, for the first 2000 steps,
  the online net bootstraps itself; epsilon 1.0 times 0.99 per finished episode down to
  0.05. Keras' `mse` over the 5 outputs, with the untaken actions' targets set to the
  prediction, is (Q(s, a) - y)^2 / 5: `loss="mse"` with `loss_scale=1/5`.
* ``robotis-fast``: the ``robotis`` preset with two changes, found by ablation against SB3
  on robotis-stage1 (README "Discrete actions"): no online-net bootstrap (the target net from
  the first update; bootstrapping from the online net inflated max Q to 150-600 within 2000
  steps and locked the greedy policy into circling for the reward) and epsilon decaying
  linearly from 1 to 0.05 over `exploration_steps` transitions (an experiment sets 10 % of
  its run) instead of x0.99 per episode (still 0.79 after 5000 steps of stage 1). Everything
  else (RMSprop, Keras mse, dropout 0.2, target copy per episode, batch 64) is ROBOTIS'.
* ``robotis-sb3like``: ``robotis-fast`` optimised as SB3 does (the ablation's "SB3-like" row):
  Adam lr 2.5e-4, Huber loss, no dropout, target copied every 500 transitions, gradient norm
  clipped at 10; ROBOTIS' 64-64 net, batch 64, one update per step, gamma 0.99 and linear epsilon
  kept. Through `experiments.robotis --stage 4` (60k steps, seeds 0-2) it reached 47/40/48 of 50
  missions against robotis-fast's 47/48/45, so robotis-fast stays the default.
* ``sb3``: stable-baselines3's DQN defaults (the reward-shaping study): 64-64 relu, Adam lr
  1e-4, buffer 1e6, learning_starts 100, batch 32, gamma 0.99, train every 4 steps, target
  copied every 10k steps, epsilon 1 -> 0.05 linearly over `exploration_steps` (SB3: the
  first 10 % of training; an experiment sets it from its budget), Huber loss, gradient
  norm clipped at 10.
* ``reward-shaping-fast``: the reward-shaping task's tuned preset: 64-64, Adam lr 1e-3 decaying
  linearly to 1e-5 over the run (`lr_decay_steps`, the experiment sets it), batch 256, one update
  per vector step, Double DQN, Polyak tau 0.05, value rescaling h (Pohlen et al. 2018), gamma
  0.95, epsilon 1 -> 0.01 over `exploration_steps` (20 % of the run).
* ``parallel``: thousands of envs: per-env epsilon floors spread as in Ape-X
  (eps_i = 0.4 ** (1 + 7 i / (N - 1)), after a linear decay from 1), batch 1024, 2 updates
  per vector step, Polyak target (tau 0.05), Double DQN, LayerNorm, Adam 3e-4.

`double=True` is Double DQN (van Hasselt 2016): the online net picks a' and the target net
values it. Time limits are not terminal: y bootstraps through truncation.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp

from jaxnav import networks as nets
from jaxnav import optim, spaces
from jaxnav.agents import base
from jaxnav.replay import Transition

PyTree = Any

NAME = "dqn"
ACTION_SPACE = spaces.Discrete
INFO_KEYS = ("loss", "q_mean", "q_max")
INFO_WEIGHTS: dict = {}

EPS_SCHEDULES = ("episode", "linear")
TARGET_UPDATES = ("episode", "steps", "polyak")
LOSSES = ("huber", "mse")
OPTIMIZERS = ("adam", "rmsprop")


@dataclass(frozen=True)
class DQNConfig(base.OffPolicyConfig):
    # network
    hidden: Tuple[int, ...] = (64, 64)
    activation: str = "relu"
    dropout: float = 0.0                 # after the last hidden layer, in updates only (Keras)
    layer_norm: bool = False             # PQN-style LayerNorm before each hidden activation
    # optimisation
    optimizer: str = "adam"
    lr: float = 1e-4
    adam_eps: float = 1e-8
    rms_rho: float = 0.9
    rms_eps: float = 1e-6
    max_grad_norm: Optional[float] = None
    lr_end: Optional[float] = None       # linear lr decay lr -> lr_end over `lr_decay_steps` transitions
    lr_decay_steps: int = 0              # 0: constant lr
    loss: str = "huber"                  # "huber" (SB3's smooth L1, delta 1) or "mse"
    loss_scale: float = 1.0
    double: bool = False
    value_rescale: bool = False          # learn h(Q), h(x) = sign(x)(sqrt(|x| + 1) - 1) + 1e-3 x (Pohlen et al. 2018)
    # target network
    target_update: str = "steps"         # "episode": copy when an episode ends; "steps": every N transitions
    target_update_every: int = 10_000    # transitions between copies ("steps")
    tau: float = 0.005                   # "polyak"
    online_bootstrap_steps: int = 0      # bootstrap from the online net for the first N transitions
    # exploration
    eps_schedule: str = "linear"
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay: float = 0.99              # per finished episode ("episode")
    exploration_steps: int = 100_000     # transitions of linear decay ("linear")
    eps_spread: bool = False             # Ape-X per-env floors eps_i = base ** (1 + alpha i / (N - 1))
    spread_base: float = 0.4
    spread_alpha: float = 7.0
    # learning from demonstrations (used only when update() gets a demo_mask): DQfD's large-margin
    # loss (Hester et al. 2018) on the demonstration samples, weight * [max_a (Q(s, a) + l(a_E, a)) -
    # Q(s, a_E)] with l = demo_margin for a != a_E, 0 for the demonstrated a_E (0: off)
    demo_margin_weight: float = 0.0
    demo_margin: float = 0.8

    def validate(self):
        base.OffPolicyConfig.validate(self)
        for name, value, options in (("eps_schedule", self.eps_schedule, EPS_SCHEDULES),
                                     ("target_update", self.target_update, TARGET_UPDATES),
                                     ("loss", self.loss, LOSSES), ("optimizer", self.optimizer, OPTIMIZERS)):
            if value not in options:
                raise ValueError(f"{name}={value!r} is not valid: use one of {list(options)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if not 0 <= self.eps_end <= self.eps_start <= 1:
            raise ValueError(f"need 0 <= eps_end <= eps_start <= 1, got {self.eps_end}, {self.eps_start}")
        if not 0 < self.eps_decay <= 1:
            raise ValueError(f"eps_decay must be in (0, 1], got {self.eps_decay}")
        if self.lr_end is not None and not (0 <= self.lr_end <= self.lr and self.lr_decay_steps >= 1):
            raise ValueError(f"lr_end must be in [0, lr={self.lr}] with lr_decay_steps >= 1, "
                             f"got {self.lr_end}, {self.lr_decay_steps}")
        if self.exploration_steps < 1 or self.target_update_every < 1:
            raise ValueError("exploration_steps and target_update_every must be >= 1")
        if not 0 < self.tau <= 1:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.demo_margin_weight < 0 or self.demo_margin < 0:
            raise ValueError(f"demo_margin_weight and demo_margin must be >= 0, got {self.demo_margin_weight}, "
                             f"{self.demo_margin}")
        return self


ROBOTIS = dict(hidden=(64, 64), dropout=0.2, optimizer="rmsprop", lr=2.5e-4, rms_rho=0.9, rms_eps=1e-6,
               loss="mse", loss_scale=0.2, gamma=0.99, batch_size=64, learning_starts=64,
               buffer_size=1_000_000, update_every=1, updates_per_step=1, target_update="episode",
               online_bootstrap_steps=2000, eps_schedule="episode", eps_start=1.0, eps_decay=0.99, eps_end=0.05)
ROBOTIS_FAST = dict(ROBOTIS, online_bootstrap_steps=0, eps_schedule="linear", exploration_steps=6000)
# robotis-sb3like (docs/robotis.md): the ROBOTIS net, batch and update rate with
# SB3's optimisation: Adam, Huber, no dropout, target copied every 500 transitions, grad-norm 10 (harness
# stage 4, 60k: 20/18/19 of 20 missions; the CLI's 50 missions: 47/40/48, robotis-fast 47/48/45)
ROBOTIS_SB3LIKE = dict(ROBOTIS_FAST, dropout=0.0, optimizer="adam", adam_eps=1e-8, loss="huber", loss_scale=1.0,
                       target_update="steps", target_update_every=500, max_grad_norm=10.0)
SB3 = dict(hidden=(64, 64), optimizer="adam", lr=1e-4, adam_eps=1e-8, max_grad_norm=10.0, loss="huber",
           gamma=0.99, batch_size=32, learning_starts=100, random_steps=100, buffer_size=1_000_000,
           update_every=4, updates_per_step=1, target_update="steps", target_update_every=10_000,
           eps_schedule="linear", eps_start=1.0, eps_end=0.05, exploration_steps=100_000)
PARALLEL = dict(hidden=(256, 256), layer_norm=True, optimizer="adam", lr=3e-4, max_grad_norm=10.0, loss="huber",
                double=True, gamma=0.99, batch_size=1024, learning_starts=8192, buffer_size=1_000_000,
                update_every=1, updates_per_step=2, target_update="polyak", tau=0.05, eps_schedule="linear",
                eps_start=1.0, eps_end=0.01, exploration_steps=200_000, eps_spread=True)
# reward-shaping (docs/reward-shaping.md): many updates early, lr annealed so the
# last snapshot's greedy policy is settled (constant lr 1e-3 left 2-cycles such as action 1 <-> 7),
# Pohlen's h(Q) for the -d^2 reward's Q in the thousands, gamma 0.95 (wider action gaps), eps to 0.01
REWARD_SHAPING_FAST = dict(hidden=(64, 64), optimizer="adam", lr=1e-3, lr_end=1e-5, lr_decay_steps=96_000,
                           max_grad_norm=10.0, loss="huber", double=True, value_rescale=True, gamma=0.95,
                           batch_size=256, learning_starts=1000, random_steps=0, buffer_size=200_000, update_every=1,
                           updates_per_step=1, target_update="polyak", tau=0.05, eps_schedule="linear",
                           eps_start=1.0, eps_end=0.01, exploration_steps=19_200)
PRESETS = {name: DQNConfig(**values) for name, values in
           (("robotis", ROBOTIS), ("robotis-fast", ROBOTIS_FAST), ("robotis-sb3like", ROBOTIS_SB3LIKE), ("sb3", SB3),
                                      ("parallel", PARALLEL), ("reward-shaping-fast", REWARD_SHAPING_FAST))}


def make_config(preset: str, **overrides) -> DQNConfig:
    return base.make_config(PRESETS, "DQN", preset, overrides)


def check_spaces(obs_space, action_space, name: str = NAME) -> None:
    """ValueError before anything compiles when a Q-learner cannot work with these spaces."""
    base.check_action_space(name, ACTION_SPACE, action_space)
    if len(getattr(obs_space, "shape", ())) != 1:
        raise ValueError(f"{name} needs flat observations (an MLP); this env has {obs_space.describe()}")


# ---------------------------------------------------------------------------
# Q-network: obs -> [n_actions * heads] (heads = 1 for DQN, the quantiles for QR-DQN)

@dataclass(frozen=True)
class QNet:
    obs_size: int
    n_actions: int
    hidden: Tuple[int, ...]
    activation: str = "relu"
    layer_norm: bool = False
    dropout: float = 0.0
    heads: int = 1

    def _mlp(self):
        # Glorot-uniform output layer (Keras' and a torch Linear's scale), not DDPG's tiny one
        return nets.MLP(self.obs_size, tuple(self.hidden), self.n_actions * self.heads, self.activation,
                        "linear", self.layer_norm, final_scale=None)

    def init(self, key):
        return self._mlp().init(key)

    def apply(self, params, obs, dropout_key=None):
        """[..., n_actions] (heads = 1) or [..., n_actions, heads]. With `dropout_key`, the
        last hidden layer's units are dropped with probability `dropout` (inverted scaling)."""
        act = nets._act(self.activation)
        x = obs
        for layer in params[:-1]:
            x = nets.dense(layer, x)
            if "ln" in layer:
                x = nets.layer_norm(layer["ln"], x)
            x = act(x)
        if dropout_key is not None and self.dropout > 0:
            keep = jax.random.bernoulli(dropout_key, 1.0 - self.dropout, x.shape)
            x = jnp.where(keep, x / (1.0 - self.dropout), 0.0)
        out = nets.dense(params[-1], x)
        if self.heads == 1:
            return out
        return out.reshape(out.shape[:-1] + (self.n_actions, self.heads))


def network(cfg, obs_size: int, n_actions: int) -> QNet:
    return QNet(obs_size, n_actions, tuple(cfg.hidden), cfg.activation, cfg.layer_norm, cfg.dropout,
                int(getattr(cfg, "n_quantiles", 1)))


def q_network(cfg, params, obs_size: int, net: Optional[QNet] = None) -> QNet:
    """`net` (the one `build` made from the spaces); the module form (net None) makes it here from
    the output layer's size, as MLP.apply takes its sizes from the parameters."""
    if net is not None:
        return net
    return network(cfg, obs_size, params[-1]["b"].shape[-1] // int(getattr(cfg, "n_quantiles", 1)))


def q_values(cfg, params, obs, net: Optional[QNet] = None, dropout_key=None):
    """Q(s, .) [..., n_actions]: the mean over quantiles for QR-DQN."""
    out = q_network(cfg, params, obs.shape[-1], net).apply(params, obs, dropout_key)
    return out if out.ndim == obs.ndim else jnp.mean(out, -1)


def lr_factor(cfg, st) -> jax.Array:
    """The learning rate now over `cfg.lr` (linear decay to `lr_end` over `lr_decay_steps` transitions)."""
    if cfg.lr_end is None:
        return jnp.ones(())
    frac = jnp.minimum(st.steps.astype(jnp.float32) / cfg.lr_decay_steps, 1.0)
    return 1.0 + frac * (cfg.lr_end / cfg.lr - 1.0)


def optimiser(cfg):
    if cfg.optimizer == "rmsprop":
        return optim.RMSprop(cfg.lr, rho=cfg.rms_rho, eps=cfg.rms_eps, max_grad_norm=cfg.max_grad_norm)
    return optim.Adam(cfg.lr, eps=cfg.adam_eps, max_grad_norm=cfg.max_grad_norm)


# ---------------------------------------------------------------------------
# Agent state, acting

class AgentState(NamedTuple):
    q: PyTree
    target_q: PyTree
    opt: PyTree
    eps: jax.Array          # scalar: the schedule's epsilon now
    eps_floor: jax.Array    # [num_envs]: per-env floor (Ape-X spread), eps_end otherwise
    steps: jax.Array        # int32: transitions acted
    episodes: jax.Array     # int32: episodes finished
    synced: jax.Array       # int32: episodes / copy blocks at the last target copy
    updates: jax.Array      # int32: gradient updates done


def init(cfg: DQNConfig, key, obs_space, action_space, num_envs: int) -> AgentState:
    check_spaces(obs_space, action_space)
    params = network(cfg, obs_space.size, action_space.n).init(key)
    if cfg.eps_spread and num_envs > 1:
        i = jnp.arange(num_envs, dtype=jnp.float32)
        floor = cfg.spread_base ** (1.0 + cfg.spread_alpha * i / (num_envs - 1))
    else:
        floor = jnp.full((num_envs,), cfg.eps_end, jnp.float32)
    zero = jnp.zeros((), jnp.int32)
    return AgentState(params, params, optimiser(cfg).init(params), jnp.asarray(cfg.eps_start, jnp.float32),
                      floor.astype(jnp.float32), zero, zero, zero, zero)


def policy(cfg, st: AgentState, obs, net: Optional[QNet] = None):
    """Greedy actions (no dropout: Keras' predict). `net`: the Q-network `build` made (None: made here)."""
    return jnp.argmax(q_values(cfg, st.q, obs, net), -1).astype(jnp.int32)


def epsilon(cfg, st: AgentState, finished):
    """The schedule's epsilon after `finished` more episodes and the transitions acted so far."""
    if cfg.eps_schedule == "episode":
        return jnp.maximum(st.eps * cfg.eps_decay ** finished, cfg.eps_end)
    frac = jnp.minimum(st.steps.astype(jnp.float32) / cfg.exploration_steps, 1.0)
    return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)


def act(cfg, st: AgentState, obs, key, new_episode, net: Optional[QNet] = None):
    """Vectorised epsilon-greedy over a batch [N, obs]; `new_episode` [N] marks envs whose
    previous episode just ended (the first call's all-True start is not an ending)."""
    n = obs.shape[0]
    finished = jnp.where(st.steps > 0, jnp.sum(new_episode.astype(jnp.int32)), 0)
    eps = epsilon(cfg, st, finished.astype(jnp.float32))
    eps_env = jnp.maximum(eps, st.eps_floor) if cfg.eps_spread else jnp.full((n,), eps)
    k_pick, k_coin = jax.random.split(key)
    net = q_network(cfg, st.q, obs.shape[-1], net)
    greedy = policy(cfg, st, obs, net)
    rand = jax.random.randint(k_pick, (n,), 0, net.n_actions, jnp.int32)
    action = jnp.where(jax.random.uniform(k_coin, (n,)) < eps_env, rand, greedy)
    return action, st._replace(eps=eps, steps=st.steps + n, episodes=st.episodes + finished)


def observe(cfg, st, obs):
    return st


warmup_action = base.warmup_action


def metrics(st: AgentState) -> dict:
    return {"eps": st.eps}


# ---------------------------------------------------------------------------
# Target network, TD target, update

def sync_target(cfg, st: AgentState) -> AgentState:
    """Copy (or Polyak-average) the online net into the target net as `target_update` says."""
    if cfg.target_update == "polyak":
        return st._replace(target_q=nets.polyak(st.target_q, st.q, cfg.tau))
    mark = st.episodes if cfg.target_update == "episode" else st.steps // cfg.target_update_every
    copy = mark != st.synced
    target = jax.tree.map(lambda t, q: jnp.where(copy, q, t), st.target_q, st.q)
    return st._replace(target_q=target, synced=mark)


def bootstrap_params(cfg, st: AgentState):
    """The net the TD target bootstraps from: the online one for the first `online_bootstrap_steps`."""
    if cfg.online_bootstrap_steps <= 0:
        return st.target_q
    early = st.steps <= cfg.online_bootstrap_steps
    return jax.tree.map(lambda q, t: jnp.where(early, q, t), st.q, st.target_q)


def next_action(cfg, st: AgentState, next_obs, target_params, net: Optional[QNet] = None):
    """a' = argmax Q_online(s') (Double DQN) or argmax Q_target(s')."""
    params = st.q if cfg.double else target_params
    return jnp.argmax(q_values(cfg, params, next_obs, net), -1)


H_EPS = 1e-3


def h(x):
    """Pohlen et al. (2018)'s value rescaling h(x) = sign(x)(sqrt(|x| + 1) - 1) + eps x (monotonic)."""
    return jnp.sign(x) * (jnp.sqrt(jnp.abs(x) + 1.0) - 1.0) + H_EPS * x


def h_inv(x):
    """The inverse of `h`."""
    a = jnp.sqrt(1.0 + 4.0 * H_EPS * (jnp.abs(x) + 1.0 + H_EPS))
    return jnp.sign(x) * (jnp.square((a - 1.0) / (2.0 * H_EPS)) - 1.0)


def td_target(cfg, st: AgentState, batch: Transition, discount=None, net: Optional[QNet] = None):
    """y = r + gamma (1 - terminated) Q_bootstrap(s', a'), in reward_scale units; `discount`
    [B] (n-step returns: gamma^k per sample) replaces gamma."""
    tp = bootstrap_params(cfg, st)
    a_next = next_action(cfg, st, batch.next_obs, tp, net)
    q_next = jnp.take_along_axis(q_values(cfg, tp, batch.next_obs, net), a_next[:, None], 1)[:, 0]
    gamma = cfg.gamma if discount is None else discount
    if cfg.value_rescale:   # the net holds h(Q): y = h(r + gamma h^-1(Q'))
        return jax.lax.stop_gradient(h(batch.reward * cfg.reward_scale + gamma * (1.0 - batch.terminated) * h_inv(q_next)))
    y = batch.reward * cfg.reward_scale + gamma * (1.0 - batch.terminated) * q_next
    return jax.lax.stop_gradient(y)


def td_loss(cfg, td):
    """Per-sample loss of td = Q(s, a) - y: Huber (delta 1, SB3's smooth L1) or squared."""
    if cfg.loss == "huber":
        a = jnp.abs(td)
        return cfg.loss_scale * jnp.where(a <= 1.0, 0.5 * td * td, a - 0.5)
    return cfg.loss_scale * td * td


def margin_loss(cfg, q, action, demo_mask):
    """DQfD's large-margin loss (Hester et al. 2018) averaged over the demonstration samples:
    max_a (Q(s, a) + l(a_E, a)) - Q(s, a_E), l = `cfg.demo_margin` for a != a_E and 0 for a_E, so it is
    0 only where the demonstrated action leads every other by the margin. q [B, n_actions] (the net's
    units), action [B] the demonstrated actions, demo_mask [B] 0/1."""
    a = action.astype(jnp.int32)
    other = 1.0 - jax.nn.one_hot(a, q.shape[-1], dtype=q.dtype)
    q_e = jnp.take_along_axis(q, a[:, None], 1)[:, 0]
    per = jnp.max(q + cfg.demo_margin * other, -1) - q_e
    m = demo_mask.astype(q.dtype)
    return jnp.sum(m * per) / jnp.maximum(jnp.sum(m), 1.0)


def update(cfg: DQNConfig, st: AgentState, batch: Transition, key, weights=None, demo_mask=None,
           per_sample: bool = False, discount=None, net: Optional[QNet] = None):
    net = q_network(cfg, st.q, batch.obs.shape[-1], net)
    st = sync_target(cfg, st)
    y = td_target(cfg, st, batch, discount, net)
    drop_key = key if cfg.dropout > 0 else None

    def loss_fn(params):
        q = q_values(cfg, params, batch.obs, net, drop_key)
        q_sa = jnp.take_along_axis(q, batch.action[:, None].astype(jnp.int32), 1)[:, 0]
        per = td_loss(cfg, q_sa - y)
        loss = jnp.mean(per) if weights is None else jnp.mean(weights * per)
        if cfg.demo_margin_weight > 0 and demo_mask is not None:
            loss = loss + cfg.demo_margin_weight * margin_loss(cfg, q, batch.action, demo_mask)
        return loss, (q, q_sa)

    (loss, (q, q_sa)), grads = jax.value_and_grad(loss_fn, has_aux=True)(st.q)
    upd, opt = optimiser(cfg).update(grads, st.opt, st.q)
    upd = jax.tree.map(lambda u: u * lr_factor(cfg, st), upd)   # Adam / RMSprop updates are linear in lr
    st = st._replace(q=optim.apply_updates(st.q, upd), opt=opt, updates=st.updates + 1)
    un = h_inv if cfg.value_rescale else (lambda x: x)
    info = {"loss": loss, "q_mean": jnp.mean(un(q_sa)) / cfg.reward_scale,
            "q_max": jnp.mean(un(jnp.max(q, -1))) / cfg.reward_scale}
    if per_sample:
        info.update(td_error=jax.lax.stop_gradient(q_sa - y), q_sa=jax.lax.stop_gradient(q_sa),
                    q_pi=jax.lax.stop_gradient(jnp.max(q, -1)))
    return st, info


def bundle(module, cfg, obs_space, action_space) -> base.AgentFns:
    """DQN's or QR-DQN's (`module`) functions closed over the Q-network built once from the spaces."""
    net = network(cfg, obs_space.size, action_space.n)
    return base.from_module(module, cfg, obs_space, action_space, nets={"net": net}, update_nets={"net": net})


def build(cfg: DQNConfig, obs_space, action_space) -> base.AgentFns:
    """DQN built once for these spaces (`jaxnav.agents.make`)."""
    check_spaces(obs_space, action_space)
    return bundle(sys.modules[__name__], cfg, obs_space, action_space)
