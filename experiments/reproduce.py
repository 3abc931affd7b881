"""Reproduce every study with its own default command, beside the paper and a trivial baseline.

    python -m experiments.reproduce --quick                 # one seed per study (times: see the end)
    python -m experiments.reproduce                         # every study on its default seeds
    python -m experiments.reproduce --only corridor,biped   # some studies
    python -m experiments.reproduce --seeds 0 1 --out runs/two-seeds
    python -m experiments.reproduce --docs                  # rewrite the docs' tables (no training)
    python -m experiments.reproduce --docs --from runs/reproduce   # ... from a new report first

Each study runs as its own command in a subprocess (`python -m experiments.corridor --seed S --out
DIR/corridor/sS`, `experiments.biped`, `experiments.robotis --stage N`, `experiments.reward_shaping`,
each with its defaults), then its baselines (`python -m experiments.baselines`: random and scripted
policies, or the biped's constant actions, on the same test through the same evaluation code). The
numbers come from each run's summary.json. `--jobs N` studies run side by side (default 2: most
runs keep one core busy). Resumable: a study whose runs finished is kept, a killed
run continues with the rest (use another --out for other settings). One progress line per study;
each command's output goes to its folder's log.txt.

Writes DIR/report.md (per study: what the paper reports, what jaxnav measured as median and range
over seeds, the baselines, the command, the figures), DIR/results.json (per study and seed the
headline metrics; the jaxnav commit, jax / mujoco versions, CPU, cores, date), DIR/figures/ and
DIR/policies/: each solved navigation seed's policy (`python -m jaxnav.export`) for `jaxnav.policy.load`
and the ROS 2 node (docs/deploy.md).

--docs rewrites every block between `<!-- table: NAME -->` and `<!-- /table -->` in README.md and
docs/**/*.md from the committed docs/results/results.json, benchmarks/results/*.json and the study
pages' JSON (docs/biped/, docs/deploy/, docs/discrete/: experiments/docs_tables.py); with
--from DIR it first copies DIR's results.json and figures into docs/results/.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import datetime
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import threading
import time
from typing import Callable, Optional

from experiments.docs_tables import PAGE_TABLES, load as _load, table as _table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS_RESULTS = os.path.join("docs", "results")


def human_data() -> str:
    """The study's human tele-operation data: $JAXNAV_HUMAN_DATA, else $JAXNAV_SHARED's, else ../shared's."""
    shared = os.environ.get("JAXNAV_SHARED") or os.path.join(ROOT, "..", "shared")
    return os.path.normpath(os.environ.get("JAXNAV_HUMAN_DATA",
                                           os.path.join(shared, "data", "hrse", "human_data_1000.mat")))


# ----------------------------------------------------------------------------- the studies
@dataclasses.dataclass(frozen=True)
class Study:
    key: str
    title: str
    paper: str                    # what the paper reports, one sentence
    page: str                     # the docs page
    seeds: tuple[int, ...]        # the study's default seeds
    expected_s: float             # about how long one seed takes (per_seed) or the whole run (three seeds), with
                                  # its baselines, two studies at a time on an idle 2-core CPU (a --quick report)
    args: Callable                # (seeds, quick) -> the study command's arguments after `python -m`
    per_seed: bool = True         # one command per seed (--seed S) or one for all seeds (--seeds ...)
    baseline: Optional[str] = None  # experiments.baselines --study NAME
    figures: tuple[str, ...] = ()   # files of the (first seed's) run folder to show
    pair: Optional[str] = None      # the plain study this one is compared with (human data vs plain)


def _corridor(env: str, demos: bool):
    def args(seed, quick):
        a = ["experiments.corridor", "--seed", str(seed)]
        if env != "corridor":
            a += ["--env", env]
        if demos:
            a += ["--demos", human_data()]
        return a + ["--no-progress"]
    return args


STUDIES = (
    Study("corridor", "hrse corridor",
          "DDPG learns the corridor; with human data it reaches plain DDPG's reward in 20 % of the steps and has "
          "no collision on 20 random missions after 2.5 h of training",
          "docs/corridor.md", (0, 1, 2, 3, 4), 40, _corridor("corridor", False), baseline="corridor",
          figures=("reward_curve.png", "trajectories.png")),
    Study("corridor-human", "hrse corridor + human data", "(as above: 20 % of plain DDPG's steps)",
          "docs/corridor.md", (0, 1, 2, 3, 4), 65, _corridor("corridor", True), baseline="corridor",
          figures=("reward_curve.png", "trajectories.png"), pair="corridor"),
    Study("maze", "hrse maze",
          "with human data DDPG reaches plain DDPG's reward in 16 % of the steps; no collision on 20 random "
          "missions after under 2 h of training",
          "docs/corridor.md", (0, 1, 2, 3, 4), 70, _corridor("maze", False), baseline="maze",
          figures=("reward_curve.png", "trajectories.png")),
    Study("maze-human", "hrse maze + human data", "(as above: 16 % of plain DDPG's steps)",
          "docs/corridor.md", (0, 1, 2, 3, 4), 85, _corridor("maze", True), baseline="maze",
          figures=("reward_curve.png", "trajectories.png"), pair="maze"),
    Study("biped", "SARAH-like biped balance (with ankles)",
          "no test episode passes the bar (survive 3000 steps with reward > 30): best test reward 25.4, one of 5 "
          "episodes fell at 386 steps",
          "docs/biped.md", (0, 1, 2), 60,
          lambda seed, quick: ["experiments.biped", "--seeds", str(seed), "--no-progress", "--no-filmstrip"],
          baseline="biped", figures=("test_table.png", "episode.png", "reward_curve.png")),
    *(Study(f"robotis-stage{n}", f"ROBOTIS stage {n}, DQN",
            "per-episode reward and max-Q curves only (no success rate published); jaxnav's goal: "
            f"{95 if n < 3 else 90} % of missions reached",
            "docs/robotis.md", (0, 1, 2), {1: 90, 2: 95, 3: 100, 4: 95}[n],
            (lambda n: lambda seeds, quick: ["experiments.robotis", "--stage", str(n), "--seeds",
                                             *map(str, seeds), "--no-progress"])(n),
            per_seed=False, baseline=f"robotis-stage{n}", figures=("reward_curve.png", "q_curve.png", "trajectories.png"))
      for n in (1, 2, 3, 4)),
    Study("reward-shaping", "reward shaping, DQN / QR-DQN",
          "best positioning accuracy 87.3 % without and 74.5 % with the obstacle",
          "docs/reward-shaping.md", (0, 1, 2), 210,
          lambda seeds, quick: ["experiments.reward_shaping", "--seeds", *map(str, seeds), "--no-progress"],
          per_seed=False, baseline="reward-shaping", figures=("curves.png",)),
)
BY_KEY = {s.key: s for s in STUDIES}


