"""Discrete-action peers: jaxnav DQN / QR-DQN against stable-baselines3 DQN and sb3-contrib QR-DQN
on the same tasks, the same wall-clock budget and the same evaluation; plus env and training
throughput of the new envs.

    python -m benchmarks.discrete                 # 60 s of training per row
    python -m benchmarks.discrete --budget 20 --tasks reward-shaping

Tasks: ``reward-shaping`` (positive reward, no obstacle; evaluation: the greedy episode's
accuracy 1 - final / initial distance and whether it ends within 0.3 m) and
``robotis-stage1`` (evaluation: 20 missions from the start pose, one respawn-rule goal each;
success = reached within 500 steps without collision). Each learner trains until the
budget of wall-clock seconds is spent (jaxnav: whole jitted chunks, compile time counted
apart; SB3: `learn` stopped by a callback, its single Gymnasium env from `jaxnav.gym.make`, the
real jaxnav env behind it). Settings: SB3 / sb3-contrib defaults for both kinds on
reward-shaping (jaxnav's `sb3` presets with 16 envs), the ROBOTIS preset (jaxnav `robotis`, 1
env) against SB3 with the ROBOTIS net, gamma, batch and lr on robotis-stage1.

Writes benchmarks/results/discrete-cpu-2core.{json,md}.

    python -m benchmarks.discrete --sample-efficiency       # env steps to 20/20 on robotis-stage1, 1 env

`--sample-efficiency` counts env steps instead of seconds: each learner trains on robotis-stage1 at
one env with the same exploration (epsilon 1 -> 0.05 over the first `--exploration-steps`), the
greedy policy runs the same 20 missions every `--eval-every` env steps, and the row is the first
count at which all 20 are reached (or "not reached" by `--max-steps`). Learners: SB3's DQN with the
ROBOTIS net / batch / lr and a target copied every 500 steps, and jaxnav's DQN with the presets of
`--presets` (default robotis-sb3like, SB3's optimisation on the ROBOTIS net, and robotis-fast, the
experiments' default). Seeds `--seeds`. Writes benchmarks/results/discrete-sample-efficiency.{json,md}.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxnav
from benchmarks import common
from jaxnav import agents, trainer
from jaxnav.trainer.loop import init, make_chunk, make_loop

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
TASKS = ("reward-shaping", "robotis-stage1")


def make_env(task):
    return jaxnav.make(task, reward="positive") if task == "reward-shaping" else jaxnav.make(task)


def jaxnav_config(task, algo):
    if task == "reward-shaping":
        cfg = agents.make_config(algo, "sb3")
        return cfg, 16, "sb3"
    return agents.make_config(algo, "robotis"), 1, "robotis"


def evaluate_policy(task, env, act_fn, missions=20):
    """act_fn(obs [N, d]) -> actions [N]: the task's evaluation (see the module docstring)."""
    if task == "reward-shaping":
        s = env.reset(jax.random.PRNGKey(0))
        d0 = float(s.info["distance"])
        step = jax.jit(env.step)
        for _ in range(env.episode_length):
            s = step(s, jnp.asarray(act_fn(np.asarray(s.obs)[None])[0], jnp.int32))
            if float(s.done):
                break
        f = float(s.info["distance"])
        return {"accuracy": 1 - f / d0, "within_0.3m": float(f < 0.3), "final_distance": f}
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    s = reset(jax.random.split(jax.random.PRNGKey(123), missions))
    alive = np.ones(missions, bool)
    outcome = np.array(["timeout"] * missions, object)
    for _ in range(env.episode_length):
        s = step(s, jnp.asarray(act_fn(np.asarray(s.obs)), jnp.int32))
        goal, crash = np.asarray(s.metrics["goal"]) > 0, np.asarray(s.metrics["crash"]) > 0
        outcome[alive & goal] = "success"
        outcome[alive & ~goal & crash] = "collision"
        alive &= ~(goal | crash)
        if not alive.any():
            break
    return {"success_rate": float(np.mean(outcome == "success")), "collisions": int(np.sum(outcome == "collision"))}


