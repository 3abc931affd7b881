"""Plain DDPG vs DDPG + human experience on the corridor: the study's figure.

    python -m experiments.compare                 # default: the study's .mat human data, 3 seeds
    python -m experiments.corridor --compare      # the same
    python -m experiments.compare --demos demos/expert.mcap --seeds 0 1 2 3 --steps 60000

Both methods run the same DDPG configuration, seeds, env budget and chunking;
the only difference is the replay: plain DDPG samples its own transitions
uniformly, DDPG + human experience puts the demonstrations into the study's
prioritized buffer (`jaxnav.replay.demos` preset ``hrse``: p = (Q - y)^2 +
0.2 Q(s, pi(s))^2 + 0.2, +0.4 for demonstrations, P ~ p^0.3, importance
weights beta = 1; `--demo-replay mixed` for 50/50 sampling instead). The
seeds of one method run side by side as one vmapped, jitted chunk function
(`jaxnav.trainer.run_seeds`: one compile per method).

Writes into --out (default runs/compare-<env>): compare.png (reward and Q
against env steps, mean and per-seed spread, like the study's figures),
curves.csv (every seed's per-chunk rows) and compare.json (settings, the
steps-to-reward ratio per seed and its spread, wall times).

Steps-to-reward: for each seed, the target is plain DDPG's final reward (mean
of its last `--final-frac` of chunks, on the smoothed curve); each method's
steps are the first env step where its smoothed curve reaches that target;
the ratio is (DDPG + human) / (plain DDPG) for the same seed. The study
reports 16 % (maze) and 20 % (corridor). A seed where DDPG + human never
reaches the target gets no ratio and is counted as such.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import time

HUMAN_MAT = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "hrse",
                         "human_data_1000.mat")
# Budget sized for a 2-core CPU (about 10 min for both methods x 3 seeds): the
# study's DDPG (preset hrse: gamma 0.9, tau 0.01, epsilon noise, 80k env steps,
# one gradient update per 5 env transitions) on narrower nets (64 instead of
# 500 wide), batch 128 instead of 512, Adam 1e-3 instead of 1e-4, 4 robots.
AGENT = dict(actor_hidden=(64, 64, 64), critic_hidden=(64, 64), critic_branch=64, batch_size=128)
DEFAULTS = dict(num_envs=4, steps=80_000, chunk_steps=125, seeds=(0, 1, 2, 3, 4), lr=1e-3)


def default_demo_path() -> str:
    shared = os.environ.get("JAXNAV_SHARED")  # the study data's folder, as the tests find it
    default = os.path.join(shared, "data", "hrse", "human_data_1000.mat") if shared else HUMAN_MAT
    return os.path.normpath(os.environ.get("JAXNAV_HUMAN_DATA", default))


def parse_args(argv=None):
    from jaxnav import cli

    p = cli.ArgumentParser(prog="python -m experiments.compare", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--demos", nargs="+", default=None,
                   help="MCAP / rosbag2 / .mat files (default: the study's human_data_1000.mat)")
    p.add_argument("--demo-replay", default="hrse", help="jaxnav.replay.demos preset: hrse | mixed | nair")
    p.add_argument("--bc-weight", type=float, default=0.0,
                   help="Q-filtered behaviour cloning weight for the demo run (the study: 0)")
    p.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULTS["seeds"]))
    p.add_argument("--steps", type=int, default=DEFAULTS["steps"], help="env transitions per run")
    p.add_argument("--num-envs", type=int, default=DEFAULTS["num_envs"])
    p.add_argument("--chunk-steps", type=int, default=DEFAULTS["chunk_steps"],
                   help="vector env steps per jitted chunk (one point of the curves)")
    from experiments.corridor import navigation_envs
    p.add_argument("--env", choices=navigation_envs(), default="corridor", help="a navigation env (default corridor)")
    p.add_argument("--world", default=None, metavar="FILE", help="a study world name or an MJCF file (default: the env's)")
    p.add_argument("--robot", default=None, metavar="NAME", help="robot model, e.g. burger (default: the env's)")
    p.add_argument("--episode-length", type=int, default=None,
                   help="steps per training episode (default: the task's, 500 for the study's worlds)")
    p.add_argument("--hidden", type=int, default=None,
                   help="width of every hidden layer (default 64; the study: 500)")
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--lr", type=float, default=DEFAULTS["lr"], help="Adam lr, actor and critic (the study: 1e-4)")
    p.add_argument("--updates-per-step", type=int, default=None,
                   help="updates per 5 vector steps (default --num-envs: the study's one update per "
                        "5 transitions)")
    p.add_argument("--smooth", type=int, default=10, help="chunks in the moving average")
    p.add_argument("--final-frac", type=float, default=0.2,
                   help="share of the last chunks that defines plain DDPG's final reward")
    p.add_argument("--metric", choices=["step_reward", "ep_return"], default="step_reward")
    p.add_argument("--out", default=None)
    cli.brief_help(p, argv, ("demos", "demo_replay", "seeds", "steps", "num_envs", "env", "out"), __doc__)
    return p.parse_args(argv)


def agent_config(args):
    from jaxnav import agents
    kw = dict(AGENT)
    if args.hidden is not None:
        kw.update(actor_hidden=(args.hidden,) * 3, critic_hidden=(args.hidden,) * 2,
                  critic_branch=args.hidden)
    if args.batch_size is not None:
        kw["batch_size"] = args.batch_size
    kw["buffer_size"] = max(min(1_000_000, args.steps), kw["batch_size"], args.num_envs,
                            agents.make_config("ddpg", "hrse").learning_starts)
    kw.update(actor_lr=args.lr, critic_lr=args.lr,
              updates_per_step=args.updates_per_step or args.num_envs)
    return agents.make_config("ddpg", "hrse", **kw)


def run_method(env, acfg, tcfg, seeds, num_chunks, demos=None, demo_cfg=None, label="", log=print):
    """All seeds of one method as one vmapped chunk function (`jaxnav.trainer.run_seeds`).
    Returns per-seed lists of per-chunk rows, compile seconds, chunk seconds, the row columns."""
    import numpy as np

    from jaxnav import trainer

    def report(ci, n, rows, seconds):
        if ci % max(1, n // 10) == 0 or ci == n - 1:
            sr = np.mean([r["step_reward"] for r in rows])
            q = np.nanmean([r["q_mean"] for r in rows])
            log(f"  {label:>12s} chunk {ci + 1:>3d}/{n} {rows[0]['env_steps']:>8,d} steps  "
                f"reward/step {sr:8.2f}  Q {q:8.2f}  ({seconds:.0f} s)")

    log(f"  {label:>12s} compiling (first call) ...")
    res = trainer.run_seeds(env, tcfg, acfg, list(seeds), demos=demos, demo_cfg=demo_cfg,
                            num_chunks=num_chunks, label=label, on_chunk=report)
    log(f"  {label:>12s} compiled in {res.compile_s:.1f} s, {len(seeds)} seeds in {res.chunks_s:.0f} s")
    return res.rows, res.compile_s, res.chunks_s, res.columns


def smooth(x, k):
    import numpy as np
    x = np.asarray(x, float)
    out = np.empty_like(x)
    for i in range(len(x)):
        w = x[max(0, i - k + 1): i + 1]
        w = w[np.isfinite(w)]
        out[i] = w.mean() if len(w) else np.nan
    return out


def first_reach(steps, curve, target):
    import numpy as np
    hit = np.nonzero(np.asarray(curve) >= target)[0]
    return int(steps[hit[0]]) if len(hit) else None


def steps_to_reward(steps, plain, human, final_frac):
    """Per-seed target (plain DDPG's final smoothed reward) and each method's
    first step reaching it; ratio human / plain. Also: human's steps over plain
    DDPG's whole budget (the study's wording), and the same ratio for plain
    DDPG's peak smoothed reward (a target that does not reward a late collapse)."""
    import numpy as np
    k = max(1, int(round(final_frac * len(plain))))
    target = float(np.nanmean(plain[-k:]))
    sp, sh = first_reach(steps, plain, target), first_reach(steps, human, target)
    ratio = (sh / sp) if (sp and sh is not None) else None
    peak = float(np.nanmax(plain))
    pp, ph = first_reach(steps, plain, peak), first_reach(steps, human, peak)
    return {"target": target, "steps_plain": sp, "steps_human": sh, "ratio": ratio,
            "ratio_of_budget": (sh / float(steps[-1])) if sh is not None else None,
            "peak_target": peak, "peak_steps_plain": pp, "peak_steps_human": ph,
            "peak_ratio": (ph / pp) if (pp and ph is not None) else None,
            "resolution_steps": int(steps[0])}


