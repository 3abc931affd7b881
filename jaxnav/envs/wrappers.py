"""Batching, time limits and auto-reset with fresh draws.

brax's stock `AutoResetWrapper` swaps a finished env back to the state it had after the
very first reset, so every episode of that env would chase the same target. Here a
finished env is reset with a new key: new target, new sensor noise.

For our trainer::

    benv = wrap_for_training(env, num_envs=4096)          # time limit: env.episode_length
    state = benv.reset(jax.random.PRNGKey(0))        # one key -> a batch of 4096 envs
    state = benv.step(state, actions)                # (4096, 2)
    # state.obs: what to act on next (already reset where an episode ended)
    # state.info['next_obs']: s' reached by this step, before any reset (store it in replay)
    # state.info['terminated'], state.info['truncated']: why it ended (bootstrap through truncation)

For brax's own trainers pass `wrap_env_fn=brax_wrap` (same signature as
`brax.envs.wrappers.training.wrap`). `DiscreteActions(env, table)` turns a continuous-action
task into a discrete one (an index picks a row of the table); `ObservationHistory(env, k)`
shows the agent its last k observations; `Odometry(env, time=True, pose=False)` adds the
episode's clock (and the odometry pose); `RobotNoise(env, ...)` adds dropped beams, one step of
command latency and wheel-speed noise (what a real robot adds). The info keys are named in
`jaxnav.envs.keys`.
"""
from __future__ import annotations

from typing import Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, Wrapper
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

from jaxnav import spaces
from jaxnav.envs import base, keys


class TimeLimit(Wrapper):
    """Ends an episode after `episode_length` steps as a truncation (not a termination)."""

    def __init__(self, env: Env, episode_length: int):
        super().__init__(env)
        if int(episode_length) < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        self.episode_length = int(episode_length)

    def reset(self, rng):
        state = self.env.reset(rng)
        state.info[keys.STEPS] = jnp.zeros(jnp.shape(state.done), jnp.int32)
        state.info[keys.TRUNCATION] = state.info[keys.TRUNCATED]
        return state

    def step(self, state, action):
        steps = state.info[keys.STEPS] + 1
        state = self.env.step(state, action)
        state.info[keys.STEPS] = steps
        out_of_time = steps >= self.episode_length
        truncated = jnp.where(out_of_time, 1.0 - state.info[keys.TERMINATED], 0.0)
        state.info[keys.TRUNCATED] = truncated
        state.info[keys.TRUNCATION] = truncated   # brax's name for the same flag
        return state.replace(done=jnp.maximum(state.done, out_of_time.astype(state.done.dtype)))


def _select(done, fresh, current):
    def where(a, b):
        d = jnp.reshape(done, done.shape + (1,) * (a.ndim - done.ndim)) > 0
        return jnp.where(d, a, b)
    return jax.tree.map(where, fresh, current)


class FreshAutoReset(Wrapper):
    """Resets each finished env of a batch with its own new key (a drop-in for brax's AutoResetWrapper).

    In a batch only a few envs finish at any step, so the reset is computed for at most
    1/16 of the batch, gathered by index, and scattered back; a step where more envs
    finish at once (e.g. all hit the time limit together) repeats that until every finished
    env is reset. The program holds the env's reset once (a second, full-batch copy of it
    was a fifth of the training chunk's compile), and a step where no env finished skips it.
    """

    reset_budget_fraction = 16

    def reset(self, rng):
        state = self.env.reset(rng)
        state.info[keys.NEXT_OBS] = state.obs
        return state

    def step(self, state, action):
        nstate = self.env.step(state, action)
        done = nstate.done > 0
        budget = done.shape[0] // self.reset_budget_fraction if done.ndim == 1 else 0
        if budget < 1:
            return self._reset_where(nstate, done)
        n = done.shape[0]

        def reset_next(carry):
            s, left = carry
            idx = jnp.nonzero(left, size=budget, fill_value=n)[0]   # n: out of range, dropped below
            return self._reset_some(s, idx), left.at[idx].set(False, mode="drop")

        out, _ = jax.lax.while_loop(lambda c: jnp.any(c[1]), reset_next, (nstate, done))
        return out.replace(info={**out.info, keys.NEXT_OBS: nstate.obs})

    # The reset is drawn from the env's own next key. Where the env goes on instead,
    # that key's draws for the reset are thrown away and its state keeps the key, so
    # no random number is ever used twice; this saves a second key stream per env.

    def _merge(self, nstate, fresh, put):
        fields = getattr(self.unwrapped, "reset_fields", lambda: None)()  # a plain brax Env: None
        if fields is None:
            pipeline_state = put(fresh.pipeline_state, nstate.pipeline_state)
        else:  # only what a step changes needs replacing; the rest is identical in both
            pipeline_state = nstate.pipeline_state.replace(**{
                f: put(getattr(fresh.pipeline_state, f), getattr(nstate.pipeline_state, f)) for f in fields})
        info = dict(nstate.info)
        for key, value in fresh.info.items():
            if key not in keys.TRANSITION_KEYS and key in info:
                info[key] = put(value, info[key])
        info[keys.NEXT_OBS] = nstate.obs
        return nstate.replace(pipeline_state=pipeline_state, obs=put(fresh.obs, nstate.obs), info=info)

    def _reset_where(self, nstate, done):
        fresh = self.env.reset(nstate.info[keys.RNG])
        return self._merge(nstate, fresh, lambda new, cur: _select(done, new, cur))

    def _reset_some(self, nstate, idx):
        """`nstate` with the envs at `idx` (out-of-range entries: none) reset from their own keys."""
        fresh = self.env.reset(jnp.take(nstate.info[keys.RNG], idx, axis=0, mode="clip"))
        scatter = lambda new, cur: jax.tree.map(lambda a, b: b.at[idx].set(a.astype(b.dtype), mode="drop"), new, cur)
        return self._merge(nstate, fresh, scatter)


