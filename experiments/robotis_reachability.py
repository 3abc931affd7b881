"""Which goals of a ROBOTIS stage can any policy reach? A time-expanded reachability search.

    python -m experiments.robotis_reachability --stage 3          # ~minutes on 2 CPU cores
    python -m experiments.robotis_reachability --stage 2 --cell 0.02 --yaw-bins 90

The evaluation of `experiments.robotis` (a mission: the robot at the start pose at time 0,
one goal drawn uniformly from the stage's respawn candidates, success when it is reached
within 500 steps without a collision) has a ceiling set by the world alone: in stage 3 the
four cylinders sweep their ring at 0.42 m/s while the robot drives at a fixed 0.15 m/s. This
search gives that ceiling. From the start state it keeps the set of every collision-free state
after t steps, expands it by the 5 actions with the env's own `step` (its kinematics, moving
obstacles at time t, lidar scan and its 0.13 m collision rule), and merges states that fall into
the same (x, y, yaw) cell (--cell m, --yaw-bins). A goal is reachable when some state of some
step 1..horizon is within the goal range (the env's rounded distance < 0.2 m). Every goal of the
respawn grid is answered by the one search, and the share of reachable goals is the best success
rate any policy can have on the evaluation's missions, up to the merging of nearby states (run
two resolutions to see its effect) and without lidar noise (the noise only adds collisions at
the threshold).

Writes --out (default runs/robotis-stage<N>-reachability): reachability.json (per goal: reachable,
first step) and reachability.png (the goal grid coloured by the answer).
"""
from __future__ import annotations

import json
import os
import sys
import time

import numpy as np


def _batched_step(env, clearance: float = 0.0):
    """A jitted (poses at one time, the obstacles then) -> (poses, alive, the obstacles a step later)
    over a batch of poses and every action. `clearance` > 0: alive only with the scan's minimum range
    at least that much above the collision range (0: the env's own collision rule)."""
    import jax
    import jax.numpy as jnp

    base = env.reset(jax.random.PRNGKey(0))

    def one(pose, t, movers, legs, action):
        info = dict(base.info, pose=pose, time=t, movers=movers, legs=legs)
        nxt = env.step(base.replace(info=info), action)
        if clearance > 0:
            return nxt.info["pose"], nxt.metrics["min_range"] >= env.config.collision_range + clearance
        return nxt.info["pose"], nxt.metrics["crash"] < 0.5

    def step(poses, t, movers, legs):
        acts = jnp.arange(env.config.num_actions, dtype=jnp.int32)
        new_poses, alive = jax.vmap(lambda a: jax.vmap(lambda p: one(p, t, movers, legs, a))(poses))(acts)
        # the step moves the obstacles to time t + dt for every pose alike: once more here, not per pose
        return new_poses, alive, env.move_obstacles(movers, legs, t + env.config.control_dt)

    return base, jax.jit(step)


def _first_per_cell(cells):
    """Indices (ascending) of the first row of each distinct row of the (N, D) integer cell indices.
    The rows are packed into one int64 key (a mixed radix over each column's range), since a 1-D
    unique is several times faster than np.unique(axis=0)."""
    if len(cells) == 0:
        return np.zeros(0, np.int64)
    cells = cells - cells.min(axis=0)
    radix = cells.max(axis=0) + 1
    if np.prod(radix.astype(np.float64)) >= 2.0 ** 62:
        raise OverflowError(f"cell index ranges {radix.tolist()} do not fit one int64 key")
    key = np.zeros(len(cells), np.int64)
    for d in range(cells.shape[1]):
        key = key * radix[d] + cells[:, d]
    _, keep = np.unique(key, return_index=True)
    return np.sort(keep)


def _one_per_cell(xy, cell):
    """One point per (cell x cell) square (the first): a goal test against thousands of points, not millions."""
    return xy[_first_per_cell(np.floor(xy / cell).astype(np.int64))]


def _expand(step, poses, t, movers, legs):
    """Every action from every pose (n, 3) at time t: the poses reached (A * n, 3; row a * n + i: pose i
    after action a), alive (A * n) and the obstacles a step later. The batch is padded to a power of
    two, so the search compiles a few shapes only."""
    import jax.numpy as jnp
    n = len(poses)
    size = 1 << max(int(np.ceil(np.log2(max(n, 1)))), 6)
    padded = np.zeros((size, 3), np.float32)
    padded[:n] = poses
    new_poses, alive, obstacles = step(jnp.asarray(padded), jnp.float32(t), movers, legs)
    return np.asarray(new_poses)[:, :n].reshape(-1, 3), np.asarray(alive)[:, :n].reshape(-1), obstacles


