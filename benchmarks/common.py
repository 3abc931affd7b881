"""Shared helpers for the benchmarks: machine description, timing statistics, memory, output files."""
from __future__ import annotations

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


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("jax", "jaxlib", "mujoco", "mujoco.mjx", "brax", "numpy"):
        try:
            mod = __import__(name, fromlist=["_"])
            out[name] = str(getattr(mod, "__version__", "?"))
        except Exception:  # noqa: BLE001
            pass
    try:
        from importlib.metadata import version
        out["mujoco-mjx"] = version("mujoco-mjx")
    except Exception:  # noqa: BLE001
        pass
    return out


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
