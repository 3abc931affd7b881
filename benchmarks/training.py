"""Whole-loop training throughput: env steps/s of `jaxnav.trainer.train` for DDPG and TD3 against num_envs.

    python -m benchmarks.training [--quick] [--name NAME] [--out DIR] [--preset parallel]

Each row runs `train(jaxnav.make('corridor', mode='kinematic'), TrainConfig(algo, preset, num_envs=N, ...))`
in a fresh subprocess (no output dir, no TensorBoard, no progress bar). The loop is the trainer's own: per
vector step, act (policy + exploration), step N envs with auto-reset, insert N transitions into replay,
and the preset's gradient updates (`updates_per_step` every `update_every` vector steps; both recorded).
Steps/s is the trainer's per-chunk rate (env transitions per wall second of a jitted chunk) over the
chunks in which every iteration already did its updates (replay past `learning_starts`): warm-up chunks
without learning are left out. Median, min and max over those chunks; compile time apart.

stable-baselines3 (``--sb3``): SB3's DDPG / TD3 with the jaxnav preset's net sizes, batch size, gamma,
tau, learning rate and updates per vector step (`train_freq`, `gradient_steps`), on the real task through
`jaxnav.gym.make_sb3_vec(world, N)` (the jaxnav env behind an SB3 VecEnv, the batch stepped in one jitted
call), timed after `learning_starts`, torch on 1 thread (2 threads measured ~10x slower per update on
this loaded 2-core machine). SB3 and torch are the `bench` extra (``pip install -e '.[bench]'``), or
install them elsewhere and pass ``--sb3-path DIR`` (prepended to PYTHONPATH of the SB3 rows only).

Python-boundary rows (``--boundary``): env steps/s of the corridor (kinematic, random actions drawn
beforehand) stepped five ways, each in a fresh subprocess, median over repeats of ~2 s after a warm-up:

* ``jax_scan``: `wrap_for_training(env, N)` stepped by a jitted `lax.scan` of 256 steps (no boundary);
* ``jax_loop``: the same jitted batched step called once per step from Python (JAX arrays in and out,
  waiting for each observation, as a JAX user acting on it would);
* ``gym``: `jaxnav.gym.make(world)`, one env, `step` with a NumPy action, `reset` at episode ends;
* ``gym_vec``: `jaxnav.gym.make_vec(world, N)` (Gymnasium VectorEnv, next-step autoreset);
* ``sb3_vec``: `jaxnav.gym.make_sb3_vec(world, N)` (`step_async` + `step_wait`, SB3's info dicts);
* ``pyloop``: *what a user would write instead*: one `mujoco.MjData` stepped from a Python loop with 24
  `mj_ray` beams, the reward and resets (`benchmarks.throughput.pyloop_worker`).
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import pathlib
import sys
import time

from benchmarks import common

MODULE = "benchmarks.training"
SB3_SIZES = [1, 16, 64]
FULL_SIZES = [16, 64, 256, 1024, 4096]
QUICK_SIZES = [64]


def worker(p: dict) -> dict:
    import jax

    import jaxnav
    from jaxnav import agents
    from jaxnav.trainer import TrainConfig, train

    n, algo, chunk_steps, measure = p["n"], p["algo"], p["chunk_steps"], p["measure_chunks"]
    acfg = agents.make_config(algo, p["preset"], **p.get("agent_overrides", {}))
    env = jaxnav.make(p["world"], mode=p["mode"])
    # chunks needed before every iteration of a chunk updates (replay past learning_starts)
    per_chunk = chunk_steps * n
    warm = math.ceil((acfg.learning_starts + acfg.update_every * n) / per_chunk) + 1
    tcfg = TrainConfig(algo=algo, preset=p["preset"], num_envs=n, chunk_steps=chunk_steps,
                       total_steps=(warm + measure) * per_chunk)
    t = time.perf_counter()
    res = train(env, tcfg, acfg, out_dir=None, progress=False, tensorboard=False)
    wall = time.perf_counter() - t
    rates = common.full_update_rates(res.history, chunk_steps, acfg, measure)
    last = res.history[-1]
    return {**p, "steps_per_s": common.stats(rates), "compile_s": res.compile_s, "train_s": res.train_s,
            "env_steps": res.env_steps, "updates": last["updates"], "measured_chunks": len(rates),
            "warmup_chunks": warm, "wall_s": wall, "updates_per_vector_step": acfg.updates_per_step / acfg.update_every,
            "batch_size": acfg.batch_size, "critic_loss_last": last["critic_loss"],
            "peak_rss_mb": common.peak_rss_mb(), "device": str(jax.devices()[0])}


def sb3_worker(p: dict) -> dict:
    import numpy as np
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.noise import NormalActionNoise

    import jaxnav.gym
    n, algo = p["n"], p["algo"]
    # 1 thread: on this loaded 2-core machine torch's 2-thread pool measured ~10x slower per update
    # (spin contention), so the SB3 rows get their best setting
    torch.set_num_threads(p.get("torch_threads", 1))
    venv = jaxnav.gym.make_sb3_vec(p["world"], n, mode="kinematic")
    cls = {"ddpg": sb3.DDPG, "td3": sb3.TD3}[algo]
    kw = dict(policy_delay=2, target_policy_noise=0.2, target_noise_clip=0.5) if algo == "td3" else {}
    # mirror the jaxnav preset's sizes and schedule (no LayerNorm / obs normalisation / per-env sigma in SB3)
    from jaxnav import agents
    a = agents.make_config(algo, p["preset"])
    if algo == "td3":
        kw = dict(policy_delay=a.policy_delay, target_policy_noise=a.target_noise, target_noise_clip=a.target_noise_clip)
    model = cls("MlpPolicy", venv, learning_rate=a.critic_lr, buffer_size=a.buffer_size,
                learning_starts=p["learning_starts"], batch_size=a.batch_size, tau=a.tau, gamma=a.gamma,
                train_freq=a.update_every, gradient_steps=a.updates_per_step,
                action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)),
                policy_kwargs=dict(net_arch=dict(pi=list(a.actor_hidden), qf=list(a.critic_hidden))),
                device="cpu", seed=0, verbose=0, **kw)
    p = {**p, "batch_size": a.batch_size, "updates_per_vector_step": a.updates_per_step / a.update_every}
    t = time.perf_counter()
    model.learn(total_timesteps=p["learning_starts"] + n)
    warm_s = time.perf_counter() - t
    rates = []
    for _ in range(p["repeats"]):
        steps = max(n, p["steps"] // n * n)
        t = time.perf_counter()
        model.learn(total_timesteps=steps, reset_num_timesteps=False)
        rates.append(steps / (time.perf_counter() - t))
    return {**p, "env": "jaxnav.gym.make_sb3_vec", "steps_per_s": common.stats(rates), "warmup_s": warm_s,
            "torch": torch.__version__,
            "sb3": sb3.__version__, "torch_threads": torch.get_num_threads(), "peak_rss_mb": common.peak_rss_mb()}


BOUNDARY_ROWS = ("jax_scan", "jax_loop", "gym", "gym_vec", "sb3_vec", "pyloop")
BOUNDARY_SIZES, QUICK_BOUNDARY_SIZES = [1, 64, 1024], [1, 16]
BOUNDARY_LABELS = {"jax_scan": "jaxnav env, lax.scan in JAX (no boundary)",
                   "jax_loop": "jaxnav env, jitted step called from Python",
                   "gym": "jaxnav.gym.make (gymnasium.Env)", "gym_vec": "jaxnav.gym.make_vec (gymnasium VectorEnv)",
                   "sb3_vec": "jaxnav.gym.make_sb3_vec (SB3 VecEnv)",
                   "pyloop": "what a user would write instead: CPU MuJoCo Python loop, one MjData"}


def boundary_worker(p: dict) -> dict:
    import jax
    import numpy as np

    import jaxnav
    from jaxnav.envs import wrap_for_training

    row, n, world, duration, repeats = p["row"], p["n"], p["world"], p["duration_s"], p["repeats"]
    if row == "pyloop":
        from benchmarks import throughput
        res = throughput.pyloop_worker(dict(world=world, mode="kinematic", duration_s=duration, repeats=repeats))
        return {**p, "steps_per_s": res["steps_per_s"], "peak_rss_mb": common.peak_rss_mb()}
    actions = np.random.default_rng(0).uniform(-1, 1, (256, n, 2)).astype(np.float32)
    t_build = time.perf_counter()
    if row in ("jax_scan", "jax_loop"):
        benv = wrap_for_training(jaxnav.make(world, mode="kinematic"), n)
        state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
        if row == "jax_scan":
            run = jax.jit(lambda st, acts: jax.lax.scan(lambda s, a: (benv.step(s, a), None), st, acts)[0])
            acts = jax.numpy.asarray(actions)

            def block(k):   # k is ignored: one call is 256 steps
                nonlocal state
                state = run(state, acts)
                jax.block_until_ready(state.obs)
                return 256
        else:
            step = jax.jit(benv.step)
            acts = [jax.numpy.asarray(a) for a in actions]

            def block(k):
                nonlocal state
                for i in range(k):
                    state = step(state, acts[i % 256])
                    jax.block_until_ready(state.obs)
                return k
    else:
        import jaxnav.gym
        if row == "gym":
            if n != 1:
                raise ValueError("the gym row is one env")
            env = jaxnav.gym.make(world, mode="kinematic")
            env.reset(seed=0)
            single = actions[:, 0]

            def block(k):
                for i in range(k):
                    _, _, terminated, truncated, _ = env.step(single[i % 256])
                    if terminated or truncated:
                        env.reset()
                return k
        elif row == "gym_vec":
            venv = jaxnav.gym.make_vec(world, n, mode="kinematic")
            venv.reset(seed=0)

            def block(k):
                for i in range(k):
                    venv.step(actions[i % 256])
                return k
        elif row == "sb3_vec":
            venv = jaxnav.gym.make_sb3_vec(world, n, mode="kinematic")
            venv.seed(0)
            venv.reset()

            def block(k):
                for i in range(k):
                    venv.step(actions[i % 256])
                return k
        else:
            raise ValueError(f"unknown boundary row {row!r}: use one of {list(BOUNDARY_ROWS)}")
    block(1)   # compile
    compile_s = time.perf_counter() - t_build

    def run_for(seconds):
        steps, t0 = 0, time.perf_counter()
        while True:
            steps += block(10)
            elapsed = time.perf_counter() - t0
            if elapsed >= seconds:
                return steps * n / elapsed

    run_for(min(0.3, duration))
    rates = [run_for(duration) for _ in range(repeats)]
    return {**p, "steps_per_s": common.stats(rates), "compile_s": compile_s, "peak_rss_mb": common.peak_rss_mb(),
            "device": str(jax.devices()[0])}


def markdown(doc: dict) -> str:
    m = doc["machine"]
    lines = [f"# Training throughput: {doc['name']}", "",
             f"{doc['timestamp']} | {m['cpu_model']} | {m['logical_cores']} logical cores | load average "
             f"{doc['load_average_start']} (start) -> {doc['load_average_end']} (end)", "",
             *([f"Earlier run(s) merged here (--append): " + "; ".join(
                 f"{e['timestamp']} load {e['load_average_start']} -> {e['load_average_end']}"
                 for e in doc["earlier_runs"]) + ". Each row has its own load_average_after.", ""]
               if doc.get("earlier_runs") else []),
             "Whole training loop of `jaxnav.trainer.train` (act, env step with auto-reset, replay insert, the "
             f"preset's gradient updates), preset `{doc['preset']}`, corridor kinematic. Median over "
             "steady-state chunks [min - max].", "",
             "| algo | envs | env steps/s | [min - max] | updates/s | batch | updates per vector step | compile s "
             "| peak RSS MB |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(doc["results"], key=lambda r: (r.get("kind", ""), r.get("algo", ""), r.get("n", 0))):
        if r.get("kind") in ("sb3", "boundary"):
            continue
        if "error" in r:
            lines.append(f"| {r.get('algo')} | {r.get('n')} | error: {r['error'][-200:]} | | | | | | |")
            continue
        s = r["steps_per_s"]
        ups = s["median"] / r["n"] * r["updates_per_vector_step"]
        lines.append(f"| {r['algo']} | {r['n']} | {common.fmt_rate(s['median'])} | {common.fmt_rate(s['min'])} - "
                     f"{common.fmt_rate(s['max'])} | {ups:.0f} | {r['batch_size']} | {r['updates_per_vector_step']:g} | "
                     f"{r['compile_s']:.1f} | {r['peak_rss_mb']:.0f} |")
    sb = [r for r in doc["results"] if r.get("kind") == "sb3"]
    if sb:
        lines += ["", "## stable-baselines3 (torch CPU); env: how the task was stepped", "",
                  "| algo | envs | env steps/s | [min - max] | batch | updates per vector step | torch threads | env "
                  "| load after |",
                  "|---|---:|---:|---:|---:|---:|---:|---|---|"]
        for r in sorted(sb, key=lambda r: (r["algo"], r["n"])):
            if "error" in r:
                lines.append(f"| {r['algo']} | {r['n']} | error: {r['error'][-200:]} | | | | | | |")
                continue
            s = r["steps_per_s"]
            lines.append(f"| {r['algo']} | {r['n']} | {common.fmt_rate(s['median'])} | {common.fmt_rate(s['min'])} - "
                         f"{common.fmt_rate(s['max'])} | {r['batch_size']} | {r['updates_per_vector_step']:g} | "
                         f"{r['torch_threads']} | {r.get('env', 'earlier run: a CPU-MuJoCo copy of the task (deleted)')} "
                         f"| {r.get('load_average_after')} |")
    else:
        lines += ["", "stable-baselines3: not measured in this run (pass --sb3)."]
    bd = [r for r in doc["results"] if r.get("kind") == "boundary"]
    if bd:
        jax_loop = {r["n"]: r["steps_per_s"]["median"] for r in bd if r["row"] == "jax_loop" and "error" not in r}
        lines += ["", "## The Python boundary: env steps/s of the corridor (kinematic), no learning", "",
                  "Random actions drawn beforehand; one step = one robot's 0.1 s control step. `vs jitted step` ="
                  " this row / the jitted batched step called from Python at the same num_envs.", "",
                  "| how the env is stepped | envs | env steps/s | [min - max] | vs jitted step | load after |",
                  "|---|---:|---:|---:|---:|---|"]
        for r in sorted(bd, key=lambda r: (r["n"], BOUNDARY_ROWS.index(r["row"]))):
            if "error" in r:
                lines.append(f"| {BOUNDARY_LABELS[r['row']]} | {r['n']} | error: {r['error'][-200:]} | | | |")
                continue
            s_ = r["steps_per_s"]
            ratio = s_["median"] / jax_loop[r["n"]] if r["n"] in jax_loop and r["row"] != "pyloop" else None
            lines.append(f"| {BOUNDARY_LABELS[r['row']]} | {r['n']} | {common.fmt_rate(s_['median'])} | "
                         f"{common.fmt_rate(s_['min'])} - {common.fmt_rate(s_['max'])} | "
                         f"{'' if ratio is None else f'{ratio:.2f}'} | {r.get('load_average_after')} |")
    return "\n".join(lines) + "\n"


def plot(doc: dict, path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for kind in ("jaxnav", "sb3"):
        for algo in sorted({r["algo"] for r in doc["results"] if "error" not in r and "algo" in r}):
            rows = sorted((r for r in doc["results"] if "error" not in r and r.get("algo") == algo
                           and r.get("kind", "jaxnav") == kind), key=lambda r: r["n"])
            if rows:
                ax.plot([r["n"] for r in rows], [r["steps_per_s"]["median"] for r in rows], marker="o",
                        ls="-" if kind == "jaxnav" else "--", label=f"{kind} {algo}")
    ax.axhline(10, color="tab:red", label="Gazebo real time (10/s, reported)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("num_envs")
    ax.set_ylabel("training env steps per second")
    ax.set_title(f"train loop, preset {doc['preset']}, load {doc['load_average_start']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.training", description=__doc__.split("\n")[0] + """

    python -m benchmarks.training                   # DDPG and TD3 against num_envs (training-cpu-2core.json)
    python -m benchmarks.training --boundary-only   # the cost of stepping from Python (jaxnav.gym)
    python -m benchmarks.training --sb3             # + stable-baselines3 rows (pip install -e '.[bench]')
    python -m benchmarks.training --quick           # a smoke run into benchmarks/results/quick""",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--name", default=None, help="results name (default training-cpu-2core)")
    ap.add_argument("--out", default=None, help="output directory (default benchmarks/results; --quick: "
                    "benchmarks/results/quick, which git ignores)")
    ap.add_argument("--preset", default="parallel")
    ap.add_argument("--algos", default="ddpg,td3")
    ap.add_argument("--sizes", default=None, help="comma-separated num_envs")
    ap.add_argument("--sb3", action="store_true", help="add stable-baselines3 rows")
    ap.add_argument("--sb3-only", action="store_true", help="only the stable-baselines3 rows")
    ap.add_argument("--boundary", action="store_true",
                    help="add the Python-boundary rows (jaxnav env from JAX vs the jaxnav.gym adapters)")
    ap.add_argument("--boundary-only", action="store_true", help="only the Python-boundary rows")
    ap.add_argument("--sb3-sizes", default=None, help=f"comma-separated num_envs of the SB3 rows (default {SB3_SIZES})")
    ap.add_argument("--sb3-repeats", type=int, default=3, help="timed repeats per SB3 row")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch threads for the SB3 rows")
    ap.add_argument("--sb3-path", default=None, help="directory with torch + stable-baselines3 (PYTHONPATH)")
    ap.add_argument("--append", action="store_true",
                    help="keep the other kind's rows of an existing NAME.json (e.g. add --sb3-only rows)")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        p = json.loads(args.worker)
        kind = p.get("kind")
        common.emit(sb3_worker(p) if kind == "sb3" else boundary_worker(p) if kind == "boundary" else worker(p))
        return 0
    name = args.name or ("training-quick" if args.quick else "training-cpu-2core")
    out = common.out_dir(args.out, args.quick)
    sizes = [int(s) for s in args.sizes.split(",")] if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)
    doc = {"name": name, "preset": args.preset, "quick": args.quick,
           "timestamp": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "machine": common.machine(), "versions": common.versions(), "load_average_start": common.load_average(),
           "uptime_start": common.uptime_line(), "results": [],
           "stable_baselines3": "measured (kind=sb3 rows)" if (args.sb3 or args.sb3_only) else "not measured"}
    t0 = time.perf_counter()
    for algo in ([] if (args.sb3_only or args.boundary_only) else args.algos.split(",")):
        for n in sizes:
            job = dict(algo=algo, preset=args.preset, world="corridor", mode="kinematic", n=n,
                       chunk_steps=20 if args.quick else 50, measure_chunks=1 if args.quick else 3)
            t = time.perf_counter()
            res = common.run_worker(MODULE, job, timeout=900)
            res["load_average_after"] = common.load_average()
            doc["results"].append(res)
            if "error" in res:
                print(f"{algo} n={n}: ERROR {res['error'][-500:]}", flush=True)
            else:
                s = res["steps_per_s"]
                print(f"{algo} n={n}: {common.fmt_rate(s['median'])}/s [{common.fmt_rate(s['min'])}-"
                      f"{common.fmt_rate(s['max'])}] compile {res['compile_s']:.1f}s ({time.perf_counter() - t:.0f}s)",
                      flush=True)
    if args.sb3 or args.sb3_only:
        extra = {"PYTHONPATH": args.sb3_path} if args.sb3_path else {}
        for algo in args.algos.split(","):
            for n in ([1] if args.quick else [int(v) for v in args.sb3_sizes.split(",")] if args.sb3_sizes
                      else SB3_SIZES):
                job = dict(kind="sb3", algo=algo, preset=args.preset, world="corridor", n=n, learning_starts=2048,
                           torch_threads=args.torch_threads,
                           steps=60 if args.quick else max(200, 40 * n),
                           repeats=1 if args.quick else args.sb3_repeats)
                t = time.perf_counter()
                res = common.run_worker(MODULE, job, timeout=900, extra_env=extra)
                res["load_average_after"] = common.load_average()
                doc["results"].append(res)
                if "error" in res:
                    print(f"sb3 {algo} n={n}: ERROR {res['error'][-500:]}", flush=True)
                else:
                    s = res["steps_per_s"]
                    print(f"sb3 {algo} n={n}: {common.fmt_rate(s['median'])}/s ({time.perf_counter() - t:.0f}s)",
                          flush=True)
    if args.boundary or args.boundary_only:
        sizes_b = QUICK_BOUNDARY_SIZES if args.quick else BOUNDARY_SIZES
        for n in sizes_b:
            for row in BOUNDARY_ROWS:
                if row in ("gym", "pyloop") and n != 1:
                    continue
                job = dict(kind="boundary", row=row, world="corridor", n=n, duration_s=0.5 if args.quick else 2.0,
                           repeats=1 if args.quick else 3)
                t = time.perf_counter()
                res = common.run_worker(MODULE, job, timeout=900)
                res["load_average_after"] = common.load_average()
                doc["results"].append(res)
                if "error" in res:
                    print(f"boundary {row} n={n}: ERROR {res['error'][-500:]}", flush=True)
                else:
                    print(f"boundary {row} n={n}: {common.fmt_rate(res['steps_per_s']['median'])}/s "
                          f"({time.perf_counter() - t:.0f}s)", flush=True)
    doc["wall_s"] = time.perf_counter() - t0
    doc["load_average_end"] = common.load_average()
    old_path = out / f"{name}.json"
    if args.append and old_path.exists():
        old = json.loads(old_path.read_text())
        kinds = {r.get("kind", "jaxnav") for r in doc["results"]}
        kept = [r for r in old["results"] if r.get("kind", "jaxnav") not in kinds]
        doc["results"] = kept + doc["results"]
        doc["earlier_runs"] = old.get("earlier_runs", []) + [
            {k: old.get(k) for k in ("timestamp", "load_average_start", "load_average_end", "wall_s")}]
        doc["note"] = "rows of different kinds come from different runs: see each row's load_average_after"
    (out / f"{name}.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out / f"{name}.md").write_text(markdown(doc))
    plot(doc, out / f"{name}.png")
    print(f"wrote {out / name}.json/.md/.png in {doc['wall_s']:.0f} s")
    return 0 if all("error" not in r for r in doc["results"]) else 1


if __name__ == "__main__":
    sys.exit(main())
