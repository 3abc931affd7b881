"""Demonstrations for a ROBOTIS stage from the reachability search: a planner as the teacher.

The search of `experiments.robotis_reachability` (`goal_paths`: the time-expanded pose search with
back-pointers, the env's noise-free kinematics, moving obstacles and collision rule) gives, for every
goal candidate it reaches, a discrete action sequence from the start pose at time 0 (where every
episode of the stage starts: `RobotisEnv.reset`). `search_demos` draws training episodes (reset keys
of their own, not the evaluation's), keeps those whose first goal the search reaches, replays each
one's action sequence in the real training env (same key, so the same goal and lidar noise, from
time 0) and records the env's own transitions up to that first goal. The planner knows the map and
the cylinders' motion; the agent's policy sees only its observation, in training and at test.
"""
from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.replay.base import Transition

# reset keys of the demonstration episodes: jax.random.split(PRNGKey(DEMO_KEY), ...); the evaluation's
# missions use PRNGKey(1000 + seed) (experiments.robotis) and the trainer's episodes fold in the seed
DEMO_KEY = 7_340_033


_PATHS: dict = {}   # the search's answer per (stage config, search settings), kept for further runs in one process


def _goal_index(candidates, goals):
    d = np.hypot(goals[:, None, 0] - candidates[None, :, 0], goals[:, None, 1] - candidates[None, :, 1])
    return np.argmin(d, 1)


def replay(env, keys, actions, lengths):
    """Replay each episode's action sequence (actions [E, L] padded, lengths [E]) in `env` from
    `env.reset(key)`; returns (Transition [E, L], valid [E, L] 0/1, reached [E], crashed [E]) where
    an episode stops at its first goal or collision (valid marks the steps before and at it)."""
    def one(key, acts, n):
        s0 = env.reset(key)

        def step(c, x):
            s, live = c
            i, a = x
            ns = env.step(s, a)
            valid = live & (i < n)
            tr = Transition(s.obs, a, ns.reward, ns.obs, ns.metrics["crash"], jnp.zeros(()))
            ended = (ns.metrics["goal"] > 0) | (ns.metrics["crash"] > 0)
            return (ns, valid & ~ended), (tr, valid, valid & (ns.metrics["goal"] > 0), valid & (ns.metrics["crash"] > 0))

        _, (tr, valid, goal, crash) = jax.lax.scan(step, (s0, jnp.bool_(True)),
                                                   (jnp.arange(acts.shape[0]), acts))
        return tr, valid, jnp.any(goal), jnp.any(crash)

    return jax.device_get(jax.jit(jax.vmap(one))(keys, jnp.asarray(actions, jnp.int32), jnp.asarray(lengths)))


def search_demos(env, search_env, episodes: int, horizon: int = 200, cell: float = 0.05, yaw_bins: int = 24,
                 clearance: float = 0.03, key: int = DEMO_KEY, progress: bool = False):
    """`episodes` demonstration episodes for `env` (the training env, any observation wrapper) as one
    `Transition` batch, with a summary dict. `search_env`: the unwrapped stage without lidar noise
    (the search's model). Episodes whose first goal the search does not reach are skipped (drawn
    again). The search keeps `clearance` (m) above the collision range (default 0.03: three times
    the lidar noise's sigma); a replay that still collides in the noisy env is dropped."""
    from experiments.robotis_reachability import goal_paths

    t0 = time.perf_counter()
    candidates = np.asarray(search_env.goal_candidates, np.float64)
    memo = (repr(search_env.config), horizon, cell, yaw_bins, clearance)
    if memo not in _PATHS:
        _PATHS[memo] = goal_paths(search_env, candidates, horizon, cell, yaw_bins, clearance, progress=progress)
    paths, first = _PATHS[memo]
    search_s = time.perf_counter() - t0
    if not any(p is not None for p in paths):
        raise ValueError("the search reaches no goal: no demonstrations")
    reset = jax.jit(jax.vmap(env.reset))
    picked = []
    base = jax.random.PRNGKey(key)
    draw = 0
    while len(picked) < episodes:
        ks = jax.random.split(jax.random.fold_in(base, draw), max(4 * episodes, 64))
        draw += 1
        g = np.asarray(jax.device_get(env.target_position(reset(ks))), np.float64)
        idx = _goal_index(candidates, g)
        for k, i in zip(ks, idx):
            if paths[i] is not None and len(picked) < episodes:
                picked.append((k, i))
        if draw > 50:
            raise ValueError("too few episodes with a goal the search reaches")
    keys = jnp.stack([k for k, _ in picked])
    idx = np.asarray([i for _, i in picked])
    lengths = np.asarray([len(paths[i]) for i in idx])
    acts = np.zeros((len(idx), int(lengths.max())), np.int32)
    for r, i in enumerate(idx):
        acts[r, :lengths[r]] = paths[i]
    tr, valid, reached, crashed = replay(env, keys, acts, lengths)
    keep = np.asarray(reached) & ~np.asarray(crashed)
    mask = np.asarray(valid, bool) & keep[:, None]
    demos = Transition(*(np.asarray(f)[mask] for f in tr))
    demos = demos._replace(action=demos.action.astype(np.int32), terminated=demos.terminated.astype(np.float32),
                           truncated=demos.truncated.astype(np.float32))
    info = {"episodes": int(keep.sum()), "episodes_replayed": len(idx), "replay_collisions": int(np.sum(crashed)),
            "replay_misses": int(np.sum(~np.asarray(reached) & ~np.asarray(crashed))),
            "transitions": demos.count, "goals_with_path": int(sum(p is not None for p in paths)),
            "goal_candidates": len(candidates), "distinct_goals": int(len(set(idx[keep].tolist()))),
            "search": {"horizon": horizon, "cell_m": cell, "yaw_bins": yaw_bins, "clearance_m": clearance, "wall_s": round(search_s, 1)},
            "wall_s": round(time.perf_counter() - t0, 1)}
    return demos, info
