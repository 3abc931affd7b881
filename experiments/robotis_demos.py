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

import json
import os
import sys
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


def _replay_scan(env, s0, acts, n, record: bool):
    """Replay `acts` (its first `n`) from `s0` until the first goal or collision: per step (the
    Transition when `record`, else None; valid; goal; crashed). A step that does both is a goal, as
    the evaluator counts it (the env pays the goal reward): not a crashed replay."""
    def step(c, x):
        s, live = c
        i, a = x
        ns = env.step(s, a)
        valid = live & (i < n)
        goal = valid & (ns.metrics["goal"] > 0)
        crash = valid & (ns.metrics["crash"] > 0) & ~goal
        tr = Transition(s.obs, a, ns.reward, ns.obs, ns.metrics["crash"], jnp.zeros(())) if record else None
        return (ns, valid & ~goal & ~crash), (tr, valid, goal, crash)

    _, out = jax.lax.scan(step, (s0, jnp.bool_(True)), (jnp.arange(acts.shape[0]), acts))
    return out


def replay(env, keys, actions, lengths):
    """Replay each episode's action sequence (actions [E, L] padded, lengths [E]) in `env` from
    `env.reset(key)`; returns (Transition [E, L], valid [E, L] 0/1, reached [E], crashed [E]) where
    an episode stops at its first goal or collision (valid marks the steps before and at it; a step
    that does both is a goal, as the evaluator counts it)."""
    def one(key, acts, n):
        tr, valid, goal, crash = _replay_scan(env, env.reset(key), acts, n, record=True)
        return tr, valid, jnp.any(goal), jnp.any(crash)

    return jax.device_get(jax.jit(jax.vmap(one))(keys, jnp.asarray(actions, jnp.int32), jnp.asarray(lengths)))


def mission_replay(env, keys, goals_idx, paths, goal_xy=None):
    """Replay the path of each mission's goal in `env` from `env.reset(key)` (the env's own lidar noise
    for that key): reached [E] and crashed [E] bool. `goals_idx` [E]: each mission's goal candidate;
    a mission whose goal has no path is neither (not reached). `goal_xy` (E, 2): put this goal into
    each reset state instead of the key's own (the same path under other noise draws)."""
    lengths = np.asarray([0 if paths[i] is None else len(paths[i]) for i in goals_idx])
    acts = np.zeros((len(goals_idx), max(int(lengths.max()), 1)), np.int32)
    for r, i in enumerate(goals_idx):
        if paths[i] is not None:
            acts[r, :lengths[r]] = paths[i]

    def one(key, goal, a, n):
        s0 = env.reset(key)
        if goal_xy is not None:
            s0 = s0.replace(info={**s0.info, "goal": goal})
        _, _, reached, crashed = _replay_scan(env, s0, a, n, record=False)
        return jnp.any(reached), jnp.any(crashed)

    goal = jnp.zeros((len(goals_idx), 2), jnp.float32) if goal_xy is None else jnp.asarray(goal_xy, jnp.float32)
    reached, crashed = jax.jit(jax.vmap(one))(keys, goal, jnp.asarray(acts), jnp.asarray(lengths))
    return np.asarray(reached), np.asarray(crashed)


def path_survival(env, paths, trials: int = 200, key: int = DEMO_KEY + 1):
    """Per goal candidate of `env`: the share of `trials` replays of its path (from t = 0, each under
    its own lidar noise draws) that reach the goal without a collision; 0 where it has no path. The
    mean over the candidates is what the planner scores on missions drawn uniformly among them."""
    goals = np.asarray(env.goal_candidates, np.float64)
    out = np.zeros(len(goals))
    with_path = [i for i, p in enumerate(paths) if p is not None]
    for start in range(0, len(with_path), 16):   # 16 goals x trials replays per call (one shape: padded)
        chunk = with_path[start:start + 16]
        idx = np.repeat(np.asarray(chunk + [chunk[-1]] * (16 - len(chunk))), trials)
        keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(key), start), len(idx))
        reached, _ = mission_replay(env, keys, idx, paths, goal_xy=goals[idx])
        out[chunk] = reached.reshape(16, trials).mean(1)[:len(chunk)]
    return out


