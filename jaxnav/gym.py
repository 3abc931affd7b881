"""Gymnasium adapters of every registered jaxnav env (stable-baselines3, CleanRL, any Gymnasium code).

    pip install 'jaxnav[gym]'

    import gymnasium, jaxnav.gym
    env = jaxnav.gym.make("corridor")                      # or gymnasium.make("jaxnav/corridor-v0")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    envs = jaxnav.gym.make_vec("corridor", num_envs=64)    # or gymnasium.make_vec("jaxnav/corridor-v0", 64)
    obs, infos = envs.reset(seed=0)                        # obs: (64, 28)
    obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())

    venv = jaxnav.gym.make_sb3_vec("corridor", num_envs=64)  # an SB3 VecEnv: stable_baselines3.TD3("MlpPolicy", venv)

Each adapter wraps the real task: the env that `jaxnav.make(name, **overrides)` builds, with the task's
time limit (`episode_length`) as truncation, every step one call of a jitted function (compiled on the
first `reset` / `step`; actions are cast to the space's dtype, so later calls never recompile).

* Spaces: the env's own `observation_space` / `action_space` (`jaxnav.spaces.Box` -> `gymnasium.spaces.Box`
  with the same bounds and dtype, `Discrete` -> `gymnasium.spaces.Discrete`).
* Seeds: `reset(seed=s)` starts from `jax.random.PRNGKey(s)`, so it is the jaxnav env reset with that key
  (`env.reset(jax.random.PRNGKey(s))`) and every later step equals the jaxnav env stepped directly.
  `reset()` without a seed goes on with the env's own key stream (the key its last state holds), so a run
  is fixed by its first seed; before any seed it draws one from `self.np_random`.
* Flags: `terminated` = the task ended the episode (`state.done` from a terminal event: a crash or an
  arrival in the navigation tasks), `truncated` = the time limit ended it. Under `semantics="trial"`
  nothing terminates; crashes and arrivals show in `info` only.
* `info`: the task's `state.metrics` as floats (navigation: `crash`, `arrive`, `distance`, `min_range`,
  ...), and, on the step that ends an episode, `outcome` (one of `env.outcomes.names`: the first event
  whose metric is set, else the time-limit outcome, as jaxnav's evaluation counts them) and `is_success`
  (the outcome is the task's goal; what SB3's Monitor reports as success rate).
* Bad input: an action of the wrong shape or type, or outside the action space, raises
  `jaxnav.gym.InvalidAction` (a `gymnasium.error.InvalidAction` and a `ValueError`); `step` before
  `reset` raises `gymnasium.error.ResetNeeded`, as `gymnasium.make`'s order check does.
* `render_mode="rgb_array"`: a top-down image of the world, the robot, its lidar beams and the target
  (`jaxnav.render`, matplotlib's Agg canvas, no OpenGL), so `gymnasium.wrappers.RecordVideo` works.

Vector env (`make_vec`): the whole batch steps in one jitted call, NumPy in and out. It follows
Gymnasium 1.x **next-step autoreset** (`metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP`): on the
step where a sub-env terminates or truncates it returns that episode's last observation; on the
following `step` that sub-env ignores its action, is reset (fresh target, from the key its last state
holds, as `jaxnav.envs.wrap_for_training` does) and returns the first observation of the new episode
with reward 0 and both flags False. `reset(seed=s)` gives sub-env i the key `jax.random.split(
jax.random.PRNGKey(s), num_envs)[i]` (what `wrap_for_training(env, num_envs).reset(PRNGKey(s))` does);
a list of seeds gives sub-env i `PRNGKey(seeds[i])`. Observations, rewards and the metric arrays of
`infos` are zero-copy read-only views of the jitted step's output buffers (pass `copy=True` for
writeable copies); `infos` holds each metric with its `_name` mask, and `outcome` / `is_success` with
masks set where an episode ended on this step.

SB3 (`make_sb3_vec`): a `stable_baselines3.common.vec_env.VecEnv` over the same batched step (SB3's
own same-step autoreset, `infos[i]["terminal_observation"]`, `"TimeLimit.truncated"`), so SB3 does not
step `num_envs` single envs one by one from Python as its `DummyVecEnv` would.

Registration: importing this module registers `jaxnav/<name>-v0` with `gymnasium.register` for every
name in `jaxnav.list_envs()`, and every env `jaxnav.register`ed later too (`gymnasium.make(
"jaxnav/corridor-v0", mode="dynamic")` passes overrides on; `gymnasium.make("jaxnav.gym:jaxnav/
corridor-v0")` imports this module first).
"""
from __future__ import annotations

