"""Trivial policies to score beside a learner, on the learner's own test.

Each baseline is a `Baseline`: an object with the agent protocol's `policy(cfg, state, obs)`
(batched observations in, batched actions out, jittable), so the evaluation code that scores a
trained agent scores it unchanged (`jaxnav.trainer.evaluate(env, baseline, None, baseline.state,
key)`; the biped's and the discrete studies' own tests take it the same way). A learned result means
something only where it beats these on the same missions.

    random_policy(env.action_space)   uniform actions (a fresh draw every step)
    constant_policy(action)           the same action every step (the biped's zero action: what an
                                      untrained tanh actor outputs)
    lidar_controller(env)             the corridor / maze: gap-following toward the target from the
                                      lidar and the target's bearing (`jaxnav.demos.expert`)
    heading_controller(env)           the ROBOTIS stages: the action that turns the robot most
                                      nearly onto the goal's heading (observation [24])
    turn_then_drive(env)              the reward-shaping task: spin on the spot toward the target,
                                      then drive straight (reads the heading: `observe_heading=True`)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import spaces



def _config(env):
    """The task's config under any wrappers (brax's keep the inner env as `.env`)."""
    seen = env
    for _ in range(32):
        if hasattr(seen, "config"):
            return seen.config
        seen = getattr(seen, "env", None)
        if seen is None:
            break
    raise TypeError(f"{type(env).__name__} has no task config")


@dataclass(frozen=True)
class Baseline:
    """A fixed policy: `policy(cfg, state, obs)` as an agent module's, with its own `state`."""
    name: str
    fn: Callable[[Any, jax.Array], jax.Array]   # (state, obs [N, D]) -> actions [N, ...]
    state: Any = None

    def policy(self, cfg, state, obs):
        return self.fn(state, obs)


def random_policy(action_space, seed: int = 0) -> Baseline:
    """Uniform random actions over `action_space` (a Box with bounds, or Discrete), a fresh draw every
    step from a NumPy generator seeded with `seed`. A policy has no key of its own, so the draws come
    from the host through an ordered `io_callback`: once per step, in step order, reproducibly."""
    from jax.experimental import io_callback
    rng = np.random.default_rng(seed)
    if isinstance(action_space, spaces.Discrete):
        n = int(action_space.n)

        def host(batch):
            return rng.integers(0, n, int(batch.shape[0])).astype(np.int32)
        dtype, tail = jnp.int32, ()
    else:
        low, high = action_space.low_array, action_space.high_array
        if not np.all(np.isfinite(low)) or not np.all(np.isfinite(high)):
            raise ValueError("random_policy needs a bounded Box (or Discrete) action space")

        def host(batch):
            return rng.uniform(low, high, (int(batch.shape[0]),) + low.shape).astype(np.float32)
        dtype, tail = jnp.float32, tuple(low.shape)

    def fn(_, obs):
        n_rows = jnp.zeros((obs.shape[0],), jnp.int32)
        return io_callback(host, jax.ShapeDtypeStruct((obs.shape[0],) + tail, dtype), n_rows, ordered=True)
    return Baseline("random", fn)


def constant_policy(action, name: str | None = None) -> Baseline:
    """`action` (an array of the action's shape) at every step; the action is the state, so one
    compiled evaluation scores any number of constants."""
    action = jnp.asarray(action, jnp.float32)

    def fn(a, obs):
        return jnp.broadcast_to(a, (obs.shape[0],) + a.shape)
    label = name or "constant " + ", ".join(f"{float(v):g}" for v in np.asarray(action).reshape(-1))
    return Baseline(label, fn, action)


def lidar_controller(env) -> Baseline:
    """The scripted gap-follower of `jaxnav.demos.expert` (lidar ranges, target distance and
    bearing: what the agent sees), called from the jitted rollout through `jax.pure_callback`."""
    from jaxnav.demos.expert import expert_for
    follower = expert_for(env)

    def host(obs):
        obs = np.asarray(obs)
        return np.stack([follower(o) for o in obs]).astype(np.float32) if len(obs) else np.zeros((0, 2), np.float32)

    def fn(_, obs):
        shape = jax.ShapeDtypeStruct((obs.shape[0], 2), jnp.float32)
        return jax.pure_callback(host, shape, obs)
    return Baseline("scripted lidar controller", fn)


def heading_controller(env) -> Baseline:
    """ROBOTIS: observation [24] is the goal's bearing in the robot frame; action a turns at
    ((n - 1) / 2 - a) * max_angular / 2 rad/s for one control step. Pick the action whose turn
    over that step leaves the smallest bearing (greedy, blind to obstacles)."""
    cfg = _config(env)
    n = int(cfg.num_actions)
    turns = ((n - 1) / 2 - jnp.arange(n, dtype=jnp.float32)) * cfg.max_angular * 0.5 * cfg.control_dt

    def fn(_, obs):
        bearing = obs[:, 24]
        err = jnp.abs(jnp.angle(jnp.exp(1j * (bearing[:, None] - turns[None, :]))))
        return jnp.argmin(err, axis=-1).astype(jnp.int32)
    return Baseline("greedy heading controller", fn)


# the reward-shaping task's (left, right) wheel table (jaxnav.envs.reward_shaping.WHEELS): index 0
# drives straight, 1 / 3 arc right / left on one wheel, 2 / 6 spin clockwise / counter-clockwise
_STRAIGHT, _ARC_CW, _ARC_CCW, _SPIN_CW, _SPIN_CCW = 0, 1, 3, 2, 6


def turn_then_drive(env, tolerance: float = 0.3, arc: float = 0.9) -> Baseline:
    """Reward shaping: spin toward the target, then drive straight once the heading error is within
    `tolerance` rad (a spin turns about 0.6 rad per step, so a tighter band would only oscillate),
    arcing on one wheel in between (within `arc` rad). Needs the heading in the observation: an env
    made with `observe_heading=True` (obs[:4] = x, y, cos yaw, sin yaw); the task and its score are
    the study's."""
    cfg = _config(env)
    if not getattr(cfg, "observe_heading", False):
        raise ValueError("turn_then_drive reads the heading: make the env with observe_heading=True")
    target = jnp.asarray(cfg.target, jnp.float32)
    from jaxnav.envs.reward_shaping import WHEELS
    assert [WHEELS[i] for i in (_STRAIGHT, _ARC_CW, _ARC_CCW, _SPIN_CW, _SPIN_CCW)] == [
        (1, 1), (1, 0), (0, 1), (1, -1), (-1, 1)]

    def fn(_, obs):
        pos, yaw = obs[:, :2], jnp.arctan2(obs[:, 3], obs[:, 2])
        want = jnp.arctan2(target[1] - pos[:, 1], target[0] - pos[:, 0])
        err = jnp.angle(jnp.exp(1j * (want - yaw)))
        turn = jnp.where(jnp.abs(err) < arc, jnp.where(err > 0, _ARC_CCW, _ARC_CW),
                         jnp.where(err > 0, _SPIN_CCW, _SPIN_CW))
        return jnp.where(jnp.abs(err) < tolerance, _STRAIGHT, turn).astype(jnp.int32)
    return Baseline("scripted turn-then-drive", fn)


def constant_grid(values=(-1.0, 0.0, 1.0), dims: int = 3) -> np.ndarray:
    """Every combination of `values` over `dims` action components: [len(values) ** dims, dims]."""
    mesh = np.meshgrid(*([np.asarray(values, np.float32)] * dims), indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], -1)


__all__ = ["Baseline", "random_policy", "constant_policy", "lidar_controller", "heading_controller",
           "turn_then_drive", "constant_grid"]

