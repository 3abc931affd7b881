"""Time to solve the corridor (or the maze) over seeds, with and without the study's human data.

    python -m experiments.solve                       # corridor, seeds 0-4, with and without human data
    python -m experiments.solve --env maze --seeds 0 1 2 3 4
    python -m experiments.solve --no-demos --seeds 0 1

Runs the env's recipe (`experiments.recipes`, as experiments.corridor does: 512 robots, 1000-step
training episodes, in-training evaluation on the 20 fixed missions of each seed every
--eval-every chunks) for every seed side by side as one vmapped, jitted chunk function
(`jaxnav.trainer.run_seeds`: one compile per method), until every seed has solved (20/20
missions, no collision) or the step budget ends. The time to solve of a seed is the env steps
of its first all-success evaluation; with all seeds sharing the machine its wall-clock is
that of the whole batch, so the single-seed wall-clock comes from `python -m
experiments.corridor --seed S` (summary.json's time_to_solve), and here the comparison is
in env steps (the same recipe steps at the same speed with and without demonstrations).
The demonstrations go into mixed replay (--demo-fraction of every batch, 1-step returns), or the
replay --demo-replay names (hrse: the study's prioritized buffer; its 1-step samples step the
recipe's n-step returns down to 1 for both methods, as experiments.corridor does).
--algo / --preset / --set / --restart-after train another learner than the recipe, e.g. the
study's DDPG on the parallel preset: the method names follow the algorithm ("DDPG", "DDPG + human
data").

Writes into --out (default runs/compare-<env>, where --compare writes): solve.json,
solve_curves.png (mean reward per episode and mean Q against env steps, with and without human
data, mean and band over seeds, like the study's figures 6 and 7), solve_eval.png
(evaluation success against env steps and wall-clock, every seed) and solve_curves.csv.
"""
from __future__ import annotations

import argparse
import dataclasses
import csv
import json
import os
import time


def parse_args(argv=None):
    from jaxnav import cli
    p = cli.ArgumentParser(prog="python -m experiments.solve", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    from experiments.corridor import navigation_envs
    p.add_argument("--env", choices=navigation_envs(), default="corridor", help="a navigation env (default corridor)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--steps", type=int, default=None, help="env steps per seed (default: experiments.corridor's)")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--eval-every", type=int, default=1,
                   help="chunks between evaluations (default 1, as experiments.corridor; the learner passes "
                        "through solving policies: seed 0 solved at 0.15M evaluated every chunk, at 0.69M "
                        "every 2 chunks)")
    p.add_argument("--demos", nargs="+", default=None,
                   help="demonstrations (default: the study's human_data_1000.mat)")
    p.add_argument("--no-demos", action="store_true", help="only the run without demonstrations")
    p.add_argument("--only-demos", action="store_true", help="only the run with demonstrations")
    p.add_argument("--demo-fraction", type=float, default=0.25,
                   help="mixed replay: share of every batch from the demonstrations")
    p.add_argument("--demo-replay", default="mixed",
                   help="jaxnav.replay.demos preset: mixed (default) | nair | hrse (the study's prioritized buffer)")
    p.add_argument("--bc-weight", type=float, default=None,
                   help="Q-filtered behaviour cloning weight of the run with human data (default 0)")
    p.add_argument("--algo", choices=["ddpg", "td3"], default=None,
                   help="learner (default: experiments.corridor's recipe for --env)")
    p.add_argument("--preset", default=None,
                   help="agent preset (default: the recipe's; parallel_nstep with another --algo)")
    cli.add_agent_set(p, "batch_size=512 actor_lr=1e-3")
    p.add_argument("--restart-after", type=int, default=None, metavar="N",
                   help="restart a learner after N evaluations without a goal (default: the recipe's)")
    p.add_argument("--smooth", type=int, default=4, help="chunks in the moving average of the curves")
    p.add_argument("--merge", nargs="+", default=None, metavar="DIR",
                   help="no training: combine the outputs of runs written to these directories (e.g. a "
                        "--no-demos and an --only-demos run done side by side) into --out")
    p.add_argument("--from-runs", nargs="+", default=None, metavar="RUN_DIR",
                   help="no training: the time to solve and figures from `python -m experiments.corridor` run "
                        "directories (metrics.csv + summary.json; one seed each, with or without --demos)")
    p.add_argument("--out", default=None)
    cli.brief_help(p, argv, ("env", "seeds", "steps", "num_envs", "demos", "no_demos", "only_demos", "algo",
                              "preset", "merge", "out"), __doc__)
    args = p.parse_args(argv)
    cli.check(args, positive=("steps", "num_envs", "eval_every", "smooth"),
              nonnegative=("bc_weight", "restart_after"), out_dir="out",
              files=("demos", "from_runs", "merge"))
    from jaxnav.replay import demos as demo_replay
    if args.demo_replay not in demo_replay.PRESETS:
        raise cli.UsageError(f"--demo-replay {args.demo_replay}: use one of {', '.join(sorted(demo_replay.PRESETS))}")
    if not 0 <= args.demo_fraction <= 1:
        raise cli.UsageError(f"--demo-fraction {args.demo_fraction}: must be in [0, 1]")
    if not args.seeds or len(set(args.seeds)) != len(args.seeds):
        raise cli.UsageError(f"--seeds {' '.join(map(str, args.seeds))}: need one or more distinct seeds")
    if args.no_demos and args.only_demos:
        raise cli.UsageError("--no-demos and --only-demos exclude each other; give one")
    for flag, given in (("--from-runs", args.from_runs), ("--merge", args.merge)):
        if given and not args.out:
            raise cli.UsageError(f"{flag} needs --out DIR (where the combined outputs go)")
    for flag, dirs, need in (("--merge", args.merge, ("solve.json", "solve_curves.csv")),
                             ("--from-runs", args.from_runs, ("metrics.csv",))):
        for d in dirs or ():
            missing = [f for f in need if not os.path.isfile(os.path.join(d, f))]
            if missing:
                raise cli.UsageError(f"{flag} {d}: no {', '.join(missing)} there; give a directory "
                                     f"written by " + ("python -m experiments.solve" if flag == "--merge"
                                                       else "python -m experiments.corridor"))
    return args


