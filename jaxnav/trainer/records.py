"""Per-chunk rows for metrics.csv, TensorBoard and the progress output (`Progress`).

A row's columns: the run's own (chunk, env_steps, updates, wall_s, steps_per_s, episodes,
ep_return, step_reward), one `<outcome>_rate` per task outcome (share of the chunk's ended
episodes) and `<outcome>_events` per event outcome (steps that raised its flag), the
agent's update info (mean over the chunk's updates; `INFO_WEIGHTS` picks the weight of
each), the agent's `metrics(state)` at the chunk's end, `buffer_size` and, with
demonstrations, `demo_frac`.
"""
from __future__ import annotations

import contextlib
import csv
import math
import os
import sys
import threading
import time
from typing import Optional

import numpy as np

from jaxnav.trainer.loop import PER_SAMPLE_KEYS

RUN_FIELDS = ("chunk", "env_steps", "updates", "wall_s", "steps_per_s", "episodes", "ep_return")


def info_columns(algo, stats_keys, outcomes) -> list[str]:
    """Agent info columns of a chunk's stats (their keys: `compiled.out_info` or a chunk's output)."""
    skip = {"episodes", "ret_sum", "reward_sum", "updated", "demo_frac", *PER_SAMPLE_KEYS,
            *outcomes.names, *(f"{n}_events" for n in outcomes.event_names),
            *getattr(algo, "INFO_WEIGHTS", {}).values()}
    present = [k for k in stats_keys if k not in skip]
    first = [k for k in getattr(algo, "INFO_KEYS", ()) if k in present]
    return first + sorted(k for k in present if k not in first)


def columns(outcomes, info_cols, metric_cols, demos: bool) -> list[str]:
    return (list(RUN_FIELDS) + [f"{n}_rate" for n in outcomes.names] + ["step_reward"]
            + [f"{n}_events" for n in outcomes.event_names] + list(info_cols) + list(metric_cols)
            + ["buffer_size"] + (["demo_frac"] if demos else []))


def summarise(out: dict, ci: int, steps_per_chunk: int, dt: float, wall: float, updates: int,
              buffer_size: int, metrics: dict, outcomes, info_cols, weights: dict) -> dict:
    """One chunk's row from its per-iteration stats (NumPy arrays) and end-of-chunk values."""
    eps = float(np.sum(out["episodes"]))
    upd = np.asarray(out["updated"])
    nu = float(upd.sum())

    def upd_mean(k, w=upd):
        return float(np.sum(np.asarray(out[k]) * w) / max(float(np.sum(w)), 1.0)) if nu else float("nan")

    row = {"chunk": ci, "env_steps": (ci + 1) * steps_per_chunk, "updates": updates,
           "wall_s": round(wall, 3), "steps_per_s": steps_per_chunk / max(dt, 1e-9), "episodes": int(eps),
           "ep_return": float(np.sum(out["ret_sum"]) / eps) if eps else float("nan")}
    for name in outcomes.names:
        row[f"{name}_rate"] = float(np.sum(out[name]) / eps) if eps else float("nan")
    row["step_reward"] = float(np.sum(out["reward_sum"]) / steps_per_chunk)
    for name in outcomes.event_names:
        row[f"{name}_events"] = int(np.sum(out[f"{name}_events"]))
    for k in info_cols:
        w = weights.get(k)
        row[k] = upd_mean(k, upd * np.asarray(out[w])) if w in out else upd_mean(k)
    for k, v in metrics.items():
        row[k] = float(np.asarray(v))
    row["buffer_size"] = buffer_size
    if "demo_frac" in out:
        row["demo_frac"] = upd_mean("demo_frac")
    return row


def finite_rows_check(out: dict, info_cols) -> Optional[int]:
    """Index of the first iteration whose logged update info is not finite, or None."""
    bad = np.zeros(np.shape(out["updated"]), bool)
    for k in info_cols:
        bad |= ~np.isfinite(np.asarray(out[k]))
    return int(np.argmax(bad)) if bad.any() else None


