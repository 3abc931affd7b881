"""Start-up cost of each study's default command, as a first run on a fresh machine meets it.

    python -m benchmarks.startup                        # the corridor's default command, seed 0
    python -m benchmarks.startup --seeds 0,1,2,3,4      # one fresh process per seed
    python -m benchmarks.startup --only corridor,maze,robotis
    python -m benchmarks.startup --quick                # smoke test: a tiny corridor run

Each run is `python -m experiments.<study> ... --out DIR` in a fresh process with the
persistent compile cache off (JAXNAV_COMPILE_CACHE=off) and JAX_LOG_COMPILES=1. From the
compile log (each line timestamped as it arrives) and the run's summary.json it reports:

* `compilations`: XLA compilations in the whole process, and `compilations_before_first_chunk`
  (those logged before the first training chunk started);
* `startup_s`: from starting the process to the first chunk (imports, env build, compiles);
* `training_s`: from the first chunk to the solve (or to the end of training where it did not solve);
* `time_to_solve_s`: from starting the process to the first all-goal evaluation (null: not solved),
  and `env_steps_to_solve` (load-independent);
* `process_s`: the whole process (evaluation, plots, files included), and `process_cpu_s` its CPU
  seconds (all threads; on a shared machine less load-dependent than the wall-clock numbers).

The corridor and the maze state the first chunk's and the solve's instants (summary.json
`timeline`); the other studies report compilations and process time only.
Writes benchmarks/results/startup-<name>.json and .md (--quick: benchmarks/results/quick/).
"""
from __future__ import annotations

import json
import os
import pathlib
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from benchmarks import common

# each study's default command (`{out}` and `{seed}` filled in); the quick one is a smoke test
STUDIES = {
    "corridor": ["experiments.corridor", "--seed", "{seed}", "--out", "{out}", "--no-progress"],
    "maze": ["experiments.corridor", "--env", "maze", "--seed", "{seed}", "--out", "{out}", "--no-progress"],
    "biped": ["experiments.biped", "--seeds", "{seed}", "--out", "{out}"],
    "robotis": ["experiments.robotis", "--stage", "1", "--out", "{out}"],
    "reward_shaping": ["experiments.reward_shaping", "--out", "{out}"],
}
QUICK = ["experiments.corridor", "--seed", "{seed}", "--out", "{out}", "--no-progress", "--num-envs", "16",
         "--steps", "1024", "--chunk-steps", "32", "--eval-missions", "2", "--eval-steps", "20",
         "--set", "batch_size=32", "learning_starts=64", "buffer_size=4096", "actor_hidden=16,16",
         "critic_hidden=16,16"]
COMPILE_LINE = "Finished XLA compilation"


def run_one(study: str, seed: int, timeout: float, quick: bool = False) -> dict:
    """One fresh process of `study`'s default command; the counts and seconds above."""
    with tempfile.TemporaryDirectory(prefix="startup-") as tmp:
        out = os.path.join(tmp, "run")
        args = [a.format(out=out, seed=seed) for a in (QUICK if quick else STUDIES[study])]
        env = dict(os.environ, JAXNAV_COMPILE_CACHE="off", JAX_LOG_COMPILES="1", PYTHONUNBUFFERED="1")
        env.pop("JAX_COMPILATION_CACHE_DIR", None)  # cold: JAX's own cache off too (a user's, or the test suite's)
        t0 = time.time()
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=env, cwd=str(common.RESULTS_DIR.parents[1]))
        compiles, tail = [], []

        def read_stderr():
            for line in proc.stderr:
                if COMPILE_LINE in line:
                    compiles.append(time.time())
                else:
                    tail[:] = (tail + [line])[-30:]

        # stderr is read here, line by line as it arrives (communicate() would read it too); stdout drained
        reader = threading.Thread(target=read_stderr, daemon=True)
        drain = threading.Thread(target=proc.stdout.read, daemon=True)
        reader.start()
        drain.start()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return {"study": study, "seed": seed, "error": f"timed out after {timeout:.0f} s"}
        t_end = time.time()
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        reader.join(10)
        row = {"study": study, "seed": seed, "command": "python -m " + " ".join(args).replace(out, "DIR"),
               "compilations": len(compiles), "process_s": round(t_end - t0, 2),
               # CPU seconds of the process, all threads (user + system): less load-dependent than wall time
               "process_cpu_s": round(cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime, 2)}
        if proc.returncode != 0:
            row["error"] = f"exited {proc.returncode}: " + "".join(tail)[-1500:]
            return row
        summary_path = pathlib.Path(out) / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        timeline = summary.get("timeline") or {}
        first = timeline.get("first_chunk")
        if first is not None:
            row["compilations_before_first_chunk"] = sum(t < first for t in compiles)
            row["startup_s"] = round(first - t0, 2)
            solved = timeline.get("solved")
            row["time_to_solve_s"] = round(solved - t0, 2) if solved is not None else None
            row["training_s"] = round((solved if solved is not None else timeline.get("end", t_end)) - first, 2)
        tts = summary.get("time_to_solve")
        if isinstance(tts, dict):
            row["env_steps_to_solve"] = tts.get("env_steps")
        return row