# ----------------------------------------------------------------------------- headline metrics per seed
def seed_metrics(study: Study, summary: dict) -> dict:
    """summary.json -> {seed: headline metrics} (one summary holds one seed, or all of them)."""
    if study.key.startswith(("corridor", "maze")):
        ev, tts = summary["eval"], summary.get("time_to_solve")
        wall = summary.get("wall_s", {})
        return {str(summary["seed"]): {
            "solved": tts is not None, "env_steps_to_solve": tts and tts["env_steps"],
            "wall_s_to_solve": tts and tts["wall_s"], "eval_success": ev.get("success"),
            "eval_collision": ev.get("collision"), "eval_missions": ev["missions"], "eval_steps": summary.get("eval_steps"),
            "env_steps": summary["env_steps"],
            "wall_s": round((wall.get("train_and_compile") or 0) + (wall.get("eval") or 0), 1)}}
    if study.key == "biped":
        ev, wall = summary["eval"], summary.get("wall_s", {})
        return {str(summary["seed"]): {
            "survived": ev["survived"], "episodes": ev["episodes"], "mean_reward": round(ev["mean_reward"], 2),
            "solved": bool(ev["solved"]), "time_to_solve_s": summary.get("time_to_solve"),
            "env_steps": summary["env_steps"], "push_n": summary.get("push"), "wall_s": wall.get("total"),
            "ankles": bool(summary.get("env_config", {}).get("ankles", False)),
            "demos": (summary.get("demos") or {}).get("source")}}
    if study.key.startswith("robotis"):
        n = max(len(summary["per_seed"]), 1)
        return {str(p["seed"]): {"success_rate": p["success_rate"], "missions": p["missions"],
                                 "goals_per_episode": round(p["goals_per_episode"], 2),
                                 "collision_free": p["collision_free"],
                                 "env_steps": summary["env_steps_per_seed"],
                                 "wall_s": round(summary["wall_s"] / n, 1), "wall_s_all_seeds": round(summary["wall_s"], 1)}
                for p in summary["per_seed"]}
    if study.key == "reward-shaping":
        out = {}
        for algo, by_reward in summary["results"].items():
            for reward, by_scen in by_reward.items():
                for scen, r in by_scen.items():
                    for i, seed in enumerate(summary["seeds"]):
                        out.setdefault(str(seed), {})[f"{algo}/{reward}/{scen}"] = {
                            "accuracy": round(r["accuracy_per_seed"][i], 4),
                            "final_distance": round(r["final_distance"][i], 3)}
        n = max(len(summary["seeds"]), 1)
        for seed in out:
            out[seed]["wall_s"] = round(summary["wall_s"] / n, 1)
        return out
    raise KeyError(study.key)


# ----------------------------------------------------------------------------- running
def _fmt_s(s) -> str:
    return f"{s / 60:.1f} min" if s >= 90 else f"{s:.0f} s"


def _run(argv: list[str], folder: str, log_name: str = "log.txt") -> tuple[int, float]:
    """`python -m argv...` with its output in folder/log_name; (exit code, seconds)."""
    os.makedirs(folder, exist_ok=True)
    t0 = time.perf_counter()
    with open(os.path.join(folder, log_name), "w") as log:
        log.write("$ python -m " + " ".join(argv) + "\n")
        log.flush()
        rc = subprocess.call([sys.executable, "-m", *argv], stdout=log, stderr=subprocess.STDOUT, cwd=ROOT,
                             env=dict(os.environ, PYTHONUNBUFFERED="1"))
    return rc, time.perf_counter() - t0


def _command(argv: list[str], out: str) -> str:
    text = "python -m " + " ".join(argv) + f" --out {out}"
    return text.replace(human_data(), "../shared/data/hrse/human_data_1000.mat")


def short_command(command: str) -> str:
    """A study's command as a user types it: without the output folder and the log-only flags."""
    words = command.split()
    if "--out" in words:
        k = words.index("--out")
        words = words[:k] + words[k + 2:]
    return " ".join(w for w in words if w not in ("--no-progress", "--no-filmstrip"))


