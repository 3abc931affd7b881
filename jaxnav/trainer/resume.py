"""What `--resume DIR` does before anything is built or compiled, for every command that resumes.

    plan = resume.plan(args.resume, "experiments.corridor", steps=args.steps)   # one-line errors
    if plan.finished:
        print(plan.message); return 0            # nothing retrained, nothing rewritten
    ... train(..., resume=args.resume) with plan.tcfg ...
    summary = resume.record(summary, plan)        # the continuation, beside the earlier results

1. The checkpoint's signature, read from its header: the command that wrote it, its env, its learner
   (algo, preset) and, in `train`, the training env's config and every array's shape and dtype
   (`check_signature`, `check_shapes`). A mismatch is refused in one line that says which command
   resumes the run, before any env is built or anything compiles.
2. A finished run, solved or at its --steps, is not retrained: `plan.finished`, with one line saying
   why and how to train on (`--steps N`). Only `--steps` beyond the steps done continues it (and a
   solved run's continuation trains all of them: its first solve is kept, `until_solved` would stop
   at once); the solved checkpoint is kept beside it as `checkpoint-solved.npz`.
3. A continued run's summary.json keeps the earlier results: `record` keeps the first time to solve,
   appends the evaluations and lists each continuation (`continuations`: from / to env steps and the
   earlier summary's own results).
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
from dataclasses import dataclass
from typing import Optional

from jaxnav.trainer import checkpoint
from jaxnav.trainer.config import TrainConfig

SUMMARY = "summary.json"
SOLVED_CHECKPOINT = "checkpoint-solved.npz"
# the run directory `python -m experiments.corridor` makes by default (tests/test_resume.py checks it)
DEFAULT_RUN_DIR = os.path.join("runs", "corridor-ddpg-parallel_nstep-s0")
# the command a checkpoint's env is trained by, where a header predates the `command` field
ENV_COMMANDS = {"biped": "experiments.biped"}
# TrainConfig fields a continuation may change (the schedule's length); every other one is the run's
CONTINUATION_FIELDS = ("total_steps", "chunk_steps", "until_solved")

_command: Optional[str] = None


@contextlib.contextmanager
def command(name: Optional[str]):
    """The command now running (`python -m NAME`), recorded in the checkpoints written inside the block;
    each study command runs inside one. Outside any (None): a library call (`jaxnav.trainer.train`),
    checked by shapes only. A block, not a setting, so a command called in-process (tests, notebooks)
    leaves no name behind for the library calls after it."""
    global _command
    previous, _command = _command, name
    try:
        yield
    finally:
        _command = previous


def current_command() -> Optional[str]:
    return _command


def example_run_dir(root: str = "runs") -> str:
    """A run directory to name in an error: one under `root` that holds a checkpoint, else the
    corridor command's default."""
    try:
        found = sorted(d for d in os.listdir(root) if os.path.isfile(os.path.join(root, d, checkpoint.CHECKPOINT)))
    except OSError:
        found = []
    return os.path.join(root, found[0]) if found else DEFAULT_RUN_DIR


def _command_of(meta: dict) -> Optional[str]:
    return meta.get("command") or ENV_COMMANDS.get(meta.get("env") or "")


def _resume_line(command: str, run_dir: str) -> str:
    return f"python -m {command} --resume {run_dir}"


def check_signature(run_dir: str, meta: dict, command: Optional[str], env: Optional[str] = None,
                    algo: Optional[str] = None) -> None:
    """Refuse (ValueError, one line) a checkpoint another command wrote, or of another env / learner."""
    flag = f"--resume {run_dir}"
    wrote = _command_of(meta)
    if command and wrote and wrote != command:
        raise ValueError(f"{flag}: that run was written by `python -m {wrote}` (env {meta.get('env')!r}); "
                         f"resume it with `{_resume_line(wrote, run_dir)}`")
    if env and meta.get("env") and meta["env"] != env:
        raise ValueError(f"{flag}: that run trains env {meta['env']!r}, not {env!r}")
    saved_algo = meta.get("train_config", {}).get("algo")
    if algo and saved_algo and saved_algo != algo:
        raise ValueError(f"{flag}: that run trains {saved_algo}, not {algo} (a resumed run keeps its learner)")


def env_signature(env) -> Optional[dict]:
    """The training env's config as JSON values (None for an env without a dataclass config)."""
    inner = env
    for _ in range(16):  # through wrappers (brax's `.env`) to the env that holds the config
        cfg = getattr(inner, "config", None)
        if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
            return json.loads(json.dumps(dataclasses.asdict(cfg), default=str))
        inner = getattr(inner, "env", None)
        if inner is None:
            break
    return None


