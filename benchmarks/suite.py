"""Where the test suite's time goes: per test file, its seconds and how many of them JAX spends tracing,
lowering and compiling (in the test processes and in every subprocess a test starts).

    python -m benchmarks.suite                          # the README's test command (pytest -q), profiled
    python -m benchmarks.suite -- tests/test_env.py -n 0   # other pytest arguments after --

It runs pytest once with a profile: a `sitecustomize` on PYTHONPATH (so pytest's own processes,
pytest-xdist's workers and each `python -m ...` a test starts all load it) listens to JAX's monitoring
events (`/jax/core/compile/jaxpr_trace_duration`, `.../jaxpr_to_mlir_module_duration`,
`.../backend_compile_duration`, persistent-cache hits) and charges each to the test running at that
moment (`PYTEST_CURRENT_TEST`, which subprocesses inherit); a pytest plugin (this module) records each
test's duration. Per file it reports:

* `tests`, `test_s` (setup + call + teardown of its tests, added up) and `share_of_tests`;
* `jax_s`: tracing + lowering + compiling charged to its tests, `compile_s` the XLA part of it,
  `compilations` (of them `cache_hits`: read from the session's compilation cache, tests/conftest.py);
* `subprocesses` its tests started and their `subprocess_cpu_s`.

`wall_s` is the whole pytest command, start to end. Writes benchmarks/results/suite-<name>.json and .md.
"""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

from benchmarks import common

PROFILE_ENV = "JAXNAV_SUITE_PROFILE"

# Loaded by every Python process of the profiled run (PYTHONPATH). It imports nothing heavy: the JAX
# listeners are registered the moment jax's monitoring module is first imported, so a process that never
# imports jax pays nothing.
SITECUSTOMIZE = r'''
import atexit, importlib.machinery, json, os, sys, time
_DIR = os.environ.get("JAXNAV_SUITE_PROFILE")
if _DIR:
    _T0, _START_TEST = time.time(), os.environ.get("PYTEST_CURRENT_TEST", "")
    _KEYS = {"/jax/core/compile/jaxpr_trace_duration": "trace_s",
             "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
             "/jax/core/compile/backend_compile_duration": "compile_s"}
    _BY_TEST = {}

    def _row():
        test = os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" (", 1)[0] or "(outside a test)"
        return _BY_TEST.setdefault(test, {"trace_s": 0.0, "lower_s": 0.0, "compile_s": 0.0,
                                          "compilations": 0, "cache_hits": 0})

    def _duration(event, secs, **_):
        key = _KEYS.get(event)
        if key:
            row = _row()
            row[key] += secs
            row["compilations"] += key == "compile_s"

    def _event(event, **_):
        if event == "/jax/compilation_cache/cache_hits":
            _row()["cache_hits"] += 1

    class _Hook:  # registers the listeners as soon as jax._src.monitoring has been executed
        def find_spec(self, name, path=None, target=None):
            if name != "jax._src.monitoring":
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, path)
            if spec is None or spec.loader is None:
                return spec
            run = spec.loader.exec_module

            def exec_module(module):
                run(module)
                module.register_event_duration_secs_listener(_duration)
                module.register_event_listener(_event)
            spec.loader.exec_module = exec_module
            return spec

    sys.meta_path.insert(0, _Hook())

    @atexit.register
    def _write():
        t = os.times()
        doc = {"pid": os.getpid(), "argv": sys.argv, "started_in_test": _START_TEST.rsplit(" (", 1)[0],
               "worker": os.environ.get("PYTEST_XDIST_WORKER", ""), "wall_s": time.time() - _T0,
               "cpu_s": t.user + t.system, "by_test": _BY_TEST}
        with open(os.path.join(_DIR, f"proc-{os.getpid()}.json"), "w") as f:
            json.dump(doc, f)
'''


# ---- the pytest plugin (`-p benchmarks.suite`): each test's duration, from the controlling process ----
_DURATIONS: dict[str, float] = {}


def pytest_runtest_logreport(report):
    _DURATIONS[report.nodeid] = _DURATIONS.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session):
    profile = os.environ.get(PROFILE_ENV)
    if profile and not hasattr(session.config, "workerinput"):
        pathlib.Path(profile, "tests.json").write_text(json.dumps(_DURATIONS))


# ---- the command ----
TOP_FILES = 15

def _file(test: str) -> str:
    return test.split("::", 1)[0] if "::" in test else test