HUMAN = " + human data"


def method_names(algo: str):
    """The two methods' names: the algorithm alone, and with the human data ("DDPG + human data")."""
    return algo.upper(), algo.upper() + HUMAN


def _pair(names):
    """(plain, with human data) among a summary's or runs' method names."""
    human = [n for n in names if n.endswith(HUMAN)]
    plain = [n for n in names if not n.endswith(HUMAN)]
    return (plain[0] if plain else None), (human[0] if human else None)


def _title(summary, names, seeds) -> str:
    """The figures' title: env, learner (from the method names), preset, robots, seeds."""
    plain, human = _pair(names)
    return (f"{summary['env']}: {plain or human[:-len(HUMAN)]} ({summary['preset']}, "
            f"{summary['num_envs']} robots) seeds {seeds}")


def _median_range(xs):
    """median / min / max over the seeds that solved, and `median_all_seeds`: the median over every
    seed with an unsolved one counted as the slowest (None when that median is an unsolved seed)."""
    import numpy as np
    every = [float("inf") if x is None else float(x) for x in xs]
    xs = [x for x in xs if x is not None]
    if not xs:
        return None
    m_all = float(np.median(every))
    return {"median": float(np.median(xs)), "min": float(np.min(xs)), "max": float(np.max(xs)),
            "median_all_seeds": m_all if np.isfinite(m_all) else None}