def run_study(study: Study, seeds, quick: bool, out: str, log=print, extra: tuple[str, ...] = ()) -> dict:
    """Run (or keep) every seed of `study`, then its baselines; the study's entry of results.json.
    `extra`: arguments appended to the study's command (--args)."""
    folder = os.path.join(out, study.key)
    entry = {"title": study.title, "paper": study.paper, "page": study.page, "seeds": list(seeds), "runs": {},
             "commands": [], "failed": []}
    jobs = ([(seed, os.path.join(folder, f"s{seed}"), study.args(seed, quick) + list(extra)) for seed in seeds]
            if study.per_seed else [(tuple(seeds), folder, study.args(list(seeds), quick) + list(extra))])
    todo = [j for j in jobs if not os.path.exists(os.path.join(j[1], "summary.json"))]
    # vmapped seeds share one compile: a run of fewer seeds takes a little less
    expected = expected_s(study, len(todo)) if study.per_seed else expected_s(study, len(seeds)) * bool(todo)
    log(f"{study.key}: seeds {list(seeds)}, {len(jobs) - len(todo)} of {len(jobs)} run(s) kept; expected about "
        f"{_fmt_s(expected)} ...")
    t0 = time.perf_counter()
    for seed, run_dir, argv in jobs:
        entry["commands"].append(_command(argv, run_dir))
        summary = os.path.join(run_dir, "summary.json")
        if not os.path.exists(summary):
            if os.path.isdir(run_dir):
                shutil.rmtree(run_dir)   # a killed run: start it afresh (a study's --out must be new)
            rc, _ = _run(argv + ["--out", run_dir], run_dir)
            if rc != 0 or not os.path.exists(summary):
                entry["failed"].append({"seed": seed, "exit_code": rc, "log": os.path.join(run_dir, "log.txt")})
                log(f"  {study.key} seed {seed}: exit code {rc}, see {os.path.join(run_dir, 'log.txt')}")
                continue
        with open(summary) as f:
            entry["runs"].update(seed_metrics(study, json.load(f)))
    entry["wall_s"] = round(time.perf_counter() - t0, 1)
    entry["policies"] = export_policies(study, jobs, entry, out, log)
    if study.baseline:
        entry["baselines"] = run_baselines(study, seeds, out, entry, log)
    entry["figures"] = copy_figures(study, jobs, out)
    log(f"{study.key}: {headline(study.key, entry)} ({_fmt_s(entry['wall_s'])})")
    return entry


def solved(study: Study, metrics: dict) -> bool:
    """Whether one seed's run reached its study's goal (a navigation policy worth deploying)."""
    if study.key.startswith(("corridor", "maze")):
        return bool(metrics.get("solved")) and metrics.get("eval_success") == metrics.get("eval_missions")
    if study.key.startswith("robotis"):
        from experiments.robotis import GOALS   # the stage's goal share (imported here: it loads jax)
        return metrics.get("success_rate", 0.0) >= GOALS[int(study.key[-1])]
    return False


CHECKPOINT = "checkpoint.npz"   # a training run's checkpoint (jaxnav.trainer.checkpoint.CHECKPOINT)


def export_policies(study: Study, jobs, entry: dict, out: str, log=print) -> dict:
    """Each solved navigation seed's policy as DIR/policies/<study>-s<seed>.npz (`python -m jaxnav.export`),
    for `jaxnav.policy.load` and the ROS 2 node (docs/deploy.md); {seed: path relative to DIR}."""
    if not study.key.startswith(("corridor", "maze", "robotis")):
        return {}
    run_dirs = ({str(seed): run_dir for seed, run_dir, _ in jobs} if study.per_seed else
                {str(seed): os.path.join(jobs[0][1], f"seed{seed}") for seed in jobs[0][0]})
    exported = {}
    for seed, metrics in sorted(entry["runs"].items()):
        run_dir = run_dirs.get(seed)
        # an imported summary (--import) comes without the run's checkpoint: nothing to export
        if not solved(study, metrics) or run_dir is None or not os.path.exists(os.path.join(run_dir, CHECKPOINT)):
            continue
        rel = os.path.join("policies", f"{study.key}-s{seed}.npz")
        if not os.path.exists(os.path.join(out, rel)):
            os.makedirs(os.path.join(out, "policies"), exist_ok=True)
            rc, _ = _run(["jaxnav.export", run_dir, "--out", os.path.join(out, rel)], os.path.join(out, "policies"),
                         f"{study.key}-s{seed}-log.txt")
            if rc != 0:
                log(f"  {study.key} seed {seed}: export failed (exit code {rc}), see "
                    f"{os.path.join(out, 'policies', f'{study.key}-s{seed}-log.txt')}")
                continue
        exported[seed] = rel
    return exported


def run_baselines(study: Study, seeds, out: str, entry: dict, log=print) -> Optional[dict]:
    """The study's baselines on the same test (experiments.baselines), kept across studies that share it."""
    path = os.path.join(out, "baselines", f"{study.baseline}-s{'-'.join(map(str, seeds))}.json")
    with _lock_for(path):   # studies side by side (--jobs) share a baseline file: it runs once
        return _baselines(study, seeds, path, entry, log)


_LOCKS: dict[str, threading.Lock] = {}


def _lock_for(path: str) -> threading.Lock:
    return _LOCKS.setdefault(os.path.abspath(path), threading.Lock())


def _baselines(study: Study, seeds, path: str, entry: dict, log) -> Optional[dict]:
    if not os.path.exists(path):
        argv = ["experiments.baselines", "--study", study.baseline, "--seeds", *map(str, seeds), "--out", path]
        runs = list(entry["runs"].values())
        if study.key.startswith(("corridor", "maze")) and runs:
            argv += ["--missions", str(runs[0]["eval_missions"]), "--eval-steps", str(runs[0]["eval_steps"])]
        if study.key.startswith("robotis") and runs:
            argv += ["--missions", str(runs[0]["missions"])]
        if study.key == "biped" and runs and runs[0].get("push_n") is not None:
            argv += ["--push", str(runs[0]["push_n"])]
        if study.key == "biped" and runs and runs[0].get("ankles"):
            argv += ["--ankles"]
        rc, dt = _run(argv, os.path.dirname(path), f"{study.baseline}-log.txt")
        if rc != 0:
            log(f"  {study.key} baselines: exit code {rc}, see {os.path.join(os.path.dirname(path), study.baseline + '-log.txt')}")
            return None
    with open(path) as f:
        return json.load(f)["baselines"]


def copy_figures(study: Study, jobs, out: str) -> list[str]:
    """The first run's figures as DIR/figures/<study>-<name> (paths relative to DIR)."""
    os.makedirs(os.path.join(out, "figures"), exist_ok=True)
    copied = []
    run_dir = jobs[0][1]
    for name in study.figures:
        src = os.path.join(run_dir, name)
        if os.path.exists(src):
            rel = os.path.join("figures", f"{study.key}-{name}")
            shutil.copyfile(src, os.path.join(out, rel))
            copied.append(rel)
    return copied