class SplitReset(Wrapper):
    """`reset(rng)` with one key for a batch of `num_envs` (what the trainer calls)."""

    def __init__(self, env: Env, num_envs: int):
        super().__init__(env)
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)

    def reset(self, rng):
        return self.env.reset(jax.random.split(rng, self.num_envs))


class DiscreteActions(Wrapper):
    """A continuous-action env driven by action indices: `step(state, i)` applies `table[i]`.

    `table` is (n, action_size): one continuous action per discrete choice (e.g. a set of
    (angular, linear) commands for DQN on `NavEnv`). The wrapped env's action space becomes
    `Discrete(n)`; apply it to the single env, before `wrap_for_training`.
    """

    def __init__(self, env: Env, table):
        super().__init__(env)
        table = np.asarray(table, np.float32)
        inner = base.action_space(env)
        if table.ndim != 2 or table.shape[0] < 1 or table.shape[1] != inner.size:
            raise ValueError(f"action table must be (n >= 1, {inner.size}) for an env with action space "
                             f"{inner.describe()}, got shape {table.shape}")
        if isinstance(inner, spaces.Box) and not bool(inner.contains(table)):
            raise ValueError(f"action table leaves the env's action space {inner.describe()}")
        self.table = table

    @property
    def action_space(self) -> spaces.Discrete:
        return spaces.Discrete(len(self.table))

    @property
    def action_size(self) -> int:
        return len(self.table)

    def step(self, state, action):
        return self.env.step(state, jnp.asarray(self.table)[action])


class ObservationHistory(Wrapper):
    """The last `length` observations as one flat observation (DQN's frame stack), newest first.

    For a task whose observation does not show its whole state (the reward-shaping study's
    position-only (x, y) hides the heading), the agent sees the same sensor over a few steps
    and can infer what one reading hides. With `delta_scale` the observation is instead the
    newest reading followed by the `length - 1` changes between successive readings, times
    `delta_scale`: the same information, but a move of a few centimetres per step is an input
    of order one rather than a small difference of two large ones, which a small net learns from
    far more easily. At reset every slot holds the first observation (no move yet). Apply it
    to the single env, before `wrap_for_training`; the history lives in `info['obs_history']`,
    so an auto-reset starts a fresh one.
    """

    def __init__(self, env: Env, length: int, delta_scale: float | None = None):
        super().__init__(env)
        inner = base.observation_space(env)
        if int(length) < 1:
            raise ValueError(f"history length must be >= 1, got {length}")
        if delta_scale is not None and not float(delta_scale) > 0:
            raise ValueError(f"delta_scale must be > 0 (or None for the raw stack), got {delta_scale}")
        if not isinstance(inner, spaces.Box) or len(inner.shape) != 1:
            raise ValueError(f"ObservationHistory needs a flat Box observation, got {inner.describe()}")
        self.length, self.delta_scale, self._inner = int(length), delta_scale, inner

    @property
    def observation_space(self) -> spaces.Box:
        low, high = self._inner.low_array, self._inner.high_array
        if self.delta_scale is None:
            lows, highs = [low] * self.length, [high] * self.length
        else:   # a change spans at most the box's width (unbounded where the box is)
            width = self.delta_scale * (high - low)
            lows, highs = [low] + [-width] * (self.length - 1), [high] + [width] * (self.length - 1)
        return spaces.Box(np.concatenate(lows), np.concatenate(highs), (self.length * self._inner.size,))

    @property
    def observation_size(self) -> int:
        return self.length * self._inner.size

    def _observe(self, state, history):
        state = state.replace(info={**state.info, "obs_history": history})   # a new dict: inputs stay as they were
        if self.delta_scale is not None:
            moves = self.delta_scale * (history[..., :-1, :] - history[..., 1:, :])
            history = jnp.concatenate([history[..., :1, :], moves], axis=-2)
        return state.replace(obs=history.reshape(*history.shape[:-2], -1))

    def reset(self, rng):
        state = self.env.reset(rng)
        return self._observe(state, jnp.repeat(state.obs[..., None, :], self.length, axis=-2))

    def step(self, state, action):
        old = state.info["obs_history"]
        state = self.env.step(state, action)
        return self._observe(state, jnp.concatenate([state.obs[..., None, :], old[..., :-1, :]], axis=-2))


