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
tau, learning rate and updates per vector step (`train_freq`, `gradient_steps`), on a gymnasium version
of the same task stepped by CPU MuJoCo in Python (exact planar arc, `mj_kinematics`, 24 `mj_ray` beams,
the study's reward; `DummyVecEnv` for N > 1), timed after `learning_starts`, torch on 1 thread (2 threads
measured ~10x slower per update on this loaded 2-core machine). SB3 and torch are not project
dependencies: install them outside the venv and pass ``--sb3-path DIR`` (prepended to PYTHONPATH of the
SB3 rows only), e.g. ``pip install --target DIR --no-deps torch==2.13.0 stable-baselines3 gymnasium
cloudpickle farama-notifications pandas python-dateutil pytz tzdata six sympy mpmath networkx jinja2
markupsafe filelock fsspec typing-extensions``.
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


def _gym_env(world: str):
    """The corridor task as a gymnasium env stepped by CPU MuJoCo from Python (one robot)."""
    import gymnasium as gym
    import mujoco
    import numpy as np

    import jaxnav
    from jaxnav.envs import nav
    from jaxnav.sim.lidar import mj_ray_scan
    from jaxnav.sim.diffdrive import compose_model

    class MjNav(gym.Env):
        def __init__(self, seed=0):
            self.env = jaxnav.make(world, mode="kinematic")
            self.cfg, self.lc, self.robot = self.env.config, self.env.lidar_config, self.env.robot
            self.m = compose_model(world, "waffle_pi", "kinematic")
            self.d = mujoco.MjData(self.m)
            obs, act = self.env.observation_space, self.env.action_space
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, obs.shape, np.float32)
            self.action_space = gym.spaces.Box(act.low_array.astype(np.float32), act.high_array.astype(np.float32),
                                               act.shape, np.float32)
            self.rng = np.random.default_rng(seed)

        def _scan(self):
            mujoco.mj_kinematics(self.m, self.d)
            raw = mj_ray_scan(self.m, self.d, "base_scan", self.lc)
            r = np.where(raw <= self.lc.range_max, raw, self.lc.range_max)
            return np.clip(r + self.lc.noise_sigma * self.rng.standard_normal(r.shape), self.lc.range_min,
                           self.lc.range_max)

        def _obs(self, ranges, v, w):
            x, y, yaw = self.d.qpos[:3]
            dist = np.hypot(*(self.target - [x, y]))
            ang = (np.arctan2(self.target[1] - y, self.target[0] - x) - yaw + np.pi) % (2 * np.pi) - np.pi
            return np.concatenate([ranges / self.lc.range_max, [dist, ang, v, w]]).astype(np.float32), dist

        def reset(self, seed=None, options=None):
            # the world's own target rule (the maze's differs from the corridor's)
            u = self.rng.uniform(size=4).astype(np.float32)
            self.target = np.asarray(nav.target_from_uniform(u, self.env.target_rule), np.float64)
            self.d.qpos[:3] = self.env.start_pose
            obs, self.prev = self._obs(self._scan(), 0.0, 0.0)
            self.t = 0
            return obs, {}

        def step(self, action):
            cfg, dt = self.cfg, self.cfg.control_dt
            a = np.clip(action, -1, 1)
            sig = 0.5 * (a[1] + 1)
            v = min(sig * cfg.max_linear_cmd, self.robot.max_linear)
            w = float(np.clip(a[0] * cfg.max_angular_cmd, -self.robot.max_angular, self.robot.max_angular))
            x, y, yaw = self.d.qpos[:3]
            half = 0.5 * w * dt
            chord = v * dt * np.sinc(half / np.pi)
            self.d.qpos[:3] = [x + chord * np.cos(yaw + half), y + chord * np.sin(yaw + half),
                               (yaw + w * dt + np.pi) % (2 * np.pi) - np.pi]
            ranges = self._scan()
            obs, dist = self._obs(ranges, v, w)
            mn = ranges.min()
            crash, arrive = mn < cfg.crash_range, dist < cfg.arrive_distance
            reward = (cfg.progress_scale * (self.prev - dist) + ranges.sum() / self.lc.range_max - len(ranges)
                      + (cfg.crash_reward if crash else cfg.near_reward if mn < cfg.near_range else 0.0)
                      + (cfg.angular_punish if abs(w) > cfg.angular_punish_above else 0.0)
                      + (cfg.linear_punish if sig < cfg.linear_punish_below else 0.0)
                      + (cfg.arrive_reward if arrive else 0.0))
            self.prev = dist
            self.t += 1
            return obs, float(reward), bool(crash or arrive), self.t >= cfg.episode_length, {}

    return MjNav