def place_imports(study: Study, paths: list[str], out: str) -> tuple[int, ...]:
    """Put earlier summary.json files where `run_study` keeps finished runs; the seeds they hold."""
    seeds = []
    for k, path in enumerate(paths):
        with open(path) as f:
            summary = json.load(f)
        held = [int(x) for x in seed_metrics(study, summary)]
        run_dir = os.path.join(out, study.key, f"s{held[0]}") if study.per_seed else os.path.join(out, study.key)
        os.makedirs(run_dir, exist_ok=True)
        shutil.copyfile(path, os.path.join(run_dir, "summary.json"))
        seeds += held
    return tuple(seeds)


def environment() -> dict:
    """What a result depends on besides the seed: the code, the libraries, the machine."""
    import importlib.metadata as md

    def version(pkg):
        try:
            return md.version(pkg)
        except md.PackageNotFoundError:
            return None
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                    capture_output=True, text=True).stdout.strip())
    except OSError:
        commit, dirty = None, None
    cpu = platform.processor() or None
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    return {"jaxnav_commit": commit or None, "uncommitted_changes": dirty, "jax": version("jax"),
            "jaxlib": version("jaxlib"), "mujoco": version("mujoco"), "python": platform.python_version(),
            "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "load_average_start": [round(x, 2) for x in os.getloadavg()]}


# ----------------------------------------------------------------------------- summaries
def med_range(values, fmt="{:g}") -> str:
    """'median (min-max)' of the values that are not None; '-' if none."""
    v = [x for x in values if x is not None]
    if not v:
        return "-"
    m = statistics.median(v)
    return fmt.format(m) if min(v) == max(v) else f"{fmt.format(m)} ({fmt.format(min(v))}-{fmt.format(max(v))})"


def _pct(x):
    return f"{100 * x:.0f} %"


def _k(x):
    return f"{x / 1e6:.2f}M"


def _of(k: int, n: int, verb: str) -> str:
    """'3/5 seeds reach', or for one seed 'reaches' / 'does not reach'."""
    if n == 1:
        return (verb + ("es" if verb.endswith(("ss", "ch")) else "s")) if k else f"does not {verb}"
    return f"{k}/{n} seeds {verb}"


def seeds_label(seeds) -> str:
    """'seed 0', 'seeds 0-4', 'seeds 0, 2'."""
    seeds = [int(x) for x in seeds]
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return "seeds " + ", ".join(map(str, seeds))


def headline(key: str, entry: dict) -> str:
    """jaxnav's result in one line: median (range) over seeds."""
    runs = list(entry.get("runs", {}).values())
    if not runs:
        return "no finished run"
    if key.startswith(("corridor", "maze")):
        solved = [r for r in runs if r["solved"]]
        text = (f"{_of(len(solved), len(runs), 'reach')} {runs[0]['eval_missions']}/{runs[0]['eval_missions']} "
                f"missions; env steps to that {med_range([r['env_steps_to_solve'] for r in solved], '{:,.0f}')}, "
                f"{med_range([r['wall_s_to_solve'] for r in solved], '{:.0f}')} s; final evaluation "
                f"{med_range([r['eval_success'] for r in runs], '{:.0f}')}/{runs[0]['eval_missions']} missions")
        return text
    if key == "biped":
        return (f"{_of(sum(r['solved'] for r in runs), len(runs), 'pass')} the study's test; survived "
                f"{med_range([r['survived'] for r in runs], '{:.0f}')}/{runs[0]['episodes']} episodes, test reward "
                f"{med_range([r['mean_reward'] for r in runs], '{:.1f}')}")
    if key.startswith("robotis"):
        return (f"missions reached {med_range([r['success_rate'] for r in runs], '{:.0%}')}"
                + (" over seeds" if len(runs) > 1 else ""))
    if key == "reward-shaping":
        cfgs = [k for k in runs[0] if "/" in k]
        best = max(cfgs, key=lambda c: statistics.median(r[c]["accuracy"] for r in runs))
        return (f"best configuration {best}: accuracy {med_range([r[best]['accuracy'] for r in runs], '{:.1%}')}")
    return ""


def ratio_line(entry: dict, plain: dict) -> Optional[str]:
    """Human data against plain: per seed, env steps to solve with / without."""
    ratios = []
    for seed, r in entry.get("runs", {}).items():
        p = plain.get("runs", {}).get(seed)
        if p and r["solved"] and p["solved"] and p["env_steps_to_solve"]:
            ratios.append(r["env_steps_to_solve"] / p["env_steps_to_solve"])
    if not ratios:
        return None
    return f"env steps to solve with / without human data: {med_range(ratios, '{:.2f}')}x over {len(ratios)} seed(s)"


def baseline_lines(key: str, baselines: Optional[dict]) -> list[str]:
    """The baselines' results on the same test, one line each."""
    if not baselines:
        return ["(baselines not run)"]
    lines = []
    for name, per_seed in baselines.items():
        if name == "grid":
            continue
        if key.startswith(("corridor", "maze", "robotis")):
            vals = list(per_seed.values())
            lines.append(f"{name}: {med_range([v['success_rate'] for v in vals], '{:.0%}')} of missions reached "
                         f"(collisions {med_range([v.get('collision') for v in vals], '{:.0f}')} of {vals[0]['missions']})")
        elif key == "biped":
            vals = list(per_seed.values())
            lines.append(f"{name}: survived {med_range([v['survived'] for v in vals], '{:.0f}')}/{vals[0]['episodes']}, "
                         f"test reward {med_range([v['mean_reward'] for v in vals], '{:.1f}')}, "
                         f"passes the test on {sum(v['solved'] for v in vals)}/{len(vals)} seeds")
        elif key == "reward-shaping":
            parts = [f"{cfg} {med_range([v['accuracy'] for v in by_seed.values()], '{:.1%}')}"
                     for cfg, by_seed in per_seed.items()]
            lines.append(f"{name}: accuracy " + "; ".join(parts))
    return lines


def baseline_short(key: str, baselines: Optional[dict]) -> str:
    """The best baseline in a few words (for the README's table)."""
    if not baselines:
        return "-"
    items = [(n, v) for n, v in baselines.items() if n != "grid"]
    if key.startswith(("corridor", "maze", "robotis")):
        parts = [f"{n} {med_range([x['success_rate'] for x in v.values()], '{:.0%}')}" for n, v in items]
        return "; ".join(parts)
    if key == "biped":
        parts = [f"{n.split(' [')[0]} {med_range([x['survived'] for x in v.values()], '{:.0f}')}/"
                 f"{next(iter(v.values()))['episodes']} survive, reward {med_range([x['mean_reward'] for x in v.values()], '{:.1f}')}"
                 for n, v in items]
        return "; ".join(parts)
    if key == "reward-shaping":
        parts = []
        for n, v in items:
            best = max(statistics.median(x["accuracy"] for x in by.values()) for by in v.values())
            parts.append(f"{n} up to {best:.1%}")
        return "; ".join(parts)
    return "-"


def write_report(results: dict, out: str) -> str:
    lines = ["# jaxnav: the studies reproduced", "",
             "Every number below is a median (range) over the seeds named, from each run's summary.json; the "
             "baselines run on the same test through the same evaluation code. A seed fixes a run on one machine "
             "with one set of library versions (see results.json); on another CPU or version expect the same "
             "medians within the ranges, not the same bits.", ""]
    env = results.get("environment", {})
    lines += [f"Machine: {env.get('cpu')}, {env.get('cores')} cores; jax {env.get('jax')}, mujoco {env.get('mujoco')}; "
              f"jaxnav {str(env.get('jaxnav_commit'))[:10]}. Each study's seeds are named in its section.", ""]
    if results.get("elapsed_s") is not None:
        lines += [f"The command took {_fmt_s(results['elapsed_s'])} from start to end, {results.get('jobs', 1)} "
                  f"studies at a time ({'`--quick`: one seed each' if results.get('quick') else 'the seeds each section names'}); "
                  f"its runs and baselines took {_fmt_s(results.get('wall_s', 0))} added up.", ""]
    for key, entry in results["studies"].items():
        lines += [f"## {entry['title']}", "", f"- Paper: {entry['paper']}.",
                  f"- jaxnav ({seeds_label(entry['seeds'])}): {headline(key, entry)}{_source(entry)}."]
        study = BY_KEY.get(key)
        if study and study.pair and study.pair in results["studies"]:
            r = ratio_line(entry, results["studies"][study.pair])
            if r:
                lines.append(f"- {r}.")
        lines += [f"- Baseline, {b}." for b in baseline_lines(key, entry.get("baselines"))]
        if entry.get("policies"):
            lines.append("- Policies for the robot (`jaxnav.policy.load`, docs/deploy.md): "
                         + ", ".join(f"seed {k}: {v}" for k, v in entry["policies"].items()) + ".")
        if entry.get("failed"):
            lines.append(f"- Failed runs: {entry['failed']}.")
        lines += ["- Command" + ("s" if len(entry["commands"]) > 1 else "") + ":", "", "```bash",
                  *entry["commands"], "```", ""]
        lines += [f"![{key} {os.path.basename(f)}]({f})" for f in entry.get("figures", [])]
        lines.append("")
    text = "\n".join(lines)
    with open(os.path.join(out, "report.md"), "w") as f:
        f.write(text)
    return text


# ----------------------------------------------------------------------------- docs
def _source(entry: dict) -> str:
    """Where a study's numbers come from, when not from a run of this report."""
    return f" ({entry['source']})" if entry.get("source") else ""


def table_studies(results: dict) -> str:
    """README: one row per study."""
    rows = []
    for key, entry in results["studies"].items():
        runs = list(entry.get("runs", {}).values())
        t = med_range([r.get("wall_s") for r in runs], "{:.0f}")
        study = BY_KEY.get(key)
        result = f"{seeds_label(entry['seeds'])}: " + headline(key, entry) + _source(entry)
        if study and study.pair and study.pair in results["studies"]:
            r = ratio_line(entry, results["studies"][study.pair])
            result += f"; {r}" if r else ""
        rows.append([entry["title"], entry["paper"], result, baseline_short(key, entry.get("baselines")),
                     f"{t} s per seed" if t != "-" else "-", f"`{short_command(entry['commands'][0])}`" if entry["commands"] else "-",
                     f"[page]({entry['page']})"])
    return _table(["study", "paper", "jaxnav (median, range over seeds)", "baselines, same test", "time",
                   "command", "more"], rows)


def table_study_rows(keys):
    def make(results: dict) -> str:
        rows = []
        for key in keys:
            entry = results["studies"].get(key)
            if not entry:
                continue
            result = f"{seeds_label(entry['seeds'])}: " + headline(key, entry) + _source(entry)
            study = BY_KEY.get(key)
            if study and study.pair and study.pair in results["studies"]:
                r = ratio_line(entry, results["studies"][study.pair])
                result += f"; {r}" if r else ""
            rows.append([entry["title"], entry["paper"], result, "<br>".join(baseline_lines(key, entry.get("baselines")))])
        return _table(["study", "paper", "jaxnav (median, range over seeds)", "baselines on the same missions"], rows)
    return make


def table_seeds(keys):
    """Per seed: the corridor / maze headline numbers."""
    def make(results: dict) -> str:
        rows = []
        for key in keys:
            entry = results["studies"].get(key)
            for seed, r in (entry or {}).get("runs", {}).items():
                rows.append([entry["title"], seed, f"{r['env_steps_to_solve']:,}" if r["solved"] else "not solved",
                             f"{r['wall_s_to_solve']:.0f}" if r["solved"] else "-",
                             f"{r['eval_success']}/{r['eval_missions']}", r["eval_collision"]])
        return _table(["study", "seed", "env steps to 20/20", "s to 20/20", "final evaluation", "collisions"], rows)
    return make


def figures(keys):
    """The studies' figures (committed under docs/results/figures), linked from a page in docs/."""
    def make(results: dict) -> str:
        lines = []
        for key in keys:
            entry = results["studies"].get(key)
            for fig in (entry or {}).get("figures", []):
                name = os.path.splitext(os.path.basename(fig))[0].replace(f"{key}-", "").replace("_", " ")
                lines.append(f"![{entry['title']}: {name}, seed {entry['seeds'][0]}](results/{fig})")
        return "\n".join(lines) or "(no figures in results.json yet: run python -m experiments.reproduce)"
    return make


def table_environment(results: dict) -> str:
    env = results.get("environment", {})
    studies = results["studies"]
    quick = [k for k, e in studies.items() if e.get("quick", results.get("quick")) and not e.get("source")]
    earlier = [k for k, e in studies.items() if e.get("source")]
    rows = [["one seed each (`--quick`)", ", ".join(quick) or "-"],
            ["the studies' default seeds", ", ".join(k for k in studies if k not in quick and k not in earlier) or "-"],
            ["from earlier runs of the same command (summary.json)", ", ".join(earlier) or "-"],
            ["CPU", f"{env.get('cpu')}, {env.get('cores')} cores"],
            ["jax / mujoco", f"{env.get('jax')} / {env.get('mujoco')}"], ["python", env.get("python")],
            ["jaxnav commit", str(env.get("jaxnav_commit"))[:10]],
            ["wall time of the runs and baselines behind the tables", f"{results.get('wall_s', 0) / 60:.0f} min"]]
    reports = results.get("reports") or ([{"quick": results.get("quick"), "jobs": results.get("jobs", 1),
                                           "elapsed_s": results["elapsed_s"], "studies": list(studies)}]
                                         if results.get("elapsed_s") is not None else [])
    for r in reports:
        rows.append([f"`python -m experiments.reproduce{' --quick' if r['quick'] else ''}`"
                     f"{'' if len(r['studies']) == len(BY_KEY) else ' --only ' + ','.join(r['studies'])}, start to end",
                     f"{r['elapsed_s'] / 60:.1f} min ({r['jobs']} studies at a time)"])
    return _table(["", "results behind these tables"], rows)


def _bench(name: str) -> Optional[dict]:
    return _load(os.path.join("benchmarks", "results", name))


def _get(row: dict, key):
    """A column of a benchmark row: a key, a dotted path, a callable; a {median, ...} dict -> its median."""
    if callable(key):
        return key(row)
    v = row
    for part in key.split("."):
        v = v.get(part) if isinstance(v, dict) else None
    if isinstance(v, dict) and "median" in v:
        v = v["median"]
    return v


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:,.0f}" if abs(v) >= 100 else f"{v:.3g}"
    if isinstance(v, int) and not isinstance(v, bool):
        return f"{v:,}"
    return str(v)