class Odometry(Wrapper):
    """Appends what the robot's own clock and odometry know to the observation.

    * `time`: the steps since the episode's reset over the episode length (0 at reset, 1 at the
      time limit). With a time limit, time is part of the task's state (Pardo et al. 2018, "Time
      limits in reinforcement learning"); where obstacles move on a fixed schedule from each reset
      (ROBOTIS stage 3) it is also their phase, which a 24-beam scan shows only in part.
    * `pose`: x and y over `pose_scale` metres, cos and sin of the yaw (`info['pose']`, the
      robot's odometry; ROBOTIS envs).

    The env, its reward and its ends are unchanged: only the agent's input grows. Apply it to the
    single env, before `wrap_for_training`.
    """

    def __init__(self, env: Env, time: bool = True, pose: bool = False, pose_scale: float = 2.0):
        super().__init__(env)
        inner = base.observation_space(env)
        if not isinstance(inner, spaces.Box) or len(inner.shape) != 1:
            raise ValueError(f"Odometry needs a flat Box observation, got {inner.describe()}")
        if not (time or pose):
            raise ValueError("Odometry with neither time nor pose adds nothing")
        if not float(pose_scale) > 0:
            raise ValueError(f"pose_scale must be > 0, got {pose_scale}")
        length = base.episode_length(env)
        if time and length is None:
            raise ValueError(f"{type(env).__name__} states no episode_length to scale the time by")
        self.time, self.pose, self.pose_scale = bool(time), bool(pose), float(pose_scale)
        self._inner, self._horizon = inner, float(length or 1)
        self._extra = int(self.time) + 4 * int(self.pose)

    @property
    def observation_space(self) -> spaces.Box:
        low = [0.0] * int(self.time) + [-np.inf, -np.inf, -1.0, -1.0] * int(self.pose)
        high = [1.0] * int(self.time) + [np.inf, np.inf, 1.0, 1.0] * int(self.pose)
        return spaces.Box(np.concatenate([self._inner.low_array, np.asarray(low, np.float32)]),
                          np.concatenate([self._inner.high_array, np.asarray(high, np.float32)]),
                          (self._inner.size + self._extra,))

    @property
    def observation_size(self) -> int:
        return self._inner.size + self._extra

    def _observe(self, state):
        parts = [state.obs]
        if self.time:
            steps = state.info["step_count"].astype(jnp.float32)
            parts.append(jnp.minimum(steps / self._horizon, 1.0)[..., None])
        if self.pose:
            pose = state.info["pose"]
            parts.append(jnp.stack([pose[..., 0] / self.pose_scale, pose[..., 1] / self.pose_scale,
                                    jnp.cos(pose[..., 2]), jnp.sin(pose[..., 2])], -1))
        return state.replace(obs=jnp.concatenate(parts, -1))

    def reset(self, rng):
        state = self.env.reset(rng)
        if self.pose and "pose" not in state.info:
            raise ValueError(f"{type(base.unwrapped(self.env)).__name__} keeps no info['pose'] for Odometry(pose=True)")
        return self._observe(state)

    def step(self, state, action):
        return self._observe(self.env.step(state, action))