def run_jaxnav(task, algo, budget, seed=0):
    env = make_env(task)
    acfg, n, preset = jaxnav_config(task, algo)
    tcfg = trainer.TrainConfig(algo=algo, preset=preset, num_envs=n, total_steps=10 ** 9, chunk_steps=500 if n == 1 else 250,
                               seed=seed)
    loop = make_loop(env, tcfg, acfg)
    carry = init(loop, seed)
    t0 = time.perf_counter()
    fn = jax.jit(make_chunk(loop)).lower(carry).compile()
    compile_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    while time.perf_counter() - t1 < budget:
        carry, _ = fn(carry)
        jax.block_until_ready(carry.vsteps)
    train_s = time.perf_counter() - t1
    steps = int(carry.vsteps) * n
    mod = agents.get(algo)
    pol = jax.jit(lambda o: mod.policy(acfg, carry.agent, o))
    ev = evaluate_policy(task, env, lambda o: np.asarray(pol(jnp.asarray(o))))
    return {"kind": "jaxnav", "task": task, "algo": algo, "preset": preset, "num_envs": n, "env_steps": steps,
            "train_s": train_s, "compile_s": compile_s, "steps_per_s": steps / train_s,
            "updates": int(carry.updates), **ev}


def run_sb3(task, algo, budget, seed=0):
    import torch
    import jaxnav.gym
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from sb3_contrib import QRDQN
    torch.set_num_threads(1)
    env_kw = {"reward": "positive"} if task == "reward-shaping" else {}
    genv = jaxnav.gym.make(task, **env_kw)
    genv.reset(seed=seed)
    genv.step(genv.action_space.sample())   # compile the adapter's jitted step outside the budget
    genv.reset(seed=seed)
    cls = DQN if algo == "dqn" else QRDQN
    kw = {}
    if task == "robotis-stage1":   # the ROBOTIS agent's settings where SB3 has them
        kw = dict(learning_rate=2.5e-4, batch_size=64, gamma=0.99, learning_starts=64, train_freq=1,
                  target_update_interval=500, exploration_fraction=0.1, exploration_final_eps=0.05,
                  policy_kwargs=dict(net_arch=[64, 64]))
    model = cls("MlpPolicy", genv, seed=seed, verbose=0, device="cpu", **kw)

    class Stop(BaseCallback):
        def _on_step(self):
            return time.perf_counter() - self.t0 < budget

    cb = Stop()
    cb.t0 = time.perf_counter()
    # exploration schedules are fractions of total_timesteps: give the number the budget affords at ~SB3's speed
    model.learn(total_timesteps=int(budget * (600 if task == "reward-shaping" else 300)), callback=cb)
    train_s = time.perf_counter() - cb.t0
    env = make_env(task)
    ev = evaluate_policy(task, env, lambda o: model.predict(o, deterministic=True)[0])
    return {"kind": "sb3", "task": task, "algo": algo, "preset": "sb3 defaults" if not kw else "robotis-like",
            "num_envs": 1, "env_steps": int(model.num_timesteps), "train_s": train_s, "compile_s": 0.0,
            "steps_per_s": model.num_timesteps / train_s, **ev}


def env_throughput(task, n, seconds=3.0):
    env = make_env(task)
    benv = jaxnav.envs.wrap_for_training(env, num_envs=n)
    s = benv.reset(jax.random.PRNGKey(0))
    a = jnp.zeros((n,), jnp.int32)

    @jax.jit
    def many(s):
        return jax.lax.fori_loop(0, 100, lambda i, s: benv.step(s, (a + i) % env.action_space.n), s)

    s = many(s)
    jax.block_until_ready(s.obs)
    t, k = time.perf_counter(), 0
    while time.perf_counter() - t < seconds:
        s = many(s)
        jax.block_until_ready(s.obs)
        k += 1
    return {"kind": "env", "task": task, "num_envs": n, "steps_per_s": k * 100 * n / (time.perf_counter() - t)}


