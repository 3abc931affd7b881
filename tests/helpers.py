"""Shared test helpers (imported by the test files; no test file imports another).

`PointEnv`: a tiny stand-in env (a 2-D point that must reach a goal); `wrap`: a batched wrapper
that follows the trainer's contract (one key in, N envs, auto-reset, time limit).
"""
import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State

from jaxnav import spaces
from jaxnav.envs.base import NAVIGATION, JaxnavEnv


# ---------------------------------------------------------------------------
# Stand-in env: a point in [-1, 1]^2, velocity control, goal at radius 0.6.

class PointEnv(JaxnavEnv):
    dt = 0.1
    outcomes = NAVIGATION   # success (arrive), collision (crash: leaving the square), timeout

    def __init__(self, nan_after: int = -1, goal_radius: float = 0.6):
        self.nan_after = nan_after  # >= 0: reward turns NaN after that many steps
        self.goal_radius = goal_radius

    @property
    def observation_space(self):
        return spaces.Box(-np.inf, np.inf, (4,))

    @property
    def action_space(self):
        return spaces.Box(-1.0, 1.0, (2,))

    def position(self, state):
        return state.info["pos"]

    def target_position(self, state):
        return state.info["target"]

    def reset(self, rng):
        ang = jax.random.uniform(rng, (), minval=-jnp.pi, maxval=jnp.pi)
        goal = self.goal_radius * jnp.array([jnp.cos(ang), jnp.sin(ang)])
        pos = jnp.zeros(2)
        z = jnp.zeros(())
        info = {"pos": pos, "target": goal, "t": jnp.zeros((), jnp.int32)}
        metrics = {"crash": z, "arrive": z, "distance": jnp.linalg.norm(goal - pos)}
        return State(None, self._obs(pos, goal), z, z, metrics, info)

    def _obs(self, pos, goal):
        return jnp.concatenate([pos, goal - pos])

    def step(self, state, action):
        pos, goal = state.info["pos"], state.info["target"]
        new = pos + 0.1 * jnp.clip(action, -1, 1)
        d0, d1 = jnp.linalg.norm(goal - pos), jnp.linalg.norm(goal - new)
        arrive = (d1 < 0.1).astype(jnp.float32)
        crash = (jnp.max(jnp.abs(new)) > 1.0).astype(jnp.float32)
        reward = 10.0 * (d0 - d1) + 10.0 * arrive - 10.0 * crash
        t = state.info["t"] + 1
        if self.nan_after >= 0:
            reward = jnp.where(t > self.nan_after, jnp.nan, reward)
        done = jnp.maximum(arrive, crash)
        info = {**state.info, "pos": new, "t": t}
        metrics = {"crash": crash, "arrive": arrive, "distance": d1}
        return state.replace(obs=self._obs(new, goal), reward=reward, done=done,
                             metrics=metrics, info=info)


class BatchedAutoReset:
    """The training-wrapper contract: one key in, N envs, auto-reset, time limit."""

    def __init__(self, env, num_envs, episode_length):
        self.env, self.n, self.T = env, num_envs, episode_length
        self.action_size = env.action_size
        self.observation_size = env.observation_size

    def reset(self, rng):
        k_env, k_next = jax.random.split(rng)
        s = jax.vmap(self.env.reset)(jax.random.split(k_env, self.n))
        z = jnp.zeros((self.n,))
        info = {**s.info, "steps": jnp.zeros((self.n,), jnp.int32), "rng": jax.random.split(k_next, self.n),
                "next_obs": s.obs, "terminated": z, "truncated": z}
        return s.replace(info=info)

    def step(self, state, action):
        inner_info = {k: v for k, v in state.info.items()
                      if k not in ("steps", "rng", "next_obs", "terminated", "truncated")}
        ns = jax.vmap(self.env.step)(state.replace(info=inner_info), action)
        steps = state.info["steps"] + 1
        terminated = ns.done
        truncated = jnp.where((steps >= self.T) & (terminated == 0), 1.0, 0.0)
        done = jnp.maximum(terminated, truncated)
        keys = jax.vmap(jax.random.split)(state.info["rng"])
        fresh = jax.vmap(self.env.reset)(keys[:, 0])
        pick = lambda a, b: jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)) > 0, a, b)
        info = jax.tree.map(pick, fresh.info, ns.info)
        info.update(steps=jnp.where(done > 0, 0, steps), rng=keys[:, 1], next_obs=ns.obs,
                    terminated=terminated, truncated=truncated)
        return ns.replace(obs=pick(fresh.obs, ns.obs), done=done, info=info)


def wrap(env, num_envs, episode_length):
    return BatchedAutoReset(env, num_envs, episode_length)
