"""Shared helpers for the benchmarks: machine description, timing statistics, memory, output files."""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import resource
import statistics
import subprocess
import sys
import time
from typing import Any, Callable

RESULTS_DIR = pathlib.Path(__file__).resolve().parent / "results"
# --quick runs (smoke tests, CI) write here by default; .gitignore covers it, so a quick run
# leaves the source tree clean and never overwrites the committed full results
QUICK_DIR = RESULTS_DIR / "quick"
# distributions whose versions a result records (importlib.metadata: `mujoco.mjx` has no __version__)
DISTRIBUTIONS = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "numpy")
RESULT_TAG = "BENCH_RESULT "


def cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def uptime_line() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except Exception:  # noqa: BLE001 - uptime is informational only
        return ""


def versions(extra: tuple[str, ...] = ()) -> dict[str, str]:
    """Installed versions of the distributions a result depends on (not installed: left out)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in DISTRIBUTIONS + tuple(extra):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its errors on one line, exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see --help)\n")


def usage_error(msg: str) -> None:
    """One line on stderr, exit code 2 (as jaxnav.cli does; this module stays free of jax
    imports, so an orchestrator starts at once)."""
    print(f"error: {' '.join(str(msg).split())}", file=sys.stderr)
    sys.exit(2)


def out_dir(out: str | None, quick: bool = False) -> pathlib.Path:
    """The folder a benchmark writes into: `--out`, else benchmarks/results (quick/ for --quick).
    Checked and created before any work starts; a bad one exits 2 with one line."""
    path = pathlib.Path(out) if out else (QUICK_DIR if quick else RESULTS_DIR)
    if path.exists() and not path.is_dir():
        usage_error(f"--out {path}: is an existing file; give a directory (created if missing)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        usage_error(f"--out {path}: cannot create the directory ({e.strerror})")
    if not os.access(path, os.W_OK):
        usage_error(f"--out {path}: directory is not writable")
    return path


def check_name(name: str) -> None:
    """A results name is a file stem: no folders (those go into --out)."""
    if not name or "/" in name or os.sep in name or name in (".", ".."):
        usage_error(f"--name {name!r}: must be a plain file stem such as cpu-2core (folders go into --out)")


def int_list(flag: str, text: str, minimum: int = 1) -> list[int]:
    """'1,64,256' -> [1, 64, 256], each >= minimum; else exit 2 naming the value."""
    try:
        vals = [int(x) for x in text.split(",")]
    except ValueError:
        usage_error(f"{flag} {text!r}: expected comma-separated integers such as 1,64,256")
    bad = [v for v in vals if v < minimum]
    if bad:
        usage_error(f"{flag} {text}: every value must be >= {minimum}, got {bad}")
    return vals


def choice_list(flag: str, text: str, valid) -> list[str]:
    """'a,b' -> ['a', 'b'], each one of `valid`; else exit 2 naming the value."""
    vals = [x for x in text.split(",") if x]
    bad = [v for v in vals if v not in valid]
    if bad or not vals:
        usage_error(f"{flag} {text!r}: unknown {bad or 'empty'}; use a comma-separated subset of {sorted(valid)}")
    return vals


def fit_slope(xs: list[float], ys: list[float], min_points: int = 3, min_spread: float = 8.0):
    """Least-squares slope dy/dx, or None where the points cannot support one: fewer than
    `min_points` distinct x, or the largest x less than `min_spread` times the smallest."""
    pts = sorted(set(zip(xs, ys)))
    x = [p[0] for p in pts]
    if len(set(x)) < min_points or min(x) <= 0 or max(x) < min_spread * min(x):
        return None
    y = [p[1] for p in pts]
    xm, ym = sum(x) / len(x), sum(y) / len(y)
    return sum((a - xm) * (b - ym) for a, b in zip(x, y)) / sum((a - xm) ** 2 for a in x)


def machine() -> dict[str, Any]:
    return {
        "cpu_model": cpu_model(),
        "logical_cores": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "platform": platform.platform(),
        "mem_total_gb": _mem_total_gb(),
    }


def _mem_total_gb() -> float | None:
    try:
        for line in pathlib.Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2 ** 20, 1)
    except OSError:
        pass
    return None


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (ru_maxrss, KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def current_rss_mb() -> float | None:
    try:
        for line in pathlib.Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def full_update_rates(history, chunk_steps: int, acfg, measure: int) -> list:
    """steps_per_s of the last `measure` chunks that ran the full burst of updates (chunks during the
    warm-up run fewer and would flatter the rate); the last chunk's rate when there is none."""
    full = max(1, chunk_steps // acfg.update_every) * acfg.updates_per_step
    rows, prev = [], 0
    for row in history:
        if row["updates"] - prev == full:
            rows.append(row)
        prev = row["updates"]
    return [r["steps_per_s"] for r in rows[-measure:]] or [history[-1]["steps_per_s"]]


def random_transitions(key, lead: tuple[int, ...], obs_size: int, action_size: int):
    """A replay batch of shape `lead` (e.g. (batch,) or (runs, batch)) of random transitions, for timing
    updates without an env: normal observations and rewards, actions uniform in [-1, 1], none terminal."""
    import jax
    import jax.numpy as jnp

    from jaxnav.replay import Transition

    k_obs, k_next, k_act, k_rew = jax.random.split(key, 4)
    return Transition(obs=jax.random.normal(k_obs, (*lead, obs_size)),
                      action=jax.random.uniform(k_act, (*lead, action_size), minval=-1.0, maxval=1.0),
                      reward=jax.random.normal(k_rew, lead),
                      next_obs=jax.random.normal(k_next, (*lead, obs_size)),
                      terminated=jnp.zeros(lead), truncated=jnp.zeros(lead))


def stats(rates: list[float]) -> dict[str, float]:
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates), "n": len(rates)}