def bench_table(name: str, rows_key: str, columns: list[tuple[str, object]], keep=None):
    """A table of one committed benchmark JSON: one row per result row (optionally filtered)."""
    def make(_results: dict) -> str:
        d = _bench(name)
        if d is None:
            return f"(benchmarks/results/{name} is missing)"
        rows = [r for r in d.get(rows_key, []) if isinstance(r, dict) and (keep is None or keep(r))]
        body = _table([h for h, _ in columns], [[_cell(_get(r, k)) for _, k in columns] for r in rows])
        cmd = d.get("command")
        return body + (f"\n\n`{cmd if isinstance(cmd, str) else ' '.join(cmd)}` (`benchmarks/results/{name}`)" if cmd
                       else f"\n\n(`benchmarks/results/{name}`)")
    return make


TABLES: dict[str, Callable[[dict], str]] = {
    "studies": table_studies,
    "corridor": table_study_rows(("corridor", "corridor-human", "maze", "maze-human")),
    "corridor-seeds": table_seeds(("corridor", "corridor-human", "maze", "maze-human")),
    "biped": table_study_rows(("biped",)),
    "results-environment": table_environment,
    "corridor-figures": figures(("corridor", "corridor-human", "maze", "maze-human")),
    "biped-figures": figures(("biped",)),
    "robotis-figures": figures(("robotis-stage1", "robotis-stage2", "robotis-stage3", "robotis-stage4")),
    "reward-shaping-figures": figures(("reward-shaping",)),
    "bench-throughput": bench_table("cpu-2core.json", "results", [
        ("stepped by", "kind"), ("world", "world"), ("mode", "mode"), ("envs", "n"), ("env steps/s", "steps_per_s")],
        keep=lambda r: r.get("steps_per_s") is not None),
    "bench-dynamic": bench_table("dynamic-cpu-2core.json", "rows", [
        ("physics", "physics"), ("envs", "envs"), ("env steps/s", "steps_per_s"), ("first call s", "first_call_s")]),
    "bench-training": bench_table("training-cpu-2core.json", "results", [
        ("trainer", "kind"), ("algo", "algo"), ("preset", "preset"), ("envs", "n"), ("env steps/s", "steps_per_s"),
        ("updates per vector step", "updates_per_vector_step"), ("batch", "batch_size")],
        keep=lambda r: r.get("algo") is not None),
    "bench-boundary": bench_table("training-cpu-2core.json", "results", [
        ("stepped as", "row"), ("envs", "n"), ("env steps/s", "steps_per_s")],
        keep=lambda r: r.get("kind") == "boundary"),
    "bench-study-scale": bench_table("study-scale-cpu-2core.json", "rows", [
        ("runs at once", "runs"), ("s per update", "s_per_update"), ("GFLOP/s", "gflop_per_s"),
        ("minutes per run", "runs_min"), ("minutes for the comparison", "comparison_min")]),
    "bench-scaling": bench_table("scaling-cpu-2core-cores.json", "rows", [
        ("kind", "kind"), ("noise draw", "noise_draw"), ("devices", "devices"), ("partition", "partition"),
        ("cores", "cores"), ("envs", "num_envs"), ("env steps/s", "env_steps_per_s"), ("cores busy", "cpu_per_wall")]),
    "bench-biped": bench_table("biped-exact-cpu-2core-4096-quiet-r5.json", "rows", [
        ("round", "round"), ("backend", "backend"), ("envs", "envs"), ("env steps/s", "env_steps_per_s"),
        ("CPU us per env step", "cpu_us_per_env_step")]),
    "bench-discrete": bench_table("discrete-cpu-2core.json", "results", [
        ("kind", "kind"), ("task", "task"), ("algo", "algo"), ("preset", "preset"), ("envs", "num_envs"),
        ("env steps", "env_steps"), ("env steps/s", "steps_per_s"), ("accuracy", "accuracy"),
        ("missions reached", "success_rate")]),
    "bench-startup": bench_table("startup-cpu-2core.json", "runs", [
        ("study", "study"), ("seed", "seed"), ("XLA compilations", "compilations"),
        ("before the first chunk", "compilations_before_first_chunk"), ("start-up s", "startup_s"),
        ("training s", "training_s"), ("s to 20/20", "time_to_solve_s"), ("env steps to 20/20", "env_steps_to_solve"),
        ("process CPU s", "process_cpu_s")]),
    "bench-suite": bench_table("suite-cpu-2core.json", "rows", [
        ("test file", "file"), ("tests", "tests"),
        ("share of the suite's test time", lambda r: f"{r['share_of_tests']:.0%}"),
        ("JAX tracing + compiling s per test s", lambda r: f"{r['jax_share']:.2f}"), ("compilations", "compilations"),
        ("read from the session's cache", "cache_hits"), ("subprocesses", "subprocesses")]),
    **PAGE_TABLES,   # the study pages' own tables (experiments/docs_tables.py)
}


