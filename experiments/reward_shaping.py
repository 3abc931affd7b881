"""The reward-shaping study: DQN and QR-DQN x negative / positive reward x no obstacle / obstacle.

    python -m experiments.reward_shaping                      # 2 x 2 x 2 configurations, 3 seeds each
    python -m experiments.reward_shaping --algos dqn --rewards positive --steps 20000

Each configuration trains its seeds side by side (one vmapped, jitted loop,
`jaxnav.trainer.run_seeds`), `--num-envs` envs per seed, with `--preset` `reward-shaping-fast`
(default: the tuned preset, exploration over 20 % of the budget, lr annealed over all of it) or
`sb3` (SB3 DQN and sb3-contrib QR-DQN defaults as the study; exploration over the first 10 % /
0.5 % of the budget as theirs). The observation is the study's (x, y); `--observe-heading` adds
cos / sin of the heading (not the study's). The agent has memory, as DQN on Atari stacks frames: it
sees the newest (x, y) and the K - 1 moves before it (x10; `--history K`, default 8), from which it
can tell its heading, which the position alone hides; `--history 1` is the study's memoryless agent.
The negative reward is learned with `--shaping stay-value` (default): training adds the potential-based
term gamma Phi(s') - Phi(s), Phi = -d^2 / (1 - gamma), which keeps every policy's rank (Ng et al. 1999);
the evaluation drives the study's env (docs/reward-shaping.md). `reward-shaping-fast` learns both rewards
with 3-step returns (`--preset sb3`: the shaped negative reward only).
Then the greedy policy drives one episode from the start (the task is deterministic: one episode per
seed says it all). `--until-solved` (off by default) applies the
corridor's stopping rule: the greedy episode is also run after every chunk, a seed's agent is kept as
it was at its first greedy arrival (training stops once every seed has arrived), and the final episode
is that snapshot's; a seed that never arrives is judged on its last agent.

Accuracy (the study does not define it; both are reported):
* `accuracy`: the mean over seeds of 1 - final distance / initial distance (1 at the target,
  0 where it started, negative farther away);
* `within_0.3m`: the share of episodes ending within 0.3 m of the target.
Goal: accuracy >= 90 % in every configuration with every seed ending within 0.3 m; the study's best
accuracy, 87.3 % without and 74.5 % with the obstacle, as the median over seeds.

Output (`--out`, default runs/reward-shaping): summary.json (`results[algo][reward][scenario]`
with `accuracy`, `within_0.3m`, per-seed final distances, wall time), results.md (the table),
curves.png (training success rate and greedy-policy distance per configuration), and per
configuration and seed metrics.csv / TensorBoard events.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import jax
import numpy as np

import jaxnav
from jaxnav import agents, cli, trainer
from jaxnav.envs.reward_shaping import StayValueShaping, accuracy
from jaxnav.envs.wrappers import ObservationHistory
from jaxnav.trainer import records

from experiments.robotis import ChunkStatus

ALGOS, REWARDS, SCENARIOS = ("dqn", "qrdqn"), ("negative", "positive"), ("no_obstacle", "obstacle")
GOAL_ACCURACY = 0.90   # every cell, with every seed ending within 0.3 m of the target
STUDY = {"no_obstacle": 0.873, "obstacle": 0.745}
PRESETS = ("reward-shaping-fast", "sb3")
DEFAULT_STEPS = {"reward-shaping-fast": 6000, "sb3": 15_000}
DEFAULT_HISTORY = 8   # the agent's memory of the study's (x, y): the newest and 7 moves (README "reward-shaping study")
DEFAULT_CHUNK = 500
# The memoryless agent (--history 1, reward-shaping-fast; docs/reward-shaping.md "The memoryless agent"): the
# position alone must stand for the heading, so the policy is a finer function of (x, y): a 256-256 net, 3-step
# returns for both rewards (fewer bootstraps through positions aliased across headings), and the agent kept at
# its first greedy arrival, checked every 250 vector steps (the study reports its best accuracy).
MEMORYLESS = dict(hidden=(256, 256), n_step=3)
MEMORYLESS_CHUNK = 250


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.reward_shaping", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", nargs="+", default=list(ALGOS))
    p.add_argument("--rewards", nargs="+", default=list(REWARDS))
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--preset", default="reward-shaping-fast", choices=PRESETS,
                   help="agent preset (sb3: the study's SB3 / sb3-contrib defaults)")
    p.add_argument("--observe-heading", action="store_true",
                   help="observe (x, y, cos yaw, sin yaw) instead of the study's position only")
    p.add_argument("--history", type=int, default=DEFAULT_HISTORY, metavar="K",
                   help="the agent sees the last K observations: the newest and the K-1 moves between them x10 "
                        f"(jaxnav.envs.wrappers.ObservationHistory; default {DEFAULT_HISTORY}; 1: the study's memoryless agent)")
    p.add_argument("--shaping", default="stay-value", choices=SHAPINGS,
                   help="the learner's treatment of the negative reward: stay-value (default) trains on it plus the "
                        "potential-based term gamma Phi(s') - Phi(s), Phi = -d^2 / (1 - gamma), which keeps every "
                        "policy's rank (Ng et al. 1999); none: the raw reward with value rescaling")
    p.add_argument("--steps", type=int, default=None,
                   help="vector env steps per seed (default 6000 for reward-shaping-fast, 15000 for sb3)")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--chunk-steps", type=int, default=None,
                   help=f"vector steps per chunk (default {DEFAULT_CHUNK}; {MEMORYLESS_CHUNK} at --history 1, where "
                        "the greedy episode is checked after every chunk)")
    p.add_argument("--until-solved", action=argparse.BooleanOptionalAction, default=None,
                   help="keep each seed's agent at its first greedy arrival (checked after every chunk) and stop "
                        "once every seed has arrived (default: on at --history 1, the study's best accuracy; "
                        "else off: judge the last agent)")
    cli.add_agent_set(p, "n_step=5 lr=5e-4", on="top of the recipe's, for every --algos")
    p.add_argument("--out", default=os.path.join("runs", "reward-shaping"))
    p.add_argument("--no-progress", action="store_true")
    cli.brief_help(p, argv, ("algos", "rewards", "scenarios", "seeds", "preset", "history", "steps", "out"), __doc__)
    args = p.parse_args(argv)
    if args.steps is None:
        args.steps = DEFAULT_STEPS[args.preset]
    memoryless = args.history == 1 and args.preset == "reward-shaping-fast"
    if args.until_solved is None:
        args.until_solved = memoryless
    if args.chunk_steps is None:
        args.chunk_steps = MEMORYLESS_CHUNK if memoryless else DEFAULT_CHUNK
    cli.check(args, positive=("steps", "num_envs", "chunk_steps", "history"), out_dir="out")

    def bad(msg):
        raise cli.UsageError(msg)

    for name, values, valid in (("algos", args.algos, ALGOS), ("rewards", args.rewards, REWARDS),
                                ("scenarios", args.scenarios, SCENARIOS)):
        wrong = [v for v in values if v not in valid]
        if wrong:
            bad(f"--{name} {wrong[0]!r}: use {' / '.join(valid)}")
    if len(set(args.seeds)) != len(args.seeds):
        bad(f"--seeds must be distinct, got {args.seeds}")
    args.agent_overrides = {algo: cli.agent_overrides(algo, args.preset, args.agent_set) for algo in args.algos}
    return args


def greedy_episode(env, algo, acfg, agent_state):
    """One greedy episode from the start: (final distance, initial distance, steps, path [T, 2])."""
    mod = agents.get(algo)

    @jax.jit
    def run(agent_state):
        s0 = env.reset(jax.random.PRNGKey(0))

        def step(c, _):
            s, alive, final, n = c
            ns = env.step(s, mod.policy(acfg, agent_state, s.obs[None])[0])
            final = jax.numpy.where(alive, ns.info["distance"], final)
            n = n + alive.astype(jax.numpy.int32)
            return (ns, alive & (ns.done == 0), final, n), env.position(ns)

        (_, _, final, n), path = jax.lax.scan(step, (s0, jax.numpy.asarray(True), s0.info["distance"],
                                                     jax.numpy.int32(0)), None, length=env.episode_length)
        return final, s0.info["distance"], n, path

    final, d0, n, path = jax.device_get(run(agent_state))
    return float(final), float(d0), int(n), np.asarray(path)[:int(n)]


def baseline_episode(env, kind: str, seed: int = 0):
    """One episode from the start under a trivial policy: `random` (uniform over the 9 wheel actions,
    key `seed`) or `scripted` (privileged: it reads the true pose, which the agent does not see; turn
    toward the target with one wheel stopped while the bearing is off by more than 0.3 rad, else both
    wheels forward). Returns (final distance, initial distance, steps)."""
    import jax.numpy as jnp
    from jaxnav.envs.nav import wrap_angle
    target = jnp.asarray(env.config.target, jnp.float32)

    @jax.jit
    def run(key):
        s0 = env.reset(jax.random.PRNGKey(0))

        def step(c, k):
            s, alive, final, n = c
            if kind == "random":
                a = jax.random.randint(k, (), 0, 9)
            else:
                pose = s.info["pose"]
                err = wrap_angle(jnp.arctan2(target[1] - pose[1], target[0] - pose[0]) - pose[2])
                a = jnp.where(err > 0.3, 3, jnp.where(err < -0.3, 1, 0))   # (0, +1) left, (+1, 0) right, (+1, +1)
            ns = env.step(s, a)
            final = jnp.where(alive, ns.info["distance"], final)
            return (ns, alive & (ns.done == 0), final, n + alive.astype(jnp.int32)), None

        (_, _, final, n), _ = jax.lax.scan(step, (s0, jnp.asarray(True), s0.info["distance"], jnp.int32(0)),
                                           jax.random.split(key, env.episode_length))
        return final, s0.info["distance"], n

    final, d0, n = jax.device_get(run(jax.random.PRNGKey(seed)))
    return float(final), float(d0), int(n)


def baselines(scenarios, seeds) -> dict:
    """The random and the scripted policy on each scenario's test (the greedy episode's start)."""
    out = {}
    for scen in scenarios:
        env = jaxnav.make("reward-shaping", obstacle=scen == "obstacle")
        for kind, ks in (("random", seeds), ("scripted", [0])):
            eps = [baseline_episode(env, kind, k) for k in ks]
            acc = accuracy([e[0] for e in eps], [e[1] for e in eps])
            out.setdefault(kind, {})[scen] = {
                "accuracy": acc["accuracy"], "within_0.3m": acc["within_radius"],
                "accuracy_median": float(np.median(acc["per_episode"])),
                "accuracy_range": [min(acc["per_episode"]), max(acc["per_episode"])],
                "final_distance": [e[0] for e in eps], "steps": [e[2] for e in eps], "seeds": list(ks)}
    return out


# A step moves the robot at most 0.07 m: x10 makes a move an input of order one, like the position.
MOVE_SCALE = 10.0


SHAPINGS = ("stay-value", "none")
SHAPED_N_STEP = 3
# reward-shaping-fast learns both rewards with 3-step returns (with 1-step ones the positive reward left 6 of its
# 12 runs, DQN and QR-DQN x box or not x seeds 0-2, 0.88-1.96 m short of the target; with 3-step ones all arrive)
FAST_N_STEP = 3


def make_env(reward, scenario, observe_heading=False, history=1, shaping_gamma=None):
    """The study's task; with history K > 1 the agent sees the newest observation and the K - 1 moves
    before it (the env still observes the position only, unless observe_heading). `shaping_gamma`:
    the learner's potential-based shaping of the negative reward (`StayValueShaping`, that discount);
    training only: the evaluation drives the env without it."""
    env = jaxnav.make("reward-shaping", reward=reward, obstacle=scenario == "obstacle", observe_heading=observe_heading)
    if shaping_gamma is not None:
        env = StayValueShaping(env, shaping_gamma)
    if history > 1:
        env = ObservationHistory(env, history, delta_scale=MOVE_SCALE)
    return env


def agent_config(algo, budget, preset="reward-shaping-fast", shaped=False, history=DEFAULT_HISTORY):
    cfg = agents.make_config(algo, preset)
    if shaped:   # 3-step returns carry the shaped progress to the arrival faster (docs/reward-shaping.md)
        cfg = dataclasses.replace(cfg, n_step=SHAPED_N_STEP)
    if preset == "reward-shaping-fast":   # 3-step returns for both rewards (FAST_N_STEP)
        cfg = dataclasses.replace(cfg, n_step=FAST_N_STEP)
    if preset == "reward-shaping-fast" and history == 1:   # the memoryless agent's recipe (MEMORYLESS)
        cfg = dataclasses.replace(cfg, **MEMORYLESS)
    if preset == "reward-shaping-fast":   # explore over 20 %, anneal lr over the whole run
        return dataclasses.replace(cfg, exploration_steps=max(1, int(budget * 0.2)), lr_decay_steps=max(1, budget))
    frac = 0.1 if algo == "dqn" else 0.005   # SB3 DQN / sb3-contrib QR-DQN exploration_fraction
    return dataclasses.replace(cfg, exploration_steps=max(1, int(budget * frac)))


def plot(curves, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, len(SCENARIOS), figsize=(10, 3.6), sharey=True)
    for j, scen in enumerate(SCENARIOS):
        for (algo, reward, sc), (x, y) in curves.items():
            if sc == scen:
                ax[j].plot(x, y, label=f"{algo} {reward}", lw=1.2)
        ax[j].set_title(scen.replace("_", " "), fontsize=9)
        ax[j].set_xlabel("env steps per seed")
        ax[j].set_ylim(-0.05, 1.05)
    ax[0].set_ylabel("training episodes reaching the target\n(median over seeds)")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "curves.png"), dpi=80)
    plt.close(fig)


def table(results) -> str:
    lines = ["| algo | reward | scenario | accuracy (mean 1 - d/d0) | median [min, max] over seeds | within 0.3 m "
             "| final distance per seed (m) | goal: >= 90 %, every seed within 0.3 m | the study's best (median) |",
             "|---|---|---|---:|---|---:|---|---|---|"]
    for algo, by_r in results.items():
        for reward, by_s in by_r.items():
            for scen, r in by_s.items():
                met = "reached" if r["goal_reached"] else "not reached"
                study = "reached" if r["study_reached"] else "not reached"
                lo, hi = r["accuracy_range"]
                lines.append(f"| {algo} | {reward} | {scen} | {r['accuracy']:.1%} | "
                             f"{r['accuracy_median']:.1%} [{lo:.1%}, {hi:.1%}] | {r['within_0.3m']:.0%} | "
                             f"{', '.join(f'{d:.2f}' for d in r['final_distance'])} | {met} | "
                             f"{r['study_accuracy']:.1%}: {study} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    args = parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    results, curves = {}, {}
    for algo in args.algos:
        for reward in args.rewards:
            for scen in args.scenarios:
                label = f"{algo}/{reward}/{scen}"
                shaped = reward == "negative" and args.shaping == "stay-value"
                budget = args.steps * args.num_envs
                acfg = agent_config(algo, budget, args.preset, shaped, args.history)
                if args.agent_overrides[algo]:
                    acfg = dataclasses.replace(acfg, **args.agent_overrides[algo]).validate()
                env = make_env(reward, scen, args.observe_heading, args.history)   # the study's, for evaluation
                train_env = make_env(reward, scen, args.observe_heading, args.history, acfg.gamma) if shaped else env
                stop = dict(eval_every=1, eval_missions=1, until_solved=True) if args.until_solved else {}
                tcfg = trainer.TrainConfig(algo=algo, preset=args.preset, num_envs=args.num_envs, total_steps=budget,
                                           chunk_steps=args.chunk_steps, **stop)

                status = ChunkStatus(enabled=not args.no_progress)

                def on_chunk(ci, n, rows, wall, label=label, status=status):
                    status.update(f"[{label}] chunk {ci + 1}/{n} {wall:5.0f}s success "
                                  + " ".join(f"{r['success_rate']:.2f}" for r in rows), last=ci + 1 == n)

                t1 = time.perf_counter()
                res = trainer.run_seeds(train_env, tcfg, acfg, args.seeds, label=label, on_chunk=on_chunk, eval_env=env)
                finals, d0s = [], []
                kept = res.solved_agents or [None] * len(args.seeds)
                for i, seed in enumerate(args.seeds):
                    ag = kept[i] if kept[i] is not None else jax.tree.map(lambda x: x[i], res.carry.agent)
                    f, d0, _, _ = greedy_episode(env, algo, acfg, ag)
                    finals.append(f)
                    d0s.append(d0)
                    sdir = os.path.join(args.out, algo, reward, scen, f"seed{seed}")
                    os.makedirs(sdir, exist_ok=True)
                    log = records.Logger(sdir, res.columns, 0, False)
                    for r in res.rows[i]:
                        log.write(r)
                    log.close()
                acc = accuracy(finals, d0s)
                per_seed = acc["per_episode"]  # one greedy episode per seed
                results.setdefault(algo, {}).setdefault(reward, {})[scen] = {
                    "accuracy": acc["accuracy"], "within_0.3m": acc["within_radius"],
                    "accuracy_per_seed": per_seed, "accuracy_median": float(np.median(per_seed)),
                    "accuracy_range": [float(np.min(per_seed)), float(np.max(per_seed))],
                    "final_distance": finals, "initial_distance": d0s[0], "goal": GOAL_ACCURACY,
                    "goal_reached": bool(acc["accuracy"] >= GOAL_ACCURACY and acc["within_radius"] == 1.0),
                    "study_accuracy": STUDY[scen], "study_reached": bool(np.median(per_seed) >= STUDY[scen]),
                    "hidden": list(acfg.hidden), "n_step": acfg.n_step, "agent_overrides": args.agent_overrides[algo],
                    "env_steps_per_seed": res.rows[0][-1]["env_steps"], "compile_s": res.compile_s,
                    "judged_agent": "first greedy arrival (else last)" if args.until_solved else "last",
                    "first_arrival_env_steps": [None if t is None else t["env_steps"] for t in res.time_to_solve]
                    if res.time_to_solve is not None else None,
                    "train_s": res.chunks_s, "wall_s": time.perf_counter() - t1}
                x = [r["env_steps"] for r in res.rows[0]]
                y = np.nanmedian([[r["success_rate"] for r in rows] for rows in res.rows], axis=0)
                curves[(algo, reward, scen)] = (x, y)
                status.close()
                print(f"{label}: accuracy {acc['accuracy']:.1%}, within 0.3 m {acc['within_radius']:.0%}, "
                      f"final distances {[round(f, 2) for f in finals]} ({time.perf_counter() - t1:.0f} s)")
    plot(curves, args.out)
    md = table(results)
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(md)
    summary = {"results": results, "seeds": args.seeds, "num_envs": args.num_envs, "steps_per_seed": args.steps,
               "preset": args.preset, "observation": "x, y, cos yaw, sin yaw" if args.observe_heading else "x, y",
               "history": args.history, "shaping": args.shaping, "history_move_scale": MOVE_SCALE if args.history > 1 else None,
               "until_solved": args.until_solved, "chunk_steps": args.chunk_steps,
               "baselines": baselines(args.scenarios, args.seeds),
               "wall_s": time.perf_counter() - t0, "load_average": os.getloadavg()}
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    print(md)
    print(f"{summary['wall_s']:.0f} s -> {args.out}")
    return summary


if __name__ == "__main__":
    cli.run(main)
