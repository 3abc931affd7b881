"""The peer on the same task: stable-baselines3 TD3 on the corridor for jaxnav's wall-clock time to solve.

    python -m benchmarks.solve                              # SB3 for jaxnav's measured median time to solve
    python -m benchmarks.solve --budget-s 600 --seed 0      # an explicit budget
    python -m benchmarks.solve --jaxnav runs/corridor-ddpg-parallel_nstep-s0/summary.json

SB3 TD3 trains on the real jaxnav corridor through the Gymnasium adapter (`jaxnav.gym.make_sb3_vec`,
one jitted batched step; 1000-step training episodes like jaxnav's default) until its wall-clock
budget is spent (checked every vector step by a callback), with SB3's TD3 defaults except the ones
named in the table (nets, batch, learning rate). It is then evaluated with its deterministic policy
on the same 20 missions as jaxnav's in-training evaluation of that seed: sub-env i of
`jaxnav.gym.make_vec("corridor", 20)` reset with seed 10_000 + seed draws `env.reset(split(PRNGKey(
10_000 + seed), 20)[i])`, the missions `jaxnav.trainer.evaluate` and the in-training evaluator draw;
each mission counts its first episode's outcome (success / collision / timeout after 1000 steps).

The jaxnav row comes from a `python -m experiments.corridor` summary.json (--jaxnav, default the
committed benchmarks/results/solve-corridor.json's jaxnav entry, written by a previous run of this
module) or, with --run-jaxnav, from a fresh default run. Writes benchmarks/results/solve-<tag>.json
and .md (the side-by-side table: missions reached, collisions, env steps, wall time, load average).
"""
from __future__ import annotations

import argparse
import json
import os
import time

from benchmarks import common

EPISODE_LENGTH = 1000
MISSIONS = 20


def jaxnav_row(summary: dict) -> dict:
    tts = summary.get("time_to_solve")
    ev = summary["eval"]
    who = (f"jaxnav {summary.get('algo', 'td3').upper()} ({summary.get('preset', '?')}, {summary.get('num_envs', '?')} robots"
           + (", + human data)" if summary.get("demos") else ")"))
    return {"who": who, "seed": summary["seed"],
            "success": ev["success"], "collision": ev["collision"], "timeout": ev.get("timeout"),
            "missions": ev["missions"], "env_steps": summary["env_steps"],
            "time_to_solve": tts, "wall_s": summary["wall_s"]["train_and_compile"],
            "load_average": summary.get("load_average")}


def evaluate_sb3(model, seed: int) -> dict:
    """The deterministic SB3 policy on the 20 fixed missions of `seed` (see the module docstring)."""
    import numpy as np

    import jaxnav.gym
    venv = jaxnav.gym.make_vec("corridor", num_envs=MISSIONS, episode_length=EPISODE_LENGTH)
    obs, _ = venv.reset(seed=10_000 + seed)
    outcome = [None] * MISSIONS
    for _ in range(EPISODE_LENGTH + 1):
        action, _ = model.predict(np.asarray(obs), deterministic=True)
        obs, _, term, trunc, infos = venv.step(action)
        ended = np.logical_or(term, trunc)
        for i in np.nonzero(ended)[0]:
            if outcome[i] is None:
                outcome[i] = str(infos["outcome"][i])
        if all(o is not None for o in outcome):
            break
    venv.close()
    outcome = [o or "timeout" for o in outcome]
    return {n: sum(o == n for o in outcome) for n in ("success", "collision", "timeout")} | {
        "missions": MISSIONS, "outcomes": outcome}


def run_sb3(budget_s: float, seed: int, num_envs: int, hidden: int, threads: int) -> dict:
    import numpy as np
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    import jaxnav.gym

    torch.set_num_threads(threads)
    venv = jaxnav.gym.make_sb3_vec("corridor", num_envs=num_envs, episode_length=EPISODE_LENGTH)
    t0 = time.perf_counter()

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            return time.perf_counter() - t0 < budget_s

    hp = dict(learning_rate=1e-3, batch_size=256, gamma=0.99, tau=0.005, learning_starts=10_000,
              train_freq=1, gradient_steps=1, buffer_size=1_000_000)
    model = sb3.TD3("MlpPolicy", venv, action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)),
                    policy_kwargs=dict(net_arch=[hidden, hidden]), device="cpu", seed=seed, verbose=0, **hp)
    model.learn(total_timesteps=10**9, callback=Budget())
    train_s = time.perf_counter() - t0
    ev = evaluate_sb3(model, seed)
    return {"who": f"SB3 TD3 ({hidden}-{hidden}, {num_envs} envs)", "seed": seed, **ev,
            "env_steps": int(model.num_timesteps), "updates": int(model._n_updates), "wall_s": round(train_s, 1),
            "hyper_parameters": {**hp, "net": [hidden, hidden], "num_envs": num_envs, "torch_threads": threads,
                                 "action_noise": 0.1},
            "sb3": sb3.__version__, "torch": torch.__version__, "load_average": common.load_average()}