import weakref
from typing import Any, Optional, Sequence

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces as gym_spaces
    from gymnasium.vector import AutoresetMode, VectorEnv
except ImportError as exc:  # the optional extra
    raise ImportError("jaxnav.gym needs gymnasium, an optional dependency: pip install 'jaxnav[gym]'") from exc

import jax
import jax.numpy as jnp
from brax.envs.wrappers.training import VmapWrapper

from jaxnav import envs as registry
from jaxnav import spaces
from jaxnav.envs import base, keys
from jaxnav.envs.wrappers import TimeLimit

NAMESPACE = "jaxnav"
VERSION = 0


class InvalidAction(gymnasium.error.InvalidAction, ValueError):
    """An action the env's action space does not contain (wrong shape, type or value)."""


# ------------------------------------------------------------------ spaces and keys
def to_gymnasium_space(space: spaces.Space) -> gymnasium.Space:
    """A jaxnav Box / Discrete as the gymnasium space with the same bounds, shape and dtype."""
    if isinstance(space, spaces.Box):
        dtype = np.dtype(space.dtype)
        return gym_spaces.Box(space.low_array.astype(dtype), space.high_array.astype(dtype), space.shape, dtype)
    if isinstance(space, spaces.Discrete):
        return gym_spaces.Discrete(space.n, dtype=np.dtype(space.dtype))
    raise TypeError(f"not a jaxnav space: {space!r}")


def seed_key(seed: int) -> jax.Array:
    """`jax.random.PRNGKey(seed)` for any seed in [0, 2**64) (also where jax would need x64 for it)."""
    seed = int(seed)
    if not 0 <= seed < 2 ** 64:
        raise ValueError(f"seed must be an integer in [0, 2**64), got {seed}")
    return jnp.array([(seed >> 32) & 0xFFFFFFFF, seed & 0xFFFFFFFF], dtype=jnp.uint32)


def env_id(name: str) -> str:
    """The gymnasium id of a jaxnav env: `jaxnav/<name>-v0`."""
    return f"{NAMESPACE}/{name}-v{VERSION}"


def _check_name(name: str) -> None:
    if name not in registry.list_envs():
        raise ValueError(f"unknown env {name!r}: registered envs are {registry.list_envs()}")


