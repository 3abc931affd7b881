"""Ablation behind the `robotis-fast` preset (README "Discrete actions"): jaxnav DQN on robotis-stage1, the
`robotis` preset vs SB3-like settings and single-factor flips; 3 seeds vmapped, 20 missions after every chunk.
Run from the repo root: `PYTHONPATH=$PWD python docs/discrete/robotis_ablation.py robotis sb3like` (appends to
scratch/ablate.jsonl); the committed robotis_ablation.jsonl holds this session's results."""
import json, os, sys, time
import jax, numpy as np
import jaxnav
from jaxnav import agents, trainer

SB3LIKE = dict(optimizer="adam", loss="huber", loss_scale=1.0, dropout=0.0, target_update="steps",
               target_update_every=500, online_bootstrap_steps=0, eps_schedule="linear",
               exploration_steps=1350, eps_end=0.05, max_grad_norm=10.0)

def run(name, overrides, steps=5000, seeds=(0, 1, 2), chunk=500, stage=1, num_envs=1, preset="robotis", algo="dqn"):
    env = jaxnav.make(f"robotis-stage{stage}")
    acfg = agents.make_config(algo, preset, buffer_size=50_000, **overrides)
    tcfg = trainer.TrainConfig(algo=algo, preset=preset, num_envs=num_envs, total_steps=steps * num_envs,
                               chunk_steps=chunk, eval_every=1, eval_missions=20)
    t0 = time.perf_counter()
    res = trainer.run_seeds(env, tcfg, acfg, list(seeds))
    curve = [[r.get("eval_success", -1) for r in rows] for rows in res.rows]
    eps = [round(float(rows[-1].get("eps", -1)), 2) for rows in res.rows]
    out = {"name": name, "overrides": {k: str(v) for k, v in overrides.items()}, "steps": steps, "num_envs": num_envs,
           "success_per_chunk": curve, "q_max": [[round(float(r.get("q_max", float("nan"))), 1) for r in rows] for rows in res.rows], "ep_return": [[round(float(r.get("ep_return", float("nan"))), 0) for r in rows] for rows in res.rows], "episodes": [int(sum(r["episodes"] for r in rows)) for rows in res.rows], "final": [c[-1] for c in curve], "eps_end": eps,
           "compile_s": round(res.compile_s, 1), "train_s": round(res.chunks_s, 1), "load": os.getloadavg()[0]}
    print(json.dumps(out), flush=True)
    with open("scratch/ablate.jsonl", "a") as f:
        f.write(json.dumps(out) + "\n")
    return out

if __name__ == "__main__":
    which = sys.argv[1:]
    cfgs = {
        "robotis": {},
        "sb3like": SB3LIKE,
    }
    for k in list(SB3LIKE):
        cfgs[f"sb3like-minus-{k}"] = {kk: v for kk, v in SB3LIKE.items() if kk != k}
    cfgs["robotis-no-online"] = dict(online_bootstrap_steps=0)
    cfgs["sb3like-online"] = dict(SB3LIKE, online_bootstrap_steps=2000)
    cfgs["robotis-no-online-linear"] = dict(online_bootstrap_steps=0, eps_schedule="linear", exploration_steps=1350)
    cfgs["robotis-linear"] = dict(eps_schedule="linear", exploration_steps=1350)
    cfgs["robotis-no-online-linear-adam"] = dict(online_bootstrap_steps=0, eps_schedule="linear", exploration_steps=1350, optimizer="adam")
    cfgs["robotis-no-online-linear-huber"] = dict(online_bootstrap_steps=0, eps_schedule="linear", exploration_steps=1350, loss="huber", loss_scale=1.0)
    cfgs["robotis-no-online-linear-target500"] = dict(online_bootstrap_steps=0, eps_schedule="linear", exploration_steps=1350, target_update="steps", target_update_every=500)
    for w in which:
        run(w, cfgs[w])

def stages(steps, stage_list, chunk=2000, name="sb3like", extra=None):
    for s in stage_list:
        run(f"{name}-stage{s}", dict(SB3LIKE, **(extra or {})), steps=steps, stage=s, chunk=chunk)
