"""Deterministic evaluation: the policy on random missions of the single env, named by the task's outcomes."""
from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import agents
from jaxnav.envs import base as env_base


def _positions(env, state):
    """Planar positions [M, 2] of a batch of M states, or None where the task has none."""
    fn = getattr(env, "position", None)
    return None if fn is None else jax.vmap(fn)(state)


def _targets(env, state):
    fn = getattr(env, "target_position", None)
    return None if fn is None else jax.vmap(fn)(state)


def evaluate(env, algo, acfg, agent_state, key, missions: int = 20,
             episode_length: Optional[int] = None, evaluator=None) -> dict:
    """The deterministic policy on `missions` random missions (default length: the task's).

    A mission's outcome is its first event (the task's `outcomes.events` in priority order,
    e.g. success before collision); a mission without one ends as `outcomes.otherwise`
    (e.g. timeout). Each mission stops at its first event or when the env reports done.
    `algo` is an agent name, module or `AgentFns` bundle. Returns counts per outcome name, `outcomes` (one
    name per mission), mean time, and where the task states positions, path lengths.
    evaluator: a `make_evaluator(..., per_mission=True, trajectories=True)` for these missions,
    key and length (e.g. `TrainResult.evaluator`, the one training evaluated with): nothing compiles.
    """
    if isinstance(env, str):
        import jaxnav
        env = jaxnav.make(env)
    episode_length = episode_length or env_base.episode_length(env)
    if episode_length is None:
        raise ValueError(f"{type(env).__name__} states no episode_length: pass episode_length=")
    if evaluator is None:
        evaluator = make_evaluator(env, algo, acfg, missions, int(episode_length), key, agent_state,
                                   per_mission=True, trajectories=True)
    return mission_results(env, jax.device_get(evaluator(agent_state, key)))


def mission_results(env, out) -> dict:
    """`evaluate`'s dict from the host outputs of a `make_evaluator(..., per_mission=True,
    trajectories=True)` call."""
    outcomes = env_base.outcomes(env)
    names, goal = outcomes.names, outcomes.goal
    _, _, positions, (steps, xy0, tgt0, xys) = out
    steps = np.asarray(steps)
    missions = len(steps)
    dt = float(getattr(env, "dt", 0.1))
    labels = [names[int(i)] for i in np.asarray(positions)]
    res = {"missions": missions, **{n: sum(lab == n for lab in labels) for n in names},
           "mean_time_s": float(np.mean(steps) * dt), "dt": dt}
    solved = np.array([lab == goal for lab in labels]) if goal else np.zeros(missions, bool)
    if goal:
        res[f"mean_{goal}_time_s"] = float(np.mean(steps[solved]) * dt) if solved.any() else float("nan")
    trajs = None
    if xy0 is not None:
        xys = np.concatenate([np.asarray(xy0)[None], np.asarray(xys)], 0)  # [T+1, M, 2]
        trajs, path = [], []
        for m in range(missions):
            tr = xys[:int(steps[m]) + 1, m]
            trajs.append(tr)
            path.append(float(np.sum(np.linalg.norm(np.diff(tr, axis=0), axis=1))))
        res["mean_path_length_m"] = float(np.mean(path))
        res["path_length_m"] = path
        if goal:
            res[f"mean_{goal}_path_m"] = float(np.mean(np.asarray(path)[solved])) if solved.any() else float("nan")
    else:
        res["mean_path_length_m"] = float("nan")
    res["outcomes"] = labels
    res["outcome_names"] = list(names)
    res["goal"] = goal
    res["_trajectories"] = trajs
    res["_targets"] = None if tgt0 is None else np.asarray(tgt0)
    return res


def mission_codes(outcome_names) -> str:
    """One letter per outcome for `mission_outcomes`: the names' initials, upper case (S success,
    C collision, T timeout), or a, b, c, ... in `outcome_names` order where two initials clash."""
    initials = [n[:1].upper() for n in outcome_names]
    return "".join(initials) if len(set(initials)) == len(initials) else "abcdefghijklmnopqrstuvwxyz"[:len(initials)]


def mission_outcomes(positions, outcome_names) -> str:
    """Per-mission outcome positions (`make_evaluator(..., per_mission=True)`) as one letter per mission
    (`mission_codes`), e.g. 'SSCT': mission i's outcome is the i-th letter."""
    codes = mission_codes(outcome_names)
    return "".join(codes[int(i)] for i in np.asarray(positions).reshape(-1))