def plot_eval(path, runs, title):
    """Evaluation success (missions reached of 20) against env steps and wall-clock, every seed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for name, rec in runs.items():
        color = "tab:orange" if name.endswith(HUMAN) else "tab:blue"
        for j, seed_rows in enumerate(rec["rows"]):
            ev = [r for r in seed_rows if "eval_missions" in r]
            if not ev:
                continue
            kw = dict(color=color, alpha=0.8, lw=1.2, label=name if j == 0 else None)
            ax[0].plot([r["env_steps"] for r in ev], [r["eval_success"] for r in ev], **kw)
            ax[1].plot([r["eval_elapsed_s"] for r in ev], [r["eval_success"] for r in ev], **kw)
    ax[0].set_xlabel("training env steps (per seed)")
    ax[1].set_xlabel("wall-clock s since the run started (compile included)")
    for a in ax:
        a.set_ylabel("evaluation: missions reached (of 20)")
        a.axhline(20, color="k", lw=0.6, ls=":")
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _read_rows(path):
    """solve_curves.csv back into {method: [per-seed rows]} with numbers as numbers."""
    runs = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                if k == "method" or v == "":
                    if k == "method":
                        row[k] = v
                    continue
                row[k] = _number_or_text(v)
            seeds = runs.setdefault(row.pop("method"), {})
            seeds.setdefault(int(row.pop("seed")), []).append(row)
    return {m: [seeds[s] for s in sorted(seeds)] for m, seeds in runs.items()}


def write_outputs(out, summary, runs, smooth_k, title):
    """solve.json, solve_curves.csv, solve_eval.png and solve_curves.png from per-method runs."""
    import numpy as np

    from experiments import compare
    if len(runs) == 2:
        plain, human = _pair(runs)
        a, b = (summary[n]["time_to_solve_env_steps"] for n in (plain, human))
        ratios = [y / x for x, y in zip(a, b) if x and y]
        summary["ratio_human_over_plain"] = {"per_seed": [y / x if x and y else None for x, y in zip(a, b)],
                                             **(_median_range(ratios) or {})}
        ma, mb = summary[plain]["env_steps"], summary[human]["env_steps"]
        summary["ratio_of_medians"] = mb["median"] / ma["median"] if ma and mb else None
        summary["ratio_of_medians_all_seeds"] = (mb["median_all_seeds"] / ma["median_all_seeds"]
                                                 if ma and mb and ma["median_all_seeds"] and mb["median_all_seeds"]
                                                 else None)
    with open(os.path.join(out, "solve.json"), "w") as f:
        json.dump(summary, f, indent=1)
    fields = ["method", "seed"] + sorted({k for rec in runs.values() for rs in rec["rows"] for r in rs for k in r})
    with open(os.path.join(out, "solve_curves.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fields, extrasaction="ignore")
        w.writeheader()
        for name, rec in runs.items():
            for s, seed_rows in zip(summary["seeds"], rec["rows"]):
                for r in seed_rows:
                    w.writerow({"method": name, "seed": s, **{k: r.get(k, "") for k in fields[2:]}})
    plot_eval(os.path.join(out, "solve_eval.png"), runs, title + ": in-training evaluation on 20 fixed missions")
    # reward / Q curves over the longest run (same chunk size everywhere); a run that stopped at its
    # solve ends there (NaN after)
    longest = max((r for rec in runs.values() for r in rec["rows"]), key=len)
    n = len(longest)
    steps_axis = np.array([r["env_steps"] for r in longest])

    def curve(seed_rows, key):
        y = compare.smooth([r.get(key, np.nan) for r in seed_rows], smooth_k)
        return np.concatenate([y, np.full(n - len(y), np.nan)])

    curves = {name: {"reward": [curve(rs, "ep_return") for rs in rec["rows"]],
                     "q": [curve(rs, "q_mean") for rs in rec["rows"]]} for name, rec in runs.items()}
    def med(name):
        m = summary[name]["env_steps"]
        if not m:
            return "-"
        every = f"{m['median_all_seeds'] / 1e6:.2f}M" if m["median_all_seeds"] else "not solved"
        return f"{m['median'] / 1e6:.2f}M over the solved, {every} over all seeds"

    rt = "; ".join(f"{name}: solved {summary[name]['solved']}/{len(summary['seeds'])} seeds, median "
                   + med(name) + " (env steps to 20/20)" for name in runs)
    compare.plot(os.path.join(out, "solve_curves.png"), steps_axis, curves, "ep_return", title,
                 rt.replace("; ", "\n"))  # one line per method: a long line runs off the figure
    return rt


def merge(args):
    os.makedirs(args.out, exist_ok=True)
    summary, runs = None, {}
    for d in args.merge:
        with open(os.path.join(d, "solve.json")) as f:
            part = json.load(f)
        rows = _read_rows(os.path.join(d, "solve_curves.csv"))
        names = [n for n in rows if isinstance(part.get(n), dict)]  # the methods this directory ran
        if summary is None:
            summary = {k: v for k, v in part.items() if k not in names}
            summary["load_average"] = {}
        elif part["seeds"] != summary["seeds"]:
            raise ValueError(f"{d} ran seeds {part['seeds']}, the first directory {summary['seeds']}")
        for name in names:
            summary[name] = part[name]
            runs[name] = {"rows": rows[name]}
            summary["load_average"][name] = part["load_average"]
    title = _title(summary, runs, summary["seeds"])
    rt = write_outputs(args.out, summary, runs, args.smooth, title)
    print(rt)
    print(f"wrote {args.out}/solve.json, solve_eval.png, solve_curves.png, solve_curves.csv")
    return summary


def from_runs(args):
    """Group experiments.corridor runs by method (demos or not) and write the same outputs."""
    os.makedirs(args.out, exist_ok=True)
    by = {}
    for d in args.from_runs:
        rows = _read_rows_csv(os.path.join(d, "metrics.csv"))
        if os.path.exists(os.path.join(d, "summary.json")):
            with open(os.path.join(d, "summary.json")) as f:
                sm = json.load(f)
        else:  # a run stopped before its end (budget or killed): what its checkpoint and rows say
            from jaxnav import trainer
            meta = trainer.read_meta(os.path.join(d, trainer.CHECKPOINT))
            tc = meta["train_config"]
            ev = [r for r in rows if "eval_missions" in r]
            last = ev[-1] if ev else {}
            solved = [r for r in ev if r.get("eval_success") == r["eval_missions"]]
            sm = {"env": meta.get("env"), "seed": tc["seed"], "num_envs": tc["num_envs"], "preset": tc["preset"],
                  "demos": meta.get("demo_config"), "stopped_early": True,
                  "time_to_solve": ({"env_steps": int(solved[0]["env_steps"]), "wall_s": solved[0]["eval_elapsed_s"]}
                                    if solved else None),
                  "eval": {k: int(last.get(f"eval_{k}", 0)) for k in ("success", "collision", "timeout")},
                  "env_steps": int(rows[-1]["env_steps"]) if rows else 0}
        plain, human = method_names(sm.get("algo") or "td3")  # summaries before the algo key: TD3
        name = human if sm.get("demos") else plain
        by.setdefault(name, []).append((sm, rows))
    seeds = sorted({sm["seed"] for recs in by.values() for sm, _ in recs})
    first = next(iter(by.values()))[0][0]
    summary = {"env": first["env"], "seeds": seeds, "num_envs": first["num_envs"], "preset": first["preset"],
               "source": "python -m experiments.corridor runs, one seed at a time", "runs": list(args.from_runs)}
    runs = {}
    for name, recs in by.items():
        recs = sorted(recs, key=lambda x: x[0]["seed"])
        tts = [sm.get("time_to_solve") for sm, _ in recs]
        st = [t["env_steps"] if t else None for t in tts]
        wall = [t["wall_s"] if t else None for t in tts]
        summary[name] = {"seeds": [sm["seed"] for sm, _ in recs], "time_to_solve_env_steps": st,
                         "time_to_solve_wall_s": wall, "solved": sum(x is not None for x in st),
                         "env_steps": _median_range(st), "wall_s": _median_range(wall),
                         "final_eval": [{k: sm["eval"][k] for k in ("success", "collision", "timeout")}
                                        for sm, _ in recs],
                         "env_steps_run": [sm.get("env_steps") for sm, _ in recs],
                         "stopped_early": [bool(sm.get("stopped_early")) for sm, _ in recs],
                         "load_average": [sm.get("load_average") for sm, _ in recs]}
        runs[name] = {"rows": [rows for _, rows in recs]}
    plain, human = _pair(runs)
    if len(runs) > 2 or (len(runs) == 2 and not (plain and human)):
        raise ValueError(f"the runs mix learners ({', '.join(sorted(runs))}); give one learner's runs")
    if len(runs) == 2 and summary[plain]["seeds"] != summary[human]["seeds"]:
        raise ValueError(f"the runs with and without demos cover different seeds: {summary[plain]['seeds']} vs "
                         f"{summary[human]['seeds']}")
    title = _title(summary, runs, seeds)
    rt = write_outputs(args.out, summary, runs, args.smooth, title)
    if len(runs) == 2:
        wa, wb = summary[plain]["wall_s"], summary[human]["wall_s"]
        summary["ratio_of_median_wall_s"] = wb["median"] / wa["median"] if wa and wb else None
        summary["ratio_of_median_wall_s_all_seeds"] = (wb["median_all_seeds"] / wa["median_all_seeds"]
                                                       if wa and wb and wa["median_all_seeds"]
                                                       and wb["median_all_seeds"] else None)
        with open(os.path.join(args.out, "solve.json"), "w") as f:
            json.dump(summary, f, indent=1)
    print(rt)
    print(f"wrote {args.out}/solve.json, solve_eval.png, solve_curves.png, solve_curves.csv")
    return summary


def _number_or_text(v: str):
    """A CSV cell as a float, or as it is for a text column (mission_outcomes: one letter per mission)."""
    try:
        return float(v)
    except ValueError:
        return v


def _read_rows_csv(path):
    """A run's metrics.csv as rows with numbers (empty cells left out; text columns kept as text)."""
    with open(path) as f:
        return [{k: _number_or_text(v) for k, v in r.items() if v not in ("", None)} for r in csv.DictReader(f)]