def summarize(profile: pathlib.Path) -> dict:
    """Per file: tests, their seconds, and the JAX seconds charged to them (see the module docstring)."""
    durations = json.loads((profile / "tests.json").read_text()) if (profile / "tests.json").exists() else {}
    files: dict[str, dict] = {}

    def row(f):
        return files.setdefault(f, {"tests": 0, "test_s": 0.0, "jax_s": 0.0, "compile_s": 0.0,
                                    "compilations": 0, "cache_hits": 0, "subprocesses": 0,
                                    "subprocess_cpu_s": 0.0})
    for test, secs in durations.items():
        r = row(_file(test))
        r["tests"] += 1
        r["test_s"] += secs
    for path in sorted(profile.glob("proc-*.json")):
        proc = json.loads(path.read_text())
        if proc["started_in_test"]:  # a subprocess a test started: all of it is that test's
            r = row(_file(proc["started_in_test"]))
            r["subprocesses"] += 1
            r["subprocess_cpu_s"] += proc["cpu_s"]
        for test, ev in proc["by_test"].items():
            r = row(_file(proc["started_in_test"] or test))
            r["jax_s"] += ev["trace_s"] + ev["lower_s"] + ev["compile_s"]
            r["compile_s"] += ev["compile_s"]
            r["compilations"] += ev["compilations"]
            r["cache_hits"] += ev["cache_hits"]
    total_test_s = sum(r["test_s"] for r in files.values()) or 1.0
    for r in files.values():
        r["share_of_tests"] = r["test_s"] / total_test_s
        for k in ("test_s", "jax_s", "compile_s", "subprocess_cpu_s", "share_of_tests"):
            r[k] = round(r[k], 3)
    ordered = dict(sorted(files.items(), key=lambda kv: -kv[1]["test_s"]))
    totals = {k: round(sum(r[k] for r in files.values()), 3)
              for k in ("tests", "test_s", "jax_s", "compile_s", "compilations", "cache_hits", "subprocesses",
                        "subprocess_cpu_s", "share_of_tests")}
    return {"files": ordered, "totals": totals, "rows": _rows(ordered, totals)}


def _rows(files: dict, totals: dict, top: int = TOP_FILES) -> list[dict]:
    """The table's rows: the `top` longest files, the rest as one row, and the whole suite."""
    def jax_share(r):
        return round(r["jax_s"] / r["test_s"], 3) if r["test_s"] else None
    rows = [dict(r, file=f, jax_share=jax_share(r)) for f, r in list(files.items())[:top]]
    rest = list(files.values())[top:]
    if rest:
        other = {k: round(sum(r[k] for r in rest), 3) for k in totals}
        rows.append(dict(other, file=f"{len(rest)} other files", jax_share=jax_share(other)))
    rows.append(dict(totals, file="all", jax_share=jax_share(totals)))
    return rows


def markdown(doc: dict) -> str:
    t = doc["totals"]
    lines = [f"# Test suite profile: `{doc['pytest']}`", "",
             f"{t['tests']} tests in {doc['wall_s']:.0f} s start to end (exit status {doc['returncode']}); "
             f"their durations add up to {t['test_s']:.0f} s, of which JAX tracing, lowering and compiling "
             f"{t['jax_s']:.0f} s ({t['jax_s'] / max(t['test_s'], 1e-9):.0%}; XLA compiling alone "
             f"{t['compile_s']:.0f} s) over {t['compilations']} compilations ({t['cache_hits']} of them read "
             f"from the session's cache); {t['subprocesses']} subprocesses.", "",
             "| test file | tests | seconds | share | JAX s (compile s) | compilations (cache hits) | subprocesses |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for r in doc["rows"]:
        lines.append(f"| {r['file']} | {r['tests']} | {r['test_s']:.0f} | {r['share_of_tests']:.0%} | "
                     f"{r['jax_s']:.0f} ({r['compile_s']:.0f}) | {r['compilations']} ({r['cache_hits']}) | "
                     f"{r['subprocesses']} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    pytest_args = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[:argv.index("--")] if "--" in argv else argv
    p = common.ArgumentParser(description=__doc__.split("\n\n")[0],
                              formatter_class=__import__("argparse").RawDescriptionHelpFormatter,
                              epilog=__doc__.split("\n\n")[1])
    p.add_argument("--name", default="cpu-2core", help="results file stem: suite-NAME.json / .md")
    p.add_argument("--out", default=None, help="folder (default benchmarks/results)")
    args = p.parse_args(own)
    common.check_name(args.name)
    out = common.out_dir(args.out)
    with tempfile.TemporaryDirectory(prefix="jaxnav-suite-") as tmp:
        profile, site = pathlib.Path(tmp), pathlib.Path(tmp) / "site"
        site.mkdir()
        (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
        env = dict(os.environ, **{PROFILE_ENV: str(profile)})
        env["PYTHONPATH"] = os.pathsep.join([str(site)] + [x for x in [env.get("PYTHONPATH")] if x])
        command = [sys.executable, "-m", "pytest", "-q", "-p", "benchmarks.suite", *pytest_args]
        print("running " + " ".join(["pytest", "-q", *pytest_args]) + " with the profile ...", file=sys.stderr)
        t0 = time.time()
        rc = subprocess.run(command, env=env).returncode
        doc = {"benchmark": "suite", "command": " ".join(["python -m benchmarks.suite", *argv]),
               "pytest": " ".join(["python -m pytest -q", *pytest_args]),
               "returncode": rc, "wall_s": round(time.time() - t0, 1), "machine": common.machine(),
               "versions": common.versions(), **summarize(profile)}
    stem = out / f"suite-{args.name}"
    stem.with_suffix(".json").write_text(json.dumps(doc, indent=1) + "\n")
    stem.with_suffix(".md").write_text(markdown(doc))
    print(markdown(doc))
    print(f"wrote {stem}.json and {stem}.md", file=sys.stderr)
    return rc


if __name__ == "__main__":
    common.run(main)