class Logger:
    """metrics.csv (rewritten up to `resume_chunk` on resume) and optional TensorBoard."""

    def __init__(self, out_dir: Optional[str], fields: list[str], resume_chunk: int = 0, tensorboard: bool = True):
        self.out_dir, self.fields = out_dir, list(fields)
        self.csv_path = os.path.join(out_dir, "metrics.csv") if out_dir else None
        self.tb = None
        if out_dir is None:
            return
        os.makedirs(out_dir, exist_ok=True)
        rows = []
        if resume_chunk > 0 and os.path.exists(self.csv_path):
            with open(self.csv_path) as f:
                rows = [r for r in csv.DictReader(f) if int(r["chunk"]) < resume_chunk]
        with open(self.csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, self.fields, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        if tensorboard:
            from jaxnav.trainer.tensorboard import ScalarWriter
            self.tb = ScalarWriter(os.path.join(out_dir, "tb"))

    def write(self, row: dict):
        if self.csv_path is None:
            return
        with open(self.csv_path, "a", newline="") as f:
            csv.DictWriter(f, self.fields).writerow({k: row.get(k, "") for k in self.fields})
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("chunk", "env_steps") and isinstance(v, (int, float)) and math.isfinite(v):
                    self.tb.add_scalar(f"train/{k}", v, row["env_steps"])
            self.tb.flush()

    def close(self):
        if self.tb is not None:
            self.tb.close()


def fmt(x, spec):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _num(x) -> str:
    return fmt(x, ".2f" if x is not None and abs(x) < 10 else ",.1f")


def _duration(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


def eval_columns(row: dict) -> dict:
    """The row's in-training evaluation columns (`eval_*`) that hold a number."""
    return {k: v for k, v in row.items() if k.startswith("eval_") and isinstance(v, (int, float))
            and not isinstance(v, bool) and math.isfinite(v)}


def progress_line(row: dict, total_steps: int, window: list, outcomes, evals: Optional[dict] = None) -> str:
    """One progress line (no carriage return): steps, rate, elapsed and remaining time; over the
    recent chunks' training episodes (`train-ep`) the mean return and every outcome's rate; the
    agent's q_mean where it reports one; then the latest in-training evaluation (`eval_*`
    columns, from `evals` or the row)."""
    eps = sum(r["episodes"] for r in window)

    def wavg(k):
        if not eps:
            return None
        return sum(r[k] * r["episodes"] for r in window if r["episodes"]) / eps

    frac = min(1.0, row["env_steps"] / total_steps)
    bar = "#" * int(24 * frac) + "." * (24 - int(24 * frac))
    left = (total_steps - row["env_steps"]) / max(row["steps_per_s"], 1e-9)
    rates = " ".join(f"{n} {fmt(wavg(f'{n}_rate'), '.2f')}" for n in outcomes.names)
    line = (f"[{bar}] {row['env_steps']:>10,d}/{total_steps:,d} steps {row['steps_per_s']:>8,.0f} st/s "
            f"{_duration(row.get('wall_s', 0.0))} (eta {_duration(left)}) | train-ep ret "
            f"{fmt(wavg('ep_return'), '.1f')} {rates} ({eps} ep)")
    if "q_mean" in row:
        line += f" | Q {fmt(row['q_mean'], '.2f')}"
    ev = eval_columns(row) if evals is None else evals
    text = eval_text(ev)
    if text:
        line += " | eval " + text
    return line


def eval_text(ev: dict) -> str:
    """`eval_*` columns as `name value`: counts out of `eval_missions` as `12/20`; the missions
    count itself and timings (`eval_s`, `eval_*_s`) left out."""
    m = ev.get("eval_missions")
    parts = []
    for k, v in ev.items():
        name = k[5:]
        if name in ("missions", "s") or name.endswith("_s"):
            continue
        if m and float(v).is_integer() and 0 <= v <= m:
            parts.append(f"{name} {int(v)}/{int(m)}")
        else:
            parts.append(f"{name} {_num(v)}")
    return " ".join(parts)


COMPILING = "compiling (first call) ..."


def schedule_note(total_steps: int, sched, num_envs: int) -> Optional[str]:
    """What a run will do when that is not exactly the `total_steps` asked for (None if it is)."""
    steps = sched.num_chunks * sched.steps_per_chunk
    if steps == total_steps:
        return None
    per_iter = sched.steps_per_chunk // sched.chunk_iters
    return (f"running {steps:,d} env steps, not {total_steps:,d}: rounded up to whole iterations of "
            f"{per_iter:,d} transitions ({num_envs} envs); {sched.num_chunks} chunks of {sched.steps_per_chunk:,d}")


class Progress:
    """Progress output on stderr. On a terminal: one line rewritten in place (`\\r`) after every
    chunk. Elsewhere (a file, a pipe, a CI log): a plain log line at most every `interval_s`
    seconds, plus the first and the last chunk, so a log stays a log.

    `compiling()` wraps the first compile: a "compiling (first call) ..." line that counts the
    seconds on a terminal and ends with the time taken."""

    def __init__(self, total_steps: int, outcomes, stream=None, interval_s: float = 5.0, enabled: bool = True):
        self.total_steps, self.outcomes, self.interval_s, self.enabled = total_steps, outcomes, interval_s, enabled
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self._open = False       # a \r line is on screen without its newline
        self._last_t = None
        self.evals: dict = {}    # the latest eval_* values seen (evaluation runs every few chunks)

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()

    @contextlib.contextmanager
    def compiling(self, what: str = COMPILING):
        if not self.enabled:
            yield
            return
        t0 = time.perf_counter()
        stop = threading.Event()
        if self.tty:
            def tick():
                while not stop.wait(1.0):
                    self._write(f"\r{what} {time.perf_counter() - t0:.0f} s")
            self._write(what)
            th = threading.Thread(target=tick, daemon=True)
            th.start()
        else:
            self._write(what + "\n")
        try:
            yield
        finally:
            stop.set()
            if self.tty:
                th.join()
                self._write(f"\r{what} done in {time.perf_counter() - t0:.1f} s\n")
            else:
                self._write(f"compiled in {time.perf_counter() - t0:.1f} s\n")

    def note(self, text: Optional[str]) -> None:
        """A line of its own (e.g. `schedule_note`), shown even with progress off."""
        if text:
            self.close()
            self._write(text + "\n")

    def update(self, row: dict, window: list) -> None:
        self.evals.update(eval_columns(row))
        if not self.enabled:
            return
        line = progress_line(row, self.total_steps, window, self.outcomes, self.evals)
        if self.tty:
            self._write("\r" + line + "  ")
            self._open = True
            return
        now = time.perf_counter()
        last = row["env_steps"] >= self.total_steps
        if self._last_t is None or last or now - self._last_t >= self.interval_s:
            self._write(line + "\n")
            self._last_t = now

    def close(self) -> None:
        if self._open:
            self._write("\n")
            self._open = False