class RobotNoise(Wrapper):
    """What a real TurtleBot3 adds to the corridor / maze task (`NavEnv`), as training options.

    * `drop_prob`: each beam of each scan is lost with this probability and reads `range_max` in
      the observation (a real LDS-01 reports a lost return as inf, which the studies' cleaning
      rule maps to range_max; `jaxnav.demos.observe`). Reward and crash use the true ranges.
    * `latency_steps` (0 or 1): the robot applies the command chosen one control step earlier
      (the previous scan's); the first step of an episode applies a stop.
    * `wheel_noise`: each wheel turns at its commanded speed times (1 + wheel_noise * N(0, 1)),
      drawn per step (slip, motor control error).
    * The lidar's Gaussian range noise already exists (`LidarConfig.noise_sigma`, 1 cm in the
      study's preset: `jaxnav.make("corridor", **{"lidar.noise_sigma": 0.02})`).

    The observation's command terms hold the command the agent chose last, as the ROS 2 node's
    observation does (`jaxnav.ros2.controller`), not the delayed or noisy one the wheels ran.
    Apply it to the single env, before `wrap_for_training`.
    """

    def __init__(self, env: Env, drop_prob: float = 0.0, latency_steps: int = 0, wheel_noise: float = 0.0):
        super().__init__(env)
        inner = base.unwrapped(env)
        if not hasattr(inner, "lidar_config") or not hasattr(inner.config, "max_linear_cmd"):
            raise ValueError(f"RobotNoise needs a NavEnv (corridor, maze), got {type(inner).__name__}")
        if not 0.0 <= drop_prob < 1.0:
            raise ValueError(f"drop_prob must be in [0, 1), got {drop_prob}")
        if latency_steps not in (0, 1):
            raise ValueError(f"latency_steps must be 0 or 1, got {latency_steps}")
        if wheel_noise < 0:
            raise ValueError(f"wheel_noise must be >= 0, got {wheel_noise}")
        self.drop_prob, self.latency_steps, self.wheel_noise = float(drop_prob), int(latency_steps), float(wheel_noise)
        self._nav = inner
        self._beams = int(inner.lidar_config.num_beams)

    def _commands(self, action):
        from jaxnav.envs import nav
        lin, ang, _ = nav.action_to_command(action, self._nav.config)
        robot = self._nav.robot
        return jnp.clip(lin, -robot.max_linear, robot.max_linear), jnp.clip(ang, -robot.max_angular, robot.max_angular)

    def _observe(self, state, chosen, key):
        obs = state.obs
        if self.drop_prob > 0:
            drop = jax.random.uniform(key, (self._beams,)) < self.drop_prob
            obs = obs.at[:self._beams].set(jnp.where(drop, 1.0, obs[:self._beams]))
        if self.latency_steps or self.wheel_noise:
            lin, ang = self._commands(chosen)
            obs = obs.at[self._beams + 2].set(lin).at[self._beams + 3].set(ang)
        return state.replace(obs=obs)

    def reset(self, rng):
        state = self.env.reset(rng)
        key = jax.random.fold_in(rng, 0x5EED)
        stop = jnp.array([0.0, -1.0], jnp.float32)   # (angular 0, linear 0)
        k_obs, k_next = jax.random.split(key)
        state = state.replace(info={**state.info, "noise_rng": k_next, "pending_action": stop})
        return self._observe(state, stop, k_obs)

    def step(self, state, action):
        from jaxnav.envs import nav
        k_obs, k_wheel, k_next = jax.random.split(state.info["noise_rng"], 3)
        action = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
        applied = state.info["pending_action"] if self.latency_steps else action
        if self.wheel_noise:
            lin, ang = self._commands(applied)
            half = 0.5 * self._nav.robot.wheel_separation
            scale = 1.0 + self.wheel_noise * jax.random.normal(k_wheel, (2,))
            left, right = (lin - half * ang) * scale[0], (lin + half * ang) * scale[1]
            applied = nav.command_to_action(0.5 * (left + right), (right - left) / (2 * half), self._nav.config)
        state = self.env.step(state, applied)
        state = state.replace(info={**state.info, "noise_rng": k_next, "pending_action": action})
        return self._observe(state, action, k_obs)


def _episode_length(env: Env, episode_length: int | None) -> int:
    if episode_length is not None:
        return int(episode_length)
    found = base.episode_length(env)
    if found is None:
        raise ValueError(f"{type(env).__name__} states no episode_length: pass episode_length=")
    return found


def wrap_for_training(env: Env, num_envs: int, episode_length: int | None = None) -> Wrapper:
    """vmap over `num_envs`, time limit (default: the task's `episode_length`), fresh auto-reset."""
    check = getattr(base.unwrapped(env), "check_num_envs", None)
    if check is not None:  # a task may refuse batches it cannot run (NavEnv: MJX dynamic at 4096)
        check(num_envs)
    episode_length = _episode_length(env, episode_length)
    return SplitReset(FreshAutoReset(TimeLimit(VmapWrapper(env), episode_length)), num_envs)


def brax_wrap(env: Env, episode_length: int | None = None, action_repeat: int = 1,
              randomization_fn: Optional[Callable] = None) -> Wrapper:
    """`brax.envs.wrappers.training.wrap` with fresh auto-resets: pass as `wrap_env_fn=` to brax trainers
    (brax's trainers pass `episode_length`; by default it is the task's)."""
    if randomization_fn is not None:
        raise ValueError("jaxnav envs have no brax System to randomise; pass randomization_fn=None")
    return FreshAutoReset(EpisodeWrapper(VmapWrapper(env), _episode_length(env, episode_length), action_repeat))