def plot(path, steps, curves, metric, title, ratio_text):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for i, (name, c) in enumerate(curves.items()):
        color = ("tab:blue", "tab:orange")[i] if i < 2 else f"C{i}"  # plain, then with human data
        for j, key in enumerate(("reward", "q")):
            y = np.asarray(c[key])  # [seeds, chunks]
            m = np.nanmean(y, 0)
            ax[j].plot(steps, m, color=color, label=f"{name} (mean of {y.shape[0]} seeds; band: min-max)")
            ax[j].fill_between(steps, np.nanmin(y, 0), np.nanmax(y, 0), color=color, alpha=0.2, lw=0)
    ax[0].set_ylabel(("mean reward per step" if metric == "step_reward" else "mean reward per episode")
                     + " (smoothed)")
    ax[0].set_title("reward (cf. the study's figures 6 / 7)", fontsize=9)
    ax[1].set_title("Q value", fontsize=9)
    ax[1].set_ylabel("mean Q of sampled batches (smoothed;\nprioritized: importance-weighted)")
    for a in ax:
        a.set_xlabel("training env steps")
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{title}\n{ratio_text}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    args = parse_args(argv)
    from jaxnav import cli
    cli.check(args, positive=("steps", "num_envs", "chunk_steps", "episode_length", "hidden", "batch_size",
                              "lr", "updates_per_step", "smooth", "final_frac"), out_dir="out", files=("demos",))
    env_over = cli.env_overrides(args.env, world=args.world, robot=args.robot)
    import numpy as np

    import jaxnav
    from jaxnav import trainer
    from jaxnav.demos import load
    from jaxnav.replay import demos as demo_replay

    if len(args.seeds) < 1 or args.steps <= 0 or args.num_envs <= 0 or args.chunk_steps <= 0:
        raise ValueError("need >= 1 seed and positive --steps, --num-envs, --chunk-steps")
    if len(set(args.seeds)) != len(args.seeds):
        raise ValueError(f"--seeds repeats a seed: {args.seeds}")
    acfg = agent_config(args)
    if args.bc_weight:
        acfg_h = dataclasses.replace(acfg, bc_weight=args.bc_weight).validate()
    else:
        acfg_h = acfg
    dcfg = demo_replay.make_config(args.demo_replay)
    paths = args.demos or [default_demo_path()]
    for pth in paths:
        if not os.path.exists(pth):
            raise ValueError(f"demonstration file {pth} not found"
                             + ("" if args.demos else " (set JAXNAV_HUMAN_DATA or pass --demos)"))
    out = args.out or os.path.join("runs", f"compare-{args.env}")
    n = args.num_envs
    chunk_iters = max(1, args.chunk_steps // acfg.update_every)
    steps_per_chunk = chunk_iters * acfg.update_every * n
    num_chunks = max(1, math.ceil(args.steps / steps_per_chunk))
    tcfg = trainer.TrainConfig(algo="ddpg", preset="hrse", num_envs=n,
                               total_steps=num_chunks * steps_per_chunk,
                               episode_length=args.episode_length, chunk_steps=args.chunk_steps)
    trainer.check_configs(tcfg, acfg)

    t_all = time.perf_counter()
    env = jaxnav.make(args.env, **env_over)
    demos = load(paths, env)
    names = env.outcomes.names
    print(f"compare on {args.env}: {demos.count} demonstration transitions from {', '.join(paths)}; "
          f"seeds {args.seeds}, {num_chunks} chunks x {steps_per_chunk:,d} = "
          f"{num_chunks * steps_per_chunk:,d} env steps per run, {n} envs, demo replay "
          f"{args.demo_replay}")
    rows, timing = {}, {}
    for name, d, cfg_a in (("DDPG", None, acfg), ("DDPG + human experience", demos, acfg_h)):
        r, c_s, t_s, fields = run_method(env, cfg_a, tcfg, args.seeds, num_chunks,
                                         demos=d, demo_cfg=dcfg if d is not None else None,
                                         label="DDPG" if d is None else "DDPG+human")
        rows[name] = r
        timing[name] = {"compile_s": round(c_s, 1), "chunks_s": round(t_s, 1)}

    os.makedirs(out, exist_ok=True)
    steps = np.array([r["env_steps"] for r in rows["DDPG"][0]])
    curves, per_seed = {}, []
    for name, rs in rows.items():
        curves[name] = {
            "reward": [smooth([r[args.metric] for r in seed_rows], args.smooth) for seed_rows in rs],
            "q": [smooth([r["q_mean"] for r in seed_rows], args.smooth) for seed_rows in rs]}
    for i, s in enumerate(args.seeds):
        res = steps_to_reward(steps, curves["DDPG"]["reward"][i],
                              curves["DDPG + human experience"]["reward"][i], args.final_frac)
        res["seed"] = s
        per_seed.append(res)
    ratios = [p["ratio"] for p in per_seed if p["ratio"] is not None]
    unreached = sum(p["steps_human"] is None for p in per_seed)
    summary_ratio = {
        "per_seed": [p["ratio"] for p in per_seed], "n_reached": len(ratios),
        "n_not_reached": unreached,
        "median": float(np.median(ratios)) if ratios else None,
        "mean": float(np.mean(ratios)) if ratios else None,
        "min": float(np.min(ratios)) if ratios else None,
        "max": float(np.max(ratios)) if ratios else None,
        "std": float(np.std(ratios, ddof=1)) if len(ratios) > 1 else None,
        # a seed that never reached the target counts as an infinitely large ratio
        "median_all_seeds": float(np.median([p["ratio"] if p["ratio"] is not None else np.inf
                                             for p in per_seed])),
    }
    peaks = [p["peak_ratio"] for p in per_seed if p["peak_ratio"] is not None]
    summary_ratio["peak"] = {"per_seed": [p["peak_ratio"] for p in per_seed],
                             "median": float(np.median(peaks)) if peaks else None,
                             "min": float(np.min(peaks)) if peaks else None,
                             "max": float(np.max(peaks)) if peaks else None,
                             "n_not_reached": sum(p["peak_steps_human"] is None for p in per_seed)}
    if ratios:
        rt = (f"steps to plain DDPG's final reward, human / plain: median {100 * summary_ratio['median']:.0f} % "
              f"(range {100 * summary_ratio['min']:.0f}-{100 * summary_ratio['max']:.0f} %, "
              f"{len(ratios)}/{len(per_seed)} seeds)")
    else:
        rt = "DDPG + human experience never reached plain DDPG's final reward"
    if unreached and ratios:
        rt += (f"; {unreached} seed(s) not reached (median over all seeds, those as inf: "
               f"{100 * summary_ratio['median_all_seeds']:.0f} %)")
    pk = summary_ratio["peak"]
    rt += (f"\nto plain DDPG's peak reward: " + (
        f"median {100 * pk['median']:.0f} % (range {100 * pk['min']:.0f}-{100 * pk['max']:.0f} %)"
        if peaks else "never reached") + (f", {pk['n_not_reached']} seed(s) not reached"
                                          if pk["n_not_reached"] and peaks else "")
           + f"; resolution {int(steps[0]):,d} steps")
    title = (f"{args.env}: DDPG vs DDPG + {demos.count} demo transitions ({args.demo_replay} replay), "
             f"{len(args.seeds)} seeds x {n} envs")
    fig_path = os.path.join(out, "compare.png")
    plot(fig_path, steps, curves, args.metric, title, rt)

    with open(os.path.join(out, "curves.csv"), "w", newline="") as f:
        # the demo run's columns (a superset: demo_frac)
        w = csv.DictWriter(f, ["method", "seed"] + fields)
        w.writeheader()
        for name, rs in rows.items():
            for s, seed_rows in zip(args.seeds, rs):
                for r in seed_rows:
                    w.writerow({"method": name, "seed": s, **{k: r.get(k, "") for k in fields}})

    def final(name, key):
        k = max(1, int(round(args.final_frac * len(steps))))
        vals = [[r[key] for r in seed_rows[-k:] if math.isfinite(r[key])] for seed_rows in rows[name]]
        return [float(np.mean(v)) if v else None for v in vals]

    wall = time.perf_counter() - t_all
    summary = {
        "env": args.env, "seeds": args.seeds, "num_envs": n, "env_steps_per_run": int(steps[-1]),
        "chunks": num_chunks, "steps_per_chunk": steps_per_chunk, "metric": args.metric,
        "smooth_chunks": args.smooth, "final_frac": args.final_frac,
        "demos": {"paths": paths, "transitions": demos.count}, "outcomes": list(names),
        "demo_replay": dataclasses.asdict(dcfg), "bc_weight": args.bc_weight,
        "agent_config": dataclasses.asdict(acfg),
        "steps_to_reward": {"per_seed": per_seed, "ratio": summary_ratio},
        # area under the learning curve: mean reward per step over the whole run, per seed
        "run_mean_step_reward": {name: [float(np.mean([r["step_reward"] for r in seed_rows]))
                                        for seed_rows in rs] for name, rs in rows.items()},
        # steps that raised each outcome event over the runs (collisions, arrivals), per seed
        "run_events": {name: {o: [int(sum(r[f"{o}_events"] for r in seed_rows)) for seed_rows in rs]
                              for o in env.outcomes.event_names} for name, rs in rows.items()},
        "final": {name: {"step_reward": final(name, "step_reward"), "ep_return": final(name, "ep_return"),
                         **{f"{o}_rate": final(name, f"{o}_rate") for o in names}, "q_mean": final(name, "q_mean")}
                  for name in rows},
        "wall_s": {"total": round(wall, 1), **timing}, "figure": fig_path,
    }
    with open(os.path.join(out, "compare.json"), "w") as f:
        json.dump(summary, f, indent=1)
    print(rt)
    for name in rows:
        fr = summary["final"][name]
        nm = lambda v: float(np.mean([x for x in v if x is not None])) if any(
            x is not None for x in v) else float("nan")
        rates = ", ".join(f"{o} {nm(fr[f'{o}_rate']):.2f}" for o in names)
        print(f"  {name}: final reward/step {nm(fr['step_reward']):.2f} "
              f"(seeds {', '.join(f'{x:.2f}' for x in fr['step_reward'])}), episodes: {rates}")
    print(f"wrote {fig_path}, curves.csv, compare.json in {wall:.0f} s")
    return summary


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