def markdown(doc):
    lines = [f"Discrete peers (`python -m benchmarks.discrete`, budget {doc['budget_s']} s of training per row, "
             f"load average {doc['load_before']} before / {doc['load_after']} after, {doc['machine']})", "",
             "| task | learner | preset | envs | env steps in budget | steps/s | compile s | evaluation |",
             "|---|---|---|---:|---:|---:|---:|---|"]
    for r in doc["results"]:
        if r["kind"] == "env":
            continue
        ev = (f"accuracy {r['accuracy']:.1%}, final distance {r['final_distance']:.2f} m"
              if r["task"] == "reward-shaping" else f"success {r['success_rate']:.0%} of 20 missions "
                                                    f"({r['collisions']} collisions)")
        who = ("jaxnav " if r["kind"] == "jaxnav" else ("SB3 " if r["algo"] == "dqn" else "sb3-contrib ")) + \
            r["algo"].upper().replace("QRDQN", "QR-DQN")
        lines.append(f"| {r['task']} | {who} | {r['preset']} | {r['num_envs']} | {r['env_steps']:,} | "
                     f"{r['steps_per_s']:,.0f} | {r['compile_s']:.0f} | {ev} |")
    lines += ["", "| env | envs | env steps/s (jitted, auto-reset) |", "|---|---:|---:|"]
    for r in doc["results"]:
        if r["kind"] == "env":
            lines.append(f"| {r['task']} | {r['num_envs']} | {r['steps_per_s']:,.0f} |")
    return "\n".join(lines) + "\n"


MISSIONS_KEY = 123   # evaluate_policy's missions: the same for every learner


def jaxnav_to_solve(preset, seeds, exploration_steps, eval_every, max_steps):
    """Per seed (trained side by side, one compile): env steps until the greedy policy reaches all 20
    missions (None if not by max_steps)."""
    env = make_env("robotis-stage1")
    acfg = agents.make_config("dqn", preset, exploration_steps=exploration_steps,
                              buffer_size=max(max_steps, 64)).validate()
    tcfg = trainer.TrainConfig(algo="dqn", preset=preset, num_envs=1, total_steps=max_steps, chunk_steps=eval_every,
                               eval_every=1, eval_missions=20, eval_seed=MISSIONS_KEY, until_solved=True)
    res = trainer.run_seeds(env, tcfg, acfg, list(seeds))
    found = res.time_to_solve or [None] * len(seeds)
    return [None if t is None else int(t["env_steps"]) for t in found]


def sb3_to_solve(seed, exploration_steps, eval_every, max_steps):
    import torch
    import jaxnav.gym
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    torch.set_num_threads(1)
    genv = jaxnav.gym.make("robotis-stage1")
    env = make_env("robotis-stage1")
    model = DQN("MlpPolicy", genv, seed=seed, verbose=0, device="cpu", learning_rate=2.5e-4, batch_size=64,
                gamma=0.99, learning_starts=64, train_freq=1, target_update_interval=500,
                exploration_fraction=exploration_steps / max_steps, exploration_final_eps=0.05,
                policy_kwargs=dict(net_arch=[64, 64]))
    found = {}

    class Check(BaseCallback):
        def _on_step(self):
            if self.num_timesteps % eval_every == 0:
                ev = evaluate_policy("robotis-stage1", env, lambda o: model.predict(o, deterministic=True)[0])
                if ev["success_rate"] >= 1.0:
                    found["steps"] = int(self.num_timesteps)
                    return False
            return True

    model.learn(total_timesteps=max_steps, callback=Check())
    return found.get("steps")