def doc_files() -> list[str]:
    files = [os.path.join(ROOT, "README.md")]
    for base, _, names in os.walk(os.path.join(ROOT, "docs")):
        files += [os.path.join(base, n) for n in sorted(names) if n.endswith(".md")]
    return sorted(files)


START, END = "<!-- table: ", "<!-- /table -->"


def render(text: str, results: dict, tables=None) -> str:
    """Every `<!-- table: NAME -->` ... `<!-- /table -->` block of `text` regenerated; unknown names kept."""
    tables = tables or TABLES
    lines, out, i = text.split("\n"), [], 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        if line.startswith(START) and line.rstrip().endswith("-->"):
            name = line[len(START):].rstrip()[:-3].strip()
            j = next((k for k in range(i + 1, len(lines)) if lines[k].strip() == END), None)
            if j is None:
                raise ValueError(f"table {name!r} has no closing {END} line")
            if name in tables:
                out += tables[name](results).split("\n")
            else:
                out += lines[i + 1:j]
            out.append(lines[j])
            i = j
        i += 1
    return "\n".join(out)


def build_docs(sources=None, log=print) -> list[str]:
    """Copy reports into docs/results (when `sources`: their studies merged, later ones win; each study
    keeps its report's environment), then rewrite every table; the files changed."""
    dest = os.path.join(ROOT, DOCS_RESULTS)
    if isinstance(sources, str):
        sources = [sources]
    if sources:
        if os.path.isdir(os.path.join(dest, "figures")):
            shutil.rmtree(os.path.join(dest, "figures"))   # only the figures the new results name
        os.makedirs(os.path.join(dest, "figures"), exist_ok=True)
        results = {"studies": {}}
        for source in sources:
            with open(os.path.join(source, "results.json")) as f:
                part = json.load(f)
            for key, entry in part["studies"].items():
                entry.setdefault("quick", part.get("quick"))
                entry.setdefault("environment", part.get("environment"))
                for fig in entry.get("figures", []):
                    shutil.copyfile(os.path.join(source, fig), os.path.join(dest, fig))
                results["studies"][key] = entry
            results.setdefault("environment", part.get("environment"))
            if part.get("elapsed_s") is not None:   # the report's own time, start to end
                results.setdefault("reports", []).append(
                    {"quick": bool(part.get("quick")), "jobs": part.get("jobs", 1), "elapsed_s": part["elapsed_s"],
                     "studies": list(part["studies"])})
        results["studies"] = {k: results["studies"][k] for k in BY_KEY if k in results["studies"]}
        results["wall_s"] = round(sum(e.get("wall_s", 0) for e in results["studies"].values()), 1)
        with open(os.path.join(dest, "results.json"), "w") as f:
            json.dump(results, f, indent=1)
            f.write("\n")
    results = _load(os.path.join(DOCS_RESULTS, "results.json"))
    if results is None:
        raise FileNotFoundError(f"{DOCS_RESULTS}/results.json: run python -m experiments.reproduce, then --docs --from DIR")
    changed = []
    report = os.path.join(dest, "report.md")
    old = open(report).read() if os.path.exists(report) else None
    if write_report(results, dest) != old:
        changed.append(os.path.relpath(report, ROOT))
    for path in doc_files():
        with open(path) as f:
            text = f.read()
        new = render(text, results)
        if new != text:
            with open(path, "w") as f:
                f.write(new)
            changed.append(os.path.relpath(path, ROOT))
    log(f"rewrote the tables of {len(changed)} file(s)" + (": " + ", ".join(changed) if changed else ""))
    return changed


