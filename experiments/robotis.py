"""Train DQN (or QR-DQN) on a ROBOTIS TurtleBot3 stage over several seeds at once, evaluate, plot.

    python -m experiments.robotis --stage 1            # DQN, `robotis-fast` preset, 3 seeds vmapped
    python -m experiments.robotis --stage 4 --preset robotis-sb3like   # optimised as SB3
    python -m experiments.robotis --stage 1 --preset robotis   # the ROBOTIS recipe itself
    python -m experiments.robotis --stage 2 --steps 100000 --algo qrdqn
    python -m experiments.robotis --stage 3 --set hidden=256,256 n_step=3   # agent fields on the preset
    python -m experiments.robotis --stage 3 --demos search --set hidden=256,256 dropout=0   # + a planner's demos

Default preset `robotis-fast` on every stage: the ROBOTIS recipe without its online-net bootstrap
and with epsilon decaying linearly over the first 10 % of the run (see `jaxnav.agents.dqn`; on
stage 4 it beat `robotis-sb3like` through this CLI, 47/48/45 vs 47/40/48 of 50 missions). Presets
with a linear epsilon explore over the first 10 % of `--steps` (`--explore-fraction`); presets with `lr_end` anneal the
lr over the whole run. The
replay buffer holds the whole run (min(the preset's size, steps x envs), or `--buffer-size`),
so a checkpoint stays small (60k transitions of stage 2: 14 MB) and nothing is overwritten.

The seeds train side by side as one jitted, vmapped loop (`jaxnav.trainer.run_seeds`), each
with its own env(s) (`--num-envs`, 1 as in the original). Output in `--out` (default
runs/robotis-stage<N>-<algo>-<preset>):

* reward_curve.png, q_curve.png: per-episode total reward and average max-Q (over the
  replayed batch) against env steps, one line per seed (the e-manual's two graphs);
* trajectories.png: evaluation missions of the first seed;
* seed<K>/metrics.csv, TensorBoard events, checkpoint.npz (resumable with
  `python -m experiments.corridor --resume` machinery: `jaxnav.trainer.train(resume=...)`);
* summary.json: `eval.success_rate` (median over seeds) and its per-seed values, goals per
  episode, the share of episodes without collision, curves' last values, wall time.

Evaluation (greedy policy): *missions*: the robot at the start pose, one goal drawn by the
stage's respawn rule, success when it is reached within 500 steps without a collision;
`success_rate` = reached missions / missions. *Episodes*: the training setting, 500 steps
with goals respawning: goals per episode and the share of episodes ending without collision.

Stage 3 at the study's 0.5 rad/s also reports success over the missions whose goal the reachability
search (`experiments.robotis_reachability`, committed as docs/discrete/robotis-stage3-reachability.json;
`--reachability FILE` for another) marks reachable: `eval.success_rate_reachable`, and the share of
the missions that are reachable, `eval.reachable_share` (the ceiling any policy has on them).
`baselines` in summary.json: a random and a scripted (turn toward the goal, lidar ignored) policy on
the same missions, and on stage 3 the planner: the safest search's path for each mission's goal
(docs/discrete/robotis-stage3-safest-paths.json, `python -m experiments.robotis_demos --safest`)
replayed open loop; `eval.ceiling_all_goals_under_noise` is the mean of that search's probabilities
of reaching each goal under the lidar noise (a lower bound on the best policy's success, where the
noise-free reachability bounds it above). `--baselines-only` writes just those (baselines.json).
`--observe time pose` also shows the agent its clock and odometry pose (jaxnav.envs.wrappers.Odometry).

`--demos search` (stages 1-3) also learns from demonstrations: the reachability search with
back-pointers (`experiments.robotis_demos`; it knows the map and the obstacles' motion, which the
policy does not see) drives `--demo-episodes` training episodes (reset keys of their own, not the
evaluation's) from time 0 to their first goal in the real env; DQN trains on them with mixed replay
(`--demo-fraction`), `--demo-pretrain` updates on them alone first and DQfD's large-margin loss
(`--demo-margin WEIGHT MARGIN`); summary.json's `demos` records what the search and the replays gave.
`--demo-paths FILE` replays paths computed once offline (`python -m experiments.robotis_demos --stage 3
--out FILE`; stage 3's are docs/discrete/robotis-stage3-paths.json) instead of searching at run time.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxnav
from jaxnav import agents, cli, trainer
from jaxnav.envs.robotis import obstacle_rotation_problem
from jaxnav.envs.wrappers import ObservationHistory, Odometry
from jaxnav.replay.demos import DemoConfig
from jaxnav.trainer import checkpoint, records
from jaxnav.trainer.evaluate import make_evaluator

GOALS = {1: 0.95, 2: 0.95, 3: 0.90, 4: 0.90}
# The reachability search's answer for the study's stage 3 (`python -m experiments.robotis_reachability
# --stage 3 --cell 0.02 --yaw-bins 72 --horizon 250`): which respawn candidates any policy can reach.
REACHABILITY = {3: os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "docs", "discrete", "robotis-stage3-reachability.json")}
REACHABLE_GOAL = 0.90   # success on the reachable missions, and the share of the ceiling over all missions
# The safest search's paths for the study's stage 3 (`python -m experiments.robotis_demos --stage 3 --safest
# --out FILE`): per goal the action sequence most likely to reach it under the lidar noise, and that
# probability. The planner baseline replays them on the evaluation's missions.
SAFEST_PATHS = {3: os.path.join(os.path.dirname(REACHABILITY[3]), "robotis-stage3-safest-paths.json")}


class ChunkStatus:
    """Progress after every chunk, as the trainer's: on a terminal one line rewritten in place
    (`\\r`) on stderr; elsewhere (a file, a pipe) a plain line at most every `interval_s` seconds
    and at the last chunk, so a redirected log stays a log of short lines."""

    def __init__(self, stream=None, interval_s: float = 5.0, enabled: bool = True):
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s, self.enabled = interval_s, enabled
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self._open, self._last = False, None

    def update(self, text: str, last: bool = False) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + text + "   ")
            self._open = True
        else:
            now = time.perf_counter()
            if self._last is None or last or now - self._last >= self.interval_s:
                self.stream.write(text + "\n")
                self._last = now
        self.stream.flush()

    def close(self) -> None:
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.robotis", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stage", type=int, default=1)
    p.add_argument("--algo", default="dqn", help="dqn | qrdqn")
    p.add_argument("--preset", default="robotis-fast",
                   help="robotis-fast (default, every stage) | robotis-sb3like | robotis | sb3 | parallel")
    p.add_argument("--steps", type=int, default=60_000, help="env transitions per seed")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--num-envs", type=int, default=1)
    p.add_argument("--buffer-size", type=int, default=None,
                   help="replay capacity (default: min(the preset's, steps x envs))")
    p.add_argument("--chunk-steps", type=int, default=500, help="vector steps per jitted chunk (one log row)")
    p.add_argument("--eval-missions", type=int, default=50)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", default=None)
    p.add_argument("--obstacle-rotation", type=float, default=None, metavar="RAD_S",
                   help="stage 3 only: the cylinders' speed about the origin (default: the study's 0.5 rad/s; "
                        "another speed is not the study's task)")
    p.add_argument("--history", type=int, default=1, metavar="K",
                   help="the agent sees the last K states stacked, newest first (jaxnav.envs.wrappers."
                        "ObservationHistory; default 1: the original's state); K > 1 shows the obstacles' motion")
    p.add_argument("--delta-scale", type=float, default=None, metavar="X",
                   help="with --history K > 1: the newest state then the K - 1 changes between successive states, "
                        "times X (ObservationHistory's delta_scale; default: the raw stack)")
    p.add_argument("--observe", nargs="+", default=[], choices=("time", "pose"), metavar="EXTRA",
                   help="also show the agent its clock (time: steps since the reset / 500) and/or its odometry pose "
                        "(pose: x, y, cos yaw, sin yaw) after the study's state (jaxnav.envs.wrappers.Odometry; "
                        "default: the study's state only); the env, its reward and its ends are unchanged")
    p.add_argument("--explore-fraction", type=float, default=0.1, metavar="F",
                   help="presets with a linear epsilon decay it over this share of the run (default 0.1, as SB3)")
    cli.add_agent_set(p, "n_step=3 hidden=256,256", on="top of the preset")
    p.add_argument("--reachability", default=None, metavar="JSON",
                   help="a reachability.json of `experiments.robotis_reachability` for this stage and speed: the "
                        "evaluation also reports success on the missions it marks reachable (default: the committed "
                        "search for stage 3 at the study's speed, none otherwise)")
    p.add_argument("--demos", default="none", choices=("none", "search"),
                   help="search: learn also from demonstrations of the reachability search (experiments.robotis_demos: "
                        "a planner that knows the map and the cylinders' motion drives --demo-episodes training "
                        "episodes to their first goal in the real env; mixed replay, DQfD's margin loss); default none")
    p.add_argument("--demo-episodes", type=int, default=600, metavar="N",
                   help="with --demos: demonstration episodes (their own reset keys, not the evaluation's; default 600)")
    p.add_argument("--demo-fraction", type=float, default=0.5, metavar="F",
                   help="with --demos: share of every batch drawn from the demonstrations (default 0.5)")
    p.add_argument("--demo-fraction-end", type=float, default=None, metavar="F",
                   help="with --demos: anneal the share linearly to F over the run's updates (default: constant)")
    p.add_argument("--demo-pretrain", type=int, default=10_000, metavar="U",
                   help="with --demos: gradient updates on the demonstrations alone before the first env step "
                        "(default 10000)")
    p.add_argument("--demo-margin", type=float, nargs=2, default=(20.0, 5.0), metavar=("WEIGHT", "MARGIN"),
                   help="with --demos: DQfD's large-margin loss on demonstration samples, its weight and margin in "
                        "Q units (the agent config's demo_margin_weight and demo_margin; default 20 5, since a goal "
                        "pays 200 here; WEIGHT 0: off)")
    p.add_argument("--demo-search", type=float, nargs=4, default=(0.04, 36, 150, 0.015),
                   metavar=("CELL", "YAW_BINS", "HORIZON", "CLEARANCE"),
                   help="with --demos: the search's cell (m), yaw bins, horizon (steps) and clearance above the "
                        "collision range (m, a margin for the lidar noise; default 0.04 36 150 0.015)")
    p.add_argument("--demo-paths", default=None, metavar="FILE",
                   help="with --demos: take the demonstrations' paths from FILE (written once, offline, by "
                        "python -m experiments.robotis_demos --out FILE; stage 3's is docs/discrete/robotis-stage3-paths.json) "
                        "instead of searching at run time (--demo-search is then unused)")
    p.add_argument("--baselines-only", action="store_true",
                   help="no training: evaluate the random and the scripted policy on the seeds' missions, write baselines.json")
    p.add_argument("--no-progress", action="store_true")
    cli.brief_help(p, argv, ("stage", "algo", "preset", "steps", "seeds", "num_envs", "out", "history",
                             "demos", "baselines_only"), __doc__)
    args = p.parse_args(argv)
    cli.check(args, positive=("steps", "num_envs", "chunk_steps", "eval_missions", "eval_episodes", "buffer_size",
                              "history"),
              out_dir="out")

    def bad(msg):
        raise cli.UsageError(msg)

    if args.stage not in GOALS:
        bad(f"--stage {args.stage}: use one of {sorted(GOALS)}")
    problem = obstacle_rotation_problem(args.stage, args.obstacle_rotation)  # the config's own check
    if problem:
        bad(f"--obstacle-rotation {args.obstacle_rotation}: {problem}")
    if args.algo not in ("dqn", "qrdqn"):
        bad(f"--algo {args.algo!r}: use dqn or qrdqn")
    if args.preset not in agents.get(args.algo).PRESETS:
        bad(f"--preset {args.preset!r}: use one of {sorted(agents.get(args.algo).PRESETS)}")
    if not 0 < args.explore_fraction <= 1:
        bad(f"--explore-fraction {args.explore_fraction}: use a share in (0, 1]")
    if args.delta_scale is not None and args.history < 2:
        bad("--delta-scale needs --history K > 1")
    if args.demos != "none":
        if args.stage == 4:
            bad("--demos search: stage 4's cylinders follow their legs; the search is written for stages 1-3")
        if args.demo_episodes < 1 or args.demo_pretrain < 0 or min(args.demo_margin) < 0:
            bad("--demo-episodes must be >= 1, --demo-pretrain and --demo-margin >= 0")
        for name in ("demo_fraction", "demo_fraction_end"):
            v = getattr(args, name)
            if v is not None and not 0 <= v <= 1:
                bad(f"--{name.replace('_', '-')} {v}: use a share in [0, 1]")
        if args.demo_paths is not None and not os.path.isfile(args.demo_paths):
            bad(f"--demo-paths {args.demo_paths}: no such file (write it with python -m experiments.robotis_demos "
                f"--stage {args.stage} --out FILE)")
        cell, bins, horizon, clearance = args.demo_search
        if not (cell > 0 and bins >= 4 and horizon >= 1 and bins == int(bins) and horizon == int(horizon)
                and clearance >= 0):
            bad(f"--demo-search {' '.join(f'{v:g}' for v in args.demo_search)}: need CELL > 0, integer YAW_BINS >= 4, "
                "integer HORIZON >= 1 and CLEARANCE >= 0")
    args.agent_overrides = cli.agent_overrides(args.algo, args.preset, args.agent_set)
    if args.demos != "none":
        args.agent_overrides.setdefault("demo_margin_weight", args.demo_margin[0])
        args.agent_overrides.setdefault("demo_margin", args.demo_margin[1])
    if len(set(args.seeds)) != len(args.seeds):
        bad(f"--seeds must be distinct, got {args.seeds}")
    if args.reachability is None and args.obstacle_rotation is None:
        args.reachability = REACHABILITY.get(args.stage)
    if args.reachability is not None:
        try:
            args.reachability_map = load_reachability(args.reachability, args.stage, args.obstacle_rotation)
        except (OSError, ValueError, KeyError) as e:
            bad(f"--reachability {args.reachability}: {e}")
    else:
        args.reachability_map = None
    args.planner = None   # the safest search's paths replayed: stage 3 at the study's speed
    if args.obstacle_rotation is None and args.stage in SAFEST_PATHS and os.path.isfile(SAFEST_PATHS[args.stage]):
        args.planner = load_planner(SAFEST_PATHS[args.stage], jaxnav.make(f"robotis-stage{args.stage}"))
    return args


def load_reachability(path, stage: int, obstacle_rotation=None) -> dict:
    """A reachability.json as {(x, y) rounded to 1 mm: reachable}, with its summary; ValueError if it
    was searched for another stage or cylinder speed."""
    with open(path) as f:
        data = json.load(f)
    if int(data["stage"]) != stage:
        raise ValueError(f"searched for stage {data['stage']}, not stage {stage}")
    if stage == 3:
        want = obstacle_rotation if obstacle_rotation is not None else jaxnav.make("robotis-stage3").obstacle_rotation
        if abs(float(data["obstacle_rotation_rad_s"]) - want) > 1e-6:
            raise ValueError(f"searched at {data['obstacle_rotation_rad_s']} rad/s, this run uses {want} rad/s")
    table = {(round(g["goal"][0], 3), round(g["goal"][1], 3)): g["first_step"] >= 0 for g in data["per_goal"]}
    return {"path": path, "reachable": table, "reachable_share": float(data["reachable_share"]),
            "goals": int(data["goals"]), "cell_m": data["cell_m"], "yaw_bins": data["yaw_bins"],
            "horizon": data["horizon"]}


def baseline_outcomes(env, key, missions: int, kind: str):
    """Each evaluation mission's outcome (its index in `env.outcomes.names`, first event wins, as the
    evaluator) under a trivial policy on the same missions: `random` (uniform actions) or `scripted`
    (turn toward the goal: the action whose angular velocity is closest to heading / 0.6 s, from the
    observation's heading to the goal; it ignores the lidar)."""
    names = list(env.outcomes.names)
    w = jnp.asarray([((env.config.num_actions - 1) / 2 - a) * env.config.max_angular / ((env.config.num_actions - 1) / 2)
                     for a in range(env.config.num_actions)], jnp.float32)

    def act(obs, k):
        if kind == "random":
            return jax.random.randint(k, (obs.shape[0],), 0, env.config.num_actions)
        want = jnp.clip(obs[:, 24] / 0.6, -env.config.max_angular, env.config.max_angular)
        return jnp.argmin(jnp.abs(w[None] - want[:, None]), -1)

    @jax.jit
    def run(key):
        s0 = jax.vmap(env.reset)(jax.random.split(key, missions))

        def step(c, k):
            s, outcome = c
            ns = jax.vmap(env.step)(s, act(s.obs, k).astype(jnp.int32))
            ev = jnp.where(ns.metrics["goal"] > 0, names.index("success"),
                           jnp.where(ns.metrics["crash"] > 0, names.index("collision"), -1))
            return (ns, jnp.where((outcome < 0) & (ev >= 0), ev, outcome)), None

        (_, outcome), _ = jax.lax.scan(step, (s0, jnp.full((missions,), -1, jnp.int32)),
                                       jax.random.split(jax.random.fold_in(key, 7), env.episode_length))
        return jnp.where(outcome < 0, names.index("timeout"), outcome)

    return np.asarray(jax.device_get(run(key)))


def planner_outcomes(env, key, missions: int, planner: dict):
    """Each evaluation mission's outcome (as `baseline_outcomes`) when the safest search's path for its
    goal is replayed, open loop, from the mission's own reset (the same lidar noise draws as the
    evaluator's); a mission whose goal has no path counts as a timeout. Also the search's
    probability of each mission's path (0: none)."""
    from experiments import robotis_demos
    names = list(env.outcomes.names)
    keys = jax.random.split(key, missions)
    idx = robotis_demos._goal_index(np.asarray(env.goal_candidates, np.float64), mission_goals(env, key, missions))
    reached, crashed = robotis_demos.mission_replay(env, keys, idx, planner["paths"])
    pos = np.where(reached, names.index("success"), np.where(crashed, names.index("collision"), names.index("timeout")))
    return pos, np.asarray(planner["probability"])[idx]


def load_planner(path, env) -> dict:
    """The safest search's paths file for `env` as {paths, probability, mean_probability, path}."""
    from experiments import robotis_demos
    paths, settings = robotis_demos.load_paths(path, env)
    if settings.get("search") != "safest" or "probability" not in settings:
        raise ValueError(f"{path}: not a file of the safest search (python -m experiments.robotis_demos --safest)")
    prob = np.asarray(settings["probability"], np.float64)
    return {"paths": paths, "probability": prob, "mean_probability": float(prob.mean()),
            "goals_with_path": int(sum(p is not None for p in paths)), "path": path}


def baseline_rates(env, eval_keys, seeds, missions: int, reach=None, planner=None) -> dict:
    """The random and the scripted policy on each seed's evaluation missions (`baseline_outcomes`), and
    with `planner` (`load_planner`) the safest search's paths replayed on them (`planner_outcomes`)."""
    names = list(env.outcomes.names)
    baselines = {}
    for kind in ("random", "scripted") + (("planner",) if planner is not None else ()):
        rows = []
        for i, seed in enumerate(seeds):
            if kind == "planner":
                pos, prob = planner_outcomes(env, eval_keys[i], missions, planner)
            else:
                pos = baseline_outcomes(env, eval_keys[i], missions, kind)
            row = {"seed": seed, "success_rate": float(np.mean(pos == names.index("success")))}
            if kind == "planner":   # what the paths' probabilities predict on these missions
                row["expected_success_rate"] = float(np.mean(prob))
            if reach is not None:
                row.update(reachable_split(mission_goals(env, eval_keys[i], missions), pos, names,
                                           reach["reachable"]))
            rows.append(row)
        b = [r["success_rate"] for r in rows]
        baselines[kind] = {"success_rate": float(np.median(b)), "success_rate_range": [min(b), max(b)], "per_seed": rows}
        if kind == "planner":
            baselines[kind].update({"paths": os.path.relpath(planner["path"]),
                                    "mean_probability_all_goals": planner["mean_probability"],
                                    "goals_with_path": planner["goals_with_path"]})
        if reach is not None:
            br = [r["success_rate_reachable"] for r in rows if r["success_rate_reachable"] is not None]
            baselines[kind]["success_rate_reachable"] = float(np.median(br)) if br else None
    return baselines


def mission_goals(env, key, missions: int) -> np.ndarray:
    """(missions, 2): the goals of the evaluator's missions for `key` (the same split, the same resets)."""
    s0 = jax.vmap(env.reset)(jax.random.split(key, missions))
    return np.asarray(jax.device_get(env.target_position(s0)), np.float64)


def reachable_split(goals, positions, names, table) -> dict:
    """Success over the missions whose goal the search marks reachable, and their share of all missions.
    goals (M, 2), positions (M,) each mission's outcome as its index in `names`."""
    ok = np.asarray([table[(round(float(x), 3), round(float(y), 3))] for x, y in goals], bool)
    won = np.asarray(positions) == list(names).index("success")
    n = int(ok.sum())
    return {"reachable_missions": n, "reachable_share": n / len(ok),
            "reached_reachable": int((won & ok).sum()), "reached_unreachable": int((won & ~ok).sum()),
            "success_rate_reachable": float((won & ok).sum() / n) if n else None}


def episode_eval(env, algo, acfg, agent_states, keys, episodes: int):
    """Greedy policy over `episodes` training-style episodes (goals respawn; a collision or the
    500-step limit ends one) for every seed at once (agents and keys stacked on a seed axis,
    one compile): goals per episode and whether each ended without a collision, per seed."""
    mod = agents.get(algo)
    length = env.episode_length

    def run(agent_state, key):
        s0 = jax.vmap(env.reset)(jax.random.split(key, episodes))

        def step(c, _):
            s, alive, goals, crashed = c
            ns = jax.vmap(env.step)(s, mod.policy(acfg, agent_state, s.obs))
            goals = goals + alive * ns.metrics["goal"]
            crashed = jnp.maximum(crashed, alive * ns.metrics["crash"])
            return (ns, alive * (1.0 - ns.metrics["crash"]), goals, crashed), None

        z = jnp.zeros((episodes,))
        (_, _, goals, crashed), _ = jax.lax.scan(step, (s0, z + 1.0, z, z), None, length=length)
        return goals, crashed

    goals, crashed = jax.device_get(jax.jit(jax.vmap(run))(agent_states, keys))
    return [{"goals_per_episode": float(np.mean(g)), "collision_free": float(np.mean(c == 0)),
             "goals": g.tolist(), "collided": c.astype(int).tolist()} for g, c in zip(goals, crashed)]


def plot(rows_per_seed, seeds, out, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    for key, ylabel, name in (("ep_return", "total reward per episode", "reward_curve.png"),
                              ("q_max", "average max Q", "q_curve.png")):
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for seed, rows in zip(seeds, rows_per_seed):
            x = [r["env_steps"] for r in rows]
            ax.plot(x, [r.get(key, np.nan) for r in rows], label=f"seed {seed}", lw=1)
        ax.set_xlabel("env steps")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(out, name), dpi=80)
        plt.close(fig)


def _finite(x):
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def main(argv=None):
    args = parse_args(argv)
    t_start = time.perf_counter()
    env_name = f"robotis-stage{args.stage}"
    over = {} if args.obstacle_rotation is None else {"obstacle_rotation": args.obstacle_rotation}
    env = jaxnav.make(env_name, **over)
    if args.observe:
        env = Odometry(env, time="time" in args.observe, pose="pose" in args.observe)
    if args.history > 1:
        env = ObservationHistory(env, args.history, args.delta_scale)
    acfg = agents.make_config(args.algo, args.preset, **args.agent_overrides)
    total = args.steps * args.num_envs
    if acfg.eps_schedule == "linear":   # explore over --explore-fraction of training (default 10 %, as SB3)
        acfg = dataclasses.replace(acfg, exploration_steps=max(1, int(total * args.explore_fraction)))
    if acfg.lr_end is not None:          # anneal the lr over the whole run
        acfg = dataclasses.replace(acfg, lr_decay_steps=max(1, total))
    buffer = args.buffer_size or min(acfg.buffer_size, max(total, acfg.batch_size, acfg.learning_starts, args.num_envs))
    acfg = dataclasses.replace(acfg, buffer_size=buffer).validate()
    tcfg = trainer.TrainConfig(algo=args.algo, preset=args.preset, num_envs=args.num_envs,
                               total_steps=args.steps * args.num_envs, chunk_steps=args.chunk_steps)
    tag = "" if args.obstacle_rotation is None else f"-rot{args.obstacle_rotation:g}"
    out = args.out or os.path.join("runs", f"{env_name}{tag}-{args.algo}-{args.preset}")
    os.makedirs(out, exist_ok=True)
    eval_keys = jnp.stack([jax.random.PRNGKey(1000 + seed) for seed in args.seeds])
    if args.baselines_only:
        doc = {"env": env_name, "seeds": args.seeds, "missions_per_seed": args.eval_missions,
               "baselines": baseline_rates(env, eval_keys, args.seeds, args.eval_missions, args.reachability_map,
                                            args.planner)}
        with open(os.path.join(out, "baselines.json"), "w") as f:
            json.dump(_finite(doc), f, indent=1)
        print(f"{env_name}: " + ", ".join(f"{k} {v['success_rate']:.0%}" for k, v in doc["baselines"].items())
              + f" of {args.eval_missions} missions (median over seeds) -> {out}")
        return doc
    title = f"{env_name} {args.algo} ({args.preset}), seeds {args.seeds}"
    demos = demo_cfg = demo_info = None
    if args.demos == "search":
        from experiments import robotis_demos
        cell, bins, horizon, clearance = args.demo_search
        demos, demo_info = robotis_demos.search_demos(env, jaxnav.make(env_name, noise_sigma=0.0, **over),
                                                      args.demo_episodes, int(horizon), cell, int(bins), clearance,
                                                      progress=not args.no_progress, paths_file=args.demo_paths)
        anneal = {} if args.demo_fraction_end is None else {   # over the run: about one update per transition
            "demo_fraction_end": args.demo_fraction_end,
            "anneal_updates": max(1, total * acfg.updates_per_step // acfg.update_every)}
        demo_cfg = DemoConfig(mode="mixed", demo_fraction=args.demo_fraction,
                                                  pretrain_updates=args.demo_pretrain, **anneal).validate()
        print(f"{env_name}: {demo_info['transitions']} demonstration transitions from {demo_info['episodes']} episodes "
              f"({demo_info['distinct_goals']} goals; the search reaches {demo_info['goals_with_path']} of "
              f"{demo_info['goal_candidates']}), {demo_info['wall_s']:.0f} s", flush=True)

    status = ChunkStatus(enabled=not args.no_progress)

    def on_chunk(ci, n, rows, wall):
        goals = [r.get("success_events", 0) / max(r["episodes"], 1) for r in rows]
        status.update(f"[{env_name}] chunk {ci + 1}/{n} {wall:6.0f}s  goals/episode "
                      + " ".join(f"{g:4.1f}" for g in goals) + "  eps "
                      + " ".join(f"{r.get('eps', float('nan')):.2f}" for r in rows), last=ci + 1 == n)

    res = trainer.run_seeds(env, tcfg, acfg, args.seeds, demos=demos, demo_cfg=demo_cfg, label=env_name,
                            on_chunk=on_chunk)
    status.close()
    sched = trainer.schedule(tcfg, acfg)
    per_seed = []
    mod = agents.get(args.algo)
    # every seed's missions (key 1000 + seed) and episodes in one compiled, vmapped evaluator each
    names = list(env.outcomes.names)
    evaluator = make_evaluator(env, mod, acfg, args.eval_missions, env.episode_length, eval_keys, res.carry.agent,
                               batched=True, per_mission=True)
    counts, _, positions = jax.device_get(evaluator(res.carry.agent, eval_keys))
    counts, positions = np.asarray(counts), np.asarray(positions)
    reach = args.reachability_map
    episodes = episode_eval(env, args.algo, acfg, res.carry.agent,
                            jax.vmap(lambda k: jax.random.fold_in(k, 1))(eval_keys), args.eval_episodes)
    for i, seed in enumerate(args.seeds):
        rows = res.rows[i]
        carry = jax.tree.map(lambda x: x[i], res.carry)
        sdir = os.path.join(out, f"seed{seed}")
        os.makedirs(sdir, exist_ok=True)
        log = records.Logger(sdir, res.columns, 0, True)
        for r in rows:
            log.write(r)
        log.close()
        seed_tcfg = dataclasses.replace(tcfg, seed=seed)
        checkpoint.save(os.path.join(sdir, checkpoint.CHECKPOINT), carry, {
            "train_config": dataclasses.asdict(seed_tcfg), "agent_config": dataclasses.asdict(acfg),
            "algo": args.algo, "env": env_name, "num_chunks": sched.num_chunks, "steps_per_chunk": sched.steps_per_chunk,
            "outcomes": list(env.outcomes.names),
            "demo_config": None if demo_cfg is None else dataclasses.asdict(demo_cfg), "chunk": sched.num_chunks,
            "wall_s": res.chunks_s, "env_steps": sched.num_chunks * sched.steps_per_chunk})
        ev = {"missions": args.eval_missions, **{n: int(c) for n, c in zip(names, counts[i])}}
        ep = episodes[i]
        if i == 0:   # the first seed's missions in full, for the figure (the same missions as its counts)
            full = trainer.evaluate(env, mod, acfg, carry.agent, eval_keys[0], missions=args.eval_missions)
            ev["mean_success_time_s"] = full.get("mean_success_time_s")
            trainer.plot_trajectories(env, full, os.path.join(out, "trajectories.png"),
                                      title=f"{env_name} seed {seed}: {full['success']}/{full['missions']} reached")
        first, last = rows[: max(1, len(rows) // 10)], rows[-max(1, len(rows) // 10):]

        def goals_per_ep(rs):
            e = sum(r["episodes"] for r in rs)
            return sum(r.get("success_events", 0) for r in rs) / e if e else float("nan")

        split = {} if reach is None else reachable_split(mission_goals(env, eval_keys[i], args.eval_missions),
                                                         positions[i], names, reach["reachable"])
        per_seed.append({
            "seed": seed, "success_rate": ev["success"] / ev["missions"], "missions": ev["missions"], **split,
            "reached": ev["success"], "collision": ev["collision"], "timeout": ev["timeout"],
            "mean_success_time_s": ev.get("mean_success_time_s"), **ep,
            "train_goals_per_episode_first_10pct": goals_per_ep(first),
            "train_goals_per_episode_last_10pct": goals_per_ep(last),
            "train_ep_return_last": float(np.nanmean([r["ep_return"] for r in last])),
            "train_episodes": int(sum(r["episodes"] for r in rows))})
    plot(res.rows, args.seeds, out, title)
    baselines = baseline_rates(env, eval_keys, args.seeds, args.eval_missions, reach, args.planner)
    sr = [s["success_rate"] for s in per_seed]
    gpe = [s["goals_per_episode"] for s in per_seed]
    cf = [s["collision_free"] for s in per_seed]
    goal = GOALS[args.stage]
    summary = {
        "env": env_name, "obstacle_rotation": env.obstacle_rotation if args.stage == 3 else None,
        "history": args.history, "delta_scale": args.delta_scale, "observe": sorted(set(args.observe)),
        "explore_fraction": args.explore_fraction, "agent_overrides": args.agent_overrides,
        "algo": args.algo, "preset": args.preset, "seeds": args.seeds,
        "env_steps_per_seed": sched.num_chunks * sched.steps_per_chunk, "num_envs": args.num_envs,
        "agent_config": dataclasses.asdict(acfg),
        "demos": None if demos is None else {"kind": args.demos, **demo_info, "config": dataclasses.asdict(demo_cfg)},
        "eval": {"success_rate": float(np.median(sr)), "success_rate_range": [min(sr), max(sr)],
                 "goals_per_episode": float(np.median(gpe)), "goals_per_episode_range": [min(gpe), max(gpe)],
                 "collision_free": float(np.median(cf)), "collision_free_range": [min(cf), max(cf)],
                 "goal": goal, "goal_reached": bool(min(sr) >= goal),
                 "missions_per_seed": args.eval_missions, "episodes_per_seed": args.eval_episodes},
        "per_seed": per_seed, "baselines": baselines, "compile_s": res.compile_s, "train_s": res.chunks_s,
        "wall_s": time.perf_counter() - t_start,
    }
    line = ""
    if reach is not None:
        srr = [s["success_rate_reachable"] for s in per_seed if s["success_rate_reachable"] is not None]
        share = [s["reachable_share"] for s in per_seed]
        goal_all = [REACHABLE_GOAL * s for s in share]
        met = bool(srr and min(srr) >= REACHABLE_GOAL and all(a >= g for a, g in zip(sr, goal_all)))
        summary["eval"].update({
            "success_rate_reachable": float(np.median(srr)) if srr else None,
            "success_rate_reachable_range": [min(srr), max(srr)] if srr else None,
            "reachable_share": float(np.median(share)), "reachable_share_range": [min(share), max(share)],
            "ceiling_all_goals": reach["reachable_share"],
            "goal_reachable": REACHABLE_GOAL, "goal_of_ceiling": REACHABLE_GOAL, "goal_reachable_reached": met,
            "reachability": {k: reach[k] for k in ("goals", "cell_m", "yaw_bins", "horizon")}
            | {"path": os.path.relpath(reach["path"])}})
        if args.planner is not None:   # under the lidar noise: the safest search's paths (a lower bound on the ceiling)
            summary["eval"]["ceiling_all_goals_under_noise"] = args.planner["mean_probability"]
        line = (f"; on reachable missions {[None if s['success_rate_reachable'] is None else round(s['success_rate_reachable'], 2) for s in per_seed]}"
                f" (reachable share {[round(x, 2) for x in share]}, ceiling over all goals {reach['reachable_share']:.0%}; "
                f"goal {REACHABLE_GOAL:.0%} of reachable and of the ceiling: {'reached' if met else 'not reached'})")
        if "planner" in baselines:
            line += f"; the planner's paths replayed {baselines['planner']['success_rate']:.0%}"
    summary["wall_s"] = time.perf_counter() - t_start
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(_finite(summary), f, indent=1)
    print(f"{env_name} {args.algo}: success {np.median(sr):.0%} (seeds {[round(s, 2) for s in sr]}, goal {goal:.0%}: "
          f"{'reached' if min(sr) >= goal else 'not reached'}){line}, goals/episode {[round(g, 1) for g in gpe]}, "
          f"collision-free {[round(c, 2) for c in cf]}; {summary['wall_s']:.0f} s -> {out}")
    return summary


if __name__ == "__main__":
    cli.run(main)
