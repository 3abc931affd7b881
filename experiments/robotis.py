"""Train DQN (or QR-DQN) on a ROBOTIS TurtleBot3 stage over several seeds at once, evaluate, plot.

    python -m experiments.robotis --stage 1            # DQN, `robotis-fast` preset, 3 seeds vmapped
    python -m experiments.robotis --stage 4 --preset robotis-sb3like   # optimised as SB3
    python -m experiments.robotis --stage 1 --preset robotis   # the ROBOTIS recipe itself
    python -m experiments.robotis --stage 2 --steps 100000 --algo qrdqn

Default preset `robotis-fast` on every stage: the ROBOTIS recipe without its online-net bootstrap
and with epsilon decaying linearly over the first 10 % of the run (see `jaxnav.agents.dqn`; on
stage 4 it beat `robotis-sb3like` through this CLI, 47/48/45 vs 47/40/48 of 50 missions). Presets
with a linear epsilon explore over the first 10 % of `--steps`; presets with `lr_end` anneal the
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
from jaxnav.trainer import checkpoint, records
from jaxnav.trainer.evaluate import make_evaluator

GOALS = {1: 0.95, 2: 0.95, 3: 0.90, 4: 0.90}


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
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    cli.check(args, positive=("steps", "num_envs", "chunk_steps", "eval_missions", "eval_episodes", "buffer_size"),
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
    if len(set(args.seeds)) != len(args.seeds):
        bad(f"--seeds must be distinct, got {args.seeds}")
    return args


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
    acfg = agents.make_config(args.algo, args.preset)
    total = args.steps * args.num_envs
    if acfg.eps_schedule == "linear":   # as SB3: explore over the first 10 % of training
        acfg = dataclasses.replace(acfg, exploration_steps=max(1, total // 10))
    if acfg.lr_end is not None:          # anneal the lr over the whole run
        acfg = dataclasses.replace(acfg, lr_decay_steps=max(1, total))
    buffer = args.buffer_size or min(acfg.buffer_size, max(total, acfg.batch_size, acfg.learning_starts, args.num_envs))
    acfg = dataclasses.replace(acfg, buffer_size=buffer).validate()
    tcfg = trainer.TrainConfig(algo=args.algo, preset=args.preset, num_envs=args.num_envs,
                               total_steps=args.steps * args.num_envs, chunk_steps=args.chunk_steps)
    tag = "" if args.obstacle_rotation is None else f"-rot{args.obstacle_rotation:g}"
    out = args.out or os.path.join("runs", f"{env_name}{tag}-{args.algo}-{args.preset}")
    os.makedirs(out, exist_ok=True)
    title = f"{env_name} {args.algo} ({args.preset}), seeds {args.seeds}"

    def on_chunk(ci, n, rows, wall):
        if args.no_progress:
            return
        goals = [r.get("success_events", 0) / max(r["episodes"], 1) for r in rows]
        sys.stdout.write(f"\r[{env_name}] chunk {ci + 1}/{n} {wall:6.0f}s  goals/episode "
                         + " ".join(f"{g:4.1f}" for g in goals) + "  eps "
                         + " ".join(f"{r.get('eps', float('nan')):.2f}" for r in rows) + "   ")
        sys.stdout.flush()

    res = trainer.run_seeds(env, tcfg, acfg, args.seeds, label=env_name, on_chunk=on_chunk)
    if not args.no_progress:
        sys.stdout.write("\n")
    sched = trainer.schedule(tcfg, acfg)
    per_seed = []
    mod = agents.get(args.algo)
    # every seed's missions (key 1000 + seed) and episodes in one compiled, vmapped evaluator each
    eval_keys = jnp.stack([jax.random.PRNGKey(1000 + seed) for seed in args.seeds])
    names = list(env.outcomes.names)
    evaluator = make_evaluator(env, mod, acfg, args.eval_missions, env.episode_length, eval_keys, res.carry.agent,
                               batched=True)
    counts = np.asarray(jax.device_get(evaluator(res.carry.agent, eval_keys)[0]))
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
            "outcomes": list(env.outcomes.names), "demo_config": None, "chunk": sched.num_chunks,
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

        per_seed.append({
            "seed": seed, "success_rate": ev["success"] / ev["missions"], "missions": ev["missions"],
            "reached": ev["success"], "collision": ev["collision"], "timeout": ev["timeout"],
            "mean_success_time_s": ev.get("mean_success_time_s"), **ep,
            "train_goals_per_episode_first_10pct": goals_per_ep(first),
            "train_goals_per_episode_last_10pct": goals_per_ep(last),
            "train_ep_return_last": float(np.nanmean([r["ep_return"] for r in last])),
            "train_episodes": int(sum(r["episodes"] for r in rows))})
    plot(res.rows, args.seeds, out, title)
    sr = [s["success_rate"] for s in per_seed]
    gpe = [s["goals_per_episode"] for s in per_seed]
    cf = [s["collision_free"] for s in per_seed]
    goal = GOALS[args.stage]
    summary = {
        "env": env_name, "obstacle_rotation": env.obstacle_rotation if args.stage == 3 else None,
        "algo": args.algo, "preset": args.preset, "seeds": args.seeds,
        "env_steps_per_seed": sched.num_chunks * sched.steps_per_chunk, "num_envs": args.num_envs,
        "agent_config": dataclasses.asdict(acfg),
        "eval": {"success_rate": float(np.median(sr)), "success_rate_range": [min(sr), max(sr)],
                 "goals_per_episode": float(np.median(gpe)), "goals_per_episode_range": [min(gpe), max(gpe)],
                 "collision_free": float(np.median(cf)), "collision_free_range": [min(cf), max(cf)],
                 "goal": goal, "goal_reached": bool(min(sr) >= goal),
                 "missions_per_seed": args.eval_missions, "episodes_per_seed": args.eval_episodes},
        "per_seed": per_seed, "compile_s": res.compile_s, "train_s": res.chunks_s,
        "wall_s": time.perf_counter() - t_start,
    }
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(_finite(summary), f, indent=1)
    print(f"{env_name} {args.algo}: success {np.median(sr):.0%} (seeds {[round(s, 2) for s in sr]}, goal {goal:.0%}: "
          f"{'reached' if min(sr) >= goal else 'not reached'}), goals/episode {[round(g, 1) for g in gpe]}, "
          f"collision-free {[round(c, 2) for c in cf]}; {summary['wall_s']:.0f} s -> {out}")
    return summary


if __name__ == "__main__":
    cli.run(main)