def main(argv=None):
    args = parse_args(argv)
    if args.from_runs:
        if not args.out:
            raise ValueError("--from-runs needs --out")
        return from_runs(args)
    if args.merge:
        if not args.out:
            raise ValueError("--merge needs --out")
        return merge(args)

    import jaxnav
    from experiments import compare, corridor
    from jaxnav import agents, trainer
    from jaxnav.replay import demos as demo_replay

    if args.no_demos and args.only_demos:
        raise ValueError("--no-demos and --only-demos exclude each other")
    if len(set(args.seeds)) != len(args.seeds) or not args.seeds:
        raise ValueError(f"need one or more distinct seeds, got {args.seeds}")
    from jaxnav import cli
    recipe = corridor.default_learner(args.env)
    algo, preset, restart_after, use_recipe = corridor.choose_learner(args.env, args.algo, args.preset,
                                                                      restart_after=args.restart_after)
    over = cli.agent_overrides(algo, preset, args.agent_set)  # typed and checked, before any compile
    steps = args.steps or recipe.steps
    chunk = max(1, 50_000 // args.num_envs)
    tcfg = trainer.TrainConfig(algo=algo, preset=preset, num_envs=args.num_envs, total_steps=steps,
                               episode_length=recipe.episode_length, chunk_steps=chunk,
                               eval_every=args.eval_every, eval_missions=20, eval_steps=1000, until_solved=True,
                               restart_after=restart_after)
    acfg = agents.make_config(algo, preset, **over)
    trainer.check_configs(tcfg, acfg)
    dkw = {"demo_fraction": args.demo_fraction} if args.demo_replay == "mixed" else {}
    dcfg = demo_replay.make_config(args.demo_replay, **dkw)  # ValueError on an unknown preset
    # the recipe's n_step steps down to 1 for such a replay (env_learner_overrides); any other learner is
    # refused here, before anything is built, rather than after its plain run
    if (not args.no_demos and not demo_replay.samples_n_step(dcfg.mode) and acfg.n_step > 1
            and not (use_recipe and "n_step" not in over)):
        raise cli.UsageError(f"--demo-replay {args.demo_replay} samples 1-step transitions; {preset}'s n_step is "
                             f"{acfg.n_step}: add --set n_step=1 (or --demo-replay mixed)")
    paths = args.demos or [compare.default_demo_path()]
    out = args.out or os.path.join("runs", f"compare-{args.env}")
    if not args.no_demos:
        for pth in paths:
            if not os.path.exists(pth):
                raise ValueError(f"demonstration file {pth} not found (pass --demos FILE, or --no-demos)")
    env = jaxnav.make(args.env, **recipe.env_overrides)  # the study's task: every evaluation
    if use_recipe:  # the default learner's angle input; the study's buffer's 1-step samples: n_step 1
        n_step = acfg.n_step
        acfg = dataclasses.replace(acfg, **corridor.env_learner_overrides(
            args.env, env, over, dcfg.mode if not args.no_demos else None, n_step))
        if acfg.n_step != n_step:
            print(f"n_step {n_step} -> {acfg.n_step} for both methods: --demo-replay {args.demo_replay} "
                  "samples 1-step transitions")
    acfg_h = dataclasses.replace(acfg, bc_weight=args.bc_weight).validate() if args.bc_weight else acfg
    train_over = dict(recipe.train_env_overrides)  # the recipe's training env, as experiments.corridor's
    train_env = jaxnav.make(args.env, **train_over) if train_over else env
    plain_name, human_name = method_names(algo)
    methods = []
    if not args.only_demos:
        methods.append((plain_name, None))
    if not args.no_demos:
        from jaxnav.demos import load
        methods.append((human_name, load(paths, env)))
    os.makedirs(out, exist_ok=True)
    runs = {}
    for name, demos in methods:
        t0 = time.perf_counter()
        progress_path = os.path.join(out, f"solve_progress_{'human' if demos is not None else 'plain'}.json")

        def report(ci, n, rows, seconds, name=name, progress_path=progress_path, t0=t0):
            ev = [r.get("eval_success") for r in rows]
            if ev[0] is not None:
                with open(progress_path, "a") as f:  # one line per evaluation: a killed run keeps its numbers
                    f.write(json.dumps({"method": name, "env_steps": rows[0]["env_steps"],
                                        "elapsed_s": rows[0]["eval_elapsed_s"], "load": os.getloadavg()[0],
                                        **{k: [r.get(f"eval_{k}") for r in rows]
                                           for k in ("success", "collision", "timeout")}}) + "\n")
                print(f"  {name:>16s} {rows[0]['env_steps']:>10,d} steps  eval success per seed {ev}  "
                      f"({time.perf_counter() - t0:.0f} s)", flush=True)

        res = trainer.run_seeds(train_env, tcfg, acfg if demos is None else acfg_h, args.seeds, demos=demos, eval_env=env,
                                demo_cfg=dcfg if demos is not None else None, label=name, on_chunk=report)
        wall = time.perf_counter() - t0
        tts = res.time_to_solve
        runs[name] = {"rows": res.rows, "time_to_solve": tts, "wall_s": round(wall, 1),
                      "compile_s": round(res.compile_s, 1),
                      "demos": None if demos is None else {"paths": paths, "transitions": demos.count}}
        print(f"{name}: time to solve (env steps) per seed "
              f"{[t['env_steps'] if t else None for t in tts]}; {wall:.0f} s", flush=True)

    summary = {"env": args.env, "seeds": args.seeds, "num_envs": args.num_envs, "budget_env_steps": steps,
               "eval_every_chunks": args.eval_every,
               "demo_replay": dataclasses.asdict(dcfg), "bc_weight": args.bc_weight or 0.0,
               "algo": algo, "agent_config": dataclasses.asdict(acfg),
               "train_config": dict(tcfg.__dict__), "preset": preset, "load_average": os.getloadavg()}
    for name, rec in runs.items():
        st = [t["env_steps"] if t else None for t in rec["time_to_solve"]]
        summary[name] = {"time_to_solve_env_steps": st, "solved": sum(x is not None for x in st),
                         "env_steps": _median_range(st), "wall_s_batch": rec["wall_s"],
                         "time_to_solve_wall_s_batch": [t["wall_s"] if t else None for t in rec["time_to_solve"]],
                         "compile_s": rec["compile_s"], "demos": rec["demos"],
                         "final_eval_success": [r[-1].get("eval_success") for r in rec["rows"]]}
    title = _title(summary, runs, args.seeds)
    rt = write_outputs(out, summary, runs, args.smooth, title)
    print(rt)
    print(f"wrote {out}/solve.json, solve_eval.png, solve_curves.png, solve_curves.csv")
    return summary


if __name__ == "__main__":
    from jaxnav import cli

    cli.run(main)