def save_paths(path, env, paths, settings: dict, passes: list | None = None, pass_of: list | None = None,
               probability=None):
    """Write the search's paths (one per goal candidate of `env`, None: none) as JSON: the settings and,
    per candidate, its goal and its action sequence from t = 0 as a string of action digits.
    `passes` (a list of settings dicts) and `pass_of` (per candidate: the pass whose search gave its path)
    where several searches filled the file (`--fill`); `probability` (per candidate) the safest search's
    probability that its path reaches the goal under the lidar noise."""
    goals = np.asarray(env.goal_candidates, np.float64)
    doc = {"stage": int(env.config.stage), "num_actions": int(env.config.num_actions), **settings,
           "goals": len(goals), "goals_with_path": int(sum(p is not None for p in paths))}
    if passes is not None:
        doc["passes"] = passes
    doc["per_goal"] = [{"goal": [round(float(x), 3), round(float(y), 3)],
                        "actions": None if p is None else "".join(str(int(a)) for a in p),
                        **({} if pass_of is None or p is None else {"pass": int(pass_of[i])}),
                        **({} if probability is None else {"probability": round(float(probability[i]), 4)})}
                       for i, ((x, y), p) in enumerate(zip(goals, paths))]
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path, "w") as f:
        json.dump(doc, f, indent=0)
    return doc


def load_paths(path, env):
    """The paths of `save_paths`' file for `env`'s goal candidates (list of int32 arrays or None) and the
    file's settings; raises ValueError where the file's stage or goal candidates are not `env`'s."""
    with open(path) as f:
        doc = json.load(f)
    goals = np.asarray(env.goal_candidates, np.float64)
    got = np.asarray([g["goal"] for g in doc["per_goal"]], np.float64)
    if doc["stage"] != env.config.stage or got.shape != goals.shape or np.max(np.abs(got - goals)) > 1e-3:
        raise ValueError(f"{path}: paths for stage {doc['stage']}'s {len(got)} goal candidates, "
                         f"not robotis-stage{env.config.stage}'s {len(goals)}")
    if "probability" in doc["per_goal"][0]:
        doc["probability"] = [g["probability"] for g in doc["per_goal"]]
    if doc["num_actions"] != env.config.num_actions:
        raise ValueError(f"{path}: paths over {doc['num_actions']} actions, the env has {env.config.num_actions}")
    paths = [None if g["actions"] is None else np.asarray([int(c) for c in g["actions"]], np.int32)
             for g in doc["per_goal"]]
    settings = {k: v for k, v in doc.items() if k not in ("per_goal", "goals", "goals_with_path")}
    settings["pass_of"] = [g.get("pass", 0) for g in doc["per_goal"]]
    return paths, settings


def search_demos(env, search_env, episodes: int, horizon: int = 200, cell: float = 0.05, yaw_bins: int = 24,
                 clearance: float = 0.03, key: int = DEMO_KEY, progress: bool = False, paths_file: str | None = None):
    """`episodes` demonstration episodes for `env` (the training env, any observation wrapper) as one
    `Transition` batch, with a summary dict. `search_env`: the unwrapped stage without lidar noise
    (the search's model). Episodes whose first goal the search does not reach are skipped (drawn
    again). The search keeps `clearance` (m) above the collision range (default 0.03: three times
    the lidar noise's sigma); a replay that still collides in the noisy env is dropped.
    `paths_file`: take the paths from this file of `save_paths` (an offline search) instead of
    searching (horizon, cell, yaw_bins and clearance are then the file's)."""
    from experiments.robotis_reachability import goal_paths

    t0 = time.perf_counter()
    candidates = np.asarray(search_env.goal_candidates, np.float64)
    if paths_file is not None:
        paths, settings = load_paths(paths_file, search_env)
        horizon, cell, yaw_bins, clearance = (settings["horizon"], settings["cell_m"], settings["yaw_bins"],
                                              settings["clearance_m"])
    else:
        memo = (repr(search_env.config), horizon, cell, yaw_bins, clearance)
        if memo not in _PATHS:
            _PATHS[memo] = goal_paths(search_env, candidates, horizon, cell, yaw_bins, clearance, progress=progress)
        paths, _ = _PATHS[memo]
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
            "search": {"horizon": horizon, "cell_m": cell, "yaw_bins": yaw_bins, "clearance_m": clearance,
                       "wall_s": round(search_s, 1), "paths_file": paths_file},
            "wall_s": round(time.perf_counter() - t0, 1)}
    return demos, info


