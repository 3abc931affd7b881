"""Reward-shaping tuning harness (issue 11): `PYTHONPATH=$PWD python docs/discrete/reward_shaping_tune.py STEPS NUM_ENVS SPEC...`,
SPEC = algo:reward:scenario:JSON overrides of the sb3 preset (plus "env", "exploration_frac", "lr_decay_frac",
"history" K and "deltas" (default true: the newest obs and K-1 moves x10; false: the raw stack));
3 seeds vmapped, the greedy episode per seed; appends to scratch/tune.jsonl (this session's rows: reward_shaping_tune.jsonl)."""
import json, os, sys, time
sys.path.insert(0, os.getcwd())
import jax, numpy as np
import jaxnav
from jaxnav import agents, trainer
from experiments.reward_shaping import greedy_episode

def run(spec, steps, num_envs, seeds=(0, 1, 2), chunk=250):
    algo, reward, scen, js = spec.split(":", 3)
    o = json.loads(js) if js else {}
    preset = o.pop("preset", "sb3")
    envo = o.pop("env", {})
    o = {k: tuple(v) if isinstance(v, list) else v for k, v in o.items()}
    if "exploration_frac" in o:
        o["exploration_steps"] = int(o.pop("exploration_frac") * steps * num_envs)
    if "lr_decay_frac" in o:
        o["lr_decay_steps"] = int(o.pop("lr_decay_frac") * steps * num_envs)
    hist = o.pop("history", 1)   # the agent's memory (experiments.reward_shaping --history)
    env = jaxnav.make("reward-shaping", reward=reward, obstacle=scen == "obstacle", **envo)
    if hist > 1:
        from jaxnav.envs.wrappers import ObservationHistory
        env = ObservationHistory(env, hist, delta_scale=10.0 if o.pop("deltas", True) else None)
    acfg = agents.make_config(algo, preset, **o)
    tcfg = trainer.TrainConfig(algo=algo, preset=preset, num_envs=num_envs, total_steps=steps * num_envs,
                               chunk_steps=chunk)
    t0 = time.time()
    res = trainer.run_seeds(env, tcfg, acfg, list(seeds))
    out = []
    for i in range(len(seeds)):
        ag = jax.tree.map(lambda x: x[i], res.carry.agent)
        f, d0, n, _ = greedy_episode(env, algo, acfg, ag)
        out.append((round(f, 2), n))
        if f > 0.3:
            mod = agents.get(algo)
            st = env.reset(jax.random.PRNGKey(0)); acts, poses, qs = [], [], []
            stepf = jax.jit(env.step)
            qf = jax.jit(lambda o: agents.dqn.q_values(acfg, ag.q, o, 9))
            for t in range(400):
                a = int(mod.policy(acfg, ag, st.obs[None])[0]); acts.append(a)
                if t >= 380: qs.append(np.round(np.asarray(qf(st.obs)), 2).tolist())
                st = stepf(st, a); poses.append(np.round(np.asarray(st.info["pose"]), 2).tolist())
                if st.done: break
            print("seed", i, "acts tail", acts[-20:], "poses tail", poses[-6:], "q tail", qs[-3:], flush=True)
    acc = [1 - f / d0 for f, _ in out]
    rows = res.rows[0]
    stride = max(1, len(rows) // 8)
    succ = [[round(float(r["success_rate"]), 2) for r in rr][::stride] for rr in res.rows]
    q = [round(float(r.get("q_mean", np.nan)), 1) for r in rows][::stride]
    d = {"spec": spec, "steps": steps, "envs": num_envs, "final": out, "acc": [round(a, 3) for a in acc],
         "succ": succ, "q0": q, "compile_s": round(res.compile_s, 1), "train_s": round(res.chunks_s, 1),
         "wall": round(time.time() - t0, 1), "load": round(os.getloadavg()[0], 1)}
    print(json.dumps(d), flush=True)
    with open("scratch/tune.jsonl", "a") as fh:
        fh.write(json.dumps(d) + "\n")

if __name__ == "__main__":
    steps, n = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        run(spec, steps, n)