def _state_cells(poses, cell: float, yaw_bins: int):
    """The (x, y, yaw) merging cell of each pose (N, 3): N x 3 integer indices."""
    yaw_step = 2 * np.pi / yaw_bins
    return np.stack([np.floor(poses[:, 0] / cell), np.floor(poses[:, 1] / cell),
                     np.floor((poses[:, 2] + np.pi) / yaw_step) % yaw_bins], -1).astype(np.int64)


def _goal_hits(xy, goals, open_goals, goal_range: float):
    """The env's goal test, round(distance, 2) < goal_range, of the points xy (M, 2) against the open
    goals (indices into goals), in chunks of at most about 4M distances: yields (chunk of goal
    indices, inside [len(chunk), M] bool)."""
    for chunk in np.array_split(open_goals, max(1, len(open_goals) * len(xy) // 4_000_000 + 1)):
        d = np.hypot(xy[None, :, 0] - goals[chunk, None, 0], xy[None, :, 1] - goals[chunk, None, 1])
        yield chunk, np.round(d, 2) < goal_range


def reachable_goals(env, goals, horizon: int = 500, cell: float = 0.02, yaw_bins: int = 72,
                    progress: bool = False):
    """For each goal (G, 2): the first step (1..horizon) at which some collision-free state is
    within the env's goal range of it, or -1. Also returns per-step counts of kept states."""
    goals = np.asarray(goals, np.float64)
    base, step = _batched_step(env)
    poses = np.asarray(base.info["pose"], np.float32)[None]
    movers, legs = base.info["movers"], base.info["legs"]
    first = np.full(len(goals), -1, np.int64)
    counts = []
    dt = float(env.config.control_dt)
    goal_range = float(env.config.goal_range)
    for k in range(1, horizon + 1):
        new_poses, alive, (movers, legs) = _expand(step, poses, (k - 1) * dt, movers, legs)
        # the env's test, round(distance, 2) < goal_range; a step that reaches the goal counts even if
        # it also collides (the env pays the goal reward then), so this is the permissive side
        open_goals = np.flatnonzero(first < 0)
        if len(open_goals):
            xy = _one_per_cell(new_poses[:, :2].astype(np.float64), 0.005)
            for chunk, inside in _goal_hits(xy, goals, open_goals, goal_range):
                first[chunk[np.any(inside, axis=1)]] = k
        poses = new_poses[alive]
        if len(poses) == 0:
            counts.append(0)
            break
        # merge states in one (x, y, yaw) cell: keep the first
        poses = poses[_first_per_cell(_state_cells(poses, cell, yaw_bins))]
        counts.append(len(poses))
        if progress and (k % 25 == 0 or k == horizon):
            print(f"  step {k}/{horizon}: {len(poses):,} states, {np.sum(first >= 0)}/{len(goals)} goals reached",
                  flush=True)
        if np.all(first >= 0):
            break
    return first, counts


def goal_paths(env, goals, horizon: int = 200, cell: float = 0.05, yaw_bins: int = 24, clearance: float = 0.0,
               progress: bool = False, final_step_any: bool = False):
    """For each goal (G, 2): a discrete action sequence that takes the robot from the start pose at
    time 0 into the goal range without a collision (the env's noise-free kinematics, scan and
    collision rule), or None where the search finds none within `horizon` steps. The same
    time-expanded search as `reachable_goals` (one pass answers every goal), keeping each kept
    state's parent and action; merging keeps the first state of a cell exactly as it is, so
    every returned sequence replays to the state the search saw, within the goal range at its last
    step at the latest (the goal test looks at one state per 5 mm square, so an earlier state of the
    path can already be within range). Only collision-free states reach
    a goal here (`reachable_goals` also counts a step that reaches it while colliding); `clearance`
    (m) keeps only states whose scan stays that far above the collision range (a margin for the
    lidar noise of the env the paths are replayed in). `final_step_any`: the step that reaches the
    goal may also collide or come closer than the clearance (the env scores such a step as the goal,
    as `reachable_goals` counts it; every earlier step still keeps the clearance), so the last step
    needs no margin for the noise. Returns (paths, first) with `first` the sequence lengths (-1: none)."""
    goals = np.asarray(goals, np.float64)
    base, step = _batched_step(env, clearance)
    poses = np.asarray(base.info["pose"], np.float32)[None]
    movers, legs = base.info["movers"], base.info["legs"]
    first = np.full(len(goals), -1, np.int64)
    hit_parent = np.full(len(goals), -1, np.int64)   # the goal step's parent (index into the kept states before it)
    hit_action = np.full(len(goals), -1, np.int64)
    parents, actions = [], []   # per step k: each kept state's parent (in step k - 1's kept states) and action
    dt, goal_range = float(env.config.control_dt), float(env.config.goal_range)
    for k in range(1, horizon + 1):
        n = len(poses)
        new_poses, alive, (movers, legs) = _expand(step, poses, (k - 1) * dt, movers, legs)
        alive_idx = np.flatnonzero(alive)
        open_goals = np.flatnonzero(first < 0)
        # the states a goal may be reached in: collision-free (and clear) ones, or every one
        hit_idx = np.arange(len(new_poses)) if final_step_any else alive_idx
        if len(open_goals) and len(hit_idx):
            xy_all = new_poses[hit_idx, :2].astype(np.float64)
            keep = _first_per_cell(np.floor(xy_all / 0.005).astype(np.int64))
            xy = xy_all[keep]
            for chunk, inside in _goal_hits(xy, goals, open_goals, goal_range):
                hit = np.any(inside, axis=1)
                j = hit_idx[keep[np.argmax(inside[hit], axis=1)]]
                first[chunk[hit]], hit_parent[chunk[hit]], hit_action[chunk[hit]] = k, j % n, j // n
        if len(alive_idx) == 0 or np.all(first >= 0):
            break
        kept = alive_idx[_first_per_cell(_state_cells(new_poses[alive_idx], cell, yaw_bins))]
        poses = new_poses[kept]
        parents.append((kept % n).astype(np.int32))
        actions.append((kept // n).astype(np.int8))
        if progress and (k % 25 == 0 or k == horizon):
            print(f"  step {k}/{horizon}: {len(poses):,} states, {np.sum(first >= 0)}/{len(goals)} goals reached",
                  flush=True)
    paths = []
    for g in range(len(goals)):
        if first[g] < 0:
            paths.append(None)
            continue
        seq, i = [int(hit_action[g])], int(hit_parent[g])
        for k in range(first[g] - 2, -1, -1):   # kept states of step k + 1 (0-based lists): back to the start
            seq.append(int(actions[k][i]))
            i = int(parents[k][i])
        paths.append(np.asarray(seq[::-1], np.int32))
    return paths, first


def _batched_step_survival(env, sigma: float):
    """As `_batched_step`, but with each step's log-probability of passing the collision test under the
    lidar's Gaussian range noise instead of `alive`: the test fails when some beam reads below the
    collision range, beam by beam independently, so log P = sum_i log Phi((r_i - range) / sigma) over
    the noise-free ranges r_i of the scan after the step (a range at the scan's clamp: probability 0)."""
    import jax
    import jax.numpy as jnp
    from jax.scipy.stats import norm

    base = env.reset(jax.random.PRNGKey(0))
    beams = int(env.lidar_config.num_beams)

    def one(pose, t, movers, legs, action):
        info = dict(base.info, pose=pose, time=t, movers=movers, legs=legs)
        nxt = env.step(base.replace(info=info), action)
        ranges = nxt.obs[:beams]   # the env's noise-free state: [0:beams] are the ranges
        logp = norm.logcdf((ranges - env.config.collision_range) / sigma)
        # a range at the scan's lower clamp hides how much closer the surface is: count it as a collision,
        # so a path's probability here never exceeds its true one
        logp = jnp.where(ranges <= env.lidar_config.range_min + 1e-6, -jnp.inf, logp)
        return nxt.info["pose"], jnp.sum(logp)

    def step(poses, t, movers, legs):
        acts = jnp.arange(env.config.num_actions, dtype=jnp.int32)
        new_poses, logp = jax.vmap(lambda a: jax.vmap(lambda p: one(p, t, movers, legs, a))(poses))(acts)
        return new_poses, logp, env.move_obstacles(movers, legs, t + env.config.control_dt)

    return base, jax.jit(step)


def safest_paths(env, goals, horizon: int = 250, cell: float = 0.03, yaw_bins: int = 36, sigma: float = 0.01,
                 floor: float = 0.05, progress: bool = False, tolerance: float = 0.0):
    """For each goal (G, 2): the action sequence from the start pose at time 0 with the highest
    probability of reaching the goal under the lidar noise (sigma m per beam, the env's 0.01), and that
    probability; None and 0 where none above `floor` is found. The noise moves nothing (the kinematics
    and the cylinders are exact), it only fails the collision test at random, so a mission's best
    success probability over every policy is the best over action sequences of the product of the
    steps' passing probabilities (`_batched_step_survival`); the step that reaches the goal needs
    none (the env scores it as the goal). The same time-expanded search as `goal_paths`, but a cell
    keeps its most probable state (not the first), a state below `floor` is dropped, and a goal keeps
    the best of every step that reaches it. Merging drops states, so each probability is that of a
    real path: a lower bound on the best policy's (the noise-free `reachable_goals` bounds it above).
    `tolerance` > 0: per goal the shortest path whose probability is within `tolerance` of the goal's
    best (a learner imitates a short path more easily than one that waits and detours).
    Returns (paths, probability [G], length [G], -1: none)."""
    goals = np.asarray(goals, np.float64)
    base, step = _batched_step_survival(env, sigma)
    poses = np.asarray(base.info["pose"], np.float32)[None]
    score = np.zeros(1)   # log P(no collision so far) of each kept state
    movers, legs = base.info["movers"], base.info["legs"]
    best = np.full(len(goals), -np.inf)
    # per goal and step: the most probable state reaching it then, its parent and action
    step_val = np.full((len(goals), horizon), -np.inf)
    step_parent = np.full((len(goals), horizon), -1, np.int64)
    step_action = np.full((len(goals), horizon), -1, np.int64)
    parents, actions = [], []
    dt, goal_range, log_floor = float(env.config.control_dt), float(env.config.goal_range), float(np.log(floor))
    for k in range(1, horizon + 1):
        n = len(poses)
        new_poses, logp, (movers, legs) = _expand(step, poses, (k - 1) * dt, movers, legs)
        parent_score = np.tile(score, env.config.num_actions)          # row a * n + i: pose i's score
        # the goal test: a state reaching a goal carries its parent's probability (the goal step needs none)
        order = np.argsort(-parent_score, kind="stable")
        cells = np.floor(new_poses[order, :2].astype(np.float64) / 0.005).astype(np.int64)
        top = order[_first_per_cell(cells)]                              # the most probable state per 5 mm square
        # the goals this step can matter for: every goal with a tolerance (an earlier, nearly as good
        # arrival is kept for the choice at the end), otherwise those whose best it can still raise
        useful = np.arange(len(goals)) if tolerance > 0 else np.flatnonzero(best < parent_score.max())
        if len(useful):
            xy = new_poses[top, :2].astype(np.float64)
            for chunk, inside in _goal_hits(xy, goals, useful, goal_range):
                cand = np.where(inside, parent_score[top][None, :], -np.inf)
                j = np.argmax(cand, axis=1)
                val = cand[np.arange(len(chunk)), j]
                hit = val > -np.inf
                g, jj = chunk[hit], top[j[hit]]
                step_val[g, k - 1], step_parent[g, k - 1], step_action[g, k - 1] = val[hit], jj % n, jj // n
                best[g] = np.maximum(best[g], val[hit])
        cum = parent_score + np.asarray(logp, np.float64)
        alive_idx = np.flatnonzero(cum >= log_floor)
        if len(alive_idx) == 0:
            break
        # merge: per (x, y, yaw) cell the most probable state
        alive_idx = alive_idx[np.argsort(-cum[alive_idx], kind="stable")]
        kept = alive_idx[_first_per_cell(_state_cells(new_poses[alive_idx], cell, yaw_bins))]
        poses, score = new_poses[kept], cum[kept]
        parents.append((kept % n).astype(np.int32))
        actions.append((kept // n).astype(np.int8))
        if progress and (k % 25 == 0 or k == horizon):
            print(f"  step {k}/{horizon}: {len(poses):,} states, {np.sum(best >= log_floor)}/{len(goals)} goals, "
                  f"mean best probability {np.mean(np.exp(best)):.3f}", flush=True)
    paths, prob = [], np.zeros(len(goals))
    first = np.full(len(goals), -1, np.int64)
    for g in range(len(goals)):
        if best[g] < log_floor:
            paths.append(None)
            continue
        ok = np.exp(step_val[g]) >= np.exp(best[g]) - tolerance - 1e-12 if tolerance > 0 else step_val[g] >= best[g]
        first[g] = int(np.argmax(ok)) + 1   # the earliest step at the best (within the tolerance)
        prob[g] = float(np.exp(step_val[g, first[g] - 1]))
        seq, i = [int(step_action[g, first[g] - 1])], int(step_parent[g, first[g] - 1])
        for kk in range(first[g] - 2, -1, -1):
            seq.append(int(actions[kk][i]))
            i = int(parents[kk][i])
        paths.append(np.asarray(seq[::-1], np.int32))
    return paths, prob, first


def parse_args(argv=None):
    from jaxnav import cli
    p = cli.ArgumentParser(prog="python -m experiments.robotis_reachability", description=__doc__.split("\n")[0])
    p.add_argument("--stage", type=int, default=3)
    p.add_argument("--horizon", type=int, default=500, help="steps (default 500, the evaluation's)")
    p.add_argument("--cell", type=float, default=0.02, help="merge states within this x / y cell (m)")
    p.add_argument("--yaw-bins", type=int, default=72, help="merge states within 360 / this degrees of yaw")
    p.add_argument("--obstacle-rotation", type=float, default=None, metavar="RAD_S",
                   help="stage 3's cylinder speed about the origin (default: the world's 0.5 rad/s); "
                        "not the study's task: what the goal would allow at another speed")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if args.horizon < 1 or args.cell <= 0 or args.yaw_bins < 4:
        p.error("--horizon must be >= 1, --cell > 0 and --yaw-bins >= 4")
    from jaxnav.envs.robotis import obstacle_rotation_problem
    problem = obstacle_rotation_problem(args.stage, args.obstacle_rotation)  # the config's own check
    if problem:
        p.error(f"--obstacle-rotation {args.obstacle_rotation}: {problem}")
    return args


def main(argv=None):
    args = parse_args(argv)
    from jaxnav.envs.robotis import RobotisConfig, RobotisEnv

    env = RobotisEnv(RobotisConfig(stage=args.stage, noise_sigma=0.0, obstacle_rotation=args.obstacle_rotation))
    goals = np.asarray(env.goal_candidates, np.float64)
    tag = "" if args.obstacle_rotation is None else f"-rot{args.obstacle_rotation:g}"
    out = args.out or os.path.join("runs", f"robotis-stage{args.stage}{tag}-reachability")
    os.makedirs(out, exist_ok=True)
    print(f"robotis-stage{args.stage}: {len(goals)} goal candidates, horizon {args.horizon} steps, "
          f"cells {args.cell} m x {360 / args.yaw_bins:.1f} deg", flush=True)
    t0 = time.time()
    first, counts = reachable_goals(env, goals, args.horizon, args.cell, args.yaw_bins, progress=True)
    wall = time.time() - t0
    ok = first >= 0
    summary = {
        "stage": args.stage, "obstacle_rotation_rad_s": env.obstacle_rotation, "horizon": args.horizon,
        "cell_m": args.cell, "yaw_bins": args.yaw_bins,
        "goals": len(goals), "reachable": int(ok.sum()), "reachable_share": float(ok.mean()),
        "median_first_step": float(np.median(first[ok])) if ok.any() else None,
        "max_states": int(max(counts)) if counts else 0, "steps_searched": len(counts), "wall_s": round(wall, 1),
        "per_goal": [{"goal": [round(float(x), 3), round(float(y), 3)], "first_step": int(f)}
                     for (x, y), f in zip(goals, first)],
    }
    with open(os.path.join(out, "reachability.json"), "w") as f:
        json.dump(summary, f, indent=1)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(5.5, 5))
        env.world_outline(ax)
        ax.scatter(goals[ok, 0], goals[ok, 1], c=first[ok], cmap="viridis", s=18, label="reachable (colour: first step)")
        ax.scatter(goals[~ok, 0], goals[~ok, 1], marker="x", c="tab:red", s=18, label="no policy reaches it")
        ax.plot(*env.start_pose[:2], "k^", label="start")
        ax.set_aspect("equal")
        speed = "" if args.obstacle_rotation is None else f" (cylinders at {args.obstacle_rotation:g} rad/s)"
        ax.set_title(f"robotis-stage{args.stage}{speed}: {ok.sum()}/{len(goals)} goals reachable within {args.horizon} steps")
        ax.legend(loc="upper right", fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(out, "reachability.png"), dpi=120)
        plt.close(fig)
    except ImportError:
        pass
    print(f"robotis-stage{args.stage}: {ok.sum()}/{len(goals)} goals ({ok.mean():.1%}) reachable by any policy "
          f"within {args.horizon} steps; {wall:.0f} s; wrote {out}")
    return summary


if __name__ == "__main__":
    sys.exit(0 if main() is not None else 1)