def check_env(run_dir: str, meta: dict, env) -> None:
    """The env to train is configured as the checkpoint's training env was (ValueError, one line)."""
    saved, now = meta.get("env_config"), env_signature(env)
    if saved is None or now is None or saved == now:
        return
    diff = sorted(k for k in set(saved) | set(now) if saved.get(k) != now.get(k))
    shown = ", ".join(f"{k} {saved.get(k)!r} (here {now.get(k)!r})" for k in diff[:4])
    more = f" and {len(diff) - 4} more" if len(diff) > 4 else ""
    wrote = _command_of(meta)
    hint = f"; resume it with `{_resume_line(wrote, run_dir)}`" if wrote else ""
    raise ValueError(f"--resume {run_dir}: that run's training env differs: {shown}{more}{hint}")


def leaf_signature(leaves) -> list:
    """[shape, dtype] per array, as the checkpoint header records them."""
    return [[list(x.shape), str(x.dtype)] for x in leaves]


def check_shapes(run_dir: str, meta: dict, template) -> None:
    """Every array of the checkpoint has the shape and dtype of `template`'s (a carry or its
    `jax.eval_shape`): checked from the header, before the chunk compiles (ValueError, one line)."""
    import jax

    saved = meta.get("leaves")
    if saved is None:
        return  # an older header: `checkpoint.load` checks each array as it reads it
    flat, _ = jax.tree_util.tree_flatten_with_path(template)
    now = leaf_signature([x for _, x in flat])
    wrote = _command_of(meta)
    hint = f"; resume it with `{_resume_line(wrote, run_dir)}`" if wrote else ""
    if len(saved) != len(now):
        raise ValueError(f"--resume {run_dir}: the checkpoint holds {len(saved)} arrays, this run's "
                         f"configuration {len(now)}{hint}")
    for i, (a, b) in enumerate(zip(saved, now)):
        if a != b:
            where = "/".join(checkpoint._name(k) for k in flat[i][0])
            raise ValueError(f"--resume {run_dir}: checkpoint array {i} ({where}) is {tuple(a[0])} {a[1]}, this "
                             f"run builds {tuple(b[0])} {b[1]}: another configuration{hint}")


def train_config(meta: dict, given: Optional[TrainConfig]) -> TrainConfig:
    """The TrainConfig a resume runs: the checkpoint's, or `given` where it is the checkpoint's with
    only the schedule's length changed (`continuation`'s; `CONTINUATION_FIELDS`)."""
    saved = TrainConfig(**meta["train_config"])
    if given is None or given == saved:
        return saved
    same = {f.name: getattr(given, f.name) for f in dataclasses.fields(TrainConfig)
            if f.name not in CONTINUATION_FIELDS}
    return given if dataclasses.replace(saved, **same) == saved else saved


def continuation(meta: dict, steps: int, solved: bool) -> TrainConfig:
    """The checkpoint's TrainConfig extended to `steps` env steps in the same chunks (the same
    steps per chunk, so the chunk count done stays meaningful and the compiled chunk the same)."""
    saved = TrainConfig(**meta["train_config"])
    per_chunk = int(meta["steps_per_chunk"])
    chunks = max(int(meta["chunk"]) + 1, math.ceil(steps / per_chunk))
    out = dataclasses.replace(saved, total_steps=chunks * per_chunk, chunk_steps=per_chunk // saved.num_envs,
                              until_solved=saved.until_solved and not solved)
    return out


@dataclass(frozen=True)
class Plan:
    run_dir: str
    meta: dict
    tcfg: TrainConfig            # what to train with (the checkpoint's, or its continuation)
    finished: bool               # nothing to train: print `message`, exit 0, write nothing
    message: str
    env_steps_done: int
    previous: Optional[dict]     # the run's summary.json before this call (None: none yet)
    solved: bool


def _read_summary(run_dir: str) -> Optional[dict]:
    path = os.path.join(run_dir, SUMMARY)
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _solved(meta: dict, previous: Optional[dict], done: int) -> bool:
    if meta.get("time_to_solve"):
        return True
    if not previous or previous.get("env_steps") not in (None, done):
        return False  # a summary of another point of the run (the checkpoint is newer)
    return bool(previous.get("time_to_solve") or previous.get("stopped_early"))