def timed(fn: Callable[[], Any]) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def run_worker(module: str, params: dict, timeout: float, extra_env: dict | None = None) -> dict:
    """Run `python -m module --worker JSON` in a fresh process; return its result dict (or an error)."""
    cmd = [sys.executable, "-m", module, "--worker", json.dumps(params)]
    env = dict(os.environ)
    env.setdefault("PYTHONWARNINGS", "ignore")
    for k, v in (extra_env or {}).items():
        env[k] = v + (os.pathsep + env[k] if env.get(k) else "")
    t = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                              cwd=str(RESULTS_DIR.parents[1]))
    except subprocess.TimeoutExpired:
        return {**params, "error": f"timed out after {timeout:.0f} s"}
    for line in proc.stdout.splitlines():
        if line.startswith(RESULT_TAG):
            res = json.loads(line[len(RESULT_TAG):])
            res["worker_wall_s"] = round(time.perf_counter() - t, 2)
            return res
    tail = "\n".join(ln for ln in (proc.stderr or proc.stdout).splitlines() if "warp" not in ln)[-2000:]
    return {**params, "error": f"worker exited {proc.returncode} without a result: {tail}"}


def emit(result: dict) -> None:
    print(RESULT_TAG + json.dumps(result), flush=True)


def fmt_rate(x: float | None) -> str:
    if x is None:
        return "-"
    if x >= 1e6:
        return f"{x / 1e6:.2f}M"
    if x >= 1e4:
        return f"{x / 1e3:.0f}k"
    if x >= 1e3:
        return f"{x / 1e3:.1f}k"
    return f"{x:.0f}" if x >= 10 else f"{x:.1f}"


# jax-free twins of jaxnav.cli's checks (importing jaxnav.cli imports jax)

def check_positive(args, *names: str, allow_zero: bool = False) -> None:
    """Each `args.<name>` > 0 (>= 0 with allow_zero); None passes (not given). Else exit 2."""
    for name in names:
        v = getattr(args, name, None)
        if v is not None and not (v >= 0 if allow_zero else v > 0):
            usage_error(f"--{name.replace('_', '-')} {v}: must be " + (">= 0" if allow_zero else "> 0"))


def check_inputs(flag: str, paths, dirs_ok: bool = False) -> None:
    """Input files (or, with dirs_ok, folders) that exist; else exit 2 naming the path."""
    for p in ([paths] if isinstance(paths, str) else paths or ()):
        if not os.path.exists(p):
            usage_error(f"{flag} {p}: no such file" + (" or directory" if dirs_ok else ""))
        if os.path.isdir(p) and not dirs_ok:
            usage_error(f"{flag} {p}: is a directory; give a file")


def out_prefix(prefix: str | None, flag: str = "--out") -> None:
    """A path prefix (PREFIX.json, PREFIX.md): its folder a directory or creatable, never a file."""
    if not prefix:
        return
    p = pathlib.Path(prefix).resolve().parent
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        usage_error(f"{flag} {prefix}: {p} is a file, so PREFIX.json cannot be written there; "
                    "give a path prefix in a directory, e.g. benchmarks/results/NAME")
    if not os.access(p, os.W_OK):
        usage_error(f"{flag} {prefix}: {p} is not writable")


def run(main: Callable, argv=None) -> None:
    """As jaxnav.cli.run, jax-free: a ValueError or a missing file becomes one line, exit 2;
    else exit 0 (or main's int)."""
    try:
        rc = main(argv)
    except (ValueError, FileNotFoundError) as e:
        usage_error(e)
    sys.exit(rc if isinstance(rc, int) else 0)