def sample_efficiency(args, out):
    rows = []
    learners = [("sb3", None)] * (not args.no_sb3) + [("jaxnav", p) for p in args.presets]
    for kind, preset in learners:
        t0 = time.perf_counter()
        if kind == "sb3":
            steps = [sb3_to_solve(seed, args.exploration_steps, args.eval_every, args.max_steps) for seed in args.seeds]
        else:
            steps = jaxnav_to_solve(preset, args.seeds, args.exploration_steps, args.eval_every, args.max_steps)
        print(f"{kind} {preset or 'robotis-like'} seeds {args.seeds}: "
              f"{['not reached' if n is None else n for n in steps]} env steps ({time.perf_counter() - t0:.0f} s)", flush=True)
        done = [s for s in steps if s is not None]
        med = float(np.median([s if s is not None else np.inf for s in steps]))   # a miss counts as never
        rows.append({"learner": "SB3 DQN" if kind == "sb3" else "jaxnav DQN", "preset": preset or "robotis-like",
                     "env_steps_to_20_of_20": steps, "median": med if np.isfinite(med) else None,
                     "solved_seeds": len(done)})
    doc = {"task": "robotis-stage1", "num_envs": 1, "missions": 20, "missions_key": MISSIONS_KEY,
           "eval_every": args.eval_every, "max_steps": args.max_steps, "exploration_steps": args.exploration_steps,
           "seeds": args.seeds, "results": rows}
    md = ["| learner | preset | env steps to 20/20 (per seed) | median |", "|---|---|---|---:|"]
    for r in rows:
        per = ", ".join("not reached" if s is None else f"{s:,}" for s in r["env_steps_to_20_of_20"])
        med = "not reached" if r["median"] is None else f"{r['median']:,.0f}"
        md.append(f"| {r['learner']} | {r['preset']} | {per} | {med} |")
    doc["median_note"] = "a seed that never reaches 20/20 counts as infinitely many steps"
    (out / f"{args.name}.json").write_text(json.dumps(doc, indent=1))
    (out / f"{args.name}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


def main(argv=None):
    ap = common.ArgumentParser(prog="python -m benchmarks.discrete", description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=float, default=60.0, help="wall-clock seconds of training per row")
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    ap.add_argument("--algos", nargs="+", default=["dqn", "qrdqn"], choices=["dqn", "qrdqn"])
    ap.add_argument("--no-sb3", action="store_true")
    ap.add_argument("--sample-efficiency", action="store_true",
                    help="env steps to 20/20 missions on robotis-stage1 at one env (see above) instead of throughput")
    ap.add_argument("--presets", nargs="*", default=["robotis-sb3like", "robotis-fast"],
                    help="jaxnav DQN presets for --sample-efficiency (none: SB3 only)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--eval-every", type=int, default=50)
    ap.add_argument("--max-steps", type=int, default=3000)
    ap.add_argument("--exploration-steps", type=int, default=1350)
    ap.add_argument("--name", default=None, help="output name (default discrete-cpu-2core / discrete-sample-efficiency)")
    ap.add_argument("--out", default=None, help="output directory (default benchmarks/results)")
    from jaxnav import cli
    cli.brief_help(ap, argv, ("budget", "tasks", "algos", "no_sb3", "sample_efficiency", "seeds", "out"), __doc__)
    args = ap.parse_args(argv)
    common.check_positive(args, "budget", "eval_every", "max_steps", "exploration_steps")
    args.name = args.name or ("discrete-sample-efficiency" if args.sample_efficiency else "discrete-cpu-2core")
    common.check_name(args.name)
    out = common.out_dir(args.out)
    if args.sample_efficiency:
        return sample_efficiency(args, out)
    doc = {"budget_s": args.budget, "machine": f"{platform.machine()}, {os.cpu_count()} cores",
           "load_before": round(os.getloadavg()[0], 1), "results": []}
    for task in args.tasks:
        for n in (1, 1024):
            r = env_throughput(task, n)
            print(r, flush=True)
            doc["results"].append(r)
        for algo in args.algos:
            for kind in (["jaxnav"] + ([] if args.no_sb3 else ["sb3"])):
                r = (run_jaxnav if kind == "jaxnav" else run_sb3)(task, algo, args.budget)
                print({k: v for k, v in r.items()}, flush=True)
                doc["results"].append(r)
    doc["load_after"] = round(os.getloadavg()[0], 1)
    (out / f"{args.name}.json").write_text(json.dumps(doc, indent=1))
    (out / f"{args.name}.md").write_text(markdown(doc))
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    common.run(main)