# ------------------------------------------------------------------ the jitted step, shared by the adapters
class _Program:
    """The batched or single jitted reset / step of one jaxnav env behind the time limit.

    What crosses the Python boundary per call: the state (a pytree that stays on the device, with only the
    pipeline_state fields a step changes when the env names them: the rest are constants of the program),
    the action in, and two arrays out: the observation and one float32 block of
    [reward, terminated, truncated, outcome index, metrics...] (row per quantity, column per env).
    """

    def __init__(self, env, num_envs: Optional[int]):
        self.env = env
        self.episode_length = base.episode_length(env)
        if self.episode_length is None:
            raise ValueError(f"{type(env).__name__} states no episode_length: a Gymnasium adapter needs the time limit")
        self.outcomes = base.outcomes(env)
        self.num_envs = num_envs
        inner = env if num_envs is None else VmapWrapper(env)
        self.timed = TimeLimit(inner, self.episode_length)
        probe = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
        self.metric_names = tuple(sorted(probe.metrics))
        u = base.unwrapped(env)
        self._fields = u.reset_fields() if hasattr(u, "reset_fields") else None
        self._packing = self._fields is not None and hasattr(probe.pipeline_state, "replace")
        self._template = None   # the pipeline_state fields a step leaves alone: constants of the step
        self._reset_full = jax.jit(self._reset)
        self.step = jax.jit(self._step)

    def reset(self, key):
        state, obs, block = self._reset_full(key)
        return self.adopt(state), obs, block

    def adopt(self, state):
        """A full state cut down to what a step changes (the first one seen gives the constants)."""
        if not self._packing:
            return state
        if self._template is None:
            data = state.pipeline_state
            self._template = data if self.num_envs is None else jax.tree.map(lambda a: a[0], data)
        return self._pack(state)

    def _pack(self, state):
        if not self._packing:
            return state
        return state.replace(pipeline_state={f: getattr(state.pipeline_state, f) for f in self._fields})

    def _unpack(self, state):
        if not self._packing:
            return state
        data = self._template
        if self.num_envs is not None:   # the constants, broadcast over the batch
            data = jax.tree.map(lambda a: jnp.broadcast_to(a, (self.num_envs,) + a.shape), data)
        return state.replace(pipeline_state=data.replace(**state.pipeline_state))

    def _outputs(self, state, fresh=None):
        info, metrics = state.info, state.metrics
        terminated = jnp.where(state.done > 0, info[keys.TERMINATED], 0.0)
        truncated = info[keys.TRUNCATED]
        outcome = jnp.full(jnp.shape(state.done), len(self.outcomes.events), jnp.float32)
        for i, (_, metric) in reversed(list(enumerate(self.outcomes.events))):
            outcome = jnp.where(metrics[metric] > 0, jnp.float32(i), outcome)
        rows = [state.reward, terminated, truncated, outcome] + [metrics[m] for m in self.metric_names]
        block = jnp.stack([jnp.asarray(r, jnp.float32) for r in rows])
        if fresh is not None:   # next-step autoreset: a sub-env that was reset reports reward 0, no flags
            block = block.at[:3].set(jnp.where(fresh, 0.0, block[:3]))
        return state.obs, block

    def _reset(self, key):
        state = self.timed.reset(key)
        obs, block = self._outputs(state)
        return state, obs, block

    def _step(self, packed, action, pending=None):
        stepped = self._pack(self.timed.step(self._unpack(packed), action))
        if pending is None:
            obs, block = self._outputs(stepped)
            return stepped, obs, block
        # next-step autoreset: sub-envs whose episode ended on the last step start a new one instead,
        # drawn from the key their last state holds (the one FreshAutoReset would have used)
        def with_resets(s):
            return _merge(pending, self._pack(self.timed.reset(packed.info[keys.RNG])), s)
        out = jax.lax.cond(jnp.any(pending), with_resets, lambda s: s, stepped)
        obs, block = self._outputs(out, fresh=pending)
        return out, obs, block, out.done > 0


_PROGRAMS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _program(env, num_envs: Optional[int]) -> _Program:
    """One _Program per (env, batch size): adapters over the same env object share its compiled steps."""
    per_env = _PROGRAMS.setdefault(env, {})
    if num_envs not in per_env:
        per_env[num_envs] = _Program(env, num_envs)
    return per_env[num_envs]


def _select(mask, new, cur):
    def where(a, b):
        m = jnp.reshape(mask, mask.shape + (1,) * (b.ndim - mask.ndim))
        return jnp.where(m, a.astype(b.dtype), b)
    return jax.tree.map(where, new, cur)


def _merge(mask, fresh, stepped):
    """`stepped` with the sub-envs in `mask` replaced by `fresh` (entries that only one of them has stay)."""
    info = dict(stepped.info)
    for k, v in fresh.info.items():
        if k in info:
            info[k] = _select(mask, v, info[k])
    metrics = {k: _select(mask, fresh.metrics[k], v) if k in fresh.metrics else v for k, v in stepped.metrics.items()}
    return stepped.replace(pipeline_state=_select(mask, fresh.pipeline_state, stepped.pipeline_state),
                           obs=_select(mask, fresh.obs, stepped.obs), reward=_select(mask, fresh.reward, stepped.reward),
                           done=_select(mask, fresh.done, stepped.done), metrics=metrics, info=info)