def plan(run_dir: str, command: Optional[str], steps: Optional[int] = None, env: Optional[str] = None,
         algo: Optional[str] = None) -> Plan:
    """Read DIR's checkpoint header and summary.json and decide what `--resume DIR` does (module
    docstring). Raises ValueError (one line) for a checkpoint of another command, env or learner."""
    from jaxnav.trainer.config import schedule
    from jaxnav import agents

    meta = checkpoint.read_meta(os.path.join(run_dir, checkpoint.CHECKPOINT))
    check_signature(run_dir, meta, command, env, algo)
    saved = TrainConfig(**meta["train_config"])
    previous = _read_summary(run_dir)
    chunk = int(meta["chunk"])
    per_chunk = int(meta.get("steps_per_chunk") or schedule(saved, agents.make_config(saved.algo, saved.preset)).steps_per_chunk)
    meta = {**meta, "steps_per_chunk": per_chunk}
    done = int(meta.get("env_steps", chunk * per_chunk))
    num_chunks = int(meta.get("num_chunks") or 0)
    solved = _solved(meta, previous, done)
    cmd = f"python -m {command or _command_of(meta) or 'experiments.corridor'} --resume {run_dir}"
    if steps is not None:
        if steps <= done:
            return Plan(run_dir, meta, saved, True, f"{run_dir}: already trained {done:,d} env steps; --steps "
                        f"{steps:,d} asks for no more, so nothing is trained (give --steps above {done:,d} to "
                        "continue it)", done, previous, solved)
        return Plan(run_dir, meta, continuation(meta, steps, solved), False, "", done, previous, solved)
    if solved:
        tts = meta.get("time_to_solve") or (previous or {}).get("time_to_solve")
        at = f" at {tts['env_steps']:,d} env steps" if isinstance(tts, dict) and "env_steps" in tts else ""
        return Plan(run_dir, meta, saved, True, f"{run_dir}: finished, solved{at} ({done:,d} env steps trained); "
                    f"nothing to train, summary.json and the checkpoint are kept (to train on: {cmd} --steps N, "
                    f"N > {done:,d})", done, previous, solved)
    if num_chunks and chunk >= num_chunks:
        return Plan(run_dir, meta, saved, True, f"{run_dir}: finished, all its {done:,d} env steps trained (not "
                    f"solved); nothing to train (to train on: {cmd} --steps N, N > {done:,d})", done, previous, solved)
    return Plan(run_dir, meta, saved, False, "", done, previous, solved)


def keep_solved_checkpoint(p: Plan) -> Optional[str]:
    """Before a solved run trains on: its checkpoint copied to checkpoint-solved.npz (once; the
    continuation overwrites checkpoint.npz). Returns the copy's path (None: not solved)."""
    if not p.solved:
        return None
    dst = os.path.join(p.run_dir, SOLVED_CHECKPOINT)
    if not os.path.exists(dst):
        shutil.copy2(os.path.join(p.run_dir, checkpoint.CHECKPOINT), dst)
    return dst


RESULT_KEYS = ("env_steps", "time_to_solve", "eval", "stopped_early", "wall_s", "updates")
HISTORY_KEYS = ("evaluations", "evals")   # per-evaluation lists: the earlier ones are kept in front


def record(summary: dict, p: Plan) -> dict:
    """The summary.json of a resumed run: `summary` (this call's) with the earlier summary's first time
    to solve and evaluations kept and this continuation appended to `continuations`."""
    out = dict(summary)
    prev = p.previous or {}
    entry = {"from_env_steps": p.env_steps_done, "to_env_steps": summary.get("env_steps"),
             "total_steps": p.tcfg.total_steps,
             "before": {k: prev[k] for k in RESULT_KEYS if k in prev} or None,
             "time_to_solve": summary.get("time_to_solve")}
    out["continuations"] = list(prev.get("continuations") or []) + [entry]
    if prev.get("time_to_solve") is not None:
        out["time_to_solve"] = prev["time_to_solve"]   # the first solve stays the run's
    for k in HISTORY_KEYS:
        if isinstance(prev.get(k), list) and isinstance(summary.get(k), list):
            seen = {json.dumps(e, sort_keys=True) for e in prev[k]}
            out[k] = prev[k] + [e for e in summary[k] if json.dumps(e, sort_keys=True) not in seen]
    return out


__all__ = ["plan", "Plan", "record", "check_signature", "check_env", "check_shapes", "train_config",
           "continuation", "keep_solved_checkpoint", "command", "current_command", "example_run_dir",
           "DEFAULT_RUN_DIR"]
