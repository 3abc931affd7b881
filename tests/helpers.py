"""Shared test helpers (imported by the test files; no test file imports another).

`PointEnv`: a tiny stand-in env (a 2-D point that must reach a goal); `wrap`: a batched wrapper
that follows the trainer's contract (one key in, N envs, auto-reset, time limit).
"""
import os
import pathlib
import pty
import re
import select
import struct
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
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


# ---------------------------------------------------------------------------
# Gymnasium fixtures (test_gym.py, test_gym_sb3.py)

def _toy_line_source() -> str:
    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "extending.md").read_text()   # "Extending jaxnav"
    return next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if b.startswith("# toy_line.py"))


@pytest.fixture(scope="module")
def toy():
    """The discrete toy task of docs/extending.md, registered for the using module only."""
    import jaxnav
    scope = {"__name__": "toy_line_for_gym"}
    exec(compile(_toy_line_source(), "docs/extending.md (toy_line.py)", "exec"), scope)
    try:
        yield "toy-line"
    finally:
        jaxnav.envs.unregister("toy-line")


@pytest.fixture(scope="module")
def corridor():
    import gymnasium
    import jaxnav.gym  # noqa: F401  (registers jaxnav/corridor-v0)
    return gymnasium.make("jaxnav/corridor-v0")


@pytest.fixture(scope="module")
def batch():
    import jaxnav
    from jaxnav.envs import wrap_for_training
    n, length = 4, 5
    env = jaxnav.make("corridor", episode_length=length)
    benv = wrap_for_training(env, n)
    return n, length, env, jax.jit(benv.reset), jax.jit(benv.step)


# ---------------------------------------------------------------------------
# A program on a pty (test_teleop.py, test_teleop_kill.py)

def drain_pty(fd, seconds):
    """Read and drop what `fd` gives for `seconds`."""
    end = time.time() + seconds
    while time.time() < end:
        r, _, _ = select.select([fd], [], [], 0.05)
        if r:
            try:
                os.read(fd, 65536)
            except OSError:
                return


def start_in_pty(args):
    """`python -m jaxnav.teleop ARGS` on a new pty (100 x 30) it takes as its controlling
    terminal, so ^C raises SIGINT in it. Returns (process, master fd)."""
    import fcntl
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    env = dict(os.environ, TERM="xterm")
    # the child becomes the program with os.execv; no preexec_fn: forking a JAX process runs no Python
    boot = ("import fcntl, os, sys, termios; fcntl.ioctl(0, termios.TIOCSCTTY, 0); "
            "os.execv(sys.executable, [sys.executable, '-m', 'jaxnav.teleop'] + sys.argv[1:])")
    proc = subprocess.Popen([sys.executable, "-c", boot, *args],
                            stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True,
                            start_new_session=True)
    os.close(slave)
    return proc, master
