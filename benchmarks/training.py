"""Whole-loop training throughput: env steps/s of `jaxnav.train.train` for DDPG and TD3 against num_envs.

    python -m benchmarks.training [--quick] [--name NAME] [--out DIR] [--preset parallel]

Each row runs `train(jaxnav.make('corridor', mode='kinematic'), TrainConfig(algo, preset, num_envs=N, ...))`
in a fresh subprocess (no output dir, no TensorBoard, no progress bar). The loop is the trainer's own: per
vector step, act (policy + exploration), step N envs with auto-reset, insert N transitions into replay, and
(with the preset's update_every = 1, updates_per_step = 1) one gradient update. Steps/s is taken from the
trainer's per-chunk rate (env transitions per wall second of a jitted chunk), over the chunks in which every
iteration already did its update (replay past `learning_starts`), so warm-up chunks without learning are
left out; the median, min and max over those chunks are reported, and compile time apart.

stable-baselines3 is not compared: it is not installed in this environment (it would need a `bench`
extra with a pinned CPU torch, see the report).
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
FULL_SIZES = [16, 64, 256, 1024, 4096]
QUICK_SIZES = [64]


def worker(p: dict) -> dict:
    import jax

    import jaxnav
    from jaxnav import agents
    from jaxnav.train import TrainConfig, train

    n, algo, chunk_steps, measure = p["n"], p["algo"], p["chunk_steps"], p["measure_chunks"]
    acfg = agents.make_config(algo, p["preset"], **p.get("agent_overrides", {}))
    env = jaxnav.make(p["world"], mode=p["mode"])
    # chunks needed before every iteration of a chunk updates (replay past learning_starts)
    per_chunk = chunk_steps * n
    warm = math.ceil((acfg.learning_starts + acfg.update_every * n) / per_chunk) + 1
    tcfg = TrainConfig(algo=algo, preset=p["preset"], num_envs=n, chunk_steps=chunk_steps,
                       total_steps=(warm + measure) * per_chunk, episode_length=500, eval_missions=0)
    t = time.perf_counter()
    res = train(env, tcfg, acfg, out_dir=None, progress=False, tensorboard=False)
    wall = time.perf_counter() - t
    chunk_iters = max(1, chunk_steps // acfg.update_every)
    full = chunk_iters * acfg.updates_per_step
    rows, prev = [], 0
    for row in res.history:
        if row["updates"] - prev == full:
            rows.append(row)
        prev = row["updates"]
    rates = [r["steps_per_s"] for r in rows[-measure:]] or [res.history[-1]["steps_per_s"]]
    last = res.history[-1]
    return {**p, "steps_per_s": common.stats(rates), "compile_s": res.compile_s, "train_s": res.train_s,
            "env_steps": res.env_steps, "updates": last["updates"], "measured_chunks": len(rates),
            "warmup_chunks": warm, "wall_s": wall, "updates_per_vector_step": acfg.updates_per_step / acfg.update_every,
            "batch_size": acfg.batch_size, "critic_loss_last": last["critic_loss"],
            "peak_rss_mb": common.peak_rss_mb(), "device": str(jax.devices()[0])}


def markdown(doc: dict) -> str:
    m = doc["machine"]
    lines = [f"# Training throughput: {doc['name']}", "",
             f"{doc['timestamp']} | {m['cpu_model']} | {m['logical_cores']} logical cores | load average "
             f"{doc['load_average_start']} (start) -> {doc['load_average_end']} (end)", "",
             "Whole training loop of `jaxnav.train.train` (act, env step with auto-reset, replay insert, one "
             f"gradient update per vector step), preset `{doc['preset']}`, corridor kinematic. Median over "
             "steady-state chunks [min - max].", "",
             "| algo | envs | env steps/s | [min - max] | updates/s | compile s | peak RSS MB |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(doc["results"], key=lambda r: (r.get("algo", ""), r.get("n", 0))):
        if "error" in r:
            lines.append(f"| {r.get('algo')} | {r.get('n')} | error: {r['error'][-200:]} | | | | |")
            continue
        s = r["steps_per_s"]
        ups = s["median"] / r["n"] * r["updates_per_vector_step"]
        lines.append(f"| {r['algo']} | {r['n']} | {common.fmt_rate(s['median'])} | {common.fmt_rate(s['min'])} - "
                     f"{common.fmt_rate(s['max'])} | {ups:.0f} | {r['compile_s']:.1f} | {r['peak_rss_mb']:.0f} |")
    lines += ["", "stable-baselines3: not measured (not installed here; see benchmarks/training.py)."]
    return "\n".join(lines) + "\n"


def plot(doc: dict, path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for algo in sorted({r["algo"] for r in doc["results"] if "error" not in r}):
        rows = sorted((r for r in doc["results"] if "error" not in r and r["algo"] == algo), key=lambda r: r["n"])
        ax.plot([r["n"] for r in rows], [r["steps_per_s"]["median"] for r in rows], marker="o", label=algo)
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
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--name", default=None, help="results name (default training-cpu-2core)")
    ap.add_argument("--out", default=str(common.RESULTS_DIR))
    ap.add_argument("--preset", default="parallel")
    ap.add_argument("--algos", default="ddpg,td3")
    ap.add_argument("--sizes", default=None, help="comma-separated num_envs")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        common.emit(worker(json.loads(args.worker)))
        return 0
    name = args.name or ("training-quick" if args.quick else "training-cpu-2core")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = [int(s) for s in args.sizes.split(",")] if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)
    doc = {"name": name, "preset": args.preset, "quick": args.quick,
           "timestamp": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "machine": common.machine(), "versions": common.versions(), "load_average_start": common.load_average(),
           "uptime_start": common.uptime_line(), "results": [],
           "stable_baselines3": "not measured: not installed (needs a bench extra with a pinned CPU torch)"}
    t0 = time.perf_counter()
    for algo in args.algos.split(","):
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
    doc["wall_s"] = time.perf_counter() - t0
    doc["load_average_end"] = common.load_average()
    (out / f"{name}.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out / f"{name}.md").write_text(markdown(doc))
    plot(doc, out / f"{name}.png")
    print(f"wrote {out / name}.json/.md/.png in {doc['wall_s']:.0f} s")
    return 0 if all("error" not in r for r in doc["results"]) else 1


if __name__ == "__main__":
    sys.exit(main())