# ----------------------------------------------------------------------------- command line
def expected_s(study: Study, n_seeds: int) -> float:
    """About how long a study's runs take on a quiet 2-core CPU (vmapped seeds share one compile)."""
    return study.expected_s * (n_seeds if study.per_seed else 0.5 + n_seeds / 6)


OVERLAP = 1.6   # two studies at a time on 2 cores: the runs' added-up time / the command's (a --quick report)


def _epilog() -> str:
    quick = sum(expected_s(s, 1) for s in STUDIES) / OVERLAP
    full = sum(expected_s(s, len(s.seeds)) for s in STUDIES) / OVERLAP
    per = ", ".join(f"{s.key} {_fmt_s(expected_s(s, len(s.seeds)))}" for s in STUDIES)
    return (f"studies and about how long their default seeds take with their baselines, two studies at a time on an "
            f"idle 2-core CPU: {per}; "
            f"with --jobs 2, --quick about {_fmt_s(quick)}, all about {_fmt_s(full)} (a loaded machine takes longer).")


def parse_args(argv=None):
    from jaxnav import cli
    p = cli.ArgumentParser(prog="python -m experiments.reproduce", description=__doc__.split("\n\n")[0] + "\n\n" +
                           __doc__.split("\n\n")[1], formatter_class=argparse.RawDescriptionHelpFormatter,
                           epilog=_epilog())
    p.add_argument("--only", default=None, help="comma-separated studies (default: all)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds for every study (default: each study's)")
    p.add_argument("--quick", action="store_true", help="one seed per study (seed 0)")
    p.add_argument("--out", default=os.path.join("runs", "reproduce"), help="default runs/reproduce")
    p.add_argument("--jobs", type=int, default=min(os.cpu_count() or 1, 2), metavar="N",
                   help="studies run side by side (default: 2, or 1 on one core); most runs keep about one core busy")
    p.add_argument("--args", action="append", default=[], metavar="STUDY=ARGS",
                   help="extra arguments for one study's command, e.g. --args 'corridor=--steps 20000' (repeatable)")
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="STUDY=SUMMARY[,SUMMARY]",
                   help="take a study's results from summary.json files its command wrote earlier (one per seed, "
                        "in seed order, for per-seed studies) instead of running it; its baselines still run")
    p.add_argument("--docs", action="store_true", help="rewrite the docs' tables from committed JSON (no training)")
    p.add_argument("--from", dest="source", nargs="+", default=None, metavar="DIR",
                   help="with --docs: copy these reports (their studies merged, later ones win) into docs/results first")
    a = p.parse_args(argv)
    if a.only:
        unknown = [k for k in a.only.split(",") if k not in BY_KEY]
        if unknown:
            raise cli.UsageError(f"--only {','.join(unknown)}: unknown; use some of {','.join(BY_KEY)}")
    a.extra = {}
    for item in a.args:
        key, sep, rest = item.partition("=")
        if not sep or key not in BY_KEY:
            raise cli.UsageError(f"--args {item!r}: give STUDY=ARGS with STUDY one of {','.join(BY_KEY)}")
        a.extra[key] = tuple(rest.split())
    a.imported = {}
    for item in a.imports:
        key, sep, rest = item.partition("=")
        paths = [x for x in rest.split(",") if x]
        if not sep or key not in BY_KEY or not paths:
            raise cli.UsageError(f"--import {item!r}: give STUDY=SUMMARY[,SUMMARY] with STUDY one of {','.join(BY_KEY)}")
        for path in paths:
            if not os.path.isfile(path):
                raise cli.UsageError(f"--import {key}: {path} is not a file")
        a.imported[key] = paths
    if a.jobs < 1:
        raise cli.UsageError(f"--jobs {a.jobs}: give 1 or more")
    if a.source and not a.docs:
        raise cli.UsageError("--from goes with --docs")
    for src in a.source or ():
        if not os.path.exists(os.path.join(src, "results.json")):
            raise cli.UsageError(f"--from {src}: no results.json there")
    if not a.docs:
        cli.check_out_dir(a.out)
    return a