def policy_fn(algo, acfg):
    """`policy(state, obs)` of `algo`: an `AgentFns` bundle (`jaxnav.agents.make`), or an agent name or
    module with its config `acfg`."""
    if isinstance(algo, agents.AgentFns):
        return algo.policy
    module = agents.get(algo) if isinstance(algo, str) else algo
    return lambda st, obs: module.policy(acfg, st, obs)


def make_evaluator(env, algo, acfg, missions: int, episode_length: int, key, example_agent,
                   batched: bool = False, per_mission: bool = False, trajectories: bool = False):
    """In-training evaluation: a compiled `fn(agent_state, key) -> (outcome counts, mean steps)` that runs
    the deterministic policy on the `missions` missions drawn from `key` until every mission has met its
    first event or `episode_length` steps passed (a while loop: a good policy ends early).

    Outcome counts are per name of `env.outcomes` (first event wins, like `evaluate`), as an int32
    vector in `outcomes.names` order; with the same key and length they equal `evaluate`'s. Compiled
    here, once, for `example_agent`'s shapes and `key`'s; `batched=True`: for agents and keys stacked on
    a leading seed axis (`jaxnav.trainer.run_seeds`), counts [S, outcomes]. `per_mission=True` adds a
    third output: each mission's outcome as its position in `outcomes.names` (int32 [missions]), e.g. to
    see which missions a policy still fails (`mission_outcomes` turns it into letters).
    `trajectories=True` (with `per_mission`) adds a fourth: (steps per mission [M], start positions
    [M, 2], targets [M, 2], positions after each step [episode_length, M, 2]) (None where the task
    states no positions): what `evaluate` reports (`mission_results`), from the same compiled function.
    """
    policy = policy_fn(algo, acfg)
    outcomes = env_base.outcomes(env)
    n_events = len(outcomes.events)
    other = list(outcomes.names).index(outcomes.otherwise)
    event_pos = [list(outcomes.names).index(name) for name in outcomes.event_names]

    if trajectories and not per_mission:
        raise ValueError("trajectories=True needs per_mission=True")

    def run(agent_state, key):
        s0 = jax.vmap(env.reset)(jax.random.split(key, missions))
        xy0 = _positions(env, s0) if trajectories else None
        track = xy0 is not None

        def cond(c):
            _, alive, _, _, t, _ = c
            return jnp.any(alive) & (t < episode_length)

        def body(c):
            s, alive, outcome, steps, t, xys = c
            ns = jax.vmap(env.step)(s, policy(agent_state, s.obs))
            ev = jnp.where(ns.done > 0, n_events + 1, 0)
            for k in reversed(range(n_events)):
                ev = jnp.where(ns.metrics[outcomes.events[k][1]] > 0, k + 1, ev)
            outcome = jnp.where(alive & (ev > 0), ev, outcome)
            if track:
                xys = jax.lax.dynamic_update_index_in_dim(xys, _positions(env, ns), t, 0)
            return ns, alive & (ev == 0), outcome, steps + alive.astype(jnp.int32), t + 1, xys

        xys0 = jnp.zeros((episode_length, *xy0.shape), xy0.dtype) if track else jnp.zeros(())
        init = (s0, jnp.ones((missions,), bool), jnp.zeros((missions,), jnp.int32),
                jnp.zeros((missions,), jnp.int32), jnp.zeros((), jnp.int32), xys0)
        _, _, outcome, steps, _, xys = jax.lax.while_loop(cond, body, init)
        # each mission's outcome as its position in outcomes.names: code 0 (still running) and
        # n_events + 1 (ended otherwise) are both `otherwise`; the counts are taken from these positions
        positions = jnp.asarray([other, *event_pos, other], jnp.int32)[outcome]
        counts = jnp.zeros((len(outcomes.names),), jnp.int32).at[positions].add(1)
        if not per_mission:
            return counts, jnp.mean(steps.astype(jnp.float32))
        if not trajectories:
            return counts, jnp.mean(steps.astype(jnp.float32)), positions
        tracks = (xy0, _targets(env, s0), xys) if track else (None, None, None)
        return counts, jnp.mean(steps.astype(jnp.float32)), positions, (steps, *tracks)

    fn = jax.vmap(run) if batched else run
    return jax.jit(fn).lower(example_agent, key).compile()