def table(doc: dict) -> str:
    lines = [f"# SB3 TD3 vs jaxnav on the corridor, SB3 for a wall-clock budget of {doc['budget_s']:.0f} s", "",
             f"Machine: {doc['machine'].get('cpu_model', '')}; load average at the end {doc['load_average']}. "
             "Evaluation: the deterministic policy on the same 20 missions (up to 1000 steps).", "",
             "| who | seed | missions reached | collisions | timeouts | env steps | wall s (compile incl.) | time to solve |",
             "|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        tts = r.get("time_to_solve")
        tt = f"{tts['env_steps']:,d} steps, {tts['wall_s']:.0f} s" if tts else "not solved"
        lines.append(f"| {r['who']} | {r['seed']} | {r['success']}/{r['missions']} | {r['collision']} | "
                     f"{r.get('timeout', '-')} | {r['env_steps']:,d} | {r['wall_s']:.0f} | {tt} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = common.ArgumentParser(prog="python -m benchmarks.solve", description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jaxnav", default=None, help="a python -m experiments.corridor summary.json")
    ap.add_argument("--run-jaxnav", action="store_true", help="run python -m experiments.corridor first")
    ap.add_argument("--budget-s", type=float, default=None,
                    help="SB3's wall-clock budget (default: the jaxnav run's wall time)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--num-envs", type=int, default=8, help="SB3 vector envs")
    ap.add_argument("--hidden", type=int, default=256)
    ap.add_argument("--torch-threads", type=int, default=1)
    ap.add_argument("--tag", default="corridor")
    ap.add_argument("--sb3-only", action="store_true",
                    help="train and evaluate SB3 for --budget-s only and store its row (the jaxnav row: later)")
    ap.add_argument("--reuse-sb3", action="store_true",
                    help="take the SB3 row from the existing solve-TAG.json (trained with --sb3-only)")
    ap.add_argument("--out", default=None, help="output directory (default benchmarks/results)")
    args = ap.parse_args(argv)
    common.check_positive(args, "budget_s", "num_envs", "hidden", "torch_threads")
    common.check_inputs("--jaxnav", args.jaxnav)
    common.check_name(f"solve-{args.tag}")
    out_json = common.out_dir(args.out) / f"solve-{args.tag}.json"
    if args.reuse_sb3 and not out_json.exists():
        common.usage_error(f"--reuse-sb3: no {out_json} to take the SB3 row from; run with --sb3-only first")
    if args.sb3_only:
        if not args.budget_s:
            raise ValueError("--sb3-only needs --budget-s")
        srow = run_sb3(args.budget_s, args.seed, args.num_envs, args.hidden, args.torch_threads)
        out_json.parent.mkdir(parents=True, exist_ok=True)
        out_json.write_text(json.dumps({"budget_s": args.budget_s, "rows": [srow], "machine": common.machine(),
                                        "load_average": common.load_average()}, indent=1) + "\n")
        print(json.dumps({k: v for k, v in srow.items() if k != "outcomes"}))
        return srow
    if args.run_jaxnav:
        from experiments import corridor
        summary = corridor.main(["--seed", str(args.seed), "--no-progress",
                                 "--out", os.path.join("runs", f"solve-bench-s{args.seed}")])
        summary["load_average"] = common.load_average()
    elif args.jaxnav:
        with open(args.jaxnav) as f:
            summary = json.load(f)
    elif out_json.exists():
        summary = json.loads(out_json.read_text())["jaxnav_summary"]
    else:
        raise ValueError("no jaxnav result: pass --jaxnav SUMMARY.json or --run-jaxnav")
    jrow = jaxnav_row(summary)
    budget = args.budget_s or jrow["wall_s"]
    if budget <= 0:
        raise ValueError(f"--budget-s must be > 0, got {budget}")
    print(f"SB3 TD3 for {budget:.0f} s on the corridor (jaxnav: {jrow['success']}/20 in {jrow['wall_s']:.0f} s)",
          flush=True)
    if args.reuse_sb3:
        prev = json.loads(out_json.read_text())
        srow = [r for r in prev["rows"] if r["who"].startswith("SB3")][0]
        budget = prev["budget_s"]
    else:
        srow = run_sb3(budget, args.seed, args.num_envs, args.hidden, args.torch_threads)
    doc = {"budget_s": budget, "rows": [jrow, srow], "machine": common.machine(),
           "load_average": common.load_average(), "jaxnav_summary": {k: summary[k] for k in (
               "seed", "eval", "env_steps", "wall_s", "time_to_solve", "demos") if k in summary} | {
               "load_average": summary.get("load_average")}}
    out_json.parent.mkdir(parents=True, exist_ok=True)
    out_json.write_text(json.dumps(doc, indent=1) + "\n")
    md = table(doc)
    out_json.with_suffix(".md").write_text(md)
    print(md)
    return doc


if __name__ == "__main__":
    common.run(main)