def main(argv=None):
    a = parse_args(argv)
    if a.docs:
        return build_docs(a.source)
    keys = a.only.split(",") if a.only else list(BY_KEY)
    out = a.out
    os.makedirs(out, exist_ok=True)
    settings = {"quick": a.quick, "seeds": a.seeds, "args": {k: list(v) for k, v in sorted(a.extra.items())}}
    spath = os.path.join(out, "settings.json")
    if os.path.exists(spath):
        with open(spath) as f:
            old = json.load(f)
        old.setdefault("args", {})
        if old != settings:
            from jaxnav import cli
            raise cli.UsageError(f"--out {out} holds a run with {old}, not {settings}: give another --out")
    with open(spath, "w") as f:
        json.dump(settings, f)
    rpath = os.path.join(out, "results.json")
    results = {"studies": {}}
    if os.path.exists(rpath):
        with open(rpath) as f:
            results = json.load(f)
    earlier_s = results.get("elapsed_s", 0.0)  # a resumed report adds this call's time to the earlier calls'
    results.update(quick=a.quick, jobs=a.jobs, environment=environment())
    t0 = time.perf_counter()
    plan = []
    for key in keys:
        study = BY_KEY[key]
        seeds = tuple(a.seeds) if a.seeds else (study.seeds[:1] if a.quick else study.seeds)
        if key in a.imported:
            seeds = place_imports(study, a.imported[key], out)
        plan.append((key, study, seeds))
    # longest first, so that `--jobs` workers finish together (the studies' expected times)
    plan.sort(key=lambda p: -expected_s(p[1], len(p[2])))
    lock = threading.Lock()

    def log(text):
        with lock:
            print(text, flush=True)

    def record(key, entry):
        with lock:
            if key in a.imported:
                entry["source"] = "imported: " + ", ".join(a.imported[key])
            results["studies"][key] = entry
            results["studies"] = {k: results["studies"][k] for k in BY_KEY if k in results["studies"]}
            results["wall_s"] = round(sum(e.get("wall_s", 0) for e in results["studies"].values()), 1)
            results["elapsed_s"] = round(earlier_s + time.perf_counter() - t0, 1)
            results["environment"]["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
            with open(rpath, "w") as f:
                json.dump(results, f, indent=1)
            write_report(results, out)

    total = sum(expected_s(s, len(seeds)) for _, s, seeds in plan)
    log(f"{len(plan)} studies, {a.jobs} at a time: about {_fmt_s(total / (OVERLAP if a.jobs > 1 else 1))} on an idle "
        f"2-core CPU")
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as pool:
        futures = {pool.submit(run_study, study, seeds, a.quick, out, log, a.extra.get(key, ())): key
                   for key, study, seeds in plan}
        for n, fut in enumerate(concurrent.futures.as_completed(futures)):
            record(futures[fut], fut.result())
            log(f"[{n + 1}/{len(plan)} done]")
    print(f"wrote {os.path.join(out, 'report.md')} and results.json ({_fmt_s(time.perf_counter() - t0)}, "
          f"{a.jobs} at a time); python -m experiments.reproduce --docs --from {out} puts them into the docs")
    return results

if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