def _median(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    if not vals:
        return None
    return {"median": statistics.median(vals), "min": min(vals), "max": max(vals), "n": len(vals)}


def markdown(doc: dict) -> str:
    lines = [f"Start-up of each study's default command, a fresh process each, compile cache off "
             f"({doc['machine']['cpu_model']}, {doc['machine']['usable_cores']} cores).", "",
             "| study | seed | compilations (before first chunk / all) | start-up s | training s | "
             "time to solve s | env steps to solve | process s | process CPU s |",
             "|---|---|---|---|---|---|---|---|---|"]

    def f(x):
        return "-" if x is None else str(x)
    for r in doc["runs"]:
        if "error" in r:
            lines.append(f"| {r['study']} | {r['seed']} | error: {r['error'].splitlines()[0][:80]} | | | | | | |")
            continue
        lines.append(f"| {r['study']} | {r['seed']} | {f(r.get('compilations_before_first_chunk'))} / "
                     f"{r['compilations']} | {f(r.get('startup_s'))} | {f(r.get('training_s'))} | "
                     f"{f(r.get('time_to_solve_s'))} | {f(r.get('env_steps_to_solve'))} | {r['process_s']} | "
                     f"{r['process_cpu_s']} |")
    lines += ["", "Medians (range) over seeds:", ""]
    for study, agg in doc["summary"].items():
        parts = [f"{k} {v['median']} ({v['min']}-{v['max']})" for k, v in agg.items() if v]
        lines.append(f"- {study}: " + "; ".join(parts))
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = common.ArgumentParser(description=__doc__.split("\n\n")[0],
                              formatter_class=__import__("argparse").RawDescriptionHelpFormatter,
                              epilog="\n".join(__doc__.split("\n\n")[1:3]))
    p.add_argument("--only", default="corridor", help=f"comma-separated studies of {sorted(STUDIES)} "
                                                      "(default: corridor)")
    p.add_argument("--seeds", default="0", help="comma-separated seeds, one fresh process each (default 0)")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds per process (default 1800)")
    p.add_argument("--quick", action="store_true", help="smoke test: a tiny corridor run")
    p.add_argument("--name", default="cpu-2core", help="results file stem: startup-NAME.json / .md")
    p.add_argument("--out", default=None, help="folder (default benchmarks/results, --quick: its quick/)")
    args = p.parse_args(argv)
    studies = ["corridor"] if args.quick else common.choice_list("--only", args.only, STUDIES)
    seeds = common.int_list("--seeds", args.seeds, minimum=0)
    common.check_positive(args, "timeout")
    common.check_name(args.name)
    out = common.out_dir(args.out, args.quick)
    doc = {"benchmark": "startup", "quick": args.quick, "machine": common.machine(), "versions": common.versions(),
           "load_average_start": common.load_average(), "runs": []}
    stem = out / f"startup-{args.name}"

    def write():  # after every run: a long benchmark cut short keeps what it measured
        doc["load_average_end"] = common.load_average()
        doc["summary"] = {s: {k: _median([r for r in doc["runs"] if r["study"] == s and "error" not in r], k)
                              for k in ("compilations_before_first_chunk", "compilations", "startup_s", "training_s",
                                        "time_to_solve_s", "env_steps_to_solve", "process_s", "process_cpu_s")}
                          for s in studies}
        stem.with_suffix(".json").write_text(json.dumps(doc, indent=1) + "\n")
        stem.with_suffix(".md").write_text(markdown(doc))

    for study in studies:
        for seed in seeds:
            print(f"{study} seed {seed} ...", file=sys.stderr, flush=True)
            row = run_one(study, seed, args.timeout, args.quick)
            doc["runs"].append(row)
            print("  " + json.dumps(row), file=sys.stderr, flush=True)
            write()
    print(markdown(doc))
    print(f"wrote {stem}.json and {stem}.md", file=sys.stderr)
    return 1 if any("error" in r for r in doc["runs"]) else 0


if __name__ == "__main__":
    common.run(main)