def parse_args(argv=None):
    from jaxnav import cli
    p = cli.ArgumentParser(prog="python -m experiments.robotis_demos",
                           description="the search's demonstration paths once, offline: one action sequence "
                                       "per goal candidate, written to --out (JSON)")
    p.add_argument("--stage", type=int, default=3)
    p.add_argument("--cell", type=float, default=0.03, help="merge states within this x / y cell (m; default 0.03)")
    p.add_argument("--yaw-bins", type=int, default=36, help="merge states within 360 / this degrees of yaw (default 36)")
    p.add_argument("--horizon", type=int, default=250, help="steps (default 250, the committed reachability answer's)")
    p.add_argument("--clearance", type=float, default=0.015,
                   help="m above the collision range (a margin for the lidar noise; default 0.015)")
    p.add_argument("--safest", action="store_true",
                   help="per goal the path most likely to reach it under the lidar noise (robotis_reachability."
                        "safest_paths: cells keep their most probable state; --clearance and --final-step-any unused) "
                        "and its probability; default: the first collision-free path with --clearance")
    p.add_argument("--tolerance", type=float, default=0.0, metavar="P",
                   help="with --safest: per goal the shortest path within P of the goal's best probability "
                        "(default 0: the most probable path)")
    p.add_argument("--final-step-any", action="store_true",
                   help="the step that reaches the goal may collide or come within the clearance (the env scores it "
                        "as the goal); every earlier step keeps the clearance (default: every step does)")
    p.add_argument("--fill", default=None, metavar="FILE",
                   help="start from FILE's paths (an earlier run of this command) and add this search's paths for "
                        "the goals FILE has none for; the file records each search as a pass")
    p.add_argument("--out", required=True, help="the paths file (JSON), e.g. docs/discrete/robotis-stage3-paths.json")
    args = p.parse_args(argv)
    if args.horizon < 1 or args.cell <= 0 or args.yaw_bins < 4 or args.clearance < 0 or not 1 <= args.stage <= 3:
        p.error("--stage 1-3, --horizon >= 1, --cell > 0, --yaw-bins >= 4 and --clearance >= 0")
    if not 0 <= args.tolerance < 1 or (args.tolerance and not args.safest):
        p.error("--tolerance P needs --safest and 0 <= P < 1")
    if args.safest and (args.fill is not None or args.final_step_any):
        p.error("--safest answers every goal itself and lets the goal step collide: no --fill, no --final-step-any")
    return args


def main(argv=None):
    args = parse_args(argv)
    from experiments.robotis_reachability import goal_paths, safest_paths
    from jaxnav.envs.robotis import RobotisConfig, RobotisEnv

    env = RobotisEnv(RobotisConfig(stage=args.stage, noise_sigma=0.0))
    goals = np.asarray(env.goal_candidates, np.float64)
    print(f"robotis-stage{args.stage}: paths to {len(goals)} goal candidates, horizon {args.horizon} steps, cells "
          f"{args.cell} m x {360 / args.yaw_bins:.1f} deg, "
          + ("the most probable under the lidar noise" if args.safest else f"clearance {args.clearance} m"), flush=True)
    t0 = time.time()
    prob = None
    if args.safest:
        sigma = RobotisConfig(stage=args.stage).noise_sigma   # the noise of the env the paths are replayed in
        paths, prob, _ = safest_paths(env, goals, args.horizon, args.cell, args.yaw_bins, sigma, progress=True,
                                      tolerance=args.tolerance)
    else:
        paths, _ = goal_paths(env, goals, args.horizon, args.cell, args.yaw_bins, args.clearance, progress=True,
                              final_step_any=args.final_step_any)
    wall = time.time() - t0
    this = {"horizon": args.horizon, "cell_m": args.cell, "yaw_bins": args.yaw_bins, "clearance_m": args.clearance,
            "final_step_any": args.final_step_any, "wall_s": round(wall, 1)}
    if args.safest:
        this = {"search": "safest", "horizon": args.horizon, "cell_m": args.cell, "yaw_bins": args.yaw_bins,
                "clearance_m": 0.0, "sigma_m": sigma, "final_step_any": True, "tolerance": args.tolerance,
                "wall_s": round(wall, 1),
                "mean_probability": round(float(np.mean(prob)), 4)}
    if args.fill is None:
        doc = save_paths(args.out, env, paths, this, probability=prob)
    else:
        old, prev = load_paths(args.fill, env)
        passes = prev.get("passes") or [{k: prev.get(k, False) for k in this}]
        pass_of = [po if o is not None else len(passes) for po, o in zip(prev["pass_of"], old)]
        merged = [o if o is not None else p for o, p in zip(old, paths)]
        added = sum(o is None and p is not None for o, p in zip(old, paths))
        print(f"robotis-stage{args.stage}: {args.fill} has paths to {sum(o is not None for o in old)} goals; "
              f"this search adds {added}", flush=True)
        passes = passes + [this]
        top = {k: max(q[k] for q in passes) if k == "horizon" else passes[0][k] for k in this}   # the first pass's settings, the longest horizon
        top["wall_s"] = round(sum(q["wall_s"] for q in passes), 1)
        doc = save_paths(args.out, env, merged, top, passes, pass_of)
    extra = "" if prob is None else f" (reached under the lidar noise with probability {np.mean(prob):.1%} on average over all goals)"
    print(f"robotis-stage{args.stage}: paths to {doc['goals_with_path']}/{len(goals)} goals{extra}; {wall:.0f} s; "
          f"wrote {args.out}")
    return doc


if __name__ == "__main__":
    sys.exit(0 if main() is not None else 1)