def _check_action(action, space: spaces.Space, gym_space: gymnasium.Space, batch: tuple[int, ...] = ()) -> np.ndarray:
    """The action as an array of the space's dtype, or InvalidAction saying what is wrong and what is valid."""
    arr = np.asarray(action)
    want = tuple(batch) + tuple(space.shape)
    where = f" for {len(batch) and batch[0]} envs" if batch else ""
    if isinstance(space, spaces.Discrete):
        if arr.shape != want or not (np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_):
            raise InvalidAction(f"action {action!r} is not valid{where}: expected integer(s) of shape {want} in "
                                f"{gym_space} (0 .. {space.n - 1}), got dtype {arr.dtype}, shape {arr.shape}")
        if arr.size and (arr.min() < 0 or arr.max() >= space.n):
            raise InvalidAction(f"action {action!r} is outside the action space {gym_space}: valid actions are "
                                f"0 .. {space.n - 1}")
        return arr.astype(np.dtype(space.dtype), copy=False)
    if arr.shape != want:
        raise InvalidAction(f"action of shape {arr.shape} is not valid{where}: expected shape {want} for the "
                            f"action space {gym_space}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise InvalidAction(f"action {action!r} has dtype {arr.dtype}: expected numbers for {gym_space}")
    arr = arr.astype(np.dtype(space.dtype), copy=False)
    low, high = gym_space.low, gym_space.high
    bad = ~(np.isfinite(arr) & (arr >= low) & (arr <= high))
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidAction(f"action {action!r} is outside the action space {gym_space}: element {first} "
                            f"= {arr[first]} is not within [{np.broadcast_to(low, arr.shape)[first]}, "
                            f"{np.broadcast_to(high, arr.shape)[first]}] (clip it, e.g. np.clip(action, "
                            f"env.action_space.low, env.action_space.high))")
    return arr


# ------------------------------------------------------------------ one env
class JaxnavGymEnv(gymnasium.Env):
    """A `gymnasium.Env` over one jaxnav env (see the module docstring). Build with `make(name, ...)`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env, render_mode: Optional[str] = None, name: Optional[str] = None):
        self.env, self.name = env, name or type(env).__name__
        self._space = base.action_space(env)
        self.observation_space = to_gymnasium_space(base.observation_space(env))
        self.action_space = to_gymnasium_space(self._space)
        self._program = _program(env, None)
        self.outcomes = self._program.outcomes
        self.episode_length = self._program.episode_length
        from jaxnav import render
        can_render = render.can_render(env)
        self.metadata = {"render_modes": ["rgb_array"] if can_render else [],
                         "render_fps": max(1, round(1.0 / float(env.dt)))}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise gymnasium.error.UnsupportedMode(
                f"render_mode={render_mode!r} is not supported by jaxnav env {self.name!r}: valid render modes are "
                f"{self.metadata['render_modes'] + [None]}")
        self.render_mode = render_mode
        self._renderer = None
        self._state = None        # the carried jaxnav state (None before the first reset)
        self._ended = False

    def _info(self, block: np.ndarray, ended: bool) -> dict[str, Any]:
        info = {m: float(v) for m, v in zip(self._program.metric_names, block[4:])}
        if ended:
            outcome = self.outcomes.names[int(block[3])]
            info["outcome"] = outcome
            if self.outcomes.goal is not None:
                info["is_success"] = outcome == self.outcomes.goal
        return info

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"jaxnav env {self.name!r} takes no reset options, got {sorted(options)}")
        if seed is not None:
            key = seed_key(seed)
        elif self._state is not None:   # go on with the env's own key stream
            key = self._state.info[keys.RNG]
        else:
            key = seed_key(int(self.np_random.integers(0, 2 ** 63)))
        self._state, obs, block = self._program.reset(key)
        self._ended = False
        return np.array(obs), self._info(np.asarray(block), False)

    def step(self, action):
        if self._state is None:
            raise gymnasium.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        if self._ended:
            gymnasium.logger.warn("You are calling 'step()' even though this environment has already returned "
                                  "terminated = True or truncated = True; call 'reset()' first.")
        action = _check_action(action, self._space, self.action_space)
        self._state, obs, block = self._program.step(self._state, action)
        block = np.asarray(block)
        terminated, truncated = bool(block[1] > 0), bool(block[2] > 0)
        self._ended = terminated or truncated
        return np.array(obs), float(block[0]), terminated, truncated, self._info(block, self._ended)

    @property
    def state(self):
        """The jaxnav `State` of the current step (full pipeline_state), or None before reset."""
        return None if self._state is None else self._program._unpack(self._state)

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn(f"You are calling render method without specifying any render mode. You can "
                                  f"specify the render_mode at initialization, e.g. gymnasium.make("
                                  f"\"{env_id(self.name)}\", render_mode=\"rgb_array\")")
            return None
        if self._state is None:
            raise gymnasium.error.ResetNeeded("Cannot call `env.render()` before calling `env.reset()`")
        if self._renderer is None:
            from jaxnav import render
            self._renderer = render.TopDown(self.env)
        return self._renderer.frame(self.state)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __repr__(self):
        return f"<JaxnavGymEnv {self.name!r}>"


def make(name: str, render_mode: Optional[str] = None, **overrides) -> JaxnavGymEnv:
    """A `gymnasium.Env` over `jaxnav.make(name, **overrides)` (see the module docstring)."""
    _check_name(name)
    return JaxnavGymEnv(registry.make(name, **overrides), render_mode=render_mode, name=name)


# ------------------------------------------------------------------ a batch of envs, one jitted call
class JaxnavVectorEnv(VectorEnv):
    """A `gymnasium.vector.VectorEnv` stepping `num_envs` jaxnav envs in one jitted call, next-step
    autoreset (see the module docstring). Build with `make_vec(name, num_envs, ...)`."""

    def __init__(self, env, num_envs: int, name: Optional[str] = None, copy: bool = False,
                 render_mode: Optional[str] = None):
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or int(num_envs) < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise gymnasium.error.UnsupportedMode(
                f"the jaxnav vector env renders nothing (render_mode={render_mode!r}); render one env of "
                f"jaxnav.gym.make(..., render_mode='rgb_array') instead")
        self.env, self.name, self.num_envs, self.copy = env, name or type(env).__name__, int(num_envs), bool(copy)
        self._space = base.action_space(env)
        self.single_observation_space = to_gymnasium_space(base.observation_space(env))
        self.single_action_space = to_gymnasium_space(self._space)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": [],
                         "render_fps": max(1, round(1.0 / float(env.dt)))}
        self.render_mode = None
        self._program = _program(env, self.num_envs)
        self.outcomes = self._program.outcomes
        self.episode_length = self._program.episode_length
        self._names = np.array(self.outcomes.names, dtype=object)
        self._state = self._pending = None

    def _keys(self, seed) -> jax.Array:
        if seed is None:
            if self._state is not None:   # go on with each env's own key stream
                return self._state.info[keys.RNG]
            seed = int(self.np_random.integers(0, 2 ** 63))
        if isinstance(seed, (int, np.integer)):
            return jax.random.split(seed_key(seed), self.num_envs)
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"reset(seed=...) got {len(seeds)} seeds for {self.num_envs} envs: pass one int or "
                             f"one per env")
        return jnp.stack([seed_key(s) for s in seeds])

    def _view(self, a) -> np.ndarray:
        return np.array(a) if self.copy else np.asarray(a)

    def _infos(self, block: np.ndarray, ended: Optional[np.ndarray]) -> dict[str, Any]:
        everyone = np.ones(self.num_envs, np.bool_)
        infos: dict[str, Any] = {}
        for m, row in zip(self._program.metric_names, block[4:]):
            infos[m], infos["_" + m] = (row.copy() if self.copy else row), everyone.copy()
        if ended is not None and ended.any():
            outcome = np.full(self.num_envs, None, dtype=object)
            outcome[ended] = self._names[block[3][ended].astype(np.int64)]
            infos["outcome"], infos["_outcome"] = outcome, ended.copy()
            if self.outcomes.goal is not None:
                infos["is_success"], infos["_is_success"] = outcome == self.outcomes.goal, ended.copy()
        return infos

    def reset(self, *, seed=None, options: Optional[dict] = None):
        if seed is not None and isinstance(seed, (int, np.integer)):
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(int(seed))
        if options:
            raise ValueError(f"jaxnav vector env {self.name!r} takes no reset options, got {sorted(options)}")
        self._state, obs, block = self._program.reset(self._keys(seed))
        self._pending = jnp.zeros(self.num_envs, jnp.bool_)
        return self._view(obs), self._infos(np.asarray(block), None)

    def step(self, actions):
        if self._state is None:
            raise gymnasium.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        actions = _check_action(actions, self._space, self.single_action_space, (self.num_envs,))
        self._state, obs, block, self._pending = self._program.step(self._state, actions, self._pending)
        block = np.asarray(block)
        terminated, truncated = block[1] > 0, block[2] > 0
        return (self._view(obs), self._view(block[0]), terminated, truncated,
                self._infos(block, terminated | truncated))

    def close_extras(self, **kwargs):
        self._state = self._pending = None

    def __repr__(self):
        return f"<JaxnavVectorEnv {self.name!r}, num_envs={self.num_envs}>"


def make_vec(name: str, num_envs: int = 1, copy: bool = False, render_mode: Optional[str] = None,
             **overrides) -> JaxnavVectorEnv:
    """A `gymnasium.vector.VectorEnv` over `num_envs` copies of `jaxnav.make(name, **overrides)`, stepped in
    one jitted call with next-step autoreset (see the module docstring)."""
    _check_name(name)
    return JaxnavVectorEnv(registry.make(name, **overrides), num_envs, name=name, copy=copy, render_mode=render_mode)


# ------------------------------------------------------------------ stable-baselines3
_SB3_CLASS = None


def _sb3_class():
    global _SB3_CLASS
    if _SB3_CLASS is not None:
        return _SB3_CLASS
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as exc:
        raise ImportError("jaxnav.gym.make_sb3_vec needs stable-baselines3: pip install stable-baselines3") from exc

    class JaxnavSB3VecEnv(VecEnv):
        """An SB3 `VecEnv` over `num_envs` jaxnav envs stepped in one jitted call. SB3's semantics: a
        sub-env that ends is reset on the same step (`jaxnav.envs.wrap_for_training`'s fresh auto-reset:
        new target, the env's own next key); its last observation is `infos[i]["terminal_observation"]`,
        `infos[i]["TimeLimit.truncated"]` marks a time limit, and `outcome`, `is_success` and the task's
        metrics come with it."""

        def __init__(self, env, num_envs: int, name: Optional[str] = None):
            self.env, self.name, self.render_mode = env, name or type(env).__name__, None
            vec = JaxnavVectorEnv(env, num_envs, name=name)   # spaces and argument checks
            super().__init__(int(num_envs), vec.single_observation_space, vec.single_action_space)
            self._space, self.outcomes = vec._space, vec.outcomes
            self.episode_length = vec.episode_length
            self._names = vec._names
            prog = _program(env, self.num_envs)
            self._program = prog
            from jaxnav.envs.wrappers import FreshAutoReset
            auto = FreshAutoReset(prog.timed)

            def reset(key):
                state = auto.reset(key)
                obs, block = prog._outputs(state)
                return state, obs, block

            def step(packed, action):
                state = auto.step(prog._unpack(packed), action)
                _, block = prog._outputs(state)
                return prog._pack(state), state.obs, state.info[keys.NEXT_OBS], block

            self._reset_fn, self._step_fn = jax.jit(reset), jax.jit(step)
            self._state = None
            self._actions = None

        def reset(self):
            seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
            if seed is not None:
                key = jax.random.split(seed_key(seed), self.num_envs)
            elif self._state is not None:
                key = self._state.info[keys.RNG]
            else:
                key = jax.random.split(seed_key(int(np.random.default_rng().integers(0, 2 ** 63))), self.num_envs)
            self._reset_seeds()
            self._reset_options()
            state, obs, block = self._reset_fn(key)
            self._state = self._program.adopt(state)
            self.reset_infos = [{} for _ in range(self.num_envs)]
            return np.array(obs)

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            if self._state is None:
                raise gymnasium.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
            actions = np.asarray(self._actions)
            if isinstance(self._space, spaces.Discrete) and actions.shape == (self.num_envs, 1):
                actions = actions[:, 0]   # SB3's discrete policies may keep a trailing axis
            actions = _check_action(actions, self._space, self.action_space, (self.num_envs,))
            self._state, obs, last_obs, block = self._step_fn(self._state, actions)
            block = np.asarray(block)
            terminated, truncated = block[1] > 0, block[2] > 0
            dones = terminated | truncated
            infos: list[dict] = [{} for _ in range(self.num_envs)]
            if dones.any():
                last_obs = np.asarray(last_obs)
                metrics = self._program.metric_names
                for i in np.flatnonzero(dones):
                    outcome = self.outcomes.names[int(block[3, i])]
                    info = {m: float(block[4 + j, i]) for j, m in enumerate(metrics)}
                    info.update(terminal_observation=last_obs[i].copy(), outcome=outcome,
                                **{"TimeLimit.truncated": bool(truncated[i] and not terminated[i])})
                    if self.outcomes.goal is not None:
                        info["is_success"] = outcome == self.outcomes.goal
                    infos[i] = info
            return np.array(obs), block[0].copy(), dones, infos

        def close(self):
            self._state = None

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            raise AttributeError(f"the jaxnav SB3 VecEnv's sub-envs share one jitted program; cannot set {attr_name!r}")

        def env_method(self, method_name, *args, indices=None, **kwargs):
            raise AttributeError(f"the jaxnav SB3 VecEnv has no sub-env objects to call {method_name!r} on")

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

        def get_images(self):
            raise NotImplementedError("the jaxnav SB3 VecEnv renders nothing; use jaxnav.gym.make(..., "
                                      "render_mode='rgb_array')")

        def __repr__(self):
            return f"<JaxnavSB3VecEnv {self.name!r}, num_envs={self.num_envs}>"

    _SB3_CLASS = JaxnavSB3VecEnv
    return _SB3_CLASS


def make_sb3_vec(name: str, num_envs: int = 1, **overrides):
    """A stable-baselines3 `VecEnv` over `num_envs` copies of `jaxnav.make(name, **overrides)`, stepped in
    one jitted call (SB3's same-step autoreset; see `JaxnavSB3VecEnv`)."""
    _check_name(name)
    return _sb3_class()(registry.make(name, **overrides), num_envs, name=name)


# ------------------------------------------------------------------ gymnasium registry
def _on_registry_change(name: str, registered: bool) -> None:
    gid = env_id(name)
    if not registered:
        gymnasium.registry.pop(gid, None)
        return
    gymnasium.registry.pop(gid, None)   # re-registration (jaxnav.register(..., replace=True)) replaces
    gymnasium.register(id=gid, entry_point=f"{__name__}:make", vector_entry_point=f"{__name__}:make_vec",
                       kwargs={"name": name})


def register_envs(names: Optional[Sequence[str]] = None) -> list[str]:
    """Register `jaxnav/<name>-v0` with gymnasium for `names` (default: every registered jaxnav env);
    returns the ids. Importing this module does it for all, and later `jaxnav.register` calls follow."""
    names = registry.list_envs() if names is None else list(names)
    for name in names:
        _check_name(name)
        _on_registry_change(name, True)
    return [env_id(n) for n in names]


register_envs()
registry.add_listener(_on_registry_change)


__all__ = ["make", "make_vec", "make_sb3_vec", "register_envs", "env_id", "to_gymnasium_space", "seed_key",
           "InvalidAction", "JaxnavGymEnv", "JaxnavVectorEnv", "NAMESPACE"]
