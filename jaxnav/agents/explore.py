"""Exploration noise for continuous actions in [-1, 1], shared by DDPG and TD3.

`cfg.noise` picks the kind (fields of `NoiseConfig`):

* ``"epsilon"`` (the collision-avoidance study): with probability eps an action gets
  (u - 0.5) * 0.4 on every dimension, or u * 0.8 on the action space's `one_sided`
  dimensions (the study's u * 0.4 on its sigmoid-scaled forward speed), u ~ U[0, 1);
  eps decays by `eps_decay` per transition down to `eps_min`.
* ``"ou"``: Ornstein-Uhlenbeck noise per env (keras-rl's theta, sigma, dt), restarted at
  each new episode.
* ``"gaussian"``: N(0, sigma^2) with a per-env sigma ~ U[sigma_min, sigma_max], redrawn
  when that env's episode ends (many envs explore at many scales at once).
* ``"none"``.

Actions are clipped back into [-1, 1] afterwards.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Tuple

import jax
import jax.numpy as jnp

KINDS = ("epsilon", "ou", "gaussian", "none")


@dataclass(frozen=True)
class NoiseConfig:
    noise: str = "gaussian"
    eps_start: float = 0.9        # 'epsilon': chance to perturb an action
    eps_decay: float = 0.99995    # per transition
    eps_min: float = 0.0
    ou_theta: float = 0.15
    ou_sigma: float = 0.3
    ou_dt: float = 0.01
    sigma_min: float = 0.1        # 'gaussian': per-env sigma ~ U[sigma_min, sigma_max],
    sigma_max: float = 0.1        # redrawn when that env's episode ends
    # 'gaussian': correlation of each env's noise from one step to the next, an AR(1) process
    # x' = rho x + sqrt(1 - rho^2) e (stationary N(0, 1), times the env's sigma), restarted at each
    # new episode. 0: white noise; 0.9 at 10 Hz keeps a turn or a straight run going for about a second,
    # so exploration covers distance instead of jittering in place.
    noise_rho: float = 0.0
    # 'gaussian': a per-dimension factor on the noise (one per action; (): 1 everywhere). The biped's
    # ankle extension explores its ankle, which acts on the servo within a control step, at a fraction
    # of the pattern generator's scale (whose parameters smooth their noise).
    noise_scale: Tuple[float, ...] = ()

    def validate(self):
        if self.noise not in KINDS:
            raise ValueError(f"unknown noise {self.noise!r}; known: {KINDS}")
        if not 0 <= self.sigma_min <= self.sigma_max:
            raise ValueError(f"need 0 <= sigma_min <= sigma_max, got {self.sigma_min}, {self.sigma_max}")
        if any(not v >= 0 for v in self.noise_scale):
            raise ValueError(f"noise_scale must be >= 0 per dimension, got {self.noise_scale}")
        if not 0 <= self.noise_rho < 1:
            raise ValueError(f"noise_rho must be in [0, 1), got {self.noise_rho}")
        return self


class ExploreState(NamedTuple):
    eps: jax.Array        # scalar: 'epsilon' perturbation probability
    ou: jax.Array         # [num_envs, action_size]: Ornstein-Uhlenbeck state ('gaussian' with noise_rho: AR(1) state)
    sigma: jax.Array      # [num_envs]: per-env Gaussian sigma
    one_sided: jax.Array  # [action_size] bool: the action space's one-sided dimensions


def init(cfg, key, num_envs: int, action_space) -> ExploreState:
    size = action_space.size
    sided = jnp.zeros((size,), bool)
    if action_space.one_sided:
        sided = sided.at[jnp.array(action_space.one_sided, jnp.int32)].set(True)
    sigma = jax.random.uniform(key, (num_envs,), minval=cfg.sigma_min, maxval=cfg.sigma_max)
    return ExploreState(jnp.asarray(cfg.eps_start, jnp.float32), jnp.zeros((num_envs, size)), sigma, sided)


def explore(cfg, es: ExploreState, action, key, new_episode):
    """Perturb a batch of deterministic actions [N, A]; `new_episode` [N] marks envs whose
    observation starts a fresh episode (their noise state restarts)."""
    n, a_dim = action.shape
    k1, k2, k3 = jax.random.split(key, 3)
    if cfg.noise == "epsilon":
        u = jax.random.uniform(k1, (n, a_dim))
        noise = jnp.where(es.one_sided, u * 0.8, (u - 0.5) * 0.4)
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
        e = jax.random.normal(k1, action.shape)
        if cfg.noise_rho > 0:
            # a fresh episode starts from the stationary distribution, not from zero
            prev = jnp.where(new_episode[:, None], jax.random.normal(k2, action.shape), es.ou)
            e = cfg.noise_rho * prev + jnp.sqrt(1.0 - cfg.noise_rho ** 2) * e
            es = es._replace(ou=e)
        if cfg.noise_scale:
            if len(cfg.noise_scale) != a_dim:
                raise ValueError(f"noise_scale has {len(cfg.noise_scale)} values for {a_dim} actions")
            e = e * jnp.asarray(cfg.noise_scale, e.dtype)
        action = action + sigma[:, None] * e
        es = es._replace(sigma=sigma)
    return jnp.clip(action, -1.0, 1.0), es