def sb3_worker(p: dict) -> dict:
    import numpy as np
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv

    n, algo = p["n"], p["algo"]
    # 1 thread: on this loaded 2-core machine torch's 2-thread pool measured ~10x slower per update
    # (spin contention), so the SB3 rows get their best setting
    torch.set_num_threads(p.get("torch_threads", 1))
    MjNav = _gym_env(p["world"])
    venv = DummyVecEnv([lambda i=i: MjNav(seed=i) for i in range(n)])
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
    return {**p, "steps_per_s": common.stats(rates), "warmup_s": warm_s, "torch": torch.__version__,
            "sb3": sb3.__version__, "torch_threads": torch.get_num_threads(), "peak_rss_mb": common.peak_rss_mb()}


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
        if r.get("kind") == "sb3":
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
        lines += ["", "## stable-baselines3 (torch CPU, gymnasium env stepped by CPU MuJoCo in Python)", "",
                  "| algo | envs | env steps/s | [min - max] | batch | updates per vector step | torch threads |",
                  "|---|---:|---:|---:|---:|---:|---:|"]
        for r in sorted(sb, key=lambda r: (r["algo"], r["n"])):
            if "error" in r:
                lines.append(f"| {r['algo']} | {r['n']} | error: {r['error'][-200:]} | | | | |")
                continue
            s = r["steps_per_s"]
            lines.append(f"| {r['algo']} | {r['n']} | {common.fmt_rate(s['median'])} | {common.fmt_rate(s['min'])} - "
                         f"{common.fmt_rate(s['max'])} | {r['batch_size']} | {r['updates_per_vector_step']:g} | "
                         f"{r['torch_threads']} |")
    else:
        lines += ["", "stable-baselines3: not measured in this run (pass --sb3 --sb3-path DIR)."]
    return "\n".join(lines) + "\n"


def plot(doc: dict, path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for kind in ("jaxnav", "sb3"):
        for algo in sorted({r["algo"] for r in doc["results"] if "error" not in r}):
            rows = sorted((r for r in doc["results"] if "error" not in r and r["algo"] == algo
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
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--name", default=None, help="results name (default training-cpu-2core)")
    ap.add_argument("--out", default=None, help="output directory (default benchmarks/results; --quick: "
                    "benchmarks/results/quick, which git ignores)")
    ap.add_argument("--preset", default="parallel")
    ap.add_argument("--algos", default="ddpg,td3")
    ap.add_argument("--sizes", default=None, help="comma-separated num_envs")
    ap.add_argument("--sb3", action="store_true", help="add stable-baselines3 rows")
    ap.add_argument("--sb3-only", action="store_true", help="only the stable-baselines3 rows")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch threads for the SB3 rows")
    ap.add_argument("--sb3-path", default=None, help="directory with torch + stable-baselines3 (PYTHONPATH)")
    ap.add_argument("--append", action="store_true",
                    help="keep the other kind's rows of an existing NAME.json (e.g. add --sb3-only rows)")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        p = json.loads(args.worker)
        common.emit(sb3_worker(p) if p.get("kind") == "sb3" else worker(p))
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
    for algo in ([] if args.sb3_only else args.algos.split(",")):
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
            for n in ([1] if args.quick else SB3_SIZES):
                job = dict(kind="sb3", algo=algo, preset=args.preset, world="corridor", n=n, learning_starts=2048,
                           torch_threads=args.torch_threads,
                           steps=60 if args.quick else max(200, 40 * n), repeats=1 if args.quick else 3)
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
